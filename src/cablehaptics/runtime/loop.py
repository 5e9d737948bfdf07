"""The fixed-rate control loop: device -> supervisor -> controller -> supervisor -> device -> log.

One period k of :func:`run_loop` is::

    t = device.time(); read lengths, rates and force        (sample)
    supervisor.check_inputs(...)                              (NaN, stale, saturated, jumps)
    out = controller.step(lengths, rates, force)              (admittance control, eq. 15-28)
    torques = supervisor.command(t, out)                      (workspace, slack, saturation, modes)
    device.command_torques(torques); diagnostics = device.diagnostics()
    device.advance(dt); log one record
    real time only: wait for the absolute deadline t0 + (k + 1) dt (sleep, then spin)

In simulation (``realtime=False``) the loop steps as fast as it can and is deterministic: nothing
in it depends on the wall clock except the timing columns. In real time it paces to the wall
clock with absolute deadlines (no drift): it sleeps until ``spin_time`` before the deadline, then
spins on ``time.perf_counter``. It tries ``SCHED_FIFO`` and ``mlockall`` where the process is
permitted (and records whether they worked), and pauses the garbage collector during the run.

The log's standard columns (m cables), in record order:

``t`` [s] device time; ``wall_time`` [s] since the loop started; ``lateness`` [s] wake-up minus
deadline (NaN in simulation); ``compute_time`` [s] the period's work (reads, supervisor,
controller, command, diagnostics, advance), without the logging itself;
``p_x, p_y, p_z`` [m] FK position (base frame); ``v_x, v_y, v_z`` [m/s] admittance-model velocity;
``f_sensor_*``, ``f_gravity_*``, ``f_contact_*``, ``f_total_*`` [N] the forces of eq. (24) (base
frame); ``in_contact`` (0/1); ``penetration`` [m]; ``fk_residual`` [m]; ``fk_iterations``;
``length_i`` [m] encoder lengths; ``cable_velocity_i`` [m/s] measured rates;
``cable_velocity_desired_i`` [m/s] (eq. 20); ``torque_unsaturated_i`` (eq. 21),
``torque_controller_i`` (eq. 23) and ``torque_command_i`` (sent, after the supervisor) [N m];
``supervisor_mode`` (0 normal, 1 ramp, 2 hold, 3 stop); then the device's diagnostics: a
3-vector ``key`` becomes ``key_x, key_y, key_z``, an m-vector ``key_1 .. key_m`` and a number
``key``, with ``true_position`` -> ``true_p_*``, ``tensions`` -> ``tension_i`` [N] and
``applied_torques`` -> ``torque_applied_i`` [N m]. Controller columns are NaN in a step where the
controller was not stepped.
"""

from __future__ import annotations

import array
import ctypes
import ctypes.util
import gc
import math
import os
import signal
import struct
import threading
import time
from collections.abc import Callable, Mapping, Sequence
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from ..device.interface import Device
from ..errors import CableHapticsError, ConfigurationError, DeviceError
from .log import LogWriter, RunLog
from .safety import MODE_NAMES, SafetySupervisor

__all__ = ["RunResult", "TimingStats", "log_columns", "run_loop"]

#: Diagnostics keys given friendlier column prefixes.
_DIAGNOSTIC_PREFIX = {
    "true_position": "true_p",
    "tensions": "tension",
    "applied_torques": "torque_applied",
}
_DIAGNOSTIC_UNITS = {
    "true_position": "m",
    "tensions": "N",
    "applied_torques": "N m",
    "hand_force": "N",
    "true_velocity": "m/s",
}
_VECTOR_FIELDS = (
    ("position", "p", "m"),
    ("model_velocity", "v", "m/s"),
    ("sensor_force", "f_sensor", "N"),
    ("gravity_force", "f_gravity", "N"),
    ("contact_force", "f_contact", "N"),
    ("total_force", "f_total", "N"),
)
_CABLE_FIELDS = (
    ("length", "m"),
    ("cable_velocity", "m/s"),
    ("cable_velocity_desired", "m/s"),
    ("torque_unsaturated", "N m"),
    ("torque_controller", "N m"),
    ("torque_command", "N m"),
)


