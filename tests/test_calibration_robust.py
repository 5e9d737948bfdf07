"""Robust losses in the calibration solve: the minimum against scipy's least_squares, the
iteration counts at 30 and 1,500 poses, both kernel routes, recovery of the truth from data with
outliers, and honest reporting of a solve that did not converge."""

import numpy as np
import pytest
from scipy.optimize import least_squares

from cablehaptics.calibration import (
    CalibrationProblem,
    calibrate,
    initial_estimate,
    initial_positions,
    synthesize,
)
from cablehaptics.cli.main import main
from cablehaptics.errors import CalibrationError

ROBUST = ("soft_l1", "huber", "cauchy")


def _with_outliers(paper, n, seed, share=20, **kw):
    """Synthetic readings with one gross error (5-20 mm) on one cable of every share-th pose."""
    data = synthesize(paper, n, seed=seed, noise_std=5e-4, **kw)
    meas = data.measurements.copy()
    rng = np.random.default_rng(3)
    k = max(1, n // share)
    rows = rng.choice(n, k, replace=False)
    meas[rows, rng.integers(0, meas.shape[1], k)] += rng.choice([-1, 1], k) * rng.uniform(
        5e-3, 2e-2, k)
    return data, meas


def test_soft_l1_reaches_scipys_minimum(paper):
    """The same problem, loss and f_scale in scipy's least_squares (dense exact TRF, tight
    tolerances, from the same start): the same cost and geometry."""
    data, meas = _with_outliers(paper, 40, seed=1)
    est = initial_estimate(data.visits, data.attachments)
    problem = CalibrationProblem(meas, data.attachments, est.anchors)
    p0 = initial_positions(est.anchors, data.attachments, meas + est.initial_lengths)
    x0 = problem.pack(est.anchors, est.initial_lengths, p0)
    ref = least_squares(problem.residuals, x0, jac=lambda x: problem.jacobian(x).toarray(),
                        loss="soft_l1", f_scale=1e-3, method="trf", tr_solver="exact",
                        x_scale="jac", ftol=1e-15, xtol=1e-15, gtol=1e-15, max_nfev=2000)
    ours = calibrate(meas, data.attachments, visits=data.visits, loss="soft_l1", f_scale=1e-3)
    assert ours.converged
    assert ours.cost == pytest.approx(ref.cost, rel=1e-9)
    x = problem.pack(ours.anchors, ours.initial_lengths, ours.positions)
    g = problem.n_geometry
    std = np.concatenate([ours.anchor_std[problem.free_anchor_mask], ours.initial_length_std])
    assert np.all(np.abs(x[:g] - ref.x[:g]) <= 1e-3 * std)


@pytest.mark.parametrize("loss", ROBUST)
def test_robust_costs_not_above_scipys(paper, loss):
    """Huber and Cauchy too: our minimum is scipy's or lower (Cauchy is not convex, so the two
    may stop in different local minima; ours must not be the worse one by more than 1e-4)."""
    data, meas = _with_outliers(paper, 40, seed=2)
    ref = calibrate(meas, data.attachments, visits=data.visits, loss=loss, method="trf",
                    max_iterations=2000, condition_number=False, raise_on_failure=False)
    ours = calibrate(meas, data.attachments, visits=data.visits, loss=loss,
                     condition_number=False)
    assert ours.converged
    assert ours.cost <= ref.cost * (1.0 + 1e-4)


@pytest.mark.parametrize("n", [30, 1500])
def test_robust_losses_converge_in_few_iterations(paper, n):
    """The old IRLS with one shared damping took 129-201 iterations here (the limit is 200)."""
    data, meas = _with_outliers(paper, n, seed=2)
    for loss in ROBUST:
        r = calibrate(meas, data.attachments, visits=data.visits, loss=loss,
                      condition_number=False)
        assert r.converged and r.status > 0, loss
        assert r.iterations <= 120, (loss, r.iterations)


@pytest.mark.parametrize("loss", ROBUST)
def test_numpy_and_compiled_routes_agree(paper, loss):
    data, meas = _with_outliers(paper, 300, seed=5)
    a, b = (calibrate(meas, data.attachments, visits=data.visits, loss=loss, kernels=k,
                      condition_number=False) for k in ("numpy", "compiled"))
    assert a.iterations == b.iterations
    np.testing.assert_allclose(a.anchors, b.anchors, rtol=0, atol=1e-10)
    np.testing.assert_allclose(a.initial_lengths, b.initial_lengths, rtol=0, atol=1e-10)
    assert a.cost == pytest.approx(b.cost, rel=1e-10)
    np.testing.assert_allclose(a.anchor_std, b.anchor_std, rtol=1e-8)


def test_robust_fit_recovers_the_truth_where_least_squares_does_not(paper):
    """Gross errors (10-30 mm, one cable) on a tenth of the poses: the robust fits land within
    4 reported standard deviations of the true geometry, with a noise level estimated near the
    true 0.5 mm; the plain least squares lands further than 4 of its own at the true noise."""
    n = 300
    data = synthesize(paper, n, seed=4, noise_std=5e-4, max_tilt=0.0, stretch=False)
    meas = data.measurements.copy()
    rng = np.random.default_rng(7)
    bad = rng.choice(n, n // 10, replace=False)
    meas[bad, rng.integers(0, 4, len(bad))] += rng.uniform(0.01, 0.03, len(bad))

    def z(r):
        return max(float((np.abs(r.anchors - data.anchors) / r.anchor_std).max()),
                   float((np.abs(r.initial_lengths - data.initial_lengths)
                          / r.initial_length_std).max()))

    # With the noise level given, soft_l1 (not redescending) keeps some of the outliers' pull
    # beyond its IRLS covariance (4.2 sigma here); Cauchy's and the estimated M-scale do not.
    for loss, noise in (("soft_l1", None), ("cauchy", None), ("cauchy", 5e-4)):
        r = calibrate(meas, data.attachments, visits=data.visits, loss=loss, noise_std=noise,
                      frame_anchors=data.anchors)
        assert z(r) < 4.0, (loss, noise, z(r))
        if noise is None:
            assert 3e-4 < r.noise_std < 1e-3
    plain = calibrate(meas, data.attachments, visits=data.visits, noise_std=5e-4,
                      frame_anchors=data.anchors)
    assert z(plain) > 4.0


def test_non_convergence_is_reported(paper, tmp_path, capsys):
    data, meas = _with_outliers(paper, 200, seed=2)
    r = calibrate(meas, data.attachments, visits=data.visits, loss="huber", max_iterations=3,
                  raise_on_failure=False, condition_number=False)
    assert not r.converged and r.status == 0 and r.iterations == 3
    assert "iteration limit (3)" in r.message
    assert r.to_dict()["iterations"] == 3 and r.to_dict()["converged"] is False
    with pytest.raises(CalibrationError, match=r"did not converge.*after 3 iterations"):
        calibrate(meas, data.attachments, visits=data.visits, loss="huber", max_iterations=3)
    # The command: one line, exit 2, nothing written.
    m = tmp_path / "m.csv"
    v = tmp_path / "v.csv"
    header = ",".join(f"d_rho_{i + 1}" for i in range(4))
    np.savetxt(m, meas, delimiter=",", header=header, comments="")
    np.savetxt(v, data.visits, delimiter=",", header=header, comments="")
    out = tmp_path / "out.json"
    code = main(["calibrate", str(m), "--visits", str(v), "--loss", "huber",
                 "--max-iterations", "3", "--out", str(out)])
    err = capsys.readouterr().err.strip().splitlines()
    assert code == 2
    assert len(err) == 1 and "did not converge" in err[0] and "after 3 iterations" in err[0]
    assert not out.exists()
    assert main(["calibrate", str(m), "--visits", str(v), "--max-iterations", "0",
                 "--out", str(out)]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "max-iterations" in err[0] and "0" in err[0]
    assert not out.exists()
