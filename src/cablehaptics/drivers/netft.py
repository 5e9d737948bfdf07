"""ATI Net F/T force/torque sensor over RDT (Raw Data Transfer) on UDP.

No maintained Python library speaks RDT, so this module is the client, written from the protocol:

- The client sends 8-byte requests to UDP port 49152 (:data:`RDT_PORT`), big-endian ``>HHI``:
  ``command_header`` = 0x1234, ``command`` and ``sample_count``. Commands:
  :data:`CMD_STOP_STREAMING` (0), :data:`CMD_START_STREAMING` (2, ``sample_count`` 0 = stream
  until stopped) and :data:`CMD_SET_SOFTWARE_BIAS` (0x42, the sensor tares itself).
- The sensor answers each start request by streaming 36-byte records to the requester's address
  and port, big-endian ``>IIIiiiiii``: ``rdt_sequence`` (u32, +1 per datagram sent, wraps at
  2^32), ``ft_sequence`` (u32, +1 per internal sample), ``status`` (u32, 0 = healthy), then
  Fx Fy Fz Tx Ty Tz in counts (i32), in the SENSOR frame. Counts become SI units through the
  sensor's own calibration, ``counts_per_force`` [counts/N] and ``counts_per_torque``
  [counts/(N m)] from the configuration (they differ per transducer).

:class:`NetFtSensor` keeps a background receiver thread that parses every datagram and keeps
only the newest record (or, after :meth:`NetFtSensor.receive_in_caller`, as the hardware device
does in lock-step with the emulator, takes them in the caller's thread inside its reads and
waits). From ``rdt_sequence`` it counts lost datagrams (gaps) and out-of-order
ones (late or duplicated; a late datagram that fills a counted gap is taken back from ``lost``),
modulo 2^32. A late datagram never replaces a newer record. Datagrams that are not exactly 36
bytes, or come from another address than the configured sensor, are counted as ``bad`` and never
produce a reading. :meth:`NetFtSensor.read` converts the newest record (cost: a few
microseconds, see :func:`measure_decode_cost`):

    f_user = R (f_raw - f_offset) - w,      w = (0, 0, -handle_mass g)        (base frame)
    t_user = R (t_raw - t_offset) - (R c) x w

with R the sensor -> base rotation, c the handle's centre of mass in the sensor frame [m] and
g = 9.81 m/s^2 (gravity is -z in the base frame, as in ``docs/ARCHITECTURE.md``). The offsets
are taken by :meth:`NetFtSensor.bias` with the handle free: by default (``bias_mode =
"client"``) the client averages ``bias_samples`` records and sets the offset to that mean minus
the handle's expected weight load R^T w (so the weight is not removed twice); with ``bias_mode =
"sensor"`` it sends command 0x42, the sensor zeroes its own output and the client's offset is
just -R^T w.

Faults, reported in :class:`~cablehaptics.drivers.base.WrenchReading.fault` (the safety
supervisor sees them through HardwareDevice), in this priority:

- ``"stale"``: no record arrived for ``stale_time`` [s], or ``ft_sequence`` did not advance for
  ``stale_time`` while records kept arriving (a frozen sensor), or no record yet;
- ``"status"``: the record's status word is non-zero (``WrenchReading.status`` has it);
- ``"saturated"``: a raw force axis (sensor frame, before tare) has
  ``|F| >= force_limit`` [N], or a raw torque axis ``|T| >= torque_limit`` [N m].

The socket is connected to the configured host and port (the kernel then delivers only its
datagrams), and bound to ``local_host`` when one is configured (by default it takes the source
address of the route to the sensor: 127.0.0.1 for an emulator on loopback).
"""

from __future__ import annotations

import math
import select
import socket
import struct
import threading
import time
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any, NamedTuple

from ..config import Table
from ..errors import (
    ConfigurationError,
    DriverInitializationError,
    DriverIOError,
    DriverTimeoutError,
)
from .base import ForceSensorDriver, WrenchReading

__all__ = [
    "CMD_SET_SOFTWARE_BIAS",
    "CMD_START_STREAMING",
    "CMD_STOP_STREAMING",
    "GRAVITY",
    "RDT_HEADER",
    "RDT_PORT",
    "RECORD",
    "RECORD_SIZE",
    "REQUEST",
    "REQUEST_SIZE",
    "NetFtConfig",
    "NetFtSensor",
    "RdtPacketError",
    "RdtRecord",
    "decode_record",
    "decode_request",
    "encode_record",
    "encode_request",
    "measure_decode_cost",
    "sequence_delta",
]

