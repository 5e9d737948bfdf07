"""Diagnostics of a calibration: the condition number of H and the outlier poses (Section III)."""

from __future__ import annotations

import math
from collections.abc import Callable

import numpy as np
from numpy.typing import NDArray

from .problem import CalibrationProblem
from .schur import block_terms, vector_dot, vector_norm

__all__ = [
    "DENSE_CONDITION_LIMIT",
    "LANCZOS_TOL",
    "chi2_isf",
    "chi2_sf",
    "jacobian_condition_number",
    "largest_eigenvalue",
    "outlier_poses",
]

#: Largest number of entries of H for which its condition number is taken from a dense SVD.
DENSE_CONDITION_LIMIT = 2_000_000


def jacobian_condition_number(
    problem: CalibrationProblem,
    x: NDArray[np.float64],
    *,
    kernels: str = "numpy",
    blocks=None,
    terms=None,
    normal_equations=None,
) -> float:
    """2-norm condition number of the gauge-reduced Jacobian H at x (eqs. 13-14), unweighted.

    H has n m rows and 4m + 3n - 6 columns (the six prescribed anchor components removed, which
    is what makes H full-rank), and the raw units of the residual: the paper reports about 1e3 for
    the squared residual with n > 15. For small problems (``n m (4m + 3n - 6) <=``
    :data:`DENSE_CONDITION_LIMIT`) it is the ratio of the extreme singular values of the dense H.
    For larger ones it is sqrt(lambda_max / lambda_min) of H^T H, both eigenvalues found by
    Lanczos (:func:`largest_eigenvalue`, numpy only): lambda_max on H^T H applied through its
    blocks (V, W_j, U_j), and 1 / lambda_min as the largest eigenvalue of (H^T H)^-1 applied
    through the pose-eliminated solver, so no n-sized factorisation is formed.

    ``kernels`` chooses the implementation of the per-pose algebra (``"numpy"`` or
    ``"compiled"``). A caller that has them at x may pass ``blocks`` (from
    :func:`~cablehaptics.calibration.schur.block_terms`), their ``terms`` (e, g, c) and the
    unweighted ``normal_equations``, which are then not formed again.
    """
    if blocks is None:
        blocks = block_terms(problem, kernels)
    e, g, c = blocks.terms(x) if terms is None else terms
    rows, cols = problem.n_poses * problem.n_cables, problem.n_parameters
    if rows * cols <= DENSE_CONDITION_LIMIT:
        h = problem.dense_jacobian_from_terms(blocks.pose_major_g(g), blocks.pose_major(c))
        s = np.linalg.svd(h, compute_uv=False)
        return float(s[0] / s[-1]) if s[-1] > 0 else float("inf")
    ne = blocks.normal_equations(e, g, c) if normal_equations is None else normal_equations
    G, n = ne.n_geometry, problem.n_poses
    normal = ne.matvec  # H^T H v through its blocks, without H

    def inverse(v: NDArray[np.float64]) -> NDArray[np.float64]:
        xg, xp = ne.solve(v[:G], v[G:].reshape(n, 3))
        return np.concatenate([xg, xp.ravel()])

    v0 = np.ones(cols)
    big = largest_eigenvalue(normal, v0)
    inv_big = largest_eigenvalue(inverse, v0)
    return float(np.sqrt(big * inv_big))


#: Relative residual |A q - theta q| / theta of the Ritz pair at which :func:`largest_eigenvalue`
#: stops; the eigenvalue's own error is of the order of its square (times the spectral gap's
#: inverse), far below what the condition number is reported to.
LANCZOS_TOL = 1e-6


def largest_eigenvalue(
    matvec: Callable[[NDArray[np.float64]], NDArray[np.float64]],
    v0: NDArray[np.float64],
    *,
    tol: float = LANCZOS_TOL,
    max_iterations: int = 100,
) -> float:
    """The largest eigenvalue of a symmetric positive semi-definite operator, by Lanczos.

    The three-term Lanczos recurrence from ``v0``, without reorthogonalisation against the
    whole basis: the loss of orthogonality in floating point only makes converged Ritz values
    reappear as copies and leaves the largest one as accurate (Paige), so only two vectors are
    kept. The Ritz values are those of the tridiagonal matrix; the iteration stops when the top
    Ritz pair's residual |beta_k s_k| falls below ``tol`` times its value, or when the Krylov
    space is exhausted.

    Args:
        matvec: v -> A v for vectors of the length of ``v0``.
        v0: Starting vector, not orthogonal to the top eigenvector.
        tol: Relative residual of the top Ritz pair to stop at.
        max_iterations: Largest Krylov dimension.
    """
    q = np.asarray(v0, dtype=float) / vector_norm(np.asarray(v0, dtype=float))
    previous = np.zeros_like(q)
    alpha: list[float] = []
    beta: list[float] = []
    theta = 0.0
    for _ in range(min(max_iterations, len(q))):
        w = matvec(q)
        a = vector_dot(w, q)
        w -= a * q
        if beta:
            w -= beta[-1] * previous
        a_fix = vector_dot(w, q)  # one local reorthogonalisation against q
        w -= a_fix * q
        alpha.append(a + a_fix)
        b = vector_norm(w)
        t = np.diag(alpha) + np.diag(beta, 1) + np.diag(beta, -1)
        values, vectors = np.linalg.eigh(t)
        theta = float(values[-1])
        if b * abs(float(vectors[-1, -1])) <= tol * abs(theta) or b <= 1e-300:
            break
        beta.append(b)
        previous, q = q, w / b
    return theta


