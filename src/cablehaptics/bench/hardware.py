"""Hardware benchmarks: the drivers' own cost per period, and the 1 kHz loop against the
emulator in another process beside the simulated device's.

Keys (``run(quick)``):

- ``driver_cost_us_median``: the per-period work of the drivers' own code for 4 CiA 402 drives
  and one Net F/T, excluding any wait on the wire: encoding the 4 torque RPDOs and decoding the
  4 TPDOs (``cia402.benchmark_codec``), parsing and converting one RDT record
  (``netft.measure_decode_cost``), and :class:`~cablehaptics.drivers.hardware_device.
  HardwareDevice`'s own per-period work (command check, lengths from payouts, the sensor
  reading, the check of the drives' torque reports) measured with drivers that return at once.
  Its parts: ``cia402_codec_us``, ``netft_us``, ``device_layer_us``;
  ``cia402_codec_torque_actual_us`` is the codec with the torque actual value in TPDO1.
- ``driver_cost_socketcand_us_median``: the same on the driver's socketcand fast path, the
  emulator's (and a rig's with a socketcand daemon) mapping (torque actual in TPDO1): the
  RPDOs' text in one pass, the lean client's parsing of the 4 frames' text and their decoding
  (``cia402_lean_socketcand_us``), plus the Net F/T and the device layer;
  ``driver_cost_python_can_socketcand_us_median`` the former route (the codec, then the text,
  then python-can's parser with a ``can.Message`` per frame). A SocketCAN or PCAN interface
  has its own per-frame cost instead. None of these counts the system calls.
- ``hw_loop_lateness_us_p99``, ``hw_loop_overruns``, ``hw_loop_overrun_fraction``,
  ``hw_loop_compute_us_median``: ``cablehaptics run --hardware`` paced at 1 kHz (3 s quick,
  10 s full) against ``cablehaptics emulate`` in another process on 127.0.0.1 (compute includes
  the wire exchange: socketcand over TCP, RDT over UDP, and the emulator's physics step, which
  the controller waits for); ``sim_loop_lateness_us_p99``, ``sim_loop_overruns``,
  ``sim_loop_compute_us_median``: the same session paced on the simulated device, in the same
  run.
- The overruns of the loop against the emulator, attributed. The device's calls of each
  period form two spans (the reads, back to back at the period's start; the command, the
  diagnostics and ``advance``, back to back at its end), timed with the wall clock and the
  process's CPU clock (:func:`_instrument`). The CPU time the controller's process used inside
  them is the drivers' own code (the device layer, the CiA 402 and Net F/T drivers, the
  socketcand client, their system calls, their threads); the rest of their wall time the
  process did not run: the wait (for the emulator's answer over the wire, or for a CPU on
  the loaded machine). The rest of the period's work is the controller, the supervisor and
  the log. With the pipelined exchange the wait sits in the reads (the answers to the SYNC
  the last period sent); with the waiting one in ``advance``. Medians over the overrun
  periods: ``hw_overrun_work_us_median``, ``hw_overrun_driver_code_us_median``,
  ``hw_overrun_wait_us_median``, ``hw_overrun_rest_us_median``; over all periods
  ``hw_driver_code_us_median`` (and ``_p99``), ``hw_wait_us_median``, ``hw_rest_us_median``;
  the emulator's own physics step per period ``hw_emulator_step_us_median``, ``..._p99``
  (part of the wait). Then the loop's schedule is replayed with the measured wake-up jitter
  and each period's work less one part (a period starts at its slot or when the one before
  ended, whichever is later; it overruns when start lateness + work > the period):
  ``hw_overruns_replayed`` (the measured work: equals ``hw_loop_overruns`` when the replay is
  faithful), ``hw_overruns_without_driver_code``, ``hw_overruns_without_wait``, and
  ``hw_overruns_from_driver_code``: the overrun periods that make their deadline when the
  drivers' code takes no time (removing work never adds an overrun, so this is the replayed
  count less the one without the code), with its exact Poisson interval (``_low95``,
  ``_high95``). A stall of many periods makes a run of overruns while the loop catches up, so
  the periods are not independent events: ``hw_overrun_episodes`` counts the runs of
  consecutive overruns, ``hw_overrun_episodes_from_driver_code`` those none of whose periods
  overruns without the drivers' code (with its interval), ``hw_overrun_episode_longest`` the
  longest. ``hw_overruns_from_driver_code_former_split`` and
  ``hw_driver_code_former_split_us_median`` are the former split (``advance``'s wall time
  less the drivers' own wall-clock waits), which counted python-can's parsing and the sensor
  thread's work as wire, the reads outside ``advance`` as rest, and the time another process
  held the CPU inside ``advance`` as code.
- The socket steps, on the fast paths and on the former routes in the same run
  (:func:`socket_steps`: pairs of 1.5 s sessions, 3 quick or 4 full of 4 s, against one
  emulator, alternating which route goes first): the thread CPU clock around each of
  :data:`SOCKET_STEPS` per period, ``socket_{fast,former}_{tcp_send,tcp_receive,
  udp_receive}_us_{median,p99}`` (the median over the runs of each run's median and p99),
  and per route ``socket_{route}_loop_driver_code_us_median``, ``..._loop_overruns``,
  ``..._loop_overruns_from_driver_code``, ``..._loop_overrun_episodes`` and
  ``..._loop_overrun_episodes_from_driver_code`` (the attribution above, per run); each key's
  ``_runs`` twin lists every run's value (the spread). The fast paths are the Net F/T
  caller-thread drain into a preallocated buffer (``NetFtSensor.fast``) and the period's
  frames formatted straight into bytes (``SocketcandBus.fast``); the CAN receive is the same
  on both routes.
"""

