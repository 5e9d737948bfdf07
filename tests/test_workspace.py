"""Wrench-feasible workspace, renderable force radius, dexterity map and summary."""

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy.optimize import linprog

import cablehaptics as ch
from cablehaptics import ConfigurationError, ForceBall, ForcePolytope
from cablehaptics.kinematics import STANDARD_GRAVITY, workspace_grid, wrench_feasibility_margin

LO, HI = 5.0, 100.0
MECH = ch.paper_device().mechanism


def lp_available(w, f, lo=LO, hi=HI):
    res = linprog(np.zeros(w.shape[1]), A_eq=w, b_eq=f, bounds=[(lo, hi)] * w.shape[1])
    return res.status == 0


def lp_radial(w, u, lo=LO, hi=HI, center=(0.0, 0.0, 0.0)):
    """Largest s with center + s u available: an LP, independent of the zonotope facets."""
    m = w.shape[1]
    res = linprog(
        np.r_[np.zeros(m), -1.0],
        A_eq=np.hstack([w, -u[:, None]]),
        b_eq=center,
        bounds=[(lo, hi)] * m + [(None, None)],
    )
    assert res.status == 0
    return res.x[-1]


def generic_mechanism(m, seed):
    rng = np.random.default_rng(seed)
    a = rng.normal(size=(m, 3))
    a = 1.0 + a / np.linalg.norm(a, axis=1, keepdims=True)
    return ch.Mechanism(a, 0.05 * rng.normal(size=(m, 3)))


@settings(max_examples=60, deadline=None)
@given(
    st.lists(st.floats(0.02, 1.0), min_size=4, max_size=4),
    st.lists(st.floats(-80.0, 80.0), min_size=3, max_size=3),
)
def test_property_single_force_feasibility_agrees_with_linear_programming(weights, force):
    p = (np.array(weights) / np.sum(weights)) @ MECH.effective_anchors
    f = np.array(force)
    margin = wrench_feasibility_margin(MECH, p, ForcePolytope([f]), min_tension=LO, max_tension=HI)
    lp = lp_available(MECH.structure_matrix(p), f)
    if abs(margin) > 1e-6:  # away from the boundary both tests must agree exactly
        assert (margin > 0) == lp
    assert ch.is_wrench_feasible(MECH, p, ForcePolytope([f]), min_tension=LO, max_tension=HI) == (
        margin >= -1e-7
    )


@pytest.mark.parametrize("m", [4, 6, 8])
def test_renderable_radius_is_the_inscribed_ball_of_the_available_forces(m):
    mech = MECH if m == 4 else generic_mechanism(m, seed=m)
    rng = np.random.default_rng(m)
    p = rng.dirichlet(np.ones(m)) @ mech.effective_anchors if m > 4 else mech.center
    center = np.array([0.0, 0.0, 3.0])
    radius = ch.renderable_force_radius(mech, p, min_tension=LO, max_tension=HI, center=center)
    assert radius > 0
    w = mech.structure_matrix(p)
    # Every direction reaches at least the radius ...
    for u in rng.normal(size=(100, 3)):
        assert lp_radial(w, u / np.linalg.norm(u), center=center) >= radius - 1e-7
    # ... and along the normal of some pair of generators (a facet normal) exactly the radius.
    reach = []
    for i in range(m):
        for j in range(i + 1, m):
            n = np.cross(w[:, i], w[:, j])
            n /= np.linalg.norm(n)
            reach += [lp_radial(w, n, center=center), lp_radial(w, -n, center=center)]
    assert min(reach) == pytest.approx(radius, rel=1e-7)


def test_ball_feasibility_matches_its_radius_and_sampled_surface_points():
    p = MECH.center
    r = ch.renderable_force_radius(MECH, p, min_tension=LO, max_tension=HI)
    assert ch.is_wrench_feasible(MECH, p, ForceBall(0.999 * r), min_tension=LO, max_tension=HI)
    assert not ch.is_wrench_feasible(MECH, p, ForceBall(1.001 * r), min_tension=LO, max_tension=HI)
    w = MECH.structure_matrix(p)
    rng = np.random.default_rng(5)
    for u in rng.normal(size=(40, 3)):
        assert lp_available(w, 0.999 * r * u / np.linalg.norm(u))


