"""The safety supervisor: every fault gets its defined behaviour (with test doubles)."""

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

import cablehaptics as ch
from _runtime_fakes import FakeController, FakeDevice
from cablehaptics.errors import ConfigurationError
from cablehaptics.runtime import FAULTS, SafetySupervisor, load_log, run_loop


@pytest.fixture
def spec():
    return ch.paper_device()


def _run(spec, dev, sup, duration=0.5, ctrl=None, **kw):
    ctrl = ctrl or FakeController(spec)
    res = run_loop(dev, ctrl, duration=duration, supervisor=sup, **kw)
    return res, np.array(dev.commands)


def _first(res, name):
    events = [e for e in res.events if e["name"] == name]
    assert events, f"no {name} event in {[e['name'] for e in res.events]}"
    return events[0]


def _hold_from(spec, torques, k):
    np.testing.assert_array_equal(torques[k:], spec.min_torque)


@pytest.mark.parametrize("fault", ["sensor_nan", "sensor_saturated", "lengths_nan"])
def test_bad_sensor_data_holds_at_minimum_tension(spec, fault):
    dev = FakeDevice(spec)
    dev.inject(fault, 0.1)
    sup = SafetySupervisor(spec)
    res, torques = _run(spec, dev, sup, duration=0.3)
    name = "sensor_nan" if fault == "lengths_nan" else fault
    ev = _first(res, name)
    assert ev["action"] == "hold" and ev["step"] == 100
    assert np.all(torques[:100] > spec.min_torque)  # the controller's torques before
    _hold_from(spec, torques, 100)  # tau_min on every cable from the very step of the fault
    assert res.stopped_by is None and res.n_steps == 300  # holding, not stopping
    assert res.supervisor_mode == "hold"
    assert np.all(res.log["supervisor_mode"][100:] == 2)


def test_stale_sensor_holds_after_stale_steps(spec):
    dev = FakeDevice(spec)
    dev.inject("sensor_stale", 0.1)
    res, torques = _run(spec, dev, SafetySupervisor(spec, stale_steps=20), duration=0.3)
    ev = _first(res, "sensor_stale")
    assert ev["step"] == 100 + 20  # 20 repeats of the first stale reading
    assert ev["action"] == "hold"
    _hold_from(spec, torques, 120)
    assert np.all(torques[:120] > spec.min_torque)


def test_a_noiseless_sensor_is_not_stale_when_the_check_is_off(spec):
    res, _ = _run(spec, FakeDevice(spec, noise=False), SafetySupervisor(spec, stale_steps=None))
    assert res.events == []
    res, _ = _run(spec, FakeDevice(spec, noise=False), SafetySupervisor(spec, stale_steps=50))
    assert _first(res, "sensor_stale")["step"] == 50


def test_encoder_jump_ramps_to_zero_and_stops(spec, tmp_path):
    dev = FakeDevice(spec)
    dev.inject("encoder_jump", 0.1, cable=2, size=0.01)
    sup = SafetySupervisor(spec, ramp_time=0.05)
    res, torques = _run(spec, dev, sup, duration=1.0, log=tmp_path / "log")
    ev = _first(res, "encoder_jump")
    assert ev["action"] == "stop" and ev["detail"]["cable"] == 2
    assert ev["detail"]["change"] == pytest.approx(0.01, abs=1e-4)
    assert res.stopped_by == "encoder_jump" and res.n_steps == 100 + 50
    ramp = torques[100:, 0]
    np.testing.assert_allclose(ramp, torques[99, 0] * (1 - np.arange(1, 51) / 50))
    assert np.all(torques[-1] == 0.0)
    # The event is in the log's events file too.
    assert load_log(tmp_path / "log").events_named("encoder_jump")[0]["step"] == 100


def test_leaving_the_workspace_ramps_down_to_minimum_tension(spec):
    home = spec.home_position()
    mech = spec.mechanism
    dev = FakeDevice(spec, lambda t: (home[0], home[1], home[2] - 1.0 * t))
    sup = SafetySupervisor(spec, workspace_margin=0.02, ramp_time=0.1)
    res, torques = _run(spec, dev, sup, duration=0.8)
    ev = _first(res, "workspace_exit")
    k = ev["step"]
    p_in, p_out = res.log.vector("p")[k - 1], res.log.vector("p")[k]
    # Independent truth, Mechanism.contains: p_out is inside the hull but within the 2 cm
    # margin of its boundary; p_in (1 mm earlier) is more than ~2 cm from it.
    i = np.arange(2000) + 0.5
    phi, cos_t = np.pi * (1 + 5**0.5) * i, 1 - 2 * i / 2000
    sphere = np.column_stack(
        [np.cos(phi) * np.sqrt(1 - cos_t**2), np.sin(phi) * np.sqrt(1 - cos_t**2), cos_t]
    )
    assert mech.contains(p_out) and not np.all(mech.contains(p_out + 0.0201 * sphere))
    assert np.all(mech.contains(p_in + 0.0185 * sphere))
    assert ev["action"] == "ramp"
    ramp = torques[k : k + 101, 0]
    expected = spec.min_torque + (torques[k - 1, 0] - spec.min_torque) * (
        1 - np.arange(1, 102) / 100
    ).clip(0)
    np.testing.assert_allclose(ramp, expected, rtol=1e-12)
    _hold_from(spec, torques, k + 100)
    assert res.stopped_by is None


