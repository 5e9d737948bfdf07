"""Pacing a loop to the wall clock: absolute deadlines, sleep then spin, and the process's
real-time options (SCHED_FIFO, mlockall, a CPU of its own).

A :class:`Pacer` waits for each absolute deadline t0 + k dt (no drift): it sleeps until
``spin_time`` before the deadline, then spins on the clock. :func:`enter_realtime` asks for
``SCHED_FIFO``, ``mlockall`` (with the stack and heap pre-faulted), a zero CPU wake-up latency
(``/dev/cpu_dma_latency``) and, when asked (``cpu``), pins the loop to one CPU
(:func:`loop_cpu`), where the process is permitted, and reports what it got; it never raises
for a permission it lacks. The loop's companions (the viewer, the browser, a stall witness) go
on the CPUs but the last (:func:`companion_cpus`), leaving that one to the loop
(:func:`cablehaptics._lifecycle.child_setup`).
"""

from __future__ import annotations

import ctypes
import ctypes.util
import math
import os
import struct
import time
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

from ..errors import ConfigurationError

__all__ = [
    "Pacer",
    "RealtimeOptions",
    "RealtimeSession",
    "companion_cpus",
    "default_max_spin_time",
    "default_spin_time",
    "enter_realtime",
    "loop_cpu",
]

#: ``cpu="auto"``: pin to :func:`loop_cpu` when there are two CPUs or more.
AUTO = "auto"
#: ``cpu="quiet"``: pin to the CPU with the fewest device interrupts that cannot be moved off
#: it (:func:`cablehaptics.runtime.irqs.quiet_cpu_ranking`).
QUIET = "quiet"


@dataclass(frozen=True)
class RealtimeOptions:
    """How a real-time loop paces itself.

    Attributes:
        spin_time: How long before each deadline to stop sleeping and spin [s]; ``None``:
            :func:`default_spin_time` of the period.
        priority: SCHED_FIFO priority to try (1-99), or ``None`` not to try.
        cpu: The CPU to pin the loop's thread to: ``None`` (the default) not pinned;
            ``"auto"`` the last CPU this process may use when it may use two or more (else
            none) that no other real-time loop of the machine holds (else the next, never CPU 0
            and never one that is held: then not pinned); an index (pinned even if shared).
            Pinning pays only on a CPU that other work is kept off (``isolcpus``): on a shared
            machine with a non-preemptible kernel a pinned loop cannot escape a busy CPU,
            while an unpinned SCHED_FIFO loop wakes on whichever CPU can run it (measured in
            ``docs/runtime.md``). ``"quiet"``: the CPU this process may use that takes the
            fewest device interrupts the kernel will not move (a managed block-device queue's,
            :func:`cablehaptics.runtime.irqs.quiet_cpu_ranking`), claimed like ``"auto"``.
        idle_latency_us: Hold the machine's CPU wake-up latency limit
            (``/dev/cpu_dma_latency``, the PM QoS request cyclictest makes) at this value
            during the run [us]: 0 keeps idle CPUs polling instead of halting, so a sleeping
            loop's CPU wakes on time (a halted virtual CPU waits for the hypervisor to run it
            again). ``None``: leave it. Released when the run ends or the process dies.
        max_spin_time: The largest spin window the pacer may widen to when sleeps wake late
            [s] (:class:`Pacer`); ``None``: :func:`default_max_spin_time` with the default spin
            window, and the spin window itself (not adaptive) when ``spin_time`` is given.
        steer_irqs: Move every movable device interrupt off the loop's CPU for the run (the
            pinned CPU, or the one the companions leave when not pinned) and put them back
            after (:func:`cablehaptics.runtime.irqs.steer_irqs`; root only, else reported as
            not done). Off by default: a killed run cannot restore them (they stay on the
            other CPUs, which is harmless), and on this VM the interrupt that dominates, the
            disk's, is managed by the kernel and cannot be moved (``docs/runtime.md``).
    """

    spin_time: float | None = None
    priority: int | None = 50
    cpu: int | str | None = None
    idle_latency_us: int | None = 0
    max_spin_time: float | None = None
    steer_irqs: bool = False

    def max_spin_for(self, dt: float) -> float:
        """The largest adaptive spin window [s] for the period dt [s]."""
        if self.max_spin_time is None:
            if self.spin_time is not None:  # a spin window given alone is kept fixed
                return self.spin_for(dt)
            return max(default_max_spin_time(dt), self.spin_for(dt))
        return float(self.max_spin_time)

    def pacer(self, dt: float, clock: Callable[[], float] | None = None,
              sleep: Callable[[float], None] | None = None) -> Pacer:
        """The :class:`Pacer` of a loop of period dt [s] with these options."""
        return Pacer(self.spin_for(dt), clock, sleep, max_spin=self.max_spin_for(dt),
                     fifo_only=True)

    def spin_for(self, dt: float) -> float:
        """The spin window [s] for the period dt [s]."""
        return default_spin_time(dt) if self.spin_time is None else float(self.spin_time)

    def check(self, dt: float) -> None:
        """Raise :class:`ConfigurationError` if an option is invalid for the period dt [s]."""
        spin = self.spin_for(dt)
        if isinstance(spin, bool) or not (isinstance(spin, int | float) and 0 <= spin < dt):
            raise ConfigurationError("spin_time", spin, f"a time in [0, {dt:g}) [s]")
        p = self.priority
        if p is not None and (isinstance(p, bool) or not (isinstance(p, int) and 1 <= p <= 99)):
            raise ConfigurationError("priority", p, "an integer in 1..99, or None")
        c = self.cpu
        if not (c is None or c in (AUTO, QUIET) or (isinstance(c, int)
                                                     and not isinstance(c, bool) and c >= 0)):
            raise ConfigurationError("cpu", c, "'auto', 'quiet', a CPU index >= 0, or None")
        if not isinstance(self.steer_irqs, bool):
            raise ConfigurationError("steer_irqs", self.steer_irqs, "True or False")
        ms = self.max_spin_for(dt)
        if isinstance(self.max_spin_time, bool) or not 0 <= ms < dt:
            raise ConfigurationError("max_spin_time", self.max_spin_time,
                                     f"a time in [0, {dt:g}) [s], or None")
        q = self.idle_latency_us
        if q is not None and (isinstance(q, bool) or not isinstance(q, int) or q < 0):
            raise ConfigurationError("idle_latency_us", q, "an integer >= 0 [us], or None")