#: The RDT UDP port of the Net F/T.
RDT_PORT = 49152
#: ``command_header`` of every RDT request.
RDT_HEADER = 0x1234
#: RDT commands.
CMD_STOP_STREAMING = 0x0000
CMD_START_STREAMING = 0x0002
CMD_SET_SOFTWARE_BIAS = 0x0042
#: Request layout: command_header, command, sample_count (big-endian).
REQUEST = struct.Struct(">HHI")
REQUEST_SIZE = REQUEST.size  # 8
#: Record layout: rdt_sequence, ft_sequence, status, Fx, Fy, Fz, Tx, Ty, Tz (big-endian).
RECORD = struct.Struct(">IIIiiiiii")
RECORD_SIZE = RECORD.size  # 36
#: Gravity [m/s^2], -z in the base frame (the value the control and plant modules use).
GRAVITY = 9.81

_U32 = 1 << 32
_I32_MIN, _I32_MAX = -(1 << 31), (1 << 31) - 1
_KNOWN_COMMANDS = (CMD_STOP_STREAMING, CMD_START_STREAMING, CMD_SET_SOFTWARE_BIAS)
_MISSING_WINDOW = 4096  # gaps remembered for late arrivals


class RdtPacketError(DriverIOError):
    """An RDT datagram is malformed (wrong length, wrong header, unknown command)."""

    def __init__(self, message: str, *, expected: str, address: str | None = None) -> None:
        super().__init__(message, device="netft", address=address, expected=expected)


class RdtRecord(NamedTuple):
    """One decoded RDT record (raw, in counts, SENSOR frame)."""

    rdt_sequence: int
    ft_sequence: int
    status: int
    fx: int
    fy: int
    fz: int
    tx: int
    ty: int
    tz: int


def encode_request(command: int, sample_count: int = 0) -> bytes:
    """The 8-byte RDT request ``>HHI`` (header 0x1234, command, sample_count; 0 = infinite).

    Raises:
        RdtPacketError: ``command`` is not 0, 2 or 0x42, or ``sample_count`` is not a u32.
    """
    if command not in _KNOWN_COMMANDS:
        raise RdtPacketError(f"unknown RDT command {command!r}", expected="0, 2 or 0x42")
    if not 0 <= sample_count < _U32:
        raise RdtPacketError(f"sample_count {sample_count!r}", expected="0 <= count < 2**32")
    return REQUEST.pack(RDT_HEADER, command, sample_count)


def decode_request(data: bytes) -> tuple[int, int]:
    """``(command, sample_count)`` of an RDT request (the sensor's side of the protocol).

    Raises:
        RdtPacketError: Not 8 bytes, a header other than 0x1234, or an unknown command.
    """
    if len(data) != REQUEST_SIZE:
        raise RdtPacketError(f"request of {len(data)} bytes", expected=f"{REQUEST_SIZE} bytes")
    header, command, count = REQUEST.unpack(data)
    if header != RDT_HEADER:
        raise RdtPacketError(f"request header 0x{header:04X}", expected="header 0x1234")
    if command not in _KNOWN_COMMANDS:
        raise RdtPacketError(f"unknown command 0x{command:04X}", expected="0, 2 or 0x42")
    return command, count


def encode_record(record: RdtRecord | tuple) -> bytes:
    """The 36-byte RDT record of ``record`` (sequences and status u32, counts i32).

    Raises:
        RdtPacketError: A field out of its integer range.
    """
    try:
        return RECORD.pack(*record)
    except (struct.error, TypeError) as exc:
        raise RdtPacketError(f"record {tuple(record)!r} not encodable ({exc})",
                             expected="3 u32 and 6 i32 fields") from None


def decode_record(data: bytes) -> RdtRecord:
    """Decode one 36-byte RDT record.

    Raises:
        RdtPacketError: ``data`` is not exactly 36 bytes (truncated or oversized datagram).
    """
    if len(data) != RECORD_SIZE:
        raise RdtPacketError(f"datagram of {len(data)} bytes", expected=f"{RECORD_SIZE} bytes")
    return RdtRecord._make(RECORD.unpack(data))


def sequence_delta(new: int, old: int) -> int:
    """Signed difference ``new - old`` of two u32 sequence numbers, modulo 2^32, in
    [-2^31, 2^31) (so 0 follows 0xFFFFFFFF with a delta of +1)."""
    d = (new - old) % _U32
    return d - _U32 if d >= (1 << 31) else d


# --------------------------------------------------------------------------------------------
# configuration


