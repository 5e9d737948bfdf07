"""Calibration residuals, the sparse analytic Jacobian H (eqs. 13-14), gauge and eq. (7)."""

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from cablehaptics.calibration import CalibrationProblem, Gauge, minimum_poses
from cablehaptics.calibration.schur import ReducedNormalEquations
from cablehaptics.errors import CalibrationError, ConfigurationError
from reference import PAPER_MIN_POSES_M4


def _problem(paper, n=12, residual="length", seed=0):
    rng = np.random.default_rng(seed)
    a, r = paper.mechanism.anchors, paper.mechanism.attachments
    p = paper.home_position() + rng.normal(0.0, 0.15, (n, 3))
    d = paper.mechanism.cable_lengths(p) - paper.initial_lengths
    prob = CalibrationProblem(d, r, a, residual=residual)
    x = prob.pack(a, paper.initial_lengths, p)
    return prob, x, rng


@pytest.mark.parametrize("residual", ["length", "squared"])
def test_jacobian_matches_finite_differences(paper, residual):
    prob, x, rng = _problem(paper, residual=residual)
    x = x + rng.normal(0.0, 0.01, x.shape)
    h = prob.jacobian(x).toarray()
    fd = np.empty_like(h)
    step = 1e-6
    for k in range(x.size):
        dx = np.zeros_like(x)
        dx[k] = step
        fd[:, k] = (prob.residuals(x + dx) - prob.residuals(x - dx)) / (2 * step)
    np.testing.assert_allclose(h, fd, atol=1e-7)
    # At most 7 non-zeros per row (eq. 14), fewer for the gauge anchors.
    assert np.diff(prob.jacobian(x).indptr).max() == 7
    assert (prob.jacobian_sparsity().toarray() != 0).sum() >= (h != 0).sum()


def test_squared_jacobian_is_eq14(paper):
    prob, x, _ = _problem(paper, residual="squared")
    anchors, rho0, p = prob.unpack(x)
    h = prob.jacobian(x).toarray()
    r = paper.mechanism.attachments
    j, i = 3, 2  # row (pose 3, cable 3)
    row = h[j * 4 + i]
    v = p[j] - anchors[i] + r[i]
    np.testing.assert_allclose(row[prob.n_geometry + 3 * j : prob.n_geometry + 3 * j + 3], 2 * v)
    k = int(prob.free_anchor_mask[:i].sum())
    np.testing.assert_allclose(row[k : k + 3], -2 * v)
    rho = prob.measurements[j, i] + rho0[i]
    np.testing.assert_allclose(row[prob.n_geometry - 4 + i], -2 * rho)


def test_residuals_vanish_at_truth_and_pack_round_trips(paper):
    for residual in ("length", "squared"):
        prob, x, _ = _problem(paper, residual=residual)
        assert np.abs(prob.residuals(x)).max() < 1e-12
        a, rho0, p = prob.unpack(x)
        np.testing.assert_allclose(prob.pack(a, rho0, p), x)
        np.testing.assert_allclose(a, paper.mechanism.anchors)


def test_schur_solve_matches_dense_normal_equations(paper):
    prob, x, rng = _problem(paper, n=15)
    x = x + rng.normal(0.0, 0.01, x.shape)
    e, g, c = prob.terms(x)
    w = rng.uniform(0.5, 1.5, e.shape)
    ne = ReducedNormalEquations(prob, e, g, c, w)
    h = prob.jacobian(x).toarray()
    a = h.T @ (w.ravel()[:, None] * h)
    b = rng.normal(size=a.shape[0])
    xg, xp = ne.solve(b[: prob.n_geometry], b[prob.n_geometry :].reshape(-1, 3))
    np.testing.assert_allclose(np.concatenate([xg, xp.ravel()]), np.linalg.solve(a, b),
                               rtol=1e-8, atol=1e-10)
    np.testing.assert_allclose(ne.geometry_covariance(),
                               np.linalg.inv(a)[: prob.n_geometry, : prob.n_geometry], rtol=1e-6)
    full_inv_diag = np.diag(np.linalg.inv(a))[prob.n_geometry :].reshape(-1, 3)
    np.testing.assert_allclose(ne.pose_variances(ne.geometry_covariance()), full_inv_diag,
                               rtol=1e-6)
    np.testing.assert_allclose(np.concatenate([ne.b_geometry, ne.b_poses.ravel()]),
                               h.T @ (w.ravel() * e.ravel()), atol=1e-12)


@given(st.integers(min_value=4, max_value=12))
def test_minimum_poses_is_eq7(m):
    n = minimum_poses(m)
    assert n * m >= 4 * m + 3 * n - 6
    assert (n - 1) * m < 4 * m + 3 * (n - 1) - 6


def test_minimum_poses_paper():
    assert minimum_poses(4) == PAPER_MIN_POSES_M4


def test_too_few_poses_rejected(paper):
    d = np.zeros((9, 4))
    with pytest.raises(CalibrationError, match=r"at least 10 poses.*got n = 9"):
        CalibrationProblem(d, paper.mechanism.attachments, paper.mechanism.anchors)


def test_gauge_validation():
    assert Gauge().fixed_components == ((1, 0), (1, 1), (1, 2), (0, 0), (0, 2), (3, 0))
    assert Gauge().free_mask(4).sum() == 6
    with pytest.raises(ConfigurationError, match="three distinct anchor indices"):
        Gauge(origin=1, axis=1, plane=2)
    with pytest.raises(ConfigurationError, match=r"gauge.plane = 7: expected an anchor index"):
        Gauge(plane=7).check(4)
    with pytest.raises(ConfigurationError, match=r"gauge\.origin"):
        Gauge(origin=-1)


@settings(max_examples=20, deadline=None)
@given(st.sampled_from([(1, 0, 3), (0, 1, 2), (2, 3, 0), (3, 2, 1)]))
def test_gauge_frame_transform_puts_points_in_frame(idx):
    rng = np.random.default_rng(sum(idx))
    pts = rng.normal(size=(5, 3))
    gauge = Gauge(*idx)
    rot, origin, mirrored = gauge.frame_transform(pts)
    if mirrored:
        pts = pts * np.array([-1, 1, 1])
        rot, origin, mirrored = gauge.frame_transform(pts)
    placed = (pts - origin) @ rot.T
    np.testing.assert_allclose(rot @ rot.T, np.eye(3), atol=1e-12)
    assert np.linalg.det(rot) == pytest.approx(1.0)
    for i, k in gauge.fixed_components:
        assert abs(placed[i, k]) < 1e-12
    assert placed[gauge.axis, 1] > 0 and placed[gauge.plane, 2] > 0
    assert not mirrored
