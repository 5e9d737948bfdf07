"""ODrive motor controllers over CAN (the CANSimple protocol), in torque control.

CANSimple (ODrive firmware 0.6; the heartbeat's first five bytes read the same in 0.5) uses
11-bit identifiers ``node_id << 5 | cmd_id`` (node ids 0..63) and little-endian payloads.
The messages this driver uses:

========  ========================  =========  =====================================================
cmd_id    name                      direction  payload
========  ========================  =========  =====================================================
0x01      Heartbeat                 drive ->   axis_error u32, axis_state u8, procedure_result u8,
                                               trajectory_done u8 (cyclic, ``heartbeat_ms``)
0x02      Estop                     -> drive   none (axis to IDLE, error ESTOP_REQUESTED)
0x07      Set_Axis_State            -> drive   requested state u32 (1 IDLE, 8 CLOSED_LOOP_CONTROL)
0x09      Get_Encoder_Estimates     drive ->   pos_estimate f32 [turns], vel_estimate f32 [turns/s]
0x0B      Set_Controller_Mode       -> drive   control_mode u32 (1 torque), input_mode u32 (1
                                               passthrough)
0x0E      Set_Input_Torque          -> drive   input_torque f32 [N m], motor side
0x18      Clear_Errors              -> drive   identify u8 (0)
========  ========================  =========  =====================================================

Units and signs: a positive ODrive torque turns the motor toward positive turns; with
``direction`` +1 positive turns pay cable out. So for drive i with sign d_i and drum radius r:
``payout = d_i * pos_estimate * 2 pi r`` [m], ``payout_rate = d_i * vel_estimate * 2 pi r``
[m/s] and the torque sent is ``input_torque = -d_i * tau_i`` for the winding torque tau_i [N m]
(positive pulls cable in), the same convention as the CiA 402 driver.

**The period rule.** CANSimple has no SYNC: a real ODrive sends its encoder estimates at its own
cyclic rate (``encoder_msg_rate_ms``). :meth:`OdriveDrives.cycle` closes a period the same way
in both cases: it sends one Set_Input_Torque per drive, then (with ``sync = true``, the default)
the CANopen SYNC frame 0x080 with no data, then waits until an encoder estimate has arrived
from every drive after the torques were sent (``sync_timeout``, then
:class:`~cablehaptics.errors.DriverTimeoutError` naming the drives that did not answer). The
emulator steps its physics on that SYNC and its ODrive nodes answer it with their estimates, so a
run against the emulator is deterministic. A real ODrive does not use SYNC; set ``sync = false``
on a real rig (then the period ends with each drive's next cyclic estimate) or leave it on: 0x080
is node 4's Get_Version identifier, which a real node 4 may answer with one extra frame per
period (nothing else on the bus uses it). At :meth:`OdriveDrives.open`, with ``sync = true``,
the driver also sends the CANopen NMT "reset node, all nodes" frame (0x000, ``81 00``): it is
how a new controller session restarts the emulated plant at home. ODrives have no NMT; on a
real bus 0x000 is node 0's Get_Version request, so with a node 0 set ``sync = false``.

Faults reported in :class:`~cablehaptics.drivers.base.DriveFeedback.fault`: a non-zero
``axis_error`` in a heartbeat (its bits named), an axis that left CLOSED_LOOP_CONTROL after
:meth:`OdriveDrives.enable`, a heartbeat older than ``heartbeat_timeout``.
``DriveFeedback.statuswords`` holds the axis errors. python-can is imported only in
:meth:`OdriveDrives.open`.
"""

from __future__ import annotations

import math
import struct
import time
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Any

from ..config import Table
from ..errors import (
    ConfigurationError,
    DriverInitializationError,
    DriverIOError,
    DriverTimeoutError,
)
from .base import DriveFeedback, ReelDriveDriver

__all__ = [
    "AXIS_STATE_CLOSED_LOOP",
    "AXIS_STATE_IDLE",
    "CMD",
    "CONTROL_MODE_TORQUE",
    "INPUT_MODE_PASSTHROUGH",
    "ODRIVE_ERRORS",
    "OdriveConfig",
    "OdriveDrives",
    "arbitration_id",
    "describe_axis_error",
    "measure_cycle_cost",
    "split_arbitration_id",
]

