"""Executors: run many independent experiment runs, locally or on a Dask cluster.

An experiment that sweeps parameters (the Z-width map, the stepped-sine Bode plot) expresses its
work as one picklable, module-level function applied to a list of picklable tasks, and hands both
to an :class:`Executor`. Three executors share this interface:

- :class:`SerialExecutor` runs the tasks one after another in this process;
- :class:`ProcessExecutor` runs them on a local process pool, all cores by default;
- :class:`DaskExecutor` runs them on a Dask distributed cluster given by its scheduler address
  (``tcp://host:8786``, or the address of a ``LocalCluster``), so that a lab can spread a large
  sweep over many machines. Dask is an optional extra (``pip install cablehaptics[dask]``).

Results always come back in task order, whatever order the workers finish in. A sweep of many
short runs goes through :meth:`Executor.map_batched`, which ships them in batches (many runs per
worker process per round trip).
"""

from __future__ import annotations

import os
import sys
import threading
from abc import ABC, abstractmethod
from collections.abc import Callable, Iterable, Iterator
from concurrent.futures import ProcessPoolExecutor
from contextlib import contextmanager
from typing import Any, TypeVar

from ..errors import ConfigurationError, DeviceError

__all__ = [
    "DaskExecutor",
    "Executor",
    "ProcessExecutor",
    "SerialExecutor",
    "batches",
    "interruptible",
    "make_executor",
]

T = TypeVar("T")
R = TypeVar("R")


class Executor(ABC):
    """Maps a function over independent tasks; results in task order."""

    #: Short label for reports, for example ``"process(2)"``.
    name: str = "executor"

    @abstractmethod
    def map(self, function: Callable[[T], R], tasks: Iterable[T]) -> list[R]:
        """Apply ``function`` to every task and return the results in task order.

        Args:
            function: A module-level (picklable) function of one task.
            tasks: Picklable task descriptions.
        """

    def map_batched(
        self, function: Callable[[T], R], tasks: Iterable[T], *, per_worker: int = 4
    ) -> list[R]:
        """:meth:`map` with the tasks grouped into about ``per_worker`` batches per worker,
        each batch one task of the executor (one round trip, one unpickling of the function):
        many independent runs per process, in task order. For sweeps of many short runs."""
        items = list(tasks)
        groups = batches(items, max(1, int(getattr(self, "workers", 0) or 8)), per_worker)
        done = self.map(_apply_batch, [(function, group) for group in groups])
        return [r for group in done for r in group]

    def close(self) -> None:  # noqa: B027 - optional hook
        """Release workers or connections (no-op by default)."""

    def __enter__(self) -> Executor:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


class SerialExecutor(Executor):
    """Runs the tasks one by one in this process (debugging, or a single task)."""

    name = "serial"

    def map(self, function: Callable[[T], R], tasks: Iterable[T]) -> list[R]:
        return [function(task) for task in tasks]


class ProcessExecutor(Executor):
    """A local process pool.

    Args:
        workers: Number of worker processes; ``None`` uses every core (``os.cpu_count()``).
    """

    def __init__(self, workers: int | None = None) -> None:
        if workers is None:
            workers = os.cpu_count() or 1
        if isinstance(workers, bool) or not isinstance(workers, int) or workers < 1:
            raise ConfigurationError("workers", workers, "a positive integer number of processes")
        self.workers = workers
        self.name = f"process({workers})"

    def map(self, function: Callable[[T], R], tasks: Iterable[T]) -> list[R]:
        items = list(tasks)
        if not items:
            return []
        if self.workers == 1 or len(items) == 1:
            return [function(task) for task in items]
        pool = ProcessPoolExecutor(
            max_workers=min(self.workers, len(items)),
            initializer=_worker_init,
            initargs=(os.getpid(), _target_state()),
        )
        try:
            return list(pool.map(function, items))
        except BaseException:
            _stop_pool(pool)  # Ctrl-C or a failed task: do not wait for the remaining tasks
            raise
        finally:
            pool.shutdown(wait=True)


class DaskExecutor(Executor):
    """A Dask distributed cluster, through its scheduler.

    Args:
        address: Scheduler address, for example ``"tcp://10.0.0.5:8786"``; or ``None`` with
            ``client`` given.
        client: An existing ``distributed.Client`` to use (not closed by :meth:`close`).
        timeout: Seconds to wait for the scheduler when connecting.

    Raises:
        ConfigurationError: If neither or both of ``address`` and ``client`` are given, or Dask is
            not installed.
        DeviceError: If the scheduler cannot be reached.
    """

    def __init__(
        self, address: str | None = None, *, client: Any = None, timeout: float = 10.0
    ) -> None:
        if (address is None) == (client is None):
            raise ConfigurationError(
                "address", address, "exactly one of a scheduler address or a Client"
            )
        try:
            import distributed
        except ImportError as exc:  # pragma: no cover - dask is installed in the dev env
            raise ConfigurationError(
                "dask", address, "dask[distributed] installed (pip install cablehaptics[dask])"
            ) from exc
        self._owns_client = client is None
        if client is None:
            if not isinstance(address, str) or not address:
                raise ConfigurationError("address", address, "a scheduler address string")
            try:
                client = distributed.Client(address, timeout=timeout)
            except (OSError, TimeoutError) as exc:
                raise DeviceError(
                    f"cannot reach the Dask scheduler at {address!r}: {exc}"
                ) from exc
        self.client = client
        self.address = address or getattr(client.scheduler, "address", "client")
        self.name = f"dask({self.address})"

    def map(self, function: Callable[[T], R], tasks: Iterable[T]) -> list[R]:
        items = list(tasks)
        if not items:
            return []
        # pure=False: identical tasks are still run (seeded runs may legitimately repeat).
        futures = self.client.map(function, items, pure=False)
        return list(self.client.gather(futures))

    def close(self) -> None:
        if self._owns_client:
            self.client.close()


