"""The emulator process: the simulated plant behind a socketcand CAN hub and a Net F/T server.

:class:`Emulator` owns one :class:`~cablehaptics.emulator.rig.EmulatedRig`, one
:class:`~cablehaptics.emulator.socketcand.SocketcandHub` with one emulated drive node per cable
(:class:`~cablehaptics.emulator.cia402_node.Cia402Node`), one
:class:`~cablehaptics.emulator.netft_server.NetFtServer`, and a small control server (line
JSON over TCP) for status queries and fault injection from tests. Everything binds 127.0.0.1
unless the hardware file names another host.

Timing: the physics advances one control period per SYNC (COB-ID 0x080), after the drives'
torque RPDOs of that period were applied: the hub calls :meth:`Emulator.on_sync` first (the rig
steps, the Net F/T server sends that step's record), then the nodes answer with their TPDOs
from the stepped rig. Runs are therefore deterministic whatever the wall-clock timing.

Sessions: an NMT "reset node" (0x81) starts a new controller session: the rig goes back to home
with the hand script at t = 0 and the noise generator at its seed; the scheduled faults are
re-armed. Until every drive has reached Operation Enabled, SYNCs do not step the physics (the
handle is held at home while the controller homes its encoders and enables the drives); from
then on every SYNC steps it.

Control protocol (one JSON object per line, one answer per line):
``{"cmd": "status"}`` -> rig time, steps, resets, torques held, drive states, the true
position and tensions, the largest true tension of the session, the rig time of the session's
last injected fault and the largest true tension since it;
``{"cmd": "inject", "fault": NAME, ...params}`` (see :data:`FAULTS`);
``{"cmd": "schedule", "fault": NAME, "at": T, ...params}`` (in every later session, at session
time T); ``{"cmd": "unschedule"}`` (no more scheduled faults, drive and sensor faults cleared);
``{"cmd": "step_times"}`` (the wall time of each physics step of the session [s]);
``{"cmd": "quit"}``.

:class:`EmulatorProcess` starts ``cablehaptics emulate`` in a child process on free ports (tests,
benchmarks) and talks to its control port.
"""

from __future__ import annotations

import json
import math
import os
import signal
import socket
import sys
import threading
import time
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from .._lifecycle import die_with_parent
from ..config import Table
from ..errors import ConfigurationError

__all__ = ["DEFAULT_CAN_PORT", "DEFAULT_CONTROL_PORT", "DEFAULT_FT_PORT", "EMULATED_HEARTBEAT_MS",
           "EMULATED_WAIT", "FAULTS", "Emulator",
           "EmulatorConfig", "EmulatorProcess", "ScheduledFault", "die_with_parent", "parse_fault",
           "run_emulator", "write_hardware_config"]

DEFAULT_CAN_PORT = 29536
DEFAULT_FT_PORT = 49152
DEFAULT_CONTROL_PORT = 29537
#: The written hardware file's longest waits on the emulator [s]: ``sync_timeout`` (the drives'
#: answers to a SYNC), ``sensor_timeout`` (the record of that step), the sensor's ``stale_time``
#: and ``connect_timeout`` (its first records and the tare's). Neither process is real time and
#: the physics waits for the SYNC, so they only decide how long a stall may last before it
#: reads as a fault (a lost frame is found after it); a real rig's are milliseconds.
EMULATED_WAIT = 5.0
#: The written file's heartbeat period [ms] (CiA 402: the drives' consumer time, after which a
#: silent controller is quick-stopped) and the emulated ODrives' watchdog [ms].
EMULATED_HEARTBEAT_MS = 2000

#: Fault names by where they act: the rig (plant), a drive node, the CAN hub, the sensor server.
FAULTS: dict[str, str] = {
    "cable_cut": "rig: cable `cable` is cut",
    "drive_fault": "drive of cable `cable` faults (EMCY `code`, default 0x2310)",
    "torque_ignored": "drive of cable `cable` keeps its torque whatever is commanded",
    "encoder_freeze": "drive of cable `cable` reports a frozen position, zero velocity",
    "can_drop": "the hub loses the next `n` frames with COB-ID `cob_id` (n < 0: all)",
    "sensor_loss": "the sensor loses `n` datagrams (or each with `probability`)",
    "sensor_delay": "every datagram is sent `seconds` late",
    "sensor_reorder": "the next `n` pairs of datagrams are swapped",
    "sensor_freeze": "the sensor's values and ft_sequence freeze",
    "sensor_saturate": "every force axis reads full scale",
    "sensor_status": "the status word `word` is set in every record",
    "sensor_silence": "the sensor sends nothing",
    "clear": "every drive and sensor fault off (not a cut)",
}