#: CANSimple command ids.
CMD = {
    "heartbeat": 0x01,
    "estop": 0x02,
    "set_axis_state": 0x07,
    "get_encoder_estimates": 0x09,
    "set_controller_mode": 0x0B,
    "set_input_torque": 0x0E,
    "clear_errors": 0x18,
}
AXIS_STATE_IDLE = 1
AXIS_STATE_CLOSED_LOOP = 8
CONTROL_MODE_TORQUE = 1
INPUT_MODE_PASSTHROUGH = 1
#: ODrive 0.6 ``ODriveError`` bits (axis_error in the heartbeat).
ODRIVE_ERRORS = {
    0x00000001: "INITIALIZING",
    0x00000002: "SYSTEM_LEVEL",
    0x00000004: "TIMING_ERROR",
    0x00000008: "MISSING_ESTIMATE",
    0x00000010: "BAD_CONFIG",
    0x00000020: "DRV_FAULT",
    0x00000040: "MISSING_INPUT",
    0x00000100: "DC_BUS_OVER_VOLTAGE",
    0x00000200: "DC_BUS_UNDER_VOLTAGE",
    0x00000400: "DC_BUS_OVER_CURRENT",
    0x00000800: "DC_BUS_OVER_REGEN_CURRENT",
    0x00001000: "CURRENT_LIMIT_VIOLATION",
    0x00002000: "MOTOR_OVER_TEMP",
    0x00004000: "INVERTER_OVER_TEMP",
    0x00008000: "VELOCITY_LIMIT_VIOLATION",
    0x00010000: "POSITION_LIMIT_VIOLATION",
    0x01000000: "WATCHDOG_TIMER_EXPIRED",
    0x02000000: "ESTOP_REQUESTED",
    0x04000000: "SPINOUT_DETECTED",
    0x08000000: "BRAKE_RESISTOR_DISARMED",
    0x10000000: "THERMISTOR_DISCONNECTED",
    0x40000000: "CALIBRATION_ERROR",
}

_SYNC_ID = 0x080
_NMT_ID = 0x000
_F32 = struct.Struct("<f")
_F32X2 = struct.Struct("<ff")
_U32X2 = struct.Struct("<II")
_U32 = struct.Struct("<I")
_HEARTBEAT = struct.Struct("<IBBB")
_TWO_PI = 2.0 * math.pi


def arbitration_id(node_id: int, cmd_id: int) -> int:
    """The 11-bit CANSimple identifier ``node_id << 5 | cmd_id``."""
    return (node_id << 5) | cmd_id


def split_arbitration_id(arbitration: int) -> tuple[int, int]:
    """``(node_id, cmd_id)`` of an 11-bit CANSimple identifier."""
    return (arbitration >> 5) & 0x3F, arbitration & 0x1F


def describe_axis_error(error: int) -> str:
    """The names of the set bits of an ODrive ``axis_error``, e.g. ``"DRV_FAULT|..."``."""
    names = [name for bit, name in ODRIVE_ERRORS.items() if error & bit]
    unknown = error & ~sum(ODRIVE_ERRORS)
    if unknown:
        names.append(f"0x{unknown:08X}")
    return "|".join(names) or "none"


# --------------------------------------------------------------------------------------------
# configuration


