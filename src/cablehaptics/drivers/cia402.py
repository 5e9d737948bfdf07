"""CiA 402 servo drives over CANopen, cyclic synchronous torque (mode 10), one drive per reel.

Configuration goes through the ``canopen`` library (NMT, SDO, the CiA 402 state machine of
:class:`canopen.BaseNode402` through 0x6040 / 0x6041, mode 0x6060 read back from 0x6061, fault
reset, quick stop). The 1 kHz exchange does not: it is a lean path on the python-can bus itself
(pre-built frames, ``struct`` packing, one dictionary lookup per received frame, no canopen
object per period), single-threaded, SYNC-driven:

1. RPDO1 of every drive: target torque 0x6071 (INTEGER16, per mille of the rated torque 0x6076);
2. SYNC (COB-ID 0x080): the drives apply the torques and sample their encoders;
3. TPDO1 of every drive: position actual 0x6064 (INTEGER32, counts) and velocity actual 0x606C
   (INTEGER32, counts/s), or with ``torque_actual = "tpdo1"`` position and torque actual 0x6077
   (INTEGER16, per mille of 0x6076; 6 bytes, no drive velocity); optionally TPDO2: statusword
   0x6041 (``statusword_pdo = true``) and/or torque actual 0x6077 (``torque_actual = "tpdo2"``).

:meth:`Cia402Drives.cycle` is the period whole; :meth:`Cia402Drives.start_cycle` (1 and 2,
one write) and :meth:`Cia402Drives.finish_cycle` (3) are its halves, so that a caller can work
or sleep while the drives answer (the pipelined exchange of
:class:`~cablehaptics.drivers.hardware_device.HardwareDevice`): the drives sample at the SYNC,
so the feedback is the same whenever it is taken. On ``interface = "socketcand"`` the bus is the
lean raw-mode client (:mod:`.socketcand_bus`): the period's RPDO text is built in one pass
(:meth:`_Codec.encode_text`) and every frame that arrived is parsed in one pass per read,
without a ``can.Message`` per frame.

The torque actual value is the drive's own measure of the torque it produces; the feedback
carries it beside the torque sent (after quantisation and clamping), and
:class:`~cablehaptics.drivers.hardware_device.HardwareDevice` stops every drive when one does
not follow its commands (a drive stuck at its last torque).

:meth:`Cia402Drives.open` writes this mapping by SDO (the CiA 301 way: PDO invalid, mapping
count 0, entries, count, PDO valid, transmission type 1 = every SYNC), reads every entry back and
refuses a mismatch; configures each drive's heartbeat consumer 0x1016 on the controller's
heartbeat (so a drive quick-stops by itself when the computer stops talking); produces that
heartbeat (a thread while the driver is open; with ``loop_heartbeat = true``,
:meth:`Cia402Drives.cycle` itself from the first exchange on, so that a stalled loop also stops
the drives); and refuses a schedule whose worst-case bus load is over
``max_bus_load`` (:func:`cia402_bus_load`).

Units and signs (per drive ``i``): payout [m] = direction_i * counts * 2 pi r / counts_per_turn_i,
likewise the rate from counts/s. A drive's positive torque turns toward positive counts, so the
winding torque tau [N m] (positive pulls, which winds cable in) is sent as
``round(-direction_i * tau / rated_torque * 1000)`` per mille.

Faults during the cyclic exchange: an EMCY with a non-zero code raises
:class:`~cablehaptics.errors.DriverIOError` naming the node and the code; a TPDO of the wrong
length raises :class:`~cablehaptics.errors.DriverIOError` (no reading is taken from it); a
drive whose TPDO does not arrive within ``sync_timeout`` raises
:class:`~cablehaptics.errors.DriverTimeoutError` naming it; a boot-up message (a drive that
rebooted) raises :class:`~cablehaptics.errors.DriverIOError`.
"""

from __future__ import annotations

import logging
import math
import operator
import statistics
import struct
import threading
import time
from collections.abc import Sequence
from dataclasses import dataclass, replace
from typing import Any

from ..errors import (
    ConfigurationError,
    DriverError,
    DriverInitializationError,
    DriverIOError,
    DriverNotAvailableError,
    DriverTimeoutError,
)
from .base import DriveFeedback, ReelDriveDriver
from .canbus import BusLoad, FrameSpec, bus_address, bus_load, open_bus

__all__ = [
    "EMCY_MEANINGS",
    "Cia402Config",
    "Cia402Drives",
    "benchmark_codec",
    "cia402_bus_load",
    "cia402_schedule",
]

#: CiA 301 / 402 emergency error codes, the classes a message names (upper byte(s)).
EMCY_MEANINGS = {
    0x0000: "error reset or no error",
    0x1000: "generic error",
    0x2310: "continuous over-current",
    0x2300: "output current",
    0x3210: "DC link over-voltage",
    0x3220: "DC link under-voltage",
    0x4210: "excess temperature device",
    0x4310: "excess temperature drive",
    0x5000: "device hardware",
    0x7300: "sensor",
    0x7305: "incremental sensor 1 fault",
    0x8110: "CAN overrun (objects lost)",
    0x8130: "life guard or heartbeat error",
    0x8210: "PDO not processed due to length error",
    0x8220: "PDO length exceeded",
    0x8611: "following error",
    0xFF00: "device specific",
}

_RPDO1, _TPDO1, _TPDO2 = 0x200, 0x180, 0x280
_MAP_TORQUE = 0x60710010  # 0x6071 sub 0, 16 bits
_MAP_POSITION = 0x60640020
_MAP_VELOCITY = 0x606C0020
_MAP_STATUSWORD = 0x60410010
_MAP_TORQUE_ACTUAL = 0x60770010  # 0x6077 sub 0, 16 bits
#: Where the torque actual value 0x6077 is mapped.
TORQUE_ACTUAL_CHOICES = ("tpdo1", "tpdo2", "off")
_INVALID = 0x80000000
_CST = 10
_STATE_MASKS = (  # (mask, value, name) of the statusword, CiA 402 table
    (0x4F, 0x08, "FAULT"),
    (0x4F, 0x0F, "FAULT REACTION ACTIVE"),
    (0x4F, 0x00, "NOT READY TO SWITCH ON"),
    (0x4F, 0x40, "SWITCH ON DISABLED"),
    (0x6F, 0x21, "READY TO SWITCH ON"),
    (0x6F, 0x23, "SWITCHED ON"),
    (0x6F, 0x27, "OPERATION ENABLED"),
    (0x6F, 0x07, "QUICK STOP ACTIVE"),
)


def state_of(statusword: int) -> str:
    """The CiA 402 state a statusword shows (``"UNKNOWN"`` when none matches)."""
    for mask, value, name in _STATE_MASKS:
        if statusword & mask == value:
            return name
    return "UNKNOWN"


def emcy_meaning(code: int) -> str:
    """What an EMCY error code means (its exact entry, else its class)."""
    for key in (code, code & 0xFFF0, code & 0xFF00, code & 0xF000):
        if key in EMCY_MEANINGS:
            return EMCY_MEANINGS[key]
    return "unknown error"


