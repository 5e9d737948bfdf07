"""The loop of :func:`~cablehaptics.runtime.run_loop` in simulation when the fused path can run.

Chunks of periods go through a :class:`~cablehaptics.fused.FusedRunner` (one compiled call
each); a period the runner's fast path cannot take (the supervisor would act, a fault is
scheduled, the control step fails, the start) runs here with the period-by-period code of
``run_loop``: the same calls in the same order (the device's ``read_sample``, the supervisor,
the controller, the command, the diagnostics written into the record by ``diagnostics_into``
before ``advance``, the rest of the record by one ``struct.pack_into``), given by ``run_loop``.
An in-memory log's reference records are packed straight into the run's one table, between the
fused chunks' rows, and handed to the writer in runs (before the next chunk, before a flush, at
the end or on an error); a log on disk gets them through a :class:`RecordBlocks`. Timing
columns of a fused record: ``wall_time`` is the chunk's start plus its mean period times the
record's index, ``compute_time`` the chunk's mean period, both [s]; ``lateness`` is NaN as in
every simulated run.
"""

from __future__ import annotations

import array
import math
import struct
import sys
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import numpy as np

from ..errors import CableHapticsError, DeviceError
from .log import LogWriter
from .recording import RecordBlocks

__all__ = ["PeriodCalls", "run_hybrid"]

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
    period: PeriodCalls,
    computes: Any,
    nan_output: Any,
    layout: Any,
    sigint: Any,
    progress: Callable[[float, float], None] | None,
    events_local: list[dict[str, Any]],
    t_start: float,
) -> tuple[int, str | None]:
    """Run ``n_steps`` periods, fused where possible; returns the index of the last period run
    and the name of the event that stopped the run early (or ``None``).

    ``period`` holds ``run_loop``'s per-period calls (:class:`PeriodCalls`); the reference
    periods make exactly those calls, so their records are the per-period loop's floats."""
    m = device.n_cables
    push_records = writer.push_records
    step_fn = controller.step
    sample = period.sample
    write_diag = period.write_diag
    pack_into = period.pack_into
    size = period.size
    diag_at = period.diag_at
    moded = supervisor if supervisor is not None else period.unsupervised
    send = device.command_torques
    advance = device.advance
    run = runner.run
    ready = runner.ready
    if supervisor is not None:
        check_inputs = supervisor.check_inputs
        command = supervisor.command
    nan = math.nan
    last_flush = t_start
    stopped_by: str | None = None
    # an in-memory log keeps every record: the kernel writes them straight into one table of
    # the run's rows, the reference periods pack theirs into the same table (row k at byte
    # k * size), and the log keeps it as it is (no per-chunk arrays, no copy into one at the
    # end); a log on disk gets a new array per chunk (the writer holds it until its next
    # flush) and the reference records in blocks
    # (little-endian machines: the records are packed in the native byte order, the log's)
    table = (np.empty((n_steps, runner.width)) if writer.path is None
             and sys.byteorder == "little" else None)
    if table is not None:
        blocks = None
        buffer: Any = memoryview(table).cast("B")
    else:
        blocks = RecordBlocks(writer)
        buffer = blocks.block
    pending = -1  # in memory: the first reference row not handed to the writer yet (-1: none)
    off = 0  # on disk: the byte offset of the next reference record in the current block

    def hand_over() -> None:
        # the reference records packed since the last hand-over, to the writer, in order
        nonlocal pending
        if table is not None:
            if pending >= 0:
                push_records(table[pending:k], copy=False)
                pending = -1
        elif blocks is not None:
            blocks.hand_over(off)

    k = 0
    last = 0
    try:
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
                    hand_over()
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
                    # the chunk stopped before period k: the reference code runs it (calling
                    # the runner again first would only stop there again)
            # one period by the reference code of run_loop (simulation: no pacing)
            now = clock()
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
            at = k * size if table is not None else off
            try:
                write_diag(buffer, at + diag_at)  # the period's diagnostics, before advancing
            except struct.error as exc:
                raise _changed_size(k, exc, layout, m) from exc
            advance(dt)
            end = clock()
            comp = end - now
            try:
                o = out
                pack_into(buffer, at, t, now - t_start, nan, comp, *o.position,
                          *o.model_velocity, *o.sensor_force, *o.gravity_force,
                          *o.contact_force, *o.total_force, o.in_contact, o.penetration,
                          o.fk_residual, o.fk_iterations, *lengths, *velocities,
                          *o.desired_cable_velocities, *o.torques_unsaturated, *o.torques,
                          *torques, moded.mode)
            except struct.error as exc:
                raise _changed_size(k, exc, layout, m) from exc
            if table is not None:
                if pending < 0:
                    pending = k
            else:
                off += size
                if off == blocks.end:  # type: ignore[union-attr]
                    buffer, off = blocks.next_block(off)  # type: ignore[union-attr]
            computes[k] = comp
            last = k
            k += 1  # the record of period k - 1 is whole: a hand-over now includes it
            if end - last_flush >= writer.flush_interval:
                last_flush = end
                hand_over()
                writer.flush(end)
                if progress is not None:
                    progress(t + dt, duration)
            if supervisor is not None:
                if supervisor.finished:
                    stopped_by = supervisor.stop_reason
                    break
            elif sigint.requested:
                stopped_by = "operator_stop"
                ev = {"t": t, "step": k - 1, "name": "operator_stop", "action": "stop",
                      "detail": {"reason": "SIGINT without a supervisor"}}
                events_local.append(ev)
                writer.event(ev)
                break
    finally:
        hand_over()  # every whole record reaches the writer, on an error too
    return last, stopped_by


@dataclass(frozen=True, slots=True)
class PeriodCalls:
    """``run_loop``'s per-period calls, for the reference periods of :func:`run_hybrid`.

    Attributes:
        sample: ``() -> (t, lengths, velocities, force)``: the device's ``read_sample``.
        write_diag: ``(buffer, offset)``: the period's diagnostics into a record at a byte
            offset (the device's ``diagnostics_into``, or one pack of its flat diagnostics).
        pack_into: ``(buffer, offset, *values)``: the rest of a record (its first columns).
        size: Bytes per record.
        diag_at: Byte offset of the diagnostics within a record.
        unsupervised: Stands in for the supervisor's ``mode`` (0) in an unsupervised run.
    """

    sample: Callable[[], tuple[Any, Any, Any, Any]]
    write_diag: Callable[[Any, int], None]
    pack_into: Callable[..., None]
    size: int
    diag_at: int
    unsupervised: Any


def _changed_size(k: int, exc: struct.error, layout: Any, m: int) -> DeviceError:
    """The error for a record whose values do not fit its columns (as ``run_loop``'s)."""
    return DeviceError(
        f"step {k}: a diagnostics value or reading changed size ({exc}); expected "
        f"the layout {layout} and {m} cables"
    )


def _repeat(value: float, n: int) -> array.array[float]:
    """``n`` copies of ``value`` as a float array."""
    return array.array("d", [value]) * n
