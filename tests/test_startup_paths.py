"""The quick paths of ``cablehaptics device`` and ``calibrate`` (issue 15): what they import, and
that each numpy or plain-Python replacement gives what the code it replaces gave.

Imports are checked in a fresh interpreter (this process has imported everything already).
Every replacement is checked against an independent route: scipy's qhull, HiGHS, TRF, ARPACK-free
dense eigenvalues and SVDs, scipy.special, and the compiled kernels.
"""

from __future__ import annotations

import json
import subprocess
import sys
from importlib import import_module

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

import cablehaptics as ch
from cablehaptics import _jit
from cablehaptics.calibration import CalibrationProblem, calibrate, initial_estimate, synthesize
from cablehaptics.device import paper_device
from cablehaptics.kinematics import ForceBall, ForcePolytope, Mechanism, holding_tensions
from cablehaptics.kinematics import workspace as workspace_module
from cablehaptics.kinematics.hull import convex_hull

diagnostics = import_module("cablehaptics.calibration.diagnostics")
estimate_module = import_module("cablehaptics.calibration.initial_estimate")
HEAVY = ("scipy", "numba")


def _fresh(code: str) -> dict:
    probe = code + "\nimport json, sys\nprint(json.dumps(sorted(sys.modules)))"
    out = subprocess.run([sys.executable, "-c", probe], capture_output=True, text=True,
                         check=True, timeout=300)
    return {"modules": set(json.loads(out.stdout.strip().splitlines()[-1])), "out": out.stdout}


def _tops(modules: set[str]) -> set[str]:
    return {m.split(".")[0] for m in modules}


# ---------------------------------------------------------------------- what is imported
def test_device_command_imports_neither_numba_nor_scipy():
    probe = _fresh(
        "import contextlib, io\n"
        "from cablehaptics.cli.main import main\n"
        "buf = io.StringIO()\n"
        "with contextlib.redirect_stdout(buf):\n"
        "    assert main(['device']) == 0\n"
        "assert 'structure stiffness at home' in buf.getvalue()\n"
    )
    assert not _tops(probe["modules"]) & set(HEAVY)


def test_loading_a_device_and_building_a_mechanism_import_no_numba():
    probe = _fresh(
        "from cablehaptics.device import paper_device\n"
        "spec = paper_device()\n"
        "spec.mechanism.solve_forward_kinematics(spec.initial_lengths, compiled=False)\n"
    )
    assert not _tops(probe["modules"]) & set(HEAVY)


def test_the_first_one_pose_call_loads_the_compiled_kernels():
    probe = _fresh(
        "import numpy as np\n"
        "from cablehaptics.device import paper_device\n"
        "from cablehaptics.kinematics import mechanism, _kernels\n"
        "spec = paper_device()\n"
        "spec.mechanism.cable_lengths(np.array([0.5, 0.7, 0.7]))\n"
        "assert mechanism.pose_lengths is _kernels.pose_lengths\n"
        "from cablehaptics import _jit\n"
        "assert mechanism.HAVE_NUMBA == _jit.HAVE_NUMBA\n"
    )
    assert "numba" in _tops(probe["modules"]) or not _jit.HAVE_NUMBA


def test_calibrate_command_imports_no_scipy_optimize_sparse_linalg_or_special(tmp_path):
    data = synthesize(paper_device(), 30, seed=3, noise_std=5e-4)
    np.savetxt(tmp_path / "m.csv", data.measurements, delimiter=",",
               header="d_rho_1,d_rho_2,d_rho_3,d_rho_4", comments="")
    np.savetxt(tmp_path / "v.csv", data.visits, delimiter=",",
               header="d_rho_1,d_rho_2,d_rho_3,d_rho_4", comments="")
    probe = _fresh(
        "from cablehaptics.cli.main import main\n"
        f"assert main(['calibrate', {str(tmp_path / 'm.csv')!r}, '--visits', "
        f"{str(tmp_path / 'v.csv')!r}, '--quiet', '--out', {str(tmp_path / 'r.json')!r}]) == 0\n"
    )
    used = {".".join(m.split(".")[:2]) for m in probe["modules"] if m.startswith("scipy.")}
    # scipy.linalg is numba's own import (its BLAS check); nothing else of scipy is needed.
    assert not used & {"scipy.optimize", "scipy.sparse", "scipy.special", "scipy.stats"}
    result = json.loads((tmp_path / "r.json").read_text())
    reference = calibrate(data.measurements, data.attachments, visits=data.visits)
    np.testing.assert_allclose(result["anchors"], reference.anchors, atol=1e-12)


