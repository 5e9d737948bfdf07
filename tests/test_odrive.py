"""The ODrive CANSimple driver against emulated ODrive nodes.

Most tests run the driver in this process against ``python -m cablehaptics.emulator.odrive_node``
(a socketcand hub with one node per id on independent reels) in ANOTHER PROCESS on 127.0.0.1,
through python-can's socketcand client. Torques and payouts are checked against the emulator's
rig (its held winding torque and true payout), whose conversions the driver does not share.
"""

from __future__ import annotations

import math
import os
import signal
import struct
import subprocess
import sys
import time

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from cablehaptics.config import Table
from cablehaptics.drivers.odrive import (
    AXIS_STATE_CLOSED_LOOP,
    AXIS_STATE_IDLE,
    OdriveConfig,
    OdriveDrives,
    arbitration_id,
    describe_axis_error,
    measure_cycle_cost,
    split_arbitration_id,
)
from cablehaptics.emulator.odrive_node import (
    ESTOP_REQUESTED,
    WATCHDOG_TIMER_EXPIRED,
    OdriveNode,
    OdriveNodeConfig,
)
from cablehaptics.emulator.socketcand import CanFrame
from cablehaptics.errors import (
    ConfigurationError,
    DriverInitializationError,
    DriverTimeoutError,
)

pytest.importorskip("can")

NODES = (1, 2, 3, 5)
DIRECTION = (1, -1, 1, -1)
RADIUS = 0.02
CPT = 8192
F32 = struct.Struct("<f")


def f32(x: float) -> float:
    return F32.unpack(F32.pack(x))[0]


# ------------------------------------------------------------------------------------------
# the emulator process


def _child_env() -> dict[str, str]:
    """This checkout's package first in the child processes."""
    env = dict(os.environ)
    src = os.path.join(os.path.dirname(os.path.dirname(os.path.abspath(__file__))), "src")
    env["PYTHONPATH"] = src + os.pathsep + env.get("PYTHONPATH", "")
    return env


class Emulator:
    # watchdog 2 s: a loaded machine stalls the controller between two frames for hundreds of
    # ms, which must not latch WATCHDOG_TIMER_EXPIRED in tests of something else; the watchdog
    # is tested on an injected clock and with a killed controller (below)
    def __init__(self, heartbeat_ms=20.0, watchdog_ms=2000.0, estimate_ms=0.0) -> None:
        env = _child_env()
        self.proc = subprocess.Popen(
            [sys.executable, "-m", "cablehaptics.emulator.odrive_node", "--port", "0",
             "--nodes", ",".join(map(str, NODES)),
             "--direction", ",".join(map(str, DIRECTION)), "--radius", str(RADIUS),
             "--counts-per-turn", str(CPT), "--heartbeat-ms", str(heartbeat_ms),
             "--watchdog-ms", str(watchdog_ms), "--estimate-ms", str(estimate_ms)],
            stdin=subprocess.PIPE, stdout=subprocess.PIPE, text=True, env=env)
        line = self.proc.stdout.readline()
        assert line.startswith("port "), line
        self.port = int(line.split()[1])

    def __call__(self, command: str) -> str:
        self.proc.stdin.write(command + "\n")
        self.proc.stdin.flush()
        answer = self.proc.stdout.readline().strip()
        assert answer.startswith("ok"), answer
        return answer[3:]

    def state(self, nid: int) -> dict[str, float]:
        fields = dict(w.split("=") for w in self(f"state {nid}").split())
        return {k: float(int(v, 0)) if k in ("state", "error", "watchdog", "bad") else float(v)
                for k, v in fields.items()}

    def close(self) -> None:
        try:
            self("quit")
        except (OSError, AssertionError, ValueError):
            pass
        try:
            self.proc.wait(5)
        except subprocess.TimeoutExpired:
            self.proc.kill()
            self.proc.wait()


@pytest.fixture(scope="module")
def emulator():
    emu = Emulator()
    yield emu
    emu.close()


def _until(predicate, timeout=10.0) -> bool:
    """Frames sent without a reply to wait for (disable, close) are still on the wire when the
    call returns: poll the emulator's state."""
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        if predicate():
            return True
        time.sleep(0.005)
    return predicate()