@dataclass
class ScheduledFault:
    """A fault to inject at session time ``at`` [s] (re-armed at every session)."""

    name: str
    at: float = 0.0
    params: dict[str, Any] = field(default_factory=dict)
    done: bool = False


def parse_fault(text: str) -> ScheduledFault:
    """``NAME[@T][:k=v,k=v]`` (e.g. ``encoder_freeze@1.5:cable=0``) as a ScheduledFault.

    Raises:
        ConfigurationError: Unknown name, bad time or parameter.
    """
    head, _, rest = text.partition(":")
    name, _, at = head.partition("@")
    if name not in FAULTS:
        raise ConfigurationError("--fault", text, f"NAME[@T][:k=v,...] with NAME one of "
                                 f"{list(FAULTS)}")
    try:
        t = float(at) if at else 0.0
    except ValueError:
        raise ConfigurationError("--fault", text, "a time T [s] after '@'") from None
    if not (math.isfinite(t) and t >= 0):
        raise ConfigurationError("--fault", text, "a time T >= 0 [s] after '@'")
    params: dict[str, Any] = {}
    for item in filter(None, rest.split(",")):
        key, eq, value = item.partition("=")
        if not eq:
            raise ConfigurationError("--fault", text, "parameters as key=value")
        params[key.strip()] = _number(value.strip())
    return ScheduledFault(name, t, params)


def _number(value: str) -> Any:
    for conv in (lambda v: int(v, 0), float):
        try:
            return conv(value)
        except ValueError:
            pass
    return {"true": True, "false": False}.get(value, value)


