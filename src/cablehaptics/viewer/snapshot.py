"""The shared-memory channel between the control loop and the viewer process.

One block of shared memory (:mod:`multiprocessing.shared_memory`), viewed as float64 slots,
holds two seqlocked regions:

- the **snapshot** (loop -> viewer): the loop's last log record (the run log's columns, in
  order) and a few extra values (the hand's raw and smoothed target, whether the loop is paused,
  the write count and wall time);
- the **control** block (viewer -> loop): the hand's target [m] (base frame) and the operator's
  requests, as counters the reader compares with the last value it acted on (pause, reset,
  parameter changes, fault injection, stop).

Each region has its own sequence counter (a seqlock): the writer makes it odd, writes, then makes
it even again; a reader copies the region between two reads of the counter and retries if the
counter was odd or changed, so it never returns a half-written region. The writer never waits
for a reader (the loop's cost is one memoryview copy and a few float stores, no lock, no
syscall). The counter is a float64 slot (exact up to 2**53 writes): aligned 8-byte stores are
single stores on x86-64 and AArch64, and the stores and loads of one thread stay in program order
on x86-64 (TSO); on weakly ordered CPUs the bytecode boundaries are not a memory barrier, which
this module does not claim to handle.

The header also carries the viewer's process id, its HTTP port once it listens, and its ready
state, so the parent can wait for it.
"""

from __future__ import annotations

import struct
import time
from collections.abc import Sequence
from multiprocessing import shared_memory
from typing import Any

import numpy as np

from ..errors import ConfigurationError

__all__ = [
    "CONTROL_FIELDS",
    "EXTRA_FIELDS",
    "FEEDFORWARD_MODES",
    "SnapshotChannel",
]

_MAGIC = 0x43484E56  # "CHNV"
_VERSION = 1

# header slots
_H_MAGIC, _H_VERSION, _H_NCOLS, _H_SNAP_SEQ, _H_CTRL_SEQ = 0, 1, 2, 3, 4
_H_VIEWER_PID, _H_PORT, _H_READY, _H_FRAMES = 5, 6, 7, 8
_HEADER = 16

#: Extra values after the log record in the snapshot, in order.
EXTRA_FIELDS = (
    "writes",        # number of snapshots written so far
    "wall_time",     # time.time() of the write [s]
    "target_x", "target_y", "target_z",      # the target the viewer asked for [m]
    "hand_x", "hand_y", "hand_z",            # the smoothed target the hand follows [m]
    "paused",        # 1 while the loop is paused by the viewer
    "stiffness",     # the scene's contact stiffness in use [N/m]
    "damping",       # the admittance's free-space damping in use [N s/m]
    "mass",          # the admittance's virtual mass in use [kg]
    "feedforward",   # index into FEEDFORWARD_MODES
    "applied_requests",  # the control block's request counter last acted on
)
_EXTRA = len(EXTRA_FIELDS)

#: Slots of the control block (viewer -> loop), in order.
CONTROL_FIELDS = (
    "target_x", "target_y", "target_z",  # the hand's target, base frame [m]
    "target_set",   # 1 once a target was given (else the hand holds its start pose)
    "paused",       # 1: the loop should hold (simulated devices only)
    "requests",     # incremented with every request below
    "reset",        # counter: reset to home
    "params",       # counter: new parameters below
    "stiffness", "damping", "mass", "feedforward",
    "fault",        # counter: inject the fault below
    "fault_kind",   # index into simulation.FAULTS
    "fault_cable",  # 0-based cable index
    "fault_size",   # encoder jump [m]
    "fault_duration",  # sensor-fault duration [s] (0: until the end)
    "stop",         # counter: stop the run
)
_CTRL = len(CONTROL_FIELDS)
_C = {name: i for i, name in enumerate(CONTROL_FIELDS)}
_E = {name: i for i, name in enumerate(EXTRA_FIELDS)}

#: Feed-forward modes the viewer offers, by index; the first is the controller's default.
FEEDFORWARD_MODES = ("full", "none", "static+inertial", "static")


