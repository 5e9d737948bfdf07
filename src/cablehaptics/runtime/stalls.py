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
- :class:`SchedTrace`, :func:`explain_overruns`, :func:`switch_in_sources`: the scheduler's own
  record of a run (a private ftrace instance, root only) and, from it, the cause of each
  incident (the whole VM stopped, the loop's CPU stopped, a task that kept the CPU after the
  loop woke, a preemption, or the loop's own work) and what the loop's CPU ran before each
  period.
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
    "OverrunCause",
    "SchedTrace",
    "StallWitness",
    "attribute_overruns",
    "busy_fraction",
    "coincident",
    "companion_threads",
    "cpu_busy_ticks",
    "cpu_steal_ticks",
    "explain_overruns",
    "ipi_census",
    "overrun_windows",
    "parse_sched_trace",
    "poisson_interval",
    "rate_ratio_interval",
    "switch_in_sources",
    "thread_usage",
    "trace_buffer_kb",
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


def cpu_busy_ticks(path: str = "/proc/stat") -> dict[int, tuple[int, int]]:
    """Per CPU ``(busy, total)`` [clock ticks] since boot from ``/proc/stat``: busy is every
    field but idle and iowait (user, nice, system, irq, softirq, steal), total every field
    (guest time is already inside user). Two readings give a CPU's busy fraction between
    them (:func:`busy_fraction`). Empty where unavailable."""
    out: dict[int, tuple[int, int]] = {}
    try:
        with open(path) as f:
            for line in f:
                parts = line.split()
                if parts and parts[0].startswith("cpu") and parts[0] != "cpu" and len(parts) > 8:
                    v = [int(x) for x in parts[1:9]]
                    out[int(parts[0][3:])] = (sum(v) - v[3] - v[4], sum(v))
    except (OSError, ValueError):
        return {}
    return out


def busy_fraction(before: dict[int, tuple[int, int]],
                  after: dict[int, tuple[int, int]]) -> dict[int, float]:
    """Each CPU's busy fraction between two :func:`cpu_busy_ticks` readings (NaN where no
    tick passed)."""
    out: dict[int, float] = {}
    for c, (b1, t1) in after.items():
        b0, t0 = before.get(c, (0, 0))
        out[c] = (b1 - b0) / (t1 - t0) if t1 > t0 else math.nan
    return out


def thread_usage() -> dict[str, int]:
    """This thread's voluntary and involuntary context switches and minor and major page
    faults so far (``getrusage(RUSAGE_THREAD)``; the process's where that is unavailable)."""
    import resource

    who = getattr(resource, "RUSAGE_THREAD", resource.RUSAGE_SELF)
    r = resource.getrusage(who)
    return {"voluntary_switches": r.ru_nvcsw, "involuntary_switches": r.ru_nivcsw,
            "minor_faults": r.ru_minflt, "major_faults": r.ru_majflt}


# ------------------------------------------------------------------- the kernel's own account
#: Where tracefs may be mounted (the first that exists is used).
TRACEFS = ("/sys/kernel/tracing", "/sys/kernel/debug/tracing")
#: The events a :class:`SchedTrace` records: every context switch and wake-up, and the
#: interrupts, so that a CPU that ran nothing at all (its virtual CPU not run by the host, or
#: interrupts off) shows as a silence on that CPU.
SCHED_EVENTS = ("sched/sched_switch", "sched/sched_waking", "irq_vectors/local_timer_entry",
                "irq/irq_handler_entry", "irq/softirq_entry")
#: Recorded too where the kernel has them (6.6 and later): every inter-processor interrupt
#: sent, with its sender, its target CPUs and the kernel function that sent it.
OPTIONAL_EVENTS = ("ipi/ipi_send_cpu", "ipi/ipi_send_cpumask")

_LINE = None


def parse_sched_trace(text: str) -> list[tuple[float, int, str, int, str, str]]:
    """The events of a tracefs ``trace`` file (the kernel's text format, ``trace_clock`` mono):
    ``(time [s], cpu, comm, pid, event, fields)`` in time order; other lines are skipped."""
    import re

    global _LINE
    if _LINE is None:
        _LINE = re.compile(r"^\s*(.{1,16}?)-(\d+)\s+\[(\d+)\]\s+\S+\s+([\d.]+): (\w+): (.*)$")
    out = []
    match = _LINE.match
    for line in text.splitlines():
        if not line or line[0] == "#":
            continue
        m = match(line)
        if m is not None:
            comm, pid, cpu, ts, name, rest = m.groups()
            out.append((float(ts), int(cpu), comm.strip(), int(pid), name, rest))
    out.sort(key=lambda e: e[0])
    return out


class SchedTrace:
    """The scheduler's own record of a run: a private ftrace instance
    (``instances/cablehaptics-<pid>`` of tracefs) recording :data:`SCHED_EVENTS` on every CPU
    with the ``mono`` clock (the clock of ``time.perf_counter``).

    It needs root and a mounted tracefs; where either is missing ``error`` says why and
    :meth:`stop` returns no events (it never raises). Tracing costs about a microsecond per
    event, so a traced run is a diagnosis, not the measurement of record.

    Args:
        buffer_kb: Ring buffer per CPU [KiB] (about 60 bytes per event).
        root: The tracefs directory (``None``: the first of :data:`TRACEFS` that exists).
    """

    def __init__(self, buffer_kb: int = 40_000, root: str | None = None) -> None:
        self.error = ""
        self.dir = ""
        self.lost = 0
        base = root or next((r for r in TRACEFS if os.path.isdir(os.path.join(r, "instances"))),
                            None)
        if base is None:
            self.error = "no tracefs (mount -t tracefs nodev /sys/kernel/tracing, as root)"
            return
        path = os.path.join(base, "instances", f"cablehaptics-{os.getpid()}")
        try:
            if not os.path.isdir(path):
                os.mkdir(path)
            self.dir = path
            self._write("tracing_on", "0")
            self._write("trace_clock", "mono")
            self._write("buffer_size_kb", str(int(buffer_kb)))
            for event in SCHED_EVENTS:
                self._write(f"events/{event}/enable", "1")
            for event in OPTIONAL_EVENTS:
                try:
                    self._write(f"events/{event}/enable", "1")
                except OSError:
                    pass  # an older kernel: no IPI census (ipi_census gives {})
        except OSError as exc:
            self.error = f"tracefs {path}: {exc.strerror or exc}"
            self.close()

    def _write(self, name: str, value: str) -> None:
        with open(os.path.join(self.dir, name), "w") as f:
            f.write(value)

    def start(self) -> None:
        """Clear the buffer and start recording."""
        if self.error:
            return
        try:
            self._write("trace", "")
            self._write("tracing_on", "1")
        except OSError as exc:
            self.error = f"tracefs: {exc.strerror or exc}"

    def stop(self) -> list[tuple[float, int, str, int, str, str]]:
        """Stop recording; the events since :meth:`start` (:func:`parse_sched_trace`), and
        ``lost`` the events the ring buffer dropped."""
        if self.error or not self.dir:
            return []
        try:
            self._write("tracing_on", "0")
            with open(os.path.join(self.dir, "trace")) as f:
                text = f.read()
            self.lost = 0
            for cpu in os.listdir(os.path.join(self.dir, "per_cpu")):
                with open(os.path.join(self.dir, "per_cpu", cpu, "stats")) as f:
                    for line in f:
                        if line.startswith(("overrun:", "dropped events:")):
                            self.lost += int(line.split(":")[1])
        except (OSError, ValueError) as exc:
            self.error = f"tracefs: {exc}"
            return []
        return parse_sched_trace(text)

    def close(self) -> None:
        """Remove the instance (its events and buffer go with it)."""
        if not self.dir:
            return
        try:
            self._write("tracing_on", "0")
        except OSError:
            pass
        try:
            os.rmdir(self.dir)
        except OSError:
            pass
        self.dir = ""

    def __enter__(self) -> SchedTrace:
        return self

    def __exit__(self, *exc: Any) -> None:
        self.close()


def trace_buffer_kb(duration: float) -> int:
    """A ring buffer per CPU [KiB] that holds a real-time run of ``duration`` [s] with a
    witness: about 40,000 events a second on the witness's CPU (its 10 kHz wake-ups, each a
    wake-up, two switches and a timer interrupt) at about 60 bytes each, with a margin."""
    return int(10_000 + 3_000 * max(0.0, float(duration)))


def _field(rest: str, key: str) -> str:
    """The value of ``key=`` in a trace event's fields ('' if absent)."""
    i = rest.find(key + "=")
    if i < 0:
        return ""
    j = rest.find(" ", i)
    return rest[i + len(key) + 1: j if j >= 0 else len(rest)]


def _switch_prev(rest: str) -> tuple[str, str, str]:
    """``(prev_comm, prev_pid, prev_state)`` of a sched_switch event."""
    head = rest.split(" ==> ", 1)[0]
    comm = head.split(" prev_pid=", 1)[0][len("prev_comm="):]
    return comm, _field(head, "prev_pid"), _field(head, "prev_state")


@dataclass(frozen=True)
class OverrunCause:
    """Why one incident (a run of consecutive overruns) happened, from the kernel's record.

    Attributes:
        period: The incident's first overrun period.
        periods: How many consecutive periods overran.
        kind: ``"vm_stall"``: no CPU of the machine recorded any event for ``silence`` [s]
            or more, at least half of the loop's own delay (the witness's timer fires every
            100 us, so the host ran none of the virtual CPUs); ``"preempted"``: the loop was
            switched out, runnable, during its work, for ``holder``; ``"wake_latency"``: the
            loop was woken on time but ``holder`` kept its CPU for ``wake_to_run`` [s] (a
            task in a long kernel section, on a kernel without preemption); ``"cpu_stall"``:
            the loop's CPU recorded nothing for ``cpu_silence`` or more (that virtual CPU not
            run by the host, or interrupts off) while another CPU ran; ``"own"``: none of
            these: the loop held its CPU through the whole delay (its own work, or its
            virtual CPU stopped for less than ``cpu_silence`` while it ran in user mode,
            which leaves no trace); ``"untraced"``: the incident lies outside what the trace
            holds (a ring buffer that overflowed keeps only its newest events).
        cpu: The CPU the loop ran the period on.
        silence: Longest stretch with no event on every CPU in the incident [s].
        wake_to_run: From the loop's wake-up to its switch-in [s] (0 if it never slept).
        holder: The task (``comm:pid``) that held the loop's CPU, or ``""``.
    """

    period: int
    periods: int
    kind: str
    cpu: int
    silence: float
    wake_to_run: float
    holder: str


def _longest_gap(times: np.ndarray, a: float, b: float) -> float:
    """The longest interval in [a, b] without an element of the sorted ``times`` [s]."""
    lo, hi = np.searchsorted(times, [a, b])
    pts = np.concatenate([[a], times[lo:hi], [b]])
    return float(np.max(np.diff(pts))) if len(pts) > 1 else b - a


def explain_overruns(
    windows: np.ndarray,
    lateness: Sequence[float] | np.ndarray,
    events: Sequence[tuple[float, int, str, int, str, str]],
    loop_tid: int,
    *,
    spin: float = 200e-6,
    silence: float = 300e-6,
    latency: float = 100e-6,
    cpu_silence: float = 600e-6,
) -> list[OverrunCause]:
    """One :class:`OverrunCause` per incident of :func:`overrun_windows` (``windows``, in the
    clock of ``events``, with the run's ``lateness`` column [s]), from a :class:`SchedTrace` of
    the run; ``loop_tid`` is the loop thread's id (the main thread's is the process id).

    The loop's timer is due ``spin`` [s] (the least spin window) before each deadline, so its
    delay lies in ``[deadline - spin, end of work]``; ``silence`` [s] is the shortest stretch
    with no event on any CPU that counts as a stall of the machine, ``latency`` [s] the
    shortest wake-to-run delay that counts, ``cpu_silence`` [s] the shortest stretch with no
    event on the loop's own CPU that counts as a stall of that CPU (it must exceed what the
    loop spends in user mode, where it leaves no event: the spin window and one period's
    work). Checked in this order: a switch-out (``preempted``), a silence of every CPU at least
    half as long as the loop's own delay (``vm_stall``), a wake-up latency
    (``wake_latency``), a late timer after a silence of the loop's CPU alone (``cpu_stall``),
    else ``own``."""
    win = np.asarray(windows, dtype=float).reshape(-1, 3)
    lat = np.asarray(lateness, dtype=float)
    tid = str(int(loop_tid))
    all_t = np.array([e[0] for e in events], dtype=float)
    cpu_t: dict[int, list[float]] = {}
    ins: list[tuple[float, int, str]] = []      # the loop switched in: (t, cpu, holder)
    outs: list[tuple[float, str, str]] = []     # switched out runnable: (t, next task)
    wakes: list[float] = []
    wake_cpus: list[int] = []
    for t, cpu, _comm, _pid, name, rest in events:
        cpu_t.setdefault(cpu, []).append(t)
        if name == "sched_switch":
            if _field(rest, "next_pid") == tid:
                comm, pid, _state = _switch_prev(rest)
                ins.append((t, cpu, f"{comm}:{pid}"))
            else:
                comm, pid, state = _switch_prev(rest)
                if pid == tid and state.startswith("R"):
                    nxt = rest.split(" ==> ", 1)[1] if " ==> " in rest else ""
                    outs.append((t, f"{_field(nxt, 'next_comm')}:{_field(nxt, 'next_pid')}"))
        elif name == "sched_waking" and _field(rest, "pid") == tid:
            wakes.append(t)
            wake_cpus.append(cpu)
    per_cpu = {c: np.asarray(v) for c, v in cpu_t.items()}
    # a ring buffer that overflowed lost its oldest events: the trace covers every CPU only
    # from the latest of their first events (before it, a CPU's silence means nothing)
    covered = max((float(v[0]) for v in per_cpu.values() if len(v)), default=math.inf)
    in_t = np.array([i[0] for i in ins])
    out_t = np.array([o[0] for o in outs])
    wake_t = np.array(wakes)
    causes: list[OverrunCause] = []
    ks = win[:, 0].astype(int)
    i = 0
    while i < len(ks):
        j = i
        while j + 1 < len(ks) and ks[j + 1] == ks[j] + 1:
            j += 1
        k = int(ks[i])
        deadline = win[i, 1]
        wake = deadline + (lat[k] if k < len(lat) else 0.0)
        end = win[j, 2]
        a = deadline - spin
        si = int(np.searchsorted(in_t, wake, side="right")) - 1
        s_time, cpu, holder = ins[si] if si >= 0 else (math.nan, -1, "")
        wi = int(np.searchsorted(wake_t, wake, side="right")) - 1
        woken, wake_cpu = (wake_t[wi], wake_cpus[wi]) if wi >= 0 else (math.nan, cpu)
        # it slept, was woken, then switched in (a catch-up period does not sleep at all)
        slept = si >= 0 and woken == woken and s_time >= woken
        w2r = s_time - woken if slept else 0.0
        if cpu < 0:
            cpu = wake_cpu
        gap = _longest_gap(all_t, a, end)
        gap_cpu = _longest_gap(per_cpu[cpu], a, end) if cpu in per_cpu else 0.0
        # the timer, due before the deadline, fired late on a CPU that recorded nothing
        late_timer = (_longest_gap(per_cpu[wake_cpu], a, woken)
                      if woken == woken and woken > deadline and wake_cpu in per_cpu else 0.0)
        lo, hi = np.searchsorted(out_t, [a, end])
        if a - spin < covered or (len(all_t) and end > all_t[-1]):
            kind, who = "untraced", ""
        elif hi > lo:
            kind, who = "preempted", outs[int(lo)][1]
        elif gap >= silence and gap >= 0.5 * max(w2r, gap_cpu):
            kind, who = "vm_stall", ""
        elif w2r >= latency:
            kind, who = "wake_latency", holder
        elif late_timer >= cpu_silence:
            kind, who = "cpu_stall", holder
        else:
            kind, who = "own", ""
        causes.append(OverrunCause(k, j - i + 1, kind, int(cpu), gap, float(w2r), who))
        i = j + 1
    return causes


def switch_in_sources(
    wake_times: Sequence[float] | np.ndarray,
    lateness: Sequence[float] | np.ndarray,
    compute: Sequence[float] | np.ndarray,
    dt: float,
    events: Sequence[tuple[float, int, str, int, str, str]],
    loop_tid: int,
    companions: Sequence[int] = (),
    *,
    late: float = 50e-6,
) -> dict[str, dict[str, int]]:
    """What the loop's CPU ran before each period: for every period (its wake-up time
    ``wake_times`` [s, the events' clock]), the task the loop was switched in from, as one of
    ``"idle"`` (the CPU had nothing else), ``"companion"`` (a process of ``companions``, pids:
    the viewer, the browser, the witness, or one of their threads), ``"other"`` (any other
    process of the machine) or ``"stayed"`` (the loop never left its CPU); per source the
    periods, those later than ``late`` [s] and the incidents that began in them (an overrun,
    ``lateness + compute > dt``, after a period that did not overrun: the periods that catch
    up after a stall do not sleep, so they would all count as ``"stayed"``)."""
    tid = str(int(loop_tid))
    own = {str(int(p)) for p in companions}
    ins_t: list[float] = []
    src: list[str] = []
    for t, _cpu, _comm, _pid, name, rest in events:
        if name == "sched_switch" and _field(rest, "next_pid") == tid:
            _c, ppid, _state = _switch_prev(rest)
            ins_t.append(t)
            src.append("idle" if ppid == "0" else ppid)
    lat = np.asarray(lateness, dtype=float)
    over = lat + np.asarray(compute, dtype=float) > dt
    w = np.asarray(wake_times, dtype=float)
    it = np.asarray(ins_t)
    idx = np.searchsorted(it, w, side="right") - 1
    prev_idx = np.concatenate([[-1], idx[:-1]])
    out: dict[str, dict[str, int]] = {}
    for k in range(1, len(w)):
        i = int(idx[k])
        if i < 0 or i == int(prev_idx[k]):
            key = "stayed"
        else:
            s = src[i]
            key = "idle" if s == "idle" else ("companion" if s in own else "other")
        row = out.setdefault(key, {"periods": 0, "late": 0, "incidents": 0})
        row["periods"] += 1
        row["late"] += int(lat[k] > late)
        row["incidents"] += int(over[k] and not over[k - 1])
    return out


def _ipi_kind(rest: str) -> str:
    """The kind of an IPI event: ``reschedule`` (no callback: a wake-up or preemption of the
    target), ``tlb`` (sent through ``on_each_cpu_cond_mask``, the path of x86's TLB
    shootdowns, ``flush_tlb_multi``), else ``call`` (another function-call IPI)."""
    if _field(rest, "callback") in ("0x0", "(nil)", "0"):
        return "reschedule"
    return "tlb" if _field(rest, "callsite").startswith("on_each_cpu_cond_mask") else "call"


def ipi_census(events: Sequence[tuple[float, int, str, int, str, str]], pid: int,
               span: tuple[float, float] | None = None) -> dict[str, dict[str, int]]:
    """Who sent the inter-processor interrupts of a :class:`SchedTrace` (``span``: only those
    in ``[t0, t1]`` [s]), by kind (:func:`_ipi_kind`): ``own`` (sent by the process ``pid``),
    ``others`` (by any other task), and ``at_loop`` / ``at_loop_own``, those that reached a
    CPU while the thread ``pid`` (the loop, the process's main thread) was running there (the
    last switch on that CPU before the IPI was to it): the interrupts that delayed the loop
    directly. ``{}`` when the trace has no IPI events."""
    tid = str(int(pid))
    switches: dict[int, tuple[list[float], list[bool]]] = {}
    ipis = []
    for t, cpu, _comm, sender, name, rest in events:
        if name == "sched_switch":
            ts, on = switches.setdefault(cpu, ([], []))
            ts.append(t)
            on.append(_field(rest, "next_pid") == tid)
        elif name in ("ipi_send_cpu", "ipi_send_cpumask") and (
                span is None or span[0] <= t <= span[1]):
            ipis.append((t, sender, name, rest))
    if not ipis:
        return {}
    import bisect

    from .irqs import parse_cpu_list

    out: dict[str, dict[str, int]] = {"own": {}, "others": {}, "at_loop": {},
                                      "at_loop_own": {}}
    for t, sender, name, rest in ipis:
        kind = _ipi_kind(rest)
        own = sender == int(pid)
        side = out["own" if own else "others"]
        side[kind] = side.get(kind, 0) + 1
        try:
            targets = ({int(_field(rest, "cpu"))} if name == "ipi_send_cpu"
                       else parse_cpu_list(_field(rest, "cpumask")))
        except ValueError:
            continue
        for cpu in targets:
            ts, on = switches.get(cpu, ([], []))
            i = bisect.bisect_right(ts, t) - 1
            if i >= 0 and on[i]:
                out["at_loop"][kind] = out["at_loop"].get(kind, 0) + 1
                if own:
                    out["at_loop_own"][kind] = out["at_loop_own"].get(kind, 0) + 1
    return out


def companion_threads(pids: Sequence[int]) -> list[int]:
    """Every thread of the processes ``pids`` and of their descendants (``/proc``), for
    :func:`switch_in_sources` (a browser is a tree of processes, each with many threads)."""
    children: dict[int, list[int]] = {}
    for entry in os.listdir("/proc") if os.path.isdir("/proc") else []:
        if entry.isdigit():
            try:
                with open(f"/proc/{entry}/stat") as f:
                    ppid = int(f.read().rsplit(")", 1)[1].split()[1])
            except (OSError, ValueError, IndexError):
                continue
            children.setdefault(ppid, []).append(int(entry))
    todo = [int(p) for p in pids if p]
    seen: set[int] = set()
    while todo:
        p = todo.pop()
        if p in seen:
            continue
        seen.add(p)
        todo.extend(children.get(p, []))
    threads: list[int] = []
    for p in seen:
        try:
            threads.extend(int(t) for t in os.listdir(f"/proc/{p}/task"))
        except OSError:
            threads.append(p)
    return sorted(threads)


if __name__ == "__main__":  # the witness process
    _witness_main(json.loads(sys.argv[1]))
