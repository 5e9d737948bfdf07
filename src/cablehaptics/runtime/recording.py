"""The log writer a loop records into (:func:`open_writer`) and the preallocated blocks its
records are packed into (:class:`RecordBlocks`)."""

from __future__ import annotations

import struct
import sys
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from ..errors import ConfigurationError
from .log import LogWriter

__all__ = ["RecordBlocks", "loop_metadata", "open_writer"]

#: Records per preallocated block of :class:`RecordBlocks`.
BLOCK_RECORDS = 1024
#: Largest in-memory table :class:`RecordBlocks` allocates at the start [bytes] (a longer run
#: packs into separate blocks).
_TABLE_BYTES = 1 << 30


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


class RecordBlocks:
    """Preallocated float64 blocks that a loop packs its records into, handed to a
    :class:`LogWriter` as arrays (``push_records(..., copy=False)``).

    The per-period record is one ``struct.pack_into`` at a byte offset of the current block
    (:attr:`block`, :attr:`pack_into`, :attr:`size`, :attr:`end`): no ``bytes`` object is made
    and no list grows per period. The rows packed since the last hand-over go to the writer
    with :meth:`hand_over` (before each flush, and before the writer is closed, so that a failure
    loses no record already packed) and when a block is full (:meth:`next_block`); a row once
    handed over is never written again (the writer may keep the array itself).

    For an in-memory writer, given the number of records the run will make (``records``), the
    blocks are consecutive rows of one table allocated at the start (its pages are touched only
    as rows are packed): the writer's rows then lie end to end, so that its
    :meth:`~LogWriter.to_runlog` is that table without a copy (instead of concatenating the
    blocks at the end: twice the memory and a copy of every record).

    Args:
        writer: The log writer (``len(writer.columns)`` floats a record, little-endian).
        block_records: Records per block.
        records: The most records the run will pack, or ``None`` (separate blocks).
    """

    def __init__(
        self, writer: LogWriter, block_records: int = BLOCK_RECORDS, records: int | None = None
    ) -> None:
        n = len(writer.columns)
        self._writer = writer
        self._table: np.ndarray | None = None
        self._next_row = 0
        if records is not None and writer.path is None:
            rows = -(-max(1, records) // block_records) * block_records  # whole blocks
            if rows * n * 8 <= _TABLE_BYTES:
                self._table = np.empty((rows, n), dtype="<f8")
        # The log is little-endian float64; on a little-endian machine the native format packs
        # the same bytes with a plain copy per value (the standard "<" one converts each).
        self._struct = struct.Struct(f"{n}d" if sys.byteorder == "little" else f"<{n}d")
        #: ``pack_into(block, offset, *values)``: one record at a byte offset.
        self.pack_into = self._struct.pack_into
        #: Bytes per record.
        self.size = self._struct.size
        self._rows = block_records
        #: Byte offset just past the current block's last record.
        self.end = self.size * block_records
        self.block = self._new_block()
        self._start = 0  # byte offset of the first row not yet handed over

    def _new_block(self) -> np.ndarray:
        table = self._table
        if table is not None and self._next_row < len(table):
            row = self._next_row
            self._next_row = row + self._rows
            return table[row : row + self._rows]
        return np.empty((self._rows, len(self._writer.columns)), dtype="<f8")

    def hand_over(self, offset: int) -> None:
        """Give the writer the rows packed since the last hand-over, up to byte ``offset``."""
        start = self._start
        if offset > start:
            size = self.size
            self._writer.push_records(self.block[start // size : offset // size], copy=False)
            self._start = offset

    def next_block(self, offset: int) -> tuple[np.ndarray, int]:
        """Hand over the rest of a full block (up to ``offset`` = :attr:`end`) and start a new
        one; returns it and the offset 0."""
        self.hand_over(offset)
        self.block = self._new_block()
        self._start = 0
        return self.block, 0

    def record(self, offset: int) -> bytes:
        """The packed record that starts at byte ``offset`` of the current block."""
        return memoryview(self.block).cast("B")[offset : offset + self.size].tobytes()