# ---------------------------------------------------------------------------- configuration
@dataclass(frozen=True, slots=True)
class Cia402Config:
    """The ``[hardware.drives]`` table for ``type = "cia402"``.

    Attributes:
        interface: python-can interface (``socketcand``, ``socketcan``, ``pcan``, ...).
        host, port: socketcand server (``None`` for other interfaces).
        channel: CAN channel (``can0``).
        bitrate: Bus bit rate [bit/s] (for the bus load, and for interfaces that set it).
        node_ids: CANopen node id of each drive, in cable order.
        counts_per_turn: Encoder counts per drum turn, per drive.
        direction: +1 when the drive's positive counts pay cable out, per drive.
        rated_torque: Rated torque 0x6076 of the drives [N m] (checked against each drive).
        reel_radius: Drum radius [m].
        rate: Control rate the schedule runs at [Hz].
        heartbeat_ms: The drives' heartbeat consumer time [ms]: they quick-stop when the
            controller's heartbeat is missing for longer. The controller beats every half of it.
        controller_id: The node id the controller's heartbeat carries (COB-ID 0x700 + id).
        sync_timeout: Longest wait for the TPDOs after a SYNC [s].
        sdo_timeout: Longest wait for one SDO answer [s].
        max_bus_load: Worst-case bus load refused above (fraction).
        statusword_pdo: Also map the statusword into TPDO2 (more bus load).
        torque_actual: Where the torque actual value 0x6077 is mapped: ``"tpdo1"`` (with the
            position, in place of the velocity: 6 bytes, the device takes its rates from
            position differences), ``"tpdo2"`` (a second TPDO, more bus load) or ``"off"``.
            From a TOML table the default is ``"tpdo1"`` with ``velocity = "encoder"``, else
            ``"tpdo2"`` if the bus load allows it, else ``"off"``.
        loop_heartbeat: From the first :meth:`Cia402Drives.cycle` on, only ``cycle()`` sends
            the heartbeat, so the drives also stop when the control loop stalls for longer
            than ``heartbeat_ms`` (not only when the process dies or the link is lost). The
            loop must then start cycling at once after the first exchange.
        source: The file the table came from.
    """

    interface: str = "socketcand"
    host: str | None = "127.0.0.1"
    port: int | None = 29536
    channel: str = "can0"
    bitrate: int = 1_000_000
    node_ids: tuple[int, ...] = (1, 2, 3, 4)
    counts_per_turn: tuple[int, ...] = (4096, 4096, 4096, 4096)
    direction: tuple[int, ...] = (1, 1, 1, 1)
    rated_torque: float = 0.5
    reel_radius: float = 0.02
    rate: float = 1000.0
    heartbeat_ms: int = 50
    controller_id: int = 127
    sync_timeout: float = 0.002
    sdo_timeout: float = 0.3
    max_bus_load: float = 0.90
    statusword_pdo: bool = False
    loop_heartbeat: bool = False
    source: str | None = None
    torque_actual: str = "off"

    def __post_init__(self) -> None:
        n = len(self.node_ids)
        if self.torque_actual not in TORQUE_ACTUAL_CHOICES:
            raise ConfigurationError("hardware.drives.torque_actual", self.torque_actual,
                                     f"one of {list(TORQUE_ACTUAL_CHOICES)}", source=self.source)
        for key in ("counts_per_turn", "direction"):
            if len(getattr(self, key)) != n:
                raise ConfigurationError(f"hardware.drives.{key}", getattr(self, key),
                                         f"{n} values, one per drive", source=self.source)

    @property
    def n_drives(self) -> int:
        return len(self.node_ids)

    @property
    def address(self) -> str:
        return bus_address(self.interface, self.channel, self.host, self.port)

    @classmethod
    def from_table(
        cls, table: Any, *, reel_radius: float | None = None, rate: float | None = None,
        velocity: str | None = None,
    ) -> Cia402Config:
        """Parse a ``[hardware.drives]`` table (a :class:`cablehaptics.config.Table`).

        Args:
            table: The table.
            reel_radius: Drum radius from the device spec [m], when the table has none.
            rate: Control rate [Hz] from the session, when the table has none.
            velocity: The device's ``velocity`` (``"drive"`` needs 0x606C in TPDO1), which
                sets the default of ``torque_actual``.

        Raises:
            ConfigurationError: Naming the file and the field.
        """
        kind = table.string("type", "cia402")
        if kind != "cia402":
            raise table.error("type", kind, "'cia402' for this driver")
        interface = table.string("interface", "socketcand")
        if interface == "udp_multicast":
            raise table.error("interface", interface,
                              "an interface that stays on the machine or the bus (socketcand, "
                              "socketcan, ...); udp_multicast leaves the loopback interface")
        sock = interface == "socketcand"
        host = table.string("host", "127.0.0.1") if sock else None
        port = table.integer("port", 29536, minimum=1) if sock else None
        if port is not None and port > 65535:
            raise table.error("port", port, "a TCP port 1..65535")
        channel = table.string("channel", "can0")
        bitrate = table.integer("bitrate", 1_000_000, minimum=10_000)
        ids = _int_list(table, "node_ids", None)
        if not ids:
            raise table.error("node_ids", table.raw("node_ids"), "a non-empty list of node ids")
        if any(not 1 <= i <= 127 for i in ids) or len(set(ids)) != len(ids):
            raise table.error("node_ids", list(ids), "distinct CANopen node ids 1..127")
        n = len(ids)
        cpt = _per_drive(table, "counts_per_turn", 4096, n, minimum=1)
        direction = _per_drive(table, "direction", 1, n)
        if any(d not in (1, -1) for d in direction):
            raise table.error("direction", list(direction), "+1 or -1 per drive")
        rated = table.number("rated_torque", unit="N m", minimum=0.0, exclusive_minimum=True)
        radius = table.number("reel_radius", reel_radius if reel_radius is not None else 0.02,
                              unit="m", minimum=0.0, exclusive_minimum=True)
        the_rate = table.number("rate", rate if rate is not None else 1000.0, unit="Hz",
                                minimum=0.0, exclusive_minimum=True)
        hb = table.integer("heartbeat_ms", 50, minimum=2)
        if hb > 0xFFFF:
            raise table.error("heartbeat_ms", hb, "at most 65535 ms")
        ctrl = table.integer("controller_id", 127, minimum=1)
        if ctrl > 127 or ctrl in ids:
            raise table.error("controller_id", ctrl, "a node id 1..127 not used by a drive")
        sync_timeout = table.number("sync_timeout", 0.002, unit="s", minimum=0.0,
                                    exclusive_minimum=True)
        sdo_timeout = table.number("sdo_timeout", 0.3, unit="s", minimum=0.0,
                                   exclusive_minimum=True)
        max_load = table.number("max_bus_load", 0.90, minimum=0.0, maximum=1.0,
                                exclusive_minimum=True)
        sw = table.raw("statusword_pdo", False)
        if not isinstance(sw, bool):
            raise table.error("statusword_pdo", sw, "true or false")
        loop_hb = table.raw("loop_heartbeat", False)
        if not isinstance(loop_hb, bool):
            raise table.error("loop_heartbeat", loop_hb, "true or false")
        explicit = table.has("torque_actual")
        where = table.string("torque_actual", "auto",
                             choices=(*TORQUE_ACTUAL_CHOICES, "auto"))
        if where == "tpdo1" and velocity == "drive":
            raise table.error("torque_actual", where,
                              "'tpdo2' or 'off' with velocity = 'drive' (TPDO1 then carries "
                              "position and velocity), or velocity = 'encoder' in [hardware]")
        table.finish()
        config = cls(
            interface=interface, host=host, port=port, channel=channel, bitrate=bitrate,
            node_ids=tuple(ids), counts_per_turn=tuple(cpt), direction=tuple(direction),
            rated_torque=rated, reel_radius=radius, rate=the_rate, heartbeat_ms=hb,
            controller_id=ctrl, sync_timeout=sync_timeout, sdo_timeout=sdo_timeout,
            max_bus_load=max_load, statusword_pdo=sw, loop_heartbeat=loop_hb,
            source=table.source, torque_actual="off" if where == "auto" else where,
        )
        if not explicit or where == "auto":
            if velocity == "encoder":
                config = replace(config, torque_actual="tpdo1")
            else:
                second = replace(config, torque_actual="tpdo2")
                if cia402_bus_load(second).worst_case <= max_load:
                    config = second
        return config


