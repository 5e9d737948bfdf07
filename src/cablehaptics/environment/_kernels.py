"""The contact math of the shapes and scenes as kernels: the one implementation (Section IV-B).

Each function is written in the numba-compatible subset of :mod:`cablehaptics._jit` (floats,
ints, a flat float buffer): jitted when numba is present, plain Python otherwise. The shapes'
``contact_floats`` and the scene's ``contact_floats`` call them, and so does the controller's
step kernel, so there is exactly one implementation of eqs. (25)-(28).

Packed scene. A scene is a flat float buffer of :data:`ROW` floats per object:

- ``[KIND]``: :data:`PLANE`, :data:`SPHERE`, :data:`BOX`, or :data:`OTHER` (a user's own shape,
  evaluated in Python by the scene, skipped here);
- ``[STIFFNESS]``, ``[DAMPING]``: K_c [N/m] and c_w [N s/m];
- ``[BOUND:BOUND + 4]``: the bounding sphere's centre [m, base frame] and its squared radius
  [m^2] (``inf`` for unbounded objects): outside it g > 0 and the object is skipped;
- ``[PARAM:]``: plane ``(nx, ny, nz, offset)`` with g = n . p - offset; sphere
  ``(cx, cy, cz, radius)``; box ``(cx, cy, cz, hx, hy, hz, p)`` with the half sizes h and the
  edge exponent p of eq. (27) (0 for the nearest-face normal).
"""

from __future__ import annotations

import math

from .._jit import maybe_jit

__all__ = [
    "BOX",
    "OTHER",
    "PLANE",
    "ROW",
    "SPHERE",
    "box_contact",
    "plane_contact",
    "scene_contact",
    "sphere_contact",
]

PLANE = 0.0
SPHERE = 1.0
BOX = 2.0
OTHER = 3.0
#: Floats per object in a packed scene.
ROW = 14
KIND = 0
STIFFNESS = 1
DAMPING = 2
BOUND = 3
PARAM = 7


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
def object_contact(data, i, x, y, z):
    """``(g, nx, ny, nz)`` of object i of a packed scene (g = inf for :data:`OTHER`)."""
    o = i * ROW
    kind = data[o + KIND]
    q = o + PARAM
    if kind == PLANE:
        return plane_contact(x, y, z, data[q], data[q + 1], data[q + 2], data[q + 3])
    if kind == SPHERE:
        return sphere_contact(x, y, z, data[q], data[q + 1], data[q + 2], data[q + 3])
    if kind == BOX:
        return box_contact(
            x, y, z, data[q], data[q + 1], data[q + 2], data[q + 3], data[q + 4], data[q + 5],
            data[q + 6],
        )
    return math.inf, 0.0, 0.0, 1.0


@maybe_jit
def scene_contact(data, n, x, y, z):
    """The summed contact of the n objects of a packed scene at P = (x, y, z) [m, base frame].

    Objects are skipped without evaluation when P lies outside their bounding sphere.

    Returns:
        ``(fx, fy, fz, sxx, sxy, sxz, syy, syz, szz, penetration, count)``: the summed force f_c
        of eq. (25) [N]; the six entries of sum_k c_w,k n_k n_k^T of eq. (26) [N s/m]; the
        deepest penetration [m] (>= 0); the number of objects in contact.
    """
    fx = fy = fz = sxx = sxy = sxz = syy = syz = szz = depth = 0.0
    count = 0
    for i in range(n):
        o = i * ROW
        b = o + BOUND
        ex = x - data[b]
        ey = y - data[b + 1]
        ez = z - data[b + 2]
        if ex * ex + ey * ey + ez * ez >= data[b + 3]:
            continue
        g, nx, ny, nz = object_contact(data, i, x, y, z)
        if not g < 0.0:
            continue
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