@dataclass(frozen=True, slots=True)
class NetFtConfig:
    """The ``[hardware.sensor]`` table for ``type = "netft"``.

    Attributes:
        host: The sensor's address (IPv4 dotted quad or name; 127.0.0.1 for the emulator).
        port: Its RDT UDP port (49152 on a real sensor).
        counts_per_force: Counts per newton [1/N] (the sensor's calibration, e.g. 1e6).
        counts_per_torque: Counts per newton metre [1/(N m)].
        rotation: 3x3 rotation from the sensor frame to the base frame, rows (v_base = R v_s).
        handle_mass: Mass below the sensor whose weight is compensated [kg].
        handle_com: Centre of mass of that mass in the sensor frame [m] (torque compensation).
        stale_time: A reading older than this (or an ``ft_sequence`` unchanged this long) is
            stale [s].
        force_limit: A raw force axis with ``|F| >= force_limit`` is saturated [N].
        torque_limit: A raw torque axis with ``|T| >= torque_limit`` is saturated [N m]
            (``inf``: not checked).
        bias_samples: Records averaged by a client-side tare.
        bias_mode: ``"client"`` (average ``bias_samples`` records) or ``"sensor"`` (command
            0x42, the sensor tares itself).
        connect_timeout: Time allowed for the first record after the start request, and for a
            tare [s].
        local_host: Local address to bind, or ``None`` for the route's source address.
        source: The file the configuration came from, for messages.
    """

    host: str = "127.0.0.1"
    port: int = RDT_PORT
    counts_per_force: float = 1_000_000.0
    counts_per_torque: float = 1_000_000.0
    rotation: tuple[tuple[float, float, float], ...] = ((1.0, 0.0, 0.0), (0.0, 1.0, 0.0),
                                                       (0.0, 0.0, 1.0))
    handle_mass: float = 0.0
    handle_com: tuple[float, float, float] = (0.0, 0.0, 0.0)
    stale_time: float = 0.005
    force_limit: float = 100.0
    torque_limit: float = math.inf
    bias_samples: int = 100
    bias_mode: str = "client"
    connect_timeout: float = 1.0
    local_host: str | None = None
    source: str | None = None

    def __post_init__(self) -> None:
        src = self.source
        if not isinstance(self.host, str) or not self.host:
            raise ConfigurationError("hardware.sensor.host", self.host, "a host name or address",
                                     source=src)
        if isinstance(self.port, bool) or not isinstance(self.port, int) or not (
            0 <= self.port <= 65535
        ):
            raise ConfigurationError("hardware.sensor.port", self.port, "a UDP port 0..65535",
                                     source=src)
        for key in ("counts_per_force", "counts_per_torque", "stale_time", "force_limit",
                    "torque_limit", "connect_timeout"):
            v = getattr(self, key)
            if not isinstance(v, (int, float)) or isinstance(v, bool) or math.isnan(v) or v <= 0:
                raise ConfigurationError(f"hardware.sensor.{key}", v, "a number > 0", source=src)
        for key in ("counts_per_force", "counts_per_torque", "stale_time", "connect_timeout"):
            if math.isinf(getattr(self, key)):
                raise ConfigurationError(f"hardware.sensor.{key}", getattr(self, key),
                                         "a finite number > 0", source=src)
        if not (math.isfinite(self.handle_mass) and self.handle_mass >= 0):
            raise ConfigurationError("hardware.sensor.handle_mass", self.handle_mass,
                                     "a finite number >= 0 [kg]", source=src)
        if self.bias_mode not in ("client", "sensor"):
            raise ConfigurationError("hardware.sensor.bias_mode", self.bias_mode,
                                     "one of ['client', 'sensor']", source=src)
        if isinstance(self.bias_samples, bool) or not isinstance(self.bias_samples, int) or (
            self.bias_samples < 1
        ):
            raise ConfigurationError("hardware.sensor.bias_samples", self.bias_samples,
                                     "an integer >= 1", source=src)
        r = self.rotation
        if len(r) != 3 or any(len(row) != 3 for row in r):
            raise ConfigurationError("hardware.sensor.rotation", r, "a 3x3 rotation matrix",
                                     source=src)
        for i in range(3):
            for j in range(3):
                dot = sum(r[i][k] * r[j][k] for k in range(3))
                if abs(dot - (1.0 if i == j else 0.0)) > 1e-6:
                    raise ConfigurationError(
                        "hardware.sensor.rotation", [list(row) for row in r],
                        "an orthonormal 3x3 matrix (R R^T = I within 1e-6)", source=src)
        if _det3(r) < 0:
            raise ConfigurationError("hardware.sensor.rotation", [list(row) for row in r],
                                     "a proper rotation (determinant +1), not a reflection",
                                     source=src)

    @classmethod
    def from_table(cls, table: Table | Mapping[str, Any]) -> NetFtConfig:
        """Parse ``[hardware.sensor]``; unknown keys are rejected.

        Raises:
            ConfigurationError: Naming the file, the field, the value and what was expected.
        """
        if not isinstance(table, Table):
            table = Table(table, "hardware.sensor")
        kind = table.string("type", "netft")
        if kind != "netft":
            raise table.error("type", kind, '"netft" for this driver')
        d = cls()
        rotation = table.matrix("rotation", [list(row) for row in d.rotation], columns=3)
        if len(rotation) != 3:
            raise table.error("rotation", rotation, "3 rows of 3 numbers")
        port = table.integer("port", d.port, minimum=0)
        local = table.raw("local_host", None)
        if local is not None and not isinstance(local, str):
            raise table.error("local_host", local, "a local address string")
        cfg = dict(
            host=table.string("host", d.host),
            port=port,
            counts_per_force=table.number("counts_per_force", d.counts_per_force,
                                          unit="counts/N", minimum=0, exclusive_minimum=True),
            counts_per_torque=table.number("counts_per_torque", d.counts_per_torque,
                                           unit="counts/(N m)", minimum=0,
                                           exclusive_minimum=True),
            rotation=tuple(tuple(row) for row in rotation),
            handle_mass=table.number("handle_mass", d.handle_mass, unit="kg", minimum=0),
            handle_com=table.vector("handle_com", d.handle_com, unit="m"),
            stale_time=table.number("stale_time", d.stale_time, unit="s", minimum=0,
                                    exclusive_minimum=True),
            force_limit=table.number("force_limit", d.force_limit, unit="N", minimum=0,
                                     exclusive_minimum=True),
            torque_limit=_limit(table, "torque_limit"),
            bias_samples=table.integer("bias_samples", d.bias_samples, minimum=1),
            bias_mode=table.string("bias_mode", d.bias_mode, choices=("client", "sensor")),
            connect_timeout=table.number("connect_timeout", d.connect_timeout, unit="s",
                                         minimum=0, exclusive_minimum=True),
            local_host=local,
        )
        if port > 65535:
            raise table.error("port", port, "a UDP port 0..65535")
        table.finish()
        return cls(**cfg, source=table.source)