def _config(port: int, **kw) -> OdriveConfig:
    base = dict(interface="socketcand", host="127.0.0.1", port=port, node_ids=NODES,
                direction=DIRECTION, sync_timeout=5.0, heartbeat_ms=20.0,
                heartbeat_timeout=5.0, enable_timeout=10.0, rate=500.0)
    base.update(kw)
    return OdriveConfig(**base)


@pytest.fixture
def drives(emulator):
    for nid in NODES:
        emulator(f"inject {nid} clear")
    d = OdriveDrives(_config(emulator.port), reel_radius=RADIUS)
    d.open()
    yield d
    d.close()


# ------------------------------------------------------------------------------------------
# protocol units (no bus)


def test_identifiers_and_error_names():
    assert arbitration_id(3, 0x0E) == 0x6E
    assert split_arbitration_id(0x6E) == (3, 0x0E)
    assert arbitration_id(4, 0x00) == 0x080  # why SYNC is node 4's Get_Version on a real bus
    assert describe_axis_error(0x01000020) == "DRV_FAULT|WATCHDOG_TIMER_EXPIRED"
    assert describe_axis_error(0) == "none"
    assert describe_axis_error(0x00000080) == "0x00000080"


def test_config_from_table():
    t = Table({"type": "odrive", "interface": "socketcand", "host": "127.0.0.1",
               "port": 29536, "channel": "can0", "bitrate": 1000000, "node_ids": [1, 2, 3, 4],
               "direction": [1, 1, -1, 1], "heartbeat_ms": 50, "sync_timeout": 0.002},
              "hardware.drives", "H.toml")
    cfg = OdriveConfig.from_table(t, reel_radius=0.03, rate=500.0)
    assert cfg.direction == (1, 1, -1, 1) and cfg.heartbeat_limit == pytest.approx(0.15)
    assert (cfg.reel_radius, cfg.rate) == (0.03, 500.0)  # the session's, as the table has none
    assert OdriveDrives(cfg).reel_radius == 0.03
    assert OdriveConfig.from_table(Table({"reel_radius": 0.025}, "hardware.drives"),
                                   reel_radius=0.03).reel_radius == 0.025
    assert OdriveConfig.from_table(Table({"direction": -1}, "hardware.drives")).direction == (
        -1,) * 4
    with pytest.raises(ConfigurationError, match=r"H.toml: hardware\.drives\.direction"):
        OdriveConfig.from_table(Table({"direction": [1, 2, 1, 1]}, "hardware.drives", "H.toml"))
    with pytest.raises(ConfigurationError, match=r"hardware\.drives\.node_ids.*distinct"):
        OdriveConfig.from_table(Table({"node_ids": [1, 1], "direction": 1}, "hardware.drives"))
    with pytest.raises(ConfigurationError, match=r"hardware\.drives\.node_ids"):
        OdriveConfig.from_table(Table({"node_ids": [64]}, "hardware.drives"))
    with pytest.raises(ConfigurationError, match=r"rated_torque.*no such field"):
        OdriveConfig.from_table(Table({"rated_torque": 0.5}, "hardware.drives"))
    with pytest.raises(ConfigurationError, match="udp_multicast"):
        OdriveConfig.from_table(Table({"interface": "udp_multicast"}, "hardware.drives"))


def test_the_hardware_file_builds_the_odrive_driver():
    from cablehaptics.drivers.config import HardwareConfig
    from cablehaptics.drivers.netft import NetFtSensor

    t = Table({"sensor": {"type": "netft", "counts_per_force": 5e5},
               "drives": {"type": "odrive", "node_ids": [1, 2, 3, 5], "direction": -1}},
              "hardware", "H.toml")
    sensor, drives = HardwareConfig.from_table(t, reel_radius=0.03, rate=500.0).build_drivers()
    assert isinstance(sensor, NetFtSensor) and sensor.config.counts_per_force == 5e5
    assert isinstance(drives, OdriveDrives) and drives.n_drives == 4
    assert (drives.reel_radius, drives.config.rate, drives.config.direction) == (
        0.03, 500.0, (-1, -1, -1, -1))


def test_bus_load_over_the_limit_is_refused_before_opening_the_bus():
    cfg = OdriveConfig(node_ids=tuple(range(1, 9)), direction=(1,) * 8, bitrate=125000,
                       rate=1000.0, port=1)  # port 1: nothing is reachable there anyway
    with pytest.raises(DriverInitializationError,
                       match=r"bus load 1524\.6% .*at most 59 Hz.*second bus"):
        OdriveDrives(cfg, reel_radius=RADIUS).open()


