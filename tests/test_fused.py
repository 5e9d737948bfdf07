"""The fused simulation path against the period-by-period loop (the reference): same floats."""

import numpy as np
import pytest

from cablehaptics.errors import ConfigurationError, KinematicsError
from cablehaptics.experiments.scenarios import build_session
from cablehaptics.runtime import load_log, run_loop
from cablehaptics.simulation import HAVE_NUMBA

pytestmark = pytest.mark.skipif(not HAVE_NUMBA, reason="the fused path needs numba")

_TIMING = ("wall_time", "compute_time", "lateness")


def _run(plant, fused, *, fault=None, supervised=True, duration=0.4, log=None, **session):
    s = build_session("box_sphere", plant=plant, **session)
    if fault is not None:
        s.device.schedule_fault(fault[0], fault[1], **fault[2])
    res = run_loop(s.device, s.controller, duration=duration,
                   supervisor=s.supervisor if supervised else None, fused=fused, log=log)
    return res, s


def _table(res):
    log = res.log
    return np.column_stack([log[c] for c in log.columns if c not in _TIMING])


def _assert_same(a, b):
    ta, tb = _table(a), _table(b)
    assert ta.shape == tb.shape
    np.testing.assert_array_equal(ta, tb)  # bit-identical, NaN where NaN
    assert a.n_steps == b.n_steps and a.stopped_by == b.stopped_by
    assert a.supervisor_mode == b.supervisor_mode
    strip = [{k: v for k, v in e.items()} for e in a.events]
    assert strip == b.events  # the same events, steps, times and details


@pytest.mark.parametrize("plant", ["lumped", "rigid"])
@pytest.mark.parametrize(
    "fault",
    [
        None,
        ("sensor_stale", 0.2, {}),
        ("sensor_nan", 0.15, {"duration": 0.05}),
        ("sensor_saturated", 0.1, {}),
        ("encoder_jump", 0.2, {"cable": 1, "size": 0.01}),
        ("cable_slack", 0.2, {"cable": 2}),
        ("encoder_freeze", 0.2, {"cable": 1}),
        ("torque_ignored", 0.2, {"cable": 0}),
    ],
)
def test_fused_run_equals_the_period_by_period_run(plant, fault):
    ref, _ = _run(plant, False, fault=fault)
    fused, _ = _run(plant, None, fault=fault)
    assert ref.path == "per-period" and ref.fused_periods == 0
    assert fused.path == "fused" and fused.fused_periods > 0
    _assert_same(ref, fused)
    if fault is not None and fault[0] in ("encoder_freeze", "torque_ignored"):
        # injected only; the supervisor sees the frozen or unfollowed cable (or nothing yet)
        assert all(e["name"] == "encoder_frozen" for e in fused.events[:1])
    elif fault is not None:
        assert fused.events[0]["name"] == fault[0]
        # the period a fault is applied in, and every period from the first event on, run by
        # the reference code (the supervisor latches); a cut cable is found by the physics
        recovered = [e["step"] for e in fused.events if e["name"] == "sensor_recovered"]
        if not recovered:
            assert fused.fused_periods < fused.events[0]["step"]
        else:  # a sensor dropout ends the hold: from the recovery on, fused again
            held = recovered[0] - fused.events[0]["step"]
            assert fused.events[0]["step"] <= fused.fused_periods <= fused.n_steps - held


def test_unsupervised_and_on_disk_logs_are_identical_too(tmp_path):
    _run("lumped", False, supervised=False, log=tmp_path / "ref")
    fused, _ = _run("lumped", True, supervised=False, log=tmp_path / "fused")
    assert fused.fused_periods == fused.n_steps  # nothing stops an unsupervised run
    a, b = load_log(tmp_path / "ref"), load_log(tmp_path / "fused")
    assert len(a) == len(b) == 400
    for c in a.columns:
        if c not in _TIMING:
            np.testing.assert_array_equal(a[c], b[c])
    assert np.all(np.diff(b["wall_time"]) >= 0) and np.all(b["compute_time"] > 0)
    assert np.all(np.isnan(b["lateness"]))


