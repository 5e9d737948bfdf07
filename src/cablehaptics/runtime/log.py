"""The run log: every signal at every control step, in a crash-safe, documented format.

A log is a directory holding:

``header.json``
    Written once, atomically, before the first record::

        {"format": "cablehaptics-log", "version": 1, "dtype": "<f8",
         "record_size": 8 * n_columns, "columns": ["t", "p_x", ...],
         "units": {"t": "s", "p_x": "m", ...}, "metadata": {...}}

``signals.f64``
    An append-only file of fixed-size records, one per control step: ``n_columns`` little-endian
    IEEE-754 float64 values in the order of ``columns``, no padding, no framing. Booleans are 0.0
    or 1.0; a value that was not available in a step is NaN. Records are buffered in memory and
    appended with one ``write`` at least every ``flush_interval`` (0.05 s by default) of wall time,
    so a process killed by SIGKILL leaves every record up to its last flush on disk (the page
    cache survives the process; ``fsync=True`` also survives a power cut, at a cost). A partial last
    record, from a kill during a write, is ignored when the log is read.

``events.jsonl``
    One JSON object per line, appended and flushed as it happens:
    ``{"t": s, "step": k, "name": "...", "action": "...", "detail": {...}}``.

``timing.json``
    Written when the run ends cleanly: the loop's timing statistics. Absent after a crash.

Read a log with :func:`load_log`, which returns a :class:`RunLog` of named columns
(``log["p_x"]``, ``log.vector("p")``, ``log.to_numpy()``, ``log.to_structured()``,
``log.to_dataframe()``), and write a CSV with :func:`export_csv`.
"""

from __future__ import annotations

import csv
import json
import os
import struct
import time
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from ..errors import ConfigurationError

__all__ = [
    "LOG_FORMAT",
    "LOG_VERSION",
    "LogWriter",
    "RunLog",
    "export_csv",
    "load_log",
]

#: Value of the header's ``format`` field.
LOG_FORMAT = "cablehaptics-log"
#: Version of the on-disk format described in this module.
LOG_VERSION = 1

HEADER_FILE = "header.json"
SIGNALS_FILE = "signals.f64"
EVENTS_FILE = "events.jsonl"
TIMING_FILE = "timing.json"
#: A placeholder deleted on a full disk to make room for the final event and timing.
RESERVE_FILE = ".reserve"
RESERVE_BYTES = 64 * 1024