@dataclass(frozen=True)
class TimingStats:
    """Timing of one run of the loop.

    Attributes:
        realtime: Whether the loop paced itself to the wall clock.
        rate: Control rate [Hz].
        n_steps: Periods run.
        device_time: Device time covered, n_steps / rate [s].
        wall_time: Wall time of the loop [s].
        realtime_factor: device_time / wall_time (how many times faster than real time).
        compute_us_median, compute_us_p99, compute_us_max: Work per period before logging [us].
        lateness_us_median, lateness_us_p99, lateness_us_max: Wake-up minus absolute deadline
            [us]; NaN in simulation.
        period_error_us_p99: p99 of |actual period - nominal period| [us]; NaN in simulation.
        overruns: Periods whose work ended after their deadline (real time only).
        overrun_fraction: overruns / n_steps.
        sched_fifo: Whether SCHED_FIFO was obtained (real time only).
        mlockall: Whether mlockall succeeded (real time only).
    """

    realtime: bool
    rate: float
    n_steps: int
    device_time: float
    wall_time: float
    realtime_factor: float
    compute_us_median: float
    compute_us_p99: float
    compute_us_max: float
    lateness_us_median: float
    lateness_us_p99: float
    lateness_us_max: float
    period_error_us_p99: float
    overruns: int
    overrun_fraction: float
    sched_fifo: bool
    mlockall: bool

    def to_dict(self) -> dict[str, Any]:
        return asdict(self)


@dataclass
class RunResult:
    """What a run of the loop produced.

    Attributes:
        timing: The loop's timing statistics.
        events: Every event of the run (supervisor faults, operator stop), in order.
        stopped_by: Name of the event that ended the run early, or ``None`` if it ran its
            whole duration.
        n_steps: Periods run.
        log_path: The log directory, or ``None`` for an in-memory log.
        supervisor_mode: The supervisor's mode name at the end (``"normal"`` without one).
    """

    timing: TimingStats
    events: list[dict[str, Any]]
    stopped_by: str | None
    n_steps: int
    log_path: Path | None = None
    supervisor_mode: str = "normal"
    _log: RunLog | None = field(default=None, repr=False)

    @property
    def log(self) -> RunLog:
        """Every signal of every step (loaded from ``log_path`` on first use)."""
        if self._log is None:
            from .log import load_log

            if self.log_path is None:
                raise ConfigurationError("log", None, "a run with a log")
            self._log = load_log(self.log_path)
        return self._log

    @property
    def time(self) -> np.ndarray:
        """Device time of each step [s]."""
        return self.log.time

    def plot(self, scene: Any = None) -> dict[str, Any]:
        """The standard figures (trajectory, forces, tensions, timing) as a dict of Figures."""
        from ..plotting import standard_figures

        return standard_figures(self.log, scene=scene)

    def summary(self) -> dict[str, Any]:
        """Headline numbers: timing, largest penetration, least tension, event counts."""
        log = self.log
        out: dict[str, Any] = {
            "steps": self.n_steps,
            "device_time_s": self.timing.device_time,
            "wall_time_s": self.timing.wall_time,
            "realtime_factor": self.timing.realtime_factor,
            "compute_us_median": self.timing.compute_us_median,
            "compute_us_p99": self.timing.compute_us_p99,
            "stopped_by": self.stopped_by,
            "supervisor_mode": self.supervisor_mode,
        }
        if self.timing.realtime:
            out.update(
                lateness_us_p99=self.timing.lateness_us_p99,
                lateness_us_max=self.timing.lateness_us_max,
                overruns=self.timing.overruns,
                sched_fifo=self.timing.sched_fifo,
                mlockall=self.timing.mlockall,
            )
        if len(log) and "penetration" in log:
            pen = log["penetration"]
            out["max_penetration_m"] = float(np.nanmax(pen)) if np.any(np.isfinite(pen)) else None
        if len(log) and "tension_1" in log:
            ten = log.per_cable("tension")
            out["min_tension_n"] = float(np.nanmin(ten)) if np.any(np.isfinite(ten)) else None
        counts: dict[str, int] = {}
        for e in self.events:
            counts[e["name"]] = counts.get(e["name"], 0) + 1
        out["events"] = counts
        return out


class _Unsupervised:
    """Stands in for the supervisor's ``mode`` in an unsupervised run (always normal)."""

    mode = 0