from __future__ import annotations

import math
import statistics
import tempfile
import time
from collections.abc import Sequence
from typing import Any

__all__ = ["run"]


class _InstantDrives:
    """Drives that answer at once with a fixed feedback (the device layer's cost only)."""

    name = "instant"
    address = "memory"

    def __init__(self, n: int) -> None:
        from ..drivers.base import DriveFeedback

        self.n_drives = n
        # with the drives' torque report, so that the device's torque check is in the cost
        self._fb = DriveFeedback(tuple(1e-3 * i for i in range(n)), (0.01,) * n, None, (),
                                 (0.2, 0.3, 0.4, 0.5), (0.2, 0.3, 0.4, 0.5))

    def open(self) -> None:
        pass

    def enable(self) -> None:
        pass

    def cycle(self, torques: Sequence[float]) -> Any:
        return self._fb

    def quick_stop(self) -> None:
        pass

    def disable(self) -> None:
        pass

    def close(self) -> None:
        pass


class _InstantSensor:
    name = "instant"
    address = "memory"

    def __init__(self) -> None:
        from ..drivers.base import WrenchReading

        self._r = WrenchReading((0.1, 0.2, 0.3), (0.0, 0.0, 0.0), 0.0, 1, None)

    def open(self) -> None:
        pass

    def bias(self) -> None:
        pass

    def read(self) -> Any:
        return self._r

    def statistics(self) -> dict[str, int]:
        return {}

    def close(self) -> None:
        pass


def _device_layer_us(periods: int) -> float:
    from ..device import paper_device
    from ..drivers.hardware_device import HardwareDevice

    spec = paper_device()
    dev = HardwareDevice(spec, _InstantSensor(), _InstantDrives(4), realtime=False)  # type: ignore[arg-type]
    dev.configure()
    dev.activate()
    tau = [0.2, 0.3, 0.4, 0.5]
    runs = []
    clock = time.perf_counter
    for _ in range(5):
        t0 = clock()
        for _ in range(periods):
            dev.read_cable_lengths()
            dev.read_cable_velocities()
            dev.read_force()
            dev.command_torques(tau)
            dev.advance(1e-3)
        runs.append((clock() - t0) / periods * 1e6)
    dev.close()
    return statistics.median(runs)


