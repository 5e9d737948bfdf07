"""The live view's loop side: the seqlocked snapshot, the live hand, the loop hook, requests,
and the viewer process's lifetime (deterministic: simulated time, no browser)."""

from __future__ import annotations

import asyncio
import math
import os
import signal
import subprocess
import sys
import textwrap
import time
from pathlib import Path

import numpy as np
import pytest

from cablehaptics.errors import ConfigurationError
from cablehaptics.experiments.scenarios import build_session, run_session
from cablehaptics.runtime import run_loop
from cablehaptics.viewer import (
    EXTRA_FIELDS,
    LiveTarget,
    LoopLink,
    SnapshotChannel,
    live_session,
)
from cablehaptics.viewer.live import view_meta

SRC = str(Path(__file__).resolve().parents[1] / "src")


# ---------------------------------------------------------------------- the live target
def test_live_target_small_step_is_the_critically_damped_response():
    """Below the limits the filter is x(t) = r (1 - (1 + w t) e^(-w t)) (analytic)."""
    tgt = LiveTarget((0.0, 0.0, 0.0), bandwidth=10.0, max_speed=10.0, max_acceleration=1e3)
    tgt.set_target((0.01, 0.0, 0.0))
    w = 10.0
    for t in np.arange(0.001, 1.0, 0.001):
        x = tgt(t)[0]
        exact = 0.01 * (1.0 - (1.0 + w * t) * math.exp(-w * t))
        assert abs(x - exact) < 1e-4  # 1 % of the step (semi-implicit Euler, w h = 0.01)
    # critically damped: no overshoot
    assert max(tgt(t)[0] for t in np.arange(1.0, 3.0, 0.01)) <= 0.01 + 1e-12


def test_live_target_jump_respects_speed_and_acceleration_limits():
    tgt = LiveTarget((0.5, 0.5, 0.5), max_speed=0.4, max_acceleration=3.0)
    tgt.set_target((0.8, 0.5, 0.9))  # a 0.5 m jump
    ts = np.arange(0.001, 4.0, 0.001)
    xs, vs = [], []
    for t in ts:
        xs.append(tgt(t))
        vs.append(tgt.rate(t))
    xs, vs = np.array(xs), np.array(vs)
    speed = np.linalg.norm(vs, axis=1)
    assert speed.max() <= 0.4 + 1e-9
    acc = np.linalg.norm(np.diff(vs, axis=0), axis=1) / 1e-3
    assert acc.max() <= 3.0 + 1e-6
    # its rate is the derivative of its position (finite differences)
    fd = np.diff(xs, axis=0) / 1e-3
    assert np.allclose(fd, vs[1:], atol=1e-9)
    assert np.allclose(xs[-1], (0.8, 0.5, 0.9), atol=1e-4)
    with pytest.raises(ConfigurationError):
        tgt.set_target((0.0, math.nan, 0.0))


# ---------------------------------------------------------------------- the seqlock
_WRITER = textwrap.dedent("""
    import sys, time
    import numpy as np
    from cablehaptics.viewer.snapshot import SnapshotChannel, EXTRA_FIELDS
    ch = SnapshotChannel(name=sys.argv[1])
    n = ch.n_columns
    extras = [0.0] * (len(EXTRA_FIELDS) - 2)
    end = time.monotonic() + float(sys.argv[2])
    k = 0
    while time.monotonic() < end:
        k += 1
        rec = np.full(n, float(k)).tobytes()
        extras[0] = float(k)
        ch.write_record(rec, extras)
        if k % 2:
            ch.write_values(np.full(n, float(-k)), [float(-k)] + extras[1:])
    ch.close()
    print(k)
""")


