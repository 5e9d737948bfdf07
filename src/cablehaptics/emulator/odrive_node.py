"""An emulated ODrive axis on a CAN bus (CANSimple), driving one reel of an emulated rig.

The node implements what :class:`~cablehaptics.drivers.odrive.OdriveDrives` uses (the frames are
listed in :mod:`cablehaptics.drivers.odrive`), with ODrive 0.6 behaviour:

- **Axis states**: IDLE (1) at power-up; Set_Axis_State(8) enters CLOSED_LOOP_CONTROL unless an
  error is latched (then the request is refused and the axis stays IDLE); Set_Axis_State(1)
  goes IDLE. Other requested states are refused. Torque is produced only in closed loop with
  control mode 1 (torque) and input mode 1 (passthrough), clamped to ``torque_limit``.
- **Errors** (``axis_error``, ODrive 0.6 ``ODriveError`` bits): Estop (0x02) latches
  ESTOP_REQUESTED and goes IDLE; Clear_Errors (0x18) clears them (unless an injected drive fault
  is still present).
- **Watchdog**: once in closed loop, when no frame addressed to the node and no SYNC arrived for
  ``watchdog_ms``, the axis latches WATCHDOG_TIMER_EXPIRED and goes IDLE at zero torque (the
  controller process died or the bus broke: the drive stops by itself).
- **Heartbeat** (0x01) every ``heartbeat_ms`` and at once on a change of state or error:
  axis_error u32, axis_state u8, procedure_result u8 (0), trajectory_done u8 (1), one pad byte.
- **Encoder estimates** (0x09): the answer to each SYNC (0x080, the emulator's period, see the
  period rule in :mod:`cablehaptics.drivers.odrive`), to a Get_Encoder_Estimates data frame of
  length 0, and every ``estimate_ms`` when that is set (a real ODrive's cyclic message):
  position [turns] = ``direction * payout / (2 pi r)`` quantised to ``counts_per_turn``,
  velocity [turns/s] likewise (not quantised), as float32.
- Frames of the node with a wrong length change nothing (counted in ``bad_frames``).

Units at the reel: a positive ODrive torque turns toward positive turns, which pay cable out
when ``direction`` is +1, so the rig's winding torque (positive pulls) is
``-direction * input_torque``.

Injected faults (:meth:`OdriveNode.inject`): ``drive_fault`` (``code``, default DRV_FAULT
0x20: error latched, IDLE, torque off, heartbeat at once; Clear_Errors does not clear it until
``clear``), ``torque_ignored`` (the motor keeps the torque it holds whatever is commanded; IDLE
and Estop still cut it), ``encoder_freeze`` (the position estimate stays, velocity reads 0),
``clear``. Lost frames are the hub's (:meth:`~cablehaptics.emulator.socketcand.SocketcandHub.drop`).

``python -m cablehaptics.emulator.odrive_node`` runs a CAN-only emulator (a socketcand hub on
127.0.0.1 and one node per id on independent reels) with commands on stdin (see :func:`main`);
the tests use it as the other process.
"""

from __future__ import annotations

import math
import struct
import time
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

from ..drivers.odrive import (
    AXIS_STATE_CLOSED_LOOP,
    AXIS_STATE_IDLE,
    CONTROL_MODE_TORQUE,
    INPUT_MODE_PASSTHROUGH,
    OdriveConfig,
    arbitration_id,
)
from .socketcand import CanFrame

__all__ = [
    "ESTOP_REQUESTED",
    "WATCHDOG_TIMER_EXPIRED",
    "OdriveNode",
    "OdriveNodeConfig",
    "attach_odrive_nodes",
    "main",
]

DRV_FAULT = 0x00000020
WATCHDOG_TIMER_EXPIRED = 0x01000000
ESTOP_REQUESTED = 0x02000000
_F32 = struct.Struct("<f")
_F32X2 = struct.Struct("<ff")
_U32 = struct.Struct("<I")
_U32X2 = struct.Struct("<II")
_SYNC = 0x080


