"""A motor stuck at its last torque (the emulator's ``torque_ignored``: the drive's power stage
keeps the torque it holds and ignores new target torques), detected from the drive's own torque
report (CiA 402 torque actual 0x6077, mapped into TPDO1 by SDO and read back) and stopped by the
device's quick stop of every drive.

End to end: the controller and the drivers in this process, ``cablehaptics emulate`` in another
one on 127.0.0.1. Truth: the emulator's true cable tensions and the torque its drives really
apply (its status), and the frame layouts of CiA 301 (a standard CAN frame's worst-case bits).
"""

from __future__ import annotations

import math
import struct

import numpy as np
import pytest

pytest.importorskip("can")
pytest.importorskip("canopen")

import can

from cablehaptics.config import Table
from cablehaptics.device import paper_device
from cablehaptics.drivers.base import DriveFeedback, ReelDriveDriver
from cablehaptics.drivers.cia402 import (
    Cia402Config,
    _Codec,
    cia402_bus_load,
    cia402_schedule,
)
from cablehaptics.emulator.server import EmulatorProcess
from cablehaptics.errors import ConfigurationError, DriverIOError

SPEC = paper_device()
DT = 1e-3

#: The stuck-motor matrix tested here end to end: (cable, time the motor sticks [s]) over the
#: box-and-sphere exploration (free motion, the box, the sphere, pulling back).
MATRIX = [(0, 0.6), (1, 1.2), (2, 1.9), (3, 2.6), (1, 3.5)]


@pytest.fixture(scope="module")
def emu(tmp_path_factory):
    """An emulator with `cablehaptics run`'s defaults (box_sphere exploration, lumped, seed 0);
    its hardware file maps the torque actual value (velocity = "encoder": TPDO1 = position +
    torque actual)."""
    with EmulatorProcess(tmp_path_factory.mktemp("emu_stuck")) as e:
        yield e


def run_stuck(emu, cable, at, *, duration=None, hardware=None, **session_options):
    """One session with cable ``cable``'s drive stuck from ``at`` [s]; returns the result, the
    emulator's status after it and the session (its device is closed by then)."""
    from cablehaptics.experiments.scenarios import build_session, run_session

    emu.request(cmd="unschedule")
    if cable is not None:
        emu.request(cmd="schedule", fault="torque_ignored", at=at, cable=cable)
    try:
        session = build_session("box_sphere", hardware=hardware or emu.hardware,
                                **session_options)
        result = run_session(session, None, duration=duration or at + 0.55)
        return result, emu.status(), session
    finally:
        emu.request(cmd="unschedule")


@pytest.mark.parametrize(("cable", "at"), MATRIX)
def test_a_stuck_motor_is_stopped_within_a_few_periods(emu, cable, at):
    result, st, session = run_stuck(emu, cable, at)
    first = result.events[0]
    assert first["name"] == "torque_not_followed", [e["detail"] for e in result.events[:2]]
    assert f"drive {cable} " in first["detail"]["fault"]
    assert result.stopped_by == "torque_not_followed"
    # the drive's report differs from the command once the controller's command moves away
    # from the stuck torque by the tolerance (2 N of tension); then 3 periods (5-289 ms over
    # the 20 cases of docs/hardware.md)
    latency = first["t"] - at
    assert 0 < latency < 0.3
    # safe state: the drives were quick-stopped in the period of the detection: no SYNC
    # followed (the emulated plant stepped last in that period) ...
    assert st["time"] <= first["t"] + 2 * DT
    # ... and after the session no drive applies torque, the stuck one included
    assert st["torques"] == [0.0] * 4
    assert "OPERATION ENABLED" not in st["states"]
    # the hazard: no cable came near the maximum tension after the fault
    assert st["fault_time"] == pytest.approx(at, abs=1.5e-3)
    assert st["max_tension_after_fault"] < 0.8 * SPEC.max_tension
    assert session.device.torque_check["checked"] >= round(at / DT)


def _no_torque_report(emu, tmp_path):
    text = emu.hardware.read_text()
    assert "[hardware.drives]" in text and "torque_actual" not in text
    off = tmp_path / "off.toml"
    off.write_text(text.replace("[hardware.drives]\n",
                                '[hardware.drives]\ntorque_actual = "off"\n'))
    return off


