"""The log writer a loop records into: :func:`open_writer`."""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

from ..errors import ConfigurationError
from .log import LogWriter

__all__ = ["loop_metadata", "open_writer"]


def loop_metadata(
    rate: float,
    duration: float,
    realtime: bool,
    n_cables: int,
    simulated: bool,
    extra: Mapping[str, Any] | None = None,
) -> dict[str, Any]:
    """The header metadata of a loop's log: rate [Hz], dt [s], duration [s], realtime,
    n_cables, simulated, then ``extra``."""
    meta: dict[str, Any] = {"rate": rate, "dt": 1.0 / rate, "duration": duration,
                            "realtime": bool(realtime), "n_cables": n_cables,
                            "simulated": bool(simulated)}
    meta.update(extra or {})
    return meta


def open_writer(
    log: LogWriter | str | Path | None,
    columns: Sequence[str],
    units: Mapping[str, str],
    metadata: Mapping[str, Any],
) -> LogWriter:
    """The writer of a run: ``log`` itself if it is a :class:`LogWriter` (its columns must be
    ``columns``), else a new one writing into the directory ``log`` (``None``: in memory).

    Raises:
        ConfigurationError: If a given writer has other columns.
    """
    if isinstance(log, LogWriter):
        if list(log.columns) != list(columns):
            raise ConfigurationError(
                "log.columns", log.columns[:6], f"the loop's columns {list(columns[:6])}..."
            )
        return log
    return LogWriter(log, list(columns), units=dict(units), metadata=dict(metadata))