class LogWriter:
    """Appends fixed-size float64 records to a log directory (or keeps them in memory).

    The hot method is :meth:`append`, which packs one record of floats with a precompiled
    :class:`struct.Struct` and keeps it in memory; :meth:`maybe_flush` writes the pending records
    with a single ``os.write`` once ``flush_interval`` of wall time has passed.

    Args:
        path: Log directory (created if needed), or ``None`` to keep the records in memory only.
        columns: Column names, in record order; unique.
        units: Unit of each column, by name (missing ones are recorded as ``""``).
        metadata: JSON-serialisable description of the run, stored in the header.
        flush_interval: Longest wall time between flushes [s].
        fsync: Also ``os.fsync`` on every flush (survives power loss; slower).

    Raises:
        ConfigurationError: If the columns are empty or repeated, or the directory already holds
            a log.
    """

    def __init__(
        self,
        path: str | Path | None,
        columns: Sequence[str],
        *,
        units: Mapping[str, str] | None = None,
        metadata: Mapping[str, Any] | None = None,
        flush_interval: float = 0.05,
        fsync: bool = False,
    ) -> None:
        columns = [str(c) for c in columns]
        if not columns:
            raise ConfigurationError("log.columns", columns, "at least one column name")
        if len(set(columns)) != len(columns):
            dup = sorted({c for c in columns if columns.count(c) > 1})
            raise ConfigurationError("log.columns", dup, "unique column names")
        if not (isinstance(flush_interval, int | float) and 0 < flush_interval <= 1.0):
            raise ConfigurationError("log.flush_interval", flush_interval, "a time in (0, 1] [s]")
        self.columns: list[str] = columns
        self.units = {c: str((units or {}).get(c, "")) for c in columns}
        self.metadata = dict(metadata or {})
        self.flush_interval = float(flush_interval)
        self.fsync = bool(fsync)
        self.path = None if path is None else Path(path)
        self._struct = struct.Struct(f"<{len(columns)}d")
        #: Pack one record: ``writer.pack(v0, v1, ...)`` -> bytes (hot path).
        self.pack = self._struct.pack
        self._pending: list[bytes] = []
        #: Append packed bytes (hot path): ``writer.push(writer.pack(...))``.
        self.push = self._pending.append
        self._memory: list[Any] | None = [] if self.path is None else None
        self._events: list[dict[str, Any]] = []
        self._fd: int | None = None
        self._events_fh = None
        self._last_flush = time.perf_counter()
        self.n_records = 0
        self._bytes_written = 0
        self._reserve: Path | None = None
        #: Why writing stopped (``"no space left on the device"``), or ``None``.
        self.write_error: str | None = None
        self.closed = False
        if self.path is not None:
            self._open()

    # ------------------------------------------------------------------ setup
    def _open(self) -> None:
        """Create the log exclusively: ``signals.f64`` with O_EXCL decides which run owns it."""
        if self.path is None:
            return
        from ..files import output_error

        p = self.path
        if p.exists() and not p.is_dir():
            raise ConfigurationError(
                "--out", str(p), "a directory for the log (it names an existing file)"
            )
        try:
            p.mkdir(parents=True, exist_ok=True)
        except OSError as exc:
            raise output_error(p, exc) from None
        taken = ConfigurationError(
            "--out", str(p),
            "a new or empty directory (it already holds a log, or another run is writing into "
            "it; choose another --out)",
        )
        if (p / HEADER_FILE).exists():
            raise taken
        flags = os.O_WRONLY | os.O_CREAT | os.O_EXCL | os.O_APPEND | getattr(os, "O_BINARY", 0)
        try:
            self._fd = os.open(p / SIGNALS_FILE, flags, 0o644)
        except FileExistsError:
            raise taken from None
        except OSError as exc:
            raise output_error(p / SIGNALS_FILE, exc) from None
        created = [p / SIGNALS_FILE]
        try:
            tmp = p / f"{HEADER_FILE}.{os.getpid()}.tmp"
            created.append(tmp)
            tmp.write_text(json.dumps(self.header(), indent=1, default=_json_default))
            os.link(tmp, p / HEADER_FILE)  # exclusive: fails if another run made one
            tmp.unlink()
            created = [p / SIGNALS_FILE, p / HEADER_FILE]
            self._events_fh = open(p / EVENTS_FILE, "a", encoding="utf-8")
            created.append(p / EVENTS_FILE)
            # Room for the last words: freed on a full disk to record why the run stopped.
            reserve = p / RESERVE_FILE
            with open(reserve, "wb") as fh:
                fh.write(b"\0" * RESERVE_BYTES)
            self._reserve = reserve
        except BaseException as exc:
            self._abandon(created)
            if isinstance(exc, FileExistsError):
                raise taken from None
            if isinstance(exc, OSError):
                raise output_error(p, exc) from None
            raise

    def _abandon(self, created: list[Path]) -> None:
        """Undo a failed :meth:`_open`: close and remove what it created."""
        if self._fd is not None:
            os.close(self._fd)
            self._fd = None
        if self._events_fh is not None:
            try:
                self._events_fh.close()
            except OSError:
                pass
            self._events_fh = None
        for path in created:
            try:
                path.unlink()
            except OSError:
                pass

    def _write_failed(self, exc: OSError, lost: int) -> None:
        """A write failed (disk full): keep whole records, say why in the events, then raise.

        The signals file is truncated to its last whole record, the reserve file is deleted to
        make room, and a ``log_write_failed`` event records the reason and the records lost;
        the log stays loadable with every record written before the failure.

        Raises:
            OutputError: Always, naming the file and the reason.
        """
        from ..files import output_error

        err = output_error(self.path / SIGNALS_FILE if self.path else "log", exc)
        self.write_error = err.reason
        self._release_reserve()
        size = self._struct.size
        if self._fd is not None:
            try:
                os.ftruncate(self._fd, (self._bytes_written // size) * size)
            except OSError:
                pass
        whole = self._bytes_written // size
        rec = {
            "t": None, "step": whole, "name": "log_write_failed", "action": "stop",
            "detail": {"reason": err.reason, "file": SIGNALS_FILE, "records_kept": whole,
                       "records_lost": lost + (self.n_records - whole)},
        }
        self._events.append(rec)
        if self._events_fh is not None:
            try:
                self._events_fh.write(json.dumps(rec, default=_json_default) + "\n")
                self._events_fh.flush()
            except OSError:
                pass
        self.n_records = whole
        raise err

    def _release_reserve(self) -> None:
        reserve = getattr(self, "_reserve", None)
        if reserve is not None:
            self._reserve = None
            try:
                reserve.unlink()
            except OSError:
                pass

    def header(self) -> dict[str, Any]:
        """The header as a dict (what ``header.json`` holds)."""
        return {
            "format": LOG_FORMAT,
            "version": LOG_VERSION,
            "dtype": "<f8",
            "record_size": self._struct.size,
            "columns": self.columns,
            "units": self.units,
            "metadata": self.metadata,
        }

    # ------------------------------------------------------------------ records
    def append(self, values: Sequence[float]) -> None:
        """Append one record (``len(columns)`` floats); prefer ``push(pack(...))`` in hot code."""
        if len(values) != len(self.columns):
            raise ConfigurationError(
                "log.record", f"{len(values)} values", f"{len(self.columns)} values, one a column"
            )
        self._pending.append(self._struct.pack(*values))

    def push_records(self, records: Any, *, copy: bool = True) -> None:
        """Append many records at once: a float array of shape (n, ``len(columns)``).

        Args:
            records: The records, one row each.
            copy: Copy them now (``False``: the caller hands the array over and never writes
                to it again; an in-memory log then keeps it without copying).
        """
        n = len(records)
        if n == 0:
            return
        if records.shape[1] != len(self.columns):
            raise ConfigurationError(
                "log.record", f"{records.shape[1]} values", f"{len(self.columns)} values"
            )
        block = np.array(records, dtype="<f8", order="C", copy=True) if copy else (
            np.ascontiguousarray(records, dtype="<f8")
        )
        self._pending.append(block)
        self.n_records += n - 1  # flush counts the block as one entry

    def maybe_flush(self, now: float | None = None) -> bool:
        """Flush if ``flush_interval`` has passed since the last flush; returns whether it did.

        Args:
            now: Current ``time.perf_counter()`` [s], if the caller has it.
        """
        if now is None:
            now = time.perf_counter()
        if now - self._last_flush >= self.flush_interval:
            self.flush(now)
            return True
        return False

    def flush(self, now: float | None = None) -> None:
        """Write every pending record now (one write), and fsync if asked."""
        self._last_flush = time.perf_counter() if now is None else now
        if not self._pending:
            return
        if self._memory is not None:
            # in memory: records packed one by one are joined, blocks of records (arrays from
            # push_records) are kept as they are (no copy until to_runlog)
            self.n_records += len(self._pending)
            run: list[Any] = []
            for item in self._pending:
                if isinstance(item, bytes):
                    run.append(item)
                    continue
                if run:
                    self._memory.append(b"".join(run))
                    run = []
                self._memory.append(item)
            if run:
                self._memory.append(b"".join(run))
            self._pending.clear()
            return
        data = b"".join(self._pending)
        self.n_records += len(self._pending)
        self._pending.clear()
        if self.write_error is not None:  # the disk filled up before: records are dropped
            self.n_records -= len(data) // self._struct.size
            return
        if self._fd is None:
            raise ConfigurationError("log", str(self.path), "an open log (it was closed)")
        view = memoryview(data)
        try:
            while view:
                written = os.write(self._fd, view)
                self._bytes_written += written
                view = view[written:]
            if self.fsync:
                os.fsync(self._fd)
        except OSError as exc:
            self._write_failed(exc, 0)

    # ------------------------------------------------------------------ events
    def event(self, record: Mapping[str, Any]) -> None:
        """Record one event (a JSON-serialisable mapping), written and flushed at once."""
        rec = dict(record)
        self._events.append(rec)
        if self._events_fh is not None and self.write_error is None:
            try:
                self._events_fh.write(json.dumps(rec, default=_json_default) + "\n")
                self._events_fh.flush()
                if self.fsync:
                    os.fsync(self._events_fh.fileno())
            except OSError as exc:
                self._events.pop()
                self._write_failed(exc, 0)

    @property
    def events(self) -> list[dict[str, Any]]:
        """The events recorded so far."""
        return list(self._events)

    # ------------------------------------------------------------------ end
    def close(self, timing: Mapping[str, Any] | None = None) -> None:
        """Flush, write ``timing.json`` (if given) and close the files. Idempotent."""
        if self.closed:
            return
        try:
            self.flush()
        finally:
            self.closed = True
            self._release_reserve()
            if self._fd is not None:
                os.close(self._fd)
                self._fd = None
            if self._events_fh is not None:
                try:
                    self._events_fh.close()
                except OSError:
                    pass
                self._events_fh = None
        if timing is not None and self.path is not None:
            from ..files import atomic_write_text

            atomic_write_text(self.path / TIMING_FILE,
                              json.dumps(dict(timing), indent=1, default=_json_default))
        self._timing = dict(timing) if timing is not None else None

    def to_runlog(self) -> RunLog:
        """The records written so far as a :class:`RunLog` (reads the file for on-disk logs)."""
        self.flush()
        if self.path is not None:
            return load_log(self.path)
        data = _rows_end_to_end(self._memory or [])  # blocks of one table: no copy
        if data is None:
            parts = [np.frombuffer(x, dtype="<f8").ravel() for x in self._memory or []]
            data = np.concatenate(parts) if parts else np.zeros(0)  # one copy, writable
        return RunLog(
            columns=list(self.columns),
            data=data.reshape(-1, len(self.columns)),
            units=dict(self.units),
            metadata=dict(self.metadata),
            events=list(self._events),
            timing=getattr(self, "_timing", None),
            path=None,
        )

    def __enter__(self) -> LogWriter:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


def _rows_end_to_end(items: list[Any]) -> np.ndarray | None:
    """The records of ``items`` as one flat writable float64 view without a copy, if they are
    blocks of rows of one C-contiguous table laid end to end in order (the fused loop's
    in-memory table), else ``None``."""
    if not items or not all(isinstance(x, np.ndarray) for x in items):
        return None
    base = items[0].base
    if not (isinstance(base, np.ndarray) and base.dtype == np.float64
            and base.flags.c_contiguous and base.flags.writeable):
        return None
    at = items[0].ctypes.data
    for x in items:
        if x.base is not base or x.ctypes.data != at or not x.flags.c_contiguous:
            return None
        at += x.nbytes
    start = (items[0].ctypes.data - base.ctypes.data) // 8
    return base.reshape(-1)[start : start + (at - items[0].ctypes.data) // 8]


@dataclass
class RunLog:
    """A loaded run log: named columns of float64 samples, one row per control step.

    Attributes:
        columns: Column names in record order (see :mod:`cablehaptics.runtime.loop` for the
            standard ones: ``t``, ``p_x``, ..., ``tension_1``, ...).
        data: The records, shape (n_steps, n_columns) [units of each column].
        units: Unit of each column, by name.
        metadata: The run's description from the header.
        events: The events, in order (dicts with ``t``, ``step``, ``name``, ``action``,
            ``detail``).
        timing: The loop's timing statistics, or ``None`` if the run did not end cleanly.
        path: The log directory, or ``None`` for an in-memory log.
    """

    columns: list[str]
    data: NDArray[np.float64]
    units: dict[str, str] = field(default_factory=dict)
    metadata: dict[str, Any] = field(default_factory=dict)
    events: list[dict[str, Any]] = field(default_factory=list)
    timing: dict[str, Any] | None = None
    path: Path | None = None

    def __post_init__(self) -> None:
        self._index = {c: i for i, c in enumerate(self.columns)}

    def __len__(self) -> int:
        return int(self.data.shape[0])

    def __contains__(self, name: object) -> bool:
        return name in self._index

    def __getitem__(self, name: str) -> NDArray[np.float64]:
        """One column by name, shape (n_steps,)."""
        try:
            return self.data[:, self._index[name]]
        except KeyError:
            raise ConfigurationError(
                "column", name, f"one of the log's columns: {', '.join(self.columns)}"
            ) from None

    @property
    def time(self) -> NDArray[np.float64]:
        """Device time of each step, column ``t`` [s]."""
        return self["t"]

    @property
    def n_cables(self) -> int:
        """Number of cables m, from the ``length_i`` columns."""
        return sum(1 for c in self.columns if c.startswith("length_"))

    def vector(self, prefix: str) -> NDArray[np.float64]:
        """Columns ``prefix_x, prefix_y, prefix_z`` stacked, shape (n_steps, 3), base frame."""
        return np.column_stack([self[f"{prefix}_{a}"] for a in "xyz"])

    def per_cable(self, prefix: str) -> NDArray[np.float64]:
        """Columns ``prefix_1 .. prefix_m`` stacked, shape (n_steps, m).

        Raises:
            ConfigurationError: If there is no column ``prefix_1``.
        """
        names = []
        while f"{prefix}_{len(names) + 1}" in self._index:
            names.append(f"{prefix}_{len(names) + 1}")
        if not names:
            raise ConfigurationError(
                "column", f"{prefix}_1", f"one of the log's columns: {', '.join(self.columns)}"
            )
        return np.column_stack([self[n] for n in names])

    def to_numpy(self) -> NDArray[np.float64]:
        """The records as a plain 2-D array, shape (n_steps, n_columns) (a copy)."""
        return self.data.copy()

    def to_structured(self) -> np.ndarray:
        """The records as a numpy structured array with one float64 field per column."""
        dtype = np.dtype([(c, "<f8") for c in self.columns])
        return np.ascontiguousarray(self.data).view(dtype).reshape(-1).copy()

    def to_dataframe(self) -> Any:
        """The records as a pandas DataFrame (pandas is optional; imported here).

        Raises:
            ConfigurationError: If pandas is not installed.
        """
        try:
            import pandas as pd
        except ImportError as exc:  # pragma: no cover - pandas is installed in the test env
            raise ConfigurationError(
                "pandas", None, "pandas installed (pip install pandas)"
            ) from exc
        return pd.DataFrame(self.data, columns=self.columns)

    def events_named(self, name: str) -> list[dict[str, Any]]:
        """The events called ``name``, in order."""
        return [e for e in self.events if e.get("name") == name]


def load_log(path: str | Path) -> RunLog:
    """Load a run log directory written by :class:`LogWriter`, complete or cut short by a crash.

    A partial last record (from a kill during a write) is ignored, and so is a partial last line
    of the events file.

    Raises:
        ConfigurationError: If the directory or its header is missing or malformed.
    """
    root = Path(path)
    header_path = root / HEADER_FILE
    if not header_path.is_file():
        raise ConfigurationError("log", str(root), f"a log directory holding {HEADER_FILE}")
    try:
        header = json.loads(header_path.read_text())
    except json.JSONDecodeError as exc:
        raise ConfigurationError("log.header", str(header_path), f"valid JSON ({exc})") from exc
    if not isinstance(header, dict) or header.get("format") != LOG_FORMAT:
        raise ConfigurationError(
            "log.header.format", header.get("format") if isinstance(header, dict) else header,
            f"{LOG_FORMAT!r}",
        )
    if header.get("version") != LOG_VERSION:
        raise ConfigurationError("log.header.version", header.get("version"), f"{LOG_VERSION}")
    columns = header.get("columns")
    if not isinstance(columns, list) or not columns:
        raise ConfigurationError("log.header.columns", columns, "a list of column names")
    n = len(columns)
    record_size = 8 * n
    if header.get("record_size") != record_size:
        raise ConfigurationError(
            "log.header.record_size", header.get("record_size"), f"{record_size} (8 * columns)"
        )
    signals = root / SIGNALS_FILE
    raw = signals.read_bytes() if signals.is_file() else b""
    whole = len(raw) // record_size
    data = np.frombuffer(raw, dtype="<f8", count=whole * n).reshape(whole, n).copy()
    events = _read_events(root / EVENTS_FILE)
    timing = None
    timing_path = root / TIMING_FILE
    if timing_path.is_file():
        try:
            timing = json.loads(timing_path.read_text())
        except json.JSONDecodeError:
            timing = None
    return RunLog(
        columns=list(columns),
        data=data,
        units=dict(header.get("units") or {}),
        metadata=dict(header.get("metadata") or {}),
        events=events,
        timing=timing,
        path=root,
    )


def _read_events(path: Path) -> list[dict[str, Any]]:
    if not path.is_file():
        return []
    events = []
    for line in path.read_text(encoding="utf-8").splitlines():
        if not line.strip():
            continue
        try:
            events.append(json.loads(line))
        except json.JSONDecodeError:
            break  # a partial last line from a crash
    return events


def export_csv(
    log: RunLog | str | Path,
    path: str | Path,
    *,
    columns: Iterable[str] | None = None,
) -> Path:
    """Write a log as CSV: a header row of column names, then one row per step.

    Args:
        log: A :class:`RunLog` or a log directory.
        path: The CSV file to write.
        columns: The columns to write (default: all, in record order).

    Returns:
        The path written.

    Raises:
        ConfigurationError: If a requested column does not exist.
    """
    run = log if isinstance(log, RunLog) else load_log(log)
    names = list(run.columns if columns is None else columns)
    idx = []
    for name in names:
        if name not in run:
            raise ConfigurationError(
                "columns", name, f"one of the log's columns: {', '.join(run.columns)}"
            )
        idx.append(run.columns.index(name))
    from ..files import atomic_write, output_error

    out = Path(path)
    if out.is_dir():
        raise ConfigurationError("--csv", str(out), "a file path (it names a directory)")
    try:
        out.parent.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise output_error(out.parent, exc) from None
    block = run.data[:, idx]
    with atomic_write(out, "w", newline="") as fh:
        csv.writer(fh).writerow(names)
        # %.17g round-trips every float64 exactly; NaN is written as "nan".
        np.savetxt(fh, block, fmt="%.17g", delimiter=",")
    return out


def _json_default(obj: Any) -> Any:
    if isinstance(obj, np.ndarray):
        return obj.tolist()
    if isinstance(obj, np.generic):
        return obj.item()
    if isinstance(obj, Path):
        return str(obj)
    return repr(obj)