@dataclass(frozen=True, slots=True)
class OdriveNodeConfig:
    """The emulated axis's hardware and settings.

    Attributes:
        reel_radius: Drum radius [m].
        direction: +1 when positive turns pay cable out, -1 otherwise.
        counts_per_turn: Encoder resolution the position estimate is quantised to.
        heartbeat_ms: Heartbeat period [ms].
        watchdog_ms: Watchdog time [ms] (0: off).
        torque_limit: Largest torque produced [N m].
        estimate_ms: Cyclic encoder-estimate period [ms] like a real ODrive's
            ``encoder_msg_rate_ms`` (0: estimates only in answer to SYNC, the emulator's period).
    """

    reel_radius: float = 0.02
    direction: int = 1
    counts_per_turn: int = 8192
    heartbeat_ms: float = 100.0
    watchdog_ms: float = 50.0
    torque_limit: float = 10.0
    estimate_ms: float = 0.0

    def __post_init__(self) -> None:
        if self.direction not in (1, -1):
            raise ValueError(f"direction = {self.direction!r}: expected +1 or -1")
        if not (self.reel_radius > 0 and self.counts_per_turn > 0 and self.heartbeat_ms > 0
                and self.watchdog_ms >= 0 and self.torque_limit > 0 and self.estimate_ms >= 0):
            raise ValueError("reel_radius, counts_per_turn, heartbeat_ms, torque_limit must be "
                             "> 0 and watchdog_ms >= 0")

    @classmethod
    def for_drive(cls, drives: OdriveConfig, index: int, reel_radius: float | None = None,
                  **overrides: Any) -> OdriveNodeConfig:
        """The node that plays drive ``index`` of a controller's ``[hardware.drives]``
        configuration (its direction and heartbeat period; the drum radius ``reel_radius``,
        by default the configuration's)."""
        radius = drives.reel_radius if reel_radius is None else reel_radius
        params: dict[str, Any] = dict(reel_radius=float(radius),
                                      direction=int(drives.direction[index]),
                                      heartbeat_ms=float(drives.heartbeat_ms))
        params.update(overrides)
        return cls(**params)


