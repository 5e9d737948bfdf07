"""Kernels of triangle meshes: exact closest point, signed distance and segment cast on an AABB
tree stored in flat arrays (see :mod:`.mesh` for the layout and the maths).

Written in the numba-compatible subset of :mod:`cablehaptics._jit`; jitted when numba is present.
"""

from __future__ import annotations

import math

import numpy as np

from .._jit import maybe_jit

__all__ = [
    "MESH",
    "NODE",
    "TRI",
    "closest_on_triangle",
    "mesh_cast",
    "mesh_closest",
    "mesh_query",
]

#: The mesh's code in the dispatch table.
MESH = 6.0
#: Floats per tree node: box min (3), box max (3), then ``a, b``: an inner node has children
#: a and b (node indices, b >= 1); a leaf has b < 0 and holds the -b triangles from index a.
NODE = 8
#: Floats per triangle: vertices a, b, c (9), the unit face normal (3), the edge pseudonormals of
#: ab, bc, ca (9) and the vertex pseudonormals of a, b, c (9).
TRI = 30
_STACK = 128
_NO_HIT = 2.0


@maybe_jit
def closest_on_triangle(px, py, pz, ax, ay, az, bx, by, bz, cx, cy, cz):
    """The point of triangle abc closest to p and its region (Ericson, Real-Time Collision
    Detection, 5.1.5): 0 the face, 1-3 the vertices a, b, c, 4-6 the edges ab, bc, ca.

    Returns:
        ``(qx, qy, qz, region)`` [m].
    """
    abx = bx - ax
    aby = by - ay
    abz = bz - az
    acx = cx - ax
    acy = cy - ay
    acz = cz - az
    apx = px - ax
    apy = py - ay
    apz = pz - az
    d1 = abx * apx + aby * apy + abz * apz
    d2 = acx * apx + acy * apy + acz * apz
    if d1 <= 0.0 and d2 <= 0.0:
        return ax, ay, az, 1
    bpx = px - bx
    bpy = py - by
    bpz = pz - bz
    d3 = abx * bpx + aby * bpy + abz * bpz
    d4 = acx * bpx + acy * bpy + acz * bpz
    if d3 >= 0.0 and d4 <= d3:
        return bx, by, bz, 2
    vc = d1 * d4 - d3 * d2
    if vc <= 0.0 and d1 >= 0.0 and d3 <= 0.0:
        v = d1 / (d1 - d3)
        return ax + v * abx, ay + v * aby, az + v * abz, 4
    cpx = px - cx
    cpy = py - cy
    cpz = pz - cz
    d5 = abx * cpx + aby * cpy + abz * cpz
    d6 = acx * cpx + acy * cpy + acz * cpz
    if d6 >= 0.0 and d5 <= d6:
        return cx, cy, cz, 3
    vb = d5 * d2 - d1 * d6
    if vb <= 0.0 and d2 >= 0.0 and d6 <= 0.0:
        w = d2 / (d2 - d6)
        return ax + w * acx, ay + w * acy, az + w * acz, 6
    va = d3 * d6 - d5 * d4
    if va <= 0.0 and d4 - d3 >= 0.0 and d5 - d6 >= 0.0:
        w = (d4 - d3) / ((d4 - d3) + (d5 - d6))
        return bx + w * (cx - bx), by + w * (cy - by), bz + w * (cz - bz), 5
    denom = 1.0 / (va + vb + vc)
    v = vb * denom
    w = vc * denom
    return ax + abx * v + acx * w, ay + aby * v + acy * w, az + abz * v + acz * w, 0


@maybe_jit
def _triangle_d2(data, t, x, y, z):
    qx, qy, qz, region = closest_on_triangle(
        x, y, z, data[t], data[t + 1], data[t + 2], data[t + 3], data[t + 4], data[t + 5],
        data[t + 6], data[t + 7], data[t + 8],
    )
    dx = x - qx
    dy = y - qy
    dz = z - qz
    return dx * dx + dy * dy + dz * dz, qx, qy, qz, region