@pytest.mark.parametrize(("cable", "at"), [(1, 1.2), (3, 3.5)])
def test_without_the_torque_report_the_momentum_check_stops_it(emu, tmp_path, cable, at):
    """Drives that report no torque (``torque_actual = "off"``, as ODrives here): the
    supervisor's momentum observer sees the stuck motor through the drivers and the device's
    quick stop cuts every drive."""
    result, st, session = run_stuck(emu, cable, at, hardware=_no_torque_report(emu, tmp_path),
                                    duration=at + 1.2)
    assert session.device.torque_check["checked"] == 0
    first = result.events[0]
    assert first["name"] == "force_imbalance", [e["detail"] for e in result.events[:2]]
    assert first["detail"]["cable"] == cable
    assert at < first["t"] < at + 1.0
    assert result.stopped_by == "force_imbalance"
    assert st["time"] <= first["t"] + 2 * DT  # quick-stopped in the detection's period
    assert st["torques"] == [0.0] * 4
    assert st["max_tension_after_fault"] < 0.8 * SPEC.max_tension


def test_without_either_check_the_stuck_motor_keeps_pulling(emu, tmp_path):
    """The hazard the checks remove: no torque report and the momentum check disarmed; the
    session runs to its end with the motor stuck, and only the final disable cuts it."""
    result, st, _session = run_stuck(emu, 1, 1.2, hardware=_no_torque_report(emu, tmp_path),
                                     supervisor_options={"momentum_limit": 1e9})
    assert not {"torque_not_followed", "force_imbalance"} & {e["name"] for e in result.events}
    assert result.stopped_by is None
    # stepped to the end and through the deactivation ramp (0.2 s), the motor still stuck
    assert st["time"] == pytest.approx(1.2 + 0.55 + 0.2, abs=2e-3)
    assert set(st["states"]) == {"SWITCH ON DISABLED"}


def test_no_false_alarm_on_the_healthy_sessions(emu):
    """The box-and-sphere session with the default controller and with the paper's law
    (``feedforward = "none"``): the drives' torque reports equal the commands in every
    period."""
    for options in ({}, {"controller_options": {"feedforward": "none"}}):
        result, _st, session = run_stuck(emu, None, 0.0, duration=1.5, **options)
        assert result.events == [] and result.stopped_by is None, result.events[:2]
        check = session.device.torque_check
        assert check["checked"] >= 1500 and check["largest_residual"] == 0.0
        assert session.device.describe()["torque_check"].startswith("torque_tolerance")


# ---------------------------------------------------------------------------- no I/O
def _worst_bits(n_bytes: int) -> int:
    """Worst-case bits of a standard (11-bit id) CAN data frame with n data bytes: 34 + 8 n
    bits under stuffing (SOF to CRC), one stuff bit per 4 of them after the first at worst,
    plus 13 unstuffed (CRC delimiter 1, ACK 2, EOF 7, intermission 3)."""
    stuffed = 34 + 8 * n_bytes
    return stuffed + (stuffed - 1) // 4 + 13


@pytest.mark.parametrize(("where", "tpdo1", "tpdo2"),
                         [("off", 8, 0), ("tpdo1", 6, 0), ("tpdo2", 8, 2)])
def test_bus_load_of_each_torque_actual_mapping(where, tpdo1, tpdo2):
    cfg = Cia402Config(torque_actual=where, rate=1000.0)
    names = [f.name for f in cia402_schedule(cfg)]
    assert sum("0x6077" in n for n in names) == (where != "off")
    bits = 4 * _worst_bits(2) + _worst_bits(0) + 4 * _worst_bits(tpdo1)
    if tpdo2:
        bits += 4 * _worst_bits(tpdo2)
    beat = _worst_bits(1) * 2000.0 / cfg.heartbeat_ms
    expected = (bits * 1000.0 + beat) / cfg.bitrate
    assert cia402_bus_load(cfg).worst_case == pytest.approx(expected, rel=1e-9)


def _table(velocity, rate=1000.0, **keys):
    data = {"type": "cia402", "rated_torque": 0.5, "node_ids": [1, 2, 3, 4], **keys}
    return Cia402Config.from_table(Table(data, "hardware.drives", "h.toml"), rate=rate,
                                   velocity=velocity)


