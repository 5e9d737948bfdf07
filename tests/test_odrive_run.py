"""`cablehaptics run --hardware H.toml` with the ODrive and Net F/T drivers, against an emulator
in ANOTHER PROCESS, matches the same scripted run on SimulatedDevice (same seed, same plant).

The emulator process: the real emulated rig (`cablehaptics run`'s defaults: box_sphere
exploration, lumped plant, seed 0), a socketcand hub with one emulated ODrive per cable and the
emulated Net F/T. As in `cablehaptics emulate`, the rig is held at home until every axis is in
closed loop with some torque commanded (homing and enabling do not advance the physics), then
steps once per SYNC and publishes the sensor record; an NMT reset starts a new session.
The runs differ by what the wire changes: the ODrive's position estimate rounded to the encoder
count (where the simulated encoder floors: at most one count), the float32 torque, and the tare.
"""

from __future__ import annotations

import math
import multiprocessing as mp

import numpy as np
import pytest

from cablehaptics.cli.main import main
from cablehaptics.device import paper_device
from cablehaptics.runtime import load_log

pytest.importorskip("can")

LPC = paper_device().reel.length_per_count


def _emulator_main(conn) -> None:
    from cablehaptics.drivers.netft import NetFtConfig
    from cablehaptics.drivers.odrive import OdriveConfig
    from cablehaptics.emulator.netft_server import NetFtServer
    from cablehaptics.emulator.odrive_node import attach_odrive_nodes
    from cablehaptics.emulator.rig import EmulatedRig
    from cablehaptics.emulator.socketcand import SocketcandHub

    rig = EmulatedRig()
    spec = rig.spec
    m = rig.n_cables
    sensor_cfg = NetFtConfig(handle_mass=float(spec.sensor.handle_mass),
                             force_limit=float(spec.sensor.range))
    ft = NetFtServer(rig, "127.0.0.1", 0, sensor_cfg)
    state = {"stepping": False}
    nodes: list = []

    def on_sync() -> None:
        if not state["stepping"]:
            if all(n.enabled for n in nodes) and any(n.applied_torque != 0 for n in nodes):
                state["stepping"] = True
            else:
                return
        rig.step()
        ft.publish()

    def on_nmt(cs: int, _nid: int) -> None:
        if cs == 0x81:
            rig.reset()
            state["stepping"] = False
            ft.publish()

    hub = SocketcandHub(on_sync=on_sync, on_nmt=on_nmt)
    hub.start()
    ft.start()
    drives = OdriveConfig(node_ids=tuple(range(1, m + 1)),
                          direction=tuple((1, 1, -1, 1)[i % 4] for i in range(m)),
                          reel_radius=float(spec.reel.radius))
    nodes.extend(attach_odrive_nodes(hub, rig, drives, watchdog_ms=5000.0,  # not under test
                                     counts_per_turn=int(spec.reel.encoder_counts_per_turn)))
    conn.send({"can": hub.port, "ft": ft.port, "direction": list(drives.direction),
               "initial_lengths": rig.initial_lengths, "handle_mass": sensor_cfg.handle_mass,
               "force_limit": sensor_cfg.force_limit})
    try:
        conn.recv()
    except (EOFError, OSError):
        pass
    hub.stop()
    ft.stop()


@pytest.fixture(scope="module")
def hardware_file(tmp_path_factory):
    import tomli_w

    ctx = mp.get_context("spawn")
    conn, child = ctx.Pipe()
    proc = ctx.Process(target=_emulator_main, args=(child,), daemon=True)
    proc.start()
    child.close()
    if not conn.poll(120.0):
        proc.kill()
        pytest.fail("the emulator process did not start")
    info = conn.recv()
    path = tmp_path_factory.mktemp("odrive") / "H.toml"
    path.write_bytes(tomli_w.dumps({"hardware": {
        "backend": "hardware", "realtime": False, "sensor_lockstep": True,
        "sensor_timeout": 5.0, "velocity": "encoder",
        "initial_lengths": info["initial_lengths"],
        "sensor": {"type": "netft", "host": "127.0.0.1", "port": info["ft"],
                   "handle_mass": info["handle_mass"], "force_limit": info["force_limit"],
                   "stale_time": 5.0, "connect_timeout": 10.0},
        "drives": {"type": "odrive", "interface": "socketcand", "host": "127.0.0.1",
                   "port": info["can"], "node_ids": list(range(1, 5)),
                   "direction": info["direction"], "sync_timeout": 5.0,
                   "heartbeat_timeout": 5.0, "enable_timeout": 10.0,
                   # the emulated bus (TCP) has no bit time; 4 ODrives at 1 kHz are 98 % of a
                   # real 1 Mbit/s bus in the worst case (see docs/hardware-netft-odrive.md)
                   "max_bus_load": 1.0},
    }}).encode())
    yield path
    conn.send("quit")
    proc.join(10)
    if proc.is_alive():
        proc.kill()


def test_scripted_run_matches_the_simulated_device(hardware_file, tmp_path):
    args = ["run", "--duration", "1", "--quiet"]
    assert main([*args, "--hardware", str(hardware_file), "--out", str(tmp_path / "hw")]) == 0
    assert main([*args, "--out", str(tmp_path / "sim")]) == 0
    hw, sim = load_log(tmp_path / "hw"), load_log(tmp_path / "sim")
    assert len(hw) == len(sim) == 1000
    assert hw.metadata["plant"] == "hardware" and not hw.metadata["simulated"]
    np.testing.assert_array_equal(hw.per_cable("length")[0], sim.per_cable("length")[0])
    early = slice(0, 50)
    assert np.max(np.abs(hw.per_cable("length")[early] - sim.per_cable("length")[early])) \
        <= 4 * LPC + 1e-12
    dp = np.abs(hw.vector("p") - sim.vector("p"))
    df = np.abs(hw.vector("f_sensor") - sim.vector("f_sensor"))
    print(f"max |dp| = {dp.max() * 1e3:.3f} mm, rms |df| = {math.sqrt(np.mean(df ** 2)):.3f} N")
    assert dp.max() < 0.5e-3, dp.max()
    assert math.sqrt(np.mean(df ** 2)) < 0.3
