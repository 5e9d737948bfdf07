"""A sensor dropout (a short burst of NaN readings) holds the handle, then recovers once the
readings have been good for ``dropout_recovery``; other faults still latch."""

import math

import numpy as np
import pytest

import cablehaptics as ch
from cablehaptics.experiments.scenarios import build_session, run_session
from cablehaptics.runtime import SafetySupervisor


@pytest.fixture(scope="module")
def spec():
    return ch.paper_device()


def feed(sup, spec, steps):
    """Step the supervisor through ``steps`` of "ok" / "nan" / "stale"; returns the modes."""
    lengths = spec.mechanism.cable_lengths(spec.home_position()).tolist()
    zero = [0.0] * spec.n_cables
    tau = (0.5 * (spec.min_torque + spec.actuator.max_torque),) * spec.n_cables
    from types import SimpleNamespace

    out = SimpleNamespace(position=tuple(spec.home_position()), torques=tau,
                          torques_unsaturated=tau, fk_residual=1e-6)
    modes, commands = [], []
    for k, kind in enumerate(steps):
        force = (math.nan, 0.0, 0.0) if kind == "nan" else (0.1 * math.sin(k), 0.2, 0.3)
        if kind == "stale":
            force = (1.0, 1.0, 1.0)
        ok = sup.check_inputs(1e-3 * k, lengths, zero, force)
        commands.append(sup.command(1e-3 * k, out if ok else None))
        modes.append(sup.mode_name)
    return modes, np.array(commands), tau


def test_a_5_ms_nan_burst_holds_then_recovers_after_the_stated_time(spec):
    sup = SafetySupervisor(spec, dropout_recovery=0.1)
    steps = ["ok"] * 20 + ["nan"] * 5 + ["ok"] * 150
    modes, commands, tau = feed(sup, spec, steps)
    assert modes[:20] == ["normal"] * 20
    assert modes[20:25] == ["hold"] * 5
    # 100 good steps (0.1 s at 1 kHz) after the burst, the hold ends: steps 25..124 still hold.
    assert modes[25:124] == ["hold"] * 99 and modes[124] == "normal"
    assert all(m == "normal" for m in modes[124:])
    np.testing.assert_array_equal(commands[20:124], spec.min_torque)
    np.testing.assert_array_equal(commands[125:], np.array([tau] * 50))
    names = [e["name"] for e in sup.events]
    assert names == ["sensor_nan", "sensor_recovered"]
    assert sup.events[1]["step"] == 124
    assert sup.events[1]["detail"]["good_seconds"] == pytest.approx(0.1)


def test_a_new_nan_restarts_the_recovery_time(spec):
    sup = SafetySupervisor(spec, dropout_recovery=0.05)
    modes, _, _ = feed(sup, spec, ["ok"] * 5 + ["nan"] * 2 + ["ok"] * 30 + ["nan"]
                       + ["ok"] * 60)
    assert modes[5 + 2 + 30] == "hold"  # the second NaN arrived before 50 good steps
    assert modes[38:87] == ["hold"] * 49 and modes[87] == "normal"


def test_dropout_with_another_fault_or_recovery_off_latches(spec):
    sup = SafetySupervisor(spec, dropout_recovery=None)
    modes, _, _ = feed(sup, spec, ["ok"] * 5 + ["nan"] * 5 + ["ok"] * 300)
    assert modes[-1] == "hold"
    sup = SafetySupervisor(spec, dropout_recovery=0.05, stale_steps=3)
    modes, _, _ = feed(sup, spec, ["ok"] * 5 + ["nan"] * 5 + ["stale"] * 10 + ["ok"] * 300)
    assert modes[-1] == "hold"  # a stale sensor during the dropout: the hold latches
    assert "sensor_recovered" not in [e["name"] for e in sup.events]


def test_closed_loop_on_the_simulated_device(spec):
    """End to end: the simulated sensor drops out for 5 ms; the run ends in normal mode."""
    session = build_session("free", hand=None)
    session.device.schedule_fault("sensor_nan", 0.2, duration=0.005)
    result = run_session(session, None, duration=0.6)
    names = [e["name"] for e in result.events if e["action"] != "log"]
    assert names == ["sensor_nan", "sensor_recovered"]  # (torque saturation is only logged)
    assert result.supervisor_mode == "normal"
    mode = result.log["supervisor_mode"]
    t = result.log["t"]
    held = t[mode == 2]
    assert held.min() == pytest.approx(0.2, abs=1.5e-3)
    assert held.max() == pytest.approx(0.2 + 0.005 + 0.1, abs=2.5e-3)
    assert np.all(mode[t > 0.31] == 0)