@dataclass
class EmulatorConfig:
    """What the emulator plays, from a hardware file's ``[hardware]`` section (or defaults).

    Attributes:
        host: Address every listener binds (127.0.0.1).
        can_port, channel: The socketcand hub.
        ft_port: The Net F/T UDP port.
        node_ids: Drive node ids, in cable order.
        counts_per_turn, direction: Per drive.
        rated_torque: 0x6076 [N m].
        drive_type: ``"cia402"``.
        sensor: The :class:`~cablehaptics.drivers.netft.NetFtConfig` the server uses.
    """

    host: str = "127.0.0.1"
    can_port: int = DEFAULT_CAN_PORT
    channel: str = "can0"
    ft_port: int = DEFAULT_FT_PORT
    node_ids: tuple[int, ...] = (1, 2, 3, 4)
    counts_per_turn: tuple[int, ...] = (16384,) * 4
    direction: tuple[int, ...] = (1, 1, -1, 1)
    rated_torque: float = 0.667
    drive_type: str = "cia402"
    sensor: Any = None
    drives: Any = None  # the parsed OdriveConfig for drive_type "odrive"

    @classmethod
    def default(cls, spec: Any, drive_type: str = "cia402") -> EmulatorConfig:
        """The defaults for a device spec: its encoder resolution, one node per cable, CiA 402
        drives (or ODrives with ``drive_type = "odrive"``)."""
        from ..drivers.netft import NetFtConfig

        if drive_type not in ("cia402", "odrive"):
            raise ConfigurationError("--drives", drive_type, "'cia402' or 'odrive'")

        m = spec.n_cables
        direction = tuple((1, 1, -1, 1)[i % 4] for i in range(m))
        sensor = NetFtConfig(port=DEFAULT_FT_PORT, handle_mass=float(spec.sensor.handle_mass),
                             force_limit=float(spec.sensor.range))
        # 0x6076 such that the drives' default max torque, 3000 per mille, covers the spec's
        rated = math.ceil(float(spec.actuator.max_torque) * 1000.0 / 3.0) / 1000.0
        cfg = cls(node_ids=tuple(range(1, m + 1)), rated_torque=rated,
                  counts_per_turn=(int(spec.reel.encoder_counts_per_turn),) * m,
                  direction=direction, sensor=sensor, drive_type=drive_type)
        if drive_type == "odrive":
            from ..drivers.odrive import OdriveConfig

            cfg.drives = OdriveConfig(node_ids=cfg.node_ids, direction=direction,
                                      reel_radius=float(spec.reel.radius))
        return cfg

    @classmethod
    def from_hardware(cls, config: str | Path | Mapping[str, Any] | None, spec: Any
                      ) -> EmulatorConfig:
        """The emulator's view of a hardware file (the drives and the sensor it describes).

        Raises:
            ConfigurationError: Naming the file and the field.
        """
        from ..device.backends import read_hardware_config
        from ..drivers.netft import NetFtConfig

        base = cls.default(spec)
        table = read_hardware_config(config)
        if table is None:
            return base
        src = table.source
        drives = table.table("drives", required=True)
        sensor = table.table("sensor", required=True)
        kind = drives.data.get("type", "cia402")
        if kind == "odrive":
            return cls._from_odrive(table, drives, sensor, spec)
        kind = drives.string("type", "cia402", choices=("cia402", "odrive"))
        m = spec.n_cables
        ids = drives.raw("node_ids", list(base.node_ids))
        if (not isinstance(ids, list) or len(ids) != m
                or not all(isinstance(v, int) and not isinstance(v, bool) and 1 <= v <= 127
                           for v in ids)):
            raise drives.error("node_ids", ids, f"{m} CANopen node ids 1..127")
        cpt = drives.raw("counts_per_turn", list(base.counts_per_turn))
        cpt = [cpt] * m if isinstance(cpt, int) and not isinstance(cpt, bool) else cpt
        if not isinstance(cpt, list) or len(cpt) != m or not all(
                isinstance(v, int) and not isinstance(v, bool) and v >= 1 for v in cpt):
            raise drives.error("counts_per_turn", cpt, f"an integer >= 1 or {m} of them")
        sign = drives.raw("direction", list(base.direction))
        sign = [sign] * m if isinstance(sign, int) and not isinstance(sign, bool) else sign
        if not isinstance(sign, list) or len(sign) != m or not all(v in (1, -1) for v in sign):
            raise drives.error("direction", sign, f"+1 or -1, or {m} of them")
        rated = drives.number("rated_torque", base.rated_torque, unit="N m", minimum=0,
                              exclusive_minimum=True)
        host = drives.string("host", base.host)
        port = drives.integer("port", base.can_port, minimum=0)
        channel = drives.string("channel", base.channel)
        sensor_cfg = NetFtConfig.from_table(Table(dict(sensor.data), sensor.prefix, src))
        if sensor_cfg.host != host:
            raise sensor.error("host", sensor_cfg.host, f"the drives' host {host!r}: one "
                               "emulator serves both")
        return cls(host, port, channel, sensor_cfg.port, tuple(ids), tuple(cpt), tuple(sign),
                   rated, kind, sensor_cfg)

    @classmethod
    def _from_odrive(cls, table: Table, drives: Table, sensor: Table, spec: Any
                     ) -> EmulatorConfig:
        from ..drivers.netft import NetFtConfig
        from ..drivers.odrive import OdriveConfig

        src = table.source
        odc = OdriveConfig.from_table(Table(dict(drives.data), drives.prefix, src),
                                      reel_radius=float(spec.reel.radius))
        if len(odc.node_ids) != spec.n_cables:
            raise drives.error("node_ids", list(odc.node_ids), f"{spec.n_cables} node ids")
        sensor_cfg = NetFtConfig.from_table(Table(dict(sensor.data), sensor.prefix, src))
        host = odc.host or "127.0.0.1"
        if sensor_cfg.host != host:
            raise sensor.error("host", sensor_cfg.host, f"the drives' host {host!r}: one "
                               "emulator serves both")
        m = spec.n_cables
        return cls(host, int(odc.port or DEFAULT_CAN_PORT), odc.channel, sensor_cfg.port,
                   tuple(odc.node_ids), (int(spec.reel.encoder_counts_per_turn),) * m,
                   tuple(odc.direction), 0.0, "odrive", sensor_cfg, odc)