class _NanOutput:
    """Stands in for a ControlOutput in a step where the controller was not stepped."""

    def __init__(self, m: int) -> None:
        nan = math.nan
        self.position = self.model_velocity = (nan, nan, nan)
        self.sensor_force = self.gravity_force = self.contact_force = (nan, nan, nan)
        self.total_force = (nan, nan, nan)
        self.in_contact = nan
        self.penetration = self.fk_residual = self.fk_iterations = nan
        self.desired_cable_velocities = (nan,) * m
        self.torques_unsaturated = self.torques = (nan,) * m


def log_columns(
    n_cables: int, diagnostics: Mapping[str, Any] | None = None
) -> tuple[list[str], dict[str, str], list[tuple[str, int]]]:
    """The standard log columns for m cables and a device's diagnostics.

    Args:
        n_cables: Number of cables m (>= 4).
        diagnostics: One diagnostics dict of the device (its keys and value sizes define the
            trailing columns).

    Returns:
        ``(columns, units, layout)`` where ``layout`` lists ``(key, size)`` of the diagnostics
        (size 0 for a scalar).

    Raises:
        DeviceError: If a diagnostics value is neither a number nor a flat sequence of numbers.
    """
    cols: list[str] = ["t", "wall_time", "lateness", "compute_time"]
    units = {"t": "s", "wall_time": "s", "lateness": "s", "compute_time": "s"}
    for _attr, prefix, unit in _VECTOR_FIELDS:
        for a in "xyz":
            cols.append(f"{prefix}_{a}")
            units[f"{prefix}_{a}"] = unit
    for name, unit in (
        ("in_contact", ""),
        ("penetration", "m"),
        ("fk_residual", "m"),
        ("fk_iterations", ""),
    ):
        cols.append(name)
        units[name] = unit
    for prefix, unit in _CABLE_FIELDS:
        for i in range(1, n_cables + 1):
            cols.append(f"{prefix}_{i}")
            units[f"{prefix}_{i}"] = unit
    cols.append("supervisor_mode")
    units["supervisor_mode"] = ""
    layout: list[tuple[str, int]] = []
    for key, value in (diagnostics or {}).items():
        prefix = _DIAGNOSTIC_PREFIX.get(key, str(key))
        unit = _DIAGNOSTIC_UNITS.get(key, "")
        if isinstance(value, bool | int | float | np.floating | np.integer):
            names = [prefix]
            layout.append((key, 0))
        else:
            try:
                size = len(value)
                [float(v) for v in value]
            except (TypeError, ValueError) as exc:
                raise DeviceError(
                    f"diagnostics[{key!r}] = {value!r}: expected a number or a flat sequence of "
                    "numbers"
                ) from exc
            if size == 3:
                names = [f"{prefix}_{a}" for a in "xyz"]
            else:
                names = [f"{prefix}_{i}" for i in range(1, size + 1)]
            layout.append((key, size))
        for n in names:
            if n in units:
                raise DeviceError(f"diagnostics[{key!r}] would repeat the log column {n!r}")
            cols.append(n)
            units[n] = unit
    return cols, units, layout


def _flat_diagnostics(device: Any) -> Callable[[], tuple[float, ...]]:
    """The device's ``diagnostics_values`` (flat diagnostics), or one that flattens its dict
    (for a duck-typed device that does not derive from :class:`Device`)."""
    values = getattr(device, "diagnostics_values", None)
    if values is not None:
        return values  # type: ignore[no-any-return]
    diagnostics = device.diagnostics

    def flatten() -> tuple[float, ...]:
        out: list[float] = []
        for v in diagnostics().values():
            if isinstance(v, bool | int | float | np.floating | np.integer):
                out.append(v)
            else:
                out.extend(v)
        return tuple(out)

    return flatten