def test_four_drives_at_1khz_on_1mbit_are_over_the_worst_case_limit():
    # per period 4 x (47 + 32 + 16) + (47 + 8) + 4 x (47 + 64 + 24) bits, heartbeats
    # 4 x 135 bits at 10 Hz: 1000 * (380 + 55 + 540) + 5400 = 980400 -> 98.0% > 90%
    cfg = OdriveConfig(port=1)
    with pytest.raises(DriverInitializationError, match=r"98\.0% .*at most 918 Hz"):
        OdriveDrives(cfg, reel_radius=RADIUS).open()
    ok = OdriveDrives(OdriveConfig(port=1, rate=900.0), reel_radius=RADIUS)
    with pytest.raises(DriverInitializationError, match="cannot open the CAN bus"):
        ok.open()  # passes the load check, then finds no bus
    assert ok.bus_load.worst_case == pytest.approx((900 * 975 + 5400) / 1e6)


def test_cycle_cost_helper():
    cost = measure_cycle_cost(4, 200)
    assert set(cost) == {"encode", "decode", "total", "socketcand"}
    assert cost["encode"] > 0 < cost["decode"] and cost["socketcand"] > 0


class _Reel:
    """A rig stand-in for node unit tests: the test sets payouts and reads torques."""

    def __init__(self) -> None:
        self.tau = [0.0]
        self.pay = [0.0]
        self.rate = [0.0]

    def set_torque(self, i, tau):
        self.tau[i] = tau

    def payout(self, i):
        return self.pay[i]

    def payout_rate(self, i):
        return self.rate[i]


def _frame(nid, cmd, data=b""):
    return CanFrame(arbitration_id(nid, cmd), data)


def test_node_config_for_a_drive_of_the_controller_config():
    drives = OdriveConfig(node_ids=(1, 2), direction=(1, -1), heartbeat_ms=25.0)
    cfg = OdriveNodeConfig.for_drive(drives, 1, 0.03, watchdog_ms=80.0)
    assert (cfg.direction, cfg.reel_radius, cfg.heartbeat_ms, cfg.watchdog_ms) == (
        -1, 0.03, 25.0, 80.0)


def test_node_state_machine_torque_sign_and_estimates():
    t = [0.0]
    reel = _Reel()
    node = OdriveNode(7, reel, 0, OdriveNodeConfig(reel_radius=0.05, direction=-1,
                                                   counts_per_turn=1000, watchdog_ms=100),
                      clock=lambda: t[0])
    node.on_frame(_frame(7, 0x0B, struct.pack("<II", 1, 1)))
    node.on_frame(_frame(7, 0x0E, F32.pack(0.25)))
    assert reel.tau[0] == 0.0  # IDLE: no torque
    out = node.on_frame(_frame(7, 0x07, struct.pack("<I", 8)))
    assert node.axis_state == AXIS_STATE_CLOSED_LOOP
    assert out and out[0].cob_id == (7 << 5 | 1) and out[0].data[4] == 8  # heartbeat at once
    assert reel.tau[0] == 0.25  # direction -1: winding torque = -(-1) * 0.25
    node.on_frame(_frame(8, 0x0E, F32.pack(1.0)))  # another node's frame: ignored
    assert reel.tau[0] == 0.25
    # estimates: payout 0.1 m, r = 0.05 m, direction -1 -> -0.1 / (2 pi 0.05) turns, quantised
    reel.pay[0], reel.rate[0] = 0.1, 0.2
    (est,) = node.on_sync()
    pos, vel = struct.unpack("<ff", est.data)
    want = round(-0.1 / (2 * math.pi * 0.05) * 1000) / 1000
    assert pos == f32(want) and vel == f32(-0.2 / (2 * math.pi * 0.05))
    # the watchdog: nothing for more than 100 ms -> error, IDLE, zero torque
    t[0] = 0.05
    node.tick(0.05)
    assert node.axis_state == AXIS_STATE_CLOSED_LOOP
    node.tick(0.2)
    assert node.axis_state == AXIS_STATE_IDLE and node.axis_error == WATCHDOG_TIMER_EXPIRED
    assert reel.tau[0] == 0.0
    node.on_frame(_frame(7, 0x07, struct.pack("<I", 8)))
    assert node.axis_state == AXIS_STATE_IDLE  # refused while an error is latched
    node.on_frame(_frame(7, 0x18, b"\x00"))
    node.on_frame(_frame(7, 0x07, struct.pack("<I", 8)))
    assert node.axis_state == AXIS_STATE_CLOSED_LOOP and node.axis_error == 0
    node.on_frame(_frame(7, 0x02))
    assert node.axis_error == ESTOP_REQUESTED and reel.tau[0] == 0.0


