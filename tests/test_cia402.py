"""The CiA 402 driver against emulated drives in ANOTHER PROCESS (socketcand on 127.0.0.1).

Truth: the emulator's own view (402 state, EMCY codes, the rig's true payouts and held torques,
read over its command line), the CiA 301/402 byte layouts, and hand computations of the unit
conversions and of the bus load.
"""

from __future__ import annotations

import math
import os
import signal
import struct
import subprocess
import sys
import textwrap
import time
from pathlib import Path

import can
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from _can_emulator import CanEmulator
from cablehaptics.config import Table, load_toml
from cablehaptics.drivers.cia402 import (
    Cia402Config,
    Cia402Drives,
    _Codec,
    benchmark_codec,
    cia402_bus_load,
    state_of,
)
from cablehaptics.errors import (
    CableHapticsError,
    ConfigurationError,
    DriverInitializationError,
    DriverIOError,
    DriverTimeoutError,
)

DIRECTION = (1, 1, -1, 1)
CPT = 4096
RADIUS = 0.02


@pytest.fixture(scope="module")
def emulator():
    emu = CanEmulator("--nodes", "1,2,3,4", "--direction", ",".join(map(str, DIRECTION)),
                      "--counts-per-turn", str(CPT), "--radius", str(RADIUS))
    yield emu
    emu.close()


@pytest.fixture
def clean(emulator):
    yield emulator
    for nid in (1, 2, 3, 4):
        emulator.cmd(f"inject {nid} clear")


def _config(port: int, **kw) -> Cia402Config:
    base = dict(port=port, direction=DIRECTION, counts_per_turn=(CPT,) * 4, reel_radius=RADIUS,
                sync_timeout=0.5, heartbeat_ms=2000, sdo_timeout=1.0)
    base.update(kw)
    return Cia402Config(**base)


def test_bring_up_cycle_signs_and_teardown(clean):
    emu = clean
    drives = Cia402Drives(_config(emu.port))
    drives.open()
    try:
        assert {emu.state(n)["state"] for n in (1, 2, 3, 4)} == {"SWITCH ON DISABLED"}
        drives.enable()
        assert {emu.state(n)["state"] for n in (1, 2, 3, 4)} == {"OPERATION ENABLED"}
        torques = [0.05, 0.1, 0.05, -0.02]
        for _ in range(30):
            fb = drives.cycle(torques)
        per_count = 2 * math.pi * RADIUS / CPT
        for i, tau in enumerate(torques):
            held = float(emu.cmd(f"torque {i}"))
            assert held == pytest.approx(tau, abs=0.5e-3 * 0.5 + 1e-12)  # per mille of 0.5 N m
            true_payout, true_rate = map(float, emu.cmd(f"payout {i}").split())
            assert abs(fb.payout[i] - true_payout) <= per_count  # within one count
            assert fb.payout_rate[i] == pytest.approx(true_rate, abs=per_count)
            assert math.copysign(1, fb.payout[i]) == -math.copysign(1, tau)  # + pulls: winds in
        assert fb.fault is None and fb.statuswords == ()
        drives.quick_stop()
        assert {emu.state(n)["state"] for n in (1, 2, 3, 4)} == {"QUICK STOP ACTIVE"}
        assert all(float(emu.cmd(f"torque {i}")) == 0.0 for i in range(4))
        assert drives.states() == ["QUICK STOP ACTIVE"] * 4
        drives.enable()  # transition 16 back to Operation enabled
        drives.cycle([0.01] * 4)
    finally:
        drives.close()
    assert {emu.state(n)["state"] for n in (1, 2, 3, 4)} == {"SWITCH ON DISABLED"}
    assert all(float(emu.cmd(f"torque {i}")) == 0.0 for i in range(4))
    drives.close()  # idempotent
    with pytest.raises(DriverIOError, match="not open"):
        drives.enable()