def batches(tasks: list[T], workers: int, per_worker: int = 4) -> list[list[T]]:
    """``tasks`` split, in order, into about ``per_worker`` batches per worker (none empty):
    few enough that a worker's start-up and the executor's traffic are shared by many runs,
    enough that the workers stay busy to the end."""
    if not tasks:
        return []
    count = max(1, min(len(tasks), workers * per_worker))
    size = -(-len(tasks) // count)
    return [tasks[i : i + size] for i in range(0, len(tasks), size)]


def _apply_batch(job: tuple[Callable[[Any], Any], list[Any]]) -> list[Any]:
    """Apply a function to a batch of tasks in one worker (module level: picklable)."""
    function, group = job
    return [function(task) for task in group]

# ---------------------------------------------------------------- interrupts and orphans
def _target_state() -> Any:
    from .target import state

    return state()


def _worker_init(parent_pid: int, target: Any = None) -> None:
    """Initializer of every pool worker: ignore Ctrl-C, and die with the parent.

    Ctrl-C in a terminal signals the whole process group; the parent alone handles it (it stops
    the pool, :func:`_stop_pool`), so the workers ignore SIGINT instead of printing tracebacks.
    A worker must not outlive its parent, even one killed by SIGKILL (which runs no clean-up):
    on Linux the kernel sends it SIGKILL when the parent dies (``PR_SET_PDEATHSIG``), and on
    every platform a daemon thread polls the parent's pid and exits the worker once it changes.
    """
    import signal

    from .._lifecycle import die_with_parent

    signal.signal(signal.SIGINT, signal.SIG_IGN)
    # A forked worker inherits the parent's interruptible() handler, which would turn the
    # pool's terminate() into a KeyboardInterrupt traceback: SIGTERM ends a worker silently.
    signal.signal(signal.SIGTERM, signal.SIG_DFL)
    die_with_parent(parent_pid, signum=signal.SIGKILL, poll=_WATCHDOG_PERIOD, exit_code=1)
    if target is not None:  # the device the experiments run on (fork or spawn alike)
        from .target import restore

        restore(target)


#: How often a worker's watchdog checks that its parent is alive [s].
_WATCHDOG_PERIOD = 0.5


def _stop_pool(pool: ProcessPoolExecutor) -> None:
    """Cancel the pending tasks and end the pool's workers now (terminate, then kill)."""
    processes = list(getattr(pool, "_processes", {}).values())
    pool.shutdown(wait=False, cancel_futures=True)
    for proc in processes:
        if proc.is_alive():
            proc.terminate()
    for proc in processes:
        proc.join(2.0)
        if proc.is_alive():
            proc.kill()
            proc.join(1.0)


@contextmanager
def interruptible() -> Iterator[None]:
    """Within the block, SIGINT and SIGTERM raise :class:`KeyboardInterrupt` in the main thread.

    For long commands (``experiment``, ``report``): the interrupt reaches whatever is waiting,
    the pool of :class:`ProcessExecutor` is stopped on the way out, and the command line exits
    with 130. A run loop inside sees this handler and leaves Ctrl-C alone (it turns Ctrl-C into
    an operator stop only when nobody else handles it). Outside the main thread this does nothing.

    Once interrupted, errors raised in destructors are no longer printed, for the rest of the
    process: an interrupt can strike inside a constructor (llvmlite's, while numba compiles),
    and the half-built object's ``__del__`` then fails when the interrupt is released. Without an
    interrupt the previous :data:`sys.unraisablehook` is restored on the way out.
    """
    import signal

    if threading.current_thread() is not threading.main_thread():
        yield
        return

    import _thread
    import os

    interrupted = False
    owner = os.getpid()

    def _raise(signum: int, frame: Any) -> None:
        nonlocal interrupted
        if os.getpid() != owner:  # a forked child before its own set-up: the default action
            signal.signal(signum, signal.SIG_DFL)
            os.kill(os.getpid(), signum)
            return
        interrupted = True
        raise KeyboardInterrupt

    previous_hook = sys.unraisablehook

    def _unraisable(info: Any) -> None:
        # An interrupt that lands in a C callback (numba's compiler, for one) cannot propagate
        # there and would be printed and lost: deliver it again to the main thread instead.
        if isinstance(info.exc_value, KeyboardInterrupt):
            _thread.interrupt_main()
            return
        if interrupted:
            # The destructor of an object the interrupt left half-built (llvmlite's
            # OutputString, struck inside its __init__, fails in __del__): the command is on
            # its way out with 130, and one line says so; a traceback here would bury it.
            return
        previous_hook(info)

    old = {sig: signal.signal(sig, _raise) for sig in (signal.SIGINT, signal.SIGTERM)}
    sys.unraisablehook = _unraisable
    try:
        yield
    finally:
        for sig, handler in old.items():
            signal.signal(sig, handler)
        # After an interrupt the half-built objects die only when the interrupt's traceback is
        # released, in the caller's handler: the quiet hook stays for the process's last moments.
        if not interrupted:
            sys.unraisablehook = previous_hook


def make_executor(dask: str | None = None, workers: int | None = None) -> Executor:
    """The executor for a command line: Dask if an address is given, else a local pool.

    Args:
        dask: Dask scheduler address, or ``None`` for local processes.
        workers: Local worker processes (``None``: every core); ignored with ``dask``.
    """
    if dask is not None:
        return DaskExecutor(dask)
    return ProcessExecutor(workers)
