"""The safety check that compares the commanded motion with the measured one
(encoder_frozen), on the simulated device with its encoder_freeze and torque_ignored faults.
Truth: the simulated plant's true cable tensions."""

from __future__ import annotations

import pytest

from cablehaptics.experiments.scenarios import build_session, run_session


def _run(fault=None, at=1.0, cable=0, duration=None, plant="lumped", stop_at=None,
         controller_options=None, **supervisor_options):
    s = build_session("box_sphere", plant=plant, supervisor_options=supervisor_options,
                      controller_options=controller_options)
    if fault is not None:
        s.device.schedule_fault(fault, at, cable=cable)
    calls: list[float] = []
    if stop_at is not None:
        sup, command = s.supervisor, s.supervisor.command

        def command_with_stop(t, out):
            if t >= stop_at and sup.mode != 3:
                sup.request_stop(t)
            return command(t, out)

        sup.command = command_with_stop
    r = run_session(s, None, duration=duration)
    return s, r, calls


@pytest.mark.parametrize(("plant", "cable", "at"),
                         [("lumped", 0, 1.0), ("lumped", 0, 6.0), ("lumped", 2, 3.0),
                          ("lumped", 3, 8.0), ("rigid", 1, 2.2)])
def test_a_frozen_encoder_stops_before_the_tension_exceeds_the_maximum(plant, cable, at):
    s, r, _ = _run("encoder_freeze", at, cable, duration=at + 0.4, plant=plant)
    assert r.stopped_by == "encoder_frozen"
    first = r.events[0]
    assert first["name"] == "encoder_frozen" and first["detail"]["cable"] == cable
    # within 70 ms (67 ms at worst, rigid plant at 2.2 s, under the default full feed-forward,
    # whose drum asks to wind in a little later there than the static one's)
    assert at <= first["t"] < at + 0.07
    tensions = r.log.per_cable("tension")[round(at * 1000):]
    assert tensions.max() < s.spec.max_tension  # 58 N at worst over 48 cases


def test_without_the_check_a_frozen_encoder_overloads_its_cable():
    """The hazard the check removes: the same fault with the check disabled."""
    # under the static feed-forward with the paper's fixed torque floor, where the hazard
    # shows; with the tracking floor (the default) this fault left the cable at 42-48 N in
    # these 0.4 s: the floor follows the platform, not the frozen reading
    s, r, _ = _run("encoder_freeze", 1.0, 0, duration=1.4, follow_steps=10 ** 9,
                   follow_distance=1e9,
                   controller_options={"feedforward": "static", "tracking_floor": False})
    assert "encoder_frozen" not in [e["name"] for e in r.events]
    assert r.log.per_cable("tension")[1000:].max() > 3 * s.spec.max_tension  # 508 N


@pytest.mark.parametrize("plant", ["lumped", "rigid"])
def test_no_false_alarm_on_the_demo(plant):
    _, r, calls = _run(plant=plant)
    assert r.events == [] and r.stopped_by is None and calls == []


def test_a_stuck_motor_that_stalls_its_cable_is_caught_as_not_following():
    """A motor stuck at its torque while the controller drives its cable: the cable stops
    following and the reading stops changing, which encoder_frozen catches (the supervisor
    cannot tell a stuck torque otherwise; on hardware every stop ends with the drives
    disabled, which cuts a stuck power stage: tests/test_hardware_end_to_end.py)."""
    _, r, _ = _run("torque_ignored", 2.8, 0, duration=3.5)
    assert r.stopped_by == "encoder_frozen"
