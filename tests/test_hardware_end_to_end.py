"""End to end: the controller in this process, `cablehaptics emulate` in another one on
127.0.0.1 (socketcand CAN hub + emulated CiA 402 drives + emulated Net F/T), through the real
drivers and HardwareDevice.

Truth: the same scripted session on SimulatedDevice (same seed and plant). The emulator steps
the very same physics one period per SYNC, so the runs differ only by what the wire changes:
the drives' rounding of positions to counts (round, where the simulated encoder floors: at most
one count, 7.7 um), the torque's per-mille quantisation (0.667 mN m), and the sensor's tare at
start-up (it removes the first sample's noise, about 0.05 N, from every later reading).
"""

from __future__ import annotations

import math
import signal
import subprocess
import sys
import textwrap
import time

import numpy as np
import pytest

pytest.importorskip("can")
pytest.importorskip("canopen")

from cablehaptics.cli.main import main
from cablehaptics.device import paper_device
from cablehaptics.device.backends import open_device
from cablehaptics.device.conformance import run_conformance
from cablehaptics.emulator.server import EMULATED_WAIT, EmulatorProcess
from cablehaptics.runtime import load_log
from cablehaptics.simulation import SimulatedDevice

LPC = paper_device().reel.length_per_count


@pytest.fixture(scope="module")
def explore(tmp_path_factory):
    """An emulator with `cablehaptics run`'s defaults (box_sphere exploration, lumped, seed 0)."""
    with EmulatorProcess(tmp_path_factory.mktemp("emu")) as emu:
        yield emu


@pytest.fixture(scope="module")
def free(tmp_path_factory):
    """An emulator with nobody holding the handle."""
    with EmulatorProcess(tmp_path_factory.mktemp("emu_free"), ["--hand", "none"]) as emu:
        yield emu


def test_every_listener_binds_loopback(explore):
    text = explore.hardware.read_text()
    assert text.count('host = "127.0.0.1"') == 2
    out = subprocess.run(["ss", "-lntup"], capture_output=True, text=True).stdout
    pid = f"pid={explore.process.pid},"
    mine = [line for line in out.splitlines() if pid in line]
    if mine:  # ss is there: every socket of the emulator is on 127.0.0.1
        assert all("127.0.0.1:" in line for line in mine), mine


def test_scripted_run_matches_the_simulated_device(explore, tmp_path):
    args = ["run", "--duration", "3", "--quiet"]
    assert main([*args, "--hardware", str(explore.hardware), "--out", str(tmp_path / "hw")]) == 0
    assert main([*args, "--out", str(tmp_path / "sim")]) == 0
    hw, sim = load_log(tmp_path / "hw"), load_log(tmp_path / "sim")
    assert len(hw) == len(sim) == 3000
    assert hw.metadata["plant"] == "hardware" and not hw.metadata["simulated"]
    # the first sample: the home lengths exactly (offsets taken there)
    np.testing.assert_array_equal(hw.per_cable("length")[0], sim.per_cable("length")[0])
    # the first 50 ms, before contact: lengths within 4 counts (measured 3); the torques
    # differ more (a one-count difference is 7.7 mm/s in the velocity loop)
    early = slice(0, 50)
    assert np.max(np.abs(hw.per_cable("length")[early] - sim.per_cable("length")[early])) \
        <= 4 * LPC + 1e-12
    # the whole session (contacts with the box and the sphere amplify the differences)
    dp = np.abs(hw.vector("p") - sim.vector("p"))
    df = np.abs(hw.vector("f_sensor") - sim.vector("f_sensor"))
    assert dp.max() < 0.5e-3, dp.max()            # measured 0.15 mm
    assert math.sqrt(np.mean(df ** 2)) < 0.3      # measured 0.11 N rms
    # it renders the scene: contact happened in both runs
    assert hw["in_contact"].max() == sim["in_contact"].max() == 1


def test_sessions_restart_the_emulated_rig_at_home(explore, tmp_path):
    """Two runs against one emulator (each an NMT reset): bit-identical logs."""
    args = ["run", "--duration", "0.5", "--quiet", "--hardware", str(explore.hardware)]
    resets = explore.status()["resets"]
    assert main([*args, "--out", str(tmp_path / "a")]) == 0
    assert main([*args, "--out", str(tmp_path / "b")]) == 0
    assert explore.status()["resets"] >= resets + 2
    a, b = load_log(tmp_path / "a"), load_log(tmp_path / "b")
    for key in ("length", "cable_velocity", "torque_command"):
        np.testing.assert_array_equal(a.per_cable(key), b.per_cable(key))
    np.testing.assert_array_equal(a.vector("f_sensor"), b.vector("f_sensor"))