def test_a_new_session_resets_the_plant(clean):
    emu = clean
    resets = int(emu.cmd("rig").split()[1].split("=")[1])
    with Cia402Drives(_config(emu.port)) as drives:
        drives.enable()
        drives.cycle([0.1] * 4)
    assert int(emu.cmd("rig").split()[1].split("=")[1]) == resets + 1  # one NMT reset node
    with Cia402Drives(_config(emu.port)) as drives:
        drives.enable()
        fb = drives.cycle([0.0] * 4)
    assert max(abs(p) for p in fb.payout) < 1e-3  # back at home


def test_mapping_that_does_not_read_back_is_refused(clean):
    clean.cmd("inject 2 mapping_ignored")
    drives = Cia402Drives(_config(clean.port))
    with pytest.raises(DriverInitializationError, match=r"cia402 node 2.*read back"):
        drives.open()
    drives.close()


def test_rated_torque_mismatch_is_refused(clean):
    with pytest.raises(DriverInitializationError, match=r"node 1.*rated torque 0x6076 = 500"):
        Cia402Drives(_config(clean.port, rated_torque=0.6)).open()


def test_missing_node_is_named(clean):
    with pytest.raises(DriverInitializationError, match=r"node\(s\) \[9\]"):
        Cia402Drives(_config(clean.port, node_ids=(1, 2, 3, 9))).open()


def test_emcy_raises_naming_node_and_code_and_fault_reset_recovers(clean):
    emu = clean
    with Cia402Drives(_config(emu.port)) as drives:
        drives.enable()
        drives.cycle([0.02] * 4)
        emu.cmd("inject 3 drive_fault code=0x4310")
        with pytest.raises(DriverIOError, match=r"cia402 node 3.*excess temperature") as info:
            for _ in range(5):
                drives.cycle([0.02] * 4)
        assert info.value.code == 0x4310 and "0x4310" in str(info.value)
        assert _wait_state(emu, 3, "FAULT")  # after Fault reaction active (transition 14)
        assert float(emu.cmd("torque 2")) == 0.0
        drives.enable()  # fault reset (0x6040 bit 7) and back to Operation enabled
        assert emu.state(3)["state"] == "OPERATION ENABLED"
        drives.cycle([0.02] * 4)


def _wait_state(emu, node: int, state: str, timeout: float = 10.0) -> bool:
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        if emu.state(node)["state"] == state:
            return True
        time.sleep(0.01)
    return False


def test_lost_tpdo_raises_a_timeout_naming_the_drive(clean):
    emu = clean
    events = emu.state(1)["hb_events"]
    cfg = _config(emu.port, sync_timeout=2.0, heartbeat_ms=400, loop_heartbeat=True)
    with Cia402Drives(cfg) as drives:
        drives.enable()
        drives.cycle([0.0] * 4)
        emu.cmd("drop 0x182 1")
        with pytest.raises(DriverTimeoutError, match=r"node\(s\) \[2\]"):
            drives.cycle([0.0] * 4)
        # the driver kept beating through its 2 s wait: no drive quick-stopped
        assert emu.state(1)["hb_events"] == events
        assert emu.state(1)["state"] == "OPERATION ENABLED"
        fb = drives.cycle([0.1] * 4)  # the next period is whole again, and current
        per_count = 2 * math.pi * RADIUS / CPT
        for i in range(4):
            assert abs(fb.payout[i] - float(emu.cmd(f"payout {i}").split()[0])) <= per_count


def test_a_stalled_loop_lets_the_drives_quick_stop_by_themselves(clean):
    emu = clean
    cfg = _config(emu.port, heartbeat_ms=300, sync_timeout=0.1, loop_heartbeat=True)
    with Cia402Drives(cfg) as drives:
        drives.enable()
        drives.cycle([0.05] * 4)  # from now on cycle() is the heartbeat
        for n in (1, 2, 3, 4):
            assert _wait_state(emu, n, "QUICK STOP ACTIVE")
        assert all(float(emu.cmd(f"torque {i}")) == 0.0 for i in range(4))
        with pytest.raises(DriverIOError, match=r"heartbeat error") as info:
            for _ in range(3):
                drives.cycle([0.05] * 4)
        assert info.value.code == 0x8130


