"""Tests of the experiments' signal metrics against analytic truth."""

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from cablehaptics.errors import ConfigurationError
from cablehaptics.experiments import metrics


@given(
    amplitude=st.floats(0.01, 10.0),
    phase=st.floats(-3.1, 3.1),
    frequency=st.floats(0.5, 40.0),
    offset=st.floats(-5, 5),
    slope=st.floats(-1, 1),
)
@settings(max_examples=40, deadline=None)
def test_sine_fit_recovers_known_sine(amplitude, phase, frequency, offset, slope):
    t = np.arange(0.2, 2.2, 1e-3)
    y = offset + slope * (t - t[0]) + amplitude * np.sin(2 * np.pi * frequency * t + phase)
    fit = metrics.sine_fit(t, y, frequency)
    assert fit.amplitude == pytest.approx(amplitude, rel=1e-6)
    assert math.cos(fit.phase - phase) == pytest.approx(1.0, abs=1e-9)
    assert fit.slope == pytest.approx(slope, abs=1e-6)
    assert fit.residual_rms < 1e-6


def test_sine_fit_rejects_bad_input():
    with pytest.raises(ConfigurationError, match="frequency = -1"):
        metrics.sine_fit(np.arange(10.0), np.arange(10.0), -1)
    with pytest.raises(ConfigurationError, match=r"values .*one per time"):
        metrics.sine_fit(np.arange(10.0), np.arange(9.0), 1.0)
    with pytest.raises(ConfigurationError, match=r"values.*finite"):
        metrics.sine_fit(np.arange(10.0), [np.nan] * 10, 1.0)


def test_bandwidth_of_first_order_low_pass():
    fc = 7.0
    f = np.logspace(-1, 2, 60)
    gain_db = -10 * np.log10(1 + (f / fc) ** 2)  # |1 / (1 + j f/fc)|
    assert metrics.bandwidth_3db(f, gain_db) == pytest.approx(fc, rel=0.01)
    assert metrics.bandwidth_3db(f, np.zeros_like(f)) is None
    with pytest.raises(ConfigurationError, match="strictly increasing"):
        metrics.bandwidth_3db([2.0, 1.0], [0.0, -5.0])


def _ideal_bounce(m, k, c, h0, g=9.81, dt=1e-6, duration=1.5):
    """Semi-implicit Euler of a point mass on a spring-damper floor (no gravity in contact)."""
    z, v = h0, 0.0
    out = []
    for _ in range(int(duration / dt)):
        a = -g if z > 0 else (-k * z - c * v) / m
        v += a * dt
        z += v * dt
        out.append(z)
    return np.array(out[::20])


def test_restitution_and_apex_heights_match_an_integrated_ball():
    m, k, c, h0 = 1.0, 2.0e4, 20.0, 0.1
    e = metrics.contact_restitution(m, k, c)
    zeta = c / (2 * math.sqrt(k * m))
    assert e == pytest.approx(math.exp(-zeta * math.pi / math.sqrt(1 - zeta**2)))
    apexes = metrics.apex_heights(_ideal_bounce(m, k, c, h0))
    ref = metrics.reference_apex_heights(h0, e, len(apexes))
    assert len(apexes) >= 3
    np.testing.assert_allclose(apexes[:3], ref[:3], rtol=2e-3)


def test_restitution_rejects_overdamped_contact():
    with pytest.raises(ConfigurationError, match=r"damping = 1000.*critical"):
        metrics.contact_restitution(1.0, 100.0, 1000.0)


def test_apex_heights_skips_drop_and_truncated_flight():
    t = np.linspace(0, 3, 3001)
    h = np.abs(np.sin(np.pi * t)) * np.exp(-0.3 * np.floor(t)) - 1e-3
    # Flights start at t = 0 (skipped: the drop starts from rest at h = 0 here, so pad a drop).
    h = np.concatenate([[0.5, 0.2, -0.01], h[1:]])
    apexes = metrics.apex_heights(h)
    np.testing.assert_allclose(apexes, [1 - 1e-3, math.exp(-0.3) - 1e-3, math.exp(-0.6) - 1e-3],
                               rtol=1e-4)
    rising = np.concatenate([[0.3, -0.1], np.linspace(0.0, 0.2, 50)[1:]])
    assert metrics.apex_heights(rising) == []


def test_force_direction_jumps():
    forces = np.array([[0, 0, 1.0], [0, 0, 2.0], [1.0, 0, 0], [0, 0, 0], [0, 1.0, 0]])
    np.testing.assert_allclose(metrics.force_direction_jumps(forces), [0, 90, 0, 0], atol=1e-9)
    with pytest.raises(ConfigurationError, match="forces"):
        metrics.force_direction_jumps(np.zeros((4, 2)))


def test_port_energy_of_a_spring_is_its_potential():
    # A spring x(t) = A sin(w t) pushed by f = k x: energy in = k x^2 / 2 >= 0.
    k, a, w = 300.0, 0.01, 5.0
    t = np.linspace(0, 2, 20001)
    x = a * np.sin(w * t)
    v = a * w * np.cos(w * t)
    zeros = np.zeros_like(t)
    e = metrics.port_energy(t, np.column_stack([k * x, zeros, zeros]),
                            np.column_stack([v, zeros, zeros]))
    np.testing.assert_allclose(e, 0.5 * k * x**2, atol=1e-7)
    with pytest.raises(ConfigurationError, match="velocities"):
        metrics.port_energy(t, np.zeros((t.size, 3)), np.zeros((3, 3)))


def test_high_frequency_rms_separates_bands():
    dt = 1e-3
    t = np.arange(0, 2, dt)
    slow = 0.01 * np.sin(2 * np.pi * 2 * t)
    fast = 0.002 * np.sin(2 * np.pi * 60 * t)
    assert metrics.high_frequency_rms(slow + fast, dt, 20.0) == pytest.approx(
        0.002 / math.sqrt(2), rel=0.03)
    assert metrics.high_frequency_rms(slow, dt, 20.0) < 1e-5


def test_limit_cycle_amplitude_tells_sustained_from_decaying():
    dt = 1e-3
    t = np.arange(0, 1, dt)
    sustained = 1e-3 * np.sin(2 * np.pi * 40 * t)
    decaying = sustained * np.exp(-8 * t)
    last, prev = metrics.limit_cycle_amplitude(sustained, dt, window=0.25)
    assert last == pytest.approx(prev, rel=0.05)
    last, prev = metrics.limit_cycle_amplitude(decaying, dt, window=0.25)
    assert last < 0.2 * prev
    with pytest.raises(ConfigurationError, match="window"):
        metrics.limit_cycle_amplitude(sustained, dt, window=0.9)


@given(delay=st.floats(-2e-3, 2e-3), frequency=st.floats(2.0, 30.0))
@settings(max_examples=25, deadline=None)
def test_tracking_delay_recovers_a_known_shift(delay, frequency):
    t = np.arange(0.0, 0.4, 1e-4)
    reference = np.sin(2 * np.pi * frequency * t)
    signal = np.sin(2 * np.pi * frequency * (t - delay))
    d = metrics.tracking_delay(t, reference, signal, max_delay=3e-3, resolution=2e-5)
    assert d == pytest.approx(delay, abs=2e-5)


def test_tracking_delay_rejects_bad_input():
    t = np.arange(10.0)
    with pytest.raises(ConfigurationError, match="signal"):
        metrics.tracking_delay(t, t, t[:5], max_delay=1.0, resolution=0.1)
    with pytest.raises(ConfigurationError, match="max_delay"):
        metrics.tracking_delay(t, t, t, max_delay=-1.0, resolution=0.1)