def test_hardware_device_passes_the_conformance_suite(free):
    spec = SimulatedDevice(paper_device()).spec
    passed = run_conformance(lambda: open_device(free.hardware), dt=1e-3, spec=spec,
                             probe=lambda dev: free.status()["torques"])
    assert "close_zero" in passed and "signs" in passed and len(passed) == 9


def test_drives_quick_stop_when_the_controller_is_killed(free):
    """SIGKILL the controller process: the drives' heartbeat consumer (0x1016) sees the
    controller's heartbeat stop and quick-stops (EMCY 0x8130), torque off."""
    script = textwrap.dedent(f"""
        import sys, time
        from cablehaptics.device.backends import open_device
        dev = open_device({str(free.hardware)!r})
        k = 0
        while True:
            dev.command_torques([0.1] * 4)
            dev.advance(1e-3)
            k += 1
            if k == 200:
                print("running", flush=True)
            time.sleep(0.001)
    """)
    proc = subprocess.Popen([sys.executable, "-c", script], stdout=subprocess.PIPE, text=True)
    try:
        assert proc.stdout.readline().strip() == "running"
        before = free.status()
        assert set(before["states"]) == {"OPERATION ENABLED"}
        assert all(t > 0 for t in before["torques"])
        proc.send_signal(signal.SIGKILL)
        proc.wait()
        t0 = time.monotonic()
        while time.monotonic() - t0 < 20.0:  # the consumer time (EMULATED_HEARTBEAT_MS) and more
            st = free.status()
            if set(st["states"]) == {"QUICK STOP ACTIVE"}:
                break
            time.sleep(0.002)
        assert set(st["states"]) == {"QUICK STOP ACTIVE"}, st["states"]
        assert st["torques"] == [0.0] * 4
        assert all(0x8130 in codes for codes in st["emcy"])
    finally:
        proc.kill()
        proc.wait()
        proc.stdout.close()


def _session_with(emu, fault, at, hardware=None, duration=1.4, **params):
    """One session with ``fault`` scheduled at ``at`` [s]; returns the result and the
    emulator's status after it (the device is closed by then)."""
    from cablehaptics.experiments.scenarios import build_session, run_session

    emu.request(cmd="unschedule")
    emu.request(cmd="schedule", fault=fault, at=at, **params)
    try:
        session = build_session("box_sphere", hardware=hardware or emu.hardware)
        result = run_session(session, None, duration=duration)
        return result, emu.status()
    finally:
        emu.request(cmd="unschedule")


def _names(result):
    return [e["name"] for e in result.events]


@pytest.mark.parametrize(
    ("fault", "params", "event", "stopped_by"),
    [
        ("drive_fault", {"cable": 1, "code": 0x2310}, "drive_fault", "drive_fault"),
        ("can_drop", {"cob_id": 0x182, "n": -1}, "drive_fault", "drive_fault"),
        ("encoder_freeze", {"cable": 0}, "encoder_frozen", "encoder_frozen"),
        ("cable_cut", {"cable": 2}, "cable_slack", "cable_slack"),
        ("sensor_status", {"word": 0x100}, "sensor_fault", None),
        ("sensor_saturate", {"on": True}, "sensor_fault", None),
        ("sensor_freeze", {"on": True}, "sensor_stale", None),
    ],
)
def test_each_wire_fault_gets_its_safe_state(explore, fault, params, event, stopped_by):
    result, st = _session_with(explore, fault, 1.0, **params)
    first = result.events[0]
    assert first["name"] == event, [e["detail"] for e in result.events[:2]]
    assert 1.0 <= first["t"] < 1.1, [e["detail"] for e in result.events[:2]]
    assert result.stopped_by == stopped_by
    if stopped_by is None:  # a sensor fault holds the cables at the least tension
        assert result.supervisor_mode == "hold" and result.n_steps == 1400
    # after the session: no drive holds torque (stopped, or ramped to tau_min and disabled)
    assert st["torques"] == [0.0] * 4
    assert "OPERATION ENABLED" not in st["states"]
    if fault == "drive_fault":
        assert st["states"][1] == "FAULT" and 0x2310 in st["emcy"][1]
    if fault == "encoder_freeze":
        assert st["max_tension"] < paper_device().max_tension


def test_a_motor_that_ignores_torque_is_cut_when_the_session_ends(explore):
    """The power stage keeps its torque whatever is commanded; the deactivation disables the
    drives, which cuts it."""
    _result, st = _session_with(explore, "torque_ignored", 1.0, duration=1.2, cable=0)
    assert st["torques"] == [0.0] * 4
    assert set(st["states"]) == {"SWITCH ON DISABLED"}


