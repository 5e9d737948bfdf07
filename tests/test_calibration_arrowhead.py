"""The numpy cable-major calibration algebra (``kernels="numpy"``, the default) against the dense
H itself (built by scipy.sparse from the analytic Jacobian, which is checked against finite
differences in test_calibration_problem.py), against the compiled kernels, against noise-free
simulated devices with known geometry, and the command against the compiled route."""

from __future__ import annotations

import importlib
import json
import subprocess
import sys

import numpy as np
import pytest

from cablehaptics.calibration import (
    CalibrationProblem,
    Gauge,
    arrowhead,
    calibrate,
    schur,
    synthesize,
)
from cablehaptics.calibration.data import write_readings
from cablehaptics.cli.main import main
from cablehaptics.device import paper_device
from cablehaptics.errors import CalibrationError, ConfigurationError

initial_module = importlib.import_module("cablehaptics.calibration.initial_estimate")

EXACT = dict(noise_std=0.0, max_tilt=0.0, stretch=False, quantise=False)


def _device(m: int, n: int, seed: int):
    """A random m-cable device, n poses inside it: (anchors, attachments, positions, rho0)."""
    rng = np.random.default_rng(seed)
    angles = np.linspace(0, 2 * np.pi, m, endpoint=False)
    anchors = np.column_stack([np.cos(angles), np.sin(angles), (np.arange(m) % 2) * 1.5])
    anchors += rng.normal(scale=0.02, size=anchors.shape)
    attachments = rng.normal(scale=0.03, size=(m, 3))
    b = anchors - attachments
    w = rng.dirichlet(np.ones(m), size=n)
    positions = 0.4 * b.mean(axis=0) + 0.6 * (w @ b)
    rho0 = np.linalg.norm(positions[0] - b, axis=1)
    return anchors, attachments, positions, rho0


def _problem(m, n, residual="length", seed=0, gauge=None):
    anchors, attachments, positions, rho0 = _device(m, n, seed)
    rng = np.random.default_rng(seed + 100)
    lengths = np.linalg.norm(positions[:, None] - (anchors - attachments)[None], axis=2)
    meas = lengths - rho0 + rng.normal(scale=3e-4, size=lengths.shape)
    problem = CalibrationProblem(meas, attachments, anchors, residual=residual, gauge=gauge)
    x = problem.pack(anchors, rho0, positions + rng.normal(scale=1e-3, size=positions.shape))
    return problem, x, rng


CASES = [(4, "length", False, None), (4, "squared", True, None), (6, "length", True, None),
         (5, "length", False, Gauge(origin=0, axis=2, plane=4))]


