"""The contact math of the shapes and scenes as kernels: the one implementation (Section IV-B).

Each function is written in the numba-compatible subset of :mod:`cablehaptics._jit` (floats,
ints, a flat float buffer): jitted when numba is present, plain Python otherwise. The shapes'
``contact_floats`` and the scene's ``contact_floats`` call them, and so does the controller's
step kernel, so there is exactly one implementation of eqs. (25)-(28).

The packed scene's layout is :mod:`._layout`. Shape parameters (``[PARAM:]``): plane
``(nx, ny, nz, offset)`` with g = n . p - offset; sphere ``(cx, cy, cz, radius)``; box
``(cx, cy, cz, hx, hy, hz, p)`` with the half sizes h and the edge exponent p of eq. (27) (0 for
the nearest-face normal); the other shapes' in their modules.

The dispatch table. :func:`shape_query` is the one place where a shape's code meets its kernel:
every shape module defines ``<shape>_query(data, q, op, x, y, z, ex, ey, ez)`` in the object's
own frame, answering ``op`` = :data:`CONTACT` with ``(g, nx, ny, nz)`` at (x, y, z) and ``op`` =
:data:`CAST` with ``(t, nx, ny, nz)``: the first t in [0, 1] at which the segment from (x, y, z)
to (ex, ey, ez) enters the solid from outside, and the outward normal there (t > 1: no entry).
Adding a shape is its module plus one line here (see docs/ARCHITECTURE.md, "Adding a shape").
"""

from __future__ import annotations

import math

from .._jit import maybe_jit
from ._layout import (
    BOUND,
    DAMPING,
    KIND,
    OTHER,
    PARAM,
    POSE,
    POSED,
    ROW,
    STIFFNESS,
)
from ._mesh_kernels import MESH, mesh_query
from .capsule import CAPSULE, capsule_query
from .cylinder import CYLINDER, cylinder_query

__all__ = [
    "BOX",
    "CAST",
    "CONTACT",
    "OTHER",
    "PLANE",
    "ROW",
    "SPHERE",
    "box_contact",
    "object_contact",
    "object_query",
    "plane_contact",
    "scene_contact",
    "shape_query",
    "sphere_contact",
]

PLANE = 0.0
SPHERE = 1.0
BOX = 2.0
#: ``op`` of the queries: the contact at a point, or the first entry along a segment.
CONTACT = 0
CAST = 1
#: No entry along a segment.
NO_HIT = 2.0


@maybe_jit
def plane_contact(x, y, z, nx, ny, nz, offset):
    """``(g, nx, ny, nz)`` of the half-space g = n . p - offset (unit n, base frame) [m]."""
    return nx * x + ny * y + nz * z - offset, nx, ny, nz


@maybe_jit
def sphere_contact(x, y, z, cx, cy, cz, radius):
    """``(g, nx, ny, nz)`` of a ball: g = |p - c| - r, radial normal (+z at the centre)."""
    dx = x - cx
    dy = y - cy
    dz = z - cz
    d = math.sqrt(dx * dx + dy * dy + dz * dz)
    if d == 0.0:
        return -radius, 0.0, 0.0, 1.0
    inv = 1.0 / d
    return d - radius, dx * inv, dy * inv, dz * inv


@maybe_jit
def weighted_normal(dx, dy, dz, hx, hy, hz, p):
    """Eqs. (27)-(28): eta = sum_k n_k / |d_k|^p over the six faces, normalised.

    (dx, dy, dz) = P - centre, (hx, hy, hz) the half sizes [m]; computed as
    sum_k n_k (d_min / |d_k|)^p, the same direction without overflow.
    """
    # |d_k| for the faces +x, -x, +y, -y, +z, -z (d_k = +-d - h).
    a1 = abs(dx - hx)
    a2 = abs(dx + hx)
    a3 = abs(dy - hy)
    a4 = abs(dy + hy)
    a5 = abs(dz - hz)
    a6 = abs(dz + hz)
    smallest = min(min(min(a1, a2), min(a3, a4)), min(a5, a6))
    if smallest == 0.0:
        # On a face plane: the limit of the weighting is the normal of the face(s) through P.
        w1 = 1.0 if a1 == 0.0 else 0.0
        w2 = 1.0 if a2 == 0.0 else 0.0
        w3 = 1.0 if a3 == 0.0 else 0.0
        w4 = 1.0 if a4 == 0.0 else 0.0
        w5 = 1.0 if a5 == 0.0 else 0.0
        w6 = 1.0 if a6 == 0.0 else 0.0
    else:
        # Scaled by smallest^p: the same direction as eq. (27), with weights in (0, 1].
        w1 = (smallest / a1) ** p
        w2 = (smallest / a2) ** p
        w3 = (smallest / a3) ** p
        w4 = (smallest / a4) ** p
        w5 = (smallest / a5) ** p
        w6 = (smallest / a6) ** p
    ex = w1 - w2
    ey = w3 - w4
    ez = w5 - w6
    norm = math.sqrt(ex * ex + ey * ey + ez * ez)  # eq. (28)
    if norm == 0.0:
        # Only at the exact centre of a cube-like symmetry, where eta vanishes: take +z.
        return 0.0, 0.0, 1.0
    inv = 1.0 / norm
    return ex * inv, ey * inv, ez * inv