def run_loop(
    device: Device,
    controller: Any,
    *,
    duration: float,
    rate: float = 1000.0,
    realtime: bool = False,
    supervisor: SafetySupervisor | None = None,
    log: LogWriter | str | Path | None = None,
    progress: Callable[[float, float], None] | None = None,
    metadata: Mapping[str, Any] | None = None,
    spin_time: float = 200e-6,
    priority: int | None = 50,
    handle_sigint: bool = True,
    clock: Callable[[], float] | None = None,
    sleep: Callable[[float], None] | None = None,
    observer: Callable[[float, bytes], float] | None = None,
) -> RunResult:
    """Run the closed loop for ``duration`` seconds at ``rate``.

    Args:
        device: The device (simulated or hardware), through the :class:`Device` interface only.
        controller: An object with ``step(lengths, cable_velocities, sensor_force) ->
            ControlOutput`` (the :class:`~cablehaptics.control.AdmittanceController`), already
            reset to the device's start pose.
        duration: Device time to run [s]; ``round(duration * rate)`` periods.
        rate: Control rate [Hz]; the period dt = 1 / rate is passed to ``device.advance``.
        realtime: Pace to the wall clock with absolute deadlines (sleep, then spin).
        supervisor: The safety supervisor; ``None`` runs unsupervised (tests, benchmarks).
        log: A :class:`LogWriter`, a directory to write the log into, or ``None`` to keep the
            log in memory.
        progress: Called as ``progress(t, duration)`` about ten times a second of wall time,
            and once at the end.
        metadata: Extra JSON-serialisable description stored in a new log's header.
        spin_time: Real time only: how long before each deadline to stop sleeping and spin [s].
        priority: Real time only: SCHED_FIFO priority to try (1-99), or ``None`` not to try.
        handle_sigint: Turn Ctrl-C (SIGINT) into an operator stop (main thread only): the
            supervisor ramps the torques down, the log is flushed and the result returned.
        clock: Wall clock [s] (default ``time.perf_counter``); injectable for tests.
        sleep: Sleep function [s] (default ``time.sleep``); injectable for tests.
        observer: Called as ``observer(t, record)`` every ``observer.every`` periods (default
            1), after the period's work and timing, with the period's packed log record; it
            returns the wall time it held the loop [s] (a pause; real-time deadlines move by
            it) or 0. The live view's hook (:class:`cablehaptics.viewer.LoopLink`).

    Returns:
        The :class:`RunResult`; the log is closed (flushed, with its ``timing.json``).

    Raises:
        ConfigurationError: If duration, rate or spin_time is invalid.
        DeviceError: If the device's diagnostics change shape during the run.
        CableHapticsError: From the controller, if it raises without a supervisor.
    """
    duration = _positive_finite("duration", duration)
    rate = _positive_finite("rate", rate)
    if not (isinstance(spin_time, int | float) and 0 <= spin_time < 1.0 / rate):
        raise ConfigurationError("spin_time", spin_time, f"a time in [0, {1.0 / rate:g}) [s]")
    if priority is not None and not (isinstance(priority, int) and 1 <= priority <= 99):
        raise ConfigurationError("priority", priority, "an integer in 1..99, or None")
    n_steps = round(duration * rate)
    if n_steps < 1:
        raise ConfigurationError("duration", duration, f"at least one period (1 / rate = "
                                 f"{1.0 / rate:g} s)")
    dt = 1.0 / rate
    m = device.n_cables
    clock = clock or time.perf_counter
    sleep = sleep or time.sleep

    columns, units, layout = log_columns(m, device.diagnostics())
    diag = _flat_diagnostics(device)
    n_diag = sum(size or 1 for _key, size in layout)
    if len(diag()) != n_diag:
        raise DeviceError(
            f"diagnostics_values() gave {len(diag())} values: expected {n_diag}, the "
            f"diagnostics layout {layout}"
        )
    meta = {"rate": rate, "dt": dt, "duration": duration, "realtime": bool(realtime),
            "n_cables": m, "simulated": bool(getattr(device, "simulated", False))}
    meta.update(metadata or {})
    if isinstance(log, LogWriter):
        writer = log
        if writer.columns != columns:
            raise ConfigurationError(
                "log.columns", writer.columns[:6], f"the loop's columns {columns[:6]}..."
            )
    else:
        writer = LogWriter(log, columns, units=units, metadata=meta)
    # One record is one struct.pack call with every value unpacked in place, written inline
    # below (a function call per record costs more); the diagnostics come as one flat tuple
    # (about 1.8 us for 86 columns on the 2-core test machine, against 3.0 us unpacking the
    # diagnostics dict key by key).
    pack = writer.pack
    push = writer.push

    stop_flag = [False]
    old_handler = None
    if handle_sigint and threading.current_thread() is threading.main_thread():

        def _on_sigint(signum: int, frame: Any) -> None:
            if stop_flag[0]:  # a second Ctrl-C: give up at once (the log is still flushed)
                raise KeyboardInterrupt
            stop_flag[0] = True

        old_handler = signal.signal(signal.SIGINT, _on_sigint)

    if supervisor is not None:
        supervisor.event_sink = writer.event
    events_local: list[dict[str, Any]] = []

    nan_output = _NanOutput(m)
    # Timing buffers preallocated (filled by index, no list growth in the loop).
    computes = array.array("d", bytes(8 * n_steps))
    latenesses = array.array("d", bytes(8 * n_steps) if realtime else b"")
    wakes = array.array("d", bytes(8 * n_steps) if realtime else b"")
    overruns = 0
    stopped_by: str | None = None
    fifo = mlock = False
    restore: Callable[[], None] | None = None
    gc_was_enabled = gc.isenabled()
    step_fn = controller.step
    read_l = device.read_cable_lengths
    read_v = device.read_cable_velocities
    read_f = device.read_force
    send = device.command_torques
    advance = device.advance
    dev_time = device.time
    moded: Any = supervisor if supervisor is not None else _Unsupervised
    if supervisor is not None:
        check_inputs = supervisor.check_inputs
        command = supervisor.command
    nan = math.nan
    every = max(1, int(getattr(observer, "every", 1)))
    k = 0
    try:
        if realtime:
            fifo, mlock, restore = _enter_realtime(priority)
        # No collector pauses during the run (the loop makes no reference cycles); in
        # simulation too, where a collection of the whole heap costs many periods.
        gc.disable()
        t_start = clock()
        deadline = t_start
        last_flush = t_start
        for k in range(n_steps):
            if realtime:
                remaining = deadline - clock()
                if remaining > spin_time:
                    sleep(remaining - spin_time)
                now = clock()
                while now < deadline:
                    now = clock()
                late = now - deadline
            else:
                now = clock()
                late = nan
            t = dev_time()
            lengths = read_l()
            velocities = read_v()
            force = read_f()
            if supervisor is None:
                out = step_fn(lengths, velocities, force)
                torques = out.torques
            else:
                out = None
                if check_inputs(t, lengths, velocities, force):
                    try:
                        out = step_fn(lengths, velocities, force)
                    except CableHapticsError as exc:
                        supervisor.controller_failed(t, exc)
                if stop_flag[0] and supervisor.mode != 3:
                    supervisor.request_stop(t, "operator_stop")
                torques = command(t, out)
                if out is None:
                    out = nan_output
            send(torques)
            d = diag()
            advance(dt)
            end = clock()
            comp = end - now
            try:
                o = out
                rec = pack(t, now - t_start, late, comp, *o.position, *o.model_velocity,
                          *o.sensor_force, *o.gravity_force, *o.contact_force, *o.total_force,
                          o.in_contact, o.penetration, o.fk_residual, o.fk_iterations,
                          *lengths, *velocities, *o.desired_cable_velocities,
                          *o.torques_unsaturated, *o.torques, *torques, moded.mode, *d)
                push(rec)
            except struct.error as exc:
                raise DeviceError(
                    f"step {k}: a diagnostics value or reading changed size ({exc}); expected "
                    f"the layout {layout} and {m} cables"
                ) from exc
            computes[k] = comp
            if realtime:
                latenesses[k] = late
                wakes[k] = now
                if k == 0:
                    # The first period pays one-off start-up costs (loading compiled kernels,
                    # the first sensor read, page faults): the fixed-rate schedule starts
                    # when it ends, instead of opening with a burst of overruns.
                    deadline = end
                deadline += dt
                if end > deadline:
                    overruns += 1
                    if supervisor is not None:
                        supervisor.on_overrun(t, end - deadline)
                elif supervisor is not None:
                    supervisor.on_period_ok()
            if observer is not None and not k % every:
                held = observer(t, rec)
                if held:
                    deadline += held
            if k & 31 == 31:
                if end - last_flush >= writer.flush_interval:
                    last_flush = end
                    writer.flush(end)
                    if progress is not None:
                        progress(t + dt, duration)
            if supervisor is not None:
                if supervisor.finished:
                    stopped_by = supervisor.stop_reason
                    break
            elif stop_flag[0]:
                stopped_by = "operator_stop"
                ev = {"t": t, "step": k, "name": "operator_stop", "action": "stop",
                      "detail": {"reason": "SIGINT without a supervisor"}}
                events_local.append(ev)
                writer.event(ev)
                break
        t_end = clock()
    except BaseException:
        writer.close()  # flushed and closed: what was logged up to the error stays readable
        raise
    finally:
        if gc_was_enabled:
            gc.enable()
        if realtime and restore is not None:
            restore()
        if old_handler is not None:
            signal.signal(signal.SIGINT, old_handler)
        if supervisor is not None:
            supervisor.event_sink = None
        writer.flush()
    steps_run = k + 1
    timing = _timing_stats(realtime, rate, steps_run, t_end - t_start, computes[:steps_run],
                           latenesses[:steps_run], wakes[:steps_run], overruns, fifo, mlock)
    writer.close(timing.to_dict())
    if progress is not None:
        progress(min(steps_run * dt, duration), duration)
    events = list(supervisor.events) if supervisor is not None else events_local
    runlog = writer.to_runlog() if writer.path is None else None
    return RunResult(
        timing=timing,
        events=events,
        stopped_by=stopped_by,
        n_steps=steps_run,
        log_path=writer.path,
        supervisor_mode=MODE_NAMES[supervisor.mode] if supervisor is not None else "normal",
        _log=runlog,
    )