class OdriveNode:
    """One emulated ODrive axis (see the module docstring).

    Args:
        node_id: CANSimple node id (0..63).
        rig: The rig (``set_torque(i, tau)``, ``payout(i)``, ``payout_rate(i)``).
        cable_index: The reel this axis drives.
        config: Its hardware.
        clock: Monotonic clock [s], for the watchdog and heartbeat when ``tick`` gets no time.
    """

    def __init__(self, node_id: int, rig: Any, cable_index: int,
                 config: OdriveNodeConfig | None = None, *,
                 clock: Callable[[], float] = time.monotonic) -> None:
        if not 0 <= node_id <= 63:
            raise ValueError(f"node_id = {node_id!r}: expected 0..63")
        self.node_id = node_id
        self.rig = rig
        self.cable_index = cable_index
        self.config = config if config is not None else OdriveNodeConfig()
        self._clock = clock
        self._turns_per_m = self.config.direction / (2.0 * math.pi * self.config.reel_radius)
        self.axis_state = AXIS_STATE_IDLE
        self.axis_error = 0
        self.control_mode = 0
        self.input_mode = 0
        self.input_torque = 0.0
        self.applied_torque = 0.0  # motor side [N m]
        self.bad_frames = 0
        self.watchdog_events = 0
        self._faults: dict[str, Any] = {}
        self._frozen_pos: float | None = None
        self._last_rx = clock()
        self._hb_next = 0.0
        self._est_next = 0.0
        self._pending: list[CanFrame] = []
        self._id_base = node_id << 5

    @property
    def enabled(self) -> bool:
        """Whether the axis is in closed loop (it produces the commanded torque)."""
        return self.axis_state == AXIS_STATE_CLOSED_LOOP

    # -- the hub's interface --------------------------------------------------------------------

    def on_frame(self, frame: CanFrame) -> list[CanFrame]:
        """A frame from the bus; returns the node's immediate replies."""
        if frame.extended or frame.cob_id > 0x7FF or (frame.cob_id >> 5) != self.node_id:
            return []
        self._last_rx = self._clock()
        cmd = frame.cob_id & 0x1F
        data = bytes(frame.data)
        n = len(data)
        if cmd == 0x0E:  # Set_Input_Torque
            if n != 4:
                return self._bad()
            tau = _F32.unpack(data)[0]
            if not math.isfinite(tau):
                return self._bad()
            self.input_torque = tau
            self._apply()
        elif cmd == 0x07:  # Set_Axis_State
            if n != 4:
                return self._bad()
            requested = _U32.unpack(data)[0]
            if requested == AXIS_STATE_CLOSED_LOOP and self.axis_error == 0:
                self._set_state(AXIS_STATE_CLOSED_LOOP)
            elif requested == AXIS_STATE_IDLE:
                self._set_state(AXIS_STATE_IDLE)
        elif cmd == 0x0B:  # Set_Controller_Mode
            if n != 8:
                return self._bad()
            self.control_mode, self.input_mode = _U32X2.unpack(data)
            self._apply()
        elif cmd == 0x18:  # Clear_Errors
            if n > 1:
                return self._bad()
            cleared = self._faults.get("drive_fault", 0)
            if self.axis_error != cleared:
                self.axis_error = cleared
                self._heartbeat_now()
        elif cmd == 0x02:  # Estop
            if n != 0:
                return self._bad()
            self._latch(ESTOP_REQUESTED)
        elif cmd == 0x09:  # Get_Encoder_Estimates request (a data frame of length 0)
            if n != 0:
                return []  # the node's own answer (8 bytes) seen from the bus
            return [self._estimates()]
        return self._take_pending()

    def on_sync(self) -> list[CanFrame]:
        """The SYNC of a period (the rig has stepped): the encoder estimates."""
        self._last_rx = self._clock()
        return [*self._take_pending(), self._estimates()]

    def tick(self, now: float | None = None) -> list[CanFrame]:
        """Timers: the watchdog and the heartbeat."""
        now = self._clock() if now is None else now
        wd = self.config.watchdog_ms * 1e-3
        if wd and self.axis_state == AXIS_STATE_CLOSED_LOOP and now - self._last_rx > wd:
            self.watchdog_events += 1
            self._latch(WATCHDOG_TIMER_EXPIRED)
        if now >= self._hb_next:
            self._heartbeat_now(now)
        est = self.config.estimate_ms * 1e-3
        if est and now >= self._est_next:
            self._est_next = max(self._est_next + est, now)
            self._pending.append(self._estimates())
        return self._take_pending()

    def inject(self, name: str, **params: Any) -> None:
        """``drive_fault`` (``code``), ``torque_ignored``, ``encoder_freeze``, ``clear``."""
        if name == "drive_fault":
            code = int(params.get("code", DRV_FAULT))
            if not 0 < code < 1 << 32:
                raise ValueError(f"code = {code!r}: expected a non-zero u32 error")
            self._faults["drive_fault"] = code
            self._latch(code)
        elif name == "torque_ignored":
            self._faults["torque_ignored"] = True
        elif name == "encoder_freeze":
            self._frozen_pos = self._position()
        elif name == "clear":
            self._faults.clear()
            self._frozen_pos = None
        else:
            raise ValueError(f"fault {name!r}: expected drive_fault, torque_ignored, "
                             "encoder_freeze or clear")

    # -- internals -------------------------------------------------------------------------------

    def _bad(self) -> list[CanFrame]:
        self.bad_frames += 1
        return []

    def _position(self) -> float:
        turns = self.rig.payout(self.cable_index) * self._turns_per_m
        cpt = self.config.counts_per_turn
        return round(turns * cpt) / cpt

    def _estimates(self) -> CanFrame:
        if self._frozen_pos is not None:
            pos, vel = self._frozen_pos, 0.0
        else:
            pos = self._position()
            vel = self.rig.payout_rate(self.cable_index) * self._turns_per_m
        return CanFrame(self._id_base | 0x09, _F32X2.pack(pos, vel))

    def _apply(self) -> None:
        """Set the rig's torque from the state (closed loop, torque mode, passthrough)."""
        if self._faults.get("torque_ignored") and self.axis_state == AXIS_STATE_CLOSED_LOOP:
            return  # the power stage holds what it has
        if (self.axis_state == AXIS_STATE_CLOSED_LOOP
                and self.control_mode == CONTROL_MODE_TORQUE
                and self.input_mode == INPUT_MODE_PASSTHROUGH):
            lim = self.config.torque_limit
            tau = min(max(self.input_torque, -lim), lim)
        else:
            tau = 0.0
        self.applied_torque = tau
        self.rig.set_torque(self.cable_index, -self.config.direction * tau)

    def _set_state(self, state: int) -> None:
        changed = state != self.axis_state
        self.axis_state = state
        if state == AXIS_STATE_CLOSED_LOOP:
            self._last_rx = self._clock()
        if state == AXIS_STATE_IDLE:
            self.applied_torque = 0.0
            self.rig.set_torque(self.cable_index, 0.0)
        else:
            self._apply()
        if changed:
            self._heartbeat_now()

    def _latch(self, error: int) -> None:
        self.axis_error |= error
        self.axis_state = AXIS_STATE_IDLE
        self.applied_torque = 0.0
        self.rig.set_torque(self.cable_index, 0.0)
        self._heartbeat_now()

    def _heartbeat_now(self, now: float | None = None) -> None:
        now = self._clock() if now is None else now
        self._hb_next = now + self.config.heartbeat_ms * 1e-3
        data = struct.pack("<IBBBx", self.axis_error, self.axis_state, 0, 1)
        self._pending.append(CanFrame(arbitration_id(self.node_id, 0x01), data))

    def _take_pending(self) -> list[CanFrame]:
        out, self._pending = self._pending, []
        return out