def test_seqlock_never_yields_a_torn_snapshot():
    """A writer process publishes records whose values are all equal (and whose extras carry
    the same number) as fast as it can; every snapshot the reader gets is whole."""
    n = 4000  # 32 kB: a copy takes long enough for an unguarded reader to see tearing
    with SnapshotChannel(n) as ch:
        writer = subprocess.Popen([sys.executable, "-c", _WRITER, ch.name, "1.0"],
                                  env={**os.environ, "PYTHONPATH": SRC},
                                  stdout=subprocess.PIPE, text=True)
        reads = torn_raw = 0
        seen = set()
        rec0 = 16
        raw = ch._a
        try:
            while writer.poll() is None:
                snap = ch.read_snapshot()
                if snap is not None:
                    rec, extras = snap
                    assert np.all(rec == rec[0]), "torn record"
                    assert extras["target_x"] == rec[0], "record and extras from two writes"
                    reads += 1
                    seen.add(rec[0])
                # the same region read without the sequence check, for comparison
                block = raw[rec0 : rec0 + n].copy()
                torn_raw += int(not np.all(block == block[0]))
        finally:
            out, _ = writer.communicate(timeout=30)
    assert writer.returncode == 0
    assert int(out) > 100
    assert reads > 100 and len(seen) > 10
    print(f"reads {reads}, distinct {len(seen)}, torn unguarded reads {torn_raw}")


def test_control_block_round_trip_and_counters():
    with SnapshotChannel(10) as ch:
        other = SnapshotChannel(name=ch.name)
        other.write_control(target_x=0.1, target_y=0.2, target_z=0.3, target_set=1.0)
        other.write_control(reset=1.0)
        other.write_control(reset=1.0, stop=1.0)
        c = ch.control()
        assert (c["target_x"], c["target_y"], c["target_z"]) == (0.1, 0.2, 0.3)
        assert c["reset"] == 2.0 and c["stop"] == 1.0 and c["requests"] == 2.0
        with pytest.raises(ConfigurationError):
            other.write_control(nonsense=1.0)
        assert ch.read_control() is not None  # a failed write leaves the block readable
        other.close()
    with pytest.raises(ConfigurationError):
        SnapshotChannel(name="cablehaptics-no-such-block")


# ---------------------------------------------------------------------- the loop hook
def _same_log(a, b):
    skip = {"wall_time", "compute_time", "lateness"}
    for c in a.columns:
        if c not in skip:
            assert np.array_equal(a[c], b[c], equal_nan=True), c


def test_observer_does_not_change_the_run_and_sees_every_tenth_period():
    base = build_session("box_sphere", seed=1)
    plain = run_session(base, None, duration=0.3)
    s = build_session("box_sphere", seed=1)
    n = view_meta(s)["columns"]
    with SnapshotChannel(len(n)) as ch:
        link = LoopLink(ch, device=s.device, supervisor=s.supervisor, every=10)
        calls = []

        def observer(t, rec):
            calls.append(t)
            return link(t, rec)

        observer.every = 10
        viewed = run_session(s, None, duration=0.3, observer=observer)
        rec, extras = ch.read_snapshot()
        assert extras["writes"] == 30
        # the last snapshot is the log's record at the last multiple of 10 periods
        np.testing.assert_array_equal(rec, viewed.log.data[290])
    assert len(calls) == 30 and calls[1] == pytest.approx(0.010)
    _same_log(plain.log, viewed.log)