def _int_list(table: Any, key: str, default: Any) -> list[int] | None:
    value = table.raw(key, default)
    if value is None:
        return None
    if not isinstance(value, list) or any(
        isinstance(v, bool) or not isinstance(v, int) for v in value
    ):
        raise table.error(key, value, "a list of integers")
    return list(value)


def _per_drive(table: Any, key: str, default: int, n: int, *, minimum: int | None = None):
    value = table.raw(key, default)
    values = value if isinstance(value, list) else [value] * n
    if len(values) != n or any(isinstance(v, bool) or not isinstance(v, int) for v in values):
        raise table.error(key, value, f"an integer or a list of {n} integers (one per drive)")
    if minimum is not None and any(v < minimum for v in values):
        raise table.error(key, value, f"integers >= {minimum}")
    return values


# ---------------------------------------------------------------------------- bus load
def cia402_schedule(config: Cia402Config) -> list[FrameSpec]:
    """The frames the cyclic exchange puts on the bus (see the module docstring)."""
    n, rate = config.n_drives, config.rate
    frames = [
        FrameSpec("RPDO1 target torque 0x6071", 2, n, rate),
        FrameSpec("SYNC", 0, 1, rate),
    ]
    if config.torque_actual == "tpdo1":
        frames.append(FrameSpec("TPDO1 position 0x6064 + torque actual 0x6077", 6, n, rate))
    else:
        frames.append(FrameSpec("TPDO1 position 0x6064 + velocity 0x606C", 8, n, rate))
    second = (["statusword 0x6041"] if config.statusword_pdo else []) + (
        ["torque actual 0x6077"] if config.torque_actual == "tpdo2" else [])
    if second:
        frames.append(FrameSpec("TPDO2 " + " + ".join(second), 2 * len(second), n, rate))
    frames.append(FrameSpec("controller heartbeat", 1, 1, 2000.0 / config.heartbeat_ms))
    return frames


def cia402_bus_load(config: Cia402Config) -> BusLoad:
    """Worst-case and nominal bus load of the configuration's cyclic schedule."""
    return bus_load(cia402_schedule(config), config.bitrate)


def _check_bus_load(config: Cia402Config) -> BusLoad:
    load = cia402_bus_load(config)
    if load.worst_case <= config.max_bus_load:
        return load
    # the cyclic frames scale with the rate, the heartbeat does not
    beat = sum(share for name, _n, _ps, _bits, share in load.rows if "heartbeat" in name)
    max_rate = math.floor((config.max_bus_load - beat) / (load.worst_case - beat) * config.rate)
    fit = 0
    for k in range(config.n_drives - 1, 0, -1):
        fewer = replace(config, node_ids=config.node_ids[:k],
                        counts_per_turn=config.counts_per_turn[:k], direction=config.direction[:k])
        if cia402_bus_load(fewer).worst_case <= config.max_bus_load:
            fit = k
            break
    n = config.n_drives
    advice = [f"a lower rate (at most {max_rate} Hz)",
              f"at most {fit} drives per bus (a second bus for the others)",
              "a higher bit rate", "CAN FD"]
    if config.statusword_pdo:
        advice.insert(0, "fewer mapped objects (statusword_pdo = false)")
    if config.torque_actual == "tpdo2":
        advice.insert(0, "torque actual in TPDO1 (velocity = 'encoder' in [hardware]; the "
                         "drive's torque check stays on)")
    raise DriverInitializationError(
        f"bus load {100 * load.worst_case:.1f}% worst case ({100 * load.nominal:.1f}% nominal) "
        f"for {n} drives at {config.rate:g} Hz on {config.bitrate} bit/s is over the limit "
        f"max_bus_load = {100 * config.max_bus_load:.0f}%",
        device="cia402",
        address=config.address,
        expected="; or ".join(advice),
    )