def _limit(table: Table, key: str) -> float:
    if not table.has(key):
        table.raw(key, None)
        return math.inf
    return table.number(key, unit="N m", minimum=0, exclusive_minimum=True)


def _det3(r) -> float:
    return (r[0][0] * (r[1][1] * r[2][2] - r[1][2] * r[2][1])
            - r[0][1] * (r[1][0] * r[2][2] - r[1][2] * r[2][0])
            + r[0][2] * (r[1][0] * r[2][1] - r[1][1] * r[2][0]))


# --------------------------------------------------------------------------------------------
# the client


class _Newest(NamedTuple):
    record: RdtRecord
    stamp: float  # time.monotonic() of arrival [s]
    ft_stamp: float  # when ft_sequence last changed [s]


class NetFtSensor(ForceSensorDriver):
    """ATI Net F/T over RDT/UDP (see the module docstring for protocol, units and faults).

    Args:
        config: The sensor's configuration.
        clock: Monotonic clock [s] (``time.monotonic``), injectable for tests of staleness.

    Use as a context manager or call :meth:`open` / :meth:`close`.
    """

    name = "netft"

    def __init__(self, config: NetFtConfig, *, clock=time.monotonic) -> None:
        self.config = config
        #: Receive in a background thread (the default), or in the caller's thread inside
        #: :meth:`read`, :meth:`wait_newer` and :meth:`bias` (:meth:`receive_in_caller`).
        self.receiver_thread = True
        #: The caller's-thread receive path: ``True`` (the default) takes each datagram into
        #: a preallocated buffer (``recv_into``) and keeps the record's fields until the
        #: socket is empty, making one record object per drain; ``False`` is the former route
        #: (a ``bytes`` and a record per datagram through :meth:`ingest`), kept reachable for
        #: the benchmark's A/B. Both keep the same record and the same counts.
        self.fast = True
        self._rx = bytearray(RECORD_SIZE + 64)
        self.address = f"{config.host}:{config.port}"
        self._clock = clock
        self._sock: socket.socket | None = None
        self._thread: threading.Thread | None = None
        self._running = False
        self._newest: _Newest | None = None
        self._arrived = threading.Event()
        self._peer: tuple[str, int] | None = None
        self._stats = {"received": 0, "lost": 0, "out_of_order": 0, "bad": 0, "errors": 0}
        self._missing: dict[int, None] = {}
        self._last_error: str | None = None
        r = config.rotation
        self._r = tuple(tuple(float(v) for v in row) for row in r)
        self._cpf = float(config.counts_per_force)
        self._cpt = float(config.counts_per_torque)
        self._stale_time = config.stale_time
        self._limits = (config.force_limit, config.torque_limit)
        self._weight = (0.0, 0.0, -config.handle_mass * GRAVITY)  # w, base frame [N]
        c = config.handle_com
        rc = _mat_vec(self._r, c)  # the centre of mass in the base frame [m]
        w = self._weight
        self._weight_torque = _cross(rc, w)  # (R c) x w, base frame [N m]
        # weight load in the sensor frame: R^T w, R^T ((R c) x w)
        self._weight_s = _mat_t_vec(self._r, w)
        self._weight_torque_s = _mat_t_vec(self._r, self._weight_torque)
        self._force_offset = (0.0, 0.0, 0.0)  # sensor frame [N]
        self._torque_offset = (0.0, 0.0, 0.0)  # sensor frame [N m]
        self.biased = False

    def receive_in_caller(self) -> None:
        """Take the datagrams in the caller's thread instead of a background one (before
        :meth:`open`): for a caller that waits for each record anyway (lock-step with the
        emulator, :meth:`wait_newer` every period), a second thread only adds a hand-over per
        record (the interpreter lock, an event) on the caller's critical path. Every datagram
        is still parsed and counted; only the newest record is kept.

        Raises:
            DriverIOError: The sensor is already open.
        """
        if self._sock is not None:
            raise DriverIOError("receive_in_caller() after open()", device=self.name,
                                address=self.address, expected="before open()")
        self.receiver_thread = False

    # -- lifecycle --------------------------------------------------------------------------

    def __enter__(self) -> NetFtSensor:
        self.open()
        return self

    def __exit__(self, *exc) -> None:
        self.close()

    def open(self) -> None:
        """Open the socket, start streaming and wait for the first record.

        Raises:
            DriverInitializationError: The host cannot be resolved or bound, or no valid record
                arrived within ``connect_timeout``.
        """
        if self._sock is not None:
            return
        cfg = self.config
        try:
            info = socket.getaddrinfo(cfg.host, cfg.port, socket.AF_INET, socket.SOCK_DGRAM)
            peer = info[0][4]
            sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        except OSError as exc:
            raise DriverInitializationError(
                f"cannot resolve or open a socket ({exc})", device=self.name,
                address=self.address, expected="a reachable IPv4 host") from None
        try:
            if cfg.local_host is not None:
                sock.bind((cfg.local_host, 0))
            sock.connect(peer)
            sock.settimeout(0.05 if self.receiver_thread else 0.0)
        except OSError as exc:
            sock.close()
            raise DriverInitializationError(
                f"cannot bind or connect the UDP socket ({exc})", device=self.name,
                address=self.address, expected="a local address that routes to the sensor",
            ) from None
        self._sock = sock
        self._peer = (peer[0], peer[1])
        self._running = True
        if self.receiver_thread:
            self._thread = threading.Thread(target=self._receive, name="netft-rdt",
                                            daemon=True)
            self._thread.start()
        try:
            self._send(CMD_START_STREAMING, 0)
            self._collect(1, cfg.connect_timeout, "the first RDT record", after=-1)
        except (DriverIOError, DriverTimeoutError) as exc:
            self.close()
            raise DriverInitializationError(
                f"the sensor does not stream ({exc})", device=self.name, address=self.address,
                expected=f"RDT records within {cfg.connect_timeout:g} s of the start request",
            ) from None

    def close(self) -> None:
        """Stop streaming (command 0) and release the socket; idempotent, never raises."""
        sock = self._sock
        if sock is None:
            return
        try:
            sock.send(encode_request(CMD_STOP_STREAMING, 0))
        except OSError:
            pass
        self._running = False
        if self._thread is not None:
            self._thread.join(timeout=1.0)
        self._thread = None
        sock.close()
        self._sock = None

    # -- tare -------------------------------------------------------------------------------

    def bias(self, timeout: float | None = None) -> None:
        """Tare with the handle free (see the module docstring: ``bias_mode`` client/sensor),
        waiting at most ``timeout`` [s] (default ``connect_timeout``) for the records.

        Raises:
            DriverIOError: The driver is not open, or a record during the tare had a fault.
            DriverTimeoutError: Not enough records arrived within ``connect_timeout``.
        """
        cfg = self.config
        self._require_open()
        wait = cfg.connect_timeout if timeout is None else float(timeout)
        if cfg.bias_mode == "sensor":
            after = self._newest.record.rdt_sequence if self._newest is not None else -1
            self._send(CMD_SET_SOFTWARE_BIAS, 0)
            # records after the command carry the sensor's own tare
            self._collect(max(2, min(cfg.bias_samples, 10)), wait,
                          "RDT records after the bias command", after=after)
            self._force_offset = tuple(-v for v in self._weight_s)
            self._torque_offset = tuple(-v for v in self._weight_torque_s)
            self.biased = True
            return
        records = self._collect(cfg.bias_samples, wait)
        n = len(records)
        sums = [0.0] * 6
        for rec in records:
            if rec.status != 0:
                raise DriverIOError("status word set during the tare", device=self.name,
                                    address=self.address, expected="status 0",
                                    code=rec.status)
            for k in range(6):
                sums[k] += rec[3 + k]
        mean_f = tuple(sums[k] / n / self._cpf for k in range(3))
        mean_t = tuple(sums[3 + k] / n / self._cpt for k in range(3))
        if any(abs(v) >= cfg.force_limit for v in mean_f):
            raise DriverIOError(f"saturated during the tare (mean force {mean_f} N)",
                                device=self.name, address=self.address,
                                expected=f"|F| < force_limit = {cfg.force_limit:g} N")
        self._force_offset = tuple(mean_f[k] - self._weight_s[k] for k in range(3))
        self._torque_offset = tuple(mean_t[k] - self._weight_torque_s[k] for k in range(3))
        self.biased = True

    # -- reading ----------------------------------------------------------------------------

    def read(self) -> WrenchReading:
        """The newest record, converted (base frame, tared, weight compensated); never blocks.

        ``fault`` is ``"stale"`` before the first record, ``"status"``, ``"saturated"`` or
        ``None`` (see the module docstring).
        """
        if not self.receiver_thread and self._sock is not None:
            self._drain()
        newest = self._newest
        if newest is None:
            return WrenchReading((0.0, 0.0, 0.0), (0.0, 0.0, 0.0), 0.0, -1, "stale", 0)
        return self._convert(newest, self._clock())

    def wait_newer(self, sequence: int, timeout: float) -> WrenchReading:
        """The newest record once one newer than ``sequence`` (an ``rdt_sequence``, or -1)
        has arrived (for lock-step use against the emulator, which sends a record per step).

        Raises:
            DriverTimeoutError: None arrived within ``timeout`` [s].
        """
        if self.fast and not self.receiver_thread and self._sock is not None:
            # the usual case in lock-step, in one call: the record is already in the socket
            self._drain_fast()
            newest = self._newest
            if newest is not None and (sequence < 0 or sequence_delta(
                    newest.record.rdt_sequence, sequence) > 0):
                return self._convert(newest, self._clock())
        return self._convert(self._wait_newest(sequence, timeout), self._clock())

    def _wait_newest(self, sequence: int, timeout: float) -> _Newest:
        deadline = time.monotonic() + timeout
        if not self.receiver_thread:
            return self._wait_newest_here(sequence, deadline, timeout)
        while True:
            for _ in range(2):  # check, clear the event, check again, then wait
                newest = self._newest
                if newest is not None and (
                    sequence < 0 or sequence_delta(newest.record.rdt_sequence, sequence) > 0
                ):
                    return newest
                self._arrived.clear()
            remaining = deadline - time.monotonic()
            if remaining <= 0:
                raise DriverTimeoutError(
                    f"no record after sequence {sequence}", device=self.name,
                    address=self.address, expected=f"a record within {timeout:g} s")
            self._arrived.wait(remaining)

    def _wait_newest_here(self, sequence: int, deadline: float, timeout: float) -> _Newest:
        """:meth:`_wait_newest` receiving in the caller's thread."""
        sock = self._sock
        while True:
            if sock is not None:
                self._drain()
            newest = self._newest
            if newest is not None and (
                sequence < 0 or sequence_delta(newest.record.rdt_sequence, sequence) > 0
            ):
                return newest
            remaining = deadline - time.monotonic()
            if remaining <= 0 or sock is None:
                raise DriverTimeoutError(
                    f"no record after sequence {sequence}", device=self.name,
                    address=self.address, expected=f"a record within {timeout:g} s")
            try:
                select.select((sock,), (), (), remaining)
            except (OSError, ValueError):  # closed meanwhile: the next pass times out
                sock = None

    def _drain(self) -> None:
        """Ingest every datagram waiting on the socket (caller-thread receiving)."""
        if self.fast:
            self._drain_fast()
            return
        sock = self._sock
        clock = self._clock
        while True:
            try:
                data = sock.recv(RECORD_SIZE + 64)  # type: ignore[union-attr]
            except BlockingIOError:
                return
            except OSError as exc:  # ICMP unreachable (nobody listening yet), closed socket
                self._stats["errors"] += 1
                self._last_error = str(exc)
                return
            self.ingest(data, clock())

    def _drain_fast(self) -> None:
        """:meth:`_drain` as :meth:`ingest` per datagram, with the newest record's fields kept
        as the unpacked tuple until the socket is empty (one receive into the preallocated
        buffer per datagram, one record object per drain, the arrival time taken once after
        the last receive)."""
        sock = self._sock
        buf = self._rx
        unpack = RECORD.unpack_from
        stats = self._stats
        newest = self._newest
        cur = newest.record if newest is not None else None
        top = None  # the newest record's fields, when a datagram of this drain replaced it
        ft_moved = False
        while True:
            try:
                n = sock.recv_into(buf)  # type: ignore[union-attr]
            except BlockingIOError:
                break
            except OSError as exc:  # ICMP unreachable (nobody listening yet), closed socket
                stats["errors"] += 1
                self._last_error = str(exc)
                break
            if n != RECORD_SIZE:
                stats["bad"] += 1
                continue
            rec = unpack(buf)
            stats["received"] += 1
            if cur is None:
                cur = top = rec
                ft_moved = True
                continue
            seq = rec[0]
            old = cur[0]
            delta = (seq - old) % _U32
            if delta >= 1 << 31:
                delta -= _U32
            if delta <= 0:
                stats["out_of_order"] += 1
                if seq in self._missing:
                    del self._missing[seq]
                    stats["lost"] -= 1
                continue
            if delta > 1:
                stats["lost"] += delta - 1
                missing = self._missing
                for k in range(1, min(delta, _MISSING_WINDOW + 1)):
                    missing[(old + k) % _U32] = None
                while len(missing) > _MISSING_WINDOW:
                    del missing[next(iter(missing))]
            if rec[1] != cur[1]:
                ft_moved = True
            cur = top = rec
        if top is not None:
            now = self._clock()
            self._newest = _Newest(RdtRecord._make(top), now,
                                   now if ft_moved or newest is None else newest.ft_stamp)

    def statistics(self) -> dict[str, int]:
        """Counters since construction: ``received`` (valid records), ``lost`` (gaps in
        ``rdt_sequence`` not filled later), ``out_of_order`` (late or duplicated records),
        ``bad`` (malformed datagrams), ``errors`` (socket errors, e.g. ICMP unreachable)."""
        return dict(self._stats)

    def _convert(self, newest: _Newest, now: float) -> WrenchReading:
        rec = newest.record
        cpf, cpt = self._cpf, self._cpt
        fx, fy, fz = rec.fx / cpf, rec.fy / cpf, rec.fz / cpf
        tx, ty, tz = rec.tx / cpt, rec.ty / cpt, rec.tz / cpt
        stale_time = self._stale_time
        flim, tlim = self._limits
        if now - newest.stamp > stale_time or now - newest.ft_stamp > stale_time:
            fault: str | None = "stale"
        elif rec.status != 0:
            fault = "status"
        elif (abs(fx) >= flim or abs(fy) >= flim or abs(fz) >= flim
              or abs(tx) >= tlim or abs(ty) >= tlim or abs(tz) >= tlim):
            fault = "saturated"
        else:
            fault = None
        o, q = self._force_offset, self._torque_offset
        ax, ay, az = fx - o[0], fy - o[1], fz - o[2]
        bx, by, bz = tx - q[0], ty - q[1], tz - q[2]
        r0, r1, r2 = self._r
        w = self._weight
        wt = self._weight_torque
        force = (r0[0] * ax + r0[1] * ay + r0[2] * az - w[0],
                 r1[0] * ax + r1[1] * ay + r1[2] * az - w[1],
                 r2[0] * ax + r2[1] * ay + r2[2] * az - w[2])
        torque = (r0[0] * bx + r0[1] * by + r0[2] * bz - wt[0],
                  r1[0] * bx + r1[1] * by + r1[2] * bz - wt[1],
                  r2[0] * bx + r2[1] * by + r2[2] * bz - wt[2])
        return WrenchReading(force, torque, newest.stamp, rec.rdt_sequence, fault, rec.status)

    # -- the receiver thread ------------------------------------------------------------------

    def _receive(self) -> None:
        sock = self._sock
        assert sock is not None
        while self._running:
            try:
                data = sock.recv(RECORD_SIZE + 64)
            except TimeoutError:
                continue
            except OSError as exc:  # ICMP unreachable (nobody listening yet), closed socket
                if not self._running:
                    return
                self._stats["errors"] += 1
                self._last_error = str(exc)
                time.sleep(0.001)
                continue
            self.ingest(data, self._clock())

    def ingest(self, data: bytes, now: float) -> bool:
        """Process one datagram as the receiver thread does (public for the decode-cost
        benchmark and tests). Returns whether it became the newest record."""
        stats = self._stats
        if len(data) != RECORD_SIZE:
            stats["bad"] += 1
            return False
        rec = RdtRecord._make(RECORD.unpack(data))
        stats["received"] += 1
        newest = self._newest
        if newest is None:
            self._newest = _Newest(rec, now, now)
            self._arrived.set()
            return True
        delta = sequence_delta(rec.rdt_sequence, newest.record.rdt_sequence)
        if delta <= 0:
            stats["out_of_order"] += 1
            if rec.rdt_sequence in self._missing:
                del self._missing[rec.rdt_sequence]
                stats["lost"] -= 1
            return False
        if delta > 1:
            stats["lost"] += delta - 1
            missing = self._missing
            base = newest.record.rdt_sequence
            for k in range(1, min(delta, _MISSING_WINDOW + 1)):
                missing[(base + k) % _U32] = None
            while len(missing) > _MISSING_WINDOW:
                del missing[next(iter(missing))]
        ft_stamp = now if rec.ft_sequence != newest.record.ft_sequence else newest.ft_stamp
        self._newest = _Newest(rec, now, ft_stamp)
        self._arrived.set()
        return True

    # -- helpers ----------------------------------------------------------------------------

    def _require_open(self) -> None:
        if self._sock is None:
            raise DriverIOError("not open", device=self.name, address=self.address,
                                expected="open() before use")

    def _send(self, command: int, count: int) -> None:
        self._require_open()
        try:
            self._sock.send(encode_request(command, count))  # type: ignore[union-attr]
        except OSError as exc:
            raise DriverIOError(f"cannot send the RDT request ({exc})", device=self.name,
                                address=self.address, expected="a reachable sensor") from None

    def _collect(self, n: int, timeout: float, what: str = "RDT records for the tare",
                 after: int | None = None):
        """``n`` records, each newer than the one before, the first newer than ``after`` (an
        rdt_sequence, -1 for any; default: the newest now)."""
        records: list[RdtRecord] = []
        deadline = time.monotonic() + timeout
        if after is None:
            after = self._newest.record.rdt_sequence if self._newest is not None else -1
        last = after
        while len(records) < n:
            remaining = deadline - time.monotonic()
            try:
                if remaining <= 0:
                    raise DriverTimeoutError("", device=self.name)
                newest = self._wait_newest(last, remaining)
            except DriverTimeoutError:
                raise DriverTimeoutError(
                    f"{len(records)} of {n} records arrived", device=self.name,
                    address=self.address, expected=f"{what} within {timeout:g} s"
                    + (f" (last socket error: {self._last_error})" if self._last_error else ""),
                ) from None
            last = newest.record.rdt_sequence
            records.append(newest.record)
        return records