def attach_odrive_nodes(hub: Any, rig: Any, drives: OdriveConfig,
                        reel_radius: float | None = None, **overrides: Any) -> list[OdriveNode]:
    """One :class:`OdriveNode` per drive of a controller's ``[hardware.drives]`` configuration
    (node ``drives.node_ids[i]`` on cable i), attached to the socketcand ``hub``.

    Args:
        hub: The :class:`~cablehaptics.emulator.socketcand.SocketcandHub`.
        rig: The rig the nodes drive.
        drives: The drives' configuration (:class:`~cablehaptics.drivers.odrive.OdriveConfig`).
        reel_radius: Drum radius [m] (default ``drives.reel_radius``).
        overrides: :class:`OdriveNodeConfig` fields for every node (``watchdog_ms``, ...).
    """
    nodes = []
    for i, nid in enumerate(drives.node_ids):
        node = OdriveNode(nid, rig, i, OdriveNodeConfig.for_drive(drives, i, reel_radius,
                                                                  **overrides))
        hub.attach(node)
        nodes.append(node)
    return nodes


# --------------------------------------------------------------------------------------------
# a CAN-only emulator process


def main(argv: list[str] | None = None) -> int:
    """A CAN-only ODrive emulator: a socketcand hub on 127.0.0.1 with one node per id, on
    independent reels (:class:`~cablehaptics.emulator.cia402_node.ReelRig`), the rig stepped
    on each SYNC and reset on each NMT "reset node".

    Prints ``port N`` when listening, then reads commands on stdin, one per line, answering
    each with one line (``ok ...`` or ``error ...``): ``state ID`` (axis state, axis error,
    applied torque, watchdog events, bad frames), ``inject ID NAME [code=0x..]``, ``drop COBID
    N``, ``torque CABLE`` (the rig's winding torque [N m]), ``payout CABLE`` [m], ``rig``
    (steps, resets), ``quit``. It exits on ``quit``, at the end of stdin, and when its parent
    dies.
    """
    import argparse

    from .cia402_node import ReelRig
    from .console import serve_commands
    from .socketcand import SocketcandHub

    p = argparse.ArgumentParser(prog="python -m cablehaptics.emulator.odrive_node")
    p.add_argument("--port", type=int, default=0)
    p.add_argument("--nodes", default="1,2,3,4")
    p.add_argument("--radius", type=float, default=0.02)
    p.add_argument("--direction", default="")
    p.add_argument("--heartbeat-ms", type=float, default=100.0)
    p.add_argument("--watchdog-ms", type=float, default=50.0)
    p.add_argument("--counts-per-turn", type=int, default=8192)
    p.add_argument("--estimate-ms", type=float, default=0.0)
    args = p.parse_args(argv)
    from .._lifecycle import die_with_parent

    die_with_parent()
    ids = [int(v) for v in args.nodes.split(",") if v]
    signs = [int(v) for v in args.direction.split(",") if v] or [1] * len(ids)
    rig = ReelRig(len(ids), radius=args.radius)
    hub = SocketcandHub(port=args.port, on_sync=rig.step,
                        on_nmt=lambda cs, nid: rig.reset() if cs == 0x81 else None)
    nodes = {}
    for i, nid in enumerate(ids):
        cfg = OdriveNodeConfig(args.radius, signs[i], args.counts_per_turn, args.heartbeat_ms,
                               args.watchdog_ms, estimate_ms=args.estimate_ms)
        nodes[nid] = OdriveNode(nid, rig, i, cfg)
        hub.attach(nodes[nid])
    hub.start()
    print(f"port {hub.port}", flush=True)
    return serve_commands(hub, lambda words: _command(words, nodes, hub, rig))


def _command(words: list[str], nodes: dict[int, OdriveNode], hub: Any, rig: Any) -> str:
    cmd = words[0]
    if cmd == "state":
        n = nodes[int(words[1])]
        return (f"ok state={n.axis_state} error={n.axis_error:#010x} "
                f"torque={n.applied_torque:.9g} watchdog={n.watchdog_events} "
                f"bad={n.bad_frames}")
    if cmd == "payout":
        return f"ok {rig.payout(int(words[1])):.12g}"
    if cmd == "rig":
        return f"ok steps={rig.steps} resets={rig.resets} t={rig.time():.6f}"
    from .console import common_command

    shared = common_command(words, nodes, hub, rig)
    return shared if shared is not None else f"error unknown command {cmd!r}"


if __name__ == "__main__":
    raise SystemExit(main())
