"""The fixed-rate control loop: device -> supervisor -> controller -> supervisor -> device -> log.

One period k of :func:`run_loop` is::

    t, lengths, rates, force = device.read_sample()           (sample)
    supervisor.check_inputs(...)                              (NaN, stale, saturated, jumps)
    out = controller.step(lengths, rates, force)              (admittance control, eq. 15-28)
    torques = supervisor.command(t, out)                      (workspace, slack, saturation, modes)
    device.command_torques(torques)
    the device's diagnostics into the period's record (diagnostics_into, or diagnostics_values)
    device.advance(dt); the rest of the record
    real time only: wait for the absolute deadline t0 + (k + 1) dt (sleep, then spin)

In simulation (``realtime=False``) the loop steps as fast as it can and is deterministic: nothing
in it depends on the wall clock except the timing columns. In real time it paces to the wall
clock with absolute deadlines (no drift): it sleeps until ``spin_time`` before the deadline, then
spins on ``time.perf_counter``. With ``skip_missed``, after a stall longer than a period it
resumes on the latest slot that has passed (the missed slots are counted in
``TimingStats.skipped_periods``) rather than running the missed periods back to back. It tries
``SCHED_FIFO`` and ``mlockall`` where the process is permitted (and records whether they
worked), and pauses the garbage collector during the run.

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
import gc
import math
import struct
import sys
import time
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from ..device.interface import Device
from ..errors import CableHapticsError, ConfigurationError, DeviceError
from .controller import Controller
from .fused_loop import PeriodCalls, run_hybrid
from .interrupt import SigintStop
from .log import LogWriter, RunLog
from .pacing import RealtimeOptions, enter_realtime
from .recording import RecordBlocks, loop_metadata, open_writer
from .safety import MODE_NAMES, SafetySupervisor
from .timing import TimingStats, timing_stats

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
        fused_periods: Periods run by the fused simulation path (0: none).
        path: ``"fused"`` if the fused path ran periods, else ``"per-period"``.
        path_note: Why the fused path did not run, when it did not.
        simulated: Whether the device said it is simulated.
    """

    timing: TimingStats
    events: list[dict[str, Any]]
    stopped_by: str | None
    n_steps: int
    log_path: Path | None = None
    supervisor_mode: str = "normal"
    _log: RunLog | None = field(default=None, repr=False)
    fused_periods: int = 0
    path: str = "per-period"
    path_note: str = ""
    simulated: bool = False

    @property
    def path_description(self) -> str:
        """One line on the path the periods took (the commands print it)."""
        if self.path == "fused":
            return (f"simulation path: fused ({self.fused_periods} of {self.n_steps} periods "
                    "in compiled chunks, the rest period by period)")
        note = f" ({self.path_note})" if self.path_note else ""
        return f"simulation path: per-period{note}"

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
        if self.simulated:
            out["simulation_path"] = self.path_description
        described = (getattr(log, "metadata", None) or {}).get("controller")
        if isinstance(described, str):
            out["controller"] = described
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


def _diagnostics_writer(
    device: Any, diag: Callable[[], tuple[float, ...]], n_diag: int
) -> Callable[[Any, int], None]:
    """``write(buffer, offset)``: the period's diagnostics into the log record at byte
    ``offset``, as the log's float64: the device's own ``diagnostics_into`` (a simulated
    device copies them from its period array) on a little-endian machine, else (a device
    without one, or a wrapper that only delegates it) one pack of ``diag()`` (the flat
    diagnostics) that raises ``struct.error`` if they are not ``n_diag`` values."""
    into = getattr(device, "diagnostics_into", None)
    # only the device's own (a wrapper that delegates it would bypass its own diagnostics)
    if getattr(into, "__self__", None) is device and sys.byteorder == "little":
        return into  # type: ignore[no-any-return]
    pack = struct.Struct(f"<{n_diag}d").pack_into

    def write(buffer: Any, offset: int) -> None:
        pack(buffer, offset, *diag())

    return write