def test_heartbeat_thread_keeps_the_drives_up_while_the_driver_is_open(clean):
    emu = clean
    events = emu.state(1)["hb_events"]
    with Cia402Drives(_config(emu.port, heartbeat_ms=600, sync_timeout=0.2)) as drives:
        drives.enable()
        time.sleep(1.0)  # no cycle yet: the heartbeat thread beats
        assert emu.state(1)["state"] == "OPERATION ENABLED"
        drives.cycle([0.0] * 4)
        time.sleep(1.0)  # without loop_heartbeat the thread beats on after the first cycle
        assert emu.state(1)["state"] == "OPERATION ENABLED"
        assert emu.state(1)["hb_events"] == events


_CONTROLLER = textwrap.dedent("""
    import sys, time
    from cablehaptics.drivers.cia402 import Cia402Config, Cia402Drives
    cfg = Cia402Config(port=int(sys.argv[1]), direction=(1, 1, -1, 1), heartbeat_ms=300,
                       sync_timeout=0.1, sdo_timeout=1.0)
    d = Cia402Drives(cfg)
    d.open(); d.enable()
    for k in range(20):
        d.cycle([0.05] * 4)
    print("running", flush=True)
    while True:
        d.cycle([0.05] * 4)
        time.sleep(0.001)
""")


def test_sigkill_of_the_controller_quick_stops_every_drive(clean):
    emu = clean
    env = dict(os.environ)
    env["PYTHONPATH"] = str(Path(__file__).resolve().parents[1] / "src") + os.pathsep + \
        env.get("PYTHONPATH", "")
    proc = subprocess.Popen([sys.executable, "-c", _CONTROLLER, str(emu.port)],
                            stdout=subprocess.PIPE, env=env, text=True)
    try:
        assert proc.stdout.readline().strip() == "running"
        assert {emu.state(n)["state"] for n in (1, 2, 3, 4)} == {"OPERATION ENABLED"}
        assert float(emu.cmd("torque 0")) == pytest.approx(0.05, abs=3e-4)
        proc.send_signal(signal.SIGKILL)
        proc.wait(10)
        killed = time.monotonic()
        while time.monotonic() - killed < 10.0:
            if all(emu.state(n)["state"] == "QUICK STOP ACTIVE" for n in (1, 2, 3, 4)):
                break
            time.sleep(0.02)
        for n in (1, 2, 3, 4):
            st_ = emu.state(n)
            assert st_["state"] == "QUICK STOP ACTIVE" and "0x8130" in st_["emcy"]
        assert all(float(emu.cmd(f"torque {i}")) == 0.0 for i in range(4))
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait(5)
        proc.stdout.close()


def test_statusword_pdo_at_a_rate_the_bus_can_carry(clean):
    emu = clean
    with Cia402Drives(_config(emu.port, statusword_pdo=True, rate=500.0)) as drives:
        assert drives.load.worst_case <= 0.9
        drives.enable()
        fb = drives.cycle([0.01] * 4)
        assert [state_of(w) for w in fb.statuswords] == ["OPERATION ENABLED"] * 4
        assert fb.fault is None


def test_bus_load_over_the_limit_is_refused_before_touching_the_bus():
    cfg = Cia402Config(port=1, statusword_pdo=True)  # nobody listens on port 1
    load = cia402_bus_load(cfg)
    # per period: 4 x (75 + 135 + 75) + 55 bits, plus 65 bits x 40 Hz of heartbeat
    assert load.worst_case == pytest.approx((4 * 285 + 55) / 1000 + 2600 / 1e6)
    with pytest.raises(DriverInitializationError) as info:
        Cia402Drives(cfg).open()
    text = str(info.value)
    assert "119.8% worst case" in text
    for advice in ("statusword_pdo = false", "lower rate (at most 750 Hz)", "second bus",
                   "CAN FD", "at most 2 drives"):
        assert advice in text
    # the advice is exact: 750 Hz and 2 drives fit, 751 Hz and 3 drives do not
    assert cia402_bus_load(Cia402Config(statusword_pdo=True, rate=750.0)).worst_case <= 0.9
    assert cia402_bus_load(Cia402Config(statusword_pdo=True, rate=751.0)).worst_case > 0.9
    two, three = (Cia402Config(statusword_pdo=True, node_ids=tuple(range(1, k + 1)),
                               counts_per_turn=(1,) * k, direction=(1,) * k) for k in (2, 3))
    assert cia402_bus_load(two).worst_case <= 0.9 < cia402_bus_load(three).worst_case
    default = cia402_bus_load(Cia402Config())
    assert default.worst_case == pytest.approx(0.8976) and default.nominal == pytest.approx(
        (4 * 63 + 47 + 4 * 111) / 1000 + 55 * 40 / 1e6)