def _allowed_cpus() -> set[int]:
    try:
        return set(os.sched_getaffinity(0))
    except (AttributeError, OSError):  # not Linux
        return set(range(os.cpu_count() or 1))


def loop_cpu(cpu: int | str | None = AUTO) -> int | None:
    """The CPU a loop asked to run on ``cpu`` is pinned to: ``"auto"`` the highest-numbered
    CPU this process may use when it may use two or more (CPU 0 takes most of the machine's
    housekeeping interrupts), else ``None``; ``"quiet"`` the CPU this process may use with
    the fewest unmovable device interrupts (two or more CPUs, else ``None``); an index is
    itself; ``None`` is none."""
    if cpu is None:
        return None
    if cpu in (AUTO, QUIET):
        allowed = _allowed_cpus()
        if len(allowed) < 2:
            return None
        if cpu == QUIET:
            from .irqs import quiet_cpu_ranking

            return quiet_cpu_ranking(allowed)[0]
        return max(allowed)
    return int(cpu)


def companion_cpus(cpu: int | str | None = AUTO) -> set[int] | None:
    """The CPUs for the loop's companions (viewer, browser, witness): every CPU this process
    may use but :func:`loop_cpu`'s, or ``None`` (leave them alone) when the loop is not pinned
    or no other CPU is left."""
    own = loop_cpu(cpu)
    if own is None:
        return None
    rest = _allowed_cpus() - {own}
    return rest or None


def default_spin_time(dt: float) -> float:
    """The default spin window for the period dt [s]: 200 us, but at most a fifth of the
    period, so that a SCHED_FIFO loop sleeps most of each period (a loop that spins through
    most of it, 4 kHz with 200 us, runs into the kernel's real-time throttling, 95 % of each
    second by default, and stalls for tens of ms)."""
    return min(200e-6, 0.2 * dt)