def outlier_poses(
    length_residuals: NDArray[np.float64], *, probability: float = 0.01
) -> NDArray[np.int64]:
    """Poses whose length residuals are outliers.

    Each pose's statistic is s_j = sum_i e_ij^2 [m^2]. For Gaussian noise of standard deviation
    sigma, s_j / sigma^2 is about chi-square with m - 3 degrees of freedom (m residuals, 3 pose
    unknowns). sigma^2 is estimated robustly, as median(s_j) over the chi-square median, and a
    pose is an outlier when s_j / sigma^2 exceeds the chi-square quantile 1 - probability / n
    (a Bonferroni bound: about ``probability`` false alarms per calibration).

    Args:
        length_residuals: Residuals [m], shape (n, m).
        probability: Family-wise false-alarm probability.

    Returns:
        Indices of the outlier poses, ascending.
    """
    n, m = length_residuals.shape
    dof = max(m - 3, 1)
    s = np.einsum("nm,nm->n", length_residuals, length_residuals)
    scale = float(np.median(s)) / chi2_isf(0.5, dof)
    if not scale > 0.0:
        return np.zeros(0, dtype=np.int64)
    threshold = chi2_isf(probability / n, dof)
    return np.flatnonzero(s / scale > threshold).astype(np.int64)


def chi2_sf(x: float, dof: int) -> float:
    """Survival function of the chi-square distribution with ``dof`` >= 1 degrees of freedom.

    Q(k/2, x/2), the regularised upper incomplete gamma function at an integer or half-integer
    k/2, in closed form: e^-y sum_{j<a} y^j / j! for an integer a = k/2, and
    erfc(sqrt y) + e^-y sum_{j<a-1/2} y^(j+1/2) / Gamma(j + 3/2) for a half-integer, y = x/2.
    Computed as the upper tail directly, so small tail probabilities keep their digits.
    """
    if dof < 1 or int(dof) != dof:
        raise ValueError(f"dof = {dof!r}: expected an integer >= 1")
    if not x > 0.0:
        return 1.0
    y = 0.5 * x
    if dof % 2 == 0:
        total, term = 0.0, 1.0
        for j in range(dof // 2):
            if j:
                term *= y / j
            total += term
        return min(1.0, math.exp(-y) * total)
    total = math.erfc(math.sqrt(y))
    term = math.sqrt(y) / math.gamma(1.5)  # y^(1/2) / Gamma(3/2)
    for j in range((dof - 1) // 2):
        if j:
            term *= y / (j + 0.5)
        total += math.exp(-y) * term
    return min(1.0, total)


def chi2_isf(q: float, dof: int) -> float:
    """The x with :func:`chi2_sf` (x, dof) = q, for 0 < q < 1 (the upper-tail quantile).

    Bisection on log Q bracketed from [0, 1], then Newton steps on log Q - log q with
    d Q / dx = -x^(k/2 - 1) e^(-x/2) / (2^(k/2) Gamma(k/2)), to a relative 1e-15.
    """
    if not 0.0 < q < 1.0:
        raise ValueError(f"q = {q!r}: expected a probability strictly between 0 and 1")
    lo, hi = 0.0, 1.0
    while chi2_sf(hi, dof) > q:
        lo, hi = hi, 2.0 * hi
    target = math.log(q)
    for _ in range(200):  # bisection to a few digits, then Newton
        mid = 0.5 * (lo + hi)
        if chi2_sf(mid, dof) > q:
            lo = mid
        else:
            hi = mid
        if hi - lo <= 1e-3 * hi:
            break
    x = 0.5 * (lo + hi)
    half = 0.5 * dof
    log_norm = half * math.log(2.0) + math.lgamma(half)
    for _ in range(50):
        sf = chi2_sf(x, dof)
        log_density = (half - 1.0) * math.log(x) - 0.5 * x - log_norm
        step = (math.log(sf) - target) * sf / math.exp(log_density)  # Newton on log Q
        x_new = min(max(x + step, lo), hi)
        if abs(x_new - x) <= 1e-15 * x:
            return x_new
        x = x_new
    return x