# ---------------------------------------------------------------------- the gizmo drives the hand
def test_gizmo_drag_server_side_moves_the_handle_to_the_target():
    """The gizmo's update message, handled by the viser server exactly as one from a browser,
    sets the target; the simulated handle (true pose) converges to it, without the force
    spike an unfiltered jump gives."""
    pytest.importorskip("viser")
    from viser import _messages

    from cablehaptics.viewer.app import ViewerApp, make_server

    session, target = live_session("box_sphere")
    meta = view_meta(session, live_hand=True)
    goal = np.asarray(session.start_position) + np.array([0.0, -0.12, 0.08])
    with SnapshotChannel(len(meta["columns"])) as ch:
        server = make_server("127.0.0.1", 0)
        try:
            app = ViewerApp(server, meta, ch)
            msg = _messages.TransformControlsUpdateMessage(
                name="/hand_target", wxyz=(1.0, 0.0, 0.0, 0.0), position=tuple(goal))
            fut = asyncio.run_coroutine_threadsafe(
                server.scene._handle_transform_controls_updates(0, msg), server._event_loop)
            fut.result(timeout=10)
            deadline = time.monotonic() + 10
            while ch.control()["target_set"] < 1 and time.monotonic() < deadline:
                time.sleep(0.01)
            c = ch.control()
            assert np.allclose((c["target_x"], c["target_y"], c["target_z"]), goal)
            link = LoopLink(ch, target=target, controller=session.controller,
                            device=session.device, supervisor=session.supervisor)
            result = run_session(session, None, duration=3.0, observer=link)
            # the view renders what the loop published
            snap = ch.read_snapshot()
            app.render(*snap)
            assert app.frames == 1
        finally:
            server.stop()
    log = result.log
    true_end = log.vector("true_p")[-1]
    assert np.linalg.norm(true_end - goal) < 1e-3
    assert result.stopped_by is None and result.events == []
    peak = np.max(np.linalg.norm(log.vector("f_sensor"), axis=1))
    # the same jump given to the hand unfiltered
    from cablehaptics.simulation import HandModel

    raw = build_session("box_sphere", hand=HandModel.following(lambda t: tuple(goal)))
    raw_peak = np.max(np.linalg.norm(run_session(raw, None, duration=0.5).log.vector(
        "f_sensor"), axis=1))
    print(f"sensor force peak: {peak:.2f} N smoothed, {raw_peak:.2f} N unfiltered jump")
    assert raw_peak > 10.0
    assert peak < 0.5 * raw_peak


# ---------------------------------------------------------------------- requests
def _run_with_requests(duration=0.6, **control):
    session, target = live_session("box_sphere")
    cols = view_meta(session)["columns"]
    ch = SnapshotChannel(len(cols))
    ch.write_control(**control)
    link = LoopLink(ch, target=target, controller=session.controller, device=session.device,
                    supervisor=session.supervisor)
    result = run_session(session, None, duration=duration, observer=link)
    snap = ch.read_snapshot()
    ch.close()
    return session, link, result, snap


def test_stop_request_ends_the_run():
    _s, _link, result, _snap = _run_with_requests(stop=1.0)
    assert result.stopped_by == "operator_stop"
    assert result.n_steps < 600


def test_fault_request_injects_on_the_simulated_device_and_the_supervisor_holds():
    from cablehaptics.simulation import FAULTS

    s, _link, result, _snap = _run_with_requests(
        fault=1.0, fault_kind=FAULTS.index("sensor_nan"), fault_duration=0.1)
    assert [f.name for f in s.device.faults] == ["sensor_nan"]
    assert any(e["name"] == "sensor_nan" for e in result.events)
    modes = result.log["supervisor_mode"]
    assert (modes == 2).any()  # hold
    # a dropout ends once the readings are good again for the supervisor's recovery time
    recovered = any(e["name"] == "sensor_recovered" for e in result.events)
    assert modes[-1] == (0 if recovered else 2)


def test_parameter_request_retunes_the_controller_and_reset_rearms():
    s, link, result, (_rec, extras) = _run_with_requests(
        params=1.0, stiffness=5000.0, damping=8.0, mass=0.8, feedforward=1.0)
    ctl = s.controller.controller
    assert ctl.scene.mass == 0.8 and ctl.scene.damping == 8.0
    assert all(o.stiffness == 5000.0 for o in ctl.scene.objects)
    assert ctl.feedforward == "none"
    assert (extras["stiffness"], extras["damping"], extras["mass"]) == (5000.0, 8.0, 0.8)
    assert link.errors == [] and result.stopped_by is None
    # reset: a supervisor in hold is re-armed (its events kept) and the target goes home
    sup = s.supervisor
    sup._enter(2, "test")
    sup.events.append({"name": "x"})
    link.target.set_target((0.1, 0.1, 0.1))
    link._reset(0.0)
    assert sup.mode == 0 and sup.events == [{"name": "x"}]
    assert link.target.goal == tuple(s.start_position)


def test_pause_holds_the_loop_until_resumed():
    import threading

    session, target = live_session("free")
    cols = view_meta(session)["columns"]
    with SnapshotChannel(len(cols)) as ch:
        ch.write_control(paused=1.0)
        link = LoopLink(ch, target=target, device=session.device, supervisor=session.supervisor)
        timer = threading.Timer(0.3, lambda: ch.write_control(paused=0.0))
        timer.start()
        start = time.monotonic()
        result = run_session(session, None, duration=0.05, observer=link)
        assert time.monotonic() - start >= 0.3
        timer.join()
    assert result.n_steps == 50