def test_torque_actual_default_follows_the_velocity_source_and_the_bus_load():
    assert _table("encoder").torque_actual == "tpdo1"  # 6-byte TPDO1: less load than today
    assert cia402_bus_load(_table("encoder")).worst_case < cia402_bus_load(
        Cia402Config()).worst_case
    # the drive's velocity fills TPDO1; a TPDO2 fits at 500 Hz, not at 1 kHz with 4 drives
    assert _table("drive").torque_actual == "off"
    assert _table("drive", rate=500.0).torque_actual == "tpdo2"
    assert _table("encoder", torque_actual="off").torque_actual == "off"
    with pytest.raises(ConfigurationError, match=r"h\.toml.*torque_actual.*velocity = 'encoder'"):
        _table("drive", torque_actual="tpdo1")
    with pytest.raises(ConfigurationError, match="torque_actual"):
        _table("encoder", torque_actual="tpdo3")


def _msg(arbitration_id, data):
    return can.Message(arbitration_id=arbitration_id, data=data, is_extended_id=False)


@pytest.mark.parametrize("where", ["tpdo1", "tpdo2"])
def test_codec_decodes_the_torque_actual_and_refuses_a_wrong_length(where):
    cfg = Cia402Config(torque_actual=where, direction=(1, -1, 1, -1),
                       counts_per_turn=(16384,) * 4)
    codec = _Codec(cfg, [500] * 4, [3000] * 4, can)
    torques = [0.1, -0.2, 0.4, 0.25]  # [N m], winding
    codec.encode(torques)
    sent = [struct.unpack("<h", bytes(m.data))[0] for m in codec.rpdo]
    # per mille of 0.5 N m, sign: a positive drive torque pays out with direction +1
    assert sent == [round(-d * t / 0.5 * 1000) for d, t in zip(cfg.direction, torques,
                                                               strict=True)]
    pos, vel, sw, seen = [0] * 4, [0] * 4, [0] * 4, [0] * 4
    got = 0
    for i, nid in enumerate(cfg.node_ids):
        actual = sent[i] + (50 if i == 2 else 0)  # drive 2 produces 50 per mille more
        if where == "tpdo1":
            got += codec.decode(_msg(0x180 + nid, struct.pack("<ih", 100 * nid, actual)),
                                pos, vel, sw, seen)
        else:
            got += codec.decode(_msg(0x180 + nid, struct.pack("<ii", 100 * nid, 7)),
                                pos, vel, sw, seen)
            got += codec.decode(_msg(0x280 + nid, struct.pack("<h", actual)),
                                pos, vel, sw, seen)
    assert got == codec.expected
    fb = codec.feedback(pos, vel, sw)
    assert fb.torque_commanded == pytest.approx(torques, abs=0.5e-3 * 0.5)
    # 50 per mille of 0.5 N m more toward positive counts, which pay out (direction +1)
    assert fb.torque_actual[2] == pytest.approx(fb.torque_commanded[2] - 0.025)
    for i in (0, 1, 3):
        assert fb.torque_actual[i] == fb.torque_commanded[i]
    if where == "tpdo1":
        assert all(math.isnan(v) for v in fb.payout_rate)  # no 0x606C mapped
        bad = _msg(0x181, struct.pack("<ii", 1, 2))
    else:
        bad = _msg(0x281, b"\x01\x02\x03")
    with pytest.raises(DriverIOError, match="0x6077"):
        codec.decode(bad, pos, vel, sw, seen)


# ---------------------------------------------------------------------------- the rule
class _ScriptedDrives(ReelDriveDriver):
    """Drives whose torque report is scripted (the HardwareDevice's rule, without a bus: the
    protocol path is the end-to-end tests' above)."""

    name, address, n_drives = "scripted", "nowhere", 4

    def __init__(self, report):
        self.report, self.quick_stops, self.k = report, 0, 0
        self.config = Cia402Config(torque_actual="tpdo1")

    def open(self):
        pass

    def enable(self):
        pass

    def cycle(self, torques):
        actual = self.report(self.k, tuple(torques))
        self.k += 1
        return DriveFeedback((0.0,) * 4, (0.0,) * 4, None, (), tuple(torques), actual)

    def quick_stop(self):
        self.quick_stops += 1

    def disable(self):
        pass

    def close(self):
        pass


class _Sensor:
    name, address = "sensor", "nowhere"

    def open(self):
        pass

    def bias(self):
        pass

    def read(self):
        from cablehaptics.drivers.base import WrenchReading

        return WrenchReading((0.0, 0.0, 0.0), (0.0, 0.0, 0.0), 0.0, 0, None)

    def close(self):
        pass