@maybe_jit
def _box_d2(data, o, x, y, z):
    """Squared distance [m^2] from (x, y, z) to the box of the node at ``data[o:o + 6]``."""
    d = 0.0
    lo = data[o]
    hi = data[o + 3]
    if x < lo:
        d += (lo - x) * (lo - x)
    elif x > hi:
        d += (x - hi) * (x - hi)
    lo = data[o + 1]
    hi = data[o + 4]
    if y < lo:
        d += (lo - y) * (lo - y)
    elif y > hi:
        d += (y - hi) * (y - hi)
    lo = data[o + 2]
    hi = data[o + 5]
    if z < lo:
        d += (lo - z) * (lo - z)
    elif z > hi:
        d += (z - hi) * (z - hi)
    return d


@maybe_jit
def mesh_closest(data, base, n_nodes, n_tri, cache, x, y, z):
    """The exact closest point of a mesh to (x, y, z) (mesh frame [m]) by the AABB tree.

    The triangle of the last answer (``cache``, -1 for none) is tried first: near the last query
    it gives a tight bound, so the descent prunes almost every node.

    Returns:
        ``(d2, qx, qy, qz, region, triangle)``: the squared distance [m^2], the closest point,
        its region on the triangle (see :func:`closest_on_triangle`) and the triangle's index.
    """
    tris = base + NODE * n_nodes
    best = math.inf
    bx = by = bz = 0.0
    best_region = 0
    best_tri = -1
    if cache >= 0 and cache < n_tri:
        best, bx, by, bz, best_region = _triangle_d2(data, tris + TRI * cache, x, y, z)
        best_tri = cache
    # One scratch array: node indices (as floats) in the first half, their box distances in
    # the second.
    stack = np.empty(2 * _STACK, np.float64)
    dist = _STACK
    stack[0] = 0.0
    stack[dist] = _box_d2(data, base, x, y, z)
    sp = 1
    while sp > 0:
        sp -= 1
        if stack[dist + sp] >= best:
            continue
        o = base + NODE * int(stack[sp])
        b = data[o + 7]
        a = int(data[o + 6])
        if b < 0.0:
            for k in range(a, a + int(-b)):
                if k == best_tri:
                    continue
                d2, qx, qy, qz, region = _triangle_d2(data, tris + TRI * k, x, y, z)
                if d2 < best:
                    best = d2
                    bx = qx
                    by = qy
                    bz = qz
                    best_region = region
                    best_tri = k
            continue
        c = int(b)
        da = _box_d2(data, base + NODE * a, x, y, z)
        dc = _box_d2(data, base + NODE * c, x, y, z)
        # Push the farther child first, so that the nearer one is visited first.
        near = a
        far = c
        dn = da
        df = dc
        if dc < da:
            near = c
            far = a
            dn = dc
            df = da
        if df < best:
            stack[sp] = far
            stack[dist + sp] = df
            sp += 1
        if dn < best:
            stack[sp] = near
            stack[dist + sp] = dn
            sp += 1
    return best, bx, by, bz, best_region, best_tri


@maybe_jit
def _region_normal(data, t, region):
    if region == 0:
        k = 9
    elif region == 1:
        k = 21
    elif region == 2:
        k = 24
    elif region == 3:
        k = 27
    elif region == 4:
        k = 12
    elif region == 5:
        k = 15
    else:
        k = 18
    return data[t + k], data[t + k + 1], data[t + k + 2]


@maybe_jit
def mesh_contact(data, q, x, y, z):
    """``(g, nx, ny, nz)`` of the mesh whose parameters are at ``data[q:q + 4]`` (mesh frame).

    The sign of g is that of (p - c) . n_c with c the closest point and n_c the angle-weighted
    pseudonormal of its feature (face, edge or vertex; Baerentzen and Aanaes 2005); the normal is
    (p - c) / |p - c| outside and its opposite inside, the pseudonormal on the surface. Updates
    the cached closest triangle at ``data[q + 3]``.
    """
    base = int(data[q])
    n_tri = int(data[q + 1])
    n_nodes = int(data[q + 2])
    d2, qx, qy, qz, region, tri = mesh_closest(
        data, base, n_nodes, n_tri, int(data[q + 3]), x, y, z
    )
    data[q + 3] = tri
    t = base + NODE * n_nodes + TRI * tri
    px, py, pz = _region_normal(data, t, region)
    dx = x - qx
    dy = y - qy
    dz = z - qz
    s = dx * px + dy * py + dz * pz
    d = math.sqrt(d2)
    if d == 0.0:
        return 0.0, px, py, pz
    inv = 1.0 / d
    if s >= 0.0:
        return d, dx * inv, dy * inv, dz * inv
    return -d, -dx * inv, -dy * inv, -dz * inv


