"""The control loop with test doubles: signals, determinism, real-time bookkeeping, stops, crash."""

import json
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

import cablehaptics as ch
from _runtime_fakes import FakeClock, FakeController, FakeDevice
from cablehaptics.errors import ConfigurationError, DeviceError, KinematicsError
from cablehaptics.runtime import LogWriter, SafetySupervisor, load_log, log_columns, run_loop


@pytest.fixture
def spec():
    return ch.paper_device()


def _circle(spec, radius=0.05, omega=2.0):
    home = spec.home_position()

    def path(t):
        return (
            home[0] + radius * math.cos(omega * t),
            home[1] + radius * math.sin(omega * t),
            home[2] + 0.01 * t,
        )

    return path


def test_log_holds_every_signal_of_every_step(spec, tmp_path):
    dev = FakeDevice(spec, _circle(spec))
    ctrl = FakeController(spec)
    seen = []
    step = ctrl.step

    def spy(lengths, velocities, force):
        out = step(lengths, velocities, force)
        seen.append((list(lengths), list(velocities), tuple(force), out))
        return out

    ctrl.step = spy
    res = run_loop(dev, ctrl, duration=0.2, rate=500.0, log=tmp_path / "run")
    log = load_log(tmp_path / "run")
    assert res.n_steps == 100 == len(log) and res.stopped_by is None
    np.testing.assert_allclose(log["t"], np.arange(100) / 500.0, rtol=0, atol=1e-15)
    for k in (0, 37, 99):
        lengths, velocities, _force, out = seen[k]
        np.testing.assert_array_equal(log.per_cable("length")[k], lengths)
        np.testing.assert_array_equal(log.per_cable("cable_velocity")[k], velocities)
        np.testing.assert_array_equal(log.vector("f_sensor")[k], out.sensor_force)
        np.testing.assert_array_equal(log.vector("p")[k], out.position)
        np.testing.assert_array_equal(log.vector("v")[k], out.model_velocity)
        unsat = log.per_cable("torque_unsaturated")[k]
        np.testing.assert_array_equal(unsat, out.torques_unsaturated)
        np.testing.assert_array_equal(log.per_cable("torque_controller")[k], out.torques)
        np.testing.assert_array_equal(log.per_cable("torque_command")[k], dev.commands[k])
        np.testing.assert_array_equal(log.per_cable("cable_velocity_desired")[k],
                                      out.desired_cable_velocities)
        assert log["fk_iterations"][k] == out.fk_iterations
        assert log["fk_residual"][k] == out.fk_residual
        # Diagnostics: ground truth with the friendly names.
        np.testing.assert_array_equal(log.vector("true_p")[k], dev.path(k / 500.0))
        np.testing.assert_allclose(log.per_cable("tension")[k],
                                   np.array(dev.commands[k]) / spec.reel.radius)
        np.testing.assert_array_equal(log.per_cable("torque_applied")[k], dev.commands[k])
    assert "energy" in log and "hand_force_x" in log
    # FK of exact lengths recovers the true path.
    np.testing.assert_allclose(log.vector("p"), log.vector("true_p"), atol=1e-9)
    assert log.timing["n_steps"] == 100 and log.metadata["rate"] == 500.0
    assert np.all(np.isnan(log["lateness"])) and np.all(log["compute_time"] > 0)


def test_simulation_is_deterministic(spec):
    runs = [
        run_loop(FakeDevice(spec, _circle(spec)), FakeController(spec), duration=0.1).log
        for _ in range(2)
    ]
    timing = {"wall_time", "compute_time", "lateness"}
    cols = [i for i, c in enumerate(runs[0].columns) if c not in timing]
    np.testing.assert_array_equal(runs[0].data[:, cols], runs[1].data[:, cols])


def test_realtime_bookkeeping_with_a_fake_clock(spec):
    clock = FakeClock(tick=1e-6)
    # Work per period (charged when the device advances): 0.3 ms, except 1.6 ms at step 10
    # (an overrun by ~0.6 ms) and 1.05 ms at step 20 (overrun by ~0.05 ms).
    work = {10: 1.6e-3, 20: 1.05e-3}
    dev = FakeDevice(spec, clock=clock, work=lambda k: work.get(k, 0.3e-3))
    sup = SafetySupervisor(spec)
    res = run_loop(dev, FakeController(spec), duration=0.05, realtime=True, supervisor=sup,
                   clock=clock, sleep=clock.sleep, priority=None)
    t = res.timing
    assert t.realtime and t.n_steps == 50
    assert t.overruns == 2 and t.overrun_fraction == pytest.approx(2 / 50)
    assert [e["name"] for e in res.events] == ["loop_overrun", "loop_overrun"]
    late = res.log["lateness"]
    # The period after an overrun starts late by the excess work; deadlines stay absolute.
    assert late[11] == pytest.approx(0.6e-3, abs=2e-5)
    assert late[21] == pytest.approx(0.05e-3, abs=2e-5)
    assert late[12] == pytest.approx(0.0, abs=2e-5)
    on_time = np.delete(late, [11, 21])
    assert np.all(on_time >= 0) and np.all(on_time < 2e-5)
    # Sleep then spin: every sleep ends spin_time (200 us) before a deadline.
    assert all(s > 0 for s in clock.sleeps)
    wall = res.log["wall_time"]
    # The schedule starts when the first period ends (0.3 ms of work), then never drifts.
    assert wall[1] == pytest.approx(0.3e-3 + 1e-3, abs=2e-5)
    assert wall[-1] == pytest.approx(wall[1] + 48e-3 + late[-1], abs=2e-5)
    assert t.lateness_us_max == pytest.approx(600, abs=20)


