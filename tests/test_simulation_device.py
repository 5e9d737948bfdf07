"""Tests of SimulatedDevice: the Device contract, encoders vs truth, and fault injection."""

import math

import numpy as np
import pytest

import cablehaptics as ch
from cablehaptics.errors import ConfigurationError, DeviceError
from cablehaptics.simulation import HandModel, SimulatedDevice

DT = 1e-3


@pytest.fixture(scope="module")
def spec():
    return ch.paper_device()


def _moving_device(spec, **kw):
    hand = HandModel.following([(0.0, (0, 0, 0)), (0.3, (0.08, -0.05, 0.04))], relative=True)
    return SimulatedDevice(spec, hand=hand, **kw)


def test_device_contract(spec):
    dev = SimulatedDevice(spec)
    assert isinstance(dev, ch.Device) and dev.simulated and dev.n_cables == 4
    assert dev.time() == 0.0
    # encoders initialised at the start pose: the true lengths there
    assert np.allclose(dev.read_cable_lengths(), spec.mechanism.cable_lengths(spec.home_position()))
    assert np.allclose(dev.spec.initial_lengths, dev.read_cable_lengths())
    dev.command_torques(dev.plant.initial_torques)
    dev.advance(DT)
    assert dev.time() == pytest.approx(DT)
    d = dev.diagnostics()
    for key in ("true_position", "tensions", "applied_torques", "hand_force", "true_velocity"):
        assert key in d
    assert len(d["tensions"]) == 4 and len(d["true_position"]) == 3
    assert all(isinstance(v, float) for v in d["tensions"])


def test_encoders_read_true_lengths_within_quantisation(spec):
    dev = _moving_device(spec)
    lpc = spec.reel.length_per_count
    ea = spec.cable_stiffness_ea
    worst = 0.0
    for _ in range(300):
        dev.command_torques([spec.min_torque * 2] * 4)
        dev.advance(DT)
        plant = dev.plant
        paid = np.array(plant.paid_out)
        read = np.array(dev.read_cable_lengths())
        drum = np.array(dev.spec.initial_lengths) + paid
        assert np.all(read <= drum + 1e-12) and np.all(drum - read < lpc)
        # against the true geometric lengths: one count plus the change of cable stretch
        true = np.array(plant.cable_lengths())
        stretch = np.abs(np.array(plant.tensions) / ea) * true + 5.0 / ea * true
        assert np.all(np.abs(read - true) < lpc + stretch)
        worst = max(worst, float(np.max(np.abs(paid))))
    assert worst > 0.02  # the hand really moved the cables


def test_velocity_is_count_difference_over_the_period(spec):
    dev = _moving_device(spec)
    lpc = spec.reel.length_per_count
    prev = dev.read_cable_lengths()
    for _ in range(100):
        dev.advance(DT)
        now = dev.read_cable_lengths()
        v = dev.read_cable_velocities()
        assert np.allclose(v, (np.array(now) - prev) / DT, atol=1e-9)
        counts = np.array(v) * DT / lpc
        assert np.allclose(counts, np.round(counts), atol=1e-6)
        prev = now


def test_torques_are_clipped_and_checked(spec):
    dev = SimulatedDevice(spec)
    dev.command_torques([5.0, -5.0, 0.1, 0.1])
    dev.advance(DT)
    assert dev.diagnostics()["applied_torques"] == (2.0, -2.0, 0.1, 0.1)
    with pytest.raises(DeviceError, match=r"torques\[1\] = nan"):
        dev.command_torques([0.1, math.nan, 0.1, 0.1])
    with pytest.raises(DeviceError, match="expected 4"):
        dev.command_torques([0.1, 0.1])
    with pytest.raises(DeviceError, match="control period"):
        dev.advance(2e-3)