class Emulator:
    """The emulated rig behind the real protocols (see the module docstring).

    Args:
        rig: The :class:`~cablehaptics.emulator.rig.EmulatedRig`.
        config: What to emulate (ports, nodes, sensor).
        control_port: TCP port of the control server (0: a free one; ``None``: none).
        faults: Faults to inject in every session, at their times.
    """

    def __init__(self, rig: Any, config: EmulatorConfig, *, control_port: int | None = 0,
                 faults: Sequence[ScheduledFault] = ()) -> None:
        from .cia402_node import Cia402Node, Cia402NodeConfig
        from .netft_server import NetFtServer
        from .socketcand import SocketcandHub

        self.rig = rig
        self.config = config
        self.faults = list(faults)
        self.hub = SocketcandHub(config.host, config.can_port, config.channel,
                                 on_sync=self.on_sync, on_nmt=self.on_nmt)
        radius = float(rig.spec.reel.radius)
        self.nodes = []
        for i, nid in enumerate(config.node_ids):
            node: Any
            if config.drive_type == "odrive":
                from .odrive_node import OdriveNode, OdriveNodeConfig

                # the watchdog at 2 s: neither process is real time (a loaded machine stalls
                # either for hundreds of ms); a real ODrive's is about 0.1 s. It is tested
                # deterministically in tests/test_odrive.py (the node on an injected clock).
                ocfg = OdriveNodeConfig.for_drive(
                    config.drives, i, reel_radius=radius,
                    counts_per_turn=config.counts_per_turn[i],
                    torque_limit=float(rig.spec.actuator.max_torque),
                    watchdog_ms=float(EMULATED_HEARTBEAT_MS))
                node = OdriveNode(nid, rig, i, ocfg)
            else:
                cfg = Cia402NodeConfig(config.counts_per_turn[i], radius, config.direction[i],
                                       config.rated_torque)
                node = Cia402Node(nid, rig, i, cfg)
            self.nodes.append(node)
            self.hub.attach(node)
        self.ft = NetFtServer(rig, config.host, config.ft_port, config.sensor)
        self._control_port = control_port
        self._control: socket.socket | None = None
        self._threads: list[threading.Thread] = []
        self._running = False
        self.stepping = False
        self.syncs = 0
        self.steps = 0
        self.max_tension = 0.0
        #: Rig time of the session's last injected fault [s] (``None``: none yet), and the
        #: largest true tension from then on [N] (the hazard a fault check bounds).
        self.fault_time: float | None = None
        self.max_tension_after_fault = 0.0
        #: Wall time of each physics step of the session (rig step, truth, sensor record) [s],
        #: the emulator's own share of a period's round trip (``{"cmd": "step_times"}``).
        self.step_times: list[float] = []
        self._dropped: set[int] = set()
        self.stopped = threading.Event()

    # ------------------------------------------------------------------ lifecycle
    def start(self) -> Emulator:
        """Bind and serve (daemon threads); returns self.

        Raises:
            DeviceError: A port cannot be bound.
        """
        self.ft.start()
        try:
            self.hub.start()
        except OSError as exc:
            self.ft.stop()
            from ..errors import DeviceError

            raise DeviceError(f"emulator: cannot listen on {self.config.host}:"
                              f"{self.config.can_port} ({exc.strerror})") from None
        self._running = True
        if self._control_port is not None:
            srv = socket.socket(socket.AF_INET, socket.SOCK_STREAM)
            srv.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
            srv.bind((self.config.host, self._control_port))
            srv.listen(4)
            srv.settimeout(0.2)
            self._control = srv
            t = threading.Thread(target=self._serve_control, name="emulator-control",
                                 daemon=True)
            t.start()
            self._threads.append(t)
        return self

    def stop(self) -> None:
        """Stop every server; idempotent."""
        if not self._running:
            return
        self._running = False
        self.hub.stop()
        self.ft.stop()
        if self._control is not None:
            self._control.close()
        for t in self._threads:
            t.join(timeout=1.0)
        self.stopped.set()

    def __enter__(self) -> Emulator:
        return self.start()

    def __exit__(self, *exc: object) -> None:
        self.stop()

    @property
    def ports(self) -> dict[str, int]:
        """The bound ports: ``can``, ``ft``, ``control`` (0 if none)."""
        return {"can": self.hub.port, "ft": self.ft.port,
                "control": self._control.getsockname()[1] if self._control else 0}

    # ------------------------------------------------------------------ the bus callbacks
    def on_nmt(self, command: int, node_id: int) -> None:
        """NMT: "reset node" (0x81) starts a new session at home."""
        if command == 0x81:
            self.rig.reset()
            self.stepping = False
            self.max_tension = 0.0
            self.fault_time = None
            self.max_tension_after_fault = 0.0
            self.step_times = []
            for f in self.faults:
                f.done = False
            self.ft.publish()

    def on_sync(self) -> None:
        """A SYNC: step the rig once the drives are enabled, then publish the sensor record."""
        self.syncs += 1
        if not self.stepping:
            # the session starts at the first SYNC with every drive enabled and some torque
            # commanded: until then the handle is held at home (homing, enabling)
            if all(_enabled(n) for n in self.nodes) and any(
                    _torque(n) != 0 for n in self.nodes):
                self.stepping = True
            else:
                return
        for f in self.faults:
            if not f.done and self.rig.time() >= f.at - 1e-12:
                f.done = True
                self.inject(f.name, **f.params)
        t0 = time.perf_counter()
        self.rig.step()
        self.steps += 1
        tensions = self.rig.truth()["tensions"]
        top = max(tensions)
        if top > self.max_tension:
            self.max_tension = top
        if self.fault_time is not None and top > self.max_tension_after_fault:
            self.max_tension_after_fault = top
        self.ft.publish()
        if len(self.step_times) < 1_000_000:  # bounded (17 min at 1 kHz)
            self.step_times.append(time.perf_counter() - t0)

    # ------------------------------------------------------------------ faults and status
    def inject(self, name: str, **params: Any) -> None:
        """Inject a fault now (see :data:`FAULTS`). Called with the hub's lock held or not.

        Raises:
            ConfigurationError: Unknown fault or bad parameter.
        """
        if name not in FAULTS:
            raise ConfigurationError("fault", name, f"one of {list(FAULTS)}")
        with self.hub.lock:
            if name != "clear":
                self.fault_time = self.rig.time()
                self.max_tension_after_fault = max(self.rig.truth()["tensions"])
            if name == "cable_cut":
                self.rig.inject("cable_cut", cable=_cable(params, self.rig.n_cables))
            elif name in ("drive_fault", "torque_ignored", "encoder_freeze"):
                node = self.nodes[_cable(params, len(self.nodes))]
                extra = {k: v for k, v in params.items() if k != "cable"}
                node.inject(name, **extra)
                frames = node._take_pending()
                if frames:
                    self.hub.broadcast(frames)
            elif name == "can_drop":
                cob = int(params["cob_id"])
                self._dropped.add(cob)
                self.hub.drop(cob, int(params.get("n", 1)))
            elif name == "clear":
                for node in self.nodes:
                    node.inject("clear")
                self.ft.inject("clear")
                for cob in self._dropped:
                    self.hub.drop(cob, 0)
                self._dropped.clear()
            else:
                self.ft.inject(name.removeprefix("sensor_"), **params)

    def status(self) -> dict[str, Any]:
        """Rig time, steps, resets, torques held, drive states, true position and tensions."""
        with self.hub.lock:
            truth = self.rig.truth()
            return {
                "time": self.rig.time(),
                "steps": self.steps,
                "syncs": self.syncs,
                "resets": self.rig.resets,
                "stepping": self.stepping,
                "torques": [self.rig.torque(i) for i in range(self.rig.n_cables)],
                "states": [_state(n) for n in self.nodes],
                "emcy": [list(getattr(n, "emcy_sent", ())) for n in self.nodes],
                "heartbeat_events": [getattr(n, "heartbeat_events", 0) for n in self.nodes],
                "axis_errors": [getattr(n, "axis_error", 0) for n in self.nodes],
                "true_position": list(truth["true_position"]),
                "tensions": list(truth["tensions"]),
                "max_tension": self.max_tension,
                "fault_time": self.fault_time,
                "max_tension_after_fault": self.max_tension_after_fault,
                "clients": self.hub.n_clients,
            }

    def _serve_control(self) -> None:
        srv = self._control
        assert srv is not None
        while self._running:
            try:
                conn, _ = srv.accept()
            except (TimeoutError, OSError):
                continue
            t = threading.Thread(target=self._control_client, args=(conn,), daemon=True)
            t.start()

    def _control_client(self, conn: socket.socket) -> None:
        with conn, conn.makefile("rwb") as fh:
            for line in fh:
                try:
                    req = json.loads(line)
                    cmd = req.pop("cmd")
                    if cmd == "status":
                        answer: dict[str, Any] = {"ok": True, **self.status()}
                    elif cmd == "step_times":
                        with self.hub.lock:
                            answer = {"ok": True, "step_times": list(self.step_times)}
                    elif cmd == "inject":
                        self.inject(req.pop("fault"), **req)
                        answer = {"ok": True}
                    elif cmd == "schedule":  # from the next session on, at session time "at"
                        name = req.pop("fault")
                        if name not in FAULTS:
                            raise ConfigurationError("fault", name, f"one of {list(FAULTS)}")
                        at = float(req.pop("at", 0.0))
                        with self.hub.lock:
                            self.faults.append(ScheduledFault(name, at, req, done=True))
                        answer = {"ok": True}
                    elif cmd == "unschedule":
                        with self.hub.lock:
                            self.faults.clear()
                            self.inject("clear")
                        answer = {"ok": True}
                    elif cmd == "quit":
                        fh.write(b'{"ok": true}\n')
                        fh.flush()
                        self.stop()
                        return
                    else:
                        answer = {"ok": False, "error": f"unknown command {cmd!r}"}
                except Exception as exc:  # answer the client, keep serving
                    answer = {"ok": False, "error": f"{type(exc).__name__}: {exc}"}
                fh.write((json.dumps(answer) + "\n").encode())
                fh.flush()