def test_slow_first_period_opens_the_schedule_without_overruns(spec):
    # The first period pays start-up costs (25 ms here, as loading compiled kernels can take);
    # the fixed-rate schedule starts when it ends, so no burst of catch-up overruns follows.
    clock = FakeClock(tick=1e-6)
    dev = FakeDevice(spec, clock=clock, work=lambda k: 25e-3 if k == 0 else 0.3e-3)
    sup = SafetySupervisor(spec)
    res = run_loop(dev, FakeController(spec), duration=0.05, realtime=True, supervisor=sup,
                   clock=clock, sleep=clock.sleep, priority=None)
    assert res.stopped_by is None and res.n_steps == 50
    assert res.timing.overruns == 0 and res.events == []
    late = res.log["lateness"]
    assert np.all(late[1:] >= 0) and np.all(late[1:] < 2e-5)
    assert res.log["wall_time"][1] == pytest.approx(25e-3 + 1e-3, abs=2e-5)


def test_sustained_overruns_stop_the_loop(spec):
    clock = FakeClock()
    dev = FakeDevice(spec, clock=clock, work=lambda k: 2e-3 if k >= 5 else 1e-4)
    sup = SafetySupervisor(spec, overrun_limit=3, ramp_time=0.01)
    res = run_loop(dev, FakeController(spec), duration=1.0, realtime=True, supervisor=sup,
                   clock=clock, sleep=clock.sleep, priority=None)
    assert res.stopped_by == "loop_overrun_sustained"
    assert res.n_steps < 40
    assert dev.commands[-1] == (0.0,) * 4


def test_operator_stop_on_sigint_ramps_down_and_flushes(spec, tmp_path):
    dev = FakeDevice(spec)
    advance = dev.advance

    def advance_and_interrupt(dt):
        advance(dt)
        if dev.step == 100:
            os.kill(os.getpid(), signal.SIGINT)

    dev.advance = advance_and_interrupt
    sup = SafetySupervisor(spec, ramp_time=0.05)
    before = signal.getsignal(signal.SIGINT)
    res = run_loop(dev, FakeController(spec), duration=10.0, supervisor=sup, log=tmp_path / "r")
    assert signal.getsignal(signal.SIGINT) is before  # handler restored
    assert res.stopped_by == "operator_stop"
    assert 140 <= res.n_steps <= 160  # 50 steps of ramp after the interrupt
    torques = np.array(dev.commands)
    assert np.all(torques[-1] == 0.0)
    ramp = torques[100:res.n_steps, 0]
    assert np.all(np.diff(ramp) <= 1e-15)  # monotone down to zero
    log = load_log(tmp_path / "r")
    assert len(log) == res.n_steps
    assert log.events_named("operator_stop")


def test_controller_error_stops_with_a_supervisor_and_raises_without(spec):
    sup = SafetySupervisor(spec, ramp_time=0.01)
    res = run_loop(FakeDevice(spec), FakeController(spec, raise_at=20), duration=1.0,
                   supervisor=sup)
    assert res.stopped_by == "controller_error"
    log = res.log
    assert np.isnan(log["p_x"][19]) and not np.isnan(log["p_x"][18])
    with pytest.raises(KinematicsError, match=r"did not converge"):
        run_loop(FakeDevice(spec), FakeController(spec, raise_at=5), duration=1.0)


