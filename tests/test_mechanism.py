"""Mechanism: eq. (1) lengths, eq. (4) Jacobian, forward kinematics, rejection paths."""

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy.optimize import least_squares

from cablehaptics import ConfigurationError, KinematicsError, Mechanism
from reference import PAPER_ANCHORS

RNG_SEED = 20240611


def interior_points(mech, n, rng, margin=0.05):
    """Random points strictly inside the hull of the effective anchors (Dirichlet weights)."""
    b = mech.effective_anchors
    w = rng.dirichlet(np.ones(len(b)), size=n)
    w = margin / len(b) + (1 - margin) * w  # keep away from the faces
    return w @ b


def random_mechanism(m, seed):
    """m anchors spread on a 2 m sphere, small attachments: a generic m-cable mechanism."""
    rng = np.random.default_rng(seed)
    a = rng.normal(size=(m, 3))
    a = 1.0 + a / np.linalg.norm(a, axis=1, keepdims=True)
    r = 0.05 * rng.normal(size=(m, 3))
    return Mechanism(a, r)


def regular_tetrahedron():
    a = np.array([[1, 1, 1], [1, -1, -1], [-1, 1, -1], [-1, -1, 1]], dtype=float)
    return Mechanism(a, 0.01 * a)  # each vertex facing its reel: b_i = 0.99 a_i, still regular


# ---------------------------------------------------------------------- eq. (1), eq. (4)
def test_cable_lengths_match_a_direct_implementation_of_eq1(paper):
    mech = paper.mechanism
    rng = np.random.default_rng(RNG_SEED)
    p = interior_points(mech, 200, rng)
    got = mech.cable_lengths(p)
    for k in range(len(p)):
        for i in range(4):
            d = p[k] - mech.anchors[i] + mech.attachments[i]
            assert got[k, i] == pytest.approx(math.sqrt(d @ d), abs=1e-15)


def test_cable_lengths_are_batched_over_leading_axes(paper):
    mech = paper.mechanism
    p = interior_points(mech, 30, np.random.default_rng(1)).reshape(2, 5, 3, 3)
    out = mech.cable_lengths(p)
    assert out.shape == (2, 5, 3, 4)
    np.testing.assert_allclose(out.reshape(-1, 4), mech.cable_lengths(p.reshape(-1, 3)))
    assert mech.cable_lengths(p[0, 0, 0]).shape == (4,)


@pytest.mark.parametrize("m", [4, 5, 6, 8])
def test_jacobian_matches_central_finite_differences(m, paper):
    mech = paper.mechanism if m == 4 else random_mechanism(m, seed=m)
    rng = np.random.default_rng(RNG_SEED + m)
    h = 1e-6
    for p in interior_points(mech, 20, rng):
        jac = mech.jacobian(p)
        fd = np.empty((m, 3))
        for k in range(3):
            e = np.zeros(3)
            e[k] = h
            fd[:, k] = (mech.cable_lengths(p + e) - mech.cable_lengths(p - e)) / (2 * h)
        np.testing.assert_allclose(jac, fd, atol=1e-8)
        np.testing.assert_allclose(mech.structure_matrix(p), -jac.T)


def test_rho_dot_equals_jacobian_times_p_dot_eq3(paper):
    mech = paper.mechanism
    rng = np.random.default_rng(3)
    p, v = mech.center, rng.normal(size=3)
    dt = 1e-7
    rho_dot = (mech.cable_lengths(p + v * dt) - mech.cable_lengths(p - v * dt)) / (2 * dt)
    np.testing.assert_allclose(mech.jacobian(p) @ v, rho_dot, atol=1e-7)


def test_condition_number_is_one_at_the_centre_of_a_regular_tetrahedron():
    # J^T J = (4/3) I there: the unit vectors of a regular tetrahedron form a tight frame.
    mech = regular_tetrahedron()
    assert mech.condition_number([0.0, 0.0, 0.0]) == pytest.approx(1.0, abs=1e-12)
    off = mech.condition_number(np.array([[0.3, 0.0, 0.0], [0.0, 0.0, 0.0]]))
    assert off.shape == (2,) and off[0] > 1.01 and off[1] == pytest.approx(1.0)


def test_jacobian_is_undefined_on_an_effective_anchor(paper):
    with pytest.raises(KinematicsError, match="coincides with an effective anchor"):
        paper.mechanism.jacobian(paper.mechanism.effective_anchors[1])


def test_contains_inside_and_outside(paper):
    mech = paper.mechanism
    assert mech.contains(mech.center) is True
    assert mech.contains([5.0, 5.0, 5.0]) is False
    inside = mech.contains(interior_points(mech, 50, np.random.default_rng(2)))
    assert inside.all()


# ---------------------------------------------------------------------- forward kinematics
@pytest.fixture(scope="module")
def workspace_samples():
    import cablehaptics as ch

    mech = ch.paper_device().mechanism
    p = interior_points(mech, 10_000, np.random.default_rng(RNG_SEED), margin=0.02)
    return mech, p, mech.cable_lengths(p)