def _device(report, steps):
    from cablehaptics.drivers.hardware_device import HardwareDevice

    drives = _ScriptedDrives(report)
    dev = HardwareDevice(SPEC, _Sensor(), drives, dt=DT, realtime=False, velocity="encoder")
    dev.configure()
    dev.activate()
    for k in range(steps):
        tau = 0.1 + (0.5 if k >= 5 else 0.0)  # a step of 0.5 N m at period 5
        dev.command_torques([tau] * 4)
        dev.advance(DT)
    return dev, drives


def test_one_period_of_drive_lag_is_followed_two_are_not():
    last = {}

    def lag(n):
        def report(k, torques):
            hist = last.setdefault(n, [])
            hist.append(torques)
            return hist[max(0, len(hist) - 1 - n)]
        return report

    dev, drives = _device(lag(1), 20)
    assert dev.fault() is None and drives.quick_stops == 0
    assert dev.torque_check["largest_residual"] == 0.0
    dev, drives = _device(lag(4), 20)  # reports 4 periods late: 3 periods off after the step
    assert dev.fault() is not None and "does not follow its torque command" in dev.fault()
    assert drives.quick_stops == 1
    assert all(math.isnan(v) for v in dev.read_cable_lengths())


def test_a_difference_within_the_tolerance_or_shorter_than_the_periods_is_no_fault():
    tol = 0.02 * SPEC.actuator.max_torque
    dev, _ = _device(lambda k, t: tuple(v + 0.9 * tol for v in t), 20)
    assert dev.fault() is None
    # two periods over the tolerance, then back: the count restarts
    dev, _ = _device(lambda k, t: tuple(v + (2 * tol if k in (8, 9, 12, 13) else 0)
                                        for v in t), 20)
    assert dev.fault() is None
    dev, _ = _device(lambda k, t: tuple(v + (2 * tol if 8 <= k <= 10 else 0) for v in t), 20)
    assert "drive 0 " in (dev.fault() or "")


# ---------------------------------------------------------------------------- the observer
def _static_pose():
    """A pose at rest at home with torques in equilibrium with the weight and a sensor force
    (``-sum u_i tau_i / r + (m_p + m_h) g + f = 0``), all torques positive."""
    p = SPEC.home_position()
    a = np.asarray(SPEC.mechanism.effective_anchors)
    u = (p - a) / np.linalg.norm(p - a, axis=1, keepdims=True)
    f = np.array([1.5, -2.0, 0.5])
    need = SPEC.reel.radius * (np.array([0.0, 0.0, -9.81 * (SPEC.platform.mass
                                                              + SPEC.sensor.handle_mass)]) + f)
    A = u.T  # 3 x m: sum_i u_i tau_i
    tau = np.linalg.lstsq(A, need, rcond=None)[0]
    null = np.linalg.svd(A)[2][-1]
    null = null if null.sum() > 0 else -null
    assert np.all(null > 0)  # a fully constrained pose: a positive internal tension exists
    tau = tau + null * max(0.0, 0.3 - tau.min()) / null.min()
    assert np.allclose(A @ tau, need) and tau.min() > 0.29
    return tuple(p), u, tuple(f), tau


def test_observer_is_zero_at_rest_in_equilibrium_and_shows_a_motor_off_its_command():
    """Exact statics: the residual is 0 while the torques balance the weight and the sensor
    force, and ``u_j delta / r`` (magnitude delta / r, along cable j) when motor j is commanded
    delta more and nothing moves (the motor did not produce it)."""
    from cablehaptics.runtime.safety import MomentumObserver

    p, u, f, tau = _static_pose()
    obs = MomentumObserver(SPEC, dt=DT)
    n = obs.n + obs.smooth + 5
    rates = (0.0,) * 4
    for _ in range(n):
        obs.update(p, rates, f, tuple(tau))
    assert obs.magnitude < 1e-9
    delta, j = 0.1, 2  # [N m] on cable 2: 5 N of tension
    for _ in range(n):
        obs.update(p, rates, f, tuple(tau + delta * (np.arange(4) == j)))
    assert obs.magnitude == pytest.approx(delta / SPEC.reel.radius, rel=1e-9)
    assert np.allclose(obs.residual, u[j] * delta / SPEC.reel.radius, rtol=1e-9)
    assert obs.likely_cable() == j
    obs.reset()
    assert obs.magnitude == 0.0 and obs.update(p, rates, f, tuple(tau)) == 0.0