def default_max_spin_time(dt: float) -> float:
    """The default largest adaptive spin window for the period dt [s]: half the period, at
    most 500 us (a SCHED_FIFO loop then still sleeps at least half of each period, far from
    the kernel's real-time throttling at 95 %)."""
    return min(500e-6, 0.5 * dt)


class Pacer:
    """Waits for absolute deadlines: sleep until ``spin_time`` before, then spin.

    With ``max_spin`` above ``spin_time`` the spin window adapts: the pacer measures how late
    each sleep wakes (its overshoot) and spins for the larger of ``spin_time`` and a decaying
    maximum of the recent overshoots plus ``margin``, at most ``max_spin``: when the machine
    starts waking the loop late (another task in a long kernel section on its CPU, a halted
    virtual CPU), the loop stops sleeping so close to its deadline, and the window shrinks
    back (by half every ``half_life`` waits) when the wake-ups are on time again.

    Args:
        spin_time: Spin window before each deadline [s] (the least, when adaptive).
        clock: Wall clock [s] (default ``time.perf_counter``).
        sleep: Sleep function [s] (default ``time.sleep``).
        max_spin: Largest adaptive spin window [s] (``None``: ``spin_time``, not adaptive).
        margin: Added to the recent overshoot [s].
        half_life: Waits over which a past overshoot's weight halves.
        fifo_only: Adapt only if the waiting thread is SCHED_FIFO (checked at the first wait):
            a normal thread that spins longer is only preempted more.
    """

    __slots__ = ("_decay", "_fifo_only", "clock", "guard", "margin", "max_spin", "sleep",
                 "spin_time")

    def __init__(
        self,
        spin_time: float,
        clock: Callable[[], float] | None = None,
        sleep: Callable[[float], None] | None = None,
        *,
        max_spin: float | None = None,
        margin: float = 20e-6,
        half_life: int = 1000,
        fifo_only: bool = False,
    ) -> None:
        self.spin_time = float(spin_time)
        self.clock = clock or time.perf_counter
        self.sleep = sleep or time.sleep
        self.max_spin = self.spin_time if max_spin is None else max(float(max_spin),
                                                                    self.spin_time)
        self.margin = float(margin)
        self._decay = 0.5 ** (1.0 / max(1, int(half_life)))
        self._fifo_only = bool(fifo_only) and self.max_spin > self.spin_time
        #: The current adaptive spin window [s] (``spin_time`` when not adaptive).
        self.guard = self.spin_time

    def wait(self, deadline: float) -> float:
        """Return at or after ``deadline`` [s, clock time]: the clock's time then."""
        if self._fifo_only:
            self._fifo_only = False
            try:
                if os.sched_getscheduler(0) != os.SCHED_FIFO:
                    self.max_spin = self.spin_time
            except (AttributeError, OSError):
                self.max_spin = self.spin_time
        clock = self.clock
        spin = self.guard
        remaining = deadline - clock()
        if remaining > spin:
            self.sleep(remaining - spin)
            if self.max_spin > self.spin_time:
                woke = clock()
                g = self.guard * self._decay
                need = woke - (deadline - spin) + self.margin
                if need > g:
                    g = need
                self.guard = self.spin_time if g < self.spin_time else (
                    self.max_spin if g > self.max_spin else g)
        now = clock()
        while now < deadline:
            now = clock()
        return now


_PR_SET_TIMERSLACK, _PR_GET_TIMERSLACK = 29, 30


