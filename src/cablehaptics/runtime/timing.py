"""The timing statistics of one run of a loop: :class:`TimingStats`."""

from __future__ import annotations

import math
from collections.abc import Callable, Mapping, Sequence
from dataclasses import asdict, dataclass, field, fields
from typing import Any

import numpy as np

__all__ = ["TimingStats", "timing_stats"]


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
        skipped_periods: Schedule slots skipped after stalls longer than a period (real time
            only): the loop resumed on the next slot instead of running them back to back.
        cpu: The CPU the loop was pinned to (-1: not pinned; real time only).
        idle_latency_us: The CPU wake-up latency limit held during the run [us] (-1: none).
        voluntary_switches, involuntary_switches: The loop thread's context switches during
            the run (-1: not counted, in simulation). An involuntary one is a preemption.
        minor_faults, major_faults: The loop thread's page faults during the run (-1: not
            counted).
        steal_s_loop_cpu, steal_s_all: Steal time during the run [s]: the time the hypervisor
            ran something else while the loop's CPU (all CPUs) had work (NaN: unknown).
        clock_start: ``time.perf_counter()`` when the real-time settings were in place, just
            before the first period [s]; with the log's ``wall_time`` it places every period
            on the machine's monotonic clock (NaN in simulation).
        interrupts_by_cpu: What each CPU took during the run (real time only; ``{}``
            elsewhere): CPU index (a string) -> counts of TLB shootdowns (``TLB``), function-call
            and reschedule IPIs (``CAL``, ``RES``), local timer (``LOC``), IRQ work (``IWI``)
            and device interrupts (``device``), from ``/proc/interrupts`` before and after.
        irq_steering: The record of the device interrupts steered off the loop's CPU
            (``steer_irqs=True``; :meth:`cablehaptics.runtime.irqs.IrqSteering.to_dict`), or
            ``{}``.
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
    skipped_periods: int = 0
    cpu: int = -1
    idle_latency_us: int = -1
    voluntary_switches: int = -1
    involuntary_switches: int = -1
    minor_faults: int = -1
    major_faults: int = -1
    steal_s_loop_cpu: float = math.nan
    steal_s_all: float = math.nan
    clock_start: float = math.nan
    interrupts_by_cpu: dict[str, dict[str, int]] = field(default_factory=dict)
    irq_steering: dict[str, Any] = field(default_factory=dict)

    def to_dict(self) -> dict[str, Any]:
        return asdict(self)


def timing_stats(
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
    skipped: int = 0,
    isolation: Callable[[], Mapping[str, Any]] | None = None,
) -> TimingStats:
    """The statistics of a run of ``n_steps`` periods at ``rate`` [Hz] over ``wall`` [s]: the
    per-period work ``computes`` [s] and, in real time, the latenesses [s] and wake-up times
    [s] of each period; ``isolation``, the real-time session's ``report`` (see
    :class:`~cablehaptics.runtime.pacing.RealtimeSession`), fills the CPU, context-switch,
    page-fault and steal fields."""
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
    extra: dict[str, Any] = {}
    if isolation is not None:
        names = {f.name for f in fields(TimingStats)}
        extra = {k: v for k, v in isolation().items() if k in names}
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
        skipped_periods=skipped,
        **extra,
    )