@pytest.mark.parametrize(("m", "residual", "weighted", "gauge"), CASES)
def test_blocks_solves_and_inverse_are_those_of_the_dense_h(m, residual, weighted, gauge):
    # n = 300 poses: more than one chunk, so the accumulation over chunks is exercised.
    problem, x, rng = _problem(m, 300, residual, gauge=gauge)
    blocks = arrowhead.CableMajorTerms(problem, chunk=128)
    e, g, c = blocks.terms(x)
    h = problem.jacobian(x).toarray()
    u = problem.residuals(x)
    np.testing.assert_allclose(blocks.pose_major(e).ravel(), u, rtol=0, atol=1e-14)
    w_pm = rng.uniform(0.2, 1.0, size=(problem.n_poses, m)) if weighted else None
    q = np.ones(u.size) if w_pm is None else w_pm.ravel()
    a = h.T @ (q[:, None] * h)  # H^T Q H
    ne = blocks.normal_equations(e, g, c, blocks.from_pose_major(w_pm))
    assert len(ne.chunks) == 3
    G = ne.n_geometry
    scale = np.abs(a).max()
    np.testing.assert_allclose(ne.V, a[:G, :G], rtol=0, atol=1e-12 * scale)
    np.testing.assert_allclose(ne.U, np.stack([a[G + 3 * j:G + 3 * j + 3, G + 3 * j:G + 3 * j + 3]
                                               for j in range(problem.n_poses)]),
                               rtol=0, atol=1e-12 * scale)
    gradient = h.T @ (q * u)
    np.testing.assert_allclose(np.concatenate([ne.b_geometry, ne.b_poses.ravel()]), gradient,
                               rtol=0, atol=1e-12 * np.abs(gradient).max())
    np.testing.assert_allclose(ne.diagonal(), np.diag(a), rtol=1e-13)
    v = rng.normal(size=problem.n_parameters)
    np.testing.assert_allclose(ne.matvec(v), a @ v, rtol=0, atol=1e-11 * np.abs(a @ v).max())
    # Both routes round to about cond(H^T Q H) * eps of the answer (cond 1e6-1e8 here), so the
    # solutions are compared to that, and each solve's backward error to eps.
    tol = 50 * np.linalg.cond(a) * np.finfo(float).eps
    for damping in (0.0, 1e-3, 0.7):
        damped = a + damping * np.diag(np.diag(a))
        xg, xp = ne.solve(v[:G], v[G:].reshape(-1, 3), damping)
        got = np.concatenate([xg, xp.ravel()])
        want = np.linalg.solve(damped, v)
        np.testing.assert_allclose(got, want, rtol=0, atol=tol * np.abs(want).max())
        backward = np.abs(damped @ got - v).max() / (np.abs(damped).max() * np.abs(got).max())
        assert backward < 1e-13
    inverse = np.linalg.inv(a)
    cov = ne.geometry_covariance()
    np.testing.assert_allclose(cov, inverse[:G, :G], rtol=0, atol=tol * np.abs(cov).max())
    np.testing.assert_allclose(ne.pose_variances(cov), np.diag(inverse)[G:].reshape(-1, 3),
                               rtol=tol)


@pytest.mark.parametrize(("m", "residual", "weighted", "gauge"), CASES)
def test_terms_are_the_compiled_kernels_floats_and_blocks_agree(m, residual, weighted, gauge):
    problem, x, rng = _problem(m, 200, residual, gauge=gauge, seed=3)
    numpy_blocks = schur.block_terms(problem, "numpy")
    compiled_blocks = schur.block_terms(problem, "compiled")
    e, g, c = numpy_blocks.terms(x)
    e2, g2, c2 = compiled_blocks.terms(x)
    # The same arithmetic in the same order: the same floats.
    np.testing.assert_array_equal(numpy_blocks.pose_major(e), e2)
    np.testing.assert_array_equal(numpy_blocks.pose_major_g(g), g2)
    np.testing.assert_array_equal(numpy_blocks.pose_major(c), c2)
    w = rng.uniform(0.2, 1.0, size=e2.shape) if weighted else None
    a = numpy_blocks.normal_equations(e, g, c, numpy_blocks.from_pose_major(w))
    b = compiled_blocks.normal_equations(e2, g2, c2, w)
    for name in ("V", "W", "U", "b_geometry", "b_poses"):
        ref = getattr(b, name)
        np.testing.assert_allclose(getattr(a, name), ref, rtol=0,
                                   atol=1e-13 * np.abs(ref).max(), err_msg=name)
    rg, rp = rng.normal(size=a.n_geometry), rng.normal(size=(problem.n_poses, 3))
    xa, xb = a.solve(rg, rp, 1e-3), b.solve(rg, rp, 1e-3)
    for p, q in zip(xa, xb, strict=True):
        np.testing.assert_allclose(p, q, rtol=0, atol=1e-9 * np.abs(q).max())


def test_singular_pose_block_names_the_pose():
    problem, x, _ = _problem(4, 3000)
    blocks = arrowhead.CableMajorTerms(problem)
    e, g, c = blocks.terms(x)
    g = g.copy()
    g[:, :, 2500] = 0.0  # pose 2500 (in the second chunk) carries no information
    ne = blocks.normal_equations(e, g, c)
    with pytest.raises(CalibrationError, match="pose 2500 "):
        ne.solve(ne.b_geometry, ne.b_poses)


def test_forward_kinematics_constants_are_the_kernels():
    kernels = importlib.import_module("cablehaptics.kinematics._kernels")
    assert arrowhead.FK_QUADRATIC_STEP2 == kernels.QUADRATIC_STEP2
    assert arrowhead.FK_QUADRATIC_EE == kernels.QUADRATIC_EE
    assert arrowhead.FK_MIN_DET == kernels._MIN_DET


