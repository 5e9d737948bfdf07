"""The compiled calibration kernels against the numpy formulation they replace (an independent
implementation of the same blocks), against the sparse Jacobian H itself, and the closed-form
shortcuts against the general formulas."""

from __future__ import annotations

import importlib

import numpy as np
import pytest

from cablehaptics.calibration import (
    CalibrationProblem,
    calibrate,
    initial_positions,
    outlier_poses,
    schur,
    synthesize,
)
from cablehaptics.calibration.uncertainty import geometry_covariance
from cablehaptics.device import paper_device

# The module, not the function of the same name that the package exports.
initial_module = importlib.import_module("cablehaptics.calibration.initial_estimate")


def _problem(m: int, n: int, residual: str = "length", seed: int = 0):
    spec = paper_device()
    if m != 4:
        rng = np.random.default_rng(seed)
        angles = np.linspace(0, 2 * np.pi, m, endpoint=False)
        anchors = np.column_stack([np.cos(angles), np.sin(angles), (np.arange(m) % 2) * 1.5])
        anchors += rng.normal(scale=0.02, size=anchors.shape)
        attachments = rng.normal(scale=0.03, size=(m, 3))
        b = anchors - attachments
        w = rng.dirichlet(np.ones(m), size=n)
        positions = 0.4 * b.mean(axis=0) + 0.6 * (w @ b)
        lengths = np.linalg.norm(positions[:, None] - b[None], axis=2)
        rho0 = lengths[0]
        meas = lengths - rho0 + rng.normal(scale=3e-4, size=lengths.shape)
        problem = CalibrationProblem(meas, attachments, anchors, residual=residual)
        x = problem.pack(anchors, rho0, positions + rng.normal(scale=1e-3, size=positions.shape))
        return problem, x
    data = synthesize(spec, n, seed=seed, noise_std=5e-4)
    problem = CalibrationProblem(data.measurements, data.attachments, spec.mechanism.anchors,
                                 residual=residual)
    positions = initial_positions(spec.mechanism.anchors, data.attachments,
                                  data.measurements + spec.initial_lengths)
    return problem, problem.pack(spec.mechanism.anchors, spec.initial_lengths, positions)


def _both(monkeypatch, problem, x, weights):
    e, g, c = problem.terms(x)
    monkeypatch.setattr(schur, "HAVE_NUMBA", True)
    compiled = schur.ReducedNormalEquations(problem, e, g, c, weights)
    monkeypatch.setattr(schur, "HAVE_NUMBA", False)
    reference = schur.ReducedNormalEquations(problem, e, g, c, weights)
    return compiled, reference


@pytest.mark.parametrize(("m", "residual", "weighted"),
                         [(4, "length", False), (4, "squared", True), (6, "length", True)])
def test_compiled_blocks_and_solves_equal_the_numpy_formulation(monkeypatch, m, residual,
                                                                weighted):
    problem, x = _problem(m, 60, residual)
    rng = np.random.default_rng(1)
    weights = rng.uniform(0.2, 1.0, size=(problem.n_poses, m)) if weighted else None
    compiled, reference = _both(monkeypatch, problem, x, weights)
    for name in ("V", "W", "U", "b_geometry", "b_poses"):
        np.testing.assert_allclose(getattr(compiled, name), getattr(reference, name),
                                   rtol=1e-12, atol=1e-12, err_msg=name)
    rg = rng.normal(size=compiled.n_geometry)
    rp = rng.normal(size=(problem.n_poses, 3))
    for damping in (0.0, 1e-3):
        xg, xp = compiled.solve(rg, rp, damping)
        yg, yp = reference.solve(rg, rp, damping)
        # The reduced system's condition (about 1e5 here) scales the rounding of both routes.
        np.testing.assert_allclose(xg, yg, rtol=0, atol=1e-10 * np.abs(yg).max())
        np.testing.assert_allclose(xp, yp, rtol=0, atol=1e-10 * np.abs(yp).max())
    v = rng.normal(size=problem.n_parameters)
    np.testing.assert_allclose(compiled.matvec(v), reference.matvec(v), rtol=1e-12, atol=1e-10)