def test_forward_kinematics_round_trip_cold_10000_points(workspace_samples):
    mech, p, lengths = workspace_samples
    got = np.array([mech.forward_kinematics(rho) for rho in lengths])
    assert np.abs(got - p).max() < 1e-9


def test_forward_kinematics_round_trip_warm_started_10000_points(workspace_samples):
    mech, p, lengths = workspace_samples
    rng = np.random.default_rng(7)
    # The last pose of a 1 kHz loop at up to 1 m/s: within 1 mm of the answer.
    guesses = p + rng.uniform(-1e-3, 1e-3, size=p.shape)
    out = [
        mech.fk_floats(rho, x, y, z)
        for rho, (x, y, z) in zip(lengths.tolist(), guesses.tolist(), strict=True)
    ]
    got = np.array([o[:3] for o in out])
    iterations = np.array([o[4] for o in out])
    assert all(o[5] for o in out)
    assert np.abs(got - p).max() < 1e-9
    assert iterations.max() <= 4  # "a few iterations"
    # The public API with a guess gives the same answer.
    warm = mech.forward_kinematics(lengths[0], guess=guesses[0])
    np.testing.assert_allclose(warm, p[0], atol=1e-9)


def test_warm_start_along_a_path_of_0_1_mm_steps_takes_at_most_two_iterations(paper):
    from cablehaptics.bench.kinematics import fk_path

    mech = paper.mechanism
    path = fk_path(mech, 500)
    x, y, z = path[0]
    for p, rho in zip(path[1:], mech.cable_lengths(path[1:]).tolist(), strict=True):
        x, y, z, _, its, ok = mech.fk_floats(rho, x, y, z)
        assert ok and its <= 2
        assert abs(x - p[0]) + abs(y - p[1]) + abs(z - p[2]) < 3e-9


@pytest.mark.parametrize("m", [5, 6, 8])
def test_forward_kinematics_round_trip_for_more_cables(m):
    mech = random_mechanism(m, seed=100 + m)
    p = interior_points(mech, 300, np.random.default_rng(m))
    for q, rho in zip(p, mech.cable_lengths(p), strict=True):
        res = mech.solve_forward_kinematics(rho)
        assert np.abs(res.position - q).max() < 1e-9
        assert res.residual < 1e-9 and res.residuals.shape == (m,)


def _scipy_least_squares_pose(mech, rho, start):
    b = mech.effective_anchors
    return least_squares(
        lambda q: np.linalg.norm(q - b, axis=1) - rho, start, xtol=1e-15, ftol=1e-15, gtol=1e-15
    ).x


@pytest.mark.parametrize("m", [4, 6])
def test_noisy_lengths_give_the_least_squares_pose_and_its_residual(m, paper):
    mech = paper.mechanism if m == 4 else random_mechanism(m, seed=3)
    rng = np.random.default_rng(11)
    for q in interior_points(mech, 20, rng):
        rho = mech.cable_lengths(q) + rng.normal(scale=1e-3, size=m)
        res = mech.solve_forward_kinematics(rho)
        e = mech.cable_lengths(res.position) - rho
        # First-order optimality of min |rho(p) - lengths|^2: J^T e = 0.
        assert np.abs(mech.jacobian(res.position).T @ e).max() < 1e-9
        np.testing.assert_allclose(res.residuals, e, atol=1e-12)
        assert res.residual == pytest.approx(np.sqrt(np.mean(e**2)), rel=1e-6, abs=1e-12)
        np.testing.assert_allclose(
            res.position, _scipy_least_squares_pose(mech, rho, q), atol=1e-8
        )
        assert res.residual > 1e-6  # m > 3 cables: the noisy lengths are inconsistent


def test_inconsistent_redundant_lengths_report_a_positive_residual(paper):
    mech = paper.mechanism
    rho = mech.cable_lengths(mech.center)
    rho[2] += 5e-3  # one cable 5 mm too long: no pose has these four lengths
    res = mech.solve_forward_kinematics(rho)
    assert res.residual > 1e-4
    e = mech.cable_lengths(res.position) - rho
    assert np.abs(mech.jacobian(res.position).T @ e).max() < 1e-9
    assert res.residual == pytest.approx(np.sqrt(np.mean(e**2)), rel=1e-6)


def test_garbage_lengths_raise_with_lengths_and_residual(paper):
    mech = paper.mechanism
    rho = np.array([0.1, 0.1, 0.1, 0.1])  # four short cables from anchors ~2 m apart
    with pytest.raises(KinematicsError, match=r"RMS residual .* m") as info:
        mech.forward_kinematics(rho)
    assert info.value.residual > 1e-2
    np.testing.assert_array_equal(info.value.lengths, rho)
    assert "0.1" in str(info.value)