@pytest.mark.parametrize("m", [4, 6])
def test_forward_kinematics_of_many_poses(m):
    anchors, attachments, positions, _rho0 = _device(m, 5000, seed=m)
    b = anchors - attachments
    lengths = np.linalg.norm(positions[:, None] - b[None], axis=2)
    # Exact lengths: the true positions (independent truth).
    exact = initial_module.initial_positions(anchors, attachments, lengths)
    np.testing.assert_allclose(exact, positions, rtol=0, atol=1e-10)
    noisy = lengths + np.random.default_rng(1).normal(scale=5e-4, size=lengths.shape)
    fast = initial_module.initial_positions(anchors, attachments, noisy)
    compiled = initial_module.initial_positions(anchors, attachments, noisy, kernels="compiled")
    # Every pose stops where the compiled kernel stops: only the rounding differs.
    np.testing.assert_allclose(fast, compiled, rtol=0, atol=1e-13)
    with pytest.raises(ConfigurationError, match="kernels"):
        initial_module.initial_positions(anchors, attachments, noisy, kernels="fortran")


@pytest.mark.parametrize("residual", ["length", "squared"])
def test_noise_free_simulated_device_is_recovered(residual):
    spec = paper_device()
    data = synthesize(spec, 400, seed=7, **EXACT)
    result = calibrate(data.measurements, data.attachments, visits=data.visits, residual=residual,
                       kernels="numpy")
    assert result.method == "schur" and result.converged
    np.testing.assert_allclose(result.anchors, data.anchors, rtol=0, atol=1e-9)
    np.testing.assert_allclose(result.initial_lengths, data.initial_lengths, rtol=0, atol=1e-9)
    np.testing.assert_allclose(result.positions, data.positions, rtol=0, atol=1e-9)


def test_six_cable_device_with_nominal_start_is_recovered():
    anchors, attachments, positions, rho0 = _device(6, 500, seed=11)
    b = anchors - attachments
    lengths = np.linalg.norm(positions[:, None] - b[None], axis=2)
    gauge = Gauge()
    # Put the truth in the gauge's frame, then start 2 cm away from it.
    rotation, _origin, _mirrored = gauge.frame_transform(anchors)
    a = (anchors - anchors[gauge.origin]) @ rotation.T
    r = attachments @ rotation.T
    p = (positions - anchors[gauge.origin]) @ rotation.T
    a[~gauge.free_mask(6)] = 0.0  # exact up to rounding
    lengths = np.linalg.norm(p[:, None] - (a - r)[None], axis=2)
    start = a + np.where(gauge.free_mask(6), 0.02, 0.0)
    result = calibrate(lengths - rho0, r, anchors=start, initial_lengths=rho0 + 0.01,
                       kernels="numpy")
    np.testing.assert_allclose(result.anchors, a, rtol=0, atol=1e-9)
    np.testing.assert_allclose(result.initial_lengths, rho0, rtol=0, atol=1e-9)


@pytest.mark.parametrize(("n", "loss", "residual"), [(1500, "linear", "length"),
                                                     (400, "cauchy", "length"),
                                                     (400, "linear", "squared")])
def test_numpy_and_compiled_routes_give_the_same_calibration(n, loss, residual):
    data = synthesize(paper_device(), n, seed=2, noise_std=5e-4)
    args = (data.measurements, data.attachments)
    kw = dict(visits=data.visits, loss=loss, residual=residual)
    fast = calibrate(*args, kernels="numpy", **kw)
    ref = calibrate(*args, kernels="compiled", **kw)
    assert fast.status == ref.status
    # The same iterates up to rounding: the estimate agrees to far below its own std (about
    # 1e-4 m). A robust loss takes about 90 reweighted steps to its stopping rule, so its
    # answer is compared at the stopping rule's own resolution.
    atol = 1e-12 if loss == "linear" else 1e-9
    if loss == "linear":
        assert fast.nfev == ref.nfev
    np.testing.assert_allclose(fast.anchors, ref.anchors, rtol=0, atol=atol)
    np.testing.assert_allclose(fast.initial_lengths, ref.initial_lengths, rtol=0, atol=atol)
    np.testing.assert_allclose(fast.positions, ref.positions, rtol=0, atol=atol)
    assert fast.cost == pytest.approx(ref.cost, rel=1e-10)
    # The covariance is S^-1, and S has a condition number near 1e8: rounding of S's sums
    # (pairwise in numpy, sequential in the kernels) is amplified to about 1e-9 relative.
    np.testing.assert_allclose(fast.geometry_covariance, ref.geometry_covariance, rtol=1e-7,
                               atol=1e-7 * np.abs(ref.geometry_covariance).max())
    np.testing.assert_allclose(fast.position_std, ref.position_std, rtol=1e-8)
    assert fast.condition_number == pytest.approx(ref.condition_number, rel=1e-8)
    np.testing.assert_array_equal(fast.outlier_poses, ref.outlier_poses)