def _sampler(device: Any) -> Callable[[], tuple[Any, Any, Any, Any]]:
    """The device's ``read_sample`` (time, lengths, rates and force in one call), or one that
    makes the four calls (for a duck-typed device that does not derive from :class:`Device`,
    or a wrapper that only delegates ``read_sample`` to the device it wraps)."""
    sample = getattr(device, "read_sample", None)
    # only the device's own (a wrapper that delegates it would bypass its own reads)
    if getattr(sample, "__self__", None) is device:
        return sample  # type: ignore[no-any-return]
    dev_time = device.time
    read_l = device.read_cable_lengths
    read_v = device.read_cable_velocities
    read_f = device.read_force

    def read_sample() -> tuple[Any, Any, Any, Any]:
        return dev_time(), read_l(), read_v(), read_f()

    return read_sample


def run_loop(
    device: Device,
    controller: Controller,
    *,
    duration: float,
    rate: float = 1000.0,
    realtime: bool = False,
    supervisor: SafetySupervisor | None = None,
    log: LogWriter | str | Path | None = None,
    progress: Callable[[float, float], None] | None = None,
    metadata: Mapping[str, Any] | None = None,
    spin_time: float | None = None,
    priority: int | None = 50,
    handle_sigint: bool = True,
    clock: Callable[[], float] | None = None,
    sleep: Callable[[float], None] | None = None,
    fused: bool | None = None,
    observer: Callable[[float, bytes], float] | None = None,
    skip_missed: bool = False,
    cpu: int | str | None = None,
    idle_latency_us: int | None = 0,
    steer_irqs: bool = False,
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
        spin_time: Real time only: how long before each deadline to stop sleeping and spin [s];
            ``None``: 200 us, at most a fifth of the period (:func:`.pacing.default_spin_time`).
        priority: Real time only: SCHED_FIFO priority to try (1-99), or ``None`` not to try.
        handle_sigint: Turn Ctrl-C (SIGINT) into an operator stop (main thread only): the
            supervisor ramps the torques down, the log is flushed and the result returned.
        clock: Wall clock [s] (default ``time.perf_counter``); injectable for tests.
        sleep: Sleep function [s] (default ``time.sleep``); injectable for tests.
        skip_missed: Real time only: after a stall longer than a period, resume on the latest
            slot that has passed (the missed slots counted in ``TimingStats.skipped_periods``)
            instead of running the missed periods back to back until the schedule has caught
            up (the default, deadlines never move).
        cpu: Real time only: the CPU to pin the loop to (``None``, the default: not pinned;
            ``"auto"``: the last one when there are two or more; ``"quiet"``: the one with the
            fewest device interrupts that cannot be moved; :func:`.pacing.loop_cpu`).
        idle_latency_us: Real time only: the CPU wake-up latency limit held during the run
            (``/dev/cpu_dma_latency``; 0: idle CPUs poll) [us], or ``None`` to leave it.
        steer_irqs: Real time only: move the movable device interrupts off the loop's CPU
            for the run and put them back after (root only; the record is
            ``TimingStats.irq_steering``; :class:`.pacing.RealtimeOptions`).
        fused: The fused simulation path (:mod:`cablehaptics.fused`): ``None`` (the default)
            uses it when it can (a simulated run, not real time, of a simulated device on a
            numba plant and an ``AdmittanceController``), ``False`` never, ``True`` requires
            it. The records are the same floats either way (the timing columns aside); the
            result says which ran (``RunResult.fused_periods``, ``RunResult.path``).
        observer: Called as ``observer(t, record)`` every ``observer.every`` periods (default
            1), after the period's work and timing, with the period's packed log record; it
            returns the wall time it held the loop [s] (a pause; real-time deadlines move by
            it) or 0. The live view's hook (:class:`cablehaptics.viewer.LoopLink`).

    Returns:
        The :class:`RunResult`; the log is closed (flushed, with its ``timing.json``).

    Raises:
        ConfigurationError: If duration, rate or spin_time is invalid, or ``fused=True`` and
            the fused path cannot run.
        DeviceError: If the device's diagnostics change shape during the run.
        CableHapticsError: From the controller, if it raises without a supervisor.
    """
    duration = _positive_finite("duration", duration)
    rate = _positive_finite("rate", rate)
    rt_options = RealtimeOptions(spin_time, priority, cpu, idle_latency_us,
                                 steer_irqs=steer_irqs)
    rt_options.check(1.0 / rate)
    n_steps = round(duration * rate)
    if n_steps < 1:
        raise ConfigurationError("duration", duration, f"at least one period (1 / rate = "
                                 f"{1.0 / rate:g} s)")
    dt = 1.0 / rate
    m = device.n_cables
    clock = clock or time.perf_counter

    columns, units, layout = log_columns(m, device.diagnostics())
    diag = _flat_diagnostics(device)
    n_diag = sum(size or 1 for _key, size in layout)
    if len(diag()) != n_diag:
        raise DeviceError(
            f"diagnostics_values() gave {len(diag())} values: expected {n_diag}, the "
            f"diagnostics layout {layout}"
        )
    runner: Any = None
    why_not = ("real time" if realtime else "a live view observes every period"
               if observer is not None else "turned off")
    if fused is not False and not realtime and observer is None:
        from ..fused import fused_runner

        runner, why_not = fused_runner(device, controller, supervisor, len(columns))
    if fused and runner is None:
        raise ConfigurationError("fused", fused, f"a run the fused path can take ({why_not})")
    meta = loop_metadata(rate, duration, realtime, m, getattr(device, "simulated", False),
                         metadata)
    writer = open_writer(log, columns, units, meta)
    # One record is written in place at a byte offset of a preallocated block: the device's
    # diagnostics (its last columns) by the device before it advances (write_diag: a simulated
    # device copies them from its period array), then the rest by one struct.pack_into with
    # every value unpacked in place, written inline below (a function call per record costs
    # more; a bytes object per record costs an allocation). The blocks' rows go to the writer
    # before each flush (RecordBlocks).
    records = RecordBlocks(writer, records=n_steps)
    size = records.size
    n_head = len(columns) - n_diag
    pack_into = struct.Struct(("" if sys.byteorder == "little" else "<") + f"{n_head}d").pack_into
    diag_at = 8 * n_head
    write_diag = _diagnostics_writer(device, diag, n_diag)
    block = records.block
    block_end = records.end
    off = 0
    pace = rt_options.pacer(dt, clock, sleep).wait

    sigint = SigintStop(handle_sigint)
    if supervisor is not None:
        supervisor.event_sink = writer.event
    events_local: list[dict[str, Any]] = []

    nan_output = _NanOutput(m)
    # Timing buffers preallocated (filled by index, no list growth in the loop).
    computes = array.array("d", bytes(8 * n_steps))
    latenesses = array.array("d", bytes(8 * n_steps) if realtime else b"")
    wakes = array.array("d", bytes(8 * n_steps) if realtime else b"")
    overruns = 0
    skipped = 0
    stopped_by: str | None = None
    fifo = mlock = False
    restore: Callable[[], None] | None = None
    gc_was_enabled = gc.isenabled()
    step_fn = controller.step
    sample = _sampler(device)
    send = device.command_torques
    advance = device.advance
    moded: Any = supervisor if supervisor is not None else _Unsupervised
    if supervisor is not None:
        check_inputs = supervisor.check_inputs
        command = supervisor.command
    nan = math.nan
    every = max(1, int(getattr(observer, "every", 1)))
    k = 0
    try:
        sigint.__enter__()
        if realtime:
            fifo, mlock, restore = enter_realtime(rt_options)
        # No collector pauses during the run (the loop makes no reference cycles); in
        # simulation too, where a collection of the whole heap costs many periods.
        gc.disable()
        t_start = clock()
        deadline = t_start
        last_flush = t_start
        if runner is not None:
            calls = PeriodCalls(sample, write_diag, pack_into, size, diag_at, _Unsupervised)
            k, stopped_by = run_hybrid(
                runner, device, controller, supervisor, writer, n_steps, dt, duration, clock,
                calls, computes, nan_output, layout, sigint, progress, events_local, t_start,
            )
        for k in range(n_steps if runner is None else 0):
            if realtime:
                now = pace(deadline)
                late = now - deadline
            else:
                now = clock()
                late = nan
            t, lengths, velocities, force = sample()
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
                if sigint.requested and supervisor.mode != 3:
                    supervisor.request_stop(t, "operator_stop")
                torques = command(t, out)
                if out is None:
                    out = nan_output
            send(torques)
            try:
                write_diag(block, off + diag_at)  # the period's diagnostics, before advancing
            except struct.error as exc:
                raise _changed_size(k, exc, layout, m) from exc
            advance(dt)
            end = clock()
            comp = end - now
            try:
                o = out
                pack_into(block, off, t, now - t_start, late, comp, *o.position,
                          *o.model_velocity, *o.sensor_force, *o.gravity_force,
                          *o.contact_force, *o.total_force, o.in_contact, o.penetration,
                          o.fk_residual, o.fk_iterations, *lengths, *velocities,
                          *o.desired_cable_velocities, *o.torques_unsaturated, *o.torques,
                          *torques, moded.mode)
            except struct.error as exc:
                raise _changed_size(k, exc, layout, m) from exc
            off += size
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
                    if skip_missed and end > deadline + dt:
                        # more than a whole period behind (a stall): resume on the schedule's
                        # next slot instead of running the missed periods back to back, which
                        # would render them at the wrong rate; the slots are counted
                        missed = int((end - deadline) / dt)
                        deadline += missed * dt
                        skipped += missed
                elif supervisor is not None:
                    supervisor.on_period_ok()
            if observer is not None and not k % every:
                held = observer(t, records.record(off - size))
                if held:
                    deadline += held
            if off == block_end:
                block, off = records.next_block(off)
            if k & 31 == 31:
                if end - last_flush >= writer.flush_interval:
                    last_flush = end
                    records.hand_over(off)
                    writer.flush(end)
                    if progress is not None:
                        progress(t + dt, duration)
            if supervisor is not None:
                if supervisor.finished:
                    stopped_by = supervisor.stop_reason
                    break
            elif sigint.requested:
                stopped_by = "operator_stop"
                ev = {"t": t, "step": k, "name": "operator_stop", "action": "stop",
                      "detail": {"reason": "SIGINT without a supervisor"}}
                events_local.append(ev)
                writer.event(ev)
                break
        t_end = clock()
    except BaseException:
        records.hand_over(off)
        writer.close()  # flushed and closed: what was logged up to the error stays readable
        raise
    finally:
        records.hand_over(off)
        if gc_was_enabled:
            gc.enable()
        if realtime and restore is not None:
            restore()
        sigint.__exit__(None, None, None)
        if supervisor is not None:
            supervisor.event_sink = None
        writer.flush()
    steps_run = k + 1
    timing = timing_stats(realtime, rate, steps_run, t_end - t_start, computes[:steps_run],
                          latenesses[:steps_run], wakes[:steps_run], overruns, fifo, mlock,
                          skipped, getattr(restore, "report", None))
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
        fused_periods=runner.periods if runner is not None else 0,
        path=("fused" if runner is not None and runner.periods else "per-period"),
        path_note="" if runner is not None else why_not,
        simulated=bool(getattr(device, "simulated", False)),
    )


def _changed_size(k: int, exc: struct.error, layout: Any, m: int) -> DeviceError:
    """The loop's error for a record whose values do not fit its columns."""
    return DeviceError(
        f"step {k}: a diagnostics value or reading changed size ({exc}); expected "
        f"the layout {layout} and {m} cables"
    )


def _positive_finite(name: str, value: Any) -> float:
    if isinstance(value, bool) or not isinstance(value, int | float) or not value > 0:
        raise ConfigurationError(name, value, "a positive number")
    if not math.isfinite(value):
        raise ConfigurationError(name, value, "a finite positive number")
    return float(value)