def test_bad_construction_is_named(spec):
    with pytest.raises(ConfigurationError, match="plant"):
        SimulatedDevice(spec, plant="soft")
    with pytest.raises(ConfigurationError, match="no such option"):
        SimulatedDevice(spec, platform_inertia=1.0)
    with pytest.raises(ConfigurationError, match="hand"):
        SimulatedDevice(spec, hand=42)


def test_determinism_with_seed(spec):
    a, b = SimulatedDevice(spec, seed=3), SimulatedDevice(spec, seed=3)
    c = SimulatedDevice(spec, seed=4)
    for d in (a, b, c):
        for _ in range(5):
            d.advance(DT)
    assert a.read_force() == b.read_force() != c.read_force()


# ---------------------------------------------------------------------- faults
AT = 0.0105  # between two period boundaries: takes effect at 0.011


def _run_until(dev, t):
    while dev.time() < t - 1e-12:
        dev.advance(DT)


def test_sensor_nan_takes_effect_at_its_time(spec):
    dev = SimulatedDevice(spec)
    dev.schedule_fault("sensor_nan", AT, duration=0.005)
    _run_until(dev, 0.010)
    assert all(math.isfinite(v) for v in dev.read_force())
    dev.advance(DT)
    assert all(math.isnan(v) for v in dev.read_force())
    _run_until(dev, 0.0165)
    assert all(math.isfinite(v) for v in dev.read_force())  # the duration ended


def test_sensor_stale_freezes_the_reading(spec):
    dev = SimulatedDevice(spec)  # noisy: every fresh sample differs
    dev.schedule_fault("sensor_stale", AT)
    _run_until(dev, 0.010)
    last = dev.read_force()
    dev.advance(DT)
    assert dev.read_force() == last
    for _ in range(5):
        dev.advance(DT)
        assert dev.read_force() == last


def test_sensor_saturated_reads_the_range(spec):
    dev = SimulatedDevice(spec)
    dev.schedule_fault("sensor_saturated", AT)
    _run_until(dev, 0.010)
    assert max(abs(v) for v in dev.read_force()) < 1.0
    dev.advance(DT)
    assert [abs(v) for v in dev.read_force()] == [spec.sensor.range] * 3


def test_encoder_jump_takes_effect_at_its_time(spec):
    dev = SimulatedDevice(spec)
    dev.schedule_fault("encoder_jump", AT, cable=2, size=0.01)
    _run_until(dev, 0.010)
    before = dev.read_cable_lengths()
    dev.advance(DT)
    after = dev.read_cable_lengths()
    assert after[2] - before[2] == pytest.approx(0.01, abs=spec.reel.length_per_count)
    assert np.allclose(np.delete(after, 2), np.delete(before, 2), atol=1e-9)
    assert dev.read_cable_velocities()[2] == pytest.approx(0.01 / DT, rel=1e-3)


def test_cable_slack_cuts_the_cable_at_its_time(spec):
    dev = SimulatedDevice(spec)
    dev.schedule_fault("cable_slack", AT, cable=0)
    _run_until(dev, 0.011)
    assert dev.diagnostics()["tensions"][0] > 4.0
    dev.advance(DT)
    assert dev.diagnostics()["tensions"][0] == 0.0
    for _ in range(50):
        dev.advance(DT)
        assert dev.diagnostics()["tensions"][0] == 0.0
    # the platform, no longer held, moves away
    moved = np.subtract(dev.diagnostics()["true_position"], spec.home_position())
    assert np.linalg.norm(moved) > 1e-3


def test_fault_arguments_are_checked(spec):
    dev = SimulatedDevice(spec)
    with pytest.raises(ConfigurationError, match="fault = 'sensor_fire'"):
        dev.schedule_fault("sensor_fire", 0.1)
    with pytest.raises(ConfigurationError, match=r"encoder_jump.cable = 7: expected a cable"):
        dev.schedule_fault("encoder_jump", 0.1, cable=7, size=0.01)
    with pytest.raises(ConfigurationError, match=r"encoder_jump\.size"):
        dev.schedule_fault("encoder_jump", 0.1, cable=1)
    with pytest.raises(ConfigurationError, match=r"sensor_nan\.cable"):
        dev.schedule_fault("sensor_nan", 0.1, cable=1)
    with pytest.raises(ConfigurationError, match="at_time"):
        dev.schedule_fault("sensor_nan", -1.0)


