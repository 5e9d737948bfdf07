"""Pacing a loop to the wall clock: absolute deadlines, sleep then spin, and the process's
real-time options (SCHED_FIFO, mlockall).

A :class:`Pacer` waits for each absolute deadline t0 + k dt (no drift): it sleeps until
``spin_time`` before the deadline, then spins on the clock. :func:`enter_realtime` asks for
``SCHED_FIFO`` and ``mlockall`` where the process is permitted and reports what it got.
"""

from __future__ import annotations

import ctypes
import ctypes.util
import os
import time
from collections.abc import Callable
from dataclasses import dataclass

from ..errors import ConfigurationError

__all__ = ["Pacer", "RealtimeOptions", "default_spin_time", "enter_realtime"]


@dataclass(frozen=True)
class RealtimeOptions:
    """How a real-time loop paces itself.

    Attributes:
        spin_time: How long before each deadline to stop sleeping and spin [s]; ``None``:
            :func:`default_spin_time` of the period.
        priority: SCHED_FIFO priority to try (1-99), or ``None`` not to try.
    """

    spin_time: float | None = None
    priority: int | None = 50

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


def default_spin_time(dt: float) -> float:
    """The default spin window for the period dt [s]: 200 us, but at most a fifth of the
    period, so that a SCHED_FIFO loop sleeps most of each period (a loop that spins through
    most of it, 4 kHz with 200 us, runs into the kernel's real-time throttling, 95 % of each
    second by default, and stalls for tens of ms)."""
    return min(200e-6, 0.2 * dt)


class Pacer:
    """Waits for absolute deadlines: sleep until ``spin_time`` before, then spin.

    Args:
        spin_time: Spin window before each deadline [s].
        clock: Wall clock [s] (default ``time.perf_counter``).
        sleep: Sleep function [s] (default ``time.sleep``).
    """

    __slots__ = ("clock", "sleep", "spin_time")

    def __init__(
        self,
        spin_time: float,
        clock: Callable[[], float] | None = None,
        sleep: Callable[[float], None] | None = None,
    ) -> None:
        self.spin_time = float(spin_time)
        self.clock = clock or time.perf_counter
        self.sleep = sleep or time.sleep

    def wait(self, deadline: float) -> float:
        """Return at or after ``deadline`` [s, clock time]: the clock's time then."""
        clock = self.clock
        remaining = deadline - clock()
        if remaining > self.spin_time:
            self.sleep(remaining - self.spin_time)
        now = clock()
        while now < deadline:
            now = clock()
        return now


_PR_SET_TIMERSLACK, _PR_GET_TIMERSLACK = 29, 30


def enter_realtime(priority: int | None) -> tuple[bool, bool, Callable[[], None]]:
    """Try SCHED_FIFO at ``priority`` (``None``: do not) and mlockall; returns
    ``(fifo_ok, mlock_ok, restore)``, ``restore()`` undoing what was obtained."""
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
    old_slack = -1
    try:
        name = ctypes.util.find_library("c")
        libc = ctypes.CDLL(name, use_errno=True) if name else None
        if libc is not None:
            mcl_current, mcl_future = 1, 2
            mlock = libc.mlockall(mcl_current | mcl_future) == 0
            # the timer slack (50 us by default) delays every sleep's wake-up of a normal
            # thread; 1 ns makes sleeps end on time where SCHED_FIFO (which has none) failed
            old_slack = libc.prctl(_PR_GET_TIMERSLACK, 0, 0, 0, 0)
            if old_slack >= 0:
                libc.prctl(_PR_SET_TIMERSLACK, 1, 0, 0, 0)
    except (OSError, AttributeError):
        mlock = False

    def restore() -> None:
        if fifo and old_policy is not None and old_param is not None:
            try:
                os.sched_setscheduler(0, old_policy, old_param)
            except OSError:
                pass
        if libc is not None:
            if mlock:
                libc.munlockall()
            if old_slack > 0:
                libc.prctl(_PR_SET_TIMERSLACK, old_slack, 0, 0, 0)

    return fifo, mlock, restore