def test_box_of_forces_is_feasible_iff_all_its_corners_are():
    p = MECH.center
    w = MECH.structure_matrix(p)
    for half in (10.0, 30.0, 45.0, 70.0):
        box = ForcePolytope.box([half, half, half])
        assert box.vertices.shape == (8, 3)
        expected = all(lp_available(w, v) for v in box.vertices)
        assert ch.is_wrench_feasible(MECH, p, box, min_tension=LO, max_tension=HI) == expected
    assert ch.is_wrench_feasible(
        MECH, p, ForcePolytope.box([10, 10, 10]), min_tension=LO, max_tension=HI
    )
    assert not ch.is_wrench_feasible(
        MECH, p, ForcePolytope.box([70, 70, 70]), min_tension=LO, max_tension=HI
    )


def test_holding_ball_is_centred_on_the_weight():
    ball = ForceBall.holding(0.3, 10.0)
    np.testing.assert_allclose(ball.center, [0.0, 0.0, 0.3 * STANDARD_GRAVITY])
    assert ball.radius == 10.0


def test_batched_margin_equals_pointwise_margin_and_outside_is_infeasible():
    rng = np.random.default_rng(9)
    box = MECH.effective_anchors
    pts = rng.uniform(box.min(axis=0) - 0.2, box.max(axis=0) + 0.2, size=(300, 3))
    fs = ForceBall.holding(0.3, 5.0)
    batched = wrench_feasibility_margin(
        MECH, pts.reshape(3, 100, 3), fs, min_tension=LO, max_tension=HI
    )
    assert batched.shape == (3, 100)
    single = [wrench_feasibility_margin(MECH, q, fs, min_tension=LO, max_tension=HI) for q in pts]
    np.testing.assert_allclose(batched.ravel(), single)
    feasible = ch.is_wrench_feasible(MECH, pts, fs, min_tension=LO, max_tension=HI)
    assert not np.any(feasible & ~MECH.contains(pts))  # nothing outside the hull


def test_with_no_minimum_tension_and_a_tiny_ball_feasible_means_inside_the_hull():
    rng = np.random.default_rng(4)
    box = MECH.effective_anchors
    pts = rng.uniform(box.min(axis=0), box.max(axis=0), size=(2000, 3))
    feasible = ch.is_wrench_feasible(MECH, pts, ForceBall(1e-4), min_tension=0.0, max_tension=HI)
    inside = MECH.contains(pts)
    np.testing.assert_array_equal(feasible, inside)


def test_volume_converges_to_the_hull_volume():
    b = MECH.effective_anchors
    hull = abs(np.linalg.det(b[1:] - b[0])) / 6.0  # a tetrahedron's volume
    wmap = ch.workspace_map(MECH, ForceBall(1e-4), min_tension=0.0, max_tension=HI, resolution=0.03)
    assert wmap.volume == pytest.approx(hull, rel=0.02)
    assert wmap.feasible.shape == tuple(len(a) for a in wmap.axes)
    assert wmap.points.shape == (*wmap.feasible.shape, 3)
    # More force, less workspace.
    bigger = ch.workspace_map(
        MECH, ForceBall(20.0), min_tension=LO, max_tension=HI, resolution=0.03
    )
    assert 0 < bigger.volume < wmap.volume
    assert np.all(bigger.feasible <= wmap.feasible)


def test_condition_number_map_matches_the_mechanism_and_is_nan_outside():
    axes = workspace_grid(MECH, resolution=0.2)
    cond = ch.condition_number_map(MECH, axes)
    pts = np.stack(np.meshgrid(*axes, indexing="ij"), axis=-1)
    inside = MECH.contains(pts)
    assert np.all(np.isnan(cond[~inside]))
    np.testing.assert_allclose(cond[inside], MECH.condition_number(pts[inside]))
    assert np.all(cond[inside] >= 1.0)


