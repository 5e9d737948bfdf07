"""Step 1, step 2 (both methods), uncertainty against the Cramer-Rao bound, diagnostics."""

import math

import numpy as np
import pytest

import cablehaptics as ch
from cablehaptics.calibration import (
    CalibrationProblem,
    Gauge,
    calibrate,
    cramer_rao_covariance,
    initial_estimate,
    initial_positions,
    jacobian_condition_number,
    outlier_poses,
    synthesize,
)
from cablehaptics.errors import CalibrationError, ConfigurationError
from reference import PAPER_ANCHORS, PAPER_CONDITION_NUMBER, PAPER_INITIAL_LENGTHS

EXACT = dict(noise_std=0.0, max_tilt=0.0, stretch=False, quantise=False)


@pytest.mark.parametrize("visit_point", ["attachment", "handle"])
def test_step1_is_exact_on_exact_visits(paper, visit_point):
    data = synthesize(paper, 12, seed=3, visit_point=visit_point, **EXACT)
    est = initial_estimate(data.visits, data.attachments, visit_point=visit_point)
    np.testing.assert_allclose(est.anchors, PAPER_ANCHORS, atol=1e-9)
    np.testing.assert_allclose(est.initial_lengths, PAPER_INITIAL_LENGTHS, atol=1e-9)
    assert est.visit_rms < 1e-9
    np.testing.assert_allclose(est.distances, est.distances.T)


def test_step1_closed_form_without_refinement(paper):
    data = synthesize(paper, 12, seed=3, **EXACT)
    est = initial_estimate(data.visits, data.attachments, refine=False)
    # Exact distances between effective anchors; the placement is first order in |r|.
    b = PAPER_ANCHORS - paper.mechanism.attachments
    np.testing.assert_allclose(est.distances, np.linalg.norm(b[:, None] - b[None], axis=2),
                               atol=1e-12)
    np.testing.assert_allclose(est.initial_lengths, PAPER_INITIAL_LENGTHS, atol=1e-12)
    assert np.abs(est.anchors - PAPER_ANCHORS).max() < np.linalg.norm(
        paper.mechanism.attachments, axis=1).max()
    for i, k in Gauge().fixed_components:
        assert est.anchors[i, k] == 0.0


def test_initial_positions_round_trip(paper):
    rng = np.random.default_rng(5)
    p = paper.home_position() + rng.normal(0, 0.2, (200, 3))
    lengths = paper.mechanism.cable_lengths(p)
    got = initial_positions(PAPER_ANCHORS, paper.mechanism.attachments, lengths)
    np.testing.assert_allclose(got, p, atol=1e-9)


@pytest.mark.parametrize("method", ["schur", "trf"])
@pytest.mark.parametrize("residual", ["length", "squared"])
def test_exact_data_recovers_truth(paper, method, residual):
    data = synthesize(paper, 25, seed=1, **EXACT)
    start = PAPER_ANCHORS + np.where(Gauge().free_mask(4), 0.05, 0.0)
    r = calibrate(data.measurements, data.attachments, anchors=start,
                  initial_lengths=PAPER_INITIAL_LENGTHS + 0.03, method=method, residual=residual)
    assert r.converged and r.status > 0
    np.testing.assert_allclose(r.anchors, PAPER_ANCHORS, atol=1e-7)
    np.testing.assert_allclose(r.initial_lengths, PAPER_INITIAL_LENGTHS, atol=1e-7)
    np.testing.assert_allclose(r.positions, data.positions, atol=1e-7)
    assert r.rms_length_residual < 1e-9


@pytest.mark.parametrize("loss", ["linear", "soft_l1"])
def test_schur_and_trf_reach_the_same_minimum(paper, loss):
    data = synthesize(paper, 40, seed=2, noise_std=5e-4)
    kw = dict(visits=data.visits, loss=loss)
    a = calibrate(data.measurements, data.attachments, method="schur", **kw)
    b = calibrate(data.measurements, data.attachments, method="trf", **kw)
    np.testing.assert_allclose(a.anchors, b.anchors, atol=2e-5)
    np.testing.assert_allclose(a.initial_lengths, b.initial_lengths, atol=2e-5)
    assert a.cost == pytest.approx(b.cost, rel=1e-4)


def test_ml_estimates_reach_the_cramer_rao_bound(paper):
    """RMS error over noise draws / CRB <= 1.2 for every parameter (pure Gaussian noise)."""
    sigma, n, draws = 5e-4, 20, 80
    base = synthesize(paper, n, seed=4, **EXACT)
    prob = CalibrationProblem(base.measurements, base.attachments, base.anchors)
    truth = prob.geometry_vector(base.anchors, base.initial_lengths)
    bound = cramer_rao_covariance(base.anchors, base.initial_lengths, base.positions,
                                  base.attachments, sigma)
    rng = np.random.default_rng(0)
    errors, reported = [], []
    for _ in range(draws):
        meas = base.measurements + rng.normal(0, sigma, base.measurements.shape)
        r = calibrate(meas, base.attachments, anchors=base.anchors,
                      initial_lengths=base.initial_lengths, condition_number=False)
        errors.append(prob.geometry_vector(r.anchors, r.initial_lengths) - truth)
        reported.append(np.diag(r.geometry_covariance))
    e = np.array(errors)
    ratio = np.sqrt((e**2).mean(axis=0)) / np.sqrt(np.diag(bound))
    assert ratio.max() <= 1.2, ratio
    assert ratio.min() >= 0.7, ratio  # the bound is a bound: not wildly below it either
    # The reported covariance (estimated sigma, at the estimate) is the bound, to sampling error.
    np.testing.assert_allclose(np.sqrt(np.mean(reported, axis=0) / np.diag(bound)), 1.0, atol=0.2)