@pytest.mark.parametrize(
    "fault", [("encoder_jump", 0.2, {"cable": 1, "size": 0.01}),
              ("encoder_jump", 0.05, {"cable": 3, "size": -0.002})]
)
def test_the_fused_path_gives_way_to_a_fault_and_resumes(fault):
    # unsupervised, nothing latches: only the period the fault is applied in runs by the
    # reference code (and the first, which starts every run)
    ref, _ = _run("lumped", False, fault=fault, supervised=False)
    fused, _ = _run("lumped", None, fault=fault, supervised=False)
    _assert_same(ref, fused)
    assert fused.fused_periods == fused.n_steps - 1


def test_a_failing_control_step_fails_the_same_way(tmp_path):
    # unsupervised, a cut cable lets the platform fall until forward kinematics fails: the
    # fused path hands the failing period to the reference code, which raises as it does alone
    for name, fused in (("ref", False), ("fused", None)):
        with pytest.raises(KinematicsError):
            _run("lumped", fused, fault=("cable_slack", 0.05, {"cable": 0}), supervised=False,
                 duration=2.0, log=tmp_path / name)
    a, b = load_log(tmp_path / "ref"), load_log(tmp_path / "fused")
    assert len(a) == len(b) > 50
    for c in a.columns:
        if c not in _TIMING:
            np.testing.assert_array_equal(a[c], b[c])


def test_fused_true_refuses_what_it_cannot_run():
    s = build_session("box_sphere", plant="rigid", device_options={"rigid_backend": "mujoco"})
    with pytest.raises(ConfigurationError, match="fused"):
        run_loop(s.device, s.controller, duration=0.01, fused=True)
    res = run_loop(s.device, s.controller, duration=0.01)  # auto: per period, and says why
    assert res.path == "per-period" and "kernel call" in res.path_note
    s = build_session("box_sphere")
    with pytest.raises(ConfigurationError, match="fused"):
        run_loop(s.device, s.controller, duration=0.01, fused=True, realtime=True)


def _recordings(task_kwargs, fused):
    from cablehaptics.environment import Plane, Scene
    from cablehaptics.experiments.recording import record_closed_loop
    from cablehaptics.simulation import HandModel

    k, cw = task_kwargs
    start = build_session("box_sphere").start_position
    wall_z = float(start[2]) - 0.02
    scene = Scene([Plane((0.0, 0.0, wall_z), (0.0, 0.0, 1.0), stiffness=k, damping=cw)],
                  mass=0.5, damping=4.0)
    hand = HandModel.following([(0.0, (0.0, 0.0, 0.0)), (0.1, (0.0, 0.0, 0.0)),
                                (0.4, (0.0, 0.0, -0.05))], relative=True)
    s = build_session(scene, hand=hand)

    def stop_rows(t, position, penetration):
        return penetration > 0.004  # stops the stiff, undamped strike on its way in

    return record_closed_loop(s.device, s.controller, 0.6, dt=s.dt, stop_rows=stop_rows,
                              fused=fused, extra=("reel_rates", "no_such_signal"))


@pytest.mark.parametrize("wall", [(2.0e4, 20.0), (5.0e5, 0.0)])
def test_recordings_are_identical_on_both_paths(wall):
    ref = _recordings(wall, False)
    fused = _recordings(wall, None)
    for name in ("time", "position", "true_position", "model_velocity", "sensor_force",
                 "contact_force", "in_contact", "penetration", "torques", "tensions",
                 "hand_force"):
        np.testing.assert_array_equal(getattr(ref, name), getattr(fused, name), err_msg=name)
    assert ref.extra.keys() == fused.extra.keys()
    for name in ref.extra:
        np.testing.assert_array_equal(ref.extra[name], fused.extra[name], err_msg=name)
    assert len(ref) == len(fused) > 100


@pytest.mark.parametrize("scene", ["push_box", "paddle"])
def test_a_failed_command_test_reruns_the_period_from_the_same_world(scene):
    # A workspace box the exploring hand leaves: the command test fails inside a fused chunk,
    # after the control step has moved the proxy (and the pushed box, or the paddle's remap);
    # the period is run again by the reference code, which must start from the same world.
    def run(fused):
        probe = build_session(scene, plant="lumped")
        p0 = probe.start_position
        s = build_session(scene, plant="lumped", supervisor_options={
            "workspace_box": (p0 - 0.06, p0 + 0.06)})
        return run_loop(s.device, s.controller, duration=3.0, supervisor=s.supervisor,
                        fused=fused)

    ref, fused = run(False), run(None)
    assert fused.fused_periods > 0
    assert any(e["name"] == "workspace_exit" for e in fused.events)
    _assert_same(ref, fused)