@settings(max_examples=300, deadline=None)
@given(st.integers(0, 0x7FF), st.binary(max_size=8), st.booleans())
def test_fuzz_node_frames(cob_id, data, extended):
    reel = _Reel()
    node = OdriveNode(3, reel, 0, OdriveNodeConfig(), clock=lambda: 0.0)
    node.on_frame(_frame(3, 0x0B, struct.pack("<II", 1, 1)))
    node.on_frame(_frame(3, 0x07, struct.pack("<I", 8)))
    node.on_frame(_frame(3, 0x0E, F32.pack(0.5)))
    before = (node.axis_state, node.axis_error, node.input_torque, node.control_mode)
    out = node.on_frame(CanFrame(cob_id, data, extended))
    assert all(isinstance(f, CanFrame) and len(f.data) <= 8 for f in out)
    sizes = {0x0E: 4, 0x07: 4, 0x0B: 8, 0x02: 0}
    cmd = cob_id & 0x1F
    mine = not extended and cob_id >> 5 == 3
    if not mine or (cmd in sizes and len(data) != sizes[cmd]) or cmd not in (
        0x0E, 0x07, 0x0B, 0x02, 0x18
    ) or (cmd == 0x18 and len(data) > 1):
        assert (node.axis_state, node.axis_error, node.input_torque,
                node.control_mode) == before  # a bad or foreign frame changes nothing
    if mine and cmd in sizes and len(data) != sizes[cmd]:
        assert node.bad_frames == 1


@settings(max_examples=300, deadline=None)
@given(st.lists(st.tuples(st.integers(0, 0x1FFFFFFF), st.binary(max_size=8), st.booleans()),
                max_size=20))
def test_fuzz_driver_frame_decoding(frames):
    drv = OdriveDrives(OdriveConfig(node_ids=(1, 2)), reel_radius=RADIUS)
    for aid, data, ext in frames:
        drv.handle(aid, data, ext, now=0.0)
    good = [(aid, data) for aid, data, ext in frames
            if not ext and aid <= 0x7FF and (aid >> 5) in (1, 2)
            and (((aid & 0x1F) == 0x09 and len(data) == 8)
                 or ((aid & 0x1F) == 0x01 and 5 <= len(data) <= 8))]
    assert drv.stats["received"] == len(good)
    est = [(aid >> 5, data) for aid, data in good if aid & 0x1F == 0x09]
    for nid in (1, 2):
        mine = [d for n, d in est if n == nid]
        pos = drv.state()[nid - 1]["pos_turns"]
        if mine:
            want = struct.unpack("<f", mine[-1][:4])[0]
            assert pos == want or (math.isnan(pos) and math.isnan(want))
        else:
            assert math.isnan(pos)  # nothing decoded from a bad frame


# ------------------------------------------------------------------------------------------
# against the emulator process


def test_enable_torque_sign_and_scale_and_payout(emulator, drives):
    drives.enable()
    for nid in NODES:
        assert emulator.state(nid)["state"] == AXIS_STATE_CLOSED_LOOP
    steps0 = int(emulator("rig").split()[0].split("=")[1])
    torques = [0.01, 0.02, -0.03, 0.005]
    for _ in range(20):
        fb = drives.cycle(torques)
    assert int(emulator("rig").split()[0].split("=")[1]) == steps0 + 20  # one step per SYNC
    for i, (nid, d) in enumerate(zip(NODES, DIRECTION, strict=True)):
        # the rig holds the winding torque, the node the motor torque -d * tau (float32)
        assert float(emulator(f"torque {i}")) == pytest.approx(f32(-d * torques[i]) * -d,
                                                               rel=1e-6)
        assert emulator.state(nid)["torque"] == pytest.approx(f32(-d * torques[i]), rel=1e-6)
    assert fb.fault is None
    # 20 steps of the rig's dynamics: positive winding torque winds cable in (payout < 0)
    assert fb.payout[0] < 0 and fb.payout[1] < 0 and fb.payout[2] > 0 and fb.payout[3] < 0
    quantum = 2 * math.pi * RADIUS / CPT
    for i in range(4):
        # the feedback of the SYNC that closed the last period, vs the rig now (same step)
        true = float(emulator(f"payout {i}"))
        assert abs(fb.payout[i] - true) <= quantum / 2 + 1e-7
    assert fb.statuswords == (0, 0, 0, 0)