class SnapshotChannel:
    """The shared block: create it in the loop's process, attach to it in the viewer's.

    Args:
        n_columns: Number of log columns in a snapshot (required to create).
        name: Name of an existing block to attach to (``None``: create a new one).

    Raises:
        ConfigurationError: If the named block is not a cablehaptics snapshot block.
    """

    def __init__(self, n_columns: int | None = None, *, name: str | None = None) -> None:
        if name is None:
            if not isinstance(n_columns, int) or n_columns < 1:
                raise ConfigurationError("n_columns", n_columns, "a positive integer")
            size = 8 * (_HEADER + n_columns + _EXTRA + _CTRL)
            self._shm = shared_memory.SharedMemory(create=True, size=size)
            _CREATED.add(self._shm.name)
            self.owner = True
            a = np.ndarray((size // 8,), dtype=np.float64, buffer=self._shm.buf)
            a[:] = 0.0
            a[_H_MAGIC] = _MAGIC
            a[_H_VERSION] = _VERSION
            a[_H_NCOLS] = n_columns
            a[_HEADER + n_columns + _E["feedforward"]] = 0.0
            a[_HEADER + n_columns + _EXTRA + _C["paused"]] = 0.0
        else:
            try:
                self._shm = shared_memory.SharedMemory(name=name)
            except FileNotFoundError as exc:
                raise ConfigurationError("shared memory", name, "an existing snapshot block") \
                    from exc
            _untrack(self._shm)
            self.owner = False
            a = np.ndarray((self._shm.size // 8,), dtype=np.float64, buffer=self._shm.buf)
            if a[_H_MAGIC] != _MAGIC or a[_H_VERSION] != _VERSION:
                raise ConfigurationError("shared memory", name, "a cablehaptics snapshot block")
            n_columns = int(a[_H_NCOLS])
        self.n_columns = int(n_columns)
        self._a = a
        self._rec0 = _HEADER
        self._ext0 = _HEADER + self.n_columns
        self._ctl0 = self._ext0 + _EXTRA
        # the record region as bytes, for one memoryview copy of a packed log record
        self._rec_bytes = self._shm.buf[8 * _HEADER : 8 * (_HEADER + self.n_columns)]
        # the hot paths use a float64 memoryview and precompiled structs (no numpy per call)
        self._d = self._shm.buf.cast("d")
        self._extras = struct.Struct(f"<{_EXTRA}d")
        self._ctrl = struct.Struct(f"<{_CTRL}d")
        self._writes = 0

    @property
    def name(self) -> str:
        """The shared block's name (what :class:`SnapshotChannel` attaches to)."""
        return self._shm.name

    # ------------------------------------------------------------------ header
    def set_viewer(self, pid: int, port: int, ready: int = 1) -> None:
        """Viewer side: announce the viewer's pid and port (ready 1, or -1 for a failure)."""
        a = self._a
        a[_H_VIEWER_PID] = pid
        a[_H_PORT] = port
        a[_H_READY] = ready

    def set_frames(self, frames: int) -> None:
        """Viewer side: the number of frames rendered so far."""
        self._a[_H_FRAMES] = frames

    def frames(self) -> int:
        """Frames the viewer has rendered so far (its update rate, counted server-side)."""
        return int(self._a[_H_FRAMES])

    def viewer(self) -> tuple[int, int, int]:
        """``(pid, port, ready)`` of the viewer (0s before it announced itself)."""
        a = self._a
        return int(a[_H_VIEWER_PID]), int(a[_H_PORT]), int(a[_H_READY])

    # ------------------------------------------------------------------ snapshot (loop -> viewer)
    def write_record(self, record: bytes | memoryview, extras: Sequence[float]) -> None:
        """Loop side: publish one packed log record (``8 n_columns`` bytes of float64) and the
        :data:`EXTRA_FIELDS` values after ``writes`` and ``wall_time`` (``len(EXTRA_FIELDS) - 2``
        floats). Never blocks."""
        d = self._d
        seq = d[_H_SNAP_SEQ] + 1.0
        d[_H_SNAP_SEQ] = seq  # odd: writing
        self._rec_bytes[:] = record
        self._writes += 1
        self._extras.pack_into(self._shm.buf, 8 * self._ext0, self._writes, time.time(), *extras)
        d[_H_SNAP_SEQ] = seq + 1.0  # even: done

    def write_values(self, values: Sequence[float], extras: Sequence[float]) -> None:
        """Like :meth:`write_record`, from the column values instead of packed bytes."""
        a = self._a
        seq = a[_H_SNAP_SEQ] + 1.0
        a[_H_SNAP_SEQ] = seq
        a[self._rec0 : self._ext0] = values
        self._writes += 1
        e = self._ext0
        a[e] = self._writes
        a[e + 1] = time.time()
        a[e + 2 : e + _EXTRA] = extras
        a[_H_SNAP_SEQ] = seq + 1.0

    def read_snapshot(self, tries: int = 1000) -> tuple[np.ndarray, dict[str, float]] | None:
        """Viewer side: a consistent copy of the last snapshot: ``(record, extras)`` (the record
        as a float64 array in log-column order, the extras by name), or ``None`` before the first
        write or if the writer kept writing through ``tries`` attempts."""
        a = self._a
        lo, hi = self._rec0, self._ctl0
        for _ in range(tries):
            s1 = a[_H_SNAP_SEQ]
            if s1 % 2.0:
                time.sleep(0)
                continue
            data = a[lo:hi].copy()
            if a[_H_SNAP_SEQ] == s1:
                if s1 == 0.0:
                    return None
                rec = data[: self.n_columns]
                ext = data[self.n_columns :]
                return rec, dict(zip(EXTRA_FIELDS, ext.tolist(), strict=True))
        return None

    # ------------------------------------------------------------------ control (viewer -> loop)
    def write_control(self, **values: float) -> None:
        """Viewer side: set control slots by name (:data:`CONTROL_FIELDS`); a name ending in a
        counter (``reset``, ``params``, ``fault``, ``stop``) is incremented by the value given,
        and every call with one of them increments ``requests``. Callers in several threads must
        hold one lock around it (a seqlock has one writer)."""
        a = self._a
        c = self._ctl0
        seq = a[_H_CTRL_SEQ] + 1.0
        a[_H_CTRL_SEQ] = seq
        bump = False
        for key, value in values.items():
            if key not in _C:
                a[_H_CTRL_SEQ] = seq + 1.0
                raise ConfigurationError("control", key, f"one of {list(CONTROL_FIELDS)}")
            if key in ("reset", "params", "fault", "stop"):
                a[c + _C[key]] += float(value)
                bump = True
            else:
                a[c + _C[key]] = float(value)
        if bump:
            a[c + _C["requests"]] += 1.0
        a[_H_CTRL_SEQ] = seq + 1.0

    def read_control(self, tries: int = 3) -> tuple[float, ...] | None:
        """Loop side: a consistent copy of the control block (floats in
        :data:`CONTROL_FIELDS` order), or ``None`` if it was being written in ``tries`` attempts
        (the loop then simply tries again next time)."""
        d = self._d
        unpack = self._ctrl.unpack_from
        buf = self._shm.buf
        off = 8 * self._ctl0
        for _ in range(tries):
            s1 = d[_H_CTRL_SEQ]
            if s1 % 2.0:
                continue
            data = unpack(buf, off)
            if d[_H_CTRL_SEQ] == s1:
                return data
        return None

    def control(self) -> dict[str, float]:
        """The control block by name (a consistent copy; waits while it is being written)."""
        for _ in range(100000):
            data = self.read_control()
            if data is not None:
                return dict(zip(CONTROL_FIELDS, data, strict=True))
        raise ConfigurationError("control", "busy", "a control block not written forever")

    # ------------------------------------------------------------------ lifetime
    def close(self) -> None:
        """Detach (and, in the process that created it, remove the block)."""
        self._rec_bytes.release()
        self._d.release()
        self._a = None  # type: ignore[assignment]
        try:
            self._shm.close()
        except BufferError:
            pass
        if self.owner:
            try:
                self._shm.unlink()
            except FileNotFoundError:
                pass

    def __enter__(self) -> SnapshotChannel:
        return self

    def __exit__(self, *exc: Any) -> None:
        self.close()


def control_index(name: str) -> int:
    """Index of a control slot in :meth:`SnapshotChannel.read_control`'s array."""
    return _C[name]


def extra_index(name: str) -> int:
    """Index of an extra value among the snapshot's extras."""
    return _E[name]


#: Names of the blocks this process created (their registration stays with the tracker).
_CREATED: set[str] = set()


def _untrack(shm: shared_memory.SharedMemory) -> None:
    """Stop this process's resource tracker from unlinking a block it only attached to
    (Python < 3.13 registers attached blocks too, and would remove the block at exit)."""
    if shm.name in _CREATED:
        return
    try:
        from multiprocessing import resource_tracker

        resource_tracker.unregister(shm._name, "shared_memory")  # type: ignore[attr-defined]
    except (ImportError, AttributeError, KeyError):
        pass
