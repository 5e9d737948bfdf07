"""The one-pose public calls (``cable_lengths``, ``jacobian``, ``forward_kinematics`` for a
single position), which run whole in a kernel: they must agree with the batched numpy path (an
independent implementation of eqs. 1 and 4), with finite differences, and keep the documented
errors."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from cablehaptics import KinematicsError, Mechanism, paper_device
from cablehaptics.kinematics import _kernels


def _mechanism(m: int, seed: int = 0) -> Mechanism:
    if m == 4:
        return paper_device().mechanism
    rng = np.random.default_rng(seed + m)
    angles = np.linspace(0.0, 2 * np.pi, m, endpoint=False)
    anchors = np.column_stack([np.cos(angles), np.sin(angles), np.where(np.arange(m) % 2, 2.0,
                                                                         0.0)])
    anchors += rng.normal(scale=0.05, size=anchors.shape)
    attachments = rng.normal(scale=0.05, size=(m, 3))
    return Mechanism(anchors, attachments)


def _inside(mech: Mechanism, rng: np.random.Generator, n: int) -> np.ndarray:
    b = mech.effective_anchors
    w = rng.dirichlet(np.ones(len(b)), size=n)
    return 0.5 * mech.center + 0.5 * (w @ b)


@pytest.mark.parametrize("m", [4, 5, 8])
def test_one_pose_lengths_and_jacobian_equal_the_batched_path(m):
    mech = _mechanism(m)
    rng = np.random.default_rng(1)
    for p in _inside(mech, rng, 50):
        batched_rho = mech.cable_lengths(p[None])[0]
        batched_j = mech.jacobian(p[None])[0]
        np.testing.assert_allclose(mech.cable_lengths(p), batched_rho, rtol=0, atol=1e-15)
        np.testing.assert_allclose(mech.jacobian(p), batched_j, rtol=0, atol=1e-15)
        # Any spelling of one pose takes the same path and gives the same numbers.
        for spelling in (p.tolist(), tuple(p), p.astype(np.float32).astype(float),
                         np.repeat(p, 2)[::2]):
            np.testing.assert_allclose(mech.cable_lengths(spelling),
                                       mech.cable_lengths(np.asarray(spelling, float)), atol=0)


@pytest.mark.parametrize("m", [4, 8])
def test_one_pose_jacobian_is_the_derivative_of_the_lengths(m):
    mech = _mechanism(m)
    p = _inside(mech, np.random.default_rng(2), 1)[0]
    h = 1e-6
    fd = np.column_stack([
        (mech.cable_lengths(p + h * e) - mech.cable_lengths(p - h * e)) / (2 * h)
        for e in np.eye(3)
    ])
    np.testing.assert_allclose(mech.jacobian(p), fd, atol=1e-8)


@pytest.mark.parametrize("m", [4, 5, 8])
def test_one_pose_forward_kinematics_round_trips_cold_and_warm(m):
    mech = _mechanism(m)
    rng = np.random.default_rng(3)
    for p in _inside(mech, rng, 40):
        rho = mech.cable_lengths(p)
        np.testing.assert_allclose(mech.forward_kinematics(rho), p, atol=1e-9)
        np.testing.assert_allclose(mech.forward_kinematics(rho, guess=p + 0.01), p, atol=1e-9)
        result = mech.solve_forward_kinematics(rho.tolist(), guess=tuple(p + 0.003))
        np.testing.assert_allclose(result.position, p, atol=1e-9)
        np.testing.assert_allclose(result.residuals, mech.cable_lengths(result.position) - rho,
                                   atol=1e-15)
        assert result.residual < 1e-9 and result.iterations >= 1


def test_noisy_lengths_give_the_least_squares_residuals():
    mech = _mechanism(8)
    rng = np.random.default_rng(4)
    p = _inside(mech, rng, 1)[0]
    rho = mech.cable_lengths(p) + rng.normal(scale=1e-4, size=8)
    result = mech.solve_forward_kinematics(rho)
    # At the least-squares optimum the residuals are orthogonal to the columns of J.
    np.testing.assert_allclose(mech.jacobian(result.position).T @ result.residuals, 0.0,
                               atol=1e-12)
    assert result.residual == pytest.approx(np.sqrt(np.mean(result.residuals**2)), rel=1e-6)


@pytest.mark.parametrize(
    ("lengths", "guess", "match"),
    [
        ([1.0, 1.0, np.nan, 1.0], None, "finite, non-negative"),
        ([1.0, 1.0, -1.0, 1.0], None, "finite, non-negative"),
        ([1.0, 1.0, 1.0], None, r"expected shape \(4,\)"),
        ("abcd", None, "expected 4 numbers"),
        ([1.24, 0.98, 1.53, 1.24], [0.5, np.inf, 0.7], "guess"),
        ([1.24, 0.98, 1.53, 1.24], [0.5, 0.7], "guess"),
        ([10.0, 0.1, 10.0, 0.1], None, "inconsistent|did not converge"),
    ],
)
def test_forward_kinematics_errors_are_kinematics_errors(lengths, guess, match):
    mech = paper_device().mechanism
    arg = np.asarray(lengths, dtype=float) if isinstance(lengths, list) else lengths
    with pytest.raises(KinematicsError, match=match):
        mech.forward_kinematics(arg, guess=guess)


def test_jacobian_on_an_effective_anchor_raises():
    mech = paper_device().mechanism
    with pytest.raises(KinematicsError, match="coincides with an effective anchor"):
        mech.jacobian(mech.effective_anchors[1].copy())


def test_non_finite_position_gives_nan_lengths_like_the_batched_path():
    mech = paper_device().mechanism
    p = np.array([np.nan, 0.5, 0.5])
    assert np.isnan(mech.cable_lengths(p)).all()
    assert np.isnan(mech.cable_lengths(p[None])).all()


@settings(max_examples=60, deadline=None)
@given(st.lists(st.floats(-3.0, 3.0), min_size=3, max_size=3))
def test_kernels_jitted_and_plain_python_agree(point):
    mech = paper_device().mechanism
    p = np.array(point)
    b = np.asarray(mech.effective_anchors, dtype=float).ravel()
    fast, plain = np.empty(4), np.empty(4)
    kernel = _kernels.pose_lengths
    kernel(b, 4, p, fast)
    getattr(kernel, "py_func", kernel)(b.tolist(), 4, p.tolist(), plain)
    np.testing.assert_array_equal(fast, plain)
