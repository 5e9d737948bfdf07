"""The Device conformance suite on a HardwareDevice made of the Net F/T and ODrive drivers,
against an emulator in ANOTHER PROCESS: the real emulated rig (nobody holding the handle), a
socketcand hub with one emulated ODrive per cable (stepped on SYNC, reset on NMT reset) and the
emulated Net F/T (one record per step). The suite's torque probe reads the rig's held torques.
"""

from __future__ import annotations

import multiprocessing as mp

import pytest

from cablehaptics.device.conformance import CHECKS, run_conformance
from cablehaptics.drivers.hardware_device import HardwareDevice
from cablehaptics.drivers.netft import NetFtConfig, NetFtSensor
from cablehaptics.drivers.odrive import OdriveConfig, OdriveDrives

pytest.importorskip("can")


def _drives_config(port: int, m: int, radius: float) -> OdriveConfig:
    # max_bus_load 1: four ODrives at 1 kHz are over a real 1 Mbit/s bus's worst case (98 %),
    # which the emulated bus (TCP) does not have; the check itself is tested in test_odrive.py
    return OdriveConfig(interface="socketcand", host="127.0.0.1", port=port,
                        node_ids=tuple(range(1, m + 1)),
                        direction=tuple((1, 1, -1, 1)[i % 4] for i in range(m)),
                        sync_timeout=5.0, heartbeat_ms=100.0, heartbeat_timeout=5.0,
                        enable_timeout=10.0, rate=1000.0, max_bus_load=1.0, reel_radius=radius)


def _emulator_main(conn) -> None:
    from cablehaptics.emulator.netft_server import NetFtServer
    from cablehaptics.emulator.odrive_node import attach_odrive_nodes
    from cablehaptics.emulator.rig import EmulatedRig
    from cablehaptics.emulator.socketcand import SocketcandHub

    rig = EmulatedRig(hand="none")
    spec = rig.spec
    sensor_cfg = NetFtConfig(handle_mass=float(spec.sensor.handle_mass),
                             force_limit=float(spec.sensor.range))
    ft = NetFtServer(rig, "127.0.0.1", 0, sensor_cfg)

    def on_sync() -> None:
        rig.step()
        ft.publish()

    hub = SocketcandHub(on_sync=on_sync,
                        on_nmt=lambda cs, nid: rig.reset() if cs == 0x81 else None)
    hub.start()
    ft.start()
    radius = float(spec.reel.radius)
    # the watchdog at 5 s, not the node's 50 ms default: neither process is real time (a loaded
    # machine stalls the controller between two checks for longer); the watchdog itself is
    # tested in test_odrive.py (on an injected clock, and with a killed controller)
    attach_odrive_nodes(hub, rig, _drives_config(hub.port, rig.n_cables, radius),
                        counts_per_turn=int(spec.reel.encoder_counts_per_turn),
                        watchdog_ms=5000.0)
    conn.send((hub.port, ft.port))
    while True:
        try:
            cmd = conn.recv()
        except (EOFError, OSError):
            break
        if cmd == "quit":
            break
        with hub.lock:
            conn.send([rig.torque(i) for i in range(rig.n_cables)])
    hub.stop()
    ft.stop()


@pytest.fixture(scope="module")
def emulator():
    ctx = mp.get_context("spawn")
    conn, child = ctx.Pipe()
    proc = ctx.Process(target=_emulator_main, args=(child,), daemon=True)
    proc.start()
    child.close()
    if not conn.poll(120.0):
        proc.kill()
        pytest.fail("the emulator process did not start")
    yield conn, *conn.recv()
    conn.send("quit")
    proc.join(10)
    if proc.is_alive():
        proc.kill()


def test_netft_and_odrive_hardware_device_passes_the_conformance_suite(emulator):
    from cablehaptics.device import paper_device
    from cablehaptics.simulation import SimulatedDevice

    conn, can_port, ft_port = emulator
    spec = SimulatedDevice(paper_device()).spec  # with its initial lengths (the rig's home)

    def make() -> HardwareDevice:
        sensor = NetFtSensor(NetFtConfig(port=ft_port, handle_mass=float(spec.sensor.handle_mass),
                                         force_limit=float(spec.sensor.range), stale_time=5.0,
                                         connect_timeout=10.0, bias_samples=10))
        drives = OdriveDrives(_drives_config(can_port, spec.n_cables, float(spec.reel.radius)))
        dev = HardwareDevice(spec, sensor, drives, dt=1e-3, realtime=False,
                             sensor_lockstep=True, sensor_timeout=5.0)
        dev.activate_on_first_use = True
        dev.connect()
        return dev

    def probe(_dev) -> list[float]:
        conn.send("torques")
        return conn.recv()

    passed = run_conformance(make, dt=1e-3, spec=spec, probe=probe)
    assert passed == list(CHECKS)