def _enabled(node: Any) -> bool:
    """Whether a drive node produces torque: CiA 402 Operation enabled, ODrive closed loop."""
    from .cia402_node import ENABLED

    if hasattr(node, "axis_state"):
        from ..drivers.odrive import AXIS_STATE_CLOSED_LOOP

        return node.axis_state == AXIS_STATE_CLOSED_LOOP  # type: ignore[no-any-return]
    return getattr(node, "state", None) == ENABLED


def _torque(node: Any) -> float:
    """The torque a node applies (per mille for CiA 402, N m for ODrive; only != 0 matters)."""
    if hasattr(node, "axis_state"):
        return float(node.applied_torque)
    return float(node.value(0x6077))


def _state(node: Any) -> str:
    if hasattr(node, "axis_state"):
        return {1: "IDLE", 8: "CLOSED_LOOP_CONTROL"}.get(node.axis_state, str(node.axis_state))
    return str(node.state)


def _cable(params: Mapping[str, Any], m: int) -> int:
    cable = params.get("cable")
    if isinstance(cable, bool) or not isinstance(cable, int) or not 0 <= cable < m:
        raise ConfigurationError("fault.cable", cable, f"a cable index 0..{m - 1}")
    return cable


def write_hardware_config(path: str | Path, emulator: Emulator) -> Path:
    """Write the hardware file that connects ``cablehaptics run --hardware`` to this emulator
    (its ports, nodes, encoder resolution, the rig's true home lengths as rho_i0; lock-step
    sensor, no wall-clock pacing since the physics steps on SYNC). Written whole, then renamed.
    """
    import tomli_w

    cfg = emulator.config
    s = cfg.sensor
    data = {"hardware": {
        "backend": "hardware",
        "realtime": False,
        "sensor_lockstep": True,
        # not paced: a loaded machine may stall either process for a while (measured: over
        # 0.5 s on a 2-core machine running 14 processes), and the physics waits for the
        # SYNC; long timeouts keep such stalls from reading as faults
        "sensor_timeout": EMULATED_WAIT,
        "velocity": "encoder",
        "initial_lengths": emulator.rig.initial_lengths,
        "sensor": {
            "type": "netft", "host": cfg.host, "port": emulator.ft.port,
            "counts_per_force": s.counts_per_force, "counts_per_torque": s.counts_per_torque,
            "rotation": [list(r) for r in s.rotation], "handle_mass": s.handle_mass,
            "stale_time": EMULATED_WAIT, "force_limit": s.force_limit,
            # the first record and the tare's records (a condition wait: measured under load,
            # 51 of the tare's 100 records in the driver's default 1 s)
            "connect_timeout": EMULATED_WAIT,
        },
        "drives": {
            "type": cfg.drive_type, "interface": "socketcand", "host": cfg.host,
            "port": emulator.hub.port, "channel": cfg.channel, "bitrate": 1_000_000,
            "node_ids": list(cfg.node_ids), "counts_per_turn": list(cfg.counts_per_turn),
            "direction": list(cfg.direction), "rated_torque": cfg.rated_torque,
            # 2 s: the emulator is not real time and a loaded machine stalls processes for
            # tens, at times hundreds, of ms; a real rig uses about 50 ms (docs/hardware.md)
            "heartbeat_ms": EMULATED_HEARTBEAT_MS, "sync_timeout": EMULATED_WAIT,
            # an SDO answer crosses both processes: 2 s (the driver's default, 0.3 s, is a
            # real drive's) keeps a stall at bring-up from reading as a dead drive
            "sdo_timeout": 2.0,
        },
    }}
    if cfg.drive_type == "odrive":
        d = cfg.drives
        data["hardware"]["drives"] = {
            "type": "odrive", "interface": "socketcand", "host": cfg.host,
            "port": emulator.hub.port, "channel": cfg.channel, "bitrate": 1_000_000,
            "node_ids": list(cfg.node_ids), "direction": list(cfg.direction), "sync": True,
            "sync_timeout": EMULATED_WAIT, "heartbeat_ms": float(d.heartbeat_ms),
            # not real time (above): a heartbeat older than 2 s is lost (the default, three
            # periods, is a real bus's); enabling waits up to 10 s
            "heartbeat_timeout": EMULATED_HEARTBEAT_MS * 1e-3, "enable_timeout": 10.0,
            # 4 ODrives at 1 kHz need 98 % of a real 1 Mbit/s bus (worst case): over the
            # driver's 90 % default, accepted here for the emulated bus only
            "max_bus_load": 0.99,
        }
    text = ("# Written by `cablehaptics emulate --write-config`: connects `cablehaptics run "
            "--hardware` to the emulator.\n" + tomli_w.dumps(data))
    p = Path(path)
    tmp = p.with_name(p.name + ".tmp")
    try:
        tmp.write_text(text)
        tmp.replace(p)
    except OSError as exc:
        raise ConfigurationError("--write-config", str(p),
                                 f"a writable path ({exc.strerror})") from None
    return p