# ---------------------------------------------------------------------- plain kernels
def test_plain_kernels_are_a_separate_uncompiled_copy():
    plain = _jit.plain_kernels("cablehaptics.kinematics._kernels")
    real = import_module("cablehaptics.kinematics._kernels")
    assert plain is not real and sys.modules["cablehaptics.kinematics._kernels"] is real
    assert type(plain.pose_forward_kinematics).__name__ == "function"
    if _jit.HAVE_NUMBA:
        assert type(real.pose_forward_kinematics).__name__ != "function"  # still compiled
    assert _jit.plain_kernels("cablehaptics.kinematics._kernels") is plain  # made once
    with pytest.raises(ImportError):
        _jit.plain_kernels("cablehaptics.kinematics._no_such_module")


@settings(max_examples=60, deadline=None)
@given(st.lists(st.floats(-0.3, 0.3), min_size=3, max_size=3),
       st.lists(st.floats(-2e-3, 2e-3), min_size=4, max_size=4))
def test_plain_forward_kinematics_equals_the_compiled_one(offset, noise):
    mech = paper_device().mechanism
    p = mech.center + np.array(offset)
    lengths = mech.cable_lengths(p[None])[0] + np.array(noise)
    fast = mech.solve_forward_kinematics(lengths)
    plain = mech.solve_forward_kinematics(lengths, compiled=False)
    np.testing.assert_array_equal(plain.position, fast.position)
    np.testing.assert_array_equal(plain.residuals, fast.residuals)
    assert plain.iterations == fast.iterations and plain.residual == fast.residual


def test_plain_forward_kinematics_raises_like_the_compiled_one():
    spec = paper_device()
    mech = spec.mechanism
    messages = {}
    off = spec.initial_lengths + np.array([0.0, 0.0, 0.0, 0.6])
    for compiled in (True, False):
        for name, lengths in (("inconsistent", off),
                              ("singular", [1.0, 1.0, 1.0, 9.0]),
                              ("not finite", [1.0, np.nan, 1.0, 1.0])):
            with pytest.raises(ch.KinematicsError) as info:
                mech.solve_forward_kinematics(lengths, compiled=compiled)
            messages[compiled, name] = str(info.value)
    assert "inconsistent with this mechanism" in messages[True, "inconsistent"]
    assert "expected finite" in messages[True, "not finite"]
    for name in ("inconsistent", "singular", "not finite"):
        assert messages[False, name] == messages[True, name]


# ---------------------------------------------------------------------- the numpy hull
@pytest.mark.parametrize("k", [4, 5, 8, 17])
def test_hull_volume_and_containment_match_qhull(k):
    from scipy.spatial import ConvexHull, Delaunay

    rng = np.random.default_rng(k)
    pts = rng.normal(size=(k, 3))
    hull = convex_hull(pts)
    assert hull.volume == pytest.approx(ConvexHull(pts).volume, rel=1e-12)
    q = rng.normal(size=(4000, 3))
    np.testing.assert_array_equal(hull.contains(q), Delaunay(pts).find_simplex(q) >= 0)
    assert np.all(hull.contains(pts, margin=hull.tolerance))  # the vertices, on the boundary


def test_hull_merges_coplanar_facets():
    cube = np.array([[x, y, z] for x in (0, 2) for y in (0, 3) for z in (0, 1)], dtype=float)
    extra = np.array([[1.0, 1.5, 0.0], [1.0, 0.0, 0.5], [2.0, 1.0, 1.0]])  # on three faces
    hull = convex_hull(np.vstack([cube, extra]))
    assert len(hull.facets) == 6
    assert hull.volume == pytest.approx(6.0, rel=1e-14)
    with pytest.raises(ch.ConfigurationError):
        convex_hull(np.array([[0, 0, 0], [1, 0, 0], [0, 1, 0], [1, 1, 0]], dtype=float))