def test_slack_cable_is_detected_from_the_fk_residual_and_stops(spec):
    dev = FakeDevice(spec)
    dev.inject("cable_slack", 0.1, cable=2, accel=30.0)
    sup = SafetySupervisor(spec, ramp_time=0.02)
    res, torques = _run(spec, dev, sup, duration=1.0)
    ev = _first(res, "cable_slack")
    assert ev["action"] == "stop" and res.stopped_by == "cable_slack"
    # Detected within 50 ms of the cut (the reel winds in ~3.7 cm in that time).
    assert 100 < ev["step"] < 150
    assert ev["detail"]["fk_residual"] > sup.slack_residual == pytest.approx(4.82e-3)
    assert np.all(torques[-1] == 0.0)


def test_runaway_reel_is_slack(spec):
    sup = SafetySupervisor(spec, max_cable_speed=3.0)
    lengths = [1.0, 1.0, 1.0, 1.0]
    assert sup.check_inputs(0.0, lengths, [0.0, -3.5, 0.0, 0.0], (0.0, 0.0, 0.0))
    assert sup.events[0]["name"] == "cable_slack" and sup.events[0]["detail"]["cable"] == 1
    assert sup.mode_name == "stop"


def test_torque_saturation_is_logged_then_ramps_down_when_sustained(spec):
    dev = FakeDevice(spec)
    sup = SafetySupervisor(spec, saturation_timeout=0.1, ramp_time=0.05)
    res, torques = _run(spec, dev, sup, duration=0.3, ctrl=FakeController(spec, gain=0.5))
    first = _first(res, "torque_saturation")
    assert first["action"] == "log" and first["step"] == 0
    sustained = _first(res, "torque_saturation_sustained")
    assert sustained["action"] == "ramp" and sustained["step"] == 99
    np.testing.assert_array_equal(torques[:99, 3], spec.actuator.max_torque)  # clipped
    _hold_from(spec, torques, 99 + 50)


def test_supervisor_clips_out_of_range_torques(spec):
    class Wild(FakeController):
        def step(self, *a):
            out = super().step(*a)
            out.torques = (-1.0, 5.0, 0.5, 0.0)
            return out

    _res, torques = _run(spec, FakeDevice(spec), SafetySupervisor(spec), duration=0.01,
                         ctrl=Wild(spec))
    np.testing.assert_array_equal(torques[0], [spec.min_torque, 2.0, 0.5, spec.min_torque])


def test_non_finite_torques_are_a_controller_error(spec):
    class Broken(FakeController):
        def step(self, *a):
            out = super().step(*a)
            if self.calls > 10:
                out.torques = (math.nan,) * 4
            return out

    res, torques = _run(spec, FakeDevice(spec), SafetySupervisor(spec, ramp_time=0.01),
                        ctrl=Broken(spec))
    assert res.stopped_by == "controller_error"
    assert np.all(np.isfinite(torques))


def test_faults_latch_and_only_escalate(spec):
    sup = SafetySupervisor(spec)
    lengths = [1.0, 1.1, 1.2, 1.3]
    zero = [0.0] * 4
    sup.check_inputs(0.0, lengths, zero, (500.0, 0.0, 0.0))  # saturated -> hold
    assert sup.mode_name == "hold"
    sup.check_inputs(0.001, lengths, zero, (0.0, 0.0, 0.0))  # fine again: still hold
    assert sup.mode_name == "hold"
    sup.request_stop(0.002)
    assert sup.mode_name == "stop" and sup.stop_reason == "operator_stop"
    sup.check_inputs(0.003, lengths, zero, (math.nan, 0.0, 0.0))  # hold < stop: stays stop
    assert sup.mode_name == "stop"
    assert [e["escalated"] for e in sup.events] == [True, True, False]
    sup.reset()
    assert sup.mode_name == "normal" and sup.events == []


def test_events_are_rate_limited_but_counted(spec):
    sup = SafetySupervisor(spec, max_events_per_kind=3)
    for k in range(10):
        sup.on_overrun(k * 1e-3, 1e-4)
        sup.on_period_ok()
    assert sup.counts["loop_overrun"] == 10
    assert len([e for e in sup.events if e["name"] == "loop_overrun"]) == 3


def test_every_fault_has_a_defined_behaviour():
    assert {f.action for f in FAULTS.values()} <= {"hold", "ramp", "stop", "log"}
    names = {"sensor_nan", "sensor_stale", "sensor_saturated", "encoder_jump", "workspace_exit",
             "cable_slack", "torque_saturation", "loop_overrun", "operator_stop"}
    assert names <= set(FAULTS)


