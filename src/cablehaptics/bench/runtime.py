"""Runtime benchmarks: closed-loop speed in simulation, real-time pacing, and the loop's overhead.

Keys (``run(quick)``):

- ``sim_lumped_realtime_factor``: device time / wall time of the whole closed loop on the
  per-period ``Device`` path (``run_loop(..., fused=False)``: simulated lumped device,
  admittance controller, supervisor, in-memory log) on the box-and-sphere scene with
  the exploring hand, after start-up: the median of 5 runs of 12 s (2 s when quick), each in a
  fresh session, with every run's factor in ``sim_lumped_realtime_factor_runs``;
  ``sim_rigid_realtime_factor`` the same on the rigid plant
  (NaN, with ``sim_rigid_error``, if that plant is unavailable).
- ``loop_lateness_us_p99`` and ``loop_overrun_fraction``: the real-time loop at 1 kHz for 10 s
  (quick) or 60 s, driving the same closed loop with the runtime's defaults (sleep, then an
  adaptive spin, absolute deadlines, SCHED_FIFO, mlockall, idle latency held, not pinned,
  where permitted), with a stall witness on the other CPU; every key of :func:`realtime_run`
  with the prefix ``loop_``: ``loop_overrun_fraction_upper95`` (the 95 % Poisson bound),
  ``loop_overruns_machine`` / ``_other`` / ``_machine_by_chance``, ``loop_overrun_incidents``,
  ``loop_involuntary_switches``, ``loop_minor_faults``, ``loop_major_faults``, ``loop_steal_s``,
  ``loop_cpu``, ``loop_idle_latency_us``, ``loop_witness_gaps``, ...;
  ``loop_lateness_us_p99_baseline`` and ``loop_overrun_fraction_baseline``: the same loop and
  deadlines paced by plain ``time.sleep`` (no spin, no SCHED_FIFO, no CPU of its own, no idle
  latency); ``loop_drift_ms_relative_sleep``: how far naive ``time.sleep(dt - elapsed)`` pacing
  drifts from the schedule in 10 s.
- ``loop_interrupts_by_cpu``: what each CPU took during the main run (TLB shootdowns, function
  call and reschedule IPIs, local timer, IRQ work, device interrupts; ``/proc/interrupts``
  before and after, :func:`cablehaptics.runtime.irqs.interrupt_deltas`).
- ``loop_irq_*`` (:func:`irq_rounds`): interleaved rounds of the defaults, the defaults with the
  movable device interrupts steered off the loop's CPU (``steer_irqs=True``, root only;
  ``_steered_moved`` / ``_refused`` / ``_note`` say what it did) and pinned to the CPU with the
  fewest unmovable device interrupts (``cpu="quiet"``), 4 of 10 s (2 of 3 s quick): per arm
  overruns, incidents, the incident ratio against the defaults with its exact interval, and
  the interrupts per second on each CPU.
- ``loop_pooled_*``: the overrun rate of the defaults over every run of them (the main run and
  the defaults' rounds of ``loop_irq_*``), overruns and incidents, each with its exact 95 %
  Poisson interval (``_low95`` / ``_high95``): the target is a rate, and pooling the runs of
  the same settings is its honest figure; ``loop_overrun_fraction`` (the main run alone, the
  figure of earlier rounds) stays beside it.
- ``loop_unisolated_*``: the 1 kHz run again with SCHED_FIFO and mlockall but without the idle
  latency held (the defaults before it); ``loop_pinned_*``: again pinned to a CPU of its own
  (``cpu="auto"``, not the default).
- ``loop_diagnosis_*``: a 1 kHz run of half the duration with a second witness on the loop's
  own CPU (``realtime_run(local_witness=True)``): ``loop_diagnosis_overruns_machine``,
  ``_overruns_loop_cpu``, ``_overruns_ours``.
- ``loop_traced_*``: the 1 kHz defaults for half the duration under a kernel trace
  (``realtime_run(trace=True)``, root only): ``loop_traced_trace_causes`` (incidents by cause:
  ``vm_stall``, ``cpu_stall``, ``wake_latency``, ``preempted``, ``own``),
  ``_trace_holders``, ``_trace_sources`` (what the loop's CPU ran before each period: idle, a
  companion, another process, or the loop stayed), ``_trace_ipis`` (the inter-processor
  interrupts of the run by kind, sent by this process or by others, and those that reached the
  loop while it ran, :func:`cablehaptics.runtime.stalls.ipi_census`), ``_trace_error``.
- ``loop_sleep_overshoot_us_{median,p99,p999,max}``: how late ``time.sleep(800 us)`` wakes under
  the same settings, against ``loop_spin_window_us``, the spin window's floor at 1 kHz.
- ``loop_4khz_*``: the same real-time closed loop at 4 kHz for half the duration (the same keys),
  reported beside the 1 kHz run;
  ``loop_skipped_periods``: 0 (the default schedule catches up; ``skip_missed`` is off).
- ``loop_overhead_us_median`` (and ``_supervised``): the loop's own cost per period, with a device
  and controller that do nothing (log packing, the supervisor's checks, bookkeeping).
"""