@dataclass(frozen=True, slots=True)
class OdriveConfig:
    """The ``[hardware.drives]`` table for ``type = "odrive"``.

    Attributes:
        interface: python-can interface (``"socketcand"`` for the emulator, ``"socketcan"`` on a
            rig, ``"virtual"`` in unit tests; never ``"udp_multicast"``).
        host: socketcand host (127.0.0.1).
        port: socketcand TCP port.
        channel: CAN channel name.
        bitrate: Bus bit rate [bit/s] (for the bus-load check and hardware interfaces).
        node_ids: CANSimple node id of each drive, in cable order (0..63, distinct).
        direction: Per drive, +1 when positive turns pay cable out, else -1 (one value: the
            same for every drive).
        sync: Send SYNC 0x080 after the torques each period (see the module docstring).
        sync_timeout: Longest wait for the encoder estimates of a period [s].
        heartbeat_ms: The drives' heartbeat period [ms] (``heartbeat_msg_rate_ms``).
        heartbeat_timeout: A drive whose last heartbeat is older is reported lost [s]
            (default 3 heartbeat periods).
        enable_timeout: Longest wait for a state change or the first heartbeats [s].
        rate: Control rate the bus-load check assumes [Hz] (the session's by default).
        reel_radius: Drum radius [m] (turns -> cable length; the device spec's by default).
        max_bus_load: Worst-case bus load refused above this fraction.
        source: The file it came from.
    """

    interface: str = "socketcand"
    host: str | None = "127.0.0.1"
    port: int | None = 29536
    channel: str = "can0"
    bitrate: int = 1_000_000
    node_ids: tuple[int, ...] = (1, 2, 3, 4)
    direction: tuple[int, ...] = (1,)
    sync: bool = True
    sync_timeout: float = 0.002
    heartbeat_ms: float = 100.0
    heartbeat_timeout: float | None = None
    enable_timeout: float = 1.0
    rate: float = 1000.0
    max_bus_load: float = 0.9
    reel_radius: float = 0.02
    source: str | None = None

    def __post_init__(self) -> None:
        src = self.source

        def bad(key, value, expected):
            return ConfigurationError(f"hardware.drives.{key}", value, expected, source=src)

        ids = self.node_ids
        if not ids or any(isinstance(i, bool) or not isinstance(i, int) or not 0 <= i <= 63
                          for i in ids):
            raise bad("node_ids", list(ids), "a non-empty list of CANSimple node ids 0..63")
        if len(set(ids)) != len(ids):
            raise bad("node_ids", list(ids), "distinct node ids")
        if len(self.direction) == 1 and len(ids) > 1:  # one sign for every drive
            object.__setattr__(self, "direction", tuple(self.direction) * len(ids))
        if len(self.direction) != len(ids) or any(d not in (1, -1) for d in self.direction):
            raise bad("direction", list(self.direction), f"+1 or -1, one or {len(ids)} of them")
        if self.interface == "udp_multicast":
            raise bad("interface", self.interface,
                      "socketcand (127.0.0.1), socketcan or a hardware interface "
                      "(udp_multicast leaves the loopback interface)")
        for key in ("sync_timeout", "heartbeat_ms", "enable_timeout", "rate", "bitrate",
                    "reel_radius"):
            v = getattr(self, key)
            if isinstance(v, bool) or not isinstance(v, (int, float)) or not (
                math.isfinite(v) and v > 0
            ):
                raise bad(key, v, "a finite number > 0")
        if self.heartbeat_timeout is not None and not (
            math.isfinite(self.heartbeat_timeout) and self.heartbeat_timeout > 0
        ):
            raise bad("heartbeat_timeout", self.heartbeat_timeout, "a finite number > 0 [s]")
        if not 0 < self.max_bus_load <= 1:
            raise bad("max_bus_load", self.max_bus_load, "a fraction in (0, 1]")

    @property
    def heartbeat_limit(self) -> float:
        """The heartbeat age at which a drive is reported lost [s]."""
        if self.heartbeat_timeout is not None:
            return self.heartbeat_timeout
        return 3e-3 * self.heartbeat_ms

    @classmethod
    def from_table(cls, table: Table | Mapping[str, Any], *, reel_radius: float | None = None,
                   rate: float | None = None, velocity: str | None = None) -> OdriveConfig:
        """Parse ``[hardware.drives]``; unknown keys are rejected.

        Args:
            table: The table.
            reel_radius: Drum radius from the device spec [m], when the table has none.
            rate: Control rate [Hz] from the session, when the table has none.
            velocity: The device's ``velocity`` setting (unused: the estimates carry both).

        Raises:
            ConfigurationError: Naming the file, the field, the value and what was expected.
        """
        if not isinstance(table, Table):
            table = Table(table, "hardware.drives")
        kind = table.string("type", "odrive")
        if kind != "odrive":
            raise table.error("type", kind, '"odrive" for this driver')
        d = cls()
        raw_ids = table.raw("node_ids", list(d.node_ids))
        if not isinstance(raw_ids, list) or not raw_ids or any(
            isinstance(i, bool) or not isinstance(i, int) for i in raw_ids
        ):
            raise table.error("node_ids", raw_ids, "a non-empty list of integer node ids 0..63")
        n = len(raw_ids)
        raw_dir = table.raw("direction", 1)
        if isinstance(raw_dir, int) and not isinstance(raw_dir, bool):
            direction = (raw_dir,) * n
        elif isinstance(raw_dir, list) and len(raw_dir) == n:
            direction = tuple(raw_dir)
        else:
            raise table.error("direction", raw_dir, f"+1 or -1, or a list of {n} of them")
        sync = table.raw("sync", True)
        if not isinstance(sync, bool):
            raise table.error("sync", sync, "true or false")
        interface = table.string("interface", d.interface)
        host = table.raw("host", d.host)
        if host is not None and not isinstance(host, str):
            raise table.error("host", host, "a host name or address")
        port = table.raw("port", d.port)
        if port is not None and (isinstance(port, bool) or not isinstance(port, int)
                                 or not 0 < port <= 65535):
            raise table.error("port", port, "a TCP port 1..65535")
        hb_timeout = table.raw("heartbeat_timeout", None)
        if hb_timeout is not None:
            hb_timeout = table.number("heartbeat_timeout", unit="s", minimum=0,
                                      exclusive_minimum=True)
        cfg = dict(
            interface=interface,
            host=host,
            port=port,
            channel=table.string("channel", d.channel),
            bitrate=table.integer("bitrate", d.bitrate, minimum=1),
            node_ids=tuple(raw_ids),
            direction=direction,
            sync=sync,
            sync_timeout=table.number("sync_timeout", d.sync_timeout, unit="s", minimum=0,
                                      exclusive_minimum=True),
            heartbeat_ms=table.number("heartbeat_ms", d.heartbeat_ms, unit="ms", minimum=0,
                                      exclusive_minimum=True),
            heartbeat_timeout=hb_timeout,
            enable_timeout=table.number("enable_timeout", d.enable_timeout, unit="s",
                                        minimum=0, exclusive_minimum=True),
            rate=table.number("rate", d.rate if rate is None else float(rate), unit="Hz",
                              minimum=0, exclusive_minimum=True),
            reel_radius=table.number("reel_radius",
                                     d.reel_radius if reel_radius is None else float(reel_radius),
                                     unit="m", minimum=0, exclusive_minimum=True),
            max_bus_load=table.number("max_bus_load", d.max_bus_load, minimum=0,
                                      maximum=1, exclusive_minimum=True),
        )
        table.finish()
        return cls(**cfg, source=table.source)

    def schedule(self):
        """The periodic frames of this configuration, for the bus-load check
        (:func:`cablehaptics.drivers.canbus.bus_load`)."""
        from .canbus import FrameSpec

        n = len(self.node_ids)
        frames = [FrameSpec("Set_Input_Torque", 4, n, self.rate),
                  FrameSpec("Get_Encoder_Estimates", 8, n, self.rate),
                  FrameSpec("Heartbeat", 8, n, 1e3 / self.heartbeat_ms)]
        if self.sync:
            frames.insert(1, FrameSpec("SYNC (emulator period)", 0, 1, self.rate))
        return frames


