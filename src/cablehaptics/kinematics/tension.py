"""Tension distribution: cable tensions in [t_min, t_max] that apply a desired force.

With the structure matrix W = -J^T (3 x m) of :class:`~cablehaptics.kinematics.Mechanism`, the
cables apply the force W t to the platform (tensions positive when the cable pulls). For a desired
force f [N, base frame] the tensions solve

    W t = f,    t_min <= t_i <= t_max    (i = 1..m).

For m > 3 the solutions form an (m - 3)-dimensional family. This module picks **the feasible
tension vector closest to the middle of the range**, t_mid = (t_min + t_max) / 2:

    minimise |t - t_mid 1|^2   subject to   W t = f,  t_min <= t <= t_max.

That choice keeps the largest margin to both limits (to slack and to motor saturation) in the
least-squares sense, is unique (a strictly convex objective on a convex set), and does not jump
between solutions as p and f change smoothly.

- **m = 4** (the paper's device): the null space of W is one-dimensional, t = t_p + lambda n with
  the minimum-norm solution t_p = W^T (W W^T)^-1 f and the null vector n of signed 3 x 3 minors of
  W. The bounds give an interval for lambda, and the objective, a 1-D quadratic, is minimised on it
  by clipping its unconstrained minimiser. Exact and fast (``method="nullspace"``).
- **Any m**: HiGHS (``scipy.optimize.linprog``) decides feasibility exactly, then SLSQP solves the
  quadratic programme from the LP's feasible point (``method="qp"``). SLSQP's subproblem is itself
  this QP with an identity Hessian, which is exact here, so it converges in a couple of iterations.

**Infeasible requests are not exceptions.** They return a result with ``feasible=False`` whose
tensions are the bounded least-squares tensions (``scipy.optimize.lsq_linear``): within the bounds,
the ones whose force comes closest to the request, with ``residual`` = |W t - f| > 0. Asking for a
force the cables cannot make is an expected outcome of workspace analysis and of a controller near
its limits, not a programming error; the caller decides whether to saturate or to stop. Malformed
input (wrong shapes, NaN, t_max <= t_min) raises :class:`~cablehaptics.errors.ConfigurationError`.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray

from ..errors import ConfigurationError
from .mechanism import Mechanism

__all__ = ["TensionDistribution", "distribute_tensions", "solve_tension_distribution"]

#: Methods accepted by :func:`distribute_tensions`.
METHODS = ("auto", "nullspace", "qp")
#: Force residual |W t - f| [N], relative to max(1, t_max), below which a request counts as met.
_FORCE_RTOL = 1e-8
#: Bound violation [N], relative to max(1, t_max), tolerated in a feasible answer.
_BOUND_RTOL = 1e-9
#: Ratio of W's smallest to largest singular value below which W counts as rank-deficient.
_RANK_RTOL = 1e-10


@dataclass(frozen=True)
class TensionDistribution:
    """The outcome of one tension-distribution request.

    Attributes:
        tensions: Cable tensions t [N], shape (m,), always within [t_min, t_max]. When
            ``feasible`` is False these are the bounded least-squares tensions, whose force comes
            closest to the request.
        feasible: Whether the tensions produce the requested force (``residual`` within
            tolerance) inside the bounds.
        method: How they were found: ``"nullspace"`` (m = 4 closed form), ``"qp"`` (LP feasibility
            plus SLSQP), ``"linprog"`` (the LP's feasible point, when SLSQP did not improve on it)
            or ``"bounded-least-squares"`` (infeasible request).
        residual: |W t - f| [N], the 2-norm of the force error; ~0 when feasible.
        force: The force the tensions apply to the platform, W t [N], base frame, shape (3,).
    """

    tensions: NDArray[np.float64]
    feasible: bool
    method: str
    residual: float
    force: NDArray[np.float64]


def distribute_tensions(
    mechanism: Mechanism,
    position: ArrayLike,
    force: ArrayLike,
    *,
    min_tension: float,
    max_tension: float,
    method: str = "auto",
) -> TensionDistribution:
    """Cable tensions that apply ``force`` to the platform at ``position``.

    Args:
        mechanism: The cable mechanism.
        position: Platform position p in the base frame [m], shape (3,).
        force: Desired force f the cables apply to the platform, base frame [N], shape (3,).
        min_tension: Lower tension bound t_min >= 0 [N].
        max_tension: Upper tension bound t_max > t_min [N].
        method: ``"auto"`` (``"nullspace"`` for m = 4 with W of full rank, else ``"qp"``),
            ``"nullspace"`` (m = 4 only) or ``"qp"``.

    Returns:
        The tensions closest to the middle of [t_min, t_max] that meet the request, or, if none
        does, the bounded least-squares tensions with ``feasible=False``.

    Raises:
        ConfigurationError: If an argument is malformed or ``method`` is not valid here.
        KinematicsError: If p lies on an effective anchor (the Jacobian is undefined).
    """
    p = _vector3("position", position, "m")
    return solve_tension_distribution(
        mechanism.structure_matrix(p),
        force,
        min_tension=min_tension,
        max_tension=max_tension,
        method=method,
    )


def solve_tension_distribution(
    structure_matrix: ArrayLike,
    force: ArrayLike,
    *,
    min_tension: float,
    max_tension: float,
    method: str = "auto",
) -> TensionDistribution:
    """Like :func:`distribute_tensions`, for a given structure matrix W [dimensionless], (3, m)."""
    w = np.asarray(structure_matrix, dtype=float)
    if w.ndim != 2 or w.shape[0] != 3 or w.shape[1] < 1 or not np.all(np.isfinite(w)):
        raise ConfigurationError(
            "structure_matrix", w.shape, "a finite 3 x m matrix W = -J^T"
        )
    f = _vector3("force", force, "N")
    lo, hi = _bounds(min_tension, max_tension)
    if method not in METHODS:
        raise ConfigurationError("method", method, f"one of {list(METHODS)}")
    m = w.shape[1]
    full_rank = _full_rank(w)
    if method == "nullspace" and (m != 4 or not full_rank):
        raise ConfigurationError(
            "method",
            method,
            f"'nullspace' needs m = 4 cables and a full-rank W (m = {m}, "
            f"full rank: {full_rank}); use 'qp' or 'auto'",
        )
    if method == "nullspace" or (method == "auto" and m == 4 and full_rank):
        t = _nullspace_m4(w, f, lo, hi)
        if t is not None:
            return _result(w, f, t, "nullspace", hi)
        return _infeasible(w, f, lo, hi)
    return _qp(w, f, lo, hi)


# ---------------------------------------------------------------------- m = 4
def _nullspace_m4(
    w: NDArray[np.float64], f: NDArray[np.float64], lo: float, hi: float
) -> NDArray[np.float64] | None:
    """Closed form for m = 4: t = t_p + lambda n, lambda clipped to its feasible interval.

    Plain floats: this is ~10x faster than small numpy calls for a 3 x 4 problem.
    Returns ``None`` when the interval is empty (the request is infeasible).
    """
    c0, c1, c2, c3 = (tuple(col) for col in w.T.tolist())
    # Null vector of a 3 x 4 matrix: n_i = (-1)^i det(W without column i) (Laplace expansion of
    # the 4 x 4 determinant with a repeated row gives W n = 0); det(a, b, c) = a . (b x c).
    n = [_det3(c1, c2, c3), -_det3(c0, c2, c3), _det3(c0, c1, c3), -_det3(c0, c1, c2)]
    norm = sum(v * v for v in n) ** 0.5
    n = [v / norm for v in n]
    # Minimum-norm solution t_p = W^T (W W^T)^-1 f, with W W^T = sum_i c_i c_i^T.
    g = [[sum(c[r] * c[k] for c in (c0, c1, c2, c3)) for k in range(3)] for r in range(3)]
    y = _solve3(g, f.tolist())
    t_p = [c[0] * y[0] + c[1] * y[1] + c[2] * y[2] for c in (c0, c1, c2, c3)]
    lam_lo, lam_hi = -np.inf, np.inf
    tol = _BOUND_RTOL * max(1.0, hi)
    for tp_i, n_i in zip(t_p, n, strict=True):
        if abs(n_i) < 1e-15:
            if tp_i < lo - tol or tp_i > hi + tol:
                return None
            continue
        a, b = (lo - tp_i) / n_i, (hi - tp_i) / n_i
        if n_i < 0:
            a, b = b, a
        lam_lo, lam_hi = max(lam_lo, a), min(lam_hi, b)
    if lam_lo > lam_hi + tol:
        return None
    mid = 0.5 * (lo + hi)
    # Unconstrained minimiser of |t_p + lam n - mid 1|^2 (|n| = 1), then clipped to the interval.
    lam = sum(n_i * (mid - tp_i) for tp_i, n_i in zip(t_p, n, strict=True))
    lam = min(max(lam, lam_lo), lam_hi) if lam_lo <= lam_hi else 0.5 * (lam_lo + lam_hi)
    return np.clip(np.array([tp_i + lam * n_i for tp_i, n_i in zip(t_p, n, strict=True)]), lo, hi)


def _det3(a: tuple[float, ...], b: tuple[float, ...], c: tuple[float, ...]) -> float:
    return (
        a[0] * (b[1] * c[2] - b[2] * c[1])
        - a[1] * (b[0] * c[2] - b[2] * c[0])
        + a[2] * (b[0] * c[1] - b[1] * c[0])
    )


def _solve3(g: list[list[float]], f: list[float]) -> list[float]:
    """Solve the 3 x 3 system g y = f by Cramer's rule."""
    cols = [tuple(g[r][k] for r in range(3)) for k in range(3)]
    det = _det3(*cols)
    f_t = tuple(f)
    return [
        _det3(f_t, cols[1], cols[2]) / det,
        _det3(cols[0], f_t, cols[2]) / det,
        _det3(cols[0], cols[1], f_t) / det,
    ]


# ---------------------------------------------------------------------- any m
def _qp(
    w: NDArray[np.float64], f: NDArray[np.float64], lo: float, hi: float
) -> TensionDistribution:
    m = w.shape[1]
    from scipy.optimize import linprog, minimize  # imported here: it costs 0.2-0.4 s

    lp = linprog(
        np.zeros(m), A_eq=w, b_eq=f, bounds=[(lo, hi)] * m, method="highs"
    )
    if lp.status != 0 or lp.x is None:
        return _infeasible(w, f, lo, hi)
    t0 = np.clip(np.asarray(lp.x, dtype=float), lo, hi)
    mid = 0.5 * (lo + hi)
    scale = max(1.0, hi)
    res = minimize(
        lambda t: 0.5 * float(np.dot(t - mid, t - mid)) / scale,
        t0,
        jac=lambda t: (t - mid) / scale,
        method="SLSQP",
        bounds=[(lo, hi)] * m,
        constraints=[{"type": "eq", "fun": lambda t: w @ t - f, "jac": lambda t: w}],
        options={"ftol": 1e-14, "maxiter": 200},
    )
    if res.x is not None:
        t = np.clip(np.asarray(res.x, dtype=float), lo, hi)
        candidate = _result(w, f, t, "qp", hi)
        if candidate.feasible:
            return candidate
    # SLSQP failed to keep the equality within tolerance: the LP point is still a valid answer.
    return _result(w, f, t0, "linprog", hi)


def _infeasible(
    w: NDArray[np.float64], f: NDArray[np.float64], lo: float, hi: float
) -> TensionDistribution:
    from scipy.optimize import lsq_linear

    ls = lsq_linear(w, f, bounds=(lo, hi), method="bvls", lsmr_tol="auto")
    t = np.clip(np.asarray(ls.x, dtype=float), lo, hi)
    # A borderline request that the exact test rejected by a hair comes back as met (the
    # residual decides ``feasible``), so the two tests cannot disagree.
    return _result(w, f, t, "bounded-least-squares", hi)


def _result(
    w: NDArray[np.float64], f: NDArray[np.float64], t: NDArray[np.float64], method: str, hi: float
) -> TensionDistribution:
    achieved = w @ t
    residual = float(np.linalg.norm(achieved - f))
    feasible = residual <= _FORCE_RTOL * max(1.0, hi)
    t.setflags(write=False)
    achieved.setflags(write=False)
    return TensionDistribution(
        tensions=t, feasible=feasible, method=method, residual=residual, force=achieved
    )


def _full_rank(w: NDArray[np.float64]) -> bool:
    """Whether W (3 x m, unit columns) has rank 3: det(W W^T) against its scale."""
    g = w @ w.T
    return bool(np.linalg.det(g) > _RANK_RTOL * np.trace(g) ** 3)


# ---------------------------------------------------------------------- input checks
def _vector3(field: str, value: ArrayLike, unit: str) -> NDArray[np.float64]:
    try:
        v = np.asarray(value, dtype=float)
    except (TypeError, ValueError) as exc:
        raise ConfigurationError(field, value, f"3 finite numbers [{unit}]") from exc
    if v.shape != (3,) or not np.all(np.isfinite(v)):
        raise ConfigurationError(field, value, f"3 finite numbers [{unit}], base frame")
    return v


def _bounds(min_tension: float, max_tension: float) -> tuple[float, float]:
    for name, value in (("min_tension", min_tension), ("max_tension", max_tension)):
        if isinstance(value, bool) or not isinstance(value, int | float | np.floating):
            raise ConfigurationError(name, value, "a finite number [N]")
        if not np.isfinite(value):
            raise ConfigurationError(name, value, "a finite number [N]")
    lo, hi = float(min_tension), float(max_tension)
    if lo < 0.0:
        raise ConfigurationError("min_tension", lo, "a non-negative tension [N] (cables pull)")
    if not hi > lo:
        raise ConfigurationError("max_tension", hi, f"a tension greater than min_tension = {lo} N")
    return lo, hi
