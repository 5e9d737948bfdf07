"""The loop of :func:`~cablehaptics.runtime.run_loop` in simulation when the fused path can run.

Chunks of periods go through a :class:`~cablehaptics.fused.FusedRunner` (one compiled call
each); a period the runner's fast path cannot take (the supervisor would act, a fault is
scheduled, the control step fails, the start) runs here with the period-by-period code of
``run_loop``, unchanged. Timing columns of a fused record: ``wall_time`` is the chunk's start
plus its mean period times the record's index, ``compute_time`` the chunk's mean period, both
[s]; ``lateness`` is NaN as in every simulated run.
"""

from __future__ import annotations

import array
import math
import struct
from collections.abc import Callable
from typing import Any

import numpy as np

from ..errors import CableHapticsError, DeviceError
from .log import LogWriter

__all__ = ["run_hybrid"]

#: 0, 1, 2, ... (the record index within a chunk).
_INDEX = np.arange(1 << 16, dtype=float)


def run_hybrid(
    runner: Any,
    device: Any,
    controller: Any,
    supervisor: Any,
    writer: LogWriter,
    n_steps: int,
    dt: float,
    duration: float,
    clock: Callable[[], float],
    diag: Callable[[], tuple[float, ...]],
    computes: Any,
    nan_output: Any,
    layout: Any,
    sigint: Any,
    progress: Callable[[float, float], None] | None,
    events_local: list[dict[str, Any]],
    t_start: float,
) -> tuple[int, str | None]:
    """Run ``n_steps`` periods, fused where possible; returns the index of the last period run
    and the name of the event that stopped the run early (or ``None``)."""
    m = device.n_cables
    pack = writer.pack
    push = writer.push
    push_records = writer.push_records
    step_fn = controller.step
    read_l = device.read_cable_lengths
    read_v = device.read_cable_velocities
    read_f = device.read_force
    send = device.command_torques
    advance = device.advance
    dev_time = device.time
    run = runner.run
    ready = runner.ready
    if supervisor is not None:
        check_inputs = supervisor.check_inputs
        command = supervisor.command
    nan = math.nan
    last_flush = t_start
    stopped_by: str | None = None
    # an in-memory log keeps every record: the kernel writes them straight into one table of
    # the run's rows (the reference periods' rows too), which the log keeps as it is (no
    # per-chunk arrays, no copy into one at the end); a log on disk gets a new array per chunk
    # (the writer holds it until its next flush)
    table = np.empty((n_steps, runner.width)) if writer.path is None else None
    unpack_row = np.frombuffer
    k = 0
    last = 0
    while k < n_steps:
        if not sigint.requested and ready():
            c0 = clock()
            rec = run(n_steps - k, None if table is None else table[k:])
            n = len(rec)
            if n:
                c1 = clock()
                mean = (c1 - c0) / n
                rec[:, 1] = (c0 - t_start) + mean * _INDEX[:n]
                rec[:, 2] = nan
                rec[:, 3] = mean
                push_records(rec, copy=False)
                computes[k : k + n] = _repeat(mean, n)
                last = k + n - 1
                k += n
                if c1 - last_flush >= writer.flush_interval:
                    last_flush = c1
                    writer.flush(c1)
                    if progress is not None:
                        progress(k * dt, duration)
                if not runner.stopped or k >= n_steps:
                    continue
                # the chunk stopped before period k: the reference code runs it (calling the
                # runner again first would only stop there again)
        # one period by the reference code of run_loop (simulation: no pacing)
        now = clock()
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
            if sigint.requested and supervisor.mode != 3:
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
            record = pack(t, now - t_start, nan, comp, *o.position, *o.model_velocity,
                          *o.sensor_force, *o.gravity_force, *o.contact_force, *o.total_force,
                          o.in_contact, o.penetration, o.fk_residual, o.fk_iterations,
                          *lengths, *velocities, *o.desired_cable_velocities,
                          *o.torques_unsaturated, *o.torques, *torques,
                          supervisor.mode if supervisor is not None else 0, *d)
            if table is None:
                push(record)
            else:
                table[k] = unpack_row(record, dtype="<f8")
                push_records(table[k : k + 1], copy=False)
        except struct.error as exc:
            raise DeviceError(
                f"step {k}: a diagnostics value or reading changed size ({exc}); expected "
                f"the layout {layout} and {m} cables"
            ) from exc
        computes[k] = comp
        last = k
        if end - last_flush >= writer.flush_interval:
            last_flush = end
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
        k += 1
    return last, stopped_by


def _repeat(value: float, n: int) -> array.array[float]:
    """``n`` copies of ``value`` as a float array."""
    return array.array("d", [value]) * n
