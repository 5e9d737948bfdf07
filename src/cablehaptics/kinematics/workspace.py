"""The wrench-feasible workspace, the dexterity (condition-number) map and a workspace summary.

At a platform position p the cables, with tensions t in [t_min, t_max]^m, can apply exactly the
forces of the **available force set**

    Z(p) = { W(p) t : t_min <= t_i <= t_max },    W = -J^T  (3 x m),

a zonotope: the Minkowski sum of the segments [t_min, t_max] w_i of the columns w_i = -u_i of W.
In 3-D its facets are known in closed form: every facet normal is perpendicular to two
non-parallel generators, so n = (w_i x w_j) / |w_i x w_j| for the pairs (i, j), with the support

    h_Z(n) = n . W t_mid 1 + (t_max - t_min) / 2 * sum_l |n . w_l|,    t_mid = (t_min + t_max) / 2,

and Z = { f : n . f <= h_Z(n) for every such +-n }. This gives exact, vectorised tests:

- a force f is available iff min over facets of h_Z(n) - n . f >= 0;
- the ball of radius R around c lies in Z iff min over facets of h_Z(n) - n . c >= R, so the
  **largest force renderable in every direction** around c is that minimum (the distance from c
  to the nearest facet: the radius of the largest ball centred at c inside the zonotope);
- a convex force set lies in Z iff its vertices do (Z is convex).

A position p is **wrench-feasible** for a force set S if S is inside Z(p). Positions where W has
rank < 3 (on the hull of the effective anchors, or on an anchor) are never feasible.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray

from ..errors import ConfigurationError
from .force_set import ForceBall, ForcePolytope, ForceSet
from .hull import convex_hull
from .mechanism import Mechanism
from .tension import _bounds

__all__ = [
    "WorkspaceMap",
    "WorkspaceSummary",
    "condition_number_map",
    "is_wrench_feasible",
    "renderable_force_radius",
    "workspace_grid",
    "workspace_map",
    "workspace_summary",
    "wrench_feasibility_margin",
]

#: Points per vectorised chunk, bounding the (points x pairs x cables) temporaries.
_CHUNK = 8192
#: A generator pair counts as parallel (no facet) below this |w_i x w_j| (unit columns).
_PARALLEL_TOL = 1e-9
#: Relative det(W W^T) below which W counts as rank-deficient.
_RANK_TOL = 1e-12
#: Slack [N], relative to max(1, t_max), allowed in feasibility tests (rounding only).
_FEASIBLE_RTOL = 1e-9
#: Least R - |c| [N], relative to max(1, t_max), for which the summary skips the cells outside
#: the hull (their margin is at most |c| - R; the slack covers rounding in the margins).
_PREFILTER_RTOL = 1e-6


# ---------------------------------------------------------------------- facets of Z(p)
def _facets(
    mechanism: Mechanism, p: NDArray[np.float64], lo: float, hi: float
) -> tuple[NDArray[np.float64], NDArray[np.float64], NDArray[np.float64], NDArray[np.bool_]]:
    """Facet normals and supports of Z at positions p (N, 3).

    Returns:
        ``(normals, upper, lower, full_rank)``: unit normals (N, P, 3) of the pairs (i < j),
        supports h_Z(n) (N, P) and h_Z(-n) (N, P) (+inf for parallel pairs), and whether W has
        rank 3 (N,).
    """
    v = p[:, None, :] - mechanism.effective_anchors[None, :, :]  # (N, m, 3), anchor -> platform
    rho = np.sqrt(np.einsum("nij,nij->ni", v, v))
    with np.errstate(invalid="ignore", divide="ignore"):
        w = -v / rho[..., None]  # columns of W = -J^T as rows: (N, m, 3)
    m = w.shape[1]
    i, j = np.triu_indices(m, k=1)
    normals = np.cross(w[:, i, :], w[:, j, :])  # (N, P, 3)
    norm = np.linalg.norm(normals, axis=-1)
    parallel = ~(norm > _PARALLEL_TOL)
    with np.errstate(invalid="ignore", divide="ignore"):
        normals = normals / norm[..., None]
    normals[parallel] = 0.0
    mid, half = 0.5 * (lo + hi), 0.5 * (hi - lo)
    centre = mid * w.sum(axis=1)  # W t_mid 1, (N, 3)
    proj = np.abs(np.einsum("npk,nmk->npm", normals, w)).sum(axis=-1)  # sum_l |n . w_l|
    nc = np.einsum("npk,nk->np", normals, centre)
    upper = nc + half * proj  # h_Z(n)
    lower = -nc + half * proj  # h_Z(-n)
    upper[parallel] = np.inf
    lower[parallel] = np.inf
    g = np.einsum("nmi,nmj->nij", w, w)
    scale = np.einsum("nii->n", g)
    with np.errstate(invalid="ignore"):
        full_rank = np.linalg.det(np.nan_to_num(g)) > _RANK_TOL * scale**3
    full_rank &= np.all(np.isfinite(rho) & (rho > 0), axis=1)
    return normals, upper, lower, full_rank


def _margin_chunk(
    mechanism: Mechanism, p: NDArray[np.float64], force_set: ForceSet, lo: float, hi: float
) -> NDArray[np.float64]:
    normals, upper, lower, full_rank = _facets(mechanism, p, lo, hi)
    if isinstance(force_set, ForceBall):
        nc = normals @ force_set.center  # (N, P)
        slack = np.minimum(upper - nc, lower + nc)
        margin = slack.min(axis=1) - force_set.radius
    else:
        nf = np.einsum("npk,vk->npv", normals, force_set.vertices)  # (N, P, V)
        slack = np.minimum(upper[..., None] - nf, lower[..., None] + nf)
        margin = slack.min(axis=(1, 2))
    margin[~full_rank] = -np.inf
    return margin


def wrench_feasibility_margin(
    mechanism: Mechanism,
    position: ArrayLike,
    force_set: ForceSet,
    *,
    min_tension: float,
    max_tension: float,
) -> NDArray[np.float64] | float:
    """How far inside the available force set Z(p) the force set lies [N]; >= 0 iff feasible.

    For a :class:`ForceBall` it is the distance from the ball to the nearest facet of Z (negative
    if it sticks out); for a :class:`ForcePolytope`, the least facet slack over its vertices.
    ``-inf`` where W has rank < 3.

    Args:
        mechanism: The cable mechanism.
        position: Platform position(s) p in the base frame [m], shape (3,) or (..., 3).
        force_set: Forces the cables must apply to the platform [N, base frame].
        min_tension: Lower tension bound t_min >= 0 [N].
        max_tension: Upper tension bound t_max > t_min [N].

    Returns:
        The margin [N], a float for one position or an array of shape (...).
    """
    lo, hi = _bounds(min_tension, max_tension)
    if not isinstance(force_set, ForceBall | ForcePolytope):
        raise ConfigurationError(
            "force_set", type(force_set).__name__, "a ForceBall or a ForcePolytope"
        )
    p = _positions(position)
    flat = p.reshape(-1, 3)
    out = np.empty(len(flat))
    for start in range(0, len(flat), _CHUNK):
        out[start : start + _CHUNK] = _margin_chunk(
            mechanism, flat[start : start + _CHUNK], force_set, lo, hi
        )
    out = out.reshape(p.shape[:-1])
    return float(out) if out.ndim == 0 else out


def is_wrench_feasible(
    mechanism: Mechanism,
    position: ArrayLike,
    force_set: ForceSet,
    *,
    min_tension: float,
    max_tension: float,
) -> NDArray[np.bool_] | bool:
    """Whether the cables can apply every force of ``force_set`` at p within the tension bounds.

    Exact (facets of the available-force zonotope). For a convex set given by its vertices only
    the vertices are checked, which suffices because the available force set is convex.

    Args:
        mechanism: The cable mechanism.
        position: Platform position(s) p in the base frame [m], shape (3,) or (..., 3).
        force_set: Forces the cables must apply to the platform [N, base frame].
        min_tension: Lower tension bound t_min >= 0 [N].
        max_tension: Upper tension bound t_max > t_min [N].

    Returns:
        A bool for one position, or a bool array of shape (...).
    """
    margin = wrench_feasibility_margin(
        mechanism, position, force_set, min_tension=min_tension, max_tension=max_tension
    )
    tol = -_FEASIBLE_RTOL * max(1.0, float(max_tension))
    ok = np.asarray(margin) >= tol
    return bool(ok) if ok.ndim == 0 else ok


def renderable_force_radius(
    mechanism: Mechanism,
    position: ArrayLike,
    *,
    min_tension: float,
    max_tension: float,
    center: ArrayLike = (0.0, 0.0, 0.0),
) -> NDArray[np.float64] | float:
    """The largest force the cables can apply in every direction around ``center`` [N].

    This is the radius of the largest ball centred at ``center`` inside the available force set
    Z(p): the distance from ``center`` to the nearest facet of the zonotope; 0 if ``center``
    itself is not available (or W has rank < 3).

    Args:
        mechanism: The cable mechanism.
        position: Platform position(s) p in the base frame [m], shape (3,) or (..., 3).
        min_tension: Lower tension bound t_min >= 0 [N].
        max_tension: Upper tension bound t_max > t_min [N].
        center: Centre of the ball, base frame [N], for example (0, 0, m g) to hold a mass m.
    """
    margin = wrench_feasibility_margin(
        mechanism,
        position,
        ForceBall(0.0, center),
        min_tension=min_tension,
        max_tension=max_tension,
    )
    out = np.maximum(np.asarray(margin, dtype=float), 0.0)
    return float(out) if out.ndim == 0 else out


# ---------------------------------------------------------------------- maps over a grid
def workspace_grid(
    mechanism: Mechanism, resolution: float = 0.05, bounds: ArrayLike | None = None
) -> tuple[NDArray[np.float64], NDArray[np.float64], NDArray[np.float64]]:
    """Cell centres of a regular grid, along x, y and z of the base frame [m].

    Args:
        mechanism: The cable mechanism; without ``bounds`` the grid covers the bounding box of its
            effective anchors a_i - r_i, outside of which no position is feasible.
        resolution: Cell size [m], > 0.
        bounds: ``[[x_min, y_min, z_min], [x_max, y_max, z_max]]`` in the base frame [m].

    Returns:
        ``(x, y, z)``: 1-D arrays of cell-centre coordinates [m].
    """
    if isinstance(resolution, bool) or not isinstance(resolution, int | float | np.floating):
        raise ConfigurationError("resolution", resolution, "a positive cell size [m]")
    if not math.isfinite(resolution) or not resolution > 0:
        raise ConfigurationError("resolution", resolution, "a positive cell size [m]")
    if bounds is None:
        b = mechanism.effective_anchors
        box = np.array([b.min(axis=0), b.max(axis=0)])
    else:
        try:
            box = np.array(bounds, dtype=float)
        except (TypeError, ValueError) as exc:
            raise ConfigurationError(
                "bounds", bounds, "[[x_min, y_min, z_min], [x_max, y_max, z_max]] [m]"
            ) from exc
        if box.shape != (2, 3) or not np.all(np.isfinite(box)) or np.any(box[1] <= box[0]):
            raise ConfigurationError(
                "bounds", bounds, "[[x_min, y_min, z_min], [x_max, y_max, z_max]] [m], max > min"
            )
    counts = np.maximum(np.ceil((box[1] - box[0]) / resolution - 1e-9).astype(int), 1)
    if int(np.prod(counts)) > 50_000_000:
        raise ConfigurationError(
            "resolution", resolution, f"a coarser cell size: {counts.tolist()} cells are too many"
        )
    axes = [box[0, k] + resolution * (np.arange(counts[k]) + 0.5) for k in range(3)]
    return axes[0], axes[1], axes[2]


def _grid_points(axes: tuple[NDArray[np.float64], ...]) -> NDArray[np.float64]:
    return np.stack(np.meshgrid(*axes, indexing="ij"), axis=-1)


def condition_number_map(
    mechanism: Mechanism, axes: tuple[ArrayLike, ArrayLike, ArrayLike]
) -> NDArray[np.float64]:
    """The Jacobian's 2-norm condition number (dexterity) on a grid, NaN outside the workspace.

    Args:
        mechanism: The cable mechanism.
        axes: ``(x, y, z)`` grid coordinates in the base frame [m], as from
            :func:`workspace_grid`.

    Returns:
        Condition numbers of J, shape (len(x), len(y), len(z)); NaN where p is not strictly
        inside the hull of the effective anchors (not controllable there) or J is undefined.
    """
    pts = _grid_points(tuple(np.asarray(a, dtype=float) for a in axes))
    flat = pts.reshape(-1, 3)
    out = np.full(len(flat), np.nan)
    inside = np.asarray(mechanism.contains(flat), dtype=bool)
    out[inside] = _condition_numbers(mechanism, flat[inside])
    return out.reshape(pts.shape[:-1])


def _condition_numbers(mechanism: Mechanism, p: NDArray[np.float64]) -> NDArray[np.float64]:
    """Condition numbers of J at positions p (N, 3) [m], base frame; NaN on an anchor."""
    out = np.full(len(p), np.nan)
    v = p[:, None, :] - mechanism.effective_anchors[None, :, :]
    rho = np.linalg.norm(v, axis=-1)
    ok = np.all(rho > 0, axis=1)
    if np.any(ok):
        s = np.linalg.svd(v[ok] / rho[ok][..., None], compute_uv=False)
        out[ok] = s[:, 0] / s[:, -1]
    return out


@dataclass(frozen=True)
class WorkspaceMap:
    """Wrench feasibility, force margin and dexterity on a regular grid.

    Attributes:
        axes: ``(x, y, z)`` cell-centre coordinates in the base frame [m].
        resolution: Cell size [m].
        force_set: The force set tested [N, base frame].
        feasible: Whether each cell centre is wrench-feasible, shape (nx, ny, nz).
        margin: :func:`wrench_feasibility_margin` at each cell [N], shape (nx, ny, nz) (-inf where
            W is rank-deficient).
        condition_number: Condition number of J at each cell, NaN outside the hull of the
            effective anchors, shape (nx, ny, nz).
    """

    axes: tuple[NDArray[np.float64], NDArray[np.float64], NDArray[np.float64]]
    resolution: float
    force_set: ForceSet
    feasible: NDArray[np.bool_]
    margin: NDArray[np.float64]
    condition_number: NDArray[np.float64]

    @property
    def points(self) -> NDArray[np.float64]:
        """Cell centres in the base frame [m], shape (nx, ny, nz, 3)."""
        return _grid_points(self.axes)

    @property
    def cell_volume(self) -> float:
        """Volume of one cell [m^3]."""
        return self.resolution**3

    @property
    def volume(self) -> float:
        """Volume of the wrench-feasible workspace [m^3]: feasible cells times the cell volume."""
        return float(np.count_nonzero(self.feasible)) * self.cell_volume


def workspace_map(
    mechanism: Mechanism,
    force_set: ForceSet,
    *,
    min_tension: float,
    max_tension: float,
    resolution: float = 0.05,
    bounds: ArrayLike | None = None,
) -> WorkspaceMap:
    """Evaluate wrench feasibility and dexterity on a grid (vectorised).

    Args:
        mechanism: The cable mechanism.
        force_set: Forces the cables must apply to the platform [N, base frame].
        min_tension: Lower tension bound t_min >= 0 [N].
        max_tension: Upper tension bound t_max > t_min [N].
        resolution: Cell size [m].
        bounds: Grid box in the base frame [m]; default the effective anchors' bounding box.
    """
    axes = workspace_grid(mechanism, resolution, bounds)
    pts = _grid_points(axes)
    margin = np.asarray(
        wrench_feasibility_margin(
            mechanism, pts, force_set, min_tension=min_tension, max_tension=max_tension
        )
    )
    margin.setflags(write=False)
    tol = -_FEASIBLE_RTOL * max(1.0, float(max_tension))
    feasible = margin >= tol
    cond = condition_number_map(mechanism, axes)
    return WorkspaceMap(
        axes=axes,
        resolution=float(resolution),
        force_set=force_set,
        feasible=feasible,
        margin=margin,
        condition_number=cond,
    )


# ---------------------------------------------------------------------- summary
@dataclass(frozen=True)
class WorkspaceSummary:
    """Headline numbers of a mechanism's workspace.

    Attributes:
        center: The workspace centre used below: the anchors' centroid, base frame [m], (3,).
        hull_volume: Volume of the convex hull of the effective anchors a_i - r_i [m^3], the
            controllable workspace of cables that only pull (no force requirement).
        feasible_volume: Volume of the wrench-feasible workspace for ``force_set`` [m^3],
            estimated on the grid (feasible cells times the cell volume).
        condition_number_min: Least condition number of J over the feasible cells; NaN if none.
        condition_number_max: Largest condition number of J over the feasible cells; NaN if none.
        condition_number_center: Condition number of J at ``center``.
        max_force_center: Largest force renderable in every direction at ``center`` [N]: the
            radius of the largest ball of forces around the force set's centre (for example the
            weight it holds) that the cables produce within [t_min, t_max]; 0 if none.
        force_set: The force set of the feasibility test [N, base frame].
        min_tension: t_min [N].
        max_tension: t_max [N].
        resolution: Grid cell size [m].
    """

    center: NDArray[np.float64]
    hull_volume: float
    feasible_volume: float
    condition_number_min: float
    condition_number_max: float
    condition_number_center: float
    max_force_center: float
    force_set: ForceSet
    min_tension: float
    max_tension: float
    resolution: float


def workspace_summary(
    mechanism: Mechanism,
    force_set: ForceSet,
    *,
    min_tension: float,
    max_tension: float,
    resolution: float = 0.05,
) -> WorkspaceSummary:
    """Volume, dexterity range and renderable force of a mechanism's workspace.

    Args:
        mechanism: The cable mechanism.
        force_set: Forces the cables must apply to the platform [N, base frame], for example
            ``ForceBall.holding(mass, radius)``.
        min_tension: Lower tension bound t_min >= 0 [N].
        max_tension: Upper tension bound t_max > t_min [N].
        resolution: Grid cell size for the volume and the condition-number range [m].
    """
    # The numbers of workspace_map's cells, computed only where they are needed, in numpy alone
    # (no scipy, no numba): the same cells, margins and condition numbers as the map's.
    hull = convex_hull(mechanism.effective_anchors)
    pts = _grid_points(workspace_grid(mechanism, resolution)).reshape(-1, 3)
    tol = -_FEASIBLE_RTOL * max(1.0, float(max_tension))
    ball = isinstance(force_set, ForceBall)
    # A cell on or outside the hull of the effective anchors has a separating direction n with
    # n . w_i <= 0 for every cable, so h_Z(n) <= t_min sum(n . w_i) <= 0, and since the largest
    # ball around c inside Z(p) reaches at most h_Z(n) - n . c <= |c| along n, its margin is at
    # most |c| - R. When the ball is larger than its centre's distance from zero, such a cell is
    # infeasible, and so is every cell the (slightly grown) hull leaves out.
    outside_infeasible = ball and force_set.radius - float(np.linalg.norm(force_set.center)) > (
        _PREFILTER_RTOL * max(1.0, float(max_tension))
    )
    if outside_infeasible:
        pts = pts[hull.contains(pts, margin=hull.tolerance)]
    margin = np.asarray(
        wrench_feasibility_margin(
            mechanism, pts, force_set, min_tension=min_tension, max_tension=max_tension
        )
    ).reshape(-1)
    feasible = pts[margin >= tol]
    if not outside_infeasible and len(feasible):
        # workspace_map's condition number is NaN outside the hull (Mechanism.contains).
        feasible = feasible[np.asarray(mechanism.contains(feasible), dtype=bool).reshape(-1)]
    cond = _condition_numbers(mechanism, feasible)
    cond = cond[np.isfinite(cond)]
    center = mechanism.center
    return WorkspaceSummary(
        center=center,
        hull_volume=hull.volume,
        feasible_volume=float(np.count_nonzero(margin >= tol)) * float(resolution) ** 3,
        condition_number_min=float(cond.min()) if cond.size else math.nan,
        condition_number_max=float(cond.max()) if cond.size else math.nan,
        condition_number_center=float(_condition_numbers(mechanism, center[None])[0]),
        max_force_center=float(
            renderable_force_radius(
                mechanism,
                center,
                min_tension=min_tension,
                max_tension=max_tension,
                center=force_set.center,
            )
        ),
        force_set=force_set,
        min_tension=float(min_tension),
        max_tension=float(max_tension),
        resolution=float(resolution),
    )


# ---------------------------------------------------------------------- input checks
def _positions(position: ArrayLike) -> NDArray[np.float64]:
    try:
        p = np.asarray(position, dtype=float)
    except (TypeError, ValueError) as exc:
        raise ConfigurationError("position", position, "an array of shape (..., 3) [m]") from exc
    if p.ndim == 0 or p.shape[-1] != 3:
        raise ConfigurationError("position", p.shape, "an array of shape (..., 3) [m]")
    if not np.all(np.isfinite(p)):
        raise ConfigurationError("position", "non-finite values", "finite coordinates [m]")
    return p

