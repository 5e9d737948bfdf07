"""An emulated CiA 402 servo drive on a CANopen bus, driving one reel of an emulated rig.

The node implements what the :class:`~cablehaptics.drivers.cia402.Cia402Drives` driver (and any
CANopen master) uses, by the standards' rules (CiA 301 communication, CiA 402 drive profile):

- **NMT**: boot-up message, pre-operational / operational / stopped, reset node (the object
  dictionary back to its defaults) and reset communication (0x1000-0x1FFF back to defaults).
  PDOs are exchanged in operational only; leaving operational in Operation Enabled quick-stops.
- **SDO server**: expedited and segmented upload and download, with the CiA 301 abort codes
  (object or sub-index does not exist, read-only, length mismatch, value range, mapping errors,
  device state, toggle bit). Block transfer is refused (0x05040001).
- **Object dictionary**: 0x1000 device type, 0x1001 error register, 0x1006 cycle period,
  0x1008 name, 0x1016 heartbeat consumer, 0x1017 producer heartbeat, 0x1018 identity,
  0x1400-0x1403 / 0x1600-0x1603 RPDO communication and mapping, 0x1800-0x1803 / 0x1A00-0x1A03
  TPDO communication and mapping, 0x603F error code, 0x6040 controlword, 0x6041 statusword,
  0x605A quick stop option code, 0x6060 / 0x6061 modes of operation (0 none, 4 profile torque,
  10 cyclic synchronous torque), 0x6064 position actual [counts], 0x606C velocity actual
  [counts/s], 0x6071 target torque [per mille of 0x6076], 0x6072 max torque [per mille],
  0x6076 rated torque [mN m], 0x6077 torque actual [per mille], 0x6502 supported modes.
- **PDOs**: the node really uses the mapping written to it (a mapping is changed the CiA 301
  way: COB-ID invalid (bit 31), sub-index 0 = 0, entries, sub-index 0 = n, COB-ID valid).
  Synchronous TPDOs (transmission type 0..240) answer every n-th SYNC; RPDOs are applied when
  they arrive (the rig only advances on SYNC, so this is the synchronous behaviour). An RPDO
  shorter than its mapping is not processed (EMCY 0x8210), a longer one neither (EMCY 0x8220).
  The factory mapping is deliberately not the driver's (RPDO1 = controlword, TPDO1 =
  statusword), so a driver that relies on defaults fails.
- **CiA 402 state machine** (statusword 0x6041, controlword 0x6040): Not ready to switch on ->
  Switch on disabled (automatic), Ready to switch on, Switched on, Operation enabled, Quick stop
  active, Fault reaction active -> Fault (automatic), fault reset on the rising edge of bit 7.
  Torque is produced in Operation enabled only, in mode 4 or 10.
- **Heartbeat consumer** 0x1016 sub 1 (producer node id << 16 | time [ms]): monitoring starts
  at the first heartbeat received from that producer; when none arrives for longer than the
  time, the node sends EMCY 0x8130 and quick-stops (Operation enabled -> Quick stop active).
  **Producer heartbeat** 0x1017 [ms].
- **EMCY** (COB-ID 0x80 + node id): error code, error register (0x1001), five zero bytes;
  "error reset" (code 0) after a fault reset.

Units at the reel: position counts = round(direction * payout / (2 pi radius) * counts_per_turn)
(int32, wrapping), velocity likewise in counts/s. A positive drive torque turns toward positive
counts; with direction +1 (positive counts pay out) a positive drive torque therefore pays cable
out, so the rig's winding torque (positive pulls) is ``-direction * permille / 1000 * rated``.

Injected faults (:meth:`Cia402Node.inject`): ``drive_fault`` (``code``, default 0x2310
over-current: Fault reaction -> Fault, torque off, EMCY), ``torque_ignored`` (the power stage
keeps the torque it holds whatever the target torque says; quick stop and disable still cut it),
``encoder_freeze`` (position stays, velocity reads 0), ``mapping_ignored`` (PDO mapping entries
are acknowledged but not stored, which only a read-back reveals), ``clear``. Injected faults
persist through NMT resets (they are the hardware's); ``clear`` removes them. Lost frames are the
hub's (:meth:`~cablehaptics.emulator.socketcand.SocketcandHub.drop`).

``python -m cablehaptics.emulator.cia402_node`` runs a CAN-only emulator (a hub and one node per
id) and takes commands on stdin (see :func:`main`); the tests use it as the other process.
"""

from __future__ import annotations

import math
import struct
import time
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

from .socketcand import CanFrame

__all__ = ["STATES", "Cia402Node", "Cia402NodeConfig", "ReelRig", "main"]