def _loop(hardware: Any, duration: float, parts: list | None = None) -> dict[str, Any]:
    from ..experiments.scenarios import build_session, run_session

    # watched, never stopped on overruns: the statistics cover the whole duration
    session = build_session("box_sphere", hardware=hardware,
                            supervisor_options={"overrun_limit": 10 ** 9})
    device = session.device
    if parts is not None:
        _instrument(device, parts)
    res = run_session(session, None, duration=duration, realtime=True)
    t = res.timing
    out: dict[str, Any] = {
        "lateness_us_p99": t.lateness_us_p99, "overruns": float(t.overruns),
        "overrun_fraction": t.overrun_fraction, "compute_us_median": t.compute_us_median,
        "steps": float(res.n_steps), "stopped_by": res.stopped_by}
    if parts is not None:
        out["lateness"] = res.log["lateness"]
        out["compute"] = res.log["compute_time"]
    return out


def _instrument(device: Any, parts: list) -> None:
    """Time the device's two spans of each period with the wall clock and the process's CPU
    clock: the reads (``read_cable_lengths`` .. ``read_force``, which the loop calls back to
    back) and the command (``command_torques``, the diagnostics, ``advance``, also back to
    back). Appends per period ``(wall, cpu, advance, drives_wait, sensor_time)`` [s]:
    ``wall`` the two spans' wall time; ``cpu`` the CPU time the controller's process (every
    thread of it: the drivers' receiver and heartbeat threads too) used within them, each
    span's clamped to its wall time; ``advance`` the wall time of ``advance`` alone and
    ``drives_wait``, ``sensor_time`` the drivers' own wall-clock waits (the former split, kept
    for comparison). Whatever the process runs within the spans is the drivers' code (the
    device layer, the CAN and RDT drivers, python-can's transport, their system calls); the
    rest of the spans' wall time the process was not running: blocked on the wire (the
    emulator's answer), or waiting for a CPU."""
    wall = time.perf_counter
    cpu = time.process_time
    drives = device.drives
    read_l, read_f = device.read_cable_lengths, device.read_force
    send, advance = device.command_torques, device.advance
    mark = [0.0, 0.0, 0.0, 0.0]

    def timed_read_l() -> Any:
        mark[0] = wall()
        mark[1] = cpu()
        return read_l()

    def timed_read_f() -> Any:
        r = read_f()
        c, w = cpu(), wall()
        mark[2] = w - mark[0]
        mark[3] = min(c - mark[1], mark[2])
        return r

    def timed_send(torques: Any) -> None:
        mark[0] = wall()
        mark[1] = cpu()
        send(torques)

    def timed_advance(dt: float) -> None:
        t0 = wall()
        advance(dt)
        c, w = cpu(), wall()
        span = w - mark[0]
        parts.append((mark[2] + span, mark[3] + min(c - mark[1], span), w - t0,
                      getattr(drives, "last_wait_time", 0.0), device.sensor_time))

    device.read_cable_lengths = timed_read_l
    device.read_force = timed_read_f
    device.command_torques = timed_send
    device.advance = timed_advance


def _replay(late: Any, measured: Any, work: Any, dt: float) -> int:
    """Overruns of the loop's fixed-rate schedule if the periods' works were ``work`` [s],
    given the measured start latenesses and works [s] (their wake-up jitter is kept): period
    k overruns when its start lateness plus its work exceeds dt; the next one starts at its
    slot plus its jitter, or when this one ended. The first period (which sets the schedule)
    is not counted."""
    return int(_replay_periods(late, measured, work, dt).sum())


def _replay_periods(late: Any, measured: Any, work: Any, dt: float) -> Any:
    """:func:`_replay`'s overruns, as a boolean per period (the first one False)."""
    import numpy as np

    late = np.asarray(late, dtype=float)
    measured = np.asarray(measured, dtype=float)
    work = np.asarray(work, dtype=float)
    n = len(late)
    # each wake-up's jitter beyond the lag the period before left
    behind = np.maximum(0.0, late[:-1] + measured[:-1] - dt)
    jitter = np.maximum(0.0, late[1:] - behind)
    over = np.zeros(n, dtype=bool)
    lag = 0.0
    for k in range(1, n):
        start = lag + jitter[k - 1]
        end = start + work[k]
        if end > dt:
            over[k] = True
            lag = end - dt
        else:
            lag = 0.0
    return over