def _sim(fault=None, plant="lumped", duration=None, **options):
    from cablehaptics.experiments.scenarios import build_session, run_session

    s = build_session("box_sphere", plant=plant,
                      supervisor_options={"momentum_check": True},
                      controller_options=options or None)
    if fault is not None:
        s.device.schedule_fault("torque_ignored", fault[1], cable=fault[0])
    return s, run_session(s, None, duration=duration)


@pytest.mark.parametrize(("plant", "options"), [("lumped", {}), ("rigid", {}),
                                                ("lumped", {"feedforward": "none"})])
def test_momentum_check_gives_no_false_alarm_on_the_demo(plant, options):
    _s, r = _sim(plant=plant, **options)
    assert r.events == [] and r.stopped_by is None


@pytest.mark.parametrize(("plant", "cable", "at"), [("lumped", 2, 1.9), ("rigid", 0, 3.5)])
def test_momentum_check_stops_a_stuck_motor_on_the_simulated_device(plant, cable, at):
    _s, r = _sim(fault=(cable, at), plant=plant, duration=at + 1.0)
    first = r.events[0]
    assert first["name"] == "force_imbalance" and first["detail"]["cable"] == cable
    assert at < first["t"] < at + 0.5
    k0, k1 = round(at / DT), round(first["t"] / DT)
    assert r.log.per_cable("tension")[k0:k1 + 1].max() < 0.8 * SPEC.max_tension
    # the residual measured the stuck motor's torque error (truth: the plant's applied torque)
    err = np.abs(r.log.per_cable("torque_command")[k0:k1 + 1, cable]
                 - r.log.per_cable("torque_applied")[k0:k1 + 1, cable]) / SPEC.reel.radius
    assert err.max() >= first["detail"]["magnitude"] - 1.0


def test_the_momentum_check_cuts_the_drives_through_the_quick_stop_hook():
    from cablehaptics.experiments.scenarios import build_session, run_session

    s = build_session("box_sphere")
    calls = []
    s.supervisor.enable_momentum_check(lambda: calls.append(s.device.time()))
    assert not s.supervisor.fast_path_ready  # every period goes through the checks
    s.device.schedule_fault("torque_ignored", 1.2, cable=3)
    r = run_session(s, None, duration=1.6)
    assert r.stopped_by == "force_imbalance" and len(calls) == 1
    assert calls[0] == pytest.approx(r.events[0]["t"] + DT, abs=1.5 * DT)
    with pytest.raises(ConfigurationError, match="momentum_limit"):
        build_session("box_sphere", supervisor_options={"momentum_limit": -1.0})


class _Observed:
    """A controller that feeds a MomentumObserver with what the supervisor would see."""

    def __init__(self, controller, observer, out):
        self._c, self._o, self._out = controller, observer, out

    def step(self, lengths, rates, force, *args, **kwargs):
        res = self._c.step(lengths, rates, force, *args, **kwargs)
        self._out.append(self._o.update(res.position, rates, force, res.torques))
        return res

    def __getattr__(self, name):
        return getattr(self._c, name)


@pytest.fixture
def observed_experiments(monkeypatch):
    """Every experiment's closed loop, period by period, with a MomentumObserver beside it;
    yields the list of each run's residual magnitudes [N]."""
    import cablehaptics.experiments.bounce as bounce
    import cablehaptics.experiments.recording as recording
    from cablehaptics.runtime.safety import MomentumObserver

    runs: list[list[float]] = []
    original = recording.record_closed_loop

    def record(device, controller, *args, **kwargs):
        kwargs["fused"] = False
        runs.append([])
        obs = MomentumObserver(device.spec, dt=kwargs.get("dt", DT))
        return original(device, _Observed(controller, obs, runs[-1]), *args, **kwargs)

    monkeypatch.setattr(recording, "record_closed_loop", record)
    monkeypatch.setattr(bounce, "record_closed_loop", record)
    return runs


