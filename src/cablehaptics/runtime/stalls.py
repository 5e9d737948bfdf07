"""Where a real-time loop's overruns come from: a stall witness and the attribution of overruns.

A loop that misses its deadline was either stopped by something of ours (its own work, a page
fault, a preemption by another task of the machine) or by the machine itself (the hypervisor
descheduling the virtual CPUs: nothing in the guest runs). The two look the same from inside
the loop. A **witness** tells them apart: a small process on another CPU, at SCHED_FIFO, that
sleeps ``interval`` and reads the clock, over and over, and records every gap between two of
its clock reads longer than ``threshold``. Nothing on its CPU can delay it but interrupts,
higher real-time priorities and the machine, so an overrun of the loop that coincides with a
witness gap is a machine stall; the rest are the loop's own (or a stall of the loop's CPU
alone, which the per-CPU steal time of ``/proc/stat`` shows).

- :func:`watch`: the witness's loop (clock and sleep injectable: tested with a fake clock).
- :class:`StallWitness`: runs :func:`watch` in its own process (``python -m
  cablehaptics.runtime.stalls``), pinned and at SCHED_FIFO where permitted; ``stop()`` returns
  the gaps.
- :func:`overrun_windows` and :func:`attribute_overruns`: the overruns of a run (from its log's
  ``wall_time``, ``lateness`` and ``compute_time`` columns) and how many coincide with a gap.
- :func:`cpu_steal_ticks`, :func:`thread_usage`: the machine's steal time per CPU and this
  thread's context switches and page faults, read before and after a run.
"""

from __future__ import annotations

import json
import math
import os
import signal
import subprocess
import sys
import time
from collections.abc import Callable, Sequence
from dataclasses import asdict, dataclass
from typing import Any

import numpy as np

__all__ = [
    "OverrunAttribution",
    "StallWitness",
    "attribute_overruns",
    "coincident",
    "cpu_steal_ticks",
    "overrun_windows",
    "poisson_interval",
    "rate_ratio_interval",
    "thread_usage",
    "watch",
]

#: Default gap that counts as a stall [s]: far above a FIFO task's wake-up latency (tens of us)
#: and below the slack a 1 kHz period leaves after its work (most of 1 ms).
DEFAULT_THRESHOLD = 300e-6
#: Default sleep between two clock reads of the witness [s].
DEFAULT_INTERVAL = 100e-6


def watch(
    stop: Callable[[], bool],
    *,
    threshold: float = DEFAULT_THRESHOLD,
    interval: float = DEFAULT_INTERVAL,
    clock: Callable[[], float] = time.perf_counter,
    sleep: Callable[[float], None] = time.sleep,
    max_gaps: int = 100_000,
) -> tuple[list[tuple[float, float]], int]:
    """Read the clock every ``interval`` [s] until ``stop()`` is true; return ``(gaps, reads)``:
    each gap ``(start, end)`` [s, clock time] between two consecutive clock reads more than
    ``threshold`` [s] apart (at most ``max_gaps``, the first ones), and the number of reads.

    The time between two reads is the sleep plus its wake-up latency plus whatever stopped the
    process; ``threshold`` must exceed ``interval`` plus the normal wake-up latency."""
    gaps: list[tuple[float, float]] = []
    last = clock()
    reads = 1
    while not stop():
        sleep(interval)
        now = clock()
        reads += 1
        if now - last > threshold and len(gaps) < max_gaps:
            gaps.append((last, now))
        last = now
    return gaps, reads


@dataclass(frozen=True)
class WitnessReport:
    """What a witness saw.

    Attributes:
        gaps: ``(start, end)`` of every gap longer than ``threshold`` [s, ``perf_counter`` time,
            which is CLOCK_MONOTONIC and shared by every process of the machine].
        reads: Clock reads made.
        wall: Time watched [s].
        threshold: The gap that counts [s].
        cpu: The CPU it was pinned to (-1: not pinned).
        sched_fifo: Whether it got SCHED_FIFO.
        error: Why it saw nothing, if it could not run.
    """

    gaps: list[tuple[float, float]]
    reads: int
    wall: float
    threshold: float
    cpu: int
    sched_fifo: bool
    error: str = ""

    @property
    def stalled_time(self) -> float:
        """Sum of the gaps [s]."""
        return float(sum(b - a for a, b in self.gaps))

    def to_dict(self) -> dict[str, Any]:
        d = asdict(self)
        d.pop("gaps")
        d["n_gaps"] = len(self.gaps)
        d["stalled_s"] = self.stalled_time
        d["longest_gap_us"] = max(((b - a) * 1e6 for a, b in self.gaps), default=0.0)
        return d