from __future__ import annotations

import math
import time
from typing import Any

__all__ = ["run"]


def _session(plant: str = "lumped", rate: float = 1000.0) -> Any:
    from ..experiments.scenarios import build_session

    return build_session("box_sphere", plant=plant, dt=1.0 / rate)


def _sim_factor(plant: str, duration: float, repeats: int = 1) -> tuple[float, list[float]]:
    """The per-period ``Device`` path (``fused=False``; the fused one is :mod:`.simulation`'s):
    the median real-time factor of ``repeats`` runs of ``duration / repeats`` each, in fresh
    sessions of one process, and every run's factor.

    One long run is at the mercy of one placement: runs of the same work in fresh processes
    differ by about 15 % on this VM, so the headline is a median, with the runs beside it.
    """
    import statistics

    from ..runtime import run_loop

    session = _session(plant)
    # start-up: the first period (JIT warm-up, caches) is excluded by a short run first
    run_loop(session.device, session.controller, duration=0.05, supervisor=session.supervisor,
             fused=False)
    factors = []
    for _ in range(repeats):
        session = _session(plant)
        res = run_loop(session.device, session.controller, duration=duration / repeats,
                       supervisor=session.supervisor, fused=False)
        factors.append(res.timing.realtime_factor)
    return statistics.median(factors), factors


def _relative_sleep_drift(duration: float, rate: float = 1000.0) -> float:
    """Naive pacing, ``time.sleep(dt - elapsed)`` after each period: its drift [ms] at the end.

    Each sleep overshoots a little and nothing corrects it, so the schedule drifts without bound
    (the reason the runtime uses absolute deadlines).
    """
    session = _session()
    dev, ctrl = session.device, session.controller
    dt = 1.0 / rate
    n = round(duration * rate)
    clock = time.perf_counter
    t0 = clock()
    for _ in range(n):
        start = clock()
        out = ctrl.step(dev.read_cable_lengths(), dev.read_cable_velocities(), dev.read_force())
        dev.command_torques(out.torques)
        dev.diagnostics()
        dev.advance(dt)
        elapsed = clock() - start
        if elapsed < dt:
            time.sleep(dt - elapsed)
    return 1e3 * ((clock() - t0) - n * dt)


class _NullDevice:
    simulated = True

    def __init__(self, m: int, lengths: list[float]) -> None:
        self.n_cables = m
        self._l = lengths
        self._v = [0.0] * m
        self._t = 0.0
        self._d = {"true_position": (0.5, 0.7, 0.7), "tensions": (5.0,) * m,
                   "applied_torques": (0.1,) * m, "hand_force": (0.0, 0.0, 0.0)}

    def read_cable_lengths(self):
        return self._l

    def read_cable_velocities(self):
        return self._v

    def read_force(self):
        # A reading that changes every period, as a live sensor's does (a frozen one is a fault).
        return (0.1 + self._t, 0.2, 0.3)

    def command_torques(self, torques):
        pass

    def advance(self, dt):
        self._t += dt

    def time(self):
        return self._t

    def diagnostics(self):
        return self._d

    def diagnostics_values(self):
        # What a real device offers the loop: its diagnostics as one flat tuple.
        return self._flat

    @property
    def _flat(self):
        flat = getattr(self, "_flat_cache", None)
        if flat is None:
            flat = self._flat_cache = tuple(v for value in self._d.values() for v in value)
        return flat


class _NullController:
    def __init__(self, output: Any) -> None:
        self._out = output

    def step(self, lengths, velocities, force):
        return self._out


