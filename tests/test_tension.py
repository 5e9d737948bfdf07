"""Tension distribution: reproduces the force, respects the bounds, closest to mid-range."""

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy.linalg import null_space
from scipy.optimize import linprog

import cablehaptics as ch
from cablehaptics import ConfigurationError, KinematicsError
from cablehaptics.kinematics import solve_tension_distribution

LO, HI = 5.0, 100.0
MECH = ch.paper_device().mechanism


def generic_mechanism(m, seed):
    rng = np.random.default_rng(seed)
    a = rng.normal(size=(m, 3))
    a = 1.0 + a / np.linalg.norm(a, axis=1, keepdims=True)
    return ch.Mechanism(a, 0.05 * rng.normal(size=(m, 3)))


def lp_feasible(w, f, lo=LO, hi=HI):
    res = linprog(np.zeros(w.shape[1]), A_eq=w, b_eq=f, bounds=[(lo, hi)] * w.shape[1])
    return res.status == 0


def check_optimal(w, t, lo=LO, hi=HI, tol=1e-6):
    """No feasible null-space step brings t closer to mid-range (first-order optimality)."""
    mid = 0.5 * (lo + hi)
    basis = null_space(w)
    rng = np.random.default_rng(0)
    base = np.sum((t - mid) ** 2)
    for _ in range(200):
        d = basis @ rng.normal(size=basis.shape[1])
        d *= 1e-3 / np.linalg.norm(d)
        trial = t + d
        if np.all(trial >= lo) and np.all(trial <= hi):
            assert np.sum((trial - mid) ** 2) >= base - tol


interior = st.lists(st.floats(0.05, 1.0), min_size=4, max_size=4)
forces = st.lists(st.floats(-60.0, 60.0), min_size=3, max_size=3)


@settings(max_examples=80, deadline=None)
@given(interior, forces)
def test_property_m4_reproduces_the_force_within_bounds_or_says_infeasible(weights, force):
    p = (np.array(weights) / np.sum(weights)) @ MECH.effective_anchors
    f = np.array(force)
    out = ch.distribute_tensions(MECH, p, f, min_tension=LO, max_tension=HI)
    w = MECH.structure_matrix(p)
    assert np.all(out.tensions >= LO) and np.all(out.tensions <= HI)
    np.testing.assert_allclose(out.force, w @ out.tensions, atol=1e-12)
    assert out.residual == pytest.approx(np.linalg.norm(w @ out.tensions - f), abs=1e-12)
    assert out.feasible == lp_feasible(w, f)
    if out.feasible:
        assert out.method == "nullspace"
        assert out.residual < 1e-9
        # The closed form and the general QP agree (two independent solvers).
        qp = ch.distribute_tensions(MECH, p, f, min_tension=LO, max_tension=HI, method="qp")
        np.testing.assert_allclose(out.tensions, qp.tensions, atol=1e-6)
        check_optimal(w, out.tensions)
    else:
        assert out.method == "bounded-least-squares" and out.residual > 0


@pytest.mark.parametrize("m", [5, 6, 8])
def test_general_m_reproduces_forces_and_is_optimal(m):
    mech = generic_mechanism(m, seed=m)
    rng = np.random.default_rng(m)
    b = mech.effective_anchors
    n_feasible = 0
    for _ in range(15):
        p = rng.dirichlet(np.ones(m)) @ b
        f = rng.uniform(-40, 40, size=3)
        out = ch.distribute_tensions(mech, p, f, min_tension=LO, max_tension=HI)
        w = mech.structure_matrix(p)
        assert out.tensions.shape == (m,)
        assert np.all(out.tensions >= LO) and np.all(out.tensions <= HI)
        assert out.feasible == lp_feasible(w, f)
        if out.feasible:
            n_feasible += 1
            assert out.method in {"qp", "linprog"}
            np.testing.assert_allclose(w @ out.tensions, f, atol=1e-8)
            if out.method == "qp":
                check_optimal(w, out.tensions)
    assert n_feasible >= 5


def test_zero_force_at_an_isotropic_point_is_uniform_mid_range_tension():
    a = np.array([[1, 1, 1], [1, -1, -1], [-1, 1, -1], [-1, -1, 1]], dtype=float)
    mech = ch.Mechanism(a, 0.01 * a)
    out = ch.distribute_tensions(mech, [0, 0, 0], [0, 0, 0], min_tension=LO, max_tension=HI)
    # Equal tensions cancel by symmetry, and mid-range is the closest feasible point to itself.
    np.testing.assert_allclose(out.tensions, 0.5 * (LO + HI), atol=1e-9)
    assert out.feasible and out.residual < 1e-12


