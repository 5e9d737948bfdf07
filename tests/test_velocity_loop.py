"""Tests of the velocity law (eq. 21), its sign convention, and the saturation (eq. 23)."""

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from cablehaptics.control import VelocityLoop, saturate, velocity_law
from cablehaptics.errors import ConfigurationError


def test_velocity_law_sign():
    # A cable paying out faster than desired is pulled harder; one reeling in faster, less.
    tau = velocity_law([0.2, -0.1, 0.0], [0.1, 0.0, 0.0], 2.0, feedforward=[0.0, 0.0, 0.5])
    np.testing.assert_allclose(tau, [0.2, -0.2, 0.5])


def _reel_closed_loop(law, gain, steps=400):
    """A mass on one cable pulled away from its reel by a constant force, under a velocity law.

    Ideal reel, rigid cable: I theta_ddot = r t - tau, rho = r theta, m rho_ddot = F - t; so
    (m + I / r^2) rho_ddot = F - tau / r. The torque is held over each 1 ms period.
    Returns the cable velocities at the end of each period.
    """
    inertia, radius, mass, force, dt, substeps = 6e-5, 0.02, 0.25, 10.0, 1e-3, 20
    m_eff = mass + inertia / radius**2
    rho_dot, desired, out = 0.0, 0.05, []
    for _ in range(steps):
        tau = law(rho_dot, desired, gain)
        for _ in range(substeps):
            rho_dot += dt / substeps * (force - tau / radius) / m_eff
        out.append(rho_dot)
        if not math.isfinite(rho_dot) or abs(rho_dot) > 1e6:
            break
    return np.array(out)


def test_sign_convention_closes_a_stable_loop_on_an_ideal_reel():
    loop = VelocityLoop(1.0, 0.0, 1e9)

    def ours(rho_dot, desired, gain):
        return loop.torques([rho_dot], [desired])[0][0]

    v = _reel_closed_loop(ours, 1.0)
    # Steady state: tau / r = F, so rho_dot = desired + F r / K_p.
    assert v[-1] == pytest.approx(0.05 + 10.0 * 0.02 / 1.0, rel=1e-6)

    def wrong_sign(rho_dot, desired, gain):
        return gain * (desired - rho_dot)

    diverged = _reel_closed_loop(wrong_sign, 1.0)
    assert abs(diverged[-1]) > 1e3  # the harness detects a sign error


def test_velocity_loop_floats_match_arrays():
    loop = VelocityLoop(3.0, 0.1, 2.0)
    rho_dot = [0.5, -0.3, 0.01, 0.7]
    desired = [0.1, 0.2, 0.0, -0.1]
    raw, sat = loop.torques_floats(rho_dot, desired)
    raw_a, sat_a = loop.torques(rho_dot, desired)
    np.testing.assert_allclose(raw, raw_a)
    np.testing.assert_allclose(sat, sat_a)
    np.testing.assert_allclose(sat, [1.2, 0.1, 0.1, 2.0])


_any_float = st.floats(allow_nan=True, allow_infinity=True)


@settings(max_examples=200, deadline=None)
@given(
    st.lists(_any_float, min_size=1, max_size=8),
    st.floats(0.0, 10.0),
    st.floats(1e-3, 10.0),
)
def test_saturation_never_commands_below_min_torque(torques, lo, span):
    hi = lo + span
    out = saturate(torques, lo, hi)
    assert np.all(out >= lo) and np.all(out <= hi)
    for t, s in zip(torques, out, strict=True):
        if lo <= t <= hi:
            assert s == t
    loop = VelocityLoop(1.0, lo, hi)
    _, sat = loop.torques_floats(torques, [0.0] * len(torques))
    assert all(lo <= s <= hi for s in sat)


@settings(max_examples=100, deadline=None)
@given(
    st.lists(st.floats(-1e3, 1e3), min_size=4, max_size=4),
    st.lists(st.floats(-1e3, 1e3), min_size=4, max_size=4),
    st.floats(1e-3, 1e3),
)
def test_no_input_gives_a_torque_below_min(rho_dot, desired, gain):
    loop = VelocityLoop(gain, 0.1, 2.0)
    _, sat = loop.torques(rho_dot, desired)
    assert np.all(sat >= 0.1) and np.all(sat <= 2.0)


def test_nan_torque_saturates_to_the_safe_minimum():
    np.testing.assert_array_equal(
        saturate([np.nan, np.inf, -np.inf], 0.1, 2.0), [0.1, 2.0, 0.1]
    )


@pytest.mark.parametrize(
    ("call", "match"),
    [
        (lambda: VelocityLoop(0.0, 0.1, 2.0), r"velocity_gain = 0\.0: expected a positive"),
        (lambda: VelocityLoop(1.0, -0.1, 2.0), r"min_torque = -0\.1: expected a non-negative"),
        (lambda: VelocityLoop(1.0, 0.5, 0.4), r"max_torque = 0\.4: expected more than"),
        (lambda: saturate([1.0], 2.0, 1.0), r"max_torque = 1\.0: expected more than"),
        (lambda: saturate([[1.0]], 0.0, 1.0), r"torques = .*1-D"),
        (lambda: velocity_law([0.0, 1.0], [0.0], 1.0), r"desired_cable_velocities = \[0\.0\]"),
        (lambda: velocity_law([np.nan], [0.0], 1.0), r"cable_velocities = \[nan\]"),
        (lambda: velocity_law([0.0], [0.0], 1.0, [1.0, 2.0]), r"feedforward = \[1\.0, 2\.0\]"),
    ],
)
def test_bad_inputs_are_rejected(call, match):
    with pytest.raises(ConfigurationError, match=match):
        call()