def test_drive_fault_torque_ignored_and_frozen_encoder(emulator, drives):
    drives.enable()
    drives.cycle([0.0] * 4)
    emulator("inject 3 drive_fault code=0x20")
    assert emulator.state(3)["state"] == AXIS_STATE_IDLE
    faults = [drives.cycle([0.0] * 4).fault for _ in range(200)]
    fault = next(f for f in faults if f)  # the heartbeat arrives within a few periods
    assert "node 3" in fault and "DRV_FAULT" in fault
    with pytest.raises(DriverInitializationError, match="node 3"):
        drives.enable(timeout=0.3)  # Clear_Errors does not clear a present drive fault
    emulator("inject 3 clear")
    drives.enable()
    # a drive that ignores torque keeps what it holds
    drives.cycle([0.02, 0.0, 0.0, 0.0])
    emulator("inject 1 torque_ignored")
    drives.cycle([0.0, 0.0, 0.0, 0.0])  # the cycle's SYNC answer: the torque frame was seen
    assert float(emulator("torque 0")) == pytest.approx(0.02, rel=1e-6)
    emulator("inject 1 clear")
    # a frozen encoder: the estimate stops although the reel moves
    emulator("inject 2 encoder_freeze")
    a = drives.cycle([0.0, 0.03, 0.0, 0.0])
    for _ in range(10):
        b = drives.cycle([0.0, 0.03, 0.0, 0.0])
    assert b.payout[1] == a.payout[1] and b.payout_rate[1] == 0.0
    assert float(emulator("payout 1")) != pytest.approx(b.payout[1], abs=1e-6)
    emulator("inject 2 clear")


def test_quick_stop_disable_and_reenable(emulator, drives):
    drives.enable()
    drives.cycle([0.01] * 4)
    drives.quick_stop()
    for nid in NODES:
        assert _until(lambda nid=nid: emulator.state(nid)["state"] == AXIS_STATE_IDLE)
    fb = None
    for _ in range(200):
        fb = drives.cycle([0.0] * 4)
        if fb.fault:
            break
    assert "ESTOP_REQUESTED" in fb.fault
    for i, nid in enumerate(NODES):
        assert emulator.state(nid)["state"] == AXIS_STATE_IDLE
        assert float(emulator(f"torque {i}")) == 0.0
    drives.enable()  # clears the estop
    assert drives.cycle([0.0] * 4).fault is None
    drives.disable()
    for nid in NODES:
        assert _until(lambda nid=nid: emulator.state(nid)["state"] == AXIS_STATE_IDLE)


def test_lost_estimate_times_out_naming_the_drive(emulator, drives):
    drives.enable()
    drives.cycle([0.0] * 4)
    emulator(f"drop {arbitration_id(2, 0x09):#x} 1")
    with pytest.raises(DriverTimeoutError, match=r"node\(s\) \[2\]:.*within 0\.1 s"):
        drives.cycle([0.0] * 4, timeout=0.1)  # shorter than the drives' watchdog
    assert drives.cycle([0.0] * 4).fault is None  # the next period is whole again


def test_new_session_resets_the_rig_and_close_is_idempotent(emulator):
    resets0 = int(emulator("rig").split()[1].split("=")[1])
    d = OdriveDrives(_config(emulator.port), reel_radius=RADIUS)
    with d:
        d.enable()
        d.cycle([0.01] * 4)
    d.close()
    assert int(emulator("rig").split()[1].split("=")[1]) == resets0 + 1
    for i, nid in enumerate(NODES):
        assert _until(lambda nid=nid: emulator.state(nid)["state"] == AXIS_STATE_IDLE)
        assert float(emulator(f"torque {i}")) == 0.0


def test_no_emulator_is_an_initialisation_error():
    import socket

    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        port = s.getsockname()[1]
    with pytest.raises(DriverInitializationError, match=r"socketcand 127\.0\.0\.1"):
        OdriveDrives(_config(port), reel_radius=RADIUS).open()