class StallWitness:
    """The witness in its own process: start, run the loop, ``stop()`` for the report.

    Args:
        cpu: CPU to pin the witness to (``None``: not pinned; give one the loop is not on).
        priority: SCHED_FIFO priority to try (``None``: none).
        threshold: Gap that counts as a stall [s].
        interval: Sleep between clock reads [s].

    The witness is a child that dies with its parent. If it cannot start, ``stop()`` returns an
    empty report whose ``error`` says why (it never raises).
    """

    def __init__(self, cpu: int | None = None, *, priority: int | None = 60,
                 threshold: float = DEFAULT_THRESHOLD,
                 interval: float = DEFAULT_INTERVAL) -> None:
        self.cpu = cpu
        self.threshold = float(threshold)
        self._error = ""
        self._header: dict[str, Any] = {}
        self.proc: subprocess.Popen[str] | None = None
        from .._lifecycle import set_parent_death_signal

        src = os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__))))
        env = dict(os.environ)
        env["PYTHONPATH"] = src + (os.pathsep + env["PYTHONPATH"] if env.get("PYTHONPATH")
                                   else "")
        args = [sys.executable, "-m", "cablehaptics.runtime.stalls",
                json.dumps({"cpu": cpu, "priority": priority, "threshold": threshold,
                            "interval": interval, "parent": os.getpid()})]
        try:
            self.proc = subprocess.Popen(
                args, env=env, stdin=subprocess.DEVNULL, stdout=subprocess.PIPE,
                stderr=subprocess.PIPE, text=True, preexec_fn=set_parent_death_signal)
            line = self.proc.stdout.readline() if self.proc.stdout else ""
            self._header = json.loads(line)
        except (OSError, ValueError) as exc:
            self._error = f"the witness did not start: {exc}"
            self._kill()

    @property
    def pid(self) -> int | None:
        return self.proc.pid if self.proc is not None else None

    def _kill(self) -> None:
        proc = getattr(self, "proc", None)
        if proc is not None and proc.poll() is None:
            proc.kill()
            proc.wait()

    def stop(self, timeout: float = 10.0) -> WitnessReport:
        """End the witness and return what it saw."""
        empty = WitnessReport([], 0, 0.0, self.threshold, -1, False, self._error)
        proc = self.proc
        if proc is None or self._error:
            return empty
        try:
            proc.send_signal(signal.SIGUSR1)
            out, _err = proc.communicate(timeout=timeout)
            data = json.loads(out.strip().splitlines()[-1])
        except (OSError, ValueError, IndexError, subprocess.TimeoutExpired) as exc:
            self._kill()
            return WitnessReport([], 0, 0.0, self.threshold, -1, False,
                                 f"the witness gave no report: {exc}")
        return WitnessReport([tuple(g) for g in data["gaps"]], int(data["reads"]),
                             float(data["wall"]), self.threshold,
                             int(self._header.get("cpu", -1)),
                             bool(self._header.get("sched_fifo", False)))

    def __enter__(self) -> StallWitness:
        return self

    def __exit__(self, *exc: Any) -> None:
        self._kill()


def _witness_main(config: dict[str, Any]) -> None:
    """The witness process: pin, SCHED_FIFO, say what it got on one line, watch until
    SIGUSR1, print the gaps as JSON."""
    from .._lifecycle import die_with_parent

    die_with_parent(int(config["parent"]))
    cpu = config.get("cpu")
    pinned = -1
    if cpu is not None:
        try:
            os.sched_setaffinity(0, {int(cpu)})
            pinned = int(cpu)
        except (OSError, ValueError):
            pinned = -1
    fifo = False
    if config.get("priority") is not None:
        try:
            os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(int(config["priority"])))
            fifo = True
        except (OSError, AttributeError):
            fifo = False
    flag = [False]
    signal.signal(signal.SIGUSR1, lambda *_a: flag.__setitem__(0, True))
    print(json.dumps({"cpu": pinned, "sched_fifo": fifo}), flush=True)
    t0 = time.perf_counter()
    gaps, reads = watch(lambda: flag[0], threshold=float(config["threshold"]),
                        interval=float(config["interval"]))
    wall = time.perf_counter() - t0
    print(json.dumps({"gaps": gaps, "reads": reads, "wall": wall}), flush=True)