def _episodes(over: Any) -> list[tuple[int, int]]:
    """The maximal runs of consecutive overrun periods, as ``(first, last + 1)``."""
    import numpy as np

    edges = np.diff(np.concatenate(([0], over.astype(np.int8), [0])))
    return list(zip(np.nonzero(edges == 1)[0].tolist(), np.nonzero(edges == -1)[0].tolist(),
                    strict=True))


def _attribute(hw: dict[str, Any], parts: list, step_times: list[float], dt: float
               ) -> dict[str, float]:
    """The overruns of the hardware loop split into the drivers' code, the wait and the rest
    (see the module docstring)."""
    import numpy as np

    from ..runtime.stalls import poisson_interval

    late = np.asarray(hw["lateness"], dtype=float)
    work = np.asarray(hw["compute"], dtype=float)
    n = min(len(late), len(work), len(parts))
    late, work = late[:n], work[:n]
    p = np.asarray(parts[:n], dtype=float).reshape(-1, 5)
    dev, code = p[:, 0], p[:, 1]
    wait = dev - code
    rest = work - dev
    adv, old_wire = p[:, 2], p[:, 3] + p[:, 4]
    over = np.nonzero(late[1:] + work[1:] > dt)[0] + 1
    us = 1e6

    def med(x: Any) -> float:
        return float(np.median(x)) * us if len(x) else math.nan

    over_all = _replay_periods(late, work, work, dt)
    over_free = _replay_periods(late, work, work - code, dt)
    replayed = int(over_all.sum())
    without_code = int(over_free.sum())
    without_wait = _replay(late, work, work - wait, dt)
    # a stall of many periods makes a run of overruns while the loop catches up: the runs
    # (episodes) are the independent events; one is the code's when none of its periods
    # overruns without the code
    episodes = _episodes(over_all)
    code_episodes = sum(1 for a, b in episodes if not over_free[a:b].any())
    e_lo, e_hi = poisson_interval(code_episodes)
    # the former split: wall time in advance less the drivers' own waits (python-can's
    # parsing and the sensor thread's counted as wire, the reads outside advance as rest)
    old_code = np.maximum(0.0, adv - old_wire)
    from_code = float(replayed - without_code)
    lo, hi = poisson_interval(int(from_code))
    steps = np.asarray(step_times, dtype=float)
    return {
        "hw_overruns_replayed": float(replayed),
        "hw_overruns_without_driver_code": float(without_code),
        "hw_overruns_without_wait": float(without_wait),
        "hw_overruns_from_driver_code": from_code,
        "hw_overruns_from_driver_code_low95": lo,
        "hw_overruns_from_driver_code_high95": hi,
        "hw_overrun_episodes": float(len(episodes)),
        "hw_overrun_episodes_from_driver_code": float(code_episodes),
        "hw_overrun_episodes_from_driver_code_low95": e_lo,
        "hw_overrun_episodes_from_driver_code_high95": e_hi,
        "hw_overrun_episode_longest": float(max((b - a for a, b in episodes), default=0)),
        "hw_overruns_from_driver_code_former_split": float(
            replayed - _replay(late, work, work - old_code, dt)),
        "hw_overrun_work_us_median": med(work[over]),
        "hw_overrun_driver_code_us_median": med(code[over]),
        "hw_overrun_wait_us_median": med(wait[over]),
        "hw_overrun_rest_us_median": med(rest[over]),
        "hw_driver_code_us_median": med(code),
        "hw_driver_code_us_p99": float(np.percentile(code, 99)) * us if n else math.nan,
        "hw_driver_code_former_split_us_median": med(old_code),
        "hw_wait_us_median": med(wait),
        "hw_rest_us_median": med(rest),
        "hw_emulator_step_us_median": med(steps),
        "hw_emulator_step_us_p99": float(np.percentile(steps, 99)) * us if len(steps)
        else math.nan,
    }