# ---------------------------------------------------------------------------- the lean codec
class _Codec:
    """Encode the torques and decode the TPDOs of one period (no I/O)."""

    def __init__(self, config: Cia402Config, rated_mNm: Sequence[int], max_permille: Sequence[int],
                 can: Any) -> None:
        n = config.n_drives
        self.n = n
        self.ids = config.node_ids
        self.to_permille = [-config.direction[i] * 1000.0 / (rated_mNm[i] * 1e-3)
                            for i in range(n)]
        self.limit = [min(int(v), 32767) for v in max_permille]
        self.from_permille = [1.0 / v for v in self.to_permille]  # per mille -> N m
        self._no_rates = (math.nan,) * n  # TPDO1 without 0x606C: rates from positions
        self.scale = [config.direction[i] * 2.0 * math.pi * config.reel_radius
                      / config.counts_per_turn[i] for i in range(n)]
        self.rpdo = [can.Message(arbitration_id=_RPDO1 + nid, data=bytearray(2),
                                 is_extended_id=False) for nid in config.node_ids]
        self.sync = can.Message(arbitration_id=0x080, data=b"", is_extended_id=False)
        self.heartbeat = can.Message(arbitration_id=0x700 + config.controller_id,
                                     data=b"\x05", is_extended_id=False)
        # cob-id -> (kind, drive index); kinds: 0 TPDO1, 1 TPDO2, 2 EMCY, 3 boot-up/heartbeat
        self.slot: dict[int, tuple[int, int]] = {}
        for i, nid in enumerate(config.node_ids):
            self.slot[_TPDO1 + nid] = (0, i)
            self.slot[0x080 + nid] = (2, i)
            self.slot[0x700 + nid] = (3, i)
        self.statusword = config.statusword_pdo
        where = config.torque_actual
        self.torque_in_1 = where == "tpdo1"
        self.torque_in_2 = where == "tpdo2"
        self.tpdo2 = self.statusword or self.torque_in_2
        self.len1 = 6 if self.torque_in_1 else 8
        self.len2 = 2 * (int(self.statusword) + int(self.torque_in_2))
        self.what1 = ("position 0x6064 + torque actual 0x6077" if self.torque_in_1
                      else "position 0x6064 + velocity 0x606C")
        self.what2 = " + ".join((["statusword 0x6041"] if self.statusword else [])
                                + (["torque actual 0x6077"] if self.torque_in_2 else []))
        self.tq = [0] * n  # torque actual [per mille], raw
        self.sent = [0] * n  # target torque sent [per mille], after rounding and clamping
        self.torque_mapped = where != "off"
        if self.tpdo2:
            for i, nid in enumerate(config.node_ids):
                self.slot[_TPDO2 + nid] = (1, i)
        self.expected = n * (2 if self.tpdo2 else 1)
        self._rpdo_prefix = [f"< send {_RPDO1 + nid:03X} 2 " for nid in config.node_ids]
        self._sync_text = "< send 080 0  >"
        self._heartbeat_text = f"< send {0x700 + config.controller_id:03X} 1 5 >"
        # encode_text's format: every RPDO's two bytes in hex, the SYNC (and the heartbeat)
        self._text = "".join(f"< send {_RPDO1 + nid:03X} 2 %x %x >"
                             for nid in config.node_ids) + self._sync_text
        self._text_beat = self._text + self._heartbeat_text
        self._btext = self._text.encode("ascii")
        self._btext_beat = self._text_beat.encode("ascii")
        self._args = [0] * (2 * n)
        self._pack = struct.Struct("<h").pack_into
        self._unpack = struct.Struct("<ih" if config.torque_actual == "tpdo1"
                                     else "<ii").unpack_from
        self._h = struct.Struct("<h").unpack_from

    def encode(self, torques: Sequence[float]) -> None:
        """Pack the winding torques [N m] into the RPDO frames (per mille, clamped)."""
        if len(torques) != self.n:
            raise ValueError(f"{len(torques)} torques for {self.n} drives")
        pack = self._pack
        sent = self.sent
        for i, msg in enumerate(self.rpdo):
            v = torques[i] * self.to_permille[i]
            if not -1e9 < v < 1e9:  # also NaN
                raise ValueError(f"torque of drive {i} = {torques[i]!r} is not finite")
            p = round(v)
            lim = self.limit[i]
            p = lim if p > lim else -lim if p < -lim else p
            sent[i] = p
            pack(msg.data, 0, p)

    def encode_text(self, torques: Sequence[float], heartbeat: bool) -> str:
        """:meth:`encode` and :meth:`socketcand_text` in one pass, without the frames'
        :class:`can.Message` objects (the socketcand fast path): the period's RPDOs, SYNC (and
        heartbeat) as one socketcand command string."""
        return (self._text_beat if heartbeat else self._text) % self._fill(torques)

    def encode_bytes(self, torques: Sequence[float], heartbeat: bool) -> bytes:
        """:meth:`encode_text` formatted straight into ASCII bytes (the same characters),
        ready for the socket without an encoding pass."""
        return (self._btext_beat if heartbeat else self._btext) % self._fill(torques)

    def _fill(self, torques: Sequence[float]) -> tuple[int, ...]:
        """The torques [N m] in per mille (rounded, clamped; kept in ``sent``) as the RPDOs'
        bytes, low then high, for the text's ``%x`` fields."""
        if len(torques) != self.n:
            raise ValueError(f"{len(torques)} torques for {self.n} drives")
        sent = self.sent
        to = self.to_permille
        limit = self.limit
        args = self._args
        for i in range(self.n):
            v = torques[i] * to[i]
            if not -1e9 < v < 1e9:  # also NaN
                raise ValueError(f"torque of drive {i} = {torques[i]!r} is not finite")
            p = round(v)
            lim = limit[i]
            p = lim if p > lim else -lim if p < -lim else p
            sent[i] = p
            args[2 * i] = p & 0xFF
            args[2 * i + 1] = (p >> 8) & 0xFF
        return tuple(args)

    def socketcand_text(self, heartbeat: bool) -> str:
        """The period's RPDOs, SYNC (and heartbeat) as one socketcand command string, for one
        TCP write instead of one per frame (the socketcand transport's fast path)."""
        parts = [f"{prefix}{d[0]:x} {d[1]:x} >"
                 for prefix, d in zip(self._rpdo_prefix, [m.data for m in self.rpdo],
                                      strict=True)]
        parts.append(self._sync_text)
        if heartbeat:
            parts.append(self._heartbeat_text)
        return "".join(parts)

    def decode(self, msg: Any, pos: list[int], vel: list[int], sw: list[int],
               seen: list[int]) -> int:
        """Take one received frame; returns how many expected frames it completed (0/1).

        Raises:
            DriverIOError: A bad TPDO length, an EMCY with a non-zero code, a malformed EMCY,
                or a boot-up message.
        """
        if msg.is_extended_id or msg.is_error_frame or msg.is_remote_frame:
            return 0
        return self.decode_frame(msg.arbitration_id, msg.data, pos, vel, sw, seen)

    def decode_frame(self, cob: int, data: Any, pos: list[int], vel: list[int], sw: list[int],
                     seen: list[int]) -> int:
        """:meth:`decode` of a standard data frame given as its COB-ID and data bytes (an
        identifier that is no 11-bit COB-ID of the drives is ignored)."""
        slot = self.slot.get(cob)
        if slot is None:
            return 0
        kind, i = slot
        if kind == 0:
            if len(data) != self.len1:
                raise _bad_frame(self.ids[i], cob, data,
                                 f"{self.len1} bytes (TPDO1: {self.what1})")
            if self.torque_in_1:
                pos[i], self.tq[i] = self._unpack(data, 0)
            else:
                pos[i], vel[i] = self._unpack(data, 0)
            new = not seen[i] & 1
            seen[i] |= 1
            return int(new)
        if kind == 1:
            if len(data) != self.len2:
                raise _bad_frame(self.ids[i], cob, data,
                                 f"{self.len2} bytes (TPDO2: {self.what2})")
            if self.statusword:
                sw[i] = data[0] | data[1] << 8
            if self.torque_in_2:
                self.tq[i] = self._h(data, self.len2 - 2)[0]
            new = not seen[i] & 2
            seen[i] |= 2
            return int(new)
        if kind == 2:
            if len(data) != 8:
                raise _bad_frame(self.ids[i], cob, data, "an 8-byte EMCY")
            code = data[0] | data[1] << 8
            if code == 0:
                return 0
            raise DriverIOError(
                f"emergency {emcy_meaning(code)}, error register 0x{data[2]:02X}",
                device=f"cia402 node {self.ids[i]}", code=code,
            )
        if len(data) == 1 and data[0] == 0:
            raise DriverIOError("the drive rebooted (boot-up message) during operation",
                                device=f"cia402 node {self.ids[i]}")
        return 0

    def feedback(self, pos: list[int], vel: list[int], sw: list[int]) -> DriveFeedback:
        scale = self.scale
        fault = None
        if self.statusword:
            for i, word in enumerate(sw):
                state = state_of(word)
                if state != "OPERATION ENABLED":
                    fault = f"cia402 node {self.ids[i]}: statusword 0x{word:04X} ({state})"
                    break
        mul = operator.mul
        rates = self._no_rates if self.torque_in_1 else tuple(map(mul, vel, scale))
        if self.torque_mapped:
            per = self.from_permille
            return DriveFeedback(tuple(map(mul, pos, scale)), rates, fault,
                                 tuple(sw) if self.statusword else (),
                                 tuple(map(mul, self.sent, per)), tuple(map(mul, self.tq, per)))
        return DriveFeedback(tuple(map(mul, pos, scale)), rates, fault,
                             tuple(sw) if self.statusword else ())


def _bad_frame(nid: int, cob: int, data: Any, expected: str) -> DriverIOError:
    return DriverIOError(
        f"malformed frame 0x{cob:03X} with {len(data)} bytes ({bytes(data).hex()}); "
        "no reading taken from it",
        device=f"cia402 node {nid}", expected=expected,
    )