def test_auto_kernels_are_compiled_only_once_numba_is_loaded(monkeypatch):
    import numba  # noqa: F401 (loaded: its start-up is paid)

    assert schur.resolve_kernels("auto") == "compiled"
    monkeypatch.delitem(sys.modules, "numba")
    assert schur.resolve_kernels("auto") == "numpy"
    assert isinstance(schur.block_terms(_problem(4, 20)[0]), arrowhead.CableMajorTerms)
    for kernels in ("numpy", "compiled"):
        assert schur.resolve_kernels(kernels) == kernels


def test_bad_kernels_argument_is_refused():
    data = synthesize(paper_device(), 30, seed=2, noise_std=5e-4)
    with pytest.raises(ConfigurationError, match="kernels"):
        calibrate(data.measurements, data.attachments, visits=data.visits, kernels="gpu")


def test_command_imports_no_numba_and_equals_the_compiled_route(tmp_path, capsys):
    data = synthesize(paper_device(), 5000, seed=4, noise_std=5e-4)
    write_readings(tmp_path / "m.csv", data.measurements)
    write_readings(tmp_path / "v.csv", data.visits)
    argv = ["calibrate", str(tmp_path / "m.csv"), "--visits", str(tmp_path / "v.csv"), "--quiet"]
    code = (
        "import sys\n"
        "from cablehaptics.cli.main import main\n"
        f"assert main({[*argv, '--out', str(tmp_path / 'a.json')]!r}) == 0\n"
        "heavy = sorted({m.split('.')[0] for m in sys.modules} & {'numba', 'llvmlite', 'scipy'})\n"
        "print(heavy)\n"
    )
    done = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert done.stdout.strip().splitlines()[-1] == "[]"
    assert main([*argv, "--out", str(tmp_path / "b.json"), "--kernels", "compiled"]) == 0
    a = json.loads((tmp_path / "a.json").read_text())
    b = json.loads((tmp_path / "b.json").read_text())
    np.testing.assert_allclose(a["anchors"], b["anchors"], rtol=0, atol=1e-12)
    np.testing.assert_allclose(a["initial_lengths"], b["initial_lengths"], rtol=0, atol=1e-12)
    np.testing.assert_allclose(a["anchor_std"], b["anchor_std"], rtol=1e-8)
    assert a["condition_number"] == pytest.approx(b["condition_number"], rel=1e-8)
    capsys.readouterr()
    with pytest.raises(SystemExit) as exc:
        main([*argv, "--out", str(tmp_path / "c.json"), "--kernels", "gpu"])
    assert exc.value.code == 2
    assert "--kernels" in capsys.readouterr().err
    assert not (tmp_path / "c.json").exists()


def test_blank_lines_after_the_header_are_no_data_and_no_warning(tmp_path):
    import warnings

    from cablehaptics.calibration.data import read_measurements

    path = tmp_path / "m.csv"
    path.write_text("d_rho_1,d_rho_2,d_rho_3,d_rho_4\n\n\r\n")
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        assert read_measurements(path, 4).shape == (0, 4)
    path.write_text("d_rho_1,d_rho_2,d_rho_3,d_rho_4\n\n1,2,3,4\n\n")
    np.testing.assert_array_equal(read_measurements(path, 4), [[1.0, 2.0, 3.0, 4.0]])