_CONTROLLER = """
import sys, time
from cablehaptics.drivers.odrive import OdriveConfig, OdriveDrives
cfg = OdriveConfig(interface="socketcand", host="127.0.0.1", port=int(sys.argv[1]),
                   node_ids=(1, 2, 3, 5), direction=(1, -1, 1, -1), sync_timeout=5.0,
                   heartbeat_ms=20.0, heartbeat_timeout=5.0, enable_timeout=10.0, rate=500.0)
d = OdriveDrives(cfg, reel_radius=0.02)
d.open(); d.enable()
print("running", flush=True)
while True:
    d.cycle([0.01, 0.01, 0.01, 0.01])
"""


def test_drives_stop_by_themselves_when_the_controller_is_killed():
    emu = Emulator(watchdog_ms=1000.0)  # long enough that a stalled (living) controller keeps it
    try:
        ctrl = subprocess.Popen([sys.executable, "-c", _CONTROLLER, str(emu.port)],
                                stdout=subprocess.PIPE, text=True, env=_child_env())
        try:
            assert ctrl.stdout.readline().strip() == "running"
            time.sleep(0.05)
            assert emu.state(1)["state"] == AXIS_STATE_CLOSED_LOOP
            assert float(emu("torque 0")) != 0.0
            os.kill(ctrl.pid, signal.SIGKILL)
            ctrl.wait(10)
        finally:
            if ctrl.poll() is None:
                ctrl.kill()
                ctrl.wait()
        deadline = time.monotonic() + 10.0
        while time.monotonic() < deadline and emu.state(5)["state"] != AXIS_STATE_IDLE:
            time.sleep(0.02)
        for i, nid in enumerate(NODES):
            s = emu.state(nid)
            assert s["state"] == AXIS_STATE_IDLE
            assert int(s["error"]) & WATCHDOG_TIMER_EXPIRED
            assert float(emu(f"torque {i}")) == 0.0
    finally:
        emu.close()


def test_without_sync_a_period_ends_with_the_cyclic_estimates():
    # a real ODrive's mode: no SYNC, the drives send estimates every 2 ms on their own
    emu = Emulator(estimate_ms=2.0)
    try:
        steps0 = emu("rig").split()[0]
        d = OdriveDrives(_config(emu.port, sync=False), reel_radius=RADIUS)
        with d:
            d.enable()
            for _ in range(10):
                fb = d.cycle([0.0] * 4)
            assert fb.fault is None and all(math.isfinite(p) for p in fb.payout)
        assert emu("rig").split()[0] == steps0  # no SYNC: the emulated physics did not step
        assert emu("rig").split()[1] == "resets=0"  # and no NMT reset was sent
    finally:
        emu.close()


def test_lost_heartbeat_and_an_axis_idled_behind_the_drivers_back(emulator):
    import can

    for nid in NODES:
        emulator(f"inject {nid} clear")
    # 1 s: a heartbeat every 20 ms, so only a lost one (or a stall of the emulator for 1 s)
    # is older
    d = OdriveDrives(_config(emulator.port, heartbeat_timeout=1.0), reel_radius=RADIUS)
    with d:
        d.enable()
        assert d.cycle([0.0] * 4).fault is None
        emulator(f"drop {arbitration_id(5, 0x01):#x} -1")  # node 5's heartbeats are lost
        try:
            # cycle until the 1 s heartbeat timeout has surely passed (however fast a cycle
            # is: a fixed count of cycles could end before it)
            fault = None
            give_up = time.monotonic() + 20.0
            while not fault and time.monotonic() < give_up:
                fault = d.cycle([0.0] * 4).fault
            assert fault and "node 5: heartbeat lost" in fault
        finally:
            emulator(f"drop {arbitration_id(5, 0x01):#x} 0")
        assert _until(lambda: d.cycle([0.0] * 4).fault is None)
        # another bus client idles node 2 (no error): the driver reports it left closed loop
        other = can.Bus(interface="socketcand", host="127.0.0.1", port=emulator.port,
                        channel="can0")
        try:
            other.send(can.Message(arbitration_id=arbitration_id(2, 0x07),
                                   data=struct.pack("<I", AXIS_STATE_IDLE),
                                   is_extended_id=False))
            assert _until(lambda: (d.cycle([0.0] * 4).fault or "").endswith(
                "node 2: left closed loop (axis state 1)"))
        finally:
            other.shutdown()