# ---------------------------------------------------------------------------------------- runs
def overrun_windows(
    wall_time: Sequence[float] | np.ndarray,
    lateness: Sequence[float] | np.ndarray,
    compute: Sequence[float] | np.ndarray,
    dt: float,
    t_start: float = 0.0,
) -> np.ndarray:
    """The overrun periods of a real-time run and the time each was held up: rows ``(k,
    deadline, end)`` [-, s, s] in the clock of ``t_start``.

    The loop's deadline of period k is its wake-up minus its lateness; the period overran if its
    work ended after the next deadline, ``lateness + compute > dt`` (``run_loop``'s rule:
    its deadlines advance by dt from the end of period 0, and the first period never counts).
    Whatever made it overrun happened between its deadline (when it should have started) and
    the end of its work. ``wall_time`` is the log's column (wake-up minus the loop's start).
    """
    w = np.asarray(wall_time, dtype=float)
    lat = np.asarray(lateness, dtype=float)
    c = np.asarray(compute, dtype=float)
    k = np.nonzero(lat + c > dt)[0]
    k = k[k >= 1]
    wake = t_start + w[k]
    return np.column_stack([k.astype(float), wake - lat[k], wake + c[k]])


@dataclass(frozen=True)
class OverrunAttribution:
    """How a run's overruns split between machine stalls and the rest.

    Attributes:
        overruns: Overrun periods.
        machine: Overruns whose window ``[deadline - margin, end + margin]`` overlaps a
            witness gap (the machine stalled the other CPU at the same time).
        other: overruns - machine: the loop's own, or a stall of its CPU alone.
        incidents: Runs of consecutive overrun periods (one stall can make several overruns
            while the schedule catches up).
        machine_incidents: Incidents with at least one machine overrun.
        witness_gaps: Gaps the witness saw during the run.
        witness_stalled_s: Their total length [s].
        machine_by_chance: How many overruns would coincide with a gap if the gaps fell at
            random, independently of the overruns (a Poisson process at the witness's rate
            and mean gap length over the run): the count ``machine`` must clearly exceed for
            the coincidence to mean a common cause (NaN without the run's span).
    """

    overruns: int
    machine: int
    other: int
    incidents: int
    machine_incidents: int
    witness_gaps: int
    witness_stalled_s: float
    machine_by_chance: float = math.nan

    @property
    def machine_share(self) -> float:
        """machine / overruns (NaN without overruns)."""
        return self.machine / self.overruns if self.overruns else math.nan

    def to_dict(self) -> dict[str, Any]:
        d = asdict(self)
        d["machine_share"] = self.machine_share
        return d


def coincident(windows: np.ndarray, gaps: Sequence[tuple[float, float]] | np.ndarray, *,
               margin: float = 50e-6) -> np.ndarray:
    """For each overrun window ``(k, deadline, end)`` of :func:`overrun_windows`, whether a
    gap ``(start, end)`` overlaps ``[deadline - margin, end + margin]`` (a boolean array)."""
    win = np.asarray(windows, dtype=float).reshape(-1, 3)
    g = np.asarray(gaps, dtype=float).reshape(-1, 2)
    hit = np.zeros(len(win), dtype=bool)
    if len(win) and len(g):
        g = g[np.argsort(g[:, 0])]
        # gap i overlaps window j iff g_start < end + margin and g_end > deadline - margin;
        # a running maximum of the gap ends makes it one binary search per window
        max_end = np.maximum.accumulate(g[:, 1])
        idx = np.searchsorted(g[:, 0], win[:, 2] + margin, side="left") - 1
        ok = idx >= 0
        hit[ok] = max_end[idx[ok]] > win[ok, 1] - margin
    return hit


