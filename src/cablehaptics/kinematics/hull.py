"""The convex hull of a few points in numpy: its facets, a containment test and its volume.

The mechanism's effective anchors b_i = a_i - r_i (m >= 4 points, at most a few dozen) bound the
controllable workspace. Their hull is found by brute force, exactly: the plane through three
points is a facet plane iff every point lies on one side of it. The O(m^4) work is trivial for
the m of a cable mechanism (m = 64, the largest accepted, is 41,664 planes) and needs no qhull,
so that summarising a workspace does not import scipy.

The facets of coplanar point sets (more than three points on one facet plane) are merged: a
facet is the set of points on its plane, and its area is that of their 2-D convex hull.
"""

from __future__ import annotations

import itertools
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray

from ..errors import ConfigurationError

__all__ = ["ConvexHull3", "convex_hull"]

#: Distance, relative to the points' extent, within which a point counts as on a plane.
_PLANE_RTOL = 1e-9


@dataclass(frozen=True)
class ConvexHull3:
    """The convex hull of a set of points spanning 3-D space.

    Attributes:
        points: The points, in their frame [m], shape (k, 3).
        normals: Outward unit normals of the facets, shape (F, 3).
        offsets: The facets' planes n . x = offset [m], shape (F,).
        facets: The indices of the points on each facet, ascending, one tuple per facet.
        tolerance: Distance [m] within which a point counts as on a facet plane.
    """

    points: NDArray[np.float64]
    normals: NDArray[np.float64]
    offsets: NDArray[np.float64]
    facets: tuple[tuple[int, ...], ...]
    tolerance: float

    def contains(self, positions: ArrayLike, *, margin: float = 0.0) -> NDArray[np.bool_]:
        """Whether each position lies inside the hull grown by ``margin`` [m] (boundary included).

        Args:
            positions: Positions in the points' frame [m], shape (..., 3).
            margin: Outward growth of every facet plane [m]; negative shrinks the hull.
        """
        p = np.asarray(positions, dtype=float)
        side = p @ self.normals.T - (self.offsets + margin)
        return np.all(side <= 0.0, axis=-1)

    @property
    def volume(self) -> float:
        """The hull's volume [m^3]: a pyramid from the centroid over every facet."""
        centre = self.points.mean(axis=0)
        total = 0.0
        for normal, offset, members in zip(self.normals, self.offsets, self.facets, strict=True):
            height = float(offset - normal @ centre)
            total += _polygon_area(self.points[list(members)], normal) * height / 3.0
        return total


def convex_hull(points: ArrayLike) -> ConvexHull3:
    """The convex hull of k >= 4 points that span 3-D space (brute force over point triples).

    Args:
        points: The points [m], shape (k, 3).

    Raises:
        ConfigurationError: Fewer than 4 points, non-finite values, or points that do not span
            3-D space (no facet found).
    """
    p = np.asarray(points, dtype=float)
    if p.ndim != 2 or p.shape[1] != 3 or p.shape[0] < 4 or not np.all(np.isfinite(p)):
        raise ConfigurationError("points", p.shape, "k >= 4 finite points, shape (k, 3) [m]")
    extent = float(np.max(p.max(axis=0) - p.min(axis=0)))
    tol = _PLANE_RTOL * max(extent, 1e-300)
    tri = np.array(list(itertools.combinations(range(len(p)), 3)), dtype=np.intp)
    normals = np.cross(p[tri[:, 1]] - p[tri[:, 0]], p[tri[:, 2]] - p[tri[:, 0]])
    norm = np.linalg.norm(normals, axis=1)
    ok = norm > _PLANE_RTOL * extent * extent
    tri, normals = tri[ok], normals[ok] / norm[ok, None]
    offsets = np.einsum("ij,ij->i", normals, p[tri[:, 0]])
    side = p @ normals.T - offsets  # (k, T): signed distance of every point to every plane
    below = np.all(side <= tol, axis=0)
    above = np.all(side >= -tol, axis=0)
    sign = np.where(below, 1.0, -1.0)
    keep = below ^ above  # both: every point on the plane (not spanning 3-D space)
    seen: dict[tuple[int, ...], int] = {}
    for t in np.flatnonzero(keep):
        members = tuple(int(i) for i in np.flatnonzero(np.abs(side[:, t]) <= tol))
        seen.setdefault(members, int(t))
    if len(seen) < 4:
        raise ConfigurationError("points", p.tolist(), "points that span 3-D space")
    order = list(seen.values())
    return ConvexHull3(
        points=p,
        normals=normals[order] * sign[order, None],
        offsets=offsets[order] * sign[order],
        facets=tuple(seen),
        tolerance=tol,
    )


def _polygon_area(points: NDArray[np.float64], normal: NDArray[np.float64]) -> float:
    """Area [m^2] of the convex hull of coplanar points, in the plane of unit normal ``normal``."""
    helper = np.eye(3)[int(np.argmin(np.abs(normal)))]
    u = np.cross(normal, helper)
    u /= np.linalg.norm(u)
    v = np.cross(normal, u)
    flat = sorted(zip((points @ u).tolist(), (points @ v).tolist(), strict=True))
    ring = _hull_2d(flat)
    return 0.5 * abs(sum(x0 * y1 - x1 * y0 for (x0, y0), (x1, y1)
                         in zip(ring, ring[1:] + ring[:1], strict=True)))


def _hull_2d(pts: list[tuple[float, float]]) -> list[tuple[float, float]]:
    """Andrew's monotone chain: the convex hull of sorted 2-D points, counter-clockwise."""

    def cross(o: tuple[float, float], a: tuple[float, float], b: tuple[float, float]) -> float:
        return (a[0] - o[0]) * (b[1] - o[1]) - (a[1] - o[1]) * (b[0] - o[0])

    lower: list[tuple[float, float]] = []
    for q in pts:
        while len(lower) >= 2 and cross(lower[-2], lower[-1], q) <= 0.0:
            lower.pop()
        lower.append(q)
    upper: list[tuple[float, float]] = []
    for q in reversed(pts):
        while len(upper) >= 2 and cross(upper[-2], upper[-1], q) <= 0.0:
            upper.pop()
        upper.append(q)
    return lower[:-1] + upper[:-1]
