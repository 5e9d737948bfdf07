"""Uncertainty of the identified geometry: covariance, standard deviations, the Cramer-Rao bound.

Noise model: the measured length changes Delta rho_ij carry independent errors of standard
deviation sigma [m]. The covariance of the estimated parameters is the sandwich

    C = A^-1 H^T Q Sigma Q H A^-1,   A = H^T Q H,

with H the gauge-reduced Jacobian of the minimised residual, Q the robust-loss weights (identity
for the linear loss) and Sigma = diag(var u_ij) the residual variances the noise model implies:
sigma^2 for the ``"length"`` residual and (2 (Delta rho_ij + rho_i0))^2 sigma^2 for the
``"squared"`` residual of eq. (9). For the length residual with the linear loss C reduces to the
familiar sigma^2 (H^T H)^-1, whose geometry block at the true parameters is the Cramer-Rao bound.

Only the geometry block is formed: its G = 4m - 6 columns of A^-1 come from the pose-eliminated
solver (:class:`~cablehaptics.calibration.schur.ReducedNormalEquations`), so nothing of size n^2
is ever built.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike, NDArray

from .gauge import Gauge
from .problem import CalibrationProblem
from .schur import block_terms, inverse_3x3

__all__ = ["covariance_from_blocks", "cramer_rao_covariance", "geometry_covariance",
           "geometry_std"]


def geometry_covariance(
    problem: CalibrationProblem,
    x: NDArray[np.float64],
    noise_std: float,
    weights: NDArray[np.float64] | None = None,
    *,
    kernels: str = "numpy",
) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """Covariance of the free geometry parameters, and the pose standard deviations.

    Args:
        problem: The calibration problem.
        x: Parameter vector at which to evaluate (the solution, or the truth for the bound).
        noise_std: Standard deviation sigma of the length-measurement noise [m].
        weights: Robust-loss weights Q, shape (n, m), or ``None``.
        kernels: The implementation of the per-pose algebra (``"numpy"`` or ``"compiled"``).

    Returns:
        ``(covariance (G, G), position_std (n, 3))``; G = 4m - 6, geometry in the order of x.
        The pose standard deviations use the classical sigma_u^2 diag(A^-1) with sigma_u the
        RMS residual standard deviation the noise model implies.
    """
    blocks = block_terms(problem, kernels)
    e, g, c = blocks.terms(x)
    ne = blocks.normal_equations(e, g, c, blocks.from_pose_major(weights))
    return covariance_from_blocks(problem, x, noise_std, blocks, ne, (e, g, c),
                                  None if weights is None else np.asarray(weights, float))


def covariance_from_blocks(problem, x, noise_std, blocks, ne, terms, weights=None):
    """:func:`geometry_covariance` from normal equations ``ne`` already formed at x from
    ``terms`` = (e, g, c) in the layout of ``blocks`` (see
    :func:`~cablehaptics.calibration.schur.block_terms`), with the weights pose-major (n, m)."""
    G = ne.n_geometry
    s_inv = ne.geometry_covariance()
    if weights is None and problem.residual == "length":
        # Unit weights and the same variance on every residual: the sandwich
        # A^-1 H^T (sigma^2 I) H A^-1 is sigma^2 A^-1 exactly, whose geometry block is S^-1.
        pose_var = ne.pose_variances(s_inv) * noise_std**2
        return noise_std**2 * s_inv, np.sqrt(np.maximum(pose_var, 0.0))
    # Columns of A^-1 for the geometry unit vectors: xg = S^-1 e_k, xp_j = -U_j^-1 W_j^T xg.
    e, g, c = terms
    e, g, c = blocks.pose_major(e), blocks.pose_major_g(g), blocks.pose_major(c)
    u_inv, _det = inverse_3x3(ne.U)
    wt = ne.W.transpose(1, 2, 0)  # (n, 3, G): W_j^T
    xp = -np.matmul(np.matmul(u_inv, wt), s_inv[None])  # (n, 3, G)
    # H E, row (j, i): d e_ij/d geometry . xg + g_ij . xp_j
    jl = np.concatenate([-g, c[..., None]], axis=2)  # (n, m, 4)
    m = problem.n_cables
    local = np.arange(4 * m).reshape(m, 4)
    select = np.concatenate([local[:, :3][problem.free_anchor_mask], local[:, 3]])
    dense_geo = np.zeros((4 * m, G))
    dense_geo[select, np.arange(G)] = 1.0
    # Map the geometry columns of A^-1 into the per-cable local layout: (m, 4, G)
    local_cols = (dense_geo @ s_inv).reshape(m, 4, G)
    he = np.matmul(jl.transpose(1, 0, 2), local_cols).transpose(1, 0, 2) + np.matmul(g, xp)
    if weights is not None:
        he = he * weights[..., None]
    if problem.residual == "length":
        variance = np.full(e.shape, noise_std**2)
    else:
        measured = problem.measurements + x[G - m : G][None, :]
        variance = (2.0 * measured) ** 2 * noise_std**2
    flat = he.reshape(-1, G)
    cov = flat.T @ (flat * variance.reshape(-1, 1))
    sigma_u2 = float(variance.mean())
    pose_var = ne.pose_variances(s_inv) * sigma_u2
    return cov, np.sqrt(np.maximum(pose_var, 0.0))


def geometry_std(
    problem: CalibrationProblem, covariance: NDArray[np.float64]
) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """``(anchor_std (m, 3), initial_length_std (m,))`` [m] from the geometry covariance."""
    m = problem.n_cables
    std = np.sqrt(np.maximum(np.diag(covariance), 0.0))
    k = int(problem.free_anchor_mask.sum())
    anchor_std = np.zeros((m, 3))
    anchor_std[problem.free_anchor_mask] = std[:k]
    return anchor_std, std[k:]


def cramer_rao_covariance(
    anchors: ArrayLike,
    initial_lengths: ArrayLike,
    positions: ArrayLike,
    attachments: ArrayLike,
    noise_std: float,
    *,
    gauge: Gauge | None = None,
) -> NDArray[np.float64]:
    """The Cramer-Rao bound on the free geometry parameters for Gaussian length noise.

    sigma^2 (H^T H)^-1 of the length residual at the true parameters, geometry block (4m - 6
    square): free anchor components in row-major order, then rho_i0.

    Args:
        anchors: True anchors a_i [m], base frame, shape (m, 3), satisfying the gauge.
        initial_lengths: True rho_i0 [m], shape (m,).
        positions: True poses p_j [m], base frame, shape (n, 3).
        attachments: r_i [m], platform frame, shape (m, 3).
        noise_std: sigma of the length noise [m].
        gauge: The gauge of the estimates.
    """
    a = np.asarray(anchors, dtype=float)
    rho0 = np.asarray(initial_lengths, dtype=float)
    p = np.asarray(positions, dtype=float)
    r = np.asarray(attachments, dtype=float)
    b = a - r
    lengths = np.linalg.norm(p[:, None, :] - b[None, :, :], axis=2)
    problem = CalibrationProblem(lengths - rho0, r, a, gauge=gauge, residual="length")
    x = problem.pack(a, rho0, p)
    blocks = block_terms(problem)
    return noise_std**2 * blocks.normal_equations(*blocks.terms(x)).geometry_covariance()