def emulator_loop(duration: float) -> tuple[dict[str, Any], dict[str, float]]:
    """The session paced at 1 kHz for ``duration`` [s] against ``cablehaptics emulate`` in
    another process, after a 0.2 s run that takes the start-up costs; returns the loop's
    timing and its attribution (:func:`_attribute`)."""
    from ..emulator.server import EmulatorProcess

    with tempfile.TemporaryDirectory() as tmp, EmulatorProcess(tmp) as emu:
        _loop(emu.hardware, 0.2)  # start-up (imports, caches) excluded
        parts: list = []
        hw = _loop(emu.hardware, duration, parts)
        steps = emu.request(cmd="step_times")["step_times"]
    return hw, _attribute(hw, parts, steps, 1e-3)


#: The socket steps timed by :func:`socket_steps`: the drives' ``start_cycle`` (the period's
#: RPDO text and its TCP write to socketcand), their ``finish_cycle`` (the TCP receive of the
#: answers, their parse and decoding) and the sensor's wait for the record sent after the SYNC
#: (its UDP receive, the record and its conversion).
SOCKET_STEPS = ("tcp_send", "tcp_receive", "udp_receive")


def _time_socket_steps(device: Any, steps: dict[str, list[int]]) -> None:
    """Wrap the device's three socket steps (:data:`SOCKET_STEPS`) with the thread's CPU
    clock; appends each call's CPU time [ns] to ``steps[name]``."""
    cpu = time.thread_time_ns

    def timed(fn: Any, out: list[int]) -> Any:
        def call(*args: Any) -> Any:
            c0 = cpu()
            try:
                return fn(*args)
            finally:
                out.append(cpu() - c0)
        return call

    drives = device.drives
    drives.start_cycle = timed(drives.start_cycle, steps.setdefault("tcp_send", []))
    drives.finish_cycle = timed(drives.finish_cycle, steps.setdefault("tcp_receive", []))
    if device._wait_newer is not None:
        device._wait_newer = timed(device._wait_newer, steps.setdefault("udp_receive", []))


def _route_session(hardware: Any, duration: float, fast: bool) -> dict[str, Any]:
    """One session against the emulator on the socket fast paths (``fast``) or the former
    routes (``SocketcandBus.fast``, ``NetFtSensor.fast``), with its socket steps timed and its
    overruns attributed (:func:`_attribute`)."""
    from ..experiments.scenarios import build_session, run_session

    session = build_session("box_sphere", hardware=hardware,
                            supervisor_options={"overrun_limit": 10 ** 9})
    device = session.device
    bus = getattr(device.drives, "_bus", None)
    if bus is not None and hasattr(bus, "fast"):
        bus.fast = fast
    if hasattr(device.sensor, "fast"):
        device.sensor.fast = fast
    steps: dict[str, list[int]] = {}
    _time_socket_steps(device, steps)
    parts: list = []
    _instrument(device, parts)
    res = run_session(session, None, duration=duration, realtime=True)
    hw = {"lateness": res.log["lateness"], "compute": res.log["compute_time"]}
    out: dict[str, Any] = dict(_attribute(hw, parts, [], 1e-3))
    out["overruns"] = float(res.timing.overruns)
    import numpy as np

    for name in SOCKET_STEPS:
        v = np.asarray(steps.get(name, ()), dtype=float) * 1e-3
        out[f"{name}_us_median"] = float(np.median(v)) if len(v) else math.nan
        out[f"{name}_us_p99"] = float(np.percentile(v, 99)) if len(v) else math.nan
    return out