def attribute_overruns(
    windows: np.ndarray,
    gaps: Sequence[tuple[float, float]],
    *,
    margin: float = 50e-6,
    span: tuple[float, float] | None = None,
) -> OverrunAttribution:
    """Split the overruns of :func:`overrun_windows` into those that coincide with a witness gap
    (within ``margin`` [s]) and the others; ``span`` ``(start, end)`` [s] limits the gaps
    counted in ``witness_gaps`` to the run's time."""
    win = np.asarray(windows, dtype=float).reshape(-1, 3)
    g = np.asarray(gaps, dtype=float).reshape(-1, 2)
    machine = coincident(win, g, margin=margin)
    ks = win[:, 0].astype(int)
    new_incident = np.ones(len(ks), dtype=bool)
    if len(ks) > 1:
        new_incident[1:] = np.diff(ks) > 1
    incident_id = np.cumsum(new_incident) - 1
    machine_incidents = len(set(incident_id[machine].tolist()))
    chance = math.nan
    if span is not None:
        if len(g):
            inside = (g[:, 1] > span[0]) & (g[:, 0] < span[1])
            g = g[inside]
        length = span[1] - span[0]
        if length > 0:
            rate = len(g) / length
            mean_gap = float(np.mean(g[:, 1] - g[:, 0])) if len(g) else 0.0
            reach = win[:, 2] - win[:, 1] + 2 * margin + mean_gap
            chance = float(np.sum(1.0 - np.exp(-rate * reach)))
    return OverrunAttribution(
        overruns=len(win),
        machine=int(machine.sum()),
        other=int(len(win) - machine.sum()),
        incidents=int(new_incident.sum()) if len(ks) else 0,
        machine_incidents=machine_incidents,
        witness_gaps=len(g),
        witness_stalled_s=float(np.sum(g[:, 1] - g[:, 0])) if len(g) else 0.0,
        machine_by_chance=chance,
    )


def poisson_interval(count: int, confidence: float = 0.95) -> tuple[float, float]:
    """The exact (Garwood) two-sided interval of a Poisson mean from one ``count``: an
    overrun count of 3 in 60,000 periods is a rate between 0.62/60,000 and 8.8/60,000."""
    from scipy.special import gammaincinv

    a = 1.0 - confidence
    lo = 0.0 if count <= 0 else float(gammaincinv(count, a / 2))
    hi = float(gammaincinv(count + 1, 1.0 - a / 2))
    return lo, hi


def rate_ratio_interval(a: int, exposure_a: float, b: int, exposure_b: float,
                        confidence: float = 0.95) -> tuple[float, float, float]:
    """The ratio of two Poisson rates ``(a / exposure_a) / (b / exposure_b)`` and its exact
    conditional interval: given a + b events, a is binomial with p = r e_a / (r e_a + e_b), and
    the Clopper-Pearson interval of p maps to one of r. Returns ``(ratio, low, high)``
    (``inf`` where b is 0; ``nan`` for 0 / 0 with ``(0, inf)`` as the interval)."""
    from scipy.special import betaincinv

    n = a + b
    alpha = 1.0 - confidence
    scale = exposure_b / exposure_a
    ratio = (a / exposure_a) / (b / exposure_b) if b else (math.inf if a else math.nan)
    if n == 0:
        return ratio, 0.0, math.inf
    p_lo = 0.0 if a == 0 else float(betaincinv(a, n - a + 1, alpha / 2))
    p_hi = 1.0 if a == n else float(betaincinv(a + 1, n - a, 1.0 - alpha / 2))

    def to_ratio(p: float) -> float:
        return math.inf if p >= 1.0 else p / (1.0 - p) * scale

    return ratio, to_ratio(p_lo), to_ratio(p_hi)


# ------------------------------------------------------------------------------ the machine
def cpu_steal_ticks(path: str = "/proc/stat") -> dict[int, int]:
    """Steal time per CPU [clock ticks, ``os.sysconf('SC_CLK_TCK')`` a second]: the time the
    hypervisor ran something else while this CPU had work. Empty where unavailable."""
    out: dict[int, int] = {}
    try:
        with open(path) as f:
            for line in f:
                parts = line.split()
                if parts and parts[0].startswith("cpu") and parts[0] != "cpu" and len(parts) > 8:
                    out[int(parts[0][3:])] = int(parts[8])
    except (OSError, ValueError):
        return {}
    return out


def thread_usage() -> dict[str, int]:
    """This thread's voluntary and involuntary context switches and minor and major page
    faults so far (``getrusage(RUSAGE_THREAD)``; the process's where that is unavailable)."""
    import resource

    who = getattr(resource, "RUSAGE_THREAD", resource.RUSAGE_SELF)
    r = resource.getrusage(who)
    return {"voluntary_switches": r.ru_nvcsw, "involuntary_switches": r.ru_nivcsw,
            "minor_faults": r.ru_minflt, "major_faults": r.ru_majflt}


if __name__ == "__main__":  # the witness process
    _witness_main(json.loads(sys.argv[1]))