# ---------------------------------------------------------------------------- the 402 states
NOT_READY = "NOT READY TO SWITCH ON"
SWITCH_ON_DISABLED = "SWITCH ON DISABLED"
READY = "READY TO SWITCH ON"
SWITCHED_ON = "SWITCHED ON"
ENABLED = "OPERATION ENABLED"
QUICK_STOP = "QUICK STOP ACTIVE"
FAULT_REACTION = "FAULT REACTION ACTIVE"
FAULT = "FAULT"

#: Statusword bits 0-6 of each state (bit 4 "voltage enabled" where the power stage is on).
STATES = {
    NOT_READY: 0x0000,
    SWITCH_ON_DISABLED: 0x0040,
    READY: 0x0021,
    SWITCHED_ON: 0x0033,
    ENABLED: 0x0037,
    QUICK_STOP: 0x0017,
    FAULT_REACTION: 0x001F,
    FAULT: 0x0008,
}

_NMT_BOOT, _NMT_STOPPED, _NMT_OPERATIONAL, _NMT_PREOP = 0x00, 0x04, 0x05, 0x7F

# CiA 301 SDO abort codes
_ABORT_TOGGLE = 0x05030000
_ABORT_COMMAND = 0x05040001
_ABORT_WRITE_ONLY = 0x06010001
_ABORT_READ_ONLY = 0x06010002
_ABORT_NO_OBJECT = 0x06020000
_ABORT_NOT_MAPPABLE = 0x06040041
_ABORT_PDO_LENGTH = 0x06040042
_ABORT_LENGTH = 0x06070010
_ABORT_NO_SUB = 0x06090011
_ABORT_RANGE = 0x06090030
_ABORT_STATE = 0x08000022

_FMT = {"U8": "<B", "I8": "<b", "U16": "<H", "I16": "<h", "U32": "<I", "I32": "<i"}

_DEVICE_NAME = "cablehaptics emulated CiA 402 drive"
_SUPPORTED_MODES = (0, 4, 10)
_RX_MAPPABLE = {0x6040, 0x6060, 0x6071}
_TX_MAPPABLE = {0x6041, 0x6061, 0x6064, 0x606C, 0x6077}


@dataclass(frozen=True, slots=True)
class Cia402NodeConfig:
    """The emulated drive's hardware, as the controller's configuration describes it.

    Attributes:
        counts_per_turn: Encoder counts per drum turn.
        reel_radius: Drum radius [m].
        direction: +1 when positive counts pay cable out, -1 otherwise.
        rated_torque: Rated torque, object 0x6076 [N m] (stored in mN m).
        max_torque: Max torque 0x6072 at reset [per mille of rated].
    """

    counts_per_turn: int = 4096
    reel_radius: float = 0.02
    direction: int = 1
    rated_torque: float = 0.5
    max_torque: int = 3000

    def __post_init__(self) -> None:
        if self.direction not in (1, -1):
            raise ValueError(f"direction = {self.direction!r}: expected +1 or -1")
        if self.counts_per_turn < 1 or not self.reel_radius > 0 or not self.rated_torque > 0:
            raise ValueError("counts_per_turn, reel_radius and rated_torque must be positive")


class _Entry:
    __slots__ = ("access", "kind", "value")

    def __init__(self, kind: str, access: str, value: Any) -> None:
        self.kind = kind  # "U8" .. "I32" or "STR"
        self.access = access  # "ro", "rw", "const"
        self.value = value


class ReelRig:
    """A stand-in rig of independent reels (for tests and the CAN-only emulator).

    Each reel integrates I theta_ddot = -tau - b theta_dot (the winding torque tau pulls, the
    cable is slack) with semi-implicit Euler; payout = radius * theta. Same interface as
    :class:`~cablehaptics.emulator.rig.EmulatedRig` as far as the drive nodes use it.
    """

    def __init__(self, n: int, *, radius: float = 0.02, inertia: float = 6.0e-5,
                 damping: float = 2.0e-4, dt: float = 1e-3) -> None:
        self.n_cables = n
        self.radius = radius
        self.inertia = inertia
        self.damping = damping
        self.dt = dt
        self.resets = 0
        self.reset()
        self.resets = 0

    def reset(self) -> None:
        self._theta = [0.0] * self.n_cables
        self._omega = [0.0] * self.n_cables
        self._tau = [0.0] * self.n_cables
        self._t = 0.0
        self.steps = 0
        self.resets += 1

    def set_torque(self, i: int, tau: float) -> None:
        self._tau[i] = float(tau)

    def torque(self, i: int) -> float:
        return self._tau[i]

    def step(self) -> None:
        for i in range(self.n_cables):
            acc = (-self._tau[i] - self.damping * self._omega[i]) / self.inertia
            self._omega[i] += acc * self.dt
            self._theta[i] += self._omega[i] * self.dt
        self._t += self.dt
        self.steps += 1

    def payout(self, i: int) -> float:
        return self.radius * self._theta[i]

    def payout_rate(self, i: int) -> float:
        return self.radius * self._omega[i]

    def time(self) -> float:
        return self._t