def socket_steps(duration: float, runs: int) -> dict[str, Any]:
    """The per-period CPU of each socket step on the fast paths and on the former routes, in
    ``runs`` pairs of sessions of ``duration`` [s] against one emulator in another process,
    alternating which route goes first; per route the median over its runs of each run's
    median and p99 [us], of the drivers' code per period, of the overrun periods and of the
    overrun episodes from the drivers' code, and every run's values (the spread)."""

    from ..emulator.server import EmulatorProcess

    per: dict[str, list[dict[str, Any]]] = {"fast": [], "former": []}
    with tempfile.TemporaryDirectory() as tmp, EmulatorProcess(tmp) as emu:
        # the emulator's own file (its SDO timeout of 2 s already suits the many session
        # starts on a loaded machine)
        hardware = emu.hardware
        _loop(hardware, 0.2)  # start-up (imports, caches) excluded
        for r in range(runs):
            for fast in ((True, False) if r % 2 == 0 else (False, True)):
                per["fast" if fast else "former"].append(
                    _route_session(hardware, duration, fast))
    out: dict[str, Any] = {"socket_ab_runs": float(runs), "socket_ab_duration_s": duration}
    keys = [f"{n}_us_{q}" for n in SOCKET_STEPS for q in ("median", "p99")]
    keys += ["hw_driver_code_us_median", "overruns", "hw_overruns_from_driver_code",
             "hw_overrun_episodes", "hw_overrun_episodes_from_driver_code"]
    for route, rows in per.items():
        for key in keys:
            vals = [row[key] for row in rows]
            name = key.removeprefix("hw_")
            short = name if name.startswith(SOCKET_STEPS) else f"loop_{name}"
            finite = [v for v in vals if not math.isnan(v)]
            out[f"socket_{route}_{short}"] = statistics.median(finite) if finite else math.nan
            out[f"socket_{route}_{short}_runs"] = " ".join(f"{v:.4g}" for v in vals)
    return out


def run(quick: bool = True) -> dict[str, Any]:
    """The hardware benchmarks (see the module docstring)."""
    from ..drivers.cia402 import benchmark_codec
    from ..drivers.netft import measure_decode_cost

    out: dict[str, Any] = {}
    periods = 2000 if quick else 10000
    codec = benchmark_codec(4, periods)
    netft = measure_decode_cost(periods)["total"] * 1e6
    layer = _device_layer_us(periods)
    out["cia402_codec_us"] = codec["codec_us"]
    # the emulator's and a rig's mapping with velocity = "encoder": TPDO1 with torque actual
    out["cia402_codec_torque_actual_us"] = benchmark_codec(4, periods,
                                                           torque_actual="tpdo1")["codec_us"]
    out["netft_us"] = netft
    out["device_layer_us"] = layer
    out["driver_cost_us_median"] = codec["codec_us"] + netft + layer
    # the driver's socketcand fast path: RPDO text in one pass, the lean client's parser
    lean = benchmark_codec(4, periods, torque_actual="tpdo1")["lean_socketcand_us"]
    out["cia402_lean_socketcand_us"] = lean
    out["driver_cost_socketcand_us_median"] = lean + netft + layer
    # the same through python-can's socketcand client (its parser, a Message per frame)
    out["driver_cost_python_can_socketcand_us_median"] = (out["driver_cost_us_median"]
                                                          + codec["socketcand_send_text_us"]
                                                          + codec["socketcand_recv_parse_us"])
    duration = 3.0 if quick else 10.0
    try:
        hw, attribution = emulator_loop(duration)
        out.update(attribution)
        out["hw_loop_periods"] = hw["steps"]
    except Exception as exc:  # the report says why instead of losing the other numbers
        out["hw_loop_error"] = f"{type(exc).__name__}: {exc}"
        hw = {"lateness_us_p99": math.nan, "overruns": math.nan, "overrun_fraction": math.nan,
              "compute_us_median": math.nan, "steps": math.nan, "stopped_by": None}
    try:
        out.update(socket_steps(1.5 if quick else 4.0, 3 if quick else 4))
    except Exception as exc:  # the report says why instead of losing the other numbers
        out["socket_ab_error"] = f"{type(exc).__name__}: {exc}"
    sim = _loop(None, duration)
    for key in ("lateness_us_p99", "overruns", "overrun_fraction", "compute_us_median"):
        out[f"hw_loop_{key}"] = hw[key]
        out[f"sim_loop_{key}"] = sim[key]
    out["hw_loop_stopped_by"] = hw["stopped_by"] or "none"
    out["loop_duration_s"] = duration
    return out