def test_condition_number_map_is_one_at_the_centre_of_a_regular_tetrahedron():
    a = np.array([[1, 1, 1], [1, -1, -1], [-1, 1, -1], [-1, -1, 1]], dtype=float)
    mech = ch.Mechanism(a, 0.01 * a)
    axes = (np.array([0.0]), np.array([0.0]), np.array([0.0, 0.5]))
    cond = ch.condition_number_map(mech, axes)
    assert cond[0, 0, 0] == pytest.approx(1.0, abs=1e-12) and cond[0, 0, 1] > 1.0


def test_summary_of_the_paper_device(paper):
    fs = ForceBall.holding(paper.platform.mass + paper.sensor.handle_mass, 10.0)
    s = ch.workspace_summary(
        paper.mechanism,
        fs,
        min_tension=paper.actuator.min_tension,
        max_tension=paper.max_tension,
        resolution=0.08,
    )
    b = paper.mechanism.effective_anchors
    assert s.hull_volume == pytest.approx(abs(np.linalg.det(b[1:] - b[0])) / 6.0, rel=1e-12)
    assert 0 < s.feasible_volume < s.hull_volume
    assert 1.0 <= s.condition_number_min <= s.condition_number_center <= s.condition_number_max
    np.testing.assert_allclose(s.center, paper.mechanism.center)
    w = paper.mechanism.structure_matrix(s.center)
    # The reported force is reachable in random directions around the weight, and not much more.
    rng = np.random.default_rng(2)
    reach = [
        lp_radial(w, u / np.linalg.norm(u), center=fs.center) for u in rng.normal(size=(300, 3))
    ]
    assert min(reach) >= s.max_force_center - 1e-7
    assert min(reach) < 1.1 * s.max_force_center
    assert s.max_force_center > 10.0  # so the centre itself is feasible


def test_summary_of_an_eight_cable_mechanism_has_no_nan():
    mech = generic_mechanism(8, seed=8)
    s = ch.workspace_summary(mech, ForceBall(5.0), min_tension=LO, max_tension=HI, resolution=0.1)
    assert s.feasible_volume > 0
    assert np.isfinite([s.condition_number_min, s.condition_number_max, s.max_force_center]).all()


@pytest.mark.parametrize(
    ("make", "match"),
    [
        (lambda: ForceBall(-1.0), r"force_set.radius = -1.0: expected a finite number >= 0"),
        (lambda: ForceBall(float("nan")), "force_set.radius = nan"),
        (lambda: ForceBall(1.0, (0.0, 1.0)), r"force_set.center = \(0.0, 1.0\): expected 3"),
        (lambda: ForceBall.holding(-1.0, 1.0), r"mass = -1.0: expected a finite mass >= 0"),
        (lambda: ForcePolytope([[1.0, 2.0]]), r"force_set.vertices = \(1, 2\): expected a k x 3"),
        (lambda: ForcePolytope([[1.0, np.nan, 2.0]]), "force_set.vertices = .*finite forces"),
        (lambda: ForcePolytope.box([1.0, -1.0, 1.0]), "force_set.half_widths = .*>= 0"),
        (
            lambda: ch.is_wrench_feasible(
                MECH, MECH.center, "ball", min_tension=LO, max_tension=HI
            ),
            "force_set = 'str': expected a ForceBall or a ForcePolytope",
        ),
        (
            lambda: ch.is_wrench_feasible(
                MECH, [np.nan, 0, 0], ForceBall(1.0), min_tension=LO, max_tension=HI
            ),
            "position = .*finite coordinates",
        ),
        (
            lambda: ch.is_wrench_feasible(
                MECH, [0, 0], ForceBall(1.0), min_tension=LO, max_tension=HI
            ),
            r"position = \(2,\)",
        ),
        (
            lambda: ch.workspace_map(
                MECH, ForceBall(1.0), min_tension=LO, max_tension=HI, resolution=0
            ),
            "resolution = 0: expected a positive cell size",
        ),
        (
            lambda: workspace_grid(MECH, 0.1, bounds=[[0, 0, 0], [1, -1, 1]]),
            r"bounds = .*max > min",
        ),
        (
            lambda: ch.renderable_force_radius(MECH, MECH.center, min_tension=10, max_tension=10),
            "max_tension = 10.0: expected a tension greater than min_tension",
        ),
    ],
)
def test_bad_input_is_rejected_with_a_clear_message(make, match):
    with pytest.raises(ConfigurationError, match=match):
        make()