# ---------------------------------------------------------------------- tensions, summary
@pytest.mark.parametrize("m", [4, 6, 8])
def test_vertex_holding_tensions_match_highs(m):
    rng = np.random.default_rng(m)
    anchors = rng.uniform(-1.0, 1.0, size=(m, 3)) * 2.0
    mech = Mechanism(anchors, np.zeros((m, 3)))
    checked = 0
    for p in rng.uniform(-0.5, 0.5, size=(40, 3)):
        weight = (0.0, 0.0, -rng.uniform(1.0, 20.0))
        try:
            ref = holding_tensions(mech, p, weight, 2.0)
        except ch.ConfigurationError:
            with pytest.raises(ch.ConfigurationError):
                holding_tensions(mech, p, weight, 2.0, method="vertices")
            continue
        t = holding_tensions(mech, p, weight, 2.0, method="vertices")
        assert t.sum() == pytest.approx(ref.sum(), rel=1e-9)  # the same optimum
        assert np.all(t >= 2.0)
        np.testing.assert_allclose(mech.structure_matrix(p) @ t, -np.asarray(weight), atol=1e-9)
        checked += 1
    assert checked >= 10
    with pytest.raises(ch.ConfigurationError, match="method"):
        holding_tensions(mech, np.zeros(3), (0, 0, -1), 1.0, method="simplex")


def _summary_from_the_map(mech, force_set, lo, hi, resolution):
    """The summary's numbers as the map gives them (the code path the summary replaced)."""
    wmap = ch.workspace_map(mech, force_set, min_tension=lo, max_tension=hi,
                            resolution=resolution)
    cond = wmap.condition_number[wmap.feasible & np.isfinite(wmap.condition_number)]
    return wmap.volume, (float(cond.min()), float(cond.max())) if cond.size else None


@pytest.mark.parametrize(
    ("force_set", "resolution"),
    [
        (ForceBall.holding(0.3, 10.0), 0.05),  # the device command's: cells outside skipped
        (ForceBall.holding(0.3, 1.0), 0.08),  # a ball smaller than its centre: every cell
        (ForcePolytope.box((3.0, 3.0, 3.0), (0.0, 0.0, 2.9)), 0.08),
    ],
)
def test_summary_equals_the_workspace_map(force_set, resolution):
    spec = paper_device()
    lo, hi = spec.actuator.min_tension, spec.max_tension
    s = ch.workspace_summary(spec.mechanism, force_set, min_tension=lo, max_tension=hi,
                             resolution=resolution)
    volume, cond = _summary_from_the_map(spec.mechanism, force_set, lo, hi, resolution)
    assert s.feasible_volume == volume  # the same cells
    assert (s.condition_number_min, s.condition_number_max) == cond  # bit for bit
    assert s.condition_number_center == pytest.approx(
        spec.mechanism.condition_number(spec.mechanism.center), rel=1e-13)
    from scipy.spatial import ConvexHull

    assert s.hull_volume == pytest.approx(ConvexHull(spec.mechanism.effective_anchors).volume,
                                          rel=1e-12)


def test_summary_prefilter_is_exact_on_an_eight_cable_mechanism(monkeypatch):
    rng = np.random.default_rng(8)
    mech = Mechanism(rng.uniform(-1.0, 1.0, size=(8, 3)) * 1.5, rng.uniform(-0.05, 0.05, (8, 3)))
    fs = ForceBall(6.0, (0.0, 0.0, 2.0))
    s = ch.workspace_summary(mech, fs, min_tension=1.0, max_tension=40.0, resolution=0.1)
    volume, cond = _summary_from_the_map(mech, fs, 1.0, 40.0, 0.1)
    assert s.feasible_volume == volume > 0 and (s.condition_number_min,
                                                s.condition_number_max) == cond
    monkeypatch.setattr(workspace_module, "_PREFILTER_RTOL", np.inf)  # prefilter off
    off = ch.workspace_summary(mech, fs, min_tension=1.0, max_tension=40.0, resolution=0.1)
    assert off.feasible_volume == s.feasible_volume