@maybe_jit
def box_contact(x, y, z, cx, cy, cz, hx, hy, hz, p):
    """``(g, nx, ny, nz)`` of an axis-aligned box (see :mod:`cablehaptics.environment.box`).

    (cx, cy, cz) is the centre, (hx, hy, hz) the half sizes [m]; p > 0 selects the weighted
    normal of eqs. (27)-(28), p = 0 the nearest face's normal.
    """
    dx = x - cx
    dy = y - cy
    dz = z - cz
    ax = dx if dx >= 0.0 else -dx
    ay = dy if dy >= 0.0 else -dy
    az = dz if dz >= 0.0 else -dz
    qx = ax - hx
    qy = ay - hy
    qz = az - hz
    ox = qx if qx > 0.0 else 0.0
    oy = qy if qy > 0.0 else 0.0
    oz = qz if qz > 0.0 else 0.0
    outside = math.sqrt(ox * ox + oy * oy + oz * oz)
    qmax = qx if qx >= qy and qx >= qz else (qy if qy >= qz else qz)
    g = outside + (qmax if qmax < 0.0 else 0.0)
    if p > 0.0:
        nx, ny, nz = weighted_normal(dx, dy, dz, hx, hy, hz, p)
        return g, nx, ny, nz
    if outside > 0.0:
        inv = 1.0 / outside
        sx = inv if dx >= 0.0 else -inv
        sy = inv if dy >= 0.0 else -inv
        sz = inv if dz >= 0.0 else -inv
        return g, ox * sx, oy * sy, oz * sz
    # Inside or on the surface: the nearest face is the one with the largest q.
    if qmax == qx:
        return g, (1.0 if dx >= 0.0 else -1.0), 0.0, 0.0
    if qmax == qy:
        return g, 0.0, (1.0 if dy >= 0.0 else -1.0), 0.0
    return g, 0.0, 0.0, (1.0 if dz >= 0.0 else -1.0)


@maybe_jit
def plane_query(data, q, op, x, y, z, ex, ey, ez):
    """The plane's query (see the module docstring); parameters ``(nx, ny, nz, offset)``."""
    nx = data[q]
    ny = data[q + 1]
    nz = data[q + 2]
    off = data[q + 3]
    if op == CONTACT:
        return plane_contact(x, y, z, nx, ny, nz, off)
    g0 = nx * x + ny * y + nz * z - off
    g1 = nx * ex + ny * ey + nz * ez - off
    if g0 > 0.0 and g1 < 0.0:
        return g0 / (g0 - g1), nx, ny, nz
    return NO_HIT, nx, ny, nz


@maybe_jit
def sphere_query(data, q, op, x, y, z, ex, ey, ez):
    """The ball's query; parameters ``(cx, cy, cz, radius)``."""
    cx = data[q]
    cy = data[q + 1]
    cz = data[q + 2]
    r = data[q + 3]
    if op == CONTACT:
        return sphere_contact(x, y, z, cx, cy, cz, r)
    t = ball_entry(x - cx, y - cy, z - cz, ex - x, ey - y, ez - z, r)
    if t > 1.0:
        return NO_HIT, 0.0, 0.0, 1.0
    hx = x + t * (ex - x) - cx
    hy = y + t * (ey - y) - cy
    hz = z + t * (ez - z) - cz
    inv = 1.0 / math.sqrt(hx * hx + hy * hy + hz * hz)
    return t, hx * inv, hy * inv, hz * inv


