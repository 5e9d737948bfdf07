"""A solid ball: g(p) = |p - center| - radius, the smooth surface of Section IV-B.2."""

from __future__ import annotations

import math
from typing import Any

import numpy as np
from numpy.typing import ArrayLike

from ._kernels import SPHERE, sphere_contact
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
        static_friction, dynamic_friction: Coulomb coefficients mu_s, mu_d (see :class:`Shape`).

    Raises:
        ConfigurationError: If the centre is malformed or the radius is not positive.
    """

    kind = "sphere"
    code = SPHERE

    def __init__(
        self,
        center: ArrayLike,
        radius: float,
        stiffness: float = 2.0e4,
        damping: float = 100.0,
        name: str = "sphere",
        static_friction: float = 0.0,
        dynamic_friction: float | None = None,
    ) -> None:
        super().__init__(stiffness, damping, name, static_friction, dynamic_friction)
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

    @classmethod
    def from_table(cls, t: Any, common: dict[str, Any]) -> Sphere:
        radius = t.number("radius", unit="m", minimum=0.0, exclusive_minimum=True, maximum=1e3)
        return cls(t.vector("center", unit="m", limit=1e3), radius, **common)

    def _kernel_row(self, posed: bool) -> tuple:
        # Inside the bounding sphere is inside the ball: the kernel's cull is exact here.
        if not posed:
            return list(self._args), None, self._center, self._radius
        ident = ((1.0, 0.0, 0.0), (0.0, 1.0, 0.0), (0.0, 0.0, 1.0))
        origin = (0.0, 0.0, 0.0)
        return [*origin, self._radius], (self._center, ident), origin, self._radius

    def _contact_points(self) -> list[tuple[float, float, float, float]]:
        return [(0.0, 0.0, 0.0, self._radius)]

    def explore(self, go, here, start, depth, clearance, dwell, slide_angle) -> None:
        """A press on the side facing the hand, then a slide along a great circle."""
        c = np.asarray(self._center, dtype=float)
        r = self._radius
        u = here - c
        norm = float(np.linalg.norm(u))
        u = u / norm if norm > 0 else np.array([1.0, 0.0, 0.0])
        # Slide in the plane of u and the vertical (or of u and x if u is vertical).
        ref = np.array([0.0, 0.0, 1.0]) if abs(u[2]) < 0.9 else np.array([1.0, 0.0, 0.0])
        w = ref - u * float(ref @ u)
        w /= float(np.linalg.norm(w))
        go(c + u * (r + clearance))  # approach
        go(c + u * (r - depth), dwell)  # press
        steps = 6
        for k in range(1, steps + 1):  # slide over the surface along a great circle
            a = math.radians(slide_angle) * k / steps
            go(c + (u * math.cos(a) + w * math.sin(a)) * (r - depth))
        a = math.radians(slide_angle)
        go(c + (u * math.cos(a) + w * math.sin(a)) * (r + clearance))  # leave

    def to_dict(self) -> dict[str, Any]:
        return {
            "type": self.kind,
            **self._common_dict(),
            "center": list(self._center),
            "radius": self._radius,
        }