# ---------------------------------------------------------------------------- the driver
class Cia402Drives(ReelDriveDriver):
    """The reel drives as CiA 402 nodes on one CAN bus (see the module docstring).

    Args:
        config: The drives' configuration.
        name: Name in messages.

    Every method raises only :class:`~cablehaptics.errors.DriverError` subclasses.
    """

    def __init__(self, config: Cia402Config, *, name: str = "cia402") -> None:
        self.config = config
        self.name = name
        self.address = config.address
        self.n_drives = config.n_drives
        self.load: BusLoad | None = None
        self._bus: Any = None
        self._network: Any = None
        self._nodes: list[Any] = []
        self._codec: _Codec | None = None
        self._batch: Any = None
        self._lean = False  # the bus has the lean socketcand fast path (read_frames)
        self._stale = False  # a period timed out: drain its late frames first
        self._loop_hb = config.loop_heartbeat
        self._cycling = False  # the cyclic exchange owns the bus (canopen's notifier stopped)
        self._loop_beats = False  # cycle() has run since enable(): it sends the heartbeat
        self._enabled = False
        self._send_lock = threading.Lock()
        self._hb_stop = threading.Event()
        self._hb_thread: threading.Thread | None = None
        self._hb_period = config.heartbeat_ms * 0.5e-3
        self._hb_due = 0.0
        self.stats = {"cycles": 0, "timeouts": 0, "heartbeat_errors": 0}
        self.last_cycle_time = 0.0  # [s], see cycle()
        self.last_wait_time = 0.0
        n = config.n_drives
        self._pos = [0] * n
        self._vel = [0] * n
        self._sw = [0] * n
        self._seen = [0] * n
        self._pending = False  # a SYNC sent whose answers are not taken yet
        self._deadline = 0.0  # [s] time.monotonic() by which they must have arrived
        self._start_time = 0.0  # [s] wall time of the last start_cycle

    # ------------------------------------------------------------------ bring-up
    def open(self) -> None:
        """Connect, reset the nodes, write and read back the mapping, configure the heartbeat,
        start the nodes (NMT operational, Switch on disabled, mode 10)."""
        if self._bus is not None:
            return
        self.load = _check_bus_load(self.config)
        try:
            import can
            import canopen
        except ImportError as exc:
            raise DriverNotAvailableError(
                f"a library is missing ({exc.name})", device=self.name, address=self.address,
                expected="pip install 'cablehaptics[hardware]'",
            ) from exc
        cfg = self.config
        self._bus = open_bus(cfg.interface, cfg.channel, host=cfg.host, port=cfg.port,
                             bitrate=cfg.bitrate, device=self.name)
        try:
            self._bring_up(can, canopen)
        except DriverIOError as exc:  # a malformed answer during bring-up
            self._disconnect()
            raise DriverInitializationError(
                f"bring-up failed: {exc}", device=self.name, address=self.address,
                code=exc.code) from exc
        except DriverError:
            self._disconnect()
            raise
        except Exception as exc:  # canopen/python-can errors: never let them out
            self._disconnect()
            raise DriverInitializationError(
                f"bring-up failed ({type(exc).__name__}: {exc})", device=self.name,
                address=self.address,
            ) from exc

    def _bring_up(self, can: Any, canopen: Any) -> None:
        cfg = self.config
        _quiet_canopen_fallback_warnings()
        net = canopen.Network(self._bus)
        net.NOTIFIER_CYCLE = 0.02
        net.send_lock = self._send_lock
        self._network = net
        booted: set[int] = set()
        boot_event = threading.Condition()

        def on_boot(can_id: int, data: bytearray, stamp: float) -> None:
            if len(data) == 1 and data[0] == 0:
                with boot_event:
                    booted.add(can_id - 0x700)
                    boot_event.notify_all()

        od = _object_dictionary(canopen)
        for nid in cfg.node_ids:
            node = canopen.BaseNode402(nid, od)
            node.sdo.RESPONSE_TIMEOUT = cfg.sdo_timeout
            node.TIMEOUT_SWITCH_STATE_SINGLE = max(0.4, 2 * cfg.sdo_timeout)
            node.TIMEOUT_SWITCH_STATE_FINAL = max(0.8, 4 * cfg.sdo_timeout)
            net.add_node(node)
            net.subscribe(0x700 + nid, on_boot)
            self._nodes.append(node)
        net.connect()
        self._start_heartbeat_thread(can)
        net.nmt.send_command(0x81)  # reset node, all nodes: a fresh session
        deadline = time.monotonic() + max(1.0, 5 * cfg.sdo_timeout)
        with boot_event:
            while len(booted) < cfg.n_drives and time.monotonic() < deadline:
                boot_event.wait(0.05)
        missing = [nid for nid in cfg.node_ids if nid not in booted]
        for nid in cfg.node_ids:
            net.unsubscribe(0x700 + nid, on_boot)
        if missing:
            raise DriverInitializationError(
                f"no boot-up message after NMT reset from node(s) {missing}",
                device=self.name, address=self.address,
                expected=f"CiA 402 drives with node ids {list(cfg.node_ids)} on the bus",
            )
        rated, limits = [], []
        for node in self._nodes:
            r, lim = self._configure(node)
            rated.append(r)
            limits.append(lim)
        self._codec = _Codec(cfg, rated, limits, can)
        # socketcand: one TCP write per period, all frames at once, and one parse of every
        # frame that arrived per read (the lean client); python-can's own socketcand bus: its
        # writer, all frames at once
        self._lean = callable(getattr(self._bus, "read_frames", None))
        self._batch = getattr(self._bus, "_tcp_send", None) if cfg.interface == "socketcand" \
            else None
        net.nmt.send_command(0x01)  # start, all nodes
        self._beat_now()  # a consumer starts monitoring at the first heartbeat it receives

    def _configure(self, node: Any) -> tuple[int, int]:
        """Check and configure one drive in pre-operational; returns (rated [mN m], max)."""
        cfg = self.config
        nid = node.id
        dev = f"cia402 node {nid}"
        device_type = self._read(node, 0x1000, 0, "<I")
        if device_type & 0xFFFF != 402:
            raise DriverInitializationError(
                f"device type 0x{device_type:08X} is not a CiA 402 drive", device=dev,
                address=self.address, expected="device profile 402 in 0x1000")
        modes = self._read(node, 0x6502, 0, "<I")
        if not modes & (1 << 9):
            raise DriverInitializationError(
                f"supported drive modes 0x6502 = 0x{modes:08X} lack cyclic synchronous torque",
                device=dev, address=self.address, expected="bit 9 (mode 10) set")
        rated = self._read(node, 0x6076, 0, "<I")
        if abs(rated - cfg.rated_torque * 1000.0) > 0.5:
            raise DriverInitializationError(
                f"rated torque 0x6076 = {rated} mN m differs from the configuration's "
                f"rated_torque = {cfg.rated_torque:g} N m", device=dev, address=self.address,
                expected="the drive's rated torque in [hardware.drives] rated_torque")
        max_torque = self._read(node, 0x6072, 0, "<H")
        rpdos = {0: (_RPDO1 + nid, [_MAP_TORQUE])}
        first = _MAP_TORQUE_ACTUAL if cfg.torque_actual == "tpdo1" else _MAP_VELOCITY
        tpdos = {0: (_TPDO1 + nid, [_MAP_POSITION, first])}
        second = ([_MAP_STATUSWORD] if cfg.statusword_pdo else []) + (
            [_MAP_TORQUE_ACTUAL] if cfg.torque_actual == "tpdo2" else [])
        if second:
            tpdos[1] = (_TPDO2 + nid, second)
        for comm, mapping, table in ((0x1400, 0x1600, rpdos), (0x1800, 0x1A00, tpdos)):
            for k in range(4):
                if k in table:
                    self._write_pdo(node, comm + k, mapping + k, *table[k])
                else:
                    cob = self._read(node, comm + k, 1, "<I")
                    self._write(node, comm + k, 1, "<I", cob | _INVALID)
        self._write(node, 0x1017, 0, "<H", 0)  # the TPDOs are the drives' life sign
        self._write(node, 0x1016, 1, "<I", cfg.controller_id << 16 | cfg.heartbeat_ms)
        self._write(node, 0x1006, 0, "<I", round(1e6 / cfg.rate))
        self._write(node, 0x6071, 0, "<h", 0)
        self._write(node, 0x6060, 0, "<b", _CST)
        deadline = time.monotonic() + max(0.5, cfg.sdo_timeout)
        while True:
            shown = self._read(node, 0x6061, 0, "<b")
            if shown == _CST:
                break
            if time.monotonic() > deadline:
                raise DriverInitializationError(
                    f"modes of operation display 0x6061 = {shown} after writing 0x6060 = 10",
                    device=dev, address=self.address,
                    expected="10 (cyclic synchronous torque)")
            time.sleep(0.005)
        return rated, max_torque

    def _write_pdo(self, node: Any, comm: int, mapping: int, cob: int, entries: list[int]) -> None:
        self._write(node, comm, 1, "<I", cob | _INVALID)
        self._write(node, mapping, 0, "<B", 0)
        for s, entry in enumerate(entries, start=1):
            self._write(node, mapping, s, "<I", entry)
        self._write(node, mapping, 0, "<B", len(entries))
        self._write(node, comm, 2, "<B", 1)  # synchronous, every SYNC
        self._write(node, comm, 1, "<I", cob)
        back = [self._read(node, mapping, s, "<I")
                for s in range(1, self._read(node, mapping, 0, "<B") + 1)]
        back_cob = self._read(node, comm, 1, "<I")
        back_type = self._read(node, comm, 2, "<B")
        if back != entries or back_cob != cob or back_type != 1:
            raise DriverInitializationError(
                f"PDO 0x{comm:04X}/0x{mapping:04X} read back as COB-ID 0x{back_cob:08X}, "
                f"type {back_type}, mapping {[f'0x{v:08X}' for v in back]}",
                device=f"cia402 node {node.id}", address=self.address,
                expected=f"COB-ID 0x{cob:08X}, type 1, mapping "
                         f"{[f'0x{v:08X}' for v in entries]}")

    def _read(self, node: Any, index: int, sub: int, fmt: str) -> int:
        raw = self._sdo(node, "upload", index, sub)
        size = struct.calcsize(fmt)
        if len(raw) < size:
            raise DriverInitializationError(
                f"SDO upload of 0x{index:04X} sub {sub} returned {len(raw)} bytes",
                device=f"cia402 node {node.id}", address=self.address,
                expected=f"{size} bytes")
        return struct.unpack_from(fmt, raw)[0]

    def _write(self, node: Any, index: int, sub: int, fmt: str, value: int) -> None:
        self._sdo(node, "download", index, sub, struct.pack(fmt, value))

    def _sdo(self, node: Any, op: str, index: int, sub: int, data: bytes = b"") -> bytes:
        from canopen.sdo import SdoAbortedError, SdoCommunicationError

        try:
            if op == "upload":
                return node.sdo.upload(index, sub)
            node.sdo.download(index, sub, data)
            return b""
        except SdoAbortedError as exc:
            raise DriverInitializationError(
                f"SDO {op} of 0x{index:04X} sub {sub} aborted: {exc}",
                device=f"cia402 node {node.id}", address=self.address, code=exc.code,
            ) from exc
        except SdoCommunicationError as exc:
            raise DriverTimeoutError(
                f"no SDO answer for the {op} of 0x{index:04X} sub {sub} ({exc})",
                device=f"cia402 node {node.id}", address=self.address,
                expected=f"an answer within {self.config.sdo_timeout:g} s",
            ) from exc
        except Exception as exc:  # a malformed answer trips canopen's parser (struct.error)
            raise DriverIOError(
                f"malformed SDO answer to the {op} of 0x{index:04X} sub {sub} "
                f"({type(exc).__name__}: {exc})", device=f"cia402 node {node.id}",
                address=self.address, expected="a CiA 301 SDO answer",
            ) from exc

    # ------------------------------------------------------------------ state machine
    def enable(self) -> None:
        """Bring every drive to Operation Enabled at zero torque (fault reset when needed)."""
        self._require_open()
        self._leave_cycling()
        self._beat_now()  # every drive monitors the heartbeat before it can produce torque
        for node in self._nodes:
            self._write(node, 0x6071, 0, "<h", 0)
            self._set_state(node, "OPERATION ENABLED", DriverInitializationError)
        self._enabled = True
        self._enter_cycling()

    def quick_stop(self) -> None:
        """Quick stop every drive (controlword 0x0002): Operation enabled -> Quick stop active,
        other states -> Switch on disabled; torque off."""
        self._require_open()
        self._leave_cycling()
        errors = []
        for node in self._nodes:
            try:
                self._write(node, 0x6040, 0, "<H", 0x0002)
            except DriverError as exc:
                errors.append(exc)
        self._enabled = False
        if errors:
            raise DriverIOError(f"quick stop not confirmed by {len(errors)} drive(s): "
                                f"{errors[0]}", device=self.name, address=self.address)

    def disable(self) -> None:
        """Every drive to Switch on disabled (controlword 0x0000, disable voltage); a drive in
        Fault stays there (its torque is off)."""
        self._require_open()
        self._leave_cycling()
        errors = []
        for node in self._nodes:
            try:
                self._write(node, 0x6071, 0, "<h", 0)
                self._write(node, 0x6040, 0, "<H", 0x0000)
                sw = self._read(node, 0x6041, 0, "<H")
                if state_of(sw) not in ("SWITCH ON DISABLED", "FAULT"):
                    raise DriverIOError(f"statusword 0x{sw:04X} ({state_of(sw)}) after "
                                        "disable voltage", device=f"cia402 node {node.id}",
                                        expected="SWITCH ON DISABLED")
            except DriverError as exc:
                errors.append(exc)
        self._enabled = False
        if errors:
            raise DriverIOError(f"disable failed on {len(errors)} drive(s): {errors[0]}",
                                device=self.name, address=self.address)

    def states(self) -> list[str]:
        """The CiA 402 state of every drive, read by SDO (leaves the cyclic exchange)."""
        self._require_open()
        self._leave_cycling()
        return [state_of(self._read(node, 0x6041, 0, "<H")) for node in self._nodes]

    def _set_state(self, node: Any, target: str, error: type[DriverError]) -> None:
        from canopen.sdo.exceptions import SdoError

        try:
            node.state = target
        except (RuntimeError, ValueError, SdoError) as exc:
            try:
                sw = self._read(node, 0x6041, 0, "<H")
                now = f"statusword 0x{sw:04X} ({state_of(sw)})"
            except DriverError:
                now = "statusword unreadable"
            code = self._read_error_code(node)
            raise error(f"refused the transition to {target}: {now} ({exc})",
                        device=f"cia402 node {node.id}", address=self.address,
                        expected=target, code=code) from exc

    def _read_error_code(self, node: Any) -> int | None:
        try:
            return self._read(node, 0x603F, 0, "<H") or None
        except DriverError:
            return None

    # ------------------------------------------------------------------ cyclic exchange
    def cycle(self, torques: Sequence[float]) -> DriveFeedback:
        """One period: RPDO1 torques to every drive, SYNC, then every drive's TPDO(s)
        (:meth:`start_cycle` then :meth:`finish_cycle`).

        Raises:
            DriverTimeoutError: A drive's TPDO did not arrive within ``sync_timeout``.
            DriverIOError: An EMCY, a malformed TPDO, a rebooted drive, or a bus failure.
        """
        self.start_cycle(torques)
        return self.finish_cycle()

    def start_cycle(self, torques: Sequence[float]) -> None:
        """The first half of :meth:`cycle`: the RPDO1 torques to every drive and the SYNC
        (and the controller's heartbeat when due), in one write; returns without waiting for
        the drives' answers, which :meth:`finish_cycle` takes (the caller may work meanwhile;
        the drives sample their positions at the SYNC, so the feedback is the same whenever it
        is taken). A pending exchange is finished first.

        Raises:
            DriverIOError: Not enabled, a non-finite torque, or a bus failure.
            DriverTimeoutError, DriverIOError: From finishing a pending exchange.
        """
        if self._pending:
            self.finish_cycle()
        t_start = time.perf_counter()
        codec = self._codec
        if codec is None or not self._enabled:
            raise DriverIOError("cycle() before enable()", device=self.name,
                                address=self.address, expected="open() and enable() first")
        if not self._cycling:
            self._enter_cycling()
        self._loop_beats = True
        now = time.monotonic()
        beat = self._loop_hb and now >= self._hb_due
        lean = self._lean
        bus = self._bus
        try:
            if lean:
                text = (codec.encode_bytes(torques, beat) if bus.fast
                        else codec.encode_text(torques, beat))
            else:
                codec.encode(torques)
        except ValueError as exc:
            raise DriverIOError(str(exc), device=self.name, address=self.address,
                                expected=f"{self.n_drives} finite torques [N m]") from exc
        seen = self._seen
        try:
            if self._stale:  # after a timeout: late TPDOs of that period must not count here
                pos, vel, sw = self._pos, self._vel, self._sw
                if lean:
                    while old_frames := bus.read_frames(0.0):
                        for cob, data in old_frames:
                            codec.decode_frame(cob, data, pos, vel, sw, seen)
                else:
                    while (old := bus.recv(0.0)) is not None:
                        codec.decode(old, pos, vel, sw, seen)
                self._stale = False
            for i in range(len(seen)):
                seen[i] = 0
            if beat:
                self._hb_due = now + self._hb_period
            with self._send_lock:
                if lean:
                    if bus.fast:
                        bus.send_bytes(text)
                    else:
                        bus.send_text(text)
                elif self._batch is not None:
                    self._batch(codec.socketcand_text(beat))
                else:
                    for msg in codec.rpdo:
                        bus.send(msg)
                    bus.send(codec.sync)
                    if beat:
                        bus.send(codec.heartbeat)
        except DriverError:
            raise
        except Exception as exc:  # python-can errors
            raise DriverIOError(f"CAN bus failed ({type(exc).__name__}: {exc})",
                                device=self.name, address=self.address) from exc
        self._deadline = time.monotonic() + self.config.sync_timeout
        self._pending = True
        self._start_time = time.perf_counter() - t_start

    @property
    def pending(self) -> bool:
        """Whether a SYNC was sent whose answers :meth:`finish_cycle` has not taken yet."""
        return self._pending

    def finish_cycle(self) -> DriveFeedback:
        """The second half of :meth:`cycle`: every drive's TPDO(s) of the last SYNC, within
        ``sync_timeout`` of it; the drives' feedback.

        Raises:
            DriverIOError: No SYNC pending (no :meth:`start_cycle`), an EMCY, a malformed TPDO,
                a rebooted drive, or a bus failure.
            DriverTimeoutError: A drive's TPDO did not arrive within ``sync_timeout``.
        """
        clock = time.perf_counter
        t_start = clock()
        if not self._pending:
            raise DriverIOError("finish_cycle() without start_cycle()", device=self.name,
                                address=self.address, expected="start_cycle() first")
        self._pending = False
        codec = self._codec
        bus = self._bus
        seen = self._seen
        pos, vel, sw = self._pos, self._vel, self._sw
        deadline = self._deadline
        lean = self._lean
        decode_frame = codec.decode_frame
        waited = 0.0
        got = 0
        try:
            while got < codec.expected:
                now = time.monotonic()
                if self._loop_hb and now >= self._hb_due:  # a long wait keeps beating
                    self._hb_due = now + self._hb_period
                    with self._send_lock:
                        bus.send(codec.heartbeat)
                left = deadline - now
                wait = self._hb_due - now if self._loop_hb else left
                if wait > left:
                    wait = left
                t_wait = clock()
                if lean:
                    frames = bus.read_frames(wait if wait > 0.0 else 0.0)
                    waited += clock() - t_wait
                    if not frames:
                        if left <= 0.0:
                            break
                        continue
                    for cob, data in frames:
                        got += decode_frame(cob, data, pos, vel, sw, seen)
                    continue
                msg = bus.recv(wait if wait > 0.0 else 0.0)
                waited += clock() - t_wait
                if msg is None:
                    if left <= 0.0:
                        break
                    continue
                got += codec.decode(msg, pos, vel, sw, seen)
        except DriverError:
            self._stale = True
            raise
        except Exception as exc:  # python-can errors
            self._stale = True
            raise DriverIOError(f"CAN bus failed ({type(exc).__name__}: {exc})",
                                device=self.name, address=self.address) from exc
        if got < codec.expected:
            self.stats["timeouts"] += 1
            self._stale = True
            want = 3 if codec.tpdo2 else 1
            missing = [nid for nid, s in zip(codec.ids, seen, strict=True) if s != want]
            raise DriverTimeoutError(
                f"no TPDO from node(s) {missing} after the SYNC", device=self.name,
                address=self.address,
                expected=f"every drive's feedback within {self.config.sync_timeout * 1e3:g} ms")
        self.stats["cycles"] += 1
        fb = codec.feedback(pos, vel, sw)
        #: The last cycle's wall time [s] (its two halves) and the part of it spent in the
        #: bus's receive (waiting for the drives' frames, and the transport's own parsing of
        #: them).
        self.last_cycle_time, self.last_wait_time = self._start_time + clock() - t_start, waited
        return fb

    def _enter_cycling(self) -> None:
        net = self._network
        if net is not None and net.notifier is not None:
            net.notifier.stop(1.0)
            net.notifier = None
        self._cycling = True
        self._hb_due = 0.0

    def _leave_cycling(self) -> None:
        if self._pending:  # its answers are no longer taken: a later cycle drains them
            self._pending = False
            self._stale = True
        if not self._cycling:
            return
        import can

        self._cycling = self._loop_beats = False
        net = self._network
        net.notifier = can.Notifier(self._bus, net.listeners, net.NOTIFIER_CYCLE)

    # ------------------------------------------------------------------ heartbeat
    def _start_heartbeat_thread(self, can: Any) -> None:
        msg = can.Message(arbitration_id=0x700 + self.config.controller_id, data=b"\x05",
                          is_extended_id=False)
        bus, lock, stop, period = self._bus, self._send_lock, self._hb_stop, self._hb_period
        loop_heartbeat = self.config.loop_heartbeat

        def beat() -> None:
            while not stop.wait(period):
                if self._loop_beats and loop_heartbeat:
                    continue  # cycle() beats; a stalled loop stops beating
                try:
                    with lock:
                        bus.send(msg)
                except Exception:  # a hiccup must not end the heartbeat; close() stops it
                    self.stats["heartbeat_errors"] += 1

        with lock:
            bus.send(msg)
        self._hb_thread = threading.Thread(target=beat, name="cia402-heartbeat", daemon=True)
        self._hb_thread.start()

    def _beat_now(self) -> None:
        if self._codec is None:
            return
        try:
            with self._send_lock:
                self._bus.send(self._codec.heartbeat)
        except Exception as exc:
            raise DriverIOError(f"cannot send the heartbeat ({exc})", device=self.name,
                                address=self.address) from exc

    # ------------------------------------------------------------------ teardown
    def close(self) -> None:
        """Zero torque, disable, stop the nodes' PDOs (NMT pre-operational), disconnect;
        idempotent. Raises DriverIOError after disconnecting if a drive did not confirm."""
        if self._bus is None:
            return
        first: DriverError | None = None
        if self._codec is not None and self._network is not None:
            if self._enabled and self._cycling:
                try:  # zero torque at once; the disable below is what must succeed
                    self.cycle([0.0] * self.n_drives)
                except DriverError:
                    pass
            try:
                self.disable()
            except DriverError as exc:
                first = exc
            try:
                self._leave_cycling()
                self._network.nmt.send_command(0x80)
            except Exception as exc:
                first = first or DriverIOError(f"NMT pre-operational failed ({exc})",
                                               device=self.name, address=self.address)
        self._disconnect()
        if first is not None:
            raise DriverIOError(f"close did not complete cleanly: {first}", device=self.name,
                                address=self.address)

    def _disconnect(self) -> None:
        self._hb_stop.set()
        if self._hb_thread is not None:
            self._hb_thread.join(1.0)
        net, bus = self._network, self._bus
        self._network = self._bus = self._codec = None
        self._nodes = []
        self._cycling = self._enabled = self._loop_beats = False
        try:
            if net is not None and net.notifier is not None:
                net.notifier.stop(1.0)
        except Exception:
            pass
        try:
            if bus is not None:
                bus.shutdown()
        except Exception:
            pass

    def _require_open(self) -> None:
        if self._bus is None:
            raise DriverIOError("the driver is not open", device=self.name,
                                address=self.address, expected="open() first")

    def __enter__(self) -> Cia402Drives:
        self.open()
        return self

    def __exit__(self, exc_type: object, exc: object, tb: object) -> None:
        try:
            self.close()
        except DriverError:
            if exc_type is None:
                raise  # else the error in flight is the one to see


