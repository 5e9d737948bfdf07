"""Child processes that die with their parent: the emulator, its CAN-only variants, the live
view's process and the experiments' pool workers all use these two functions.

On Linux the kernel signals a process when its parent dies (``prctl(PR_SET_PDEATHSIG)``, set
through ctypes); a daemon thread polling ``os.getppid()`` covers other systems and a parent that
died before the signal was armed.
"""

from __future__ import annotations

import os
import signal
import sys
import threading
import time

__all__ = ["apply_placement", "child_setup", "die_with_parent", "set_parent_death_signal"]

_PR_SET_PDEATHSIG = 1


def set_parent_death_signal(signum: int = signal.SIGTERM) -> bool:
    """Ask the kernel to send ``signum`` to this process when its parent dies (Linux only);
    returns whether it was armed. Safe as a ``preexec_fn``."""
    if not sys.platform.startswith("linux"):
        return False
    try:
        import ctypes

        libc = ctypes.CDLL(None, use_errno=True)
        return libc.prctl(_PR_SET_PDEATHSIG, int(signum), 0, 0, 0) == 0
    except (OSError, AttributeError):  # pragma: no cover - no libc prctl
        return False


def die_with_parent(
    parent_pid: int | None = None,
    *,
    signum: int = signal.SIGTERM,
    poll: float = 0.2,
    exit_code: int = 0,
) -> None:
    """Make this process end when its parent does: the parent-death signal ``signum``, and a
    daemon thread that checks every ``poll`` seconds [s] that the parent (``parent_pid``, by
    default the current parent) is still there and ends the process with ``exit_code``
    otherwise (``os._exit``: no clean-up, as after a kill)."""
    parent = os.getppid() if parent_pid is None else int(parent_pid)
    set_parent_death_signal(signum)
    if os.getppid() != parent:  # the parent died before the signal was armed
        os._exit(exit_code)

    def watch() -> None:
        while True:
            time.sleep(poll)
            if os.getppid() != parent:
                os._exit(exit_code)

    threading.Thread(target=watch, name="cablehaptics-parent-watch", daemon=True).start()


def apply_placement(cpus: set[int] | frozenset[int] | None = None,
                    nice: int | None = None) -> list[str]:
    """Move this process onto ``cpus`` (``None``: leave its CPUs) and lower its priority by
    ``nice`` (``None``: leave it); returns what could not be done, one line each (nothing
    here raises: a placement is an optimisation, not a requirement)."""
    problems: list[str] = []
    if cpus:
        try:
            os.sched_setaffinity(0, set(cpus))
        except (AttributeError, OSError, ValueError) as exc:
            problems.append(f"CPUs {sorted(cpus)}: {exc}")
    if nice:
        try:
            os.nice(int(nice))
        except (AttributeError, OSError) as exc:
            problems.append(f"nice {nice}: {exc}")
    return problems


def child_setup(cpus: set[int] | frozenset[int] | None = None, nice: int | None = None,
                signum: int = signal.SIGTERM):
    """A ``preexec_fn`` for a companion of the real-time loop (the viewer, a browser, a
    witness): the parent-death signal, then :func:`apply_placement` (``cpus``, ``nice``), in
    the child between fork and exec, so the program starts where it belongs."""
    placement = (frozenset(cpus) if cpus else None, nice)

    def setup() -> None:
        set_parent_death_signal(signum)
        apply_placement(*placement)

    setup.placement = placement  # type: ignore[attr-defined]
    return setup
