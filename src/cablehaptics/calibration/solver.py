"""Step 2 of the self-calibration (Section III): refine geometry and poses by least squares.

:func:`calibrate` runs the whole procedure: the identifiability check of eq. (7), the starting
geometry (step 1 from the anchor visits, or a nominal geometry given by the user), the starting
poses by forward kinematics on it, the refinement of eqs. (6)-(9) with the analytic sparse
Jacobian of eqs. (13)-(14), and the diagnostics (covariance, condition number, outliers).

Methods:

- ``"trf"``: scipy's ``least_squares`` trust-region-reflective method (the open counterpart of
  lsqnonlin's interior-reflective Newton), given the analytic H: dense with the exact
  sparse, with the LSMR trust-region solver.
- ``"schur"`` (default): Levenberg-Marquardt with the poses eliminated per pose
  (:mod:`~cablehaptics.calibration.schur`); it reaches the same minimum and is much faster for
  long logs.

``"schur"`` is the default because it meets the speed targets (see ``cablehaptics bench``); the
tests check that both methods reach the same minimum.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable
from typing import Literal

import numpy as np
from numpy.typing import ArrayLike

from ..errors import CalibrationError, ConfigurationError
from .alignment import align_result, mirror_consistent_start
from .diagnostics import jacobian_condition_number, outlier_poses
from .gauge import Gauge
from .initial_estimate import initial_estimate, initial_positions
from .problem import RESIDUALS, CalibrationProblem, minimum_poses
from .result import CalibrationResult
from .schur import (
    KERNELS,
    LOSSES,
    block_terms,
    loss_terms,
    loss_weights,
    resolve_kernels,
    solve_schur,
)
from .uncertainty import covariance_from_blocks, geometry_std

__all__ = ["KERNELS", "METHODS", "calibrate"]

#: Methods accepted by :func:`calibrate`.
METHODS: tuple[str, ...] = ("schur", "trf")
#: Largest number of parameters for which TRF gets a dense Jacobian and the exact solver. Zero:
#: always the sparse H with LSMR (tight tolerances), which converged in as few evaluations as the
#: exact solver in our measurements, while the exact solver's SVD suffered badly from BLAS thread
#: contention on a shared machine.
_TRF_DENSE_MAX_PARAMETERS = 0
#: Default robust-loss soft margin: 1 mm of length, or 2 m x 1 mm of squared length.
_DEFAULT_F_SCALE = {"length": 1e-3, "squared": 2e-3}


def calibrate(
    measurements: ArrayLike,
    attachments: ArrayLike,
    *,
    visits: ArrayLike | None = None,
    anchors: ArrayLike | None = None,
    initial_lengths: ArrayLike | None = None,
    gauge: Gauge | None = None,
    visit_point: Literal["attachment", "handle"] = "attachment",
    residual: Literal["length", "squared"] = "length",
    method: Literal["schur", "trf"] = "schur",
    loss: str = "linear",
    f_scale: float | None = None,
    noise_std: float | None = None,
    tolerance: float = 1e-10,
    max_iterations: int = 200,
    condition_number: bool = True,
    outlier_probability: float = 0.01,
    progress: Callable[[int, float], None] | None = None,
    raise_on_failure: bool = True,
    frame_anchors: ArrayLike | None = None,
    kernels: Literal["auto", "numpy", "compiled"] = "auto",
) -> CalibrationResult:
    """Identify the anchors a_i and the initial lengths rho_i0 from encoder readings alone.

    Args:
        measurements: Delta rho_ij [m], shape (n, m): the encoder-measured change of cable i's
            length at calibration pose j since the encoders were initialised.
        attachments: Attachment points r_i in the platform frame [m], shape (m, 3) (known).
        visits: Readings at the anchors for step 1 [m], shape (m, m), row k at anchor k; see
            :func:`~cablehaptics.calibration.initial_estimate`.
        anchors: A nominal geometry to start from instead of step 1 [m], base frame, shape (m, 3);
            requires ``initial_lengths``. The gauge's six components keep their nominal values.
        initial_lengths: Nominal rho_i0 [m], shape (m,), with ``anchors``.
        gauge: The six prescribed anchor components (default: the paper's frame).
        visit_point: What "at anchor k" means for the visits: ``"attachment"`` or ``"handle"``.
        residual: ``"length"`` (maximum likelihood for length noise, default) or ``"squared"``
            (the paper's eq. 9).
        method: ``"schur"`` or ``"trf"`` (see the module docstring).
        loss: ``"linear"`` or a robust loss: ``"soft_l1"``, ``"huber"``, ``"cauchy"``.
        f_scale: Robust-loss soft margin in the residual's unit ([m] or [m^2]); default 1 mm of
            length (2e-3 m^2 for the squared residual).
        noise_std: Standard deviation of the length noise [m] for the covariance; ``None``
            estimates it from the length residuals, sqrt(sum e^2 / (n m - n_parameters)).
        tolerance: Relative tolerance on the cost and the step (ftol and xtol).
        max_iterations: Limit on solver iterations (TRF: Jacobian evaluations).
        condition_number: Compute the condition number of H (costs a dense SVD for small problems
            and two Lanczos runs for large ones).
        outlier_probability: Family-wise false-alarm probability of the outlier test.
        progress: Called as ``progress(iteration, cost)`` during the solve.
        raise_on_failure: Raise :class:`CalibrationError` when the solver does not converge
            (otherwise return the result with ``converged=False``).
        frame_anchors: Reference anchors [m], shape (m, 3), that define the frame of the result
            (for example the device file's): the problem is solved in ``gauge`` and the result is
            then moved by the rigid motion that best aligns its anchors to these
            (:func:`~cablehaptics.calibration.alignment.align_result`). ``None``: the gauge's frame.
        kernels: The implementation of the per-pose algebra (the starting poses, the blocks of
            H^T H and their elimination, the covariance and the condition number):
            ``"numpy"`` (cable-major numpy, :mod:`~cablehaptics.calibration.arrowhead`, which
            never imports numba), ``"compiled"`` (the numba kernels of
            :mod:`~cablehaptics.calibration._schur_kernels`) or ``"auto"`` (default: compiled
            if numba is already imported in this process, else numpy; see
            :func:`~cablehaptics.calibration.schur.resolve_kernels`). Both give the same
            estimate to rounding (the tests compare them).

    Returns:
        The :class:`CalibrationResult`, in the gauge's frame or that of ``frame_anchors``.

    Raises:
        CalibrationError: Too few poses for eq. (7), no starting geometry, or no convergence.
        ConfigurationError: Malformed arguments.
    """
    for name, value in (("attachments", attachments), ("measurements", measurements),
                        ("visits", visits), ("anchors", anchors),
                        ("initial_lengths", initial_lengths)):
        if value is not None and np.iscomplexobj(value):
            raise ConfigurationError(name, "complex values", "real numbers [m]")
    r = np.array(attachments, dtype=float)
    if r.ndim != 2 or r.shape[1] != 3 or r.shape[0] < 4:
        raise ConfigurationError("attachments", r.shape, "shape (m, 3) with m >= 4 [m]")
    m = r.shape[0]
    d = np.array(measurements, dtype=float)
    if d.ndim != 2 or d.shape[1] != m:
        raise ConfigurationError(
            "measurements", d.shape, f"shape (n, {m}): one column per cable [m]"
        )
    n_min = minimum_poses(m)
    if d.shape[0] < n_min:
        raise CalibrationError(
            f"calibration needs at least {n_min} poses for m = {m} cables (eq. 7: "
            f"n >= (4m - 6)/(m - 3)), got n = {d.shape[0]}"
        )
    if residual not in RESIDUALS:
        raise ConfigurationError("residual", residual, f"one of {list(RESIDUALS)}")
    if method not in METHODS:
        raise ConfigurationError("method", method, f"one of {list(METHODS)}")
    if loss not in LOSSES:
        raise ConfigurationError("loss", loss, f"one of {list(LOSSES)}")
    if kernels not in KERNELS:
        raise ConfigurationError("kernels", kernels, f"one of {list(KERNELS)}")
    kernels = resolve_kernels(kernels)
    if f_scale is None:
        f_scale = _DEFAULT_F_SCALE[residual]
    elif not 0.0 < f_scale < np.inf:
        raise ConfigurationError("f_scale", f_scale, "a positive finite number")
    if noise_std is not None and not (noise_std > 0.0 and np.isfinite(noise_std)):
        raise ConfigurationError("noise_std", noise_std, "a positive finite number [m]")
    gauge = gauge if gauge is not None else Gauge()
    gauge.check(m)

    # Starting geometry: step 1 or nominal.
    if anchors is not None:
        if initial_lengths is None:
            raise ConfigurationError(
                "initial_lengths", None, "nominal initial lengths together with nominal anchors"
            )
        a0 = np.array(anchors, dtype=float)
        rho0 = np.array(initial_lengths, dtype=float)
        if a0.shape != (m, 3) or not np.all(np.isfinite(a0)):
            raise ConfigurationError("anchors", a0.shape, f"shape ({m}, 3), finite [m]")
        if rho0.shape != (m,) or not np.all(np.isfinite(rho0)):
            raise ConfigurationError("initial_lengths", rho0.shape, f"shape ({m},), finite [m]")
    elif visits is not None:
        start = initial_estimate(visits, r, gauge=gauge, visit_point=visit_point)
        a0, rho0 = start.anchors, start.initial_lengths
        if frame_anchors is not None:  # the mirror image on the reference's side
            a0 = mirror_consistent_start(a0, r, _reference(frame_anchors, m))
    else:
        raise CalibrationError(
            "calibrate needs a starting geometry: the anchor visits (step 1) or a nominal "
            "geometry (anchors and initial_lengths)"
        )

    problem = CalibrationProblem(d, r, a0, gauge=gauge, residual=residual)
    p0 = initial_positions(a0, r, d + rho0[None, :], kernels=kernels)
    x0 = problem.pack(a0, rho0, p0)
    chosen = method
    if chosen == "trf":
        x, cost, status, message, nfev = _solve_trf(
            problem, x0, loss, f_scale, tolerance, max_iterations, progress
        )
        iterations = nfev
        converged = status > 0
    else:
        sol = solve_schur(
            problem, x0, loss=loss, f_scale=f_scale, ftol=tolerance, xtol=tolerance,
            max_iterations=max_iterations, progress=progress, kernels=kernels,
        )
        x, cost, status, message, nfev = sol.x, sol.cost, sol.status, sol.message, sol.nfev
        iterations = sol.iterations
        converged = sol.success
    if not np.all(np.isfinite(x)):
        converged = False
    if not converged and raise_on_failure:
        raise CalibrationError(
            f"the calibration solve did not converge: status {status} ({message}) after "
            f"{iterations} iterations; last cost {cost:.6g}",
            status=status,
            cost=float(cost),
        )
    result = _result(
        problem, x, cost, status, message, nfev, converged, chosen, loss, f_scale, noise_std,
        condition_number, outlier_probability, kernels,
    )
    result = dataclasses.replace(result, iterations=int(iterations))
    if frame_anchors is not None:
        result = align_result(result, _reference(frame_anchors, m), r)
    return result


def _reference(frame_anchors: ArrayLike, m: int) -> np.ndarray:
    ref = np.array(frame_anchors, dtype=float)
    if ref.shape != (m, 3) or not np.all(np.isfinite(ref)):
        raise ConfigurationError("frame_anchors", ref.shape, f"shape ({m}, 3), finite [m]")
    return ref


def _solve_trf(problem, x0, loss, f_scale, tolerance, max_iterations, progress):
    dense = problem.n_parameters <= _TRF_DENSE_MAX_PARAMETERS
    counter = [0]

    def fun(x):
        u = problem.residuals(x)
        counter[0] += 1
        if progress is not None:
            progress(counter[0], 0.5 * float(u @ u))
        return u

    def jac(x):
        h = problem.jacobian(x)
        return h.toarray() if dense else h

    from scipy.optimize import least_squares

    try:
        sol = least_squares(
            fun,
            x0,
            jac=jac,
            method="trf",
            x_scale="jac",
            loss=loss,
            f_scale=f_scale,
            ftol=tolerance,
            xtol=tolerance,
            gtol=tolerance * 1e-2,
            max_nfev=max_iterations,
            tr_solver="exact" if dense else "lsmr",
            tr_options={} if dense else {"atol": 1e-12, "btol": 1e-12},
        )
    except (ValueError, np.linalg.LinAlgError) as exc:
        raise CalibrationError(f"the calibration solve failed: {exc}") from exc
    return sol.x, float(sol.cost), int(sol.status), str(sol.message), int(sol.nfev)


def _result(problem, x, cost, status, message, nfev, converged, method, loss, f_scale, noise_std,
            want_condition, outlier_probability, kernels) -> CalibrationResult:
    anchors, rho0, positions = problem.unpack(x)
    # The terms and the normal equations at x, formed once for the residuals, the covariance
    # and the condition number.
    blocks = block_terms(problem, kernels)
    terms = blocks.terms(x)
    e = blocks.pose_major(terms[0])
    if problem.residual == "length":
        e_len = np.array(e)
    else:
        e_len = blocks.pose_major(blocks.length_residuals(x))
    dof = problem.n_poses * problem.n_cables - problem.n_parameters
    if noise_std is None:
        sigma = float(np.sqrt(np.einsum("ij,ij->", e_len, e_len) / dof)) if dof > 0 else float(
            "nan")
    else:
        sigma = float(noise_std)
    weights = loss_weights(terms[0], loss, f_scale)
    if loss != "linear" and noise_std is None and dof > 0:
        # An M-estimator's covariance (Huber 1981, eq. 7.6.5 without the small-sample factor):
        # sigma_M^2 (H^T H)^-1, sigma_M^2 = [sum psi^2 / dof] / mean(psi')^2 with psi = rho' e
        # the influence and psi' its derivative, so that the outliers' residuals, which the
        # loss down-weights, do not inflate the reported uncertainty.
        _cost, slope, curvature = loss_terms(terms[0], loss, f_scale)
        psi = slope * terms[0]
        mean_curvature = float(np.mean(curvature))
        if mean_curvature > 0.0:
            sigma = float(np.sqrt(np.einsum("ij,ij->", psi, psi) / dof)) / mean_curvature
            weights = None
    ne = blocks.normal_equations(*terms, weights)
    if np.isfinite(sigma):
        cov, pose_std = covariance_from_blocks(problem, x, sigma, blocks, ne, terms,
                                               blocks.pose_major(weights))
    else:
        cov = np.full((problem.n_geometry, problem.n_geometry), np.nan)
        pose_std = np.full((problem.n_poses, 3), np.nan)
    anchor_std, rho0_std = geometry_std(problem, cov)
    cond = None
    if want_condition:  # of the unweighted H
        cond = jacobian_condition_number(problem, x, blocks=blocks, terms=terms,
                                         normal_equations=ne if weights is None else None)
    return CalibrationResult(
        anchors=anchors,
        initial_lengths=np.array(rho0),
        anchor_std=anchor_std,
        initial_length_std=np.asarray(rho0_std),
        positions=np.array(positions),
        position_std=pose_std,
        residuals=e,
        length_residuals=e_len,
        rms_residual=float(np.sqrt(np.einsum("ij,ij->", e, e) / e.size)),
        rms_length_residual=float(np.sqrt(np.einsum("ij,ij->", e_len, e_len) / e_len.size)),
        noise_std=sigma,
        geometry_covariance=cov,
        condition_number=cond,
        outlier_poses=outlier_poses(e_len, probability=outlier_probability),
        residual=problem.residual,
        method=method,
        loss=loss,
        status=int(status),
        message=message,
        converged=bool(converged),
        cost=float(cost),
        nfev=int(nfev),
        n_poses=problem.n_poses,
        fixed_components=problem.gauge.fixed_components,
    )