# --------------------------------------------------------------------------------------------
# the driver


class OdriveDrives(ReelDriveDriver):
    """A set of ODrive axes on one CAN bus, one per cable, in torque control.

    Args:
        config: The drives' configuration.
        reel_radius: Drum radius [m] (turns -> cable length); ``config.reel_radius`` if None.
        bus: An already opened python-can bus to use instead of opening one (tests); it is
            not shut down by :meth:`close`.

    See the module docstring for the frames, units, signs and the period rule.
    """

    name = "odrive"

    def __init__(self, config: OdriveConfig, *, reel_radius: float | None = None,
                 bus: Any = None) -> None:
        if reel_radius is None:
            reel_radius = config.reel_radius
        if not (math.isfinite(reel_radius) and reel_radius > 0):
            raise ConfigurationError("reel_radius", reel_radius, "a finite number > 0 [m]",
                                     source=config.source)
        self.config = config
        self.reel_radius = float(reel_radius)
        self.n_drives = len(config.node_ids)
        if config.host is not None and config.interface == "socketcand":
            self.address = f"{config.interface} {config.host}:{config.port} {config.channel}"
        else:
            self.address = f"{config.interface} {config.channel}"
        self._bus = bus
        self._own_bus = bus is None
        self._opened = False
        self._enabled = False
        self._index = {nid: i for i, nid in enumerate(config.node_ids)}
        n = self.n_drives
        self._scale = tuple(d * _TWO_PI * self.reel_radius for d in config.direction)
        self._torque_sign = tuple(-float(d) for d in config.direction)
        self._pos = [math.nan] * n  # turns
        self._vel = [math.nan] * n  # turns/s
        self._fresh = [False] * n
        self._axis_error = [0] * n
        self._axis_state = [0] * n
        self._heartbeat_at = [-math.inf] * n
        self.stats = {"received": 0, "bad": 0, "foreign": 0, "timeouts": 0}
        self._message_cls: Any = None
        #: The bus load of the schedule (:class:`~cablehaptics.drivers.canbus.BusLoad`), set
        #: by :meth:`open` (also when it refuses the configuration).
        self.bus_load: Any = None
        self._torque_ids = tuple(arbitration_id(i, CMD["set_input_torque"])
                                 for i in config.node_ids)

    # -- lifecycle ----------------------------------------------------------------------------

    def open(self) -> None:
        """Check the bus load, open the bus, announce a new session (NMT reset, with ``sync``)
        and wait for a heartbeat from every drive.

        Raises:
            DriverNotAvailableError: python-can is missing.
            DriverInitializationError: Bus load over ``max_bus_load``, the bus cannot be
                opened, or a drive sends no heartbeat within ``enable_timeout`` (at least one
                heartbeat period).
        """
        if self._opened:
            return
        from .canbus import bus_load, open_bus

        cfg = self.config
        load = self.bus_load = bus_load(cfg.schedule(), cfg.bitrate)
        if load.worst_case > cfg.max_bus_load:
            max_rate = cfg.rate * cfg.max_bus_load / load.worst_case
            raise DriverInitializationError(
                f"worst-case bus load {100 * load.worst_case:.1f}% for {self.n_drives} drives "
                f"at {cfg.rate:g} Hz on {cfg.bitrate} bit/s (Set_Input_Torque, "
                f"{'SYNC, ' if cfg.sync else ''}Get_Encoder_Estimates per period, heartbeats; "
                "drives.bus_load.table() lists them)", device=self.name, address=self.address,
                expected=f"at most max_bus_load = {100 * cfg.max_bus_load:.0f}%: a rate of at "
                f"most {max_rate:.0f} Hz, fewer drives per bus (a second bus), a slower "
                "heartbeat or a higher bit rate")
        if self._bus is None:
            self._bus = open_bus(cfg.interface, cfg.channel, host=cfg.host, port=cfg.port,
                                 bitrate=cfg.bitrate, device=self.name)
        try:
            import can
        except ImportError as exc:
            from ..errors import DriverNotAvailableError

            raise DriverNotAvailableError("python-can is not installed", device=self.name,
                                          address=self.address,
                                          expected="pip install 'cablehaptics[hardware]'",
                                          ) from exc
        self._message_cls = can.Message
        self._opened = True
        try:
            if cfg.sync:
                self._send(_NMT_ID, b"\x81\x00")
            wait = max(cfg.enable_timeout, 1.5e-3 * cfg.heartbeat_ms)
            self._pump_until(lambda: all(t > -math.inf for t in self._heartbeat_at), wait)
        except DriverTimeoutError:
            missing = [nid for nid, t in zip(cfg.node_ids, self._heartbeat_at, strict=True)
                       if t == -math.inf]
            self.close()
            raise DriverInitializationError(
                f"no heartbeat from node(s) {missing}", device=self.name, address=self.address,
                expected=f"a CANSimple heartbeat (0x01) from every node within {wait:g} s",
            ) from None
        except DriverIOError:
            self.close()
            raise

    def enable(self, timeout: float | None = None) -> None:
        """Clear errors, torque control with passthrough input at zero torque, closed loop;
        waits until every heartbeat shows CLOSED_LOOP_CONTROL without error (``timeout`` [s],
        default ``enable_timeout`` and at least 1.5 heartbeat periods).

        Raises:
            DriverInitializationError: A drive stays in another state or keeps an error.
        """
        self._require_open()
        for nid in self.config.node_ids:
            self._send(arbitration_id(nid, CMD["clear_errors"]), b"\x00")
            self._send(arbitration_id(nid, CMD["set_controller_mode"]),
                       _U32X2.pack(CONTROL_MODE_TORQUE, INPUT_MODE_PASSTHROUGH))
            self._send(arbitration_id(nid, CMD["set_input_torque"]), _F32.pack(0.0))
        t0 = time.monotonic()
        for nid in self.config.node_ids:
            self._send(arbitration_id(nid, CMD["set_axis_state"]), _U32.pack(
                AXIS_STATE_CLOSED_LOOP))

        def ready() -> bool:
            return all(s == AXIS_STATE_CLOSED_LOOP and e == 0 and t > t0 for s, e, t in zip(
                self._axis_state, self._axis_error, self._heartbeat_at, strict=True))

        try:
            wait = self.config.enable_timeout if timeout is None else timeout
            self._pump_until(ready, max(wait, 1.5e-3 * self.config.heartbeat_ms))
        except DriverTimeoutError:
            bad = [f"node {nid}: state {s}, error {describe_axis_error(e)}"
                   for nid, s, e in zip(self.config.node_ids, self._axis_state,
                                        self._axis_error, strict=True)
                   if s != AXIS_STATE_CLOSED_LOOP or e]
            raise DriverInitializationError(
                "drive(s) did not enter closed loop: " + "; ".join(bad or ["no heartbeat"]),
                device=self.name, address=self.address,
                expected="axis_state 8 (CLOSED_LOOP_CONTROL) and axis_error 0") from None
        self._enabled = True

    def cycle(self, torques: Sequence[float], timeout: float | None = None) -> DriveFeedback:
        """One period (see the period rule in the module docstring).

        Args:
            torques: Winding torque per drive [N m], positive pulls, in cable order.
            timeout: Longest wait for the estimates [s] (default ``sync_timeout``).

        Raises:
            DriverTimeoutError: A drive's estimate did not arrive within ``sync_timeout``.
            DriverIOError: The bus failed, or not open.
        """
        self._require_open()
        if len(torques) != self.n_drives:
            raise DriverIOError(f"{len(torques)} torques for {self.n_drives} drives",
                                device=self.name, address=self.address,
                                expected=f"{self.n_drives} torques")
        self._drain()
        fresh = self._fresh
        for i in range(self.n_drives):
            fresh[i] = False
        for msg in self.encode_torques(torques):
            self._send_message(msg)
        wait = self.config.sync_timeout if timeout is None else timeout
        try:
            self._pump_until(lambda: all(fresh), wait)
        except DriverTimeoutError:
            self.stats["timeouts"] += 1
            missing = [nid for nid, f in zip(self.config.node_ids, fresh, strict=True) if not f]
            raise DriverTimeoutError(
                f"no encoder estimate from node(s) {missing}", device=self.name,
                address=self.address,
                expected=f"Get_Encoder_Estimates from every drive within {wait:g} s of the "
                "torques") from None
        return self.feedback(time.monotonic())

    def quick_stop(self) -> None:
        """Estop every drive (axis to IDLE, torque off, error ESTOP_REQUESTED latched until
        :meth:`enable` clears it)."""
        self._require_open()
        for nid in self.config.node_ids:
            self._send(arbitration_id(nid, CMD["estop"]), b"")
        self._enabled = False

    def disable(self) -> None:
        """Zero torque, then every axis to IDLE."""
        self._require_open()
        for nid in self.config.node_ids:
            self._send(arbitration_id(nid, CMD["set_input_torque"]), _F32.pack(0.0))
            self._send(arbitration_id(nid, CMD["set_axis_state"]), _U32.pack(AXIS_STATE_IDLE))
        self._enabled = False

    def close(self) -> None:
        """Zero torque, IDLE, disconnect; idempotent, never raises."""
        if not self._opened:
            return
        try:
            self.disable()
        except (DriverIOError, OSError):
            pass
        self._opened = False
        self._enabled = False
        if self._own_bus and self._bus is not None:
            try:
                self._bus.shutdown()
            except Exception:  # a foreign bus error must not escape close()
                pass
            self._bus = None

    def __enter__(self) -> OdriveDrives:
        self.open()
        return self

    def __exit__(self, *exc) -> None:
        self.close()

    # -- encoding and decoding (the per-period work, timed by measure_cycle_cost) --------------

    def encode_torques(self, torques: Sequence[float]) -> list[Any]:
        """The period's frames: one Set_Input_Torque per drive (``-d_i * tau_i`` [N m]), then
        SYNC when ``sync``."""
        make = self._message_cls
        sign = self._torque_sign
        pack = _F32.pack
        out = []
        for i, aid in enumerate(self._torque_ids):
            tau = float(torques[i])
            if not math.isfinite(tau):
                raise DriverIOError(f"torque {tau!r} for drive {i}", device=self.name,
                                    address=self.address, expected="finite torques [N m]")
            out.append(make(arbitration_id=aid, data=pack(sign[i] * tau), is_extended_id=False))
        if self.config.sync:
            out.append(make(arbitration_id=_SYNC_ID, data=b"", is_extended_id=False))
        return out

    def handle(self, arbitration: int, data: bytes, extended: bool = False,
               now: float | None = None) -> None:
        """Decode one received frame into the drives' state (public for tests and the cost
        helper). Frames of other nodes or commands are counted as ``foreign``; frames of our
        nodes with a wrong length as ``bad``; neither changes any state."""
        if extended:
            self.stats["foreign"] += 1
            return
        i = self._index.get((arbitration >> 5) & 0x3F)
        if i is None or arbitration > 0x7FF:
            self.stats["foreign"] += 1
            return
        cmd = arbitration & 0x1F
        if cmd == 0x09:
            if len(data) != 8:
                self.stats["bad"] += 1
                return
            pos, vel = _F32X2.unpack(data)
            self._pos[i] = pos
            self._vel[i] = vel
            self._fresh[i] = True
            self.stats["received"] += 1
        elif cmd == 0x01:
            if len(data) < 5 or len(data) > 8:
                self.stats["bad"] += 1
                return
            error = _U32.unpack_from(data)[0]
            self._axis_error[i] = error
            self._axis_state[i] = data[4]
            self._heartbeat_at[i] = time.monotonic() if now is None else now
            self.stats["received"] += 1
        else:
            self.stats["foreign"] += 1  # our own commands echoed by another client, etc.

    def feedback(self, now: float) -> DriveFeedback:
        """The feedback from the decoded state: payouts, rates, the first fault found."""
        scale = self._scale
        pos, vel = self._pos, self._vel
        payout = tuple(pos[i] * scale[i] for i in range(self.n_drives))
        rate = tuple(vel[i] * scale[i] for i in range(self.n_drives))
        fault = None
        limit = self.config.heartbeat_limit
        for i, nid in enumerate(self.config.node_ids):
            err = self._axis_error[i]
            if err:
                fault = f"odrive node {nid}: axis error 0x{err:08X} ({describe_axis_error(err)})"
                break
            if self._enabled and self._axis_state[i] != AXIS_STATE_CLOSED_LOOP:
                fault = f"odrive node {nid}: left closed loop (axis state {self._axis_state[i]})"
                break
            if now - self._heartbeat_at[i] > limit:
                fault = f"odrive node {nid}: heartbeat lost (none for more than {limit:g} s)"
                break
        return DriveFeedback(payout, rate, fault, tuple(self._axis_error))

    def state(self) -> list[dict[str, Any]]:
        """Per drive: node id, axis state, axis error, last position [turns], velocity
        [turns/s]."""
        return [{"node_id": nid, "axis_state": self._axis_state[i],
                 "axis_error": self._axis_error[i], "pos_turns": self._pos[i],
                 "vel_turns": self._vel[i]} for i, nid in enumerate(self.config.node_ids)]

    # -- the bus --------------------------------------------------------------------------------

    def _require_open(self) -> None:
        if not self._opened or self._bus is None:
            raise DriverIOError("not open", device=self.name, address=self.address,
                                expected="open() before use")

    def _send(self, arbitration: int, data: bytes) -> None:
        self._send_message(self._message_cls(arbitration_id=arbitration, data=data,
                                             is_extended_id=False))

    def _send_message(self, msg: Any) -> None:
        try:
            self._bus.send(msg)
        except Exception as exc:  # python-can raises CanError or OSError
            raise DriverIOError(f"CAN send failed ({exc})", device=self.name,
                                address=self.address, expected="a working bus") from None

    def _recv(self, timeout: float) -> Any:
        try:
            return self._bus.recv(timeout)
        except Exception as exc:
            raise DriverIOError(f"CAN receive failed ({exc})", device=self.name,
                                address=self.address, expected="a working bus") from None

    def _take(self, msg: Any) -> None:
        if msg.is_error_frame or msg.is_remote_frame:
            self.stats["foreign"] += 1
            return
        self.handle(msg.arbitration_id, bytes(msg.data), msg.is_extended_id)

    def _drain(self) -> None:
        while True:
            msg = self._recv(0.0)
            if msg is None:
                return
            self._take(msg)

    def _pump_until(self, done, timeout: float) -> None:
        deadline = time.monotonic() + timeout
        while not done():
            remaining = deadline - time.monotonic()
            if remaining <= 0:
                raise DriverTimeoutError("timed out", device=self.name, address=self.address)
            msg = self._recv(remaining)
            if msg is not None:
                self._take(msg)