def test_columns_and_bad_arguments(spec):
    cols, units, layout = log_columns(4, {"tensions": (1.0,) * 4, "temp": 3.0, "xyz": (1, 2, 3)})
    assert cols[:4] == ["t", "wall_time", "lateness", "compute_time"]
    assert {"tension_1", "tension_4", "temp", "xyz_x", "xyz_z"} <= set(cols)
    assert units["tension_2"] == "N" and units["p_x"] == "m"
    assert layout == [("tensions", 4), ("temp", 0), ("xyz", 3)]
    with pytest.raises(DeviceError, match=r"diagnostics\['bad'\] = 'x'"):
        log_columns(4, {"bad": "x"})
    dev, ctrl = FakeDevice(spec), FakeController(spec)
    with pytest.raises(ConfigurationError, match=r"duration = -1: expected a positive number"):
        run_loop(dev, ctrl, duration=-1)
    with pytest.raises(ConfigurationError, match=r"rate = nan"):
        run_loop(dev, ctrl, duration=1, rate=math.nan)
    with pytest.raises(ConfigurationError, match=r"spin_time = 0.5"):
        run_loop(dev, ctrl, duration=1, spin_time=0.5)
    with pytest.raises(ConfigurationError, match=r"priority = 0"):
        run_loop(dev, ctrl, duration=1, priority=0)
    with pytest.raises(ConfigurationError, match=r"log.columns"):
        run_loop(dev, ctrl, duration=1, log=LogWriter(None, ["t"]))


def test_diagnostics_changing_shape_is_a_device_error(spec, tmp_path):
    dev = FakeDevice(spec)
    diag = dev.diagnostics

    def shrinking():
        d = diag()
        if dev.step >= 3:
            d["tensions"] = d["tensions"][:2]
        return d

    dev.diagnostics = shrinking
    with pytest.raises(DeviceError, match=r"step 3: a diagnostics value"):
        run_loop(dev, FakeController(spec), duration=0.1, log=tmp_path / "log")
    log = load_log(tmp_path / "log")  # the steps before the error are on disk
    assert len(log) == 3 and log.timing is None


def test_real_clock_realtime_run_is_paced(spec):
    res = run_loop(FakeDevice(spec), FakeController(spec), duration=0.05, realtime=True,
                   priority=None)
    assert res.timing.wall_time >= 0.049
    assert res.timing.sched_fifo is False
    assert np.isfinite(res.timing.lateness_us_p99)


_CHILD = textwrap.dedent(
    """
    import sys
    sys.path.insert(0, {tests!r})
    from _runtime_fakes import FakeController, FakeDevice
    import cablehaptics as ch
    from cablehaptics.runtime import run_loop
    spec = ch.paper_device()
    print("started", flush=True)
    run_loop(FakeDevice(spec), FakeController(spec), duration=60.0, realtime=True,
             log={log!r}, priority=None)
    """
)


def test_sigkilled_run_leaves_a_loadable_log(tmp_path):
    """SIGKILL in the middle of a real-time run leaves every flushed record whole and loadable.

    The kill comes once the child has flushed at least 500 records (the file is polled, so a
    loaded machine only makes the test wait longer; the flush interval itself is tested with
    simulated time in test_runtime_log.py).
    """
    log_dir = tmp_path / "killed"
    code = _CHILD.format(tests=str(Path(__file__).parent), log=str(log_dir))
    proc = subprocess.Popen([sys.executable, "-c", code], stdout=subprocess.PIPE)
    signals = log_dir / "signals.f64"
    try:
        assert proc.stdout.readline().strip() == b"started"
        deadline = time.monotonic() + 60
        record_size = None
        while time.monotonic() < deadline:
            if record_size is None and (log_dir / "header.json").exists():
                try:
                    header = json.loads((log_dir / "header.json").read_text())
                    record_size = int(header["record_size"])
                except (ValueError, KeyError):
                    pass  # the header is written atomically; read it again
            if record_size and signals.exists() and signals.stat().st_size >= 500 * record_size:
                break
            time.sleep(0.01)
        else:
            pytest.fail("the child flushed fewer than 500 records in 60 s")
        flushed = signals.stat().st_size // record_size
        proc.send_signal(signal.SIGKILL)
        proc.wait(timeout=10)
    finally:
        if proc.poll() is None:
            proc.kill()
    log = load_log(log_dir)
    assert log.timing is None  # it did not end cleanly
    # Everything flushed before the kill is there and whole: a 1 kHz run, period after period.
    assert len(log) >= flushed >= 500
    np.testing.assert_allclose(np.diff(log["t"]), 1e-3, atol=1e-12)
    assert np.all(np.diff(log["wall_time"]) > 0)
    assert len(log) == signals.stat().st_size // record_size  # every whole record is loaded


def test_progress_is_reported_and_the_bar_ends_its_line(spec):
    import io

    from cablehaptics.runtime import ProgressBar

    calls = []
    run_loop(FakeDevice(spec), FakeController(spec), duration=0.2,
             progress=lambda t, d: calls.append((t, d)))
    assert calls[-1] == (pytest.approx(0.2), 0.2)  # always called once at the end
    stream = io.StringIO()
    bar = ProgressBar(stream, width=10)
    bar(0.5, 2.0)
    assert stream.getvalue() == "\r[##........]  25%  0.5 / 2.0 s"
    bar(2.0, 2.0)
    assert stream.getvalue().endswith("100%  2.0 / 2.0 s\n") and bar.closed
    bar.close()
    assert stream.getvalue().count("\n") == 1