def test_no_false_alarm_on_the_experiments_motions(observed_experiments, tmp_path):
    """The trajectory tour, the bounce, a force reversal, the Z-width strikes of the stiffest
    wall (unstable: it rings) with its press test: the residual stays under the default limit
    (3 N) with a margin (measured: 1 N at most, docs/hardware.md)."""
    from cablehaptics.experiments.bounce import run_bounce
    from cablehaptics.experiments.executor import SerialExecutor
    from cablehaptics.experiments.stability import run_stability
    from cablehaptics.experiments.trajectory import run_trajectory
    from cablehaptics.experiments.transparency import measure_force_reversal
    from cablehaptics.runtime.safety import SafetySupervisor

    limit = SafetySupervisor(SPEC).momentum_limit
    run_trajectory(tmp_path / "t", quick=True)
    run_bounce(tmp_path / "b", quick=True)
    measure_force_reversal()
    run_stability(tmp_path / "z", quick=True, fused=False, executor=SerialExecutor(),
                  grid={"stiffness": [5e5], "damping": [0.0], "mass": [0.5]})
    assert len(observed_experiments) >= 5
    worst = max(max(r) for r in observed_experiments if r)
    assert worst < 0.6 * limit, worst


def _matrix() -> None:  # pragma: no cover - the measurement of docs/hardware.md
    """Print the stuck-motor matrix of docs/hardware.md (each cable stuck at five times):
    emulator with and without the drives' torque report, simulated lumped and rigid."""
    import tempfile
    from pathlib import Path

    from cablehaptics.experiments.scenarios import build_session, run_session

    cases = [(c, t) for t in (0.6, 1.2, 1.9, 2.6, 3.5) for c in range(4)]
    with EmulatorProcess(Path(tempfile.mkdtemp())) as emu:
        for label, hardware in (("emulator, torque report", None),
                                ("emulator, observer", _no_torque_report(
                                    emu, Path(tempfile.mkdtemp())))):
            for c, at in cases:
                r, st, _s = run_stuck(emu, c, at, hardware=hardware, duration=at + 1.5)
                stop = next((e for e in r.events if e["action"] != "log"), None)
                print(label, c, at, stop and stop["name"],
                      stop and round((stop["t"] - at) * 1e3), st["max_tension_after_fault"])
    for plant in ("lumped", "rigid"):
        for c, at in cases:
            s = build_session("box_sphere", plant=plant,
                              supervisor_options={"momentum_check": True})
            s.device.schedule_fault("torque_ignored", at, cable=c)
            r = run_session(s, None, duration=at + 1.5)
            stop = next((e for e in r.events if e["action"] != "log" and e["t"] >= at), None)
            k0 = round(at / DT)
            k1 = round(stop["t"] / DT) + 1 if stop else None
            print("simulated", plant, c, at, stop and stop["name"],
                  stop and stop["detail"].get("cable"),
                  stop and round((stop["t"] - at) * 1e3),
                  float(r.log.per_cable("tension")[k0:k1].max()))


if __name__ == "__main__":
    _matrix()


_HARDWARE_FILE = """[hardware]
backend = "hardware"
realtime = false
velocity = "encoder"
{top}
[hardware.sensor]
type = "netft"
host = "127.0.0.1"
counts_per_force = 1000000.0
counts_per_torque = 1000000.0

[hardware.drives]
type = "cia402"
interface = "socketcand"
host = "127.0.0.1"
port = 29536
node_ids = [1, 2, 3, 4]
counts_per_turn = [16384, 16384, 16384, 16384]
direction = [1, 1, -1, 1]
rated_torque = 0.667
{drives}
"""


@pytest.mark.parametrize(
    ("top", "drives", "field"),
    [
        ("torque_tolerance = -1.0", "", "hardware.torque_tolerance"),
        ("torque_tolerance = \"big\"", "", "hardware.torque_tolerance"),
        ("torque_periods = 0", "", "hardware.torque_periods"),
        ("torque_periods = 2.5", "", "hardware.torque_periods"),
        ("", "torque_actual = \"tpdo3\"", "hardware.drives.torque_actual"),
        ("pipeline = \"yes\"", "", "hardware.pipeline"),
        ("pipeline = 1", "", "hardware.pipeline"),
    ],
)
def test_bad_stuck_motor_keys_are_one_line_exit_2_and_no_run(tmp_path, capsys, top, drives,
                                                              field):
    """The new keys are checked before anything connects: no emulator runs here."""
    from cablehaptics.cli.main import main

    hw = tmp_path / "h.toml"
    hw.write_text(_HARDWARE_FILE.format(top=top, drives=drives))
    out = tmp_path / "run"
    assert main(["run", "--duration", "0.1", "--quiet", "--out", str(out),
                 "--hardware", str(hw)]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and str(hw) in err and field in err, err
    assert not out.exists()
