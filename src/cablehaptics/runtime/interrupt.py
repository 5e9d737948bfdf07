"""Ctrl-C as an operator stop: :class:`SigintStop` turns SIGINT into a flag a loop polls."""

from __future__ import annotations

import signal
import threading
from types import TracebackType
from typing import Any

__all__ = ["SigintStop"]


class SigintStop:
    """A context manager that, while active, turns the first SIGINT into ``requested = True``
    (the loop stops cleanly) and a second one into ``KeyboardInterrupt`` (give up at once).

    Only the main thread can take signals; elsewhere, with ``enabled=False``, or when someone
    else already handles SIGINT (a handler other than Python's default, such as the one of
    ``experiments.executor.interruptible`` around a long command, which must see Ctrl-C), it does
    nothing and ``requested`` stays false. The previous handler is restored on exit.
    """

    __slots__ = ("_old", "enabled", "requested")

    def __init__(self, enabled: bool = True) -> None:
        self.enabled = (
            bool(enabled)
            and threading.current_thread() is threading.main_thread()
            and signal.getsignal(signal.SIGINT) is signal.default_int_handler
        )
        self.requested = False
        self._old: Any = None

    def _on_sigint(self, signum: int, frame: Any) -> None:
        if self.requested:  # a second Ctrl-C
            raise KeyboardInterrupt
        self.requested = True

    def __enter__(self) -> SigintStop:
        if self.enabled:
            self._old = signal.signal(signal.SIGINT, self._on_sigint)
        return self

    def __exit__(
        self,
        exc_type: type[BaseException] | None,
        exc: BaseException | None,
        tb: TracebackType | None,
    ) -> None:
        if self.enabled and self._old is not None:
            signal.signal(signal.SIGINT, self._old)
            self._old = None