def _timing_stats(
    realtime: bool,
    rate: float,
    n_steps: int,
    wall: float,
    computes: Sequence[float],
    latenesses: Sequence[float],
    wakes: Sequence[float],
    overruns: int,
    fifo: bool,
    mlock: bool,
) -> TimingStats:
    c = np.asarray(computes, dtype=float) * 1e6
    nan = math.nan

    def q(a: np.ndarray, p: float) -> float:
        return float(np.percentile(a, p)) if a.size else nan

    if realtime and len(latenesses):
        lat = np.asarray(latenesses, dtype=float) * 1e6
        periods = np.diff(np.asarray(wakes, dtype=float)) * 1e6
        perr = np.abs(periods - 1e6 / rate)
        lat_med, lat_p99, lat_max = q(lat, 50), q(lat, 99), float(lat.max())
        perr_p99 = q(perr, 99)
    else:
        lat_med = lat_p99 = lat_max = perr_p99 = nan
    device_time = n_steps / rate
    return TimingStats(
        realtime=bool(realtime),
        rate=rate,
        n_steps=n_steps,
        device_time=device_time,
        wall_time=wall,
        realtime_factor=device_time / wall if wall > 0 else math.inf,
        compute_us_median=q(c, 50),
        compute_us_p99=q(c, 99),
        compute_us_max=float(c.max()) if c.size else nan,
        lateness_us_median=lat_med,
        lateness_us_p99=lat_p99,
        lateness_us_max=lat_max,
        period_error_us_p99=perr_p99,
        overruns=overruns,
        overrun_fraction=overruns / n_steps if n_steps else 0.0,
        sched_fifo=fifo,
        mlockall=mlock,
    )


