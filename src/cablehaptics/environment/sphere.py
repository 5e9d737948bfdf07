"""A solid ball: g(p) = |p - center| - radius, the smooth surface of Section IV-B.2."""

from __future__ import annotations

from typing import Any

from numpy.typing import ArrayLike

from ._kernels import PARAM, SPHERE, sphere_contact
from .shape import Shape, _number, _vector

__all__ = ["Sphere"]


class Sphere(Shape):
    """A solid ball.

    Args:
        center: Centre in the base frame [m], shape (3,).
        radius: Radius [m], > 0.
        stiffness: Contact stiffness K_c [N/m].
        damping: Normal contact damping c_w [N s/m].
        name: A label.

    Raises:
        ConfigurationError: If the centre is malformed or the radius is not positive.
    """

    kind = "sphere"

    def __init__(
        self,
        center: ArrayLike,
        radius: float,
        stiffness: float = 2.0e4,
        damping: float = 100.0,
        name: str = "sphere",
    ) -> None:
        super().__init__(stiffness, damping, name)
        self._center = _vector("center", center, "m")
        self._radius = _number("radius", radius, "m", positive=True)
        self._args = (*self._center, self._radius)

    @property
    def center(self) -> tuple[float, float, float]:
        """Centre, base frame [m]."""
        return self._center

    @property
    def radius(self) -> float:
        """Radius [m]."""
        return self._radius

    @property
    def bounding_sphere(self) -> tuple[tuple[float, float, float], float]:
        return self._center, self._radius

    def contact_floats(self, x: float, y: float, z: float) -> tuple[float, float, float, float]:
        """``(g, nx, ny, nz)`` at P = (x, y, z) [m, base frame].

        The normal is radial, (p - center) / |p - center|; at the centre itself, where it is
        undefined, it is taken as +z.
        """
        return sphere_contact(x, y, z, *self._args)

    def _packed(self) -> list[float]:
        # Inside the bounding sphere is inside the ball: the kernel's cull is exact here.
        row = self._packed_common(SPHERE, self._center, self._radius * self._radius)
        row[PARAM : PARAM + 4] = self._args
        return row

    def to_dict(self) -> dict[str, Any]:
        return {
            "type": self.kind,
            **self._common_dict(),
            "center": list(self._center),
            "radius": self._radius,
        }