class RealtimeSession:
    """What :func:`enter_realtime` obtained, and how to undo it: call it (``restore()``) after
    the loop. :meth:`report` gives what was obtained and what happened to the thread between
    entering and restoring: its context switches and page faults, and the steal time of its
    CPU (the hypervisor running something else)."""

    def __init__(self) -> None:
        self.fifo = False
        self.mlock = False
        self.cpu = -1
        self.idle_latency_us = -1
        self.prefaulted = 0
        self.entered = math.nan
        self.notes: list[str] = []
        self._undo: list[Callable[[], None]] = []
        self._before: dict[str, int] = {}
        self._steal0: dict[int, int] = {}
        self._after: dict[str, int] | None = None
        self._steal1: dict[int, int] = {}
        self._irq0: dict[str, tuple[int, ...]] = {}
        self._irq1: dict[str, tuple[int, ...]] = {}
        #: The record of the interrupts steered off the loop's CPU
        #: (:class:`cablehaptics.runtime.irqs.IrqSteering`), or ``None`` if not asked.
        self.irq_steering: Any = None

    def start_counting(self) -> None:
        from .irqs import read_interrupts
        from .stalls import cpu_steal_ticks, thread_usage

        self._irq0 = read_interrupts()
        self._steal0 = cpu_steal_ticks()
        self._before = thread_usage()
        self.entered = time.perf_counter()

    def __call__(self) -> None:
        if self._after is None and self._before:
            from .irqs import read_interrupts
            from .stalls import cpu_steal_ticks, thread_usage

            self._after = thread_usage()
            self._steal1 = cpu_steal_ticks()
            self._irq1 = read_interrupts()
        while self._undo:
            try:
                self._undo.pop()()
            except OSError:
                pass

    def report(self) -> dict[str, Any]:
        """What was obtained (``cpu``, -1 if not pinned; ``idle_latency_us``, -1 if not held;
        ``prefaulted`` bytes; ``irq_steering``, the record of the interrupts steered, when
        asked) and the
        thread's counters over the run (``voluntary_switches``, ``involuntary_switches``,
        ``minor_faults``, ``major_faults``; -1 before ``restore()``), the steal time of the
        loop's CPU and of all CPUs [s], and ``clock_start``, ``time.perf_counter()`` when the
        real-time settings were in place (the loop starts microseconds later) [s], and
        ``interrupts_by_cpu``, what each CPU took during the run (CPU -> TLB shootdowns,
        function-call and reschedule IPIs, local timer, IRQ work and device interrupts,
        :func:`cablehaptics.runtime.irqs.interrupt_deltas`; read once before and once after,
        nothing per period)."""
        out: dict[str, Any] = {"cpu": self.cpu, "prefaulted": self.prefaulted,
                               "idle_latency_us": self.idle_latency_us,
                               "clock_start": self.entered}
        after = self._after or {}
        for key, v0 in self._before.items():
            out[key] = after[key] - v0 if key in after else -1
        tick = float(os.sysconf("SC_CLK_TCK")) if hasattr(os, "sysconf") else 100.0
        if self._steal0 and self._steal1:
            d = {c: self._steal1.get(c, v) - v for c, v in self._steal0.items()}
            out["steal_s_all"] = sum(d.values()) / tick
            out["steal_s_loop_cpu"] = d.get(self.cpu, 0) / tick if self.cpu >= 0 else \
                out["steal_s_all"]
        if self._irq0 and self._irq1:
            from .irqs import interrupt_deltas

            out["interrupts_by_cpu"] = {str(c): v for c, v in
                                        interrupt_deltas(self._irq0, self._irq1).items()}
        if self.irq_steering is not None:
            out["irq_steering"] = self.irq_steering.to_dict()
        return out


def _stack_kib() -> int:
    """The main thread's mapped stack (``VmStk`` of ``/proc/self/status``) [KiB], 0 if
    unknown."""
    try:
        with open("/proc/self/status") as f:
            for line in f:
                if line.startswith("VmStk:"):
                    return int(line.split()[1])
    except (OSError, ValueError, IndexError):
        pass
    return 0