def _enter_realtime(priority: int | None) -> tuple[bool, bool, Callable[[], None]]:
    """Try SCHED_FIFO and mlockall; returns (fifo_ok, mlock_ok, restore)."""
    fifo = False
    old_policy = old_param = None
    if priority is not None and hasattr(os, "sched_setscheduler"):
        try:
            old_policy = os.sched_getscheduler(0)
            old_param = os.sched_getparam(0)
            os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(priority))
            fifo = True
        except (OSError, AttributeError):
            fifo = False
    mlock = False
    libc = None
    try:
        name = ctypes.util.find_library("c")
        libc = ctypes.CDLL(name, use_errno=True) if name else None
        if libc is not None:
            mcl_current, mcl_future = 1, 2
            mlock = libc.mlockall(mcl_current | mcl_future) == 0
    except (OSError, AttributeError):
        mlock = False

    def restore() -> None:
        if fifo and old_policy is not None and old_param is not None:
            try:
                os.sched_setscheduler(0, old_policy, old_param)
            except OSError:
                pass
        if mlock and libc is not None:
            libc.munlockall()

    return fifo, mlock, restore


def _positive_finite(name: str, value: Any) -> float:
    if isinstance(value, bool) or not isinstance(value, int | float) or not value > 0:
        raise ConfigurationError(name, value, "a positive number")
    if not math.isfinite(value):
        raise ConfigurationError(name, value, "a finite positive number")
    return float(value)