# ------------------------------------------------------------------------------ configuration
def _table(tmp_path, text: str) -> Table:
    path = tmp_path / "h.toml"
    path.write_text(text)
    data = load_toml(path)
    return Table(data["hardware"]["drives"], "hardware.drives", str(path))


GOOD = """
[hardware.drives]
type = "cia402"
interface = "socketcand"
host = "127.0.0.1"
port = 29536
channel = "can0"
bitrate = 1000000
node_ids = [1, 2, 3, 4]
counts_per_turn = 4096
direction = [1, 1, -1, 1]
rated_torque = 0.5
heartbeat_ms = 50
sync_timeout = 0.002
"""


def test_config_from_the_contract_table(tmp_path):
    cfg = Cia402Config.from_table(_table(tmp_path, GOOD), reel_radius=0.03, rate=500.0)
    assert cfg.node_ids == (1, 2, 3, 4) and cfg.counts_per_turn == (4096,) * 4
    assert cfg.direction == (1, 1, -1, 1) and cfg.reel_radius == 0.03 and cfg.rate == 500.0
    assert cfg.address == "socketcand 127.0.0.1:29536 can0"


@pytest.mark.parametrize(("line", "field"), [
    ("node_ids = [1, 1]", "hardware.drives.node_ids"),
    ("node_ids = [0, 200]", "hardware.drives.node_ids"),
    ("direction = [1, 2, 1, 1]", "hardware.drives.direction"),
    ("counts_per_turn = [4096, 4096]", "hardware.drives.counts_per_turn"),
    ("rated_torque = -1.0", "hardware.drives.rated_torque"),
    ("heartbeat_ms = 0", "hardware.drives.heartbeat_ms"),
    ("interface = \"udp_multicast\"", "hardware.drives.interface"),
    ("type = \"odrive\"", "hardware.drives.type"),
    ("controller_id = 2", "hardware.drives.controller_id"),
    ("sync_timout = 0.1", "hardware.drives.sync_timout"),
])
def test_config_errors_name_file_and_field(tmp_path, line, field):
    key = line.split(" =")[0]
    text = "\n".join(x for x in GOOD.splitlines() if not x.startswith(key + " ")) + "\n" + line
    with pytest.raises(ConfigurationError) as info:
        Cia402Config.from_table(_table(tmp_path, text))
    assert info.value.field == field and str(tmp_path / "h.toml") in str(info.value)


# ------------------------------------------------------------------------------ fuzzing
_CFG = Cia402Config(statusword_pdo=True, direction=DIRECTION)
_REAL_IDS = [0x181, 0x182, 0x183, 0x184, 0x281, 0x284, 0x081, 0x084, 0x701, 0x704, 0x080,
             0x000, 0x581, 0x77F]


@settings(max_examples=400, deadline=None)
@given(st.one_of(st.sampled_from(_REAL_IDS), st.integers(0, 0x7FF)), st.binary(max_size=8),
       st.booleans())
