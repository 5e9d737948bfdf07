"""A solid capsule: the points within a radius of a segment (a cylinder with round ends).

In its own frame the axis segment runs from (0, 0, -h) to (0, 0, h); the signed distance is
exact, g = |p - (0, 0, clamp(z, -h, h))| - r, and the normal is the direction from that nearest
axis point (smooth everywhere; on the axis itself, where it is undefined, +x of the frame, or
+-z beyond the segment's ends).
"""

from __future__ import annotations

import math

from .._jit import maybe_jit
from .cylinder import cylinder_entry
from .shape import AxialShape

__all__ = ["CAPSULE", "Capsule", "capsule_contact", "capsule_query"]

CAPSULE = 5.0
_NO_HIT = 2.0


@maybe_jit
def capsule_contact(x, y, z, r, h):
    """``(g, nx, ny, nz)`` of the capsule of radius r around the segment |z| <= h [m]."""
    cz = h if z > h else (-h if z < -h else z)
    dz = z - cz
    d = math.sqrt(x * x + y * y + dz * dz)
    if d == 0.0:
        return -r, 1.0, 0.0, 0.0
    inv = 1.0 / d
    return d - r, x * inv, y * inv, dz * inv


@maybe_jit
def _ball_entry(ax, ay, az, dx, dy, dz, r):
    c = ax * ax + ay * ay + az * az - r * r
    a = dx * dx + dy * dy + dz * dz
    b = ax * dx + ay * dy + az * dz
    if not c > 0.0 or b >= 0.0 or a == 0.0:
        return _NO_HIT
    disc = b * b - a * c
    if disc < 0.0:
        return _NO_HIT
    t = c / (-b + math.sqrt(disc))
    return t if t <= 1.0 else _NO_HIT


@maybe_jit
def capsule_query(data, q, op, x, y, z, ex, ey, ez):
    """The capsule's query (:func:`._kernels.shape_query`); parameters ``(r, h)``.

    The segment's first entry into the union of the middle cylinder and the two end balls is the
    earliest of the three entries, since it starts outside all of them.
    """
    r = data[q]
    h = data[q + 1]
    if op == 0:
        return capsule_contact(x, y, z, r, h)
    if not capsule_contact(x, y, z, r, h)[0] > 0.0:
        return _NO_HIT, 0.0, 0.0, 1.0
    dx = ex - x
    dy = ey - y
    dz = ez - z
    t, _ = cylinder_entry(x, y, z, dx, dy, dz, r, h)
    t1 = _ball_entry(x, y, z - h, dx, dy, dz, r)
    t2 = _ball_entry(x, y, z + h, dx, dy, dz, r)
    if t1 < t:
        t = t1
    if t2 < t:
        t = t2
    if t > 1.0:
        return _NO_HIT, 0.0, 0.0, 1.0
    _g, nx, ny, nz = capsule_contact(x + t * dx, y + t * dy, z + t * dz, r, h)
    return t, nx, ny, nz


class Capsule(AxialShape):
    """A solid capsule (a cylinder of ``length`` between the centres of two end balls).

    Args:
        center: Middle of the axis segment, base frame [m], shape (3,).
        radius: Radius [m], > 0.
        length: Length of the axis segment [m], >= 0 (the capsule is length + 2 radius long).
        axis: Direction of the axis, base frame (any non-zero length); default +z.
        stiffness, damping, name, static_friction, dynamic_friction: As for :class:`Shape`.

    Raises:
        ConfigurationError: If a vector is malformed or a size is out of range.
    """

    kind = "capsule"
    code = CAPSULE
    _contact = staticmethod(capsule_contact)
    _length_positive = False

    @property
    def bounding_sphere(self) -> tuple[tuple[float, float, float], float]:
        return self._center, self._radius + 0.5 * self._length

    def _contact_points(self) -> list[tuple[float, float, float, float]]:
        h = 0.5 * self._length
        return [(0.0, 0.0, -h, self._radius), (0.0, 0.0, h, self._radius)]