@maybe_jit
def ball_entry(ax, ay, az, dx, dy, dz, r):
    """First t in [0, 1] where a + t d enters the ball |p| <= r from outside (else 2) [-]."""
    c = ax * ax + ay * ay + az * az - r * r
    if not c > 0.0:
        return NO_HIT
    a = dx * dx + dy * dy + dz * dz
    b = ax * dx + ay * dy + az * dz
    if b >= 0.0 or a == 0.0:
        return NO_HIT
    disc = b * b - a * c
    if disc < 0.0:
        return NO_HIT
    t = c / (-b + math.sqrt(disc))  # the smaller root, without cancellation
    return t if t <= 1.0 else NO_HIT


@maybe_jit
def slab_entry(ax, ay, az, dx, dy, dz, hx, hy, hz):
    """Entry of a + t d into the box |p_k| <= h_k from outside: ``(t, axis, sign)`` (t > 1: none).

    ``axis`` (0, 1, 2) is the face crossed last, ``sign`` its outward normal's sign.
    """
    t0 = -math.inf
    t1 = math.inf
    axis = -1
    sign = 0.0
    for k in range(3):
        a = ax if k == 0 else (ay if k == 1 else az)
        d = dx if k == 0 else (dy if k == 1 else dz)
        h = hx if k == 0 else (hy if k == 1 else hz)
        if d == 0.0:
            if a > h or a < -h:
                return NO_HIT, -1, 0.0
            continue
        inv = 1.0 / d
        lo = (-h - a) * inv
        hi = (h - a) * inv
        s = -1.0
        if lo > hi:
            lo, hi = hi, lo
            s = 1.0
        if lo > t0:
            t0 = lo
            axis = k
            sign = s
        if hi < t1:
            t1 = hi
    if axis < 0 or t0 > t1 or t0 <= 0.0 or t0 > 1.0:
        return NO_HIT, -1, 0.0
    return t0, axis, sign


@maybe_jit
def box_query(data, q, op, x, y, z, ex, ey, ez):
    """The box's query; parameters ``(cx, cy, cz, hx, hy, hz, p)``."""
    cx = data[q]
    cy = data[q + 1]
    cz = data[q + 2]
    if op == CONTACT:
        return box_contact(
            x, y, z, cx, cy, cz, data[q + 3], data[q + 4], data[q + 5], data[q + 6]
        )
    t, axis, sign = slab_entry(
        x - cx, y - cy, z - cz, ex - x, ey - y, ez - z, data[q + 3], data[q + 4], data[q + 5]
    )
    if axis == 0:
        return t, sign, 0.0, 0.0
    if axis == 1:
        return t, 0.0, sign, 0.0
    return t, 0.0, 0.0, sign


@maybe_jit
def shape_query(kind, data, q, op, x, y, z, ex, ey, ez):
    """THE DISPATCH TABLE: the query of the shape of code ``kind``, parameters at ``data[q:]``.

    Points in the object's own frame; see the module docstring for ``op`` and the results.
    """
    if kind == PLANE:
        return plane_query(data, q, op, x, y, z, ex, ey, ez)
    if kind == SPHERE:
        return sphere_query(data, q, op, x, y, z, ex, ey, ez)
    if kind == BOX:
        return box_query(data, q, op, x, y, z, ex, ey, ez)
    if kind == CYLINDER:
        return cylinder_query(data, q, op, x, y, z, ex, ey, ez)
    if kind == CAPSULE:
        return capsule_query(data, q, op, x, y, z, ex, ey, ez)
    if kind == MESH:
        return mesh_query(data, q, op, x, y, z, ex, ey, ez)
    return (math.inf if op == CONTACT else NO_HIT), 0.0, 0.0, 1.0


@maybe_jit
def to_local(data, p, x, y, z):
    """The base-frame point (x, y, z) [m] in the frame of the pose at ``data[p:p + 12]``."""
    dx = x - data[p]
    dy = y - data[p + 1]
    dz = z - data[p + 2]
    r = p + 3
    return (
        data[r] * dx + data[r + 3] * dy + data[r + 6] * dz,
        data[r + 1] * dx + data[r + 4] * dy + data[r + 7] * dz,
        data[r + 2] * dx + data[r + 5] * dy + data[r + 8] * dz,
    )