def run_emulator(
    *,
    device: Any = None,
    hardware: Any = None,
    plant: str = "lumped",
    hand: Any = "explore",
    scene: Any = "box_sphere",
    seed: int = 0,
    rate: float = 1000.0,
    write_config: str | Path | None = None,
    can_port: int | None = None,
    ft_port: int | None = None,
    control_port: int = DEFAULT_CONTROL_PORT,
    faults: Sequence[str] = (),
    ready: Any = None,
    parent_watch: bool = True,
    drives: str = "cia402",
) -> int:
    """Run the emulator until SIGTERM / SIGINT, a ``quit`` on the control port, or the parent's
    death (the body of ``cablehaptics emulate``). Its defaults play what ``cablehaptics run``'s
    defaults do: the paper's device, the lumped plant, the box-and-sphere exploration script,
    seed 0, 1 kHz.

    Args:
        device: Device TOML file or spec (default: the paper's device).
        hardware: A hardware file describing the drives and the sensor to emulate (ports,
            node ids, counts per turn, directions, sensor counts), or ``None`` (the defaults).
        plant, hand, scene, seed, rate: As ``cablehaptics run``'s.
        write_config: Write the hardware file that connects ``run --hardware`` to this
            emulator here, once it listens.
        can_port, ft_port: Override the ports (0: free ones).
        control_port: The control server's port (0: a free one).
        faults: ``NAME[@T][:k=v,...]`` texts (:func:`parse_fault`), injected in every session.
        ready: Called with the ports dict once everything listens (default: print one line
            ``ready can=P ft=P control=P`` on stdout).
        parent_watch: Exit when the parent process dies.
        drives: The drives emulated without a hardware file: ``"cia402"`` or ``"odrive"``.

    Raises:
        ConfigurationError: On bad arguments or files (before anything listens).
        DeviceError: A port cannot be bound.
    """
    from ..config import finite_number
    from .rig import EmulatedRig

    if parent_watch:
        die_with_parent()
    rate = finite_number("rate", rate, "Hz", positive=True)
    scheduled = [parse_fault(f) for f in faults]
    rig = EmulatedRig(device, plant=plant, hand=hand, scene=scene, seed=seed,
                      control_dt=1.0 / rate)
    cfg = (EmulatorConfig.from_hardware(hardware, rig.spec) if hardware is not None
           else EmulatorConfig.default(rig.spec, drives))
    if can_port is not None:
        cfg.can_port = int(can_port)
    if ft_port is not None:
        cfg.ft_port = int(ft_port)
        if cfg.sensor is not None:
            from dataclasses import replace

            cfg.sensor = replace(cfg.sensor, port=int(ft_port))
    emu = Emulator(rig, cfg, control_port=control_port, faults=scheduled)
    stop = threading.Event()

    def on_signal(signum: int, frame: Any) -> None:
        stop.set()

    old = {sig: signal.signal(sig, on_signal) for sig in (signal.SIGTERM, signal.SIGINT)}
    emu.start()
    try:
        if write_config is not None:
            write_hardware_config(write_config, emu)
        ports = emu.ports
        if ready is None:
            print(f"ready can={ports['can']} ft={ports['ft']} control={ports['control']}",
                  flush=True)
        else:
            ready(ports)
        while not stop.is_set() and not emu.stopped.is_set():
            stop.wait(0.1)
    finally:
        emu.stop()
        for sig, handler in old.items():
            signal.signal(sig, handler)
    return 0