class Cia402Node:
    """One emulated CiA 402 drive (CANopen node) on the hub, driving reel ``cable_index``.

    Args:
        node_id: CANopen node id, 1..127.
        rig: The rig (``set_torque``, ``payout``, ``payout_rate``).
        cable_index: Which reel of the rig this drive turns.
        drive_config: Encoder, drum, direction and rated torque of this drive.
        clock: Monotonic clock [s] for the heartbeat timers (tests pass a simulated one).
    """

    def __init__(
        self,
        node_id: int,
        rig: Any,
        cable_index: int,
        drive_config: Cia402NodeConfig | None = None,
        *,
        clock: Callable[[], float] = time.monotonic,
    ) -> None:
        if not 1 <= int(node_id) <= 127:
            raise ValueError(f"node_id = {node_id!r}: expected 1..127")
        self.node_id = int(node_id)
        self.rig = rig
        self.cable_index = int(cable_index)
        self.config = drive_config or Cia402NodeConfig()
        self._clock = clock
        self._count_scale = self.config.direction * self.config.counts_per_turn / (
            2.0 * math.pi * self.config.reel_radius
        )
        self.faults: dict[str, Any] = {}
        self.emcy_sent: list[int] = []
        self.heartbeat_events = 0
        self._pending: list[CanFrame] = []
        self._reset_node(boot=True)

    # ------------------------------------------------------------------ public
    @property
    def state(self) -> str:
        """The CiA 402 state name."""
        return self._state

    @property
    def nmt_state(self) -> int:
        return self._nmt

    @property
    def statusword(self) -> int:
        sw = STATES[self._state] | 0x0200  # bit 9 remote
        if self._state == ENABLED and self._mode in (4, 10):
            sw |= 0x1000  # bit 12: drive follows the target value
        return sw

    def value(self, index: int, sub: int = 0) -> Any:
        """An object's current value (for tests)."""
        self._refresh(index)
        return self._od[(index, sub)].value

    def inject(self, name: str, **params: Any) -> None:
        """Inject a drive-level fault (see the module docstring). Hold the hub's lock."""
        if name == "drive_fault":
            code = int(params.get("code", 0x2310))
            self._fault(code, 0x03 if 0x2000 <= code < 0x3000 else 0x01)
        elif name == "torque_ignored":
            self.faults["torque_ignored"] = True
        elif name == "encoder_freeze":
            self.faults["encoder_freeze"] = (self._od[(0x6064, 0)].value, 0)
        elif name == "mapping_ignored":
            self.faults["mapping_ignored"] = True
        elif name == "clear":
            self.faults.clear()
        else:
            raise ValueError(
                f"fault = {name!r}: expected drive_fault, torque_ignored, encoder_freeze, "
                "mapping_ignored, clear"
            )

    def on_frame(self, frame: CanFrame) -> list[CanFrame]:
        """A frame from the bus; returns this node's replies (and any EMCY it caused)."""
        out = self._handle(frame)
        if self._pending:
            out.extend(self._take_pending())
        return out

    def _handle(self, frame: CanFrame) -> list[CanFrame]:
        if frame.extended:
            return []
        cob, data = frame.cob_id, frame.data
        nid = self.node_id
        if cob == 0x000:
            if len(data) == 2 and data[1] in (0, nid):
                return self._nmt_command(data[0])
            return []
        if cob == 0x600 + nid:
            if self._nmt in (_NMT_PREOP, _NMT_OPERATIONAL) and len(data) == 8:
                reply = self._sdo(data)
                if reply is not None:
                    return [CanFrame(0x580 + nid, reply)]
            return []
        pdo = self._rpdo_by_cob.get(cob)
        if pdo is not None:
            if self._nmt == _NMT_OPERATIONAL:
                return self._receive_rpdo(pdo, data)
            return []
        if cob == self._hb_cob and data:
            self._hb_last = self._clock()
            self._hb_armed = True
        return []

    def on_sync(self) -> list[CanFrame]:
        """A SYNC after the rig stepped: sample the encoder, send the synchronous TPDOs."""
        out = self._take_pending()
        self._sample()
        if self._nmt != _NMT_OPERATIONAL:
            return out
        for k in range(4):
            cob = self._od[(0x1800 + k, 1)].value
            if cob & 0x80000000:
                continue
            ttype = self._od[(0x1800 + k, 2)].value
            if ttype > 240:
                continue
            self._tpdo_sync_count[k] += 1
            if self._tpdo_sync_count[k] >= max(1, ttype):
                self._tpdo_sync_count[k] = 0
                out.append(CanFrame(cob & 0x7FF, self._pack_pdo(0x1A00 + k)))
        return out

    def tick(self, now: float | None = None) -> list[CanFrame]:
        """Timers: automatic 402 transitions, heartbeat consumer and producer."""
        now = self._clock() if now is None else now
        out = self._take_pending()
        if self._state == NOT_READY:
            self._state = SWITCH_ON_DISABLED  # transition 1
        elif self._state == FAULT_REACTION:
            self._state = FAULT  # transition 14
        elif self._state == QUICK_STOP and self._od[(0x605A, 0)].value in (1, 2, 3, 4):
            self._set_state(SWITCH_ON_DISABLED)  # transition 12 after the stop
        consumer = self._od[(0x1016, 1)].value
        hb_ms = consumer & 0xFFFF
        if hb_ms and self._hb_armed and now - self._hb_last > hb_ms * 1e-3:
            self._hb_armed = False
            self.heartbeat_events += 1
            out.append(self._emcy(0x8130, 0x11))
            if self._state == ENABLED:
                self._set_state(QUICK_STOP)
        period = self._od[(0x1017, 0)].value
        if period and now >= self._hb_next:
            self._hb_next = now + period * 1e-3
            out.append(CanFrame(0x700 + self.node_id, bytes([self._nmt])))
        return out

    # ------------------------------------------------------------------ NMT
    def _nmt_command(self, cs: int) -> list[CanFrame]:
        if cs == 0x01:
            self._set_nmt(_NMT_OPERATIONAL)
        elif cs == 0x02:
            self._set_nmt(_NMT_STOPPED)
        elif cs == 0x80:
            self._set_nmt(_NMT_PREOP)
        elif cs == 0x81:
            self._reset_node(boot=False)
            return self._take_pending()
        elif cs == 0x82:
            self._reset_communication()
            return self._take_pending()
        return []

    def _set_nmt(self, state: int) -> None:
        if state != _NMT_OPERATIONAL and self._state == ENABLED:
            self._set_state(QUICK_STOP)  # communication aborted in operation
        self._nmt = state

    def _reset_node(self, *, boot: bool) -> None:
        if not boot and self._state in (ENABLED, QUICK_STOP):
            self._apply_torque(0)
        self._od = _default_od(self.node_id, self.config)
        self._state = NOT_READY
        self._mode = 0
        self._last_cw = 0
        self._sdo_job: dict[str, Any] | None = None
        self._sample()
        self._reset_communication()

    def _reset_communication(self) -> None:
        if self._state == ENABLED:
            self._set_state(QUICK_STOP)
        fresh = _default_od(self.node_id, self.config)
        for key, entry in fresh.items():
            if 0x1000 <= key[0] <= 0x1FFF and key[0] not in (0x1001,):
                self._od[key] = entry
        self._nmt = _NMT_PREOP
        self._hb_armed = False
        self._hb_last = 0.0
        self._hb_next = 0.0
        self._tpdo_sync_count = [0, 0, 0, 0]
        self._rebuild_pdo_tables()
        self._pending.append(CanFrame(0x700 + self.node_id, b"\x00"))  # boot-up

    def _take_pending(self) -> list[CanFrame]:
        if not self._pending:
            return []
        out, self._pending = self._pending, []
        return out

    # ------------------------------------------------------------------ 402 state machine
    def _controlword(self, cw: int) -> None:
        rising_reset = bool(cw & 0x80) and not self._last_cw & 0x80
        self._last_cw = cw
        state = self._state
        if state == FAULT:
            if rising_reset:
                self._od[(0x603F, 0)].value = 0
                self._od[(0x1001, 0)].value = 0
                self._pending.append(self._emcy(0x0000, 0x00))
                self._set_state(SWITCH_ON_DISABLED)  # transition 15
            return
        if state in (NOT_READY, FAULT_REACTION):
            return
        if cw & 0x02 == 0:  # disable voltage: transitions 7, 9, 10, 12
            if state in (READY, SWITCHED_ON, ENABLED, QUICK_STOP):
                self._set_state(SWITCH_ON_DISABLED)
            return
        if cw & 0x06 == 0x02:  # quick stop: 7, 10, 11
            if state in (READY, SWITCHED_ON):
                self._set_state(SWITCH_ON_DISABLED)
            elif state == ENABLED:
                self._set_state(QUICK_STOP)
            return
        if cw & 0x80:
            return  # fault reset outside Fault: the other bits wait for bit 7 to clear
        if cw & 0x07 == 0x06:  # shutdown: 2, 6, 8
            if state in (SWITCH_ON_DISABLED, SWITCHED_ON, ENABLED):
                self._set_state(READY)
            return
        if cw & 0x0F == 0x07:  # switch on / disable operation: 3, 5
            if state in (READY, ENABLED):
                self._set_state(SWITCHED_ON)
            return
        if cw & 0x0F == 0x0F:  # switch on + enable operation: 3+4, 4, 16
            if state in (READY, SWITCHED_ON):
                self._set_state(ENABLED)
            elif state == QUICK_STOP and self._od[(0x605A, 0)].value in (5, 6, 7, 8):
                self._set_state(ENABLED)

    def _set_state(self, state: str) -> None:
        was = self._state
        self._state = state
        if state == ENABLED:
            self._apply_torque(self._od[(0x6071, 0)].value)
        elif was in (ENABLED, QUICK_STOP, FAULT_REACTION) or state == QUICK_STOP:
            self._apply_torque(0)

    def _fault(self, code: int, register: int) -> None:
        self._od[(0x603F, 0)].value = code & 0xFFFF
        self._od[(0x1001, 0)].value = register & 0xFF
        self._set_state(FAULT_REACTION)  # torque off
        self._pending.append(self._emcy(code, register))

    def _emcy(self, code: int, register: int) -> CanFrame:
        self.emcy_sent.append(code)
        return CanFrame(0x080 + self.node_id, struct.pack("<HB5x", code & 0xFFFF, register))

    # ------------------------------------------------------------------ the reel
    def _apply_torque(self, permille: int) -> None:
        if self.faults.get("torque_ignored") and self._state == ENABLED:
            return
        limit = self._od[(0x6072, 0)].value
        p = max(-limit, min(limit, int(permille))) if self._state == ENABLED else 0
        if self._state == ENABLED and self._mode not in (4, 10):
            p = 0
        self._od[(0x6077, 0)].value = p
        rated = self._od[(0x6076, 0)].value * 1e-3  # mN m -> N m
        self.rig.set_torque(self.cable_index, -self.config.direction * p * 1e-3 * rated)

    def _sample(self) -> None:
        frozen = self.faults.get("encoder_freeze")
        if frozen is not None:
            pos, vel = frozen
        else:
            i = self.cable_index
            pos = _wrap32(round(self._count_scale * self.rig.payout(i)))
            vel = _wrap32(round(self._count_scale * self.rig.payout_rate(i)))
        self._od[(0x6064, 0)].value = pos
        self._od[(0x606C, 0)].value = vel

    def _refresh(self, index: int) -> None:
        if index == 0x6041:
            self._od[(0x6041, 0)].value = self.statusword
        elif index == 0x6061:
            self._od[(0x6061, 0)].value = self._mode

    # ------------------------------------------------------------------ PDOs
    def _rebuild_pdo_tables(self) -> None:
        self._rpdo_by_cob = {}
        for k in range(4):
            cob = self._od[(0x1400 + k, 1)].value
            if not cob & 0x80000000:
                self._rpdo_by_cob[cob & 0x7FF] = 0x1600 + k
        consumer = self._od[(0x1016, 1)].value
        producer = (consumer >> 16) & 0xFF
        self._hb_cob = 0x700 + producer if producer and consumer & 0xFFFF else -1

    def _mapping(self, map_index: int) -> list[tuple[int, int, int]]:
        n = self._od[(map_index, 0)].value
        out = []
        for s in range(1, n + 1):
            v = self._od[(map_index, s)].value
            out.append((v >> 16, (v >> 8) & 0xFF, v & 0xFF))
        return out

    def _pack_pdo(self, map_index: int) -> bytes:
        parts = []
        for index, sub, _bits in self._mapping(map_index):
            self._refresh(index)
            e = self._od[(index, sub)]
            parts.append(struct.pack(_FMT[e.kind], e.value))
        return b"".join(parts)

    def _receive_rpdo(self, map_index: int, data: bytes) -> list[CanFrame]:
        mapping = self._mapping(map_index)
        need = sum(bits for _i, _s, bits in mapping) // 8
        if len(data) < need:
            return [self._emcy(0x8210, 0x11)]  # PDO not processed due to length error
        if len(data) > need:
            return [self._emcy(0x8220, 0x11)]  # PDO length exceeded
        offset = 0
        for index, sub, bits in mapping:
            e = self._od[(index, sub)]
            (value,) = struct.unpack_from(_FMT[e.kind], data, offset)
            offset += bits // 8
            self._write_value(index, sub, value)
        return self._take_pending()

    # ------------------------------------------------------------------ object writes
    def _write_value(self, index: int, sub: int, value: Any) -> int:
        """Store a decoded value with its side effects; returns 0 or an SDO abort code."""
        e = self._od[(index, sub)]
        if index == 0x6040:
            e.value = value
            self._controlword(value)
            return 0
        if index == 0x6060:
            if value not in _SUPPORTED_MODES:
                return _ABORT_RANGE
            e.value = value
            self._mode = value
            if self._state == ENABLED:
                self._apply_torque(self._od[(0x6071, 0)].value)
            return 0
        if index == 0x6071:
            e.value = value
            if self._state == ENABLED:
                self._apply_torque(value)
            return 0
        if index == 0x605A and value not in (0, 1, 2, 5, 6):
            return _ABORT_RANGE
        if 0x1400 <= index <= 0x1403 or 0x1800 <= index <= 0x1803:
            code = self._write_pdo_comm(index, sub, value)
            if code:
                return code
        elif 0x1600 <= index <= 0x1603 or 0x1A00 <= index <= 0x1A03:
            code = self._check_pdo_map(index, sub, value)
            if code:
                return code
            if sub and self.faults.get("mapping_ignored"):
                return 0  # acknowledged, not stored: only a read-back reveals it
        e.value = value
        if index in (0x1016, 0x1017) or 0x1400 <= index <= 0x1403:
            self._rebuild_pdo_tables()
            if index == 0x1017:
                self._hb_next = 0.0
            if index == 0x1016:
                self._hb_armed = False
        return 0

    def _write_pdo_comm(self, index: int, sub: int, value: int) -> int:
        if sub == 1:
            old = self._od[(index, 1)].value
            if value & 0x20000000 or (value & 0x1FFFFFFF) > 0x7FF:
                return _ABORT_RANGE  # 29-bit ids not supported
            if not old & 0x80000000 and not value & 0x80000000 and (old ^ value) & 0x7FF:
                return _ABORT_RANGE  # COB-ID changed while the PDO is valid
            if not value & 0x80000000:
                m = (index & 0x00FF) | (0x1600 if index < 0x1800 else 0x1A00)
                if sum(b for _i, _s, b in self._mapping(m)) > 64:
                    return _ABORT_PDO_LENGTH
        elif sub == 2:
            if not (value <= 240 or value in (254, 255)):
                return _ABORT_RANGE
        return 0

    def _check_pdo_map(self, index: int, sub: int, value: int) -> int:
        comm = (index & 0x00FF) | (0x1400 if index < 0x1A00 else 0x1800)
        if not self._od[(comm, 1)].value & 0x80000000:
            return _ABORT_STATE  # the PDO must be invalid while its mapping changes
        allowed = _RX_MAPPABLE if index < 0x1A00 else _TX_MAPPABLE
        if sub == 0:
            if value > 8:
                return _ABORT_RANGE
            total = 0
            for s in range(1, value + 1):
                v = self._od[(index, s)].value
                code = self._mappable(v, allowed)
                if code:
                    return code
                total += v & 0xFF
            return _ABORT_PDO_LENGTH if total > 64 else 0
        if self._od[(index, 0)].value != 0:
            return _ABORT_STATE  # entries change only while sub-index 0 is 0
        return self._mappable(value, allowed)

    def _mappable(self, v: int, allowed: set[int]) -> int:
        index, sub, bits = v >> 16, (v >> 8) & 0xFF, v & 0xFF
        e = self._od.get((index, sub))
        if e is None or index not in allowed:
            return _ABORT_NOT_MAPPABLE
        if bits != 8 * struct.calcsize(_FMT[e.kind]):
            return _ABORT_LENGTH
        return 0

    # ------------------------------------------------------------------ SDO server
    def _sdo(self, req: bytes) -> bytes | None:
        ccs = req[0] >> 5
        index, sub = struct.unpack_from("<HB", req, 1)
        job = self._sdo_job
        if ccs == 4:  # abort from the client
            self._sdo_job = None
            return None
        if ccs == 1:  # initiate download
            self._sdo_job = None
            e_bit, s_bit = req[0] & 0x02, req[0] & 0x01
            if e_bit:
                n = 4 - ((req[0] >> 2) & 0x03) if s_bit else 4
                code = self._download(index, sub, bytes(req[4 : 4 + n]), exact=bool(s_bit))
                return _abort(index, sub, code) if code else _reply(0x60, index, sub)
            code = self._access(index, sub, write=True)
            if code:
                return _abort(index, sub, code)
            size = struct.unpack_from("<I", req, 4)[0] if s_bit else None
            self._sdo_job = {"kind": "down", "index": index, "sub": sub, "toggle": 0,
                             "size": size, "data": bytearray()}
            return _reply(0x60, index, sub)
        if ccs == 0:  # download segment
            if job is None or job["kind"] != "down":
                return _abort(0, 0, _ABORT_COMMAND)
            toggle = (req[0] >> 4) & 1
            if toggle != job["toggle"]:
                self._sdo_job = None
                return _abort(job["index"], job["sub"], _ABORT_TOGGLE)
            n = 7 - ((req[0] >> 1) & 0x07)
            job["data"] += req[1 : 1 + n]
            job["toggle"] ^= 1
            reply = bytes([0x20 | (toggle << 4)]) + bytes(7)
            if req[0] & 0x01:  # last segment
                self._sdo_job = None
                if job["size"] is not None and job["size"] != len(job["data"]):
                    return _abort(job["index"], job["sub"], _ABORT_LENGTH)
                code = self._download(job["index"], job["sub"], bytes(job["data"]), exact=True)
                if code:
                    return _abort(job["index"], job["sub"], code)
            return reply
        if ccs == 2:  # initiate upload
            self._sdo_job = None
            code = self._access(index, sub, write=False)
            if code:
                return _abort(index, sub, code)
            payload = self._encode(index, sub)
            if len(payload) <= 4:
                cmd = 0x43 | ((4 - len(payload)) << 2)
                return struct.pack("<BHB", cmd, index, sub) + payload.ljust(4, b"\x00")
            self._sdo_job = {"kind": "up", "index": index, "sub": sub, "toggle": 0,
                             "data": payload}
            return struct.pack("<BHBI", 0x41, index, sub, len(payload))
        if ccs == 3:  # upload segment
            if job is None or job["kind"] != "up":
                return _abort(0, 0, _ABORT_COMMAND)
            toggle = (req[0] >> 4) & 1
            if toggle != job["toggle"]:
                self._sdo_job = None
                return _abort(job["index"], job["sub"], _ABORT_TOGGLE)
            chunk, job["data"] = job["data"][:7], job["data"][7:]
            job["toggle"] ^= 1
            last = not job["data"]
            if last:
                self._sdo_job = None
            cmd = (toggle << 4) | ((7 - len(chunk)) << 1) | int(last)
            return bytes([cmd]) + chunk.ljust(7, b"\x00")
        self._sdo_job = None
        return _abort(index, sub, _ABORT_COMMAND)  # block transfers and unknown commands

    def _access(self, index: int, sub: int, *, write: bool) -> int:
        e = self._od.get((index, sub))
        if e is None:
            return _ABORT_NO_SUB if any(k[0] == index for k in self._od) else _ABORT_NO_OBJECT
        if write and e.access != "rw":
            return _ABORT_READ_ONLY
        return 0

    def _encode(self, index: int, sub: int) -> bytes:
        self._refresh(index)
        e = self._od[(index, sub)]
        if e.kind == "STR":
            return e.value.encode("ascii")
        return struct.pack(_FMT[e.kind], e.value)

    def _download(self, index: int, sub: int, raw: bytes, *, exact: bool) -> int:
        code = self._access(index, sub, write=True)
        if code:
            return code
        e = self._od[(index, sub)]
        size = struct.calcsize(_FMT[e.kind])
        if len(raw) != size and (exact or len(raw) < size):
            return _ABORT_LENGTH
        (value,) = struct.unpack_from(_FMT[e.kind], raw[:size])
        return self._write_value(index, sub, value)