def test_link_rejects_a_bad_stride():
    with SnapshotChannel(4) as ch, pytest.raises(ConfigurationError):
        LoopLink(ch, every=0)


# ---------------------------------------------------------------------- the viewer process
_PARENT = textwrap.dedent("""
    import sys, time
    from cablehaptics.viewer import ViewerProcess, live_session
    from cablehaptics.viewer.live import view_meta
    s, t = live_session("box_sphere")
    v = ViewerProcess(view_meta(s))
    print(v.proc.pid, v.port, flush=True)
    time.sleep(120)
""")


def test_viewer_process_serves_on_loopback_and_dies_with_its_parent():
    pytest.importorskip("viser")
    parent = subprocess.Popen([sys.executable, "-c", _PARENT], stdout=subprocess.PIPE,
                              text=True, env={**os.environ, "PYTHONPATH": SRC})
    try:
        line = parent.stdout.readline()
        pid, port = (int(x) for x in line.split())
        import urllib.request

        page = urllib.request.urlopen(f"http://127.0.0.1:{port}/", timeout=10).read()
        assert b"<html" in page[:200].lower()
        os.kill(parent.pid, signal.SIGKILL)
        parent.wait(10)
        deadline = time.monotonic() + 15
        while time.monotonic() < deadline:
            try:
                os.kill(pid, 0)
            except ProcessLookupError:
                break
            time.sleep(0.05)
        else:
            os.kill(pid, signal.SIGKILL)
            pytest.fail("the viewer outlived its parent")
    finally:
        if parent.poll() is None:
            parent.kill()
            parent.wait()


def test_extra_fields_are_unique():
    assert len(set(EXTRA_FIELDS)) == len(EXTRA_FIELDS)


def test_run_loop_observer_shifts_the_realtime_deadline_by_the_pause():
    """A pause of the simulated device moves the real-time deadlines instead of producing a
    burst of overruns afterwards (fake clock)."""
    session = build_session("free", hand=None)
    now = [0.0]

    def clock():
        now[0] += 1e-6  # every read of the clock takes a microsecond
        return now[0]

    def sleep(s):
        now[0] += s

    class Pauser:
        every = 5

        def __call__(self, t, rec):
            if abs(t - 0.01) < 1e-9:
                now[0] += 0.5  # held for 0.5 s
                return 0.5
            return 0.0

    r = run_loop(session.device, session.controller, duration=0.05, realtime=True,
                 observer=Pauser(), clock=clock, sleep=sleep, priority=None,
                 handle_sigint=False)
    assert r.timing.overruns == 0


def test_only_loopback_hosts_pass_without_a_warning():
    from cablehaptics.viewer.process import host_warning

    for host in ("127.0.0.1", "localhost", "::1"):
        assert host_warning(host) is None
    assert "0.0.0.0" in host_warning("0.0.0.0")


def test_the_frame_rate_goes_to_the_viewer_and_a_bad_one_is_refused(monkeypatch):
    from cablehaptics.viewer import live

    seen = []

    class Captured:
        def __init__(self, meta, **_kw):
            seen.append(dict(meta))
            self.channel = SnapshotChannel(len(meta["columns"]))

    monkeypatch.setattr(live, "ViewerProcess", Captured)
    s, target = live_session("box_sphere")
    viewer, _link = live.attach_view(s, target=target, frame_rate=30)
    viewer.channel.close()
    assert seen[-1]["frame_rate"] == 30.0
    viewer, _link = live.attach_view(s, target=target)
    viewer.channel.close()
    assert "frame_rate" not in seen[-1]  # the viewer's own default
    for bad in (0, -5, 1e4, True, "fast", float("nan")):
        with pytest.raises(ConfigurationError, match="frame_rate"):
            live.attach_view(s, target=target, frame_rate=bad)
    assert len(seen) == 2  # nothing started for a bad rate
