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

__all__ = ["Pacer", "RealtimeOptions", "enter_realtime"]


@dataclass(frozen=True)
class RealtimeOptions:
    """How a real-time loop paces itself.

    Attributes:
        spin_time: How long before each deadline to stop sleeping and spin [s].
        priority: SCHED_FIFO priority to try (1-99), or ``None`` not to try.
    """

    spin_time: float = 200e-6
    priority: int | None = 50

    def check(self, dt: float) -> None:
        """Raise :class:`ConfigurationError` if an option is invalid for the period dt [s]."""
        spin = self.spin_time
        if isinstance(spin, bool) or not (isinstance(spin, int | float) and 0 <= spin < dt):
            raise ConfigurationError("spin_time", spin, f"a time in [0, {dt:g}) [s]")
        p = self.priority
        if p is not None and (isinstance(p, bool) or not (isinstance(p, int) and 1 <= p <= 99)):
            raise ConfigurationError("priority", p, "an integer in 1..99, or None")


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
    try:
        name = ctypes.util.find_library("c")
        libc = ctypes.CDLL(name, use_errno=True) if name else None
        if libc is not None:
            mcl_current, mcl_future = 1, 2
            mlock = libc.mlockall(mcl_current | mcl_future) == 0
    except (OSError, AttributeError):
        mlock = False

    def restore() -> None:
        if fifo and old_policy is not None and old_param is not None:
            try:
                os.sched_setscheduler(0, old_policy, old_param)
            except OSError:
                pass
        if mlock and libc is not None:
            libc.munlockall()

    return fifo, mlock, restore