@settings(max_examples=200, deadline=None)
@given(st.tuples(*[st.floats(-0.5, 2.5)] * 3))
def test_workspace_facets_agree_with_mechanism_contains(p):
    spec = ch.paper_device()
    sup = SafetySupervisor(spec, workspace_margin=0.0)
    inside = all(a * p[0] + b * p[1] + c * p[2] + d <= 0 for a, b, c, d in sup._facets)
    near = min(abs(a * p[0] + b * p[1] + c * p[2] + d) for a, b, c, d in sup._facets)
    if near > 1e-9:
        assert inside == spec.mechanism.contains(p)


def test_workspace_box(spec):
    home = spec.home_position()
    dev = FakeDevice(spec, lambda t: (home[0] + 0.5 * t, home[1], home[2]))
    box = (home - 0.1, home + 0.1)
    res, _ = _run(spec, dev, SafetySupervisor(spec, workspace_box=box), duration=0.5)
    ev = _first(res, "workspace_exit")
    assert ev["step"] == pytest.approx(200, abs=1)  # x passes home + 0.1 at t = 0.2 s


def test_bad_parameters_name_the_field(spec):
    with pytest.raises(ConfigurationError, match=r"dt = 0: expected a positive number"):
        SafetySupervisor(spec, dt=0)
    with pytest.raises(ConfigurationError, match=r"stale_steps = 0: expected an integer >= 1"):
        SafetySupervisor(spec, stale_steps=0)
    with pytest.raises(ConfigurationError, match=r"saturation_fraction = 1.5"):
        SafetySupervisor(spec, saturation_fraction=1.5)
    with pytest.raises(ConfigurationError, match=r"workspace_box = .*lower < upper"):
        SafetySupervisor(spec, workspace_box=([1, 1, 1], [0, 2, 2]))
    with pytest.raises(ConfigurationError, match=r"ramp_time = inf: expected a finite"):
        SafetySupervisor(spec, ramp_time=math.inf)


_KINDS = ["ok", "ok", "ok", "ok", "nan_force", "saturated", "same_force", "nan_length",
          "jump", "inf_rate", "runaway", "outside", "residual", "demand", "low_torque",
          "nan_torque", "short"]


@settings(max_examples=60, deadline=None)
@given(st.lists(st.tuples(st.sampled_from(_KINDS), st.floats(-1.0, 1.0)), min_size=1,
                max_size=40))
def test_fast_paths_do_exactly_what_the_full_checks_do(kinds):
    """The supervisor's fast paths against its full checks (the reference), step by step."""
    from types import SimpleNamespace

    spec = ch.paper_device()
    fast = SafetySupervisor(spec, stale_steps=3, slack_steps=2, saturation_timeout=0.003)
    full = SafetySupervisor(spec, stale_steps=3, slack_steps=2, saturation_timeout=0.003)
    p0 = spec.home_position()
    lengths = spec.mechanism.cable_lengths(p0).tolist()
    m = spec.n_cables
    force = (1.0, 2.0, 3.0)
    tau_ok = (0.5 * (spec.min_torque + spec.actuator.max_torque),) * m
    for k, (kind, u) in enumerate(kinds):
        t = 1e-3 * k
        lengths = [v + 1e-4 * u for v in lengths]
        rates = [0.1 * u] * m
        force = (force[0] + u, 2.0, 3.0) if kind != "same_force" else force
        position = (float(p0[0]) + 0.01 * u, float(p0[1]), float(p0[2]))
        torques, demand, residual = tau_ok, tau_ok, 1e-5
        if kind == "nan_force":
            force = (math.nan, 0.0, 0.0)
        elif kind == "saturated":
            force = (spec.sensor.range, 0.0, 0.0)
        elif kind == "nan_length":
            lengths = [math.nan, *lengths[1:]]
        elif kind == "jump":
            lengths = [lengths[0] + 0.05, *lengths[1:]]
        elif kind == "inf_rate":
            rates = [math.inf, *rates[1:]]
        elif kind == "runaway":
            rates = [-10.0, *rates[1:]]
        elif kind == "outside":
            position = (10.0, 0.0, 0.0)
        elif kind == "residual":
            residual = 1.0
        elif kind == "demand":
            demand = (10.0 * spec.actuator.max_torque,) * m
        elif kind == "low_torque":
            torques = (-1.0,) * m
        elif kind == "nan_torque":
            torques = (math.nan,) * m
        elif kind == "short":
            rates = rates[:-1]
        out = SimpleNamespace(position=position, torques=torques, torques_unsaturated=demand,
                              fk_residual=residual)
        ok_fast = fast.check_inputs(t, list(lengths), rates, force)
        ok_full = full._check_inputs_full(t, list(lengths), rates, force)
        assert ok_fast == ok_full, (k, kind)
        cmd_fast = fast.command(t, out if ok_fast else None)
        cmd_full = full._command_full(t, out if ok_full else None)
        np.testing.assert_array_equal(cmd_fast, cmd_full)
        state = ("mode", "finished", "counts", "_active", "_same_force", "_last_force",
                 "_slack_count", "_saturated", "_last_torques", "_step")
        assert [getattr(fast, a) for a in state] == [getattr(full, a) for a in state], (k, kind)
    assert fast.events == full.events