# ---------------------------------------------------------------------- calibration pieces
@pytest.mark.parametrize("visit_point", ["attachment", "handle"])
def test_step_one_polish_reaches_the_scipy_trf_minimum(visit_point):
    from scipy.optimize import least_squares

    data = synthesize(paper_device(), 30, seed=4, noise_std=5e-4)
    r = data.attachments
    est = initial_estimate(data.visits, r, visit_point=visit_point)
    start = initial_estimate(data.visits, r, visit_point=visit_point, refine=False)
    mask = ch.Gauge().free_mask(4)

    def unpack(x):
        a = np.zeros((4, 3))
        a[mask] = x[: mask.sum()]
        return a, x[mask.sum():]

    def fun(x):
        return (estimate_module.predicted_visits(*unpack(x), r, visit_point)
                - data.visits).ravel()

    x0 = np.concatenate([start.anchors[mask], start.initial_lengths])
    ref = least_squares(fun, x0, method="trf", xtol=1e-12, ftol=1e-12, gtol=1e-12)
    np.testing.assert_allclose(est.anchors, unpack(ref.x)[0], atol=1e-9)
    np.testing.assert_allclose(est.initial_lengths, unpack(ref.x)[1], atol=1e-9)
    x = ref.x
    jac = estimate_module._visits_jacobian(unpack(x)[0], r, visit_point, mask)
    fd = np.array([(fun(x + h) - fun(x - h)) / 2e-7 for h in np.eye(len(x)) * 1e-7]).T
    np.testing.assert_allclose(jac, fd, atol=1e-7)


def test_lanczos_largest_eigenvalue_matches_a_dense_solver():
    rng = np.random.default_rng(11)
    q, _ = np.linalg.qr(rng.normal(size=(200, 200)))
    spectrum = np.geomspace(1e-3, 50.0, 200)
    a = (q * spectrum) @ q.T
    found = diagnostics.largest_eigenvalue(lambda v: a @ v, np.ones(200))
    assert found == pytest.approx(50.0, rel=1e-9)


def test_lanczos_condition_number_matches_the_dense_svd_closely(monkeypatch):
    data = synthesize(paper_device(), 200, seed=6, noise_std=5e-4)
    problem = CalibrationProblem(data.measurements, data.attachments, data.anchors)
    x = problem.pack(data.anchors, data.initial_lengths, data.positions)
    dense = diagnostics.jacobian_condition_number(problem, x)
    _e, g, c = problem.terms(x)
    np.testing.assert_array_equal(problem.dense_jacobian_from_terms(g, c),
                                  problem.jacobian_from_terms(g, c).toarray())
    s = np.linalg.svd(problem.jacobian(x).toarray(), compute_uv=False)
    assert dense == pytest.approx(s[0] / s[-1], rel=1e-12)
    monkeypatch.setattr(diagnostics, "DENSE_CONDITION_LIMIT", 0)
    assert diagnostics.jacobian_condition_number(problem, x) == pytest.approx(dense, rel=1e-8)


@pytest.mark.parametrize("dof", [1, 2, 3, 4, 5, 12, 61])
def test_chi_square_quantiles_match_scipy(dof):
    from scipy.special import gammaincc, gammainccinv

    for q in (0.5, 0.01, 1e-7, 1e-13, 0.999):
        assert diagnostics.chi2_isf(q, dof) == pytest.approx(2.0 * gammainccinv(0.5 * dof, q),
                                                             rel=1e-12)
    for x in (1e-3, 0.7, 5.0, 60.0, 300.0):
        assert diagnostics.chi2_sf(x, dof) == pytest.approx(gammaincc(0.5 * dof, 0.5 * x),
                                                            rel=1e-12, abs=1e-300)
    with pytest.raises(ValueError):
        diagnostics.chi2_isf(0.0, dof)