# ---------------------------------------------------------------------------- helpers
def _reply(cmd: int, index: int, sub: int) -> bytes:
    return struct.pack("<BHB4x", cmd, index, sub)


def _abort(index: int, sub: int, code: int) -> bytes:
    return struct.pack("<BHBI", 0x80, index, sub, code)


def _wrap32(v: int) -> int:
    return ((v + 0x80000000) & 0xFFFFFFFF) - 0x80000000


def _default_od(node_id: int, cfg: Cia402NodeConfig) -> dict[tuple[int, int], _Entry]:
    od: dict[tuple[int, int], _Entry] = {}

    def put(index: int, sub: int, kind: str, access: str, value: Any) -> None:
        od[(index, sub)] = _Entry(kind, access, value)

    put(0x1000, 0, "U32", "ro", 0x00020192)  # CiA 402 servo drive
    put(0x1001, 0, "U8", "ro", 0)
    put(0x1006, 0, "U32", "rw", 0)
    put(0x1008, 0, "STR", "const", _DEVICE_NAME)
    put(0x1016, 0, "U8", "ro", 1)
    put(0x1016, 1, "U32", "rw", 0)
    put(0x1017, 0, "U16", "rw", 0)
    put(0x1018, 0, "U8", "ro", 1)
    put(0x1018, 1, "U32", "ro", 0x00000000)
    for k in range(4):
        put(0x1400 + k, 0, "U8", "ro", 2)
        put(0x1400 + k, 1, "U32", "rw", (0x200 + 0x100 * k + node_id) | (0 if k == 0 else 1 << 31))
        put(0x1400 + k, 2, "U8", "rw", 255)
        put(0x1600 + k, 0, "U8", "rw", 1 if k == 0 else 0)
        put(0x1800 + k, 0, "U8", "ro", 2)
        put(0x1800 + k, 1, "U32", "rw", (0x180 + 0x100 * k + node_id) | (0 if k == 0 else 1 << 31))
        put(0x1800 + k, 2, "U8", "rw", 255)
        put(0x1A00 + k, 0, "U8", "rw", 1 if k == 0 else 0)
        for s in range(1, 9):
            put(0x1600 + k, s, "U32", "rw", 0)
            put(0x1A00 + k, s, "U32", "rw", 0)
    od[(0x1600, 1)].value = 0x60400010  # factory RPDO1: controlword
    od[(0x1A00, 1)].value = 0x60410010  # factory TPDO1: statusword
    put(0x603F, 0, "U16", "ro", 0)
    put(0x6040, 0, "U16", "rw", 0)
    put(0x6041, 0, "U16", "ro", 0)
    put(0x605A, 0, "I16", "rw", 6)  # quick stop, stay in Quick stop active
    put(0x6060, 0, "I8", "rw", 0)
    put(0x6061, 0, "I8", "ro", 0)
    put(0x6064, 0, "I32", "ro", 0)
    put(0x606C, 0, "I32", "ro", 0)
    put(0x6071, 0, "I16", "rw", 0)
    put(0x6072, 0, "U16", "rw", int(cfg.max_torque))
    put(0x6076, 0, "U32", "rw", round(cfg.rated_torque * 1000))
    put(0x6077, 0, "I16", "ro", 0)
    put(0x6502, 0, "U32", "ro", (1 << 3) | (1 << 9))  # profile torque, cyclic sync torque
    return od