def test_infeasible_request_returns_the_closest_achievable_force():
    p = MECH.center
    f = np.array([0.0, 0.0, 1000.0])  # ten times what four 100 N cables can lift
    out = ch.distribute_tensions(MECH, p, f, min_tension=LO, max_tension=HI)
    assert not out.feasible and out.method == "bounded-least-squares"
    w = MECH.structure_matrix(p)
    # Bounded least squares: no tensions within the bounds come closer (random search).
    rng = np.random.default_rng(1)
    trials = rng.uniform(LO, HI, size=(5000, 4))
    assert out.residual <= np.linalg.norm(trials @ w.T - f, axis=1).min() + 1e-9
    assert out.residual > 500.0


def test_outside_the_hull_no_positive_tensions_balance_zero_force():
    p = MECH.effective_anchors.max(axis=0) + 0.5  # beyond every anchor
    out = ch.distribute_tensions(MECH, p, [0, 0, 0], min_tension=LO, max_tension=HI)
    assert not out.feasible


def test_rank_deficient_w_uses_the_general_solver():
    # Four cables all pulling along the x axis: W has rank 1.
    w = np.zeros((3, 4))
    w[0] = [1.0, 1.0, -1.0, -1.0]
    out = solve_tension_distribution(w, [10.0, 0, 0], min_tension=LO, max_tension=HI)
    assert out.feasible and out.method in {"qp", "linprog"}
    np.testing.assert_allclose(w @ out.tensions, [10.0, 0, 0], atol=1e-8)
    with pytest.raises(ConfigurationError, match="'nullspace' needs m = 4 cables and a full-rank"):
        solve_tension_distribution(
            w, [10.0, 0, 0], min_tension=LO, max_tension=HI, method="nullspace"
        )


@pytest.mark.parametrize(
    ("kwargs", "match"),
    [
        ({"force": [1.0, 2.0]}, r"force = \[1.0, 2.0\]: expected 3 finite numbers \[N\]"),
        ({"force": [1.0, np.nan, 0.0]}, "force = .*3 finite numbers"),
        ({"force": "abc"}, "force = 'abc'"),
        ({"position": [0.0, 0.0]}, r"position = .*3 finite numbers \[m\]"),
        ({"min_tension": -1.0}, r"min_tension = -1.0: expected a non-negative tension"),
        ({"max_tension": 5.0}, "max_tension = 5.0: expected a tension greater than min_tension"),
        ({"max_tension": np.inf}, "max_tension = inf: expected a finite number"),
        ({"min_tension": "5"}, "min_tension = '5': expected a finite number"),
        ({"method": "simplex"}, r"method = 'simplex': expected one of \['auto', 'nullspace'"),
    ],
)
def test_bad_input_is_rejected_with_a_clear_message(kwargs, match):
    args = {
        "position": MECH.center,
        "force": [0.0, 0.0, 0.0],
        "min_tension": LO,
        "max_tension": HI,
        **kwargs,
    }
    position, force = args.pop("position"), args.pop("force")
    with pytest.raises(ConfigurationError, match=match):
        ch.distribute_tensions(MECH, position, force, **args)


def test_nullspace_method_requires_four_cables():
    mech = generic_mechanism(6, seed=1)
    with pytest.raises(ConfigurationError, match="m = 6"):
        ch.distribute_tensions(
            mech, mech.center, [0, 0, 0], min_tension=LO, max_tension=HI, method="nullspace"
        )


def test_structure_matrix_of_the_wrong_shape_is_rejected():
    with pytest.raises(ConfigurationError, match=r"structure_matrix = \(4, 3\)"):
        solve_tension_distribution(np.ones((4, 3)), [0, 0, 0], min_tension=LO, max_tension=HI)


def test_position_on_an_anchor_raises_a_kinematics_error():
    with pytest.raises(KinematicsError, match="effective anchor"):
        ch.distribute_tensions(
            MECH, MECH.effective_anchors[0], [0, 0, 0], min_tension=LO, max_tension=HI
        )