def test_fuzzed_frames_give_only_own_errors_and_no_reading(cob, data, extended):
    codec = _Codec(_CFG, [500] * 4, [3000] * 4, can)
    pos, vel, sw, seen = [11, 12, 13, 14], [21, 22, 23, 24], [1, 2, 3, 4], [0] * 4
    msg = can.Message(arbitration_id=cob, data=data, is_extended_id=extended)
    before = (list(pos), list(vel), list(sw))
    try:
        got = codec.decode(msg, pos, vel, sw, seen)
    except CableHapticsError as exc:
        assert isinstance(exc, DriverIOError)
        assert (pos, vel, sw) == before  # nothing taken from a bad frame
        return
    if not extended and 0x181 <= cob <= 0x184 and len(data) == 8:
        i = cob - 0x181
        assert got == 1 and (pos[i], vel[i]) == struct.unpack("<ii", data)
    elif not extended and 0x281 <= cob <= 0x284 and len(data) == 2:
        assert got == 1 and sw[cob - 0x281] == struct.unpack("<H", data)[0]
    else:
        assert got == 0 and (pos, vel, sw) == before


def test_codec_units_by_hand():
    codec = _Codec(Cia402Config(direction=DIRECTION, counts_per_turn=(4096, 1000, 4096, 4096),
                                reel_radius=0.02), [500, 500, 250, 500], [3000] * 4, can)
    codec.encode([0.1, -0.05, 0.1, 100.0])
    permille = [struct.unpack("<h", m.data)[0] for m in codec.rpdo]
    # -direction * tau / rated * 1000, clamped to 0x6072 = 3000
    assert permille == [-200, 100, 400, -3000]
    with pytest.raises(ValueError, match="not finite"):
        codec.encode([float("nan"), 0, 0, 0])
    fb = codec.feedback([4096, 1000, 4096, -2048], [4096, 0, 0, 0], [0] * 4)
    circumference = 2 * math.pi * 0.02
    assert fb.payout == pytest.approx((circumference, circumference, -circumference,
                                       -circumference / 2))
    assert fb.payout_rate[0] == pytest.approx(circumference)


def test_benchmark_helper_measures_the_cyclic_codec():
    out = benchmark_codec(n_drives=4, periods=50, repeats=2)
    assert out["n_drives"] == 4 and out["codec_us"] > 0 and out["socketcand_send_text_us"] > 0
    assert out["socketcand_recv_parse_us"] > 0


def test_cycle_refuses_misuse_with_own_errors(clean):
    with Cia402Drives(_config(clean.port)) as drives:
        with pytest.raises(DriverIOError, match="before enable"):
            drives.cycle([0.0] * 4)
        drives.enable()
        with pytest.raises(DriverIOError, match="3 torques for 4 drives"):
            drives.cycle([0.0] * 3)
        with pytest.raises(DriverIOError, match="not finite"):
            drives.cycle([0.0, float("inf"), 0.0, 0.0])
        drives.cycle([0.0] * 4)  # still usable


def test_against_the_emulated_rig_of_the_simulated_device():
    """The real EmulatedRig (the paper's device, as `cablehaptics run`) behind the nodes."""
    emu = CanEmulator("--rig", "emulated", "--counts-per-turn", "16384", "--radius", "0.02",
                      timeout=120.0)
    try:
        cfg = _config(emu.port, direction=(1,) * 4, counts_per_turn=(16384,) * 4)
        tau = 5.0 * 0.02  # the minimum tension's torque [N m]
        with Cia402Drives(cfg) as drives:
            assert emu.cmd("rig").split()[2] == "t=0.000000"  # NMT reset: plant at home
            drives.enable()
            for _ in range(100):
                fb = drives.cycle([tau] * 4)
            assert emu.cmd("rig").split()[2] == "t=0.100000"  # one period per SYNC
            per_count = 2 * math.pi * 0.02 / 16384
            for i in range(4):
                true_payout, _rate = map(float, emu.cmd(f"payout {i}").split())
                assert abs(fb.payout[i] - true_payout) <= per_count
                assert float(emu.cmd(f"torque {i}")) == pytest.approx(tau, abs=2.5e-4)
        with Cia402Drives(cfg) as drives:  # the next session starts at home again
            assert emu.cmd("rig").split()[2] == "t=0.000000"
    finally:
        emu.close()