@maybe_jit
def _segment_box(data, o, x, y, z, ix, iy, iz, tmax):
    """Whether the segment x + t d, t in [0, tmax], meets the box at ``data[o:o + 6]``.

    ``(ix, iy, iz)`` = 1 / d per axis (inf for a zero component).
    """
    t0 = 0.0
    t1 = tmax
    for k in range(3):
        p = x if k == 0 else (y if k == 1 else z)
        inv = ix if k == 0 else (iy if k == 1 else iz)
        lo = data[o + k]
        hi = data[o + 3 + k]
        if math.isinf(inv):
            if p < lo or p > hi:
                return False
            continue
        a = (lo - p) * inv
        b = (hi - p) * inv
        if a > b:
            a, b = b, a
        if a > t0:
            t0 = a
        if b < t1:
            t1 = b
        if t0 > t1:
            return False
    return True


@maybe_jit
def mesh_cast(data, q, x, y, z, ex, ey, ez):
    """First t in (0, 1] at which the segment from (x, y, z) to (ex, ey, ez) crosses a triangle
    from its front (outside) side, and that face's normal (mesh frame); t = 2 if none.

    Moller-Trumbore on the triangles of the tree's leaves the segment meets; back faces (leaving
    the solid) are ignored, so a point that is inside is never kept inside.
    """
    base = int(data[q])
    n_nodes = int(data[q + 2])
    tris = base + NODE * n_nodes
    dx = ex - x
    dy = ey - y
    dz = ez - z
    ix = 1.0 / dx if dx != 0.0 else math.inf
    iy = 1.0 / dy if dy != 0.0 else math.inf
    iz = 1.0 / dz if dz != 0.0 else math.inf
    best = _NO_HIT
    nx = 0.0
    ny = 0.0
    nz = 1.0
    stack = np.empty(_STACK, np.int64)
    stack[0] = 0
    sp = 1
    while sp > 0:
        sp -= 1
        o = base + NODE * stack[sp]
        if not _segment_box(data, o, x, y, z, ix, iy, iz, min(best, 1.0)):
            continue
        b = data[o + 7]
        a = int(data[o + 6])
        if b >= 0.0:
            stack[sp] = a
            stack[sp + 1] = int(b)
            sp += 2
            continue
        for k in range(a, a + int(-b)):
            t = tris + TRI * k
            fx = data[t + 9]
            fy = data[t + 10]
            fz = data[t + 11]
            if fx * dx + fy * dy + fz * dz >= 0.0:
                continue  # a back face, or parallel
            e1x = data[t + 3] - data[t]
            e1y = data[t + 4] - data[t + 1]
            e1z = data[t + 5] - data[t + 2]
            e2x = data[t + 6] - data[t]
            e2y = data[t + 7] - data[t + 1]
            e2z = data[t + 8] - data[t + 2]
            hx = dy * e2z - dz * e2y
            hy = dz * e2x - dx * e2z
            hz = dx * e2y - dy * e2x
            det = e1x * hx + e1y * hy + e1z * hz
            if det == 0.0:
                continue
            inv = 1.0 / det
            sx = x - data[t]
            sy = y - data[t + 1]
            sz = z - data[t + 2]
            u = (sx * hx + sy * hy + sz * hz) * inv
            if u < 0.0 or u > 1.0:
                continue
            qx = sy * e1z - sz * e1y
            qy = sz * e1x - sx * e1z
            qz = sx * e1y - sy * e1x
            v = (dx * qx + dy * qy + dz * qz) * inv
            if v < 0.0 or u + v > 1.0:
                continue
            th = (e2x * qx + e2y * qy + e2z * qz) * inv
            if th >= 0.0 and th <= 1.0 and th < best:
                best = th
                nx = fx
                ny = fy
                nz = fz
    return best, nx, ny, nz


@maybe_jit
def mesh_query(data, q, op, x, y, z, ex, ey, ez):
    """The mesh's query (:func:`._kernels.shape_query`); parameters
    ``(offset, triangles, nodes, cached triangle)``."""
    if op == 0:
        return mesh_contact(data, q, x, y, z)
    return mesh_cast(data, q, x, y, z, ex, ey, ez)