_PARITY_SCRIPT = """
import json, sys
import cablehaptics as ch
from cablehaptics.simulation import HandModel, SimulatedDevice
out = []
for plant in ("lumped", "rigid"):
    hand = HandModel.following(
        [(0.0, (0, 0, 0)), (0.05, (0.05, -0.03, 0.02)), (0.1, (0.0, 0.04, -0.02))], relative=True
    )
    dev = SimulatedDevice(ch.paper_device(), plant=plant, hand=hand, seed=4)
    dev.schedule_fault("encoder_jump", 0.03, cable=1, size=0.002)
    dev.schedule_fault("cable_slack", 0.09, cable=3)
    for k in range(120):
        dev.command_torques([0.25 + 0.1 * (i == k % 4) for i in range(4)])
        dev.advance(1e-3)
    out.append(
        dev.read_cable_lengths() + dev.read_cable_velocities() + list(dev.read_force())
        + list(dev.diagnostics_values())
    )
json.dump(out, sys.stdout)
"""


@pytest.mark.skipif(not ch.simulation.HAVE_NUMBA, reason="needs numba for the jitted path")
def test_jitted_period_kernel_matches_the_pure_python_path():
    """The same device run jitted (this process) and in plain Python (a subprocess with
    CABLEHAPTICS_NO_NUMBA=1): the kernels are one source, so the runs agree (they are in fact
    bit-identical). Catches a stale on-disk kernel cache, too."""
    import json
    import os
    import subprocess
    import sys

    def run(env):
        done = subprocess.run(
            [sys.executable, "-c", _PARITY_SCRIPT], env=env, capture_output=True, text=True,
            check=True, timeout=300,
        )
        return json.loads(done.stdout)

    base = {k: v for k, v in os.environ.items() if k != "CABLEHAPTICS_NO_NUMBA"}
    jitted = run(base)
    plain = run({**base, "CABLEHAPTICS_NO_NUMBA": "1"})
    m = 4
    for fast, slow, n_diag in zip(jitted, plain, (15 + 5 * m, 28 + 5 * m), strict=True):
        assert len(fast) == len(slow) == 2 * m + 3 + n_diag
        assert np.allclose(fast, slow, rtol=1e-12, atol=1e-12)
    assert jitted[0][:m] != jitted[1][:m]  # two different plants really ran


@pytest.mark.parametrize("plant", ["lumped", "rigid"])
def test_diagnostics_dict_and_flat_values_agree(spec, plant):
    """diagnostics(), diagnostics_values() and diagnostics_layout() describe the same data,
    also between command_torques and advance (commanded: the new command; the rest: the last
    period), and the dict is new at every call."""
    dev = _moving_device(spec, plant=plant)
    for k in range(30):
        dev.command_torques([0.2 + 0.01 * k, 0.3, 0.25, 0.2])
        d = dev.diagnostics()
        assert d is not dev.diagnostics()
        flat = []
        for (key, size), (name, value) in zip(dev.diagnostics_layout(), d.items(), strict=True):
            assert key == name and (size == 0) == isinstance(value, float)
            assert size == 0 or (isinstance(value, tuple) and len(value) == size)
            flat += [value] if size == 0 else list(value)
        assert tuple(flat) == dev.diagnostics_values()
        assert d["commanded_torques"] == (0.2 + 0.01 * k, 0.3, 0.25, 0.2)
        assert d["true_position"] == dev.plant.position
        assert d["tensions"] == tuple(dev.plant.tensions)
        assert d["applied_torques"] == tuple(dev.plant.applied_torques)
        assert d["sensor_true_force"] == dev.plant.sensor_state
        dev.advance(DT)