@maybe_jit
def to_base(data, p, x, y, z):
    """The point (x, y, z) [m] of the frame of the pose at ``data[p:p + 12]`` in the base frame."""
    r = p + 3
    return (
        data[r] * x + data[r + 1] * y + data[r + 2] * z + data[p],
        data[r + 3] * x + data[r + 4] * y + data[r + 5] * z + data[p + 1],
        data[r + 6] * x + data[r + 7] * y + data[r + 8] * z + data[p + 2],
    )


@maybe_jit
def rotate(data, p, x, y, z):
    """The vector (x, y, z) of the frame of the pose at ``data[p:p + 12]`` in the base frame."""
    r = p + 3
    return (
        data[r] * x + data[r + 1] * y + data[r + 2] * z,
        data[r + 3] * x + data[r + 4] * y + data[r + 5] * z,
        data[r + 6] * x + data[r + 7] * y + data[r + 8] * z,
    )


@maybe_jit
def object_query(data, i, op, x, y, z, ex, ey, ez):
    """The query of object i of a packed scene, points and normal in the base frame.

    Objects outside the query's reach (their bounding sphere) are not evaluated: the contact is
    then ``(inf, 0, 0, 1)``, the cast :data:`NO_HIT`.
    """
    o = i * ROW
    kind = data[o + KIND]
    if kind == OTHER:
        return (math.inf if op == CONTACT else NO_HIT), 0.0, 0.0, 1.0
    posed = data[o + POSED] != 0.0
    if posed:
        x, y, z = to_local(data, o + POSE, x, y, z)
        if op == CAST:
            ex, ey, ez = to_local(data, o + POSE, ex, ey, ez)
    b = o + BOUND
    r2 = data[b + 3]
    if r2 < math.inf:
        ax = x - data[b]
        ay = y - data[b + 1]
        az = z - data[b + 2]
        if op == CONTACT:
            if ax * ax + ay * ay + az * az >= r2:
                return math.inf, 0.0, 0.0, 1.0
        elif ball_entry(ax, ay, az, ex - x, ey - y, ez - z, math.sqrt(r2)) > 1.0:
            if ax * ax + ay * ay + az * az >= r2:
                return NO_HIT, 0.0, 0.0, 1.0
    v, nx, ny, nz = shape_query(kind, data, o + PARAM, op, x, y, z, ex, ey, ez)
    if posed:
        nx, ny, nz = rotate(data, o + POSE, nx, ny, nz)
    return v, nx, ny, nz


@maybe_jit
def object_contact(data, i, x, y, z):
    """``(g, nx, ny, nz)`` of object i of a packed scene, base frame (g = inf if skipped)."""
    return object_query(data, i, CONTACT, x, y, z, x, y, z)


@maybe_jit
def scene_contact(data, n, x, y, z):
    """The summed penalty contact of the n objects of a packed scene at P = (x, y, z) [m, base].

    Objects are skipped without evaluation when P lies outside their bounding sphere.

    Returns:
        ``(fx, fy, fz, sxx, sxy, sxz, syy, syz, szz, penetration, count)``: the summed force f_c
        of eq. (25) [N]; the six entries of sum_k c_w,k n_k n_k^T of eq. (26) [N s/m]; the
        deepest penetration [m] (>= 0); the number of objects in contact.
    """
    fx = fy = fz = sxx = sxy = sxz = syy = syz = szz = depth = 0.0
    count = 0
    for i in range(n):
        g, nx, ny, nz = object_contact(data, i, x, y, z)
        if not g < 0.0:
            continue
        o = i * ROW
        k = -data[o + STIFFNESS] * g  # eq. (25): f_c = -K_c n g, g < 0
        fx += k * nx
        fy += k * ny
        fz += k * nz
        cw = data[o + DAMPING]
        wx = cw * nx  # eq. (26): c_w n n^T
        wy = cw * ny
        sxx += wx * nx
        sxy += wx * ny
        sxz += wx * nz
        syy += wy * ny
        syz += wy * nz
        szz += cw * nz * nz
        if -g > depth:
            depth = -g
        count += 1
    return fx, fy, fz, sxx, sxy, sxz, syy, syz, szz, depth, count
