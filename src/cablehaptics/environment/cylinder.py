"""A solid capped cylinder: exact signed distance, flat caps and a sharp rim.

In its own frame the cylinder is x^2 + y^2 <= r^2, |z| <= h (the axis along z, the centre at the
origin, h half the length). With the radial excess d_r = sqrt(x^2 + y^2) - r and the axial excess
d_z = |z| - h, the exact Euclidean signed distance is
g = |(max(d_r, 0), max(d_z, 0))| + min(max(d_r, d_z), 0): outside, the distance to the nearest
point (side, cap or rim circle); inside, minus the depth under the nearest of side and cap. The
normal is the gradient of g: radial over the side, +-z over the caps, the direction from the
nearest rim point outside both (it turns continuously around the rim), and inside the nearest
face's normal (on the axis, where the radial direction is undefined, +x of the frame).
"""

from __future__ import annotations

import math

from .._jit import maybe_jit
from .shape import AxialShape

__all__ = ["CYLINDER", "Cylinder", "cylinder_contact", "cylinder_entry", "cylinder_query"]

CYLINDER = 4.0
_NO_HIT = 2.0


@maybe_jit
def cylinder_contact(x, y, z, r, h):
    """``(g, nx, ny, nz)`` of the cylinder of radius r and half length h [m], own frame."""
    rho = math.sqrt(x * x + y * y)
    dr = rho - r
    az = z if z >= 0.0 else -z
    dz = az - h
    sz = 1.0 if z >= 0.0 else -1.0
    if rho > 0.0:
        ux = x / rho
        uy = y / rho
    else:
        ux = 1.0
        uy = 0.0
    if dr > 0.0 and dz > 0.0:
        d = math.sqrt(dr * dr + dz * dz)
        return d, ux * dr / d, uy * dr / d, sz * dz / d
    if dr > 0.0:
        return dr, ux, uy, 0.0
    if dz > 0.0:
        return dz, 0.0, 0.0, sz
    if dr >= dz:
        return dr, ux, uy, 0.0
    return dz, 0.0, 0.0, sz


@maybe_jit
def cylinder_entry(ax, ay, az, dx, dy, dz, r, h):
    """First t in [0, 1] where a + t d enters the cylinder from outside: ``(t, side)``.

    ``side`` is 1 if it enters through the curved side, 0 through a cap; t > 1: no entry.
    """
    # The interval of t inside the infinite cylinder x^2 + y^2 <= r^2.
    a = dx * dx + dy * dy
    c = ax * ax + ay * ay - r * r
    if a == 0.0:
        if c > 0.0:
            return _NO_HIT, 0
        lo_c = -math.inf
        hi_c = math.inf
    else:
        b = ax * dx + ay * dy
        disc = b * b - a * c
        if disc < 0.0:
            return _NO_HIT, 0
        s = math.sqrt(disc)
        lo_c = (-b - s) / a
        hi_c = (-b + s) / a
    # The interval inside the slab |z| <= h.
    if dz == 0.0:
        if az > h or az < -h:
            return _NO_HIT, 0
        lo_z = -math.inf
        hi_z = math.inf
    else:
        lo_z = (-h - az) / dz
        hi_z = (h - az) / dz
        if lo_z > hi_z:
            lo_z, hi_z = hi_z, lo_z
    lo = lo_c if lo_c > lo_z else lo_z
    hi = hi_c if hi_c < hi_z else hi_z
    if lo > hi or lo <= 0.0 or lo > 1.0:
        return _NO_HIT, 0
    return lo, (1 if lo_c >= lo_z else 0)


@maybe_jit
def cylinder_query(data, q, op, x, y, z, ex, ey, ez):
    """The cylinder's query (:func:`._kernels.shape_query`); parameters ``(r, h)``."""
    r = data[q]
    h = data[q + 1]
    if op == 0:
        return cylinder_contact(x, y, z, r, h)
    t, side = cylinder_entry(x, y, z, ex - x, ey - y, ez - z, r, h)
    if t > 1.0:
        return t, 0.0, 0.0, 1.0
    px = x + t * (ex - x)
    py = y + t * (ey - y)
    pz = z + t * (ez - z)
    if side == 1:
        rho = math.sqrt(px * px + py * py)
        return t, px / rho, py / rho, 0.0
    return t, 0.0, 0.0, (1.0 if pz >= 0.0 else -1.0)


class Cylinder(AxialShape):
    """A solid capped cylinder.

    Args:
        center: Centre (middle of the axis) in the base frame [m], shape (3,).
        radius: Radius [m], > 0.
        length: Full length along the axis [m], > 0.
        axis: Direction of the axis, base frame (any non-zero length); default +z.
        stiffness, damping, name, static_friction, dynamic_friction: As for :class:`Shape`.

    Raises:
        ConfigurationError: If a vector is malformed or a size is not positive.
    """

    kind = "cylinder"
    code = CYLINDER
    _contact = staticmethod(cylinder_contact)

    @property
    def bounding_sphere(self) -> tuple[tuple[float, float, float], float]:
        return self._center, math.hypot(self._radius, 0.5 * self._length)

    def _contact_points(self) -> list[tuple[float, float, float, float]]:
        r = self._radius
        h = 0.5 * self._length
        ring = [(r * math.cos(k * math.pi / 4), r * math.sin(k * math.pi / 4)) for k in range(8)]
        return [(px, py, s * h, 0.0) for s in (-1.0, 1.0) for px, py in ring]