# ---------------------------------------------------------------------------- CAN-only emulator
def main(argv: list[str] | None = None) -> int:
    """A CAN-only emulator: a socketcand hub on 127.0.0.1 with one CiA 402 node per id.

    Prints ``port N`` when listening, then reads commands on stdin, one per line, answering each
    with one line (``ok ...`` or ``error ...``): ``state ID`` (402 state, NMT state, statusword,
    EMCY codes sent, heartbeat events), ``inject ID NAME [code=0x..]``, ``drop COBID N``,
    ``torque CABLE`` (the rig's held torque [N m]), ``payout CABLE`` (its true payout [m] and
    rate [m/s]), ``rig`` (steps, resets), ``quit``. It exits
    on ``quit``, at the end of stdin, and when its parent dies.
    """
    import argparse

    from .console import serve_commands
    from .socketcand import SocketcandHub

    p = argparse.ArgumentParser(prog="python -m cablehaptics.emulator.cia402_node")
    p.add_argument("--port", type=int, default=0)
    p.add_argument("--nodes", default="1,2,3,4")
    p.add_argument("--counts-per-turn", type=int, default=4096)
    p.add_argument("--radius", type=float, default=0.02)
    p.add_argument("--direction", default="")
    p.add_argument("--rated-torque", type=float, default=0.5)
    p.add_argument("--rig", choices=("reels", "emulated"), default="reels")
    args = p.parse_args(argv)
    from .._lifecycle import die_with_parent

    die_with_parent()
    ids = [int(v) for v in args.nodes.split(",") if v]
    signs = [int(v) for v in args.direction.split(",") if v] or [1] * len(ids)
    if args.rig == "emulated":
        from .rig import EmulatedRig

        rig: Any = EmulatedRig()
    else:
        rig = ReelRig(len(ids), radius=args.radius)
    nodes = {}
    hub = SocketcandHub(port=args.port, on_sync=rig.step,
                        on_nmt=lambda cs, nid: rig.reset() if cs == 0x81 else None)
    for i, nid in enumerate(ids):
        cfg = Cia402NodeConfig(args.counts_per_turn, args.radius, signs[i], args.rated_torque)
        nodes[nid] = Cia402Node(nid, rig, i, cfg)
        hub.attach(nodes[nid])
    hub.start()
    print(f"port {hub.port}", flush=True)
    return serve_commands(hub, lambda words: _command(words, nodes, hub, rig))


def _command(words: list[str], nodes: dict[int, Cia402Node], hub: Any, rig: Any) -> str:
    cmd = words[0]
    if cmd == "state":
        n = nodes[int(words[1])]
        return (f"ok {n.state.replace(' ', '_')} nmt={n.nmt_state:#x} sw={n.statusword:#06x} "
                f"emcy={','.join(f'{c:#06x}' for c in n.emcy_sent) or '-'} "
                f"hb_events={n.heartbeat_events}")
    if cmd == "payout":
        i = int(words[1])
        return f"ok {rig.payout(i):.12g} {rig.payout_rate(i):.12g}"
    if cmd == "rig":
        return (f"ok steps={getattr(rig, 'steps', -1)} resets={rig.resets} t={rig.time():.6f} "
                f"hub_error={type(hub.error).__name__ if hub.error else '-'}")
    from .console import common_command

    shared = common_command(words, nodes, hub, rig)
    return shared if shared is not None else f"error unknown command {cmd!r}"


if __name__ == "__main__":
    raise SystemExit(main())