def _overhead(supervised: bool, steps: int) -> float:
    from ..control import ControlOutput
    from ..device import paper_device
    from ..runtime import SafetySupervisor, run_loop

    spec = paper_device()
    p = spec.home_position()
    lengths = spec.mechanism.cable_lengths(p).tolist()
    m = spec.n_cables
    tau = (spec.min_torque,) * m
    out = ControlOutput(tuple(p.tolist()), (0.0,) * 3, (0.1, 0.2, 0.3), (0.0,) * 3, (0.0,) * 3,
                        (0.1, 0.2, 0.3), False, 0.0, (0.0,) * m, tau, tau, 1e-6, 1)
    dev = _NullDevice(m, lengths)
    sup = SafetySupervisor(spec) if supervised else None
    res = run_loop(dev, _NullController(out), duration=steps / 1000.0, supervisor=sup)
    return 1e6 * res.timing.wall_time / res.n_steps


#: The keys of :func:`realtime_run` reported for the comparison runs.
_ISOLATION_KEYS = ("lateness_us_p99", "lateness_us_max", "overruns", "overrun_fraction",
                   "overrun_incidents", "overruns_machine", "overruns_other", "steps")


def realtime_run(rate: float, duration: float, *, local_witness: bool = False,
                 trace: bool = False, **options: Any) -> dict[str, Any]:
    """One real-time closed loop (box and sphere, exploring hand, supervisor that never stops
    on overruns, in-memory log) at ``rate`` [Hz] for ``duration`` [s], with a stall witness on
    another CPU; ``options`` go to ``run_loop`` (``cpu``, ``idle_latency_us``, ...).

    Returns the timing (lateness p99 and max [us], overruns, their fraction and its 95 %
    Poisson upper bound, compute median and p99 [us], skipped slots, SCHED_FIFO, mlockall, the
    CPU, the idle latency held), the thread's counters over the run (involuntary and
    voluntary switches, minor and major faults, steal time of its CPU [s]) and the split of
    the overruns: ``overruns_machine`` (coinciding with a gap of the witness: the machine
    stopped the other CPU too; ``overruns_machine_by_chance`` how many would coincide if the
    gaps fell at random), ``overruns_other`` (the rest), ``overrun_incidents`` (runs of
    consecutive overruns: one stall can cost several periods) and the witness's gaps.

    With ``local_witness`` a second witness runs on the loop's own CPU at a higher SCHED_FIFO
    priority than the loop (it preempts the loop for a few us at a time, so this run is a
    diagnosis, not the measurement of record), and the overruns split three ways:
    ``overruns_machine`` (the other CPU stopped too), ``overruns_loop_cpu`` (only the loop's CPU
    stopped: the hypervisor descheduling it, or another task's non-preemptible kernel section
    there) and ``overruns_ours`` (both witnesses ran: the loop itself was slow).
    """
    import numpy as np

    from ..runtime import SafetySupervisor, run_loop
    from ..runtime.pacing import companion_cpus, loop_cpu
    from ..runtime.stalls import (
        StallWitness,
        attribute_overruns,
        coincident,
        overrun_windows,
        poisson_interval,
    )

    session = _session(rate=rate)
    watcher = SafetySupervisor(session.spec, dt=session.dt, overrun_limit=10**9)
    others = companion_cpus(options.get("cpu", "auto")) or companion_cpus("auto")
    witness = StallWitness(min(others) if others else None)
    own = loop_cpu(options.get("cpu", "auto"))
    local = StallWitness(own, priority=70) if local_witness and own is not None else None
    tracer = None
    events: list[Any] = []
    if trace:
        from ..runtime.stalls import SchedTrace, companion_threads, trace_buffer_kb

        tracer = SchedTrace(buffer_kb=trace_buffer_kb(duration))
        threads = companion_threads([witness.pid or 0])
        tracer.start()
    try:
        res = run_loop(session.device, session.controller, duration=duration, rate=rate,
                       realtime=True, supervisor=watcher, **options)
    finally:
        if tracer is not None:
            events = tracer.stop()
            tracer.close()
        seen = witness.stop()
        seen_local = local.stop() if local is not None else None
    t = res.timing
    log = res.log
    windows = overrun_windows(log["wall_time"], log["lateness"], log["compute_time"],
                              1.0 / rate, t.clock_start)
    split = attribute_overruns(windows, seen.gaps,
                               span=(t.clock_start, t.clock_start + t.wall_time))
    out: dict[str, Any] = {}
    if tracer is not None:
        import os
        from collections import Counter

        from ..runtime.stalls import explain_overruns, ipi_census, switch_in_sources

        causes = explain_overruns(windows, log["lateness"], events, os.getpid()) if events \
            else []
        out = {"trace_causes": dict(Counter(c.kind for c in causes)),
               "trace_holders": dict(Counter(c.holder.split(":")[0] for c in causes
                                             if c.holder)),
               "trace_sources": switch_in_sources(
                   t.clock_start + np.asarray(log["wall_time"]), log["lateness"],
                   log["compute_time"], 1.0 / rate, events, os.getpid(), threads)
               if events else {},
               "trace_ipis": ipi_census(events, os.getpid(),
                                        (t.clock_start, t.clock_start + t.wall_time)),
               "trace_lost_events": tracer.lost, "trace_error": tracer.error}
    if seen_local is not None:
        remote = coincident(windows, seen.gaps)
        here = coincident(windows, seen_local.gaps)
        out = {"overruns_loop_cpu": int(np.sum(here & ~remote)),
               "overruns_ours": int(np.sum(~here & ~remote)),
               "local_witness_gaps": len(seen_local.gaps),
               "local_witness_cpu": seen_local.cpu,
               "local_witness_error": seen_local.error}
    return out | {
        "steps": res.n_steps,
        "stopped_by": res.stopped_by,
        "lateness_us_p99": t.lateness_us_p99,
        "lateness_us_max": t.lateness_us_max,
        "overruns": t.overruns,
        "overrun_fraction": t.overrun_fraction,
        "overrun_fraction_upper95": poisson_interval(t.overruns)[1] / max(res.n_steps, 1),
        "compute_us_median": t.compute_us_median,
        "compute_us_p99": t.compute_us_p99,
        "compute_us_max": t.compute_us_max,
        "skipped_periods": t.skipped_periods,
        "sched_fifo": t.sched_fifo,
        "mlockall": t.mlockall,
        "cpu": t.cpu,
        "idle_latency_us": t.idle_latency_us,
        "involuntary_switches": t.involuntary_switches,
        "voluntary_switches": t.voluntary_switches,
        "minor_faults": t.minor_faults,
        "major_faults": t.major_faults,
        "steal_s": t.steal_s_loop_cpu,
        "interrupts_by_cpu": t.interrupts_by_cpu,
        "irq_steering": t.irq_steering,
        "overruns_machine": split.machine,
        "overruns_machine_by_chance": split.machine_by_chance,
        "overruns_other": split.other,
        "overrun_incidents": split.incidents,
        "overrun_incidents_machine": split.machine_incidents,
        "witness_gaps": split.witness_gaps,
        "witness_stalled_s": split.witness_stalled_s,
        "witness_cpu": seen.cpu,
        "witness_sched_fifo": seen.sched_fifo,
        "witness_error": seen.error,
    }