def _mat_vec(r, v):
    return tuple(r[i][0] * v[0] + r[i][1] * v[1] + r[i][2] * v[2] for i in range(3))


def _mat_t_vec(r, v):
    return tuple(r[0][i] * v[0] + r[1][i] * v[1] + r[2][i] * v[2] for i in range(3))


def _cross(a, b):
    return (a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0])


def measure_decode_cost(repeats: int = 2000) -> dict[str, float]:
    """Median cost of the sensor's per-period work, excluding the wire [s]: parsing one
    datagram into the newest record (:meth:`NetFtSensor.ingest`, done by the receiver thread)
    and converting it (:meth:`NetFtSensor.read`). For ``bench/hardware.py``.

    Returns:
        ``{"ingest": s, "read": s, "total": s}``, medians over ``repeats`` calls [s].
    """
    sensor = NetFtSensor(NetFtConfig(handle_mass=0.05, handle_com=(0.0, 0.0, 0.02)))
    packets = [encode_record((k, k, 0, 1000 * k, -2000, 3000, 40, 50, -60))
               for k in range(repeats)]
    ingest, read = [], []
    clock = time.perf_counter
    for k, pkt in enumerate(packets):
        t0 = clock()
        sensor.ingest(pkt, float(k))
        t1 = clock()
        sensor._convert(sensor._newest, float(k))  # type: ignore[arg-type]
        t2 = clock()
        ingest.append(t1 - t0)
        read.append(t2 - t1)
    ingest.sort()
    read.sort()
    mi, mr = ingest[len(ingest) // 2], read[len(read) // 2]
    return {"ingest": mi, "read": mr, "total": mi + mr}