def test_block_matvec_and_solve_are_h_transpose_h(monkeypatch):
    problem, x = _problem(4, 40)
    e, g, c = problem.terms(x)
    h = problem.jacobian_from_terms(g, c).toarray()
    for compiled in (True, False):
        monkeypatch.setattr(schur, "HAVE_NUMBA", compiled)
        ne = schur.ReducedNormalEquations(problem, e, g, c)
        v = np.random.default_rng(2).normal(size=problem.n_parameters)
        np.testing.assert_allclose(ne.matvec(v), h.T @ (h @ v), rtol=1e-10, atol=1e-9)
        G = ne.n_geometry
        xg, xp = ne.solve(v[:G], v[G:].reshape(-1, 3))
        np.testing.assert_allclose(np.concatenate([xg, xp.ravel()]),
                                   np.linalg.solve(h.T @ h, v), rtol=1e-7, atol=1e-9)
        np.testing.assert_allclose(ne.geometry_covariance(),
                                   np.linalg.inv(h.T @ h)[:G, :G], rtol=1e-7, atol=1e-12)


def test_singular_pose_block_is_a_calibration_error(monkeypatch):
    problem, x = _problem(4, 30)
    e, g, c = problem.terms(x)
    g = g.copy()
    g[5] = 0.0  # pose 5 has no information
    monkeypatch.setattr(schur, "HAVE_NUMBA", True)
    ne = schur.ReducedNormalEquations(problem, e, g, c)
    with pytest.raises(schur.CalibrationError, match="pose 5"):
        ne.solve(ne.b_geometry, ne.b_poses)


def test_covariance_shortcut_equals_the_sandwich():
    problem, x = _problem(4, 80)
    cov, pose_std = geometry_covariance(problem, x, 5e-4)
    ones = np.ones((problem.n_poses, problem.n_cables))
    cov_sandwich, pose_std_sandwich = geometry_covariance(problem, x, 5e-4, ones)
    np.testing.assert_allclose(cov, cov_sandwich, rtol=1e-8, atol=1e-20)
    np.testing.assert_allclose(pose_std, pose_std_sandwich, rtol=1e-8)


@pytest.mark.parametrize("m", [4, 5, 8])
def test_outlier_threshold_is_the_chi_square_quantile(m):
    from scipy.stats import chi2

    rng = np.random.default_rng(3)
    n = 400
    sigma = 1e-3
    dof = m - 3
    residuals = rng.normal(scale=sigma, size=(n, m)) * np.sqrt(dof / m)
    residuals[[7, 100]] *= 20.0
    s = (residuals**2).sum(axis=1)
    scale = np.median(s) / chi2.median(dof)
    expected = np.flatnonzero(s / scale > chi2.isf(0.01 / n, dof))
    np.testing.assert_array_equal(outlier_poses(residuals), expected)
    assert {7, 100} <= set(expected.tolist())


def test_compiled_forward_kinematics_of_many_poses_equals_numpy(monkeypatch):
    spec = paper_device()
    data = synthesize(spec, 500, seed=4, noise_std=5e-4)
    lengths = data.measurements + spec.initial_lengths
    args = (spec.mechanism.anchors, data.attachments, lengths)
    fast = initial_positions(*args, kernels="compiled")
    monkeypatch.setattr(initial_module, "HAVE_NUMBA", False)
    slow = initial_positions(*args, kernels="compiled")
    np.testing.assert_allclose(fast, slow, atol=1e-9)


def test_large_calibration_condition_number_matches_the_dense_svd_route(monkeypatch):
    from cablehaptics.calibration import diagnostics

    data = synthesize(paper_device(), 300, seed=5, noise_std=5e-4)
    result = calibrate(data.measurements, data.attachments, visits=data.visits)
    problem = CalibrationProblem(data.measurements, data.attachments, result.anchors)
    x = problem.pack(result.anchors, result.initial_lengths, result.positions)
    dense = diagnostics.jacobian_condition_number(problem, x)
    monkeypatch.setattr(diagnostics, "DENSE_CONDITION_LIMIT", 0)
    lanczos = diagnostics.jacobian_condition_number(problem, x)
    assert lanczos == pytest.approx(dense, rel=1e-2)


@pytest.mark.parametrize("residual", ["length", "squared"])
def test_compiled_residual_terms_equal_numpy(monkeypatch, residual):
    problem_module = importlib.import_module("cablehaptics.calibration.problem")
    problem, x = _problem(5, 40, residual)
    fast = problem.terms(x)
    monkeypatch.setattr(problem_module, "HAVE_NUMBA", False)
    slow = problem.terms(x)
    for a, b in zip(fast, slow, strict=True):
        np.testing.assert_allclose(a, b, rtol=1e-14, atol=1e-15)