# ---------------------------------------------------------------------------- helpers
def _object_dictionary(canopen: Any) -> Any:
    """The few objects canopen's BaseNode402 needs typed (controlword, statusword, modes)."""
    from canopen.objectdictionary import ODVariable, datatypes

    od = canopen.ObjectDictionary()
    for index, name, kind in ((0x6040, "Controlword", datatypes.UNSIGNED16),
                              (0x6041, "Statusword", datatypes.UNSIGNED16),
                              (0x6060, "Modes of operation", datatypes.INTEGER8),
                              (0x6061, "Modes of operation display", datatypes.INTEGER8),
                              (0x6502, "Supported drive modes", datatypes.UNSIGNED32)):
        var = ODVariable(name, index, 0)
        var.data_type = kind
        var.access_type = "rw"
        od.add_object(var)
    return od


class _DropFallbackWarnings(logging.Filter):
    def filter(self, record: logging.LogRecord) -> bool:
        return "is not a configured TPDO" not in record.getMessage()


def _quiet_canopen_fallback_warnings() -> None:
    """BaseNode402 warns on every statusword read by SDO; that is this driver's design."""
    log = logging.getLogger("canopen.profiles.p402")
    if not any(isinstance(f, _DropFallbackWarnings) for f in log.filters):
        log.addFilter(_DropFallbackWarnings())


