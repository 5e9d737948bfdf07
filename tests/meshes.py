"""Test meshes, without trimesh: an icosphere and a torus (the benchmark's), an L prism, a box."""

from __future__ import annotations

import numpy as np

from cablehaptics.bench.environment import icosphere, torus

__all__ = ["box", "icosphere", "l_prism", "prism", "torus"]


def prism(polygon, triangles, height):
    """Extrude a counter-clockwise polygon (with a triangulation) from z = 0 to z = height."""
    p = np.asarray(polygon, float)
    n = len(p)
    verts = np.vstack([np.column_stack([p, np.zeros(n)]), np.column_stack([p, np.full(n, height)])])
    faces = []
    for a, b, c in triangles:
        faces.append((a, c, b))  # bottom, facing -z
        faces.append((a + n, b + n, c + n))  # top
    for i in range(n):
        j = (i + 1) % n
        faces += [(i, j, j + n), (i, j + n, i + n)]
    return verts, np.array(faces, dtype=np.int64)


def l_prism(size: float = 1.0, height: float = 1.0):
    """An L-shaped prism: [0, 2]x[0, 1] union [0, 1]x[0, 2], times size; concave edges."""
    poly = np.array([(0, 0), (2, 0), (2, 1), (1, 1), (1, 2), (0, 2)], float) * size
    return prism(poly, [(0, 1, 2), (0, 2, 3), (0, 3, 4), (0, 4, 5)], height)


def box(half=(1.0, 1.0, 1.0), center=(0.0, 0.0, 0.0)):
    hx, hy, hz = half
    poly = np.array([(-hx, -hy), (hx, -hy), (hx, hy), (-hx, hy)])
    v, f = prism(poly, [(0, 1, 2), (0, 2, 3)], 2 * hz)
    v = v + np.array([0.0, 0.0, -hz]) + np.asarray(center, float)
    return v, f