#: The arms of :func:`irq_rounds`: the defaults, the defaults with the movable device
#: interrupts steered off the loop's CPU, and pinned to the CPU with the fewest unmovable ones.
IRQ_ARMS: dict[str, dict[str, Any]] = {"defaults": {}, "steered": {"steer_irqs": True},
                                       "quiet_cpu": {"cpu": "quiet"}}


def irq_rounds(rounds: int, duration: float, first: dict[str, Any] | None = None
               ) -> dict[str, Any]:
    """``rounds`` rounds of :data:`IRQ_ARMS`, each a :func:`realtime_run` at 1 kHz of
    ``duration`` [s], in A B C / C B A order; per arm (``loop_irq_<arm>_*``) the overruns,
    incidents, periods, the overruns coinciding with a witness gap, the median of the runs'
    p99 lateness, the interrupts each CPU took per second (median over the rounds), the
    incident ratio against the defaults (exact 95 % interval), and what the first steered run
    moved and could not move; and the pooled overrun rate of the defaults
    (``loop_pooled_*``): every defaults round plus ``first`` (the main run, same settings),
    overruns and incidents over all their periods, each with its exact 95 % Poisson interval.
    The target is a rate: more periods of the same settings pin it down better than one run
    (the main run's own figure stays ``loop_overrun_fraction``)."""
    import statistics

    from ..runtime.stalls import rate_ratio_interval

    rows: dict[str, list[dict[str, Any]]] = {a: [] for a in IRQ_ARMS}
    for i in range(rounds):
        order = list(IRQ_ARMS) if i % 2 == 0 else list(IRQ_ARMS)[::-1]
        for arm in order:
            rows[arm].append(realtime_run(1000.0, duration, **IRQ_ARMS[arm]))
    out: dict[str, Any] = {"loop_irq_rounds": rounds, "loop_irq_duration_s": duration}
    base_inc = sum(r["overrun_incidents"] for r in rows["defaults"])
    base_steps = sum(r["steps"] for r in rows["defaults"])
    for arm, runs in rows.items():
        key = f"loop_irq_{arm}"
        steps = sum(r["steps"] for r in runs)
        inc = sum(r["overrun_incidents"] for r in runs)
        out[f"{key}_overruns"] = sum(r["overruns"] for r in runs)
        out[f"{key}_overrun_incidents"] = inc
        out[f"{key}_overruns_machine"] = sum(r["overruns_machine"] for r in runs)
        out[f"{key}_steps"] = steps
        out[f"{key}_lateness_us_p99_median"] = float(statistics.median(
            r["lateness_us_p99"] for r in runs))
        out[f"{key}_cpu"] = [r["cpu"] for r in runs]
        rates: dict[str, dict[str, list[float]]] = {}
        for r in runs:
            per_s = 1000.0 / r["steps"]
            for cpu, kinds in r.get("interrupts_by_cpu", {}).items():
                for kind, count in kinds.items():
                    rates.setdefault(cpu, {}).setdefault(kind, []).append(count * per_s)
        out[f"{key}_interrupts_per_s"] = {
            cpu: {k: float(statistics.median(v)) for k, v in kinds.items()}
            for cpu, kinds in rates.items()}
        if arm != "defaults":
            ratio, lo, hi = rate_ratio_interval(inc, steps, base_inc, base_steps)
            out[f"{key}_incident_ratio"] = ratio
            out[f"{key}_incident_ratio_low"] = lo
            out[f"{key}_incident_ratio_high"] = hi
        steering = next((r["irq_steering"] for r in runs if r.get("irq_steering")), None)
        if steering is not None:
            out[f"{key}_moved"] = [c[1] for c in steering["changed"]]
            out[f"{key}_refused"] = [f"{r[1]}: {r[2]}" for r in steering["refused"]]
            out[f"{key}_note"] = steering["note"]
    out.update({f"loop_pooled_{k}": v for k, v in
                pooled_rate(list(rows["defaults"]) + ([first] if first else [])).items()})
    return out