def test_reported_std_and_sigma(paper):
    sigma = 1e-3
    data = synthesize(paper, 60, seed=8, noise_std=sigma, max_tilt=0.0, stretch=False,
                      quantise=False)
    r = calibrate(data.measurements, data.attachments, visits=data.visits)
    dof = 60 * 4 - (4 * 4 + 3 * 60 - 6)
    assert r.noise_std == pytest.approx(math.sqrt((r.length_residuals**2).sum() / dof))
    assert 0.6 * sigma < r.noise_std < 1.4 * sigma
    for i, k in Gauge().fixed_components:
        assert r.anchor_std[i, k] == 0.0
    assert np.all(r.anchor_std[Gauge().free_mask(4)] > 0)
    assert np.all(np.abs(r.anchors - data.anchors) < 5 * r.anchor_std + 1e-12)
    assert r.position_std.shape == (60, 3) and np.all(r.position_std > 0)


def test_condition_number_dense_and_lanczos_agree(paper, monkeypatch):
    from cablehaptics.calibration import diagnostics

    data = synthesize(paper, 40, seed=9, **EXACT)
    for residual in ("length", "squared"):
        prob = CalibrationProblem(data.measurements, data.attachments, data.anchors,
                                  residual=residual)
        x = prob.pack(data.anchors, data.initial_lengths, data.positions)
        dense = jacobian_condition_number(prob, x)
        monkeypatch.setattr(diagnostics, "DENSE_CONDITION_LIMIT", 0)
        lanczos = jacobian_condition_number(prob, x)
        monkeypatch.undo()
        assert lanczos == pytest.approx(dense, rel=1e-2)
        if residual == "squared":
            # The paper: "approximately 1e3 for n > 15".
            assert PAPER_CONDITION_NUMBER / 3 < dense < PAPER_CONDITION_NUMBER * 3


def test_outlier_pose_is_flagged_and_robust_loss_resists_it(paper):
    data = synthesize(paper, 60, seed=10, noise_std=3e-4, max_tilt=0.0, stretch=False)
    meas = data.measurements.copy()
    meas[17, 2] += 0.05  # a slipped cable on one pose
    plain = calibrate(meas, data.attachments, visits=data.visits)
    assert 17 in plain.outlier_poses.tolist()
    assert len(plain.outlier_poses) <= 2
    robust = calibrate(meas, data.attachments, visits=data.visits, loss="cauchy",
                       f_scale=1e-3)
    err_plain = np.abs(plain.anchors - data.anchors).max()
    err_robust = np.abs(robust.anchors - data.anchors).max()
    assert err_robust < err_plain
    clean = outlier_poses(np.random.default_rng(0).normal(0, 1e-3, (500, 4)))
    assert len(clean) <= 1


def test_works_for_six_cables():
    rng = np.random.default_rng(12)
    anchors = np.array([[0, 0, 0], [0, 2, 0], [1.8, 1, 0.1], [0, 1, 2], [1.7, 0.2, 1.9],
                        [1.6, 1.9, 1.8]], dtype=float)
    attachments = rng.normal(0, 0.05, (6, 3))
    spec = ch.DeviceSpec(ch.Mechanism(anchors, attachments), initial_lengths=np.full(6, 1.2))
    data = synthesize(spec, 8, seed=1, **EXACT)
    gauge = Gauge(origin=0, axis=1, plane=3)
    r = calibrate(data.measurements, attachments, visits=data.visits, gauge=gauge)
    np.testing.assert_allclose(r.anchors, anchors, atol=1e-7)
    np.testing.assert_allclose(r.initial_lengths, 1.2, atol=1e-7)


def test_errors(paper):
    data = synthesize(paper, 12, seed=1)
    r = paper.mechanism.attachments
    with pytest.raises(CalibrationError, match=r"at least 10 poses.*got n = 9"):
        calibrate(data.measurements[:9], r, visits=data.visits)
    with pytest.raises(CalibrationError, match="needs a starting geometry"):
        calibrate(data.measurements, r)
    with pytest.raises(ConfigurationError, match=r"measurements.*one column per cable"):
        calibrate(data.measurements[:, :3], r, visits=data.visits)
    with pytest.raises(ConfigurationError, match=r"visits = \(3, 4\).*4 x 4"):
        calibrate(data.measurements, r, visits=data.visits[:3])
    with pytest.raises(ConfigurationError, match="method = 'lm'"):
        calibrate(data.measurements, r, visits=data.visits, method="lm")
    with pytest.raises(ConfigurationError, match="loss = 'l2'"):
        calibrate(data.measurements, r, visits=data.visits, loss="l2")
    with pytest.raises(ConfigurationError, match="initial_lengths"):
        calibrate(data.measurements, r, anchors=PAPER_ANCHORS)
    with pytest.raises(CalibrationError, match=r"did not converge: status 0 .*last cost"):
        calibrate(data.measurements, r, visits=data.visits, max_iterations=1)
    res = calibrate(data.measurements, r, visits=data.visits, max_iterations=1,
                    raise_on_failure=False)
    assert not res.converged and res.status == 0