def _prefault(libc: Any, stack_depth: int, heap_bytes: int) -> tuple[int, Callable[[], None]]:
    """Pre-fault what the loop will touch, once memory is locked: the C stack, by
    ``stack_depth`` nested ctypes callbacks (each crosses C, so each level takes real C stack
    frames, about 1.2 KiB), and ``heap_bytes`` of heap, allocated, written and freed with glibc
    told neither to give memory back to the kernel nor to serve large allocations by fresh
    mmaps (``mallopt``; each would page-fault again). Returns the bytes touched (the stack's
    growth plus the heap) and the function that gives glibc its defaults back."""
    m_trim_threshold, m_mmap_max = -1, -4
    mallopt = getattr(libc, "mallopt", None)

    def undo() -> None:
        if mallopt is not None:
            mallopt(m_trim_threshold, 128 * 1024)
            mallopt(m_mmap_max, 65536)

    touched = 0
    if mallopt is not None:
        mallopt(m_trim_threshold, 0x7FFFFFFF)
        mallopt(m_mmap_max, 0)
    stack0 = _stack_kib()
    callback = ctypes.CFUNCTYPE(ctypes.c_int, ctypes.c_int)

    @callback
    def down(n: int) -> int:
        return int(down(n - 1)) if n > 0 else 0

    try:
        down(stack_depth)
    except (RecursionError, MemoryError):
        pass
    touched += 1024 * max(0, _stack_kib() - stack0)
    try:
        libc.malloc.restype = ctypes.c_void_p
        block = libc.malloc(ctypes.c_size_t(heap_bytes))
        if block:
            ctypes.memset(block, 0, heap_bytes)
            libc.free(ctypes.c_void_p(block))
            touched += heap_bytes
    except (OSError, AttributeError):
        pass
    return touched, undo


def _libc() -> Any:
    """The C library, without ``ctypes.util.find_library`` (which runs ``ldconfig -p`` in a
    child: a fork of the whole locked process, at the loop's SCHED_FIFO priority once it has
    it, seen in a kernel trace of the loop's start): the symbols already loaded into this
    process (glibc's), or ``None`` where there are none."""
    try:
        libc = ctypes.CDLL(None, use_errno=True)
        libc.mlockall  # noqa: B018 - resolves the symbol or raises AttributeError
        return libc
    except (OSError, AttributeError):
        name = ctypes.util.find_library("c")
        return ctypes.CDLL(name, use_errno=True) if name else None


def enter_realtime(
    options: RealtimeOptions | int | None,
) -> tuple[bool, bool, RealtimeSession]:
    """Ask for the real-time settings of ``options`` (a :class:`RealtimeOptions`, or just the
    SCHED_FIFO priority, ``None`` for none, and otherwise the defaults): SCHED_FIFO, the CPU
    pinning, ``mlockall(MCL_CURRENT | MCL_FUTURE)`` with the stack and heap pre-faulted, the
    idle latency limit, and a 1 ns timer slack. Returns ``(fifo_ok, mlock_ok, session)``;
    ``session()`` undoes what was obtained, ``session.report()`` says what it was. Nothing
    here raises for a missing permission: what could not be had is reported as not obtained
    (``session.notes`` says why)."""
    if not isinstance(options, RealtimeOptions):
        options = RealtimeOptions(priority=options)
    rt = RealtimeSession()
    priority = options.priority
    if priority is not None and hasattr(os, "sched_setscheduler"):
        try:
            old_policy = os.sched_getscheduler(0)
            old_param = os.sched_getparam(0)
            os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(priority))
            rt.fifo = True
            rt._undo.append(lambda: os.sched_setscheduler(0, old_policy, old_param))
        except (OSError, AttributeError) as exc:
            rt.notes.append(f"SCHED_FIFO {priority}: {exc}")
    cpu = loop_cpu(options.cpu)
    if cpu is not None and options.cpu == AUTO:
        cpu = _claim_cpu(rt, sorted(_allowed_cpus(), reverse=True)[:-1])
    elif cpu is not None and options.cpu == QUIET:
        from .irqs import quiet_cpu_ranking

        cpu = _claim_cpu(rt, quiet_cpu_ranking(_allowed_cpus()))
    if cpu is not None:
        try:
            old_mask = os.sched_getaffinity(0)
            os.sched_setaffinity(0, {cpu})
            rt.cpu = cpu
            rt._undo.append(lambda: os.sched_setaffinity(0, old_mask))
        except (OSError, AttributeError, ValueError) as exc:
            rt.notes.append(f"CPU {cpu}: {exc}")
    try:
        libc = _libc()
        if libc is not None:
            mcl_current, mcl_future = 1, 2
            rt.mlock = libc.mlockall(mcl_current | mcl_future) == 0
            if rt.mlock:
                rt._undo.append(libc.munlockall)
                rt.prefaulted, undo_malloc = _prefault(libc, _STACK_DEPTH, _HEAP_PREFAULT)
                rt._undo.append(undo_malloc)
            else:
                rt.notes.append(f"mlockall: {os.strerror(ctypes.get_errno())}")
            # the timer slack (50 us by default) delays every sleep's wake-up of a normal
            # thread; 1 ns makes sleeps end on time where SCHED_FIFO (which has none) failed
            old_slack = libc.prctl(_PR_GET_TIMERSLACK, 0, 0, 0, 0)
            if old_slack > 0:
                libc.prctl(_PR_SET_TIMERSLACK, 1, 0, 0, 0)
                rt._undo.append(lambda: libc.prctl(_PR_SET_TIMERSLACK, old_slack, 0, 0, 0))
    except (OSError, AttributeError) as exc:
        rt.notes.append(f"libc: {exc}")
    if options.idle_latency_us is not None:
        _hold_idle_latency(rt, options.idle_latency_us)
    if options.steer_irqs:
        _steer_irqs(rt, rt.cpu if rt.cpu >= 0 else loop_cpu(AUTO))
    rt.start_counting()
    return rt.fifo, rt.mlock, rt