def pooled_rate(runs: list[dict[str, Any]]) -> dict[str, Any]:
    """The overrun rate of several runs of the same settings (each a :func:`realtime_run`
    row): ``steps``, ``overruns``, ``overrun_fraction`` (overruns over every period) with its
    exact 95 % Poisson interval (``_low95``, ``_high95``, Garwood), the same for ``incidents``
    (``incident_rate``: runs of consecutive overruns, the independent events, whose interval
    is the honest one, since one stall costs several overruns), ``overruns_machine`` and
    ``runs``."""
    from ..runtime.stalls import poisson_interval

    n = sum(r["steps"] for r in runs)
    over = sum(r["overruns"] for r in runs)
    inc = sum(r["overrun_incidents"] for r in runs)
    lo, hi = poisson_interval(over)
    ilo, ihi = poisson_interval(inc)

    def per(x: float) -> float:
        return x / n if n else math.nan

    return {"steps": n, "overruns": over, "overrun_fraction": per(over),
            "overrun_fraction_low95": per(lo), "overrun_fraction_high95": per(hi),
            "incidents": inc, "incident_rate": per(inc), "incident_rate_low95": per(ilo),
            "incident_rate_high95": per(ihi),
            "overruns_machine": sum(r["overruns_machine"] for r in runs), "runs": len(runs)}


def sleep_overshoot(n: int, sleep_s: float = 800e-6, **options: Any) -> dict[str, float]:
    """How late ``time.sleep(sleep_s)`` wakes under the loop's real-time settings (``options``
    as :class:`~cablehaptics.runtime.pacing.RealtimeOptions`), ``n`` times: median, p99, p99.9
    and max [us]. The pacer's spin window must cover it for the loop to wake on time."""
    import numpy as np

    from ..runtime.pacing import RealtimeOptions, enter_realtime

    over = np.empty(n)
    clock = time.perf_counter
    _fifo, _mlock, restore = enter_realtime(RealtimeOptions(**options))
    try:
        for i in range(n):
            t0 = clock()
            time.sleep(sleep_s)
            over[i] = clock() - t0 - sleep_s
    finally:
        restore()
    q = np.percentile(over, [50, 99, 99.9]) * 1e6
    return {"median": float(q[0]), "p99": float(q[1]), "p999": float(q[2]),
            "max": float(over.max() * 1e6)}