def test_a_silent_sensor_is_stale(explore, tmp_path):
    """No datagram at all: the driver's stale time (0.02 s here) makes the force NaN."""
    text = explore.hardware.read_text()
    assert text.count(f"stale_time = {EMULATED_WAIT!r}") == 1
    assert text.count(f"sensor_timeout = {EMULATED_WAIT!r}") == 1
    text = text.replace(f"stale_time = {EMULATED_WAIT!r}", "stale_time = 0.02").replace(
        f"sensor_timeout = {EMULATED_WAIT!r}", "sensor_timeout = 0.005")
    hw = tmp_path / "h.toml"
    hw.write_text(text)
    result, _st = _session_with(explore, "sensor_silence", 1.0, hardware=hw, duration=1.1,
                               on=True)
    assert _names(result)[0] == "sensor_fault"
    assert "stale" in result.events[0]["detail"]["fault"]
    assert result.supervisor_mode == "hold"


def test_home_writes_offsets_that_a_later_session_uses(free, tmp_path, capsys):
    home = tmp_path / "home.toml"
    assert main(["home", "--hardware", str(free.hardware), "--out", str(home)]) == 0
    assert f"wrote {home}" in capsys.readouterr().out
    from cablehaptics.drivers.config import read_home_file

    rho0, offsets = read_home_file(home, 4)
    spec = SimulatedDevice(paper_device()).spec
    np.testing.assert_allclose(rho0, spec.initial_lengths, rtol=0, atol=1e-12)
    hw = tmp_path / "h.toml"
    hw.write_text(free.hardware.read_text().replace(
        "[hardware]\n", f'[hardware]\nhome = "{home.name}"\n', 1))
    with open_device(hw) as dev:
        assert dev.describe()["offsets"] == list(offsets)
        np.testing.assert_allclose(dev.read_cable_lengths(), rho0, atol=1e-12)
    bad = tmp_path / "s.toml"
    bad.write_text('[hardware]\nbackend = "simulated"\n')
    assert main(["home", "--hardware", str(bad), "--out", str(tmp_path / "x.toml")]) == 2
    assert not (tmp_path / "x.toml").exists()


@pytest.fixture(scope="module")
def odrive(tmp_path_factory):
    """The emulator with ODrive (CANSimple) drives instead of CiA 402 ones."""
    with EmulatorProcess(tmp_path_factory.mktemp("emu_odrive"), ["--drives", "odrive"]) as emu:
        yield emu


def test_the_odrive_backend_matches_the_simulated_device_too(odrive, tmp_path):
    assert 'type = "odrive"' in odrive.hardware.read_text()
    args = ["run", "--duration", "2", "--quiet"]
    assert main([*args, "--hardware", str(odrive.hardware), "--out", str(tmp_path / "hw")]) == 0
    assert main([*args, "--out", str(tmp_path / "sim")]) == 0
    hw, sim = load_log(tmp_path / "hw"), load_log(tmp_path / "sim")
    assert len(hw) == len(sim) == 2000 and hw.events == []
    np.testing.assert_array_equal(hw.per_cable("length")[0], sim.per_cable("length")[0])
    assert np.abs(hw.vector("p") - sim.vector("p")).max() < 0.5e-3


def test_hardware_device_on_odrives_passes_the_conformance_suite(tmp_path):
    spec = SimulatedDevice(paper_device()).spec
    with EmulatorProcess(tmp_path, ["--drives", "odrive", "--hand", "none"]) as emu:
        passed = run_conformance(lambda: open_device(emu.hardware), dt=1e-3, spec=spec,
                                 probe=lambda dev: emu.status()["torques"])
    assert len(passed) == 9


def test_demo_runs_on_the_hardware_backend(explore, tmp_path):
    out = tmp_path / "demo"
    assert main(["demo", "--hardware", str(explore.hardware), "--duration", "0.3", "--quiet",
                 "--no-figures", "--out", str(out)]) == 0
    log = load_log(out / "log")
    assert len(log) == 300 and log.metadata["plant"] == "hardware"
    assert (out / "summary.txt").read_text().startswith("steps: 300")


def test_faults_from_the_emulators_command_line_recur_in_every_session(tmp_path):
    from cablehaptics.experiments.scenarios import build_session, run_session

    with EmulatorProcess(tmp_path, ["--fault", "drive_fault@0.3:cable=2,code=0x4310"]) as emu:
        for _ in range(2):
            result = run_session(build_session("box_sphere", hardware=emu.hardware), None,
                                 duration=0.6)
            first = result.events[0]
            assert first["name"] == "drive_fault" and 0.3 <= first["t"] < 0.35
            assert "0x4310" in first["detail"]["fault"]
            assert result.stopped_by == "drive_fault"