def _steer_irqs(rt: RealtimeSession, cpu: int | None, proc: str = "/proc") -> None:
    """Steer the movable device interrupts off ``cpu`` for the run (undone by ``rt()``)."""
    from .irqs import steer_irqs

    if cpu is None:
        rt.notes.append("steer_irqs: no CPU to keep free (one CPU)")
        return
    steering = steer_irqs(cpu, proc)
    rt.irq_steering = steering
    if steering.note:
        rt.notes.append(f"steer_irqs: {steering.note}")
    if steering.changed:
        rt._undo.append(steering.restore)


#: Where the loops of this machine claim their CPUs (one lock file per CPU, flock'ed).
CPU_CLAIMS = "/dev/shm" if os.path.isdir("/dev/shm") else "/tmp"


def _claim_cpu(rt: RealtimeSession, candidates: list[int],
               directory: str | None = None) -> int | None:
    """The first of ``candidates`` no other real-time loop of this machine holds, claimed for
    this run (an exclusive ``flock`` on ``cablehaptics-rt-cpu<N>.lock``, released by ``rt()``
    or by the kernel when the process dies), or ``None`` if every one is held (the loop then
    is not pinned: two SCHED_FIFO loops of equal priority on one CPU would each wait for the
    other's spin, while unpinned the scheduler spreads them)."""
    import fcntl

    where = directory or CPU_CLAIMS
    for cpu in candidates:
        path = os.path.join(where, f"cablehaptics-rt-cpu{cpu}.lock")
        try:
            fd = os.open(path, os.O_RDWR | os.O_CREAT, 0o666)
        except OSError as exc:
            rt.notes.append(f"CPU claim {path}: {exc.strerror or exc}")
            return cpu  # cannot coordinate: pin anyway, as asked
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except OSError:
            os.close(fd)
            rt.notes.append(f"CPU {cpu}: held by another real-time loop")
            continue
        rt._undo.append(lambda fd=fd: os.close(fd))
        return cpu
    return None


#: The PM QoS device: while a process holds it open with a value written, no CPU enters an
#: idle state whose exit latency exceeds that value [us].
CPU_DMA_LATENCY = "/dev/cpu_dma_latency"


def _hold_idle_latency(rt: RealtimeSession, value: int, path: str = CPU_DMA_LATENCY) -> None:
    """Open ``path`` and write ``value`` (a native int) into it; the request lasts while the
    file is open (closed by ``rt()``, or by the kernel when the process dies)."""
    try:
        fd = os.open(path, os.O_RDWR)
    except OSError as exc:
        rt.notes.append(f"{path}: {exc.strerror or exc}")
        return
    try:
        os.write(fd, struct.pack("i", int(value)))
    except OSError as exc:
        os.close(fd)
        rt.notes.append(f"{path}: {exc.strerror or exc}")
        return
    rt.idle_latency_us = int(value)
    rt._undo.append(lambda: os.close(fd))


#: Pre-faulted when memory is locked: nested C frames for the stack (about 240 KiB) and a heap
#: reserve for the log's growth [bytes].
_STACK_DEPTH = 200
_HEAP_PREFAULT = 8 * 1024 * 1024
