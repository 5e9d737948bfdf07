"""A half-space: the virtual floor or wall, g(p) = n . (p - point)."""

from __future__ import annotations

import math
from typing import Any

import numpy as np
from numpy.typing import ArrayLike

from ..errors import ConfigurationError
from ._kernels import PLANE, plane_contact
from .shape import Shape, _vector

__all__ = ["Plane"]


class Plane(Shape):
    """The half-space behind a plane; its inside is where n . (p - point) < 0.

    Args:
        point: A point of the plane in the base frame [m], shape (3,).
        normal: Outward normal in the base frame, shape (3,), any non-zero length (normalised).
        stiffness: Contact stiffness K_c [N/m].
        damping: Normal contact damping c_w [N s/m].
        name: A label.
        static_friction, dynamic_friction: Coulomb coefficients mu_s, mu_d (see :class:`Shape`).

    Raises:
        ConfigurationError: If a vector is malformed or the normal is zero.
    """

    kind = "plane"
    code = PLANE

    def __init__(
        self,
        point: ArrayLike,
        normal: ArrayLike,
        stiffness: float = 2.0e4,
        damping: float = 100.0,
        name: str = "plane",
        static_friction: float = 0.0,
        dynamic_friction: float | None = None,
    ) -> None:
        super().__init__(stiffness, damping, name, static_friction, dynamic_friction)
        self._point = _vector("point", point, "m")
        nx, ny, nz = _vector("normal", normal, "")
        length = math.sqrt(nx * nx + ny * ny + nz * nz)
        if not length > 1e-12:
            raise ConfigurationError("normal", [nx, ny, nz], "a non-zero vector")
        self._normal = (nx / length, ny / length, nz / length)
        px, py, pz = self._point
        nx, ny, nz = self._normal
        self._offset = nx * px + ny * py + nz * pz
        self._args = (nx, ny, nz, self._offset)

    @property
    def point(self) -> tuple[float, float, float]:
        """A point of the plane, base frame [m]."""
        return self._point

    @property
    def unit_normal(self) -> tuple[float, float, float]:
        """The unit outward normal n (base frame), the same everywhere."""
        return self._normal

    @property
    def offset(self) -> float:
        """n . point [m]: g(p) = n . p - offset."""
        return self._offset

    def contact_floats(self, x: float, y: float, z: float) -> tuple[float, float, float, float]:
        """``(g, nx, ny, nz)`` at P = (x, y, z) [m, base frame]."""
        return plane_contact(x, y, z, *self._args)

    @classmethod
    def from_table(cls, t: Any, common: dict[str, Any]) -> Plane:
        return cls(t.vector("point", unit="m", limit=1e3), t.vector("normal", limit=1e3), **common)

    def _kernel_row(self, posed: bool) -> tuple:
        if not posed:
            return list(self._args), None, (0.0, 0.0, 0.0), math.inf
        # In its own frame (origin at ``point``, base axes) the plane is n . p = 0.
        nx, ny, nz = self._normal
        ident = ((1.0, 0.0, 0.0), (0.0, 1.0, 0.0), (0.0, 0.0, 1.0))
        return [nx, ny, nz, 0.0], (self._point, ident), (0.0, 0.0, 0.0), math.inf

    def explore(self, go, here, start, depth, clearance, dwell, slide_angle) -> None:
        """A press on the plane below the script's start pose."""
        n = np.asarray(self._normal, dtype=float)
        q = np.asarray(self._point, dtype=float)
        p0 = np.asarray(start, dtype=float)
        foot = p0 - n * float((p0 - q) @ n)  # the plane point below p0
        go(foot + n * clearance)
        go(foot - n * depth, dwell)
        go(foot + n * clearance)

    def to_dict(self) -> dict[str, Any]:
        return {
            "type": self.kind,
            **self._common_dict(),
            "point": list(self._point),
            "normal": list(self._normal),
        }