class EmulatorProcess:
    """``cablehaptics emulate`` in a child process on 127.0.0.1 with free ports.

    Args:
        directory: Where to write the hardware file (``hardware.toml``).
        args: Extra command-line arguments (``--hand none``, ``--fault ...``, ``--plant``).
        timeout: Longest wait for the emulator to listen [s]. Generous: a start-up on a cold
            kernel cache compiles the plant (about a minute on a loaded 2-core machine); a
            wait for it checks nothing but that the emulator starts at all.

    Attributes:
        hardware: The hardware file that connects ``run --hardware`` to it.
        ports: Its ports (``can``, ``ft``, ``control``).
        process: The ``subprocess.Popen``.

    Raises:
        DeviceError: It did not start (its stderr in the message).
    """

    def __init__(self, directory: str | Path, args: Sequence[str] = (), *,
                 timeout: float = 600.0) -> None:
        import subprocess

        from ..errors import DeviceError

        self.hardware = Path(directory) / "hardware.toml"
        cmd = [sys.executable, "-m", "cablehaptics.cli.main", "emulate", "--can-port", "0",
               "--ft-port", "0", "--control-port", "0", "--write-config", str(self.hardware),
               *args]
        env = dict(os.environ)
        src = str(Path(__file__).resolve().parents[2])
        env["PYTHONPATH"] = src + os.pathsep + env.get("PYTHONPATH", "")
        self.process = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                                        text=True, env=env)
        line = _readline(self.process, timeout)
        if not line.startswith("ready "):
            self.process.kill()
            err = self.process.stderr.read() if self.process.stderr else ""
            raise DeviceError(f"the emulator did not start: {line!r} {err.strip()[-2000:]}")
        self.ports = {k: int(v) for k, v in (w.split("=") for w in line.split()[1:])}
        self._sock: socket.socket | None = None
        self._file: Any = None

    def request(self, **req: Any) -> dict[str, Any]:
        """One control request; returns the answer.

        Raises:
            DeviceError: The answer is an error.
        """
        from ..errors import DeviceError

        if self._sock is None:
            self._sock = socket.create_connection(("127.0.0.1", self.ports["control"]), 5.0)
            self._file = self._sock.makefile("rwb")
        self._file.write((json.dumps(req) + "\n").encode())
        self._file.flush()
        answer = json.loads(self._file.readline())
        if not answer.get("ok"):
            raise DeviceError(f"emulator: {answer.get('error')}")
        return answer  # type: ignore[no-any-return]

    def status(self) -> dict[str, Any]:
        """The emulator's :meth:`Emulator.status`."""
        return self.request(cmd="status")

    def close(self) -> None:
        """Stop the emulator (SIGTERM, then SIGKILL after 5 s); idempotent."""
        import subprocess

        if self._sock is not None:
            self._file.close()
            self._sock.close()
            self._sock = None
        if self.process.poll() is None:
            self.process.terminate()
            try:
                self.process.wait(5.0)
            except subprocess.TimeoutExpired:
                self.process.kill()
                self.process.wait()
        for f in (self.process.stdout, self.process.stderr):
            if f is not None:
                f.close()

    def __enter__(self) -> EmulatorProcess:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


def _readline(process: Any, timeout: float) -> str:
    import selectors

    sel = selectors.DefaultSelector()
    sel.register(process.stdout, selectors.EVENT_READ)
    try:
        if not sel.select(timeout):
            return ""
        return process.stdout.readline().strip()  # type: ignore[no-any-return]
    finally:
        sel.close()