def benchmark_codec(n_drives: int = 4, periods: int = 2000, *, repeats: int = 5,
                    torque_actual: str = "off") -> dict:
    """Cost of the cyclic path's own code per period, without waiting on the wire.

    Times, for ``n_drives`` drives, encoding the torques into the pre-built RPDO frames and
    decoding one TPDO1 per drive into payouts and rates (:class:`_Codec`, exactly what
    :meth:`Cia402Drives.cycle` runs), and separately what the socketcand transport adds: the
    driver's one-string text of the period's frames (``socketcand_send_text_us``) and
    python-can's parsing of the ``n_drives`` received frames (``socketcand_recv_parse_us``).
    A SocketCAN or PCAN interface has its own, different per-frame cost instead.
    ``torque_actual = "tpdo1"`` times the 6-byte TPDO1 with the torque actual value (and the
    feedback's torque tuples) instead.

    ``lean_socketcand_us`` is the whole codec of the driver's socketcand fast path instead
    (:meth:`_Codec.encode_text`, the lean client's :func:`~.socketcand_bus.parse_frames` of
    the ``n_drives`` frames' text, :meth:`_Codec.decode_frame`, the feedback).

    Returns:
        ``codec_us``, ``socketcand_send_text_us``, ``socketcand_recv_parse_us``,
        ``lean_socketcand_us``: medians over ``repeats`` runs of the per-period cost [us];
        ``n_drives``, ``periods``.
    """
    import can
    from can.interfaces.socketcand import socketcand as sc

    from .socketcand_bus import parse_frames

    cfg = Cia402Config(node_ids=tuple(range(1, n_drives + 1)),
                       counts_per_turn=(16384,) * n_drives,
                       direction=tuple(1 if i % 2 else -1 for i in range(n_drives)),
                       torque_actual=torque_actual)
    codec = _Codec(cfg, [500] * n_drives, [3000] * n_drives, can)
    layout = "<ih" if torque_actual == "tpdo1" else "<ii"
    rx = [can.Message(arbitration_id=_TPDO1 + nid, data=struct.pack(layout, 1000 * nid, -nid),
                      is_extended_id=False) for nid in cfg.node_ids]
    torques = [0.1 * (i + 1) for i in range(n_drives)]
    pos, vel, sw, seen = [0] * n_drives, [0] * n_drives, [0] * n_drives, [0] * n_drives
    texts = [f"< frame {m.arbitration_id:03X} 1.000000 {bytes(m.data).hex()} >" for m in rx]
    clock = time.perf_counter
    codec_runs, send_runs, recv_runs, lean_runs = [], [], [], []
    text = "".join(texts)
    for _ in range(repeats):
        t0 = clock()
        for _ in range(periods):
            codec.encode(torques)
            for i in range(n_drives):
                seen[i] = 0
            for m in rx:
                codec.decode(m, pos, vel, sw, seen)
            codec.feedback(pos, vel, sw)
        codec_runs.append((clock() - t0) / periods * 1e6)
        t0 = clock()
        for _ in range(periods):
            codec.socketcand_text(False).encode("ascii")
        send_runs.append((clock() - t0) / periods * 1e6)
        t0 = clock()
        for _ in range(periods):
            for t in texts:
                sc.convert_ascii_message_to_can_message(t)
        recv_runs.append((clock() - t0) / periods * 1e6)
        t0 = clock()
        for _ in range(periods):
            codec.encode_text(torques, False).encode("ascii")
            for i in range(n_drives):
                seen[i] = 0
            frames: list = []
            parse_frames(text, frames)
            for cob, data in frames:
                codec.decode_frame(cob, data, pos, vel, sw, seen)
            codec.feedback(pos, vel, sw)
        lean_runs.append((clock() - t0) / periods * 1e6)
    return {"codec_us": statistics.median(codec_runs),
            "socketcand_send_text_us": statistics.median(send_runs),
            "socketcand_recv_parse_us": statistics.median(recv_runs),
            "lean_socketcand_us": statistics.median(lean_runs),
            "n_drives": n_drives, "periods": periods}
