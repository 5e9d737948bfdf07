"""Runtime benchmarks: closed-loop speed in simulation, real-time pacing, and the loop's overhead.

Keys (``run(quick)``):

- ``sim_lumped_realtime_factor``: device time / wall time of the whole closed loop on the
  per-period ``Device`` path (``run_loop(..., fused=False)``: simulated lumped device,
  admittance controller, supervisor, in-memory log) on the box-and-sphere scene with
  the exploring hand, after start-up; ``sim_rigid_realtime_factor`` the same on the rigid plant
  (NaN, with ``sim_rigid_error``, if that plant is unavailable).
- ``loop_lateness_us_p99`` and ``loop_overrun_fraction``: the real-time loop at 1 kHz for 10 s
  (quick) or 60 s, driving the same closed loop (sleep, then spin, absolute deadlines,
  SCHED_FIFO where permitted); ``loop_lateness_us_p99_baseline`` and
  ``loop_overrun_fraction_baseline``: the same loop and deadlines paced by plain ``time.sleep``
  (no spin, no SCHED_FIFO); ``loop_drift_ms_relative_sleep``: how far naive
  ``time.sleep(dt - elapsed)`` pacing drifts from the schedule in 10 s.
- ``loop_4khz_*``: the same real-time closed loop at 4 kHz for half the duration (lateness
  p99 and max, overruns, skipped slots, compute median and p99), reported beside the 1 kHz run;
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


def _sim_factor(plant: str, duration: float) -> float:
    """The per-period ``Device`` path (``fused=False``; the fused one is :mod:`.simulation`'s)."""
    from ..runtime import run_loop

    session = _session(plant)
    # start-up: the first period (JIT warm-up, caches) is excluded by a short run first
    run_loop(session.device, session.controller, duration=0.05, supervisor=session.supervisor,
             fused=False)
    session = _session(plant)
    res = run_loop(session.device, session.controller, duration=duration,
                   supervisor=session.supervisor, fused=False)
    return res.timing.realtime_factor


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


def run(quick: bool) -> dict[str, Any]:
    """Run the runtime benchmarks (see the module docstring for the keys)."""
    from ..runtime import run_loop

    rt_duration = 10.0 if quick else 60.0
    sim_duration = 10.0 if quick else 60.0
    results: dict[str, Any] = {}
    results["loop_overhead_us_median"] = _overhead(False, 20000)
    results["loop_overhead_us_supervised"] = _overhead(True, 20000)
    results["sim_lumped_realtime_factor"] = _sim_factor("lumped", sim_duration)
    try:
        results["sim_rigid_realtime_factor"] = _sim_factor("rigid", 2.0 if quick else 10.0)
    except Exception as exc:  # the rigid plant is optional (MuJoCo extra)
        results["sim_rigid_realtime_factor"] = math.nan
        results["sim_rigid_error"] = f"{type(exc).__name__}: {exc}"
    from ..runtime import SafetySupervisor

    # The supervisor watches every period but is told never to stop on overruns, so that the
    # statistics cover the whole duration (on a shared VM a host stall of tens of ms would
    # otherwise end the run early and leave the numbers to a fraction of it).
    session = _session()
    watcher = SafetySupervisor(session.spec, overrun_limit=10**9)
    res = run_loop(session.device, session.controller, duration=rt_duration, realtime=True,
                   supervisor=watcher)
    t = res.timing
    results["loop_steps"] = res.n_steps
    results["loop_stopped_by"] = res.stopped_by
    results["loop_lateness_us_p99"] = t.lateness_us_p99
    results["loop_lateness_us_max"] = t.lateness_us_max
    results["loop_overrun_fraction"] = t.overrun_fraction
    results["loop_overruns"] = t.overruns
    results["loop_compute_us_p99"] = t.compute_us_p99
    results["loop_compute_us_max"] = t.compute_us_max
    results["loop_sched_fifo"] = t.sched_fifo
    results["loop_mlockall"] = t.mlockall
    results["loop_skipped_periods"] = t.skipped_periods
    results["loop_duration_s"] = rt_duration
    # The same closed loop at 4 kHz, reported beside it (no target)
    session = _session(rate=4000.0)
    watcher = SafetySupervisor(session.spec, dt=session.dt, overrun_limit=10**9)
    fast = run_loop(session.device, session.controller, duration=rt_duration / 2, rate=4000.0,
                    realtime=True, supervisor=watcher)
    t4 = fast.timing
    results["loop_4khz_lateness_us_p99"] = t4.lateness_us_p99
    results["loop_4khz_lateness_us_max"] = t4.lateness_us_max
    results["loop_4khz_overrun_fraction"] = t4.overrun_fraction
    results["loop_4khz_overruns"] = t4.overruns
    results["loop_4khz_skipped_periods"] = t4.skipped_periods
    results["loop_4khz_compute_us_median"] = t4.compute_us_median
    results["loop_4khz_compute_us_p99"] = t4.compute_us_p99
    results["loop_4khz_steps"] = fast.n_steps
    # Baseline: the same loop and absolute deadlines, paced by plain time.sleep (no spin, no
    # SCHED_FIFO).
    session = _session()
    patient = SafetySupervisor(session.spec, overrun_limit=10**9)  # measure, never stop
    base = run_loop(session.device, session.controller, duration=rt_duration, realtime=True,
                    supervisor=patient, spin_time=0.0, priority=None)
    results["loop_lateness_us_p99_baseline"] = base.timing.lateness_us_p99
    results["loop_overrun_fraction_baseline"] = base.timing.overrun_fraction
    results["loop_steps_baseline"] = base.n_steps
    results["loop_drift_ms_relative_sleep"] = _relative_sleep_drift(min(rt_duration, 10.0))
    return results