def measure_cycle_cost(n_drives: int = 4, repeats: int = 2000) -> dict[str, float]:
    """Median cost of the driver's per-period work, excluding the wire [s]: encoding the
    torques (python-can messages included, ``encode``) and decoding ``n_drives`` encoder
    estimates into a :class:`DriveFeedback` (``decode``); ``total`` is their sum. For
    ``bench/hardware.py``. ``socketcand`` is, apart, python-can's own text codec of the
    socketcand transport for the same frames (to ASCII for the sends, from ASCII for the
    replies), which a CAN adapter (socketcan) does not pay.

    Raises:
        DriverNotAvailableError: python-can is missing.
    """
    try:
        import can
        from can.interfaces.socketcand import socketcand as sc
    except ImportError as exc:  # pragma: no cover - the hardware extra is installed in tests
        from ..errors import DriverNotAvailableError

        raise DriverNotAvailableError("python-can is not installed", device="odrive",
                                      expected="pip install 'cablehaptics[hardware]'") from exc
    ids = tuple(range(1, n_drives + 1))
    drv = OdriveDrives(OdriveConfig(node_ids=ids, direction=(1,) * n_drives), reel_radius=0.02)
    drv._message_cls = can.Message
    drv._heartbeat_at = [0.0] * n_drives
    replies = [(arbitration_id(nid, 0x09), _F32X2.pack(0.25 * nid, -0.5)) for nid in ids]
    lines = [f"< frame {aid:03X} 1.000000 {data.hex().upper()} >" for aid, data in replies]
    torques = [0.1 * k for k in range(n_drives)]
    enc, dec, text = [], [], []
    clock = time.perf_counter
    for _ in range(repeats):
        t0 = clock()
        msgs = drv.encode_torques(torques)
        t1 = clock()
        for aid, data in replies:
            drv.handle(aid, data, False, 0.0)
        drv.feedback(0.0)
        t2 = clock()
        for m in msgs:
            sc.convert_can_message_to_ascii_message(m)
        for line in lines:
            sc.convert_ascii_message_to_can_message(line)
        t3 = clock()
        enc.append(t1 - t0)
        dec.append(t2 - t1)
        text.append(t3 - t2)
    for v in (enc, dec, text):
        v.sort()
    half = repeats // 2
    e, d = enc[half], dec[half]
    return {"encode": e, "decode": d, "total": e + d, "socketcand": text[half]}