def test_non_convergence_raises_naming_lengths_and_residual(paper):
    mech = paper.mechanism
    rho = mech.cable_lengths(mech.center) + np.array([0.0, 0.0, 0.3, 0.0])
    with pytest.raises(KinematicsError, match="did not converge in 1 iterations") as info:
        mech.forward_kinematics(rho, guess=[3.0, -2.0, 4.0], max_iterations=1)
    assert info.value.residual is not None and info.value.residual > 0
    assert info.value.lengths is not None


@pytest.mark.parametrize(
    ("lengths", "match"),
    [
        ([1.0, np.nan, 1.0, 1.0], "finite, non-negative"),
        ([1.0, -1.0, 1.0, 1.0], "finite, non-negative"),
        ([1.0, 1.0, 1.0], r"expected shape \(4,\)"),
        ("abcd", "expected 4 numbers"),
    ],
)
def test_malformed_lengths_raise(paper, lengths, match):
    with pytest.raises(KinematicsError, match=match):
        paper.mechanism.forward_kinematics(lengths)


def test_malformed_guess_raises(paper):
    rho = paper.mechanism.cable_lengths(paper.mechanism.center)
    with pytest.raises(KinematicsError, match="guess"):
        paper.mechanism.forward_kinematics(rho, guess=[0.0, np.inf, 0.0])


@settings(max_examples=60, deadline=None)
@given(
    st.lists(st.floats(0.05, 1.0), min_size=4, max_size=4),
    st.floats(-3e-3, 3e-3),
)
def test_property_fk_inverts_lengths_from_any_interior_point(weights, offset):
    import cablehaptics as ch

    mech = ch.paper_device().mechanism
    w = np.array(weights) / np.sum(weights)
    p = w @ mech.effective_anchors
    rho = mech.cable_lengths(p)
    np.testing.assert_allclose(mech.forward_kinematics(rho), p, atol=1e-9)
    np.testing.assert_allclose(mech.forward_kinematics(rho, guess=p + offset), p, atol=1e-9)


# ---------------------------------------------------------------------- rejection paths
# Distinct small attachments (coinciding attachments are rejected too).
ATTACH = 0.01 * np.arange(12.0).reshape(4, 3)


@pytest.mark.parametrize(
    ("anchors", "attachments", "field", "match"),
    [
        (PAPER_ANCHORS[:3], ATTACH[:3], "anchors", "at least 4 points"),
        (PAPER_ANCHORS, np.r_[ATTACH, [[0.5, 0, 0]]], "attachments", "one attachment per anchor"),
        (PAPER_ANCHORS[:, :2], ATTACH, "anchors", r"m x 3 array of points"),
        (np.r_[PAPER_ANCHORS[:3], [[np.nan, 0, 0]]], ATTACH, "anchors", "finite coordinates"),
        ([["a", "b", "c"]] * 4, ATTACH, "anchors", "array of numbers"),
        (np.r_[PAPER_ANCHORS[:3], PAPER_ANCHORS[:1]], ATTACH, r"anchors\[0\]", "coincide"),
        (
            [[0, 0, 0], [1, 0, 0], [0, 1, 0], [1, 1, 0], [0.5, 0.5, 0]],
            [[0.01, 0, 0.1], [0.02, 0, 0.2], [0.03, 0, 0.3], [0.04, 0, 0.4], [0.05, 0, 0.5]],
            "anchors",
            "coplanar",
        ),
    ],
)
def test_mechanism_rejects_bad_geometry(anchors, attachments, field, match):
    with pytest.raises(ConfigurationError, match=match) as info:
        Mechanism(anchors, attachments)
    assert info.value.field.startswith(field.replace("\\", ""))


def test_point_platform_with_coincident_attachments_is_accepted():
    mech = Mechanism(PAPER_ANCHORS, np.zeros((4, 3)))
    p = np.array([0.5, 0.8, 0.9])
    np.testing.assert_allclose(mech.cable_lengths(p), np.linalg.norm(p - PAPER_ANCHORS, axis=1))


def test_coincident_effective_anchors_are_rejected():
    # Distinct anchors, but a_0 - r_0 == a_1 - r_1.
    r = np.zeros((4, 3))
    r[1] = PAPER_ANCHORS[1] - PAPER_ANCHORS[0]
    match = r"anchors - attachments\[0\], anchors - attachments\[1\].*coincide"
    with pytest.raises(ConfigurationError, match=match):
        Mechanism(PAPER_ANCHORS, r)


def test_attachments_that_make_the_effective_anchors_coplanar_are_rejected():
    # a_i - r_i all on z = 0 although the anchors themselves span space.
    r = np.zeros((4, 3))
    r[:, 0] = [0.01, 0.02, 0.03, 0.04]
    r[:, 2] = PAPER_ANCHORS[:, 2]
    with pytest.raises(ConfigurationError, match="coplanar"):
        Mechanism(PAPER_ANCHORS, r)


def test_position_of_the_wrong_shape_is_rejected(paper):
    with pytest.raises(ConfigurationError, match=r"position = .*shape \(\.\.\., 3\)"):
        paper.mechanism.cable_lengths([1.0, 2.0])