def run(quick: bool) -> dict[str, Any]:
    """Run the runtime benchmarks (see the module docstring for the keys)."""
    from ..runtime import run_loop
    from ..runtime.pacing import default_spin_time

    rt_duration = 10.0 if quick else 60.0
    sim_duration = 10.0 if quick else 60.0
    results: dict[str, Any] = {}
    results["loop_overhead_us_median"] = _overhead(False, 20000)
    results["loop_overhead_us_supervised"] = _overhead(True, 20000)
    factor, runs = _sim_factor("lumped", sim_duration, repeats=5)
    results["sim_lumped_realtime_factor"] = factor
    results["sim_lumped_realtime_factor_runs"] = runs
    try:
        results["sim_rigid_realtime_factor"] = _sim_factor("rigid", 2.0 if quick else 10.0)[0]
    except Exception as exc:  # the rigid plant is optional (MuJoCo extra)
        results["sim_rigid_realtime_factor"] = math.nan
        results["sim_rigid_error"] = f"{type(exc).__name__}: {exc}"
    # The supervisor watches every period but is told never to stop on overruns, so that the
    # statistics cover the whole duration (on a shared VM a host stall of tens of ms would
    # otherwise end the run early and leave the numbers to a fraction of it).
    main = realtime_run(1000.0, rt_duration)
    results.update({f"loop_{k}": v for k, v in main.items()})
    results["loop_duration_s"] = rt_duration
    # The machine's interrupts on the loop's CPU: steered off it, and the CPU that takes the
    # fewest unmovable ones, against the defaults, in interleaved rounds; the defaults' rounds
    # pooled with the run above for the overrun rate
    results.update(irq_rounds(2 if quick else 4, 3.0 if quick else 10.0, main))
    # The same closed loop at 4 kHz, reported beside it (no target)
    fast = realtime_run(4000.0, rt_duration / 2)
    results.update({f"loop_4khz_{k}": v for k, v in fast.items()})
    # What the idle latency buys: the same 1 kHz loop with SCHED_FIFO and mlockall but without
    # the idle latency held (the defaults before it)
    loose = realtime_run(1000.0, 5.0 if quick else rt_duration, cpu=None, idle_latency_us=None)
    results.update({f"loop_unisolated_{k}": v for k, v in loose.items()
                    if k in _ISOLATION_KEYS})
    # Pinned to a CPU of its own (cpu="auto"), the option that is not the default
    pinned = realtime_run(1000.0, 5.0 if quick else rt_duration, cpu="auto")
    results.update({f"loop_pinned_{k}": v for k, v in pinned.items() if k in _ISOLATION_KEYS})
    # The diagnosis: a second witness on the loop's own CPU, above the loop's priority
    diag = realtime_run(1000.0, rt_duration / 2, local_witness=True, cpu="auto")
    results.update({f"loop_diagnosis_{k}": v for k, v in diag.items()
                    if k in _ISOLATION_KEYS or k.startswith(("overruns_", "local_witness"))})
    # The kernel's account: the 1 kHz defaults once more, under a scheduler trace (root only)
    traced = realtime_run(1000.0, rt_duration / 2, trace=True)
    results.update({f"loop_traced_{k}": v for k, v in traced.items()
                    if k in _ISOLATION_KEYS or k.startswith("trace_")})
    # The spin window against the sleep's own lateness under the same settings
    wake = sleep_overshoot(2000 if quick else 10000)
    results.update({f"loop_sleep_overshoot_us_{k}": v for k, v in wake.items()})
    results["loop_spin_window_us"] = 1e6 * default_spin_time(1e-3)
    # Baseline: the same loop and absolute deadlines, paced by plain time.sleep (no spin, no
    # SCHED_FIFO, no CPU of its own, no idle latency held).
    from ..runtime import SafetySupervisor

    session = _session()
    patient = SafetySupervisor(session.spec, overrun_limit=10**9)  # measure, never stop
    base = run_loop(session.device, session.controller, duration=rt_duration, realtime=True,
                    supervisor=patient, spin_time=0.0, priority=None, cpu=None,
                    idle_latency_us=None)
    results["loop_lateness_us_p99_baseline"] = base.timing.lateness_us_p99
    results["loop_overrun_fraction_baseline"] = base.timing.overrun_fraction
    results["loop_steps_baseline"] = base.n_steps
    results["loop_drift_ms_relative_sleep"] = _relative_sleep_drift(min(rt_duration, 10.0))
    return results
