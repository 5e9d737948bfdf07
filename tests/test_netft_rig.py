"""The Net F/T client against the emulated sensor on the real emulated rig, in another process.

The rig (:class:`~cablehaptics.emulator.rig.EmulatedRig`) produces the raw sensor-frame wrench of
a rotated, offset gauge carrying the handle; the client, configured with the same rotation and
handle mass, must give back the simulated sensor's base-frame reading minus its value at the
tare, whatever the rotation and the offset.
"""

from __future__ import annotations

import math
import multiprocessing as mp

import pytest

from cablehaptics.drivers.netft import NetFtConfig, NetFtSensor

# 90 degrees about x, then 30 degrees about z (sensor frame -> base frame, rows)
_C, _S = math.cos(math.pi / 6), math.sin(math.pi / 6)
ROTATION = ((_C, 0.0, _S), (_S, 0.0, -_C), (0.0, 1.0, 0.0))
OFFSET = (1.5, -0.7, 2.25, 0.01, -0.02, 0.03)
CPF = 200000.0


def _rig_main(conn) -> None:
    from cablehaptics.emulator.netft_server import NetFtServer
    from cablehaptics.emulator.rig import EmulatedRig

    rig = EmulatedRig(hand="explore", sensor_rotation=ROTATION, sensor_offset=OFFSET)
    cfg = NetFtConfig(counts_per_force=CPF, counts_per_torque=CPF,
                      force_limit=float(rig.spec.sensor.range))
    server = NetFtServer(rig, "127.0.0.1", 0, cfg, idle_after=0.0)
    server.start()
    conn.send((server.port, float(rig.spec.sensor.handle_mass), tuple(rig._force)))
    while True:
        try:
            cmd, n = conn.recv()
        except (EOFError, OSError):
            break
        if cmd == "quit":
            break
        forces = []
        with server._lock:  # hold the keep-alive while the rig steps
            server.set_idle_after(1e9)
            for _ in range(n):
                rig.step()
                server.publish()
                forces.append(tuple(rig._force))  # the simulated sensor's base-frame reading
        conn.send((server.rdt_sequence, forces))
    server.stop()


@pytest.fixture(scope="module")
def rig_server():
    ctx = mp.get_context("spawn")
    conn, child = ctx.Pipe()
    proc = ctx.Process(target=_rig_main, args=(child,), daemon=True)
    proc.start()
    child.close()
    if not conn.poll(120.0):
        proc.kill()
        pytest.fail("the rig process did not start")
    port, handle_mass, f0 = conn.recv()
    yield conn, port, handle_mass, f0
    conn.send(("quit", 0))
    proc.join(10)
    if proc.is_alive():
        proc.kill()


def test_tared_reading_is_the_simulated_sensor_force_in_the_base_frame(rig_server):
    conn, port, handle_mass, f0 = rig_server
    assert handle_mass > 0  # the weight compensation is exercised
    sensor = NetFtSensor(NetFtConfig(port=port, counts_per_force=CPF, counts_per_torque=CPF,
                                     rotation=ROTATION, handle_mass=handle_mass,
                                     stale_time=30.0, connect_timeout=10.0, bias_samples=10))
    with sensor:
        untared = sensor.read()
        # before the tare: the gauge's offset shows, rotated into the base frame
        ro = [sum(ROTATION[i][k] * OFFSET[k] for k in range(3)) for i in range(3)]
        for i in range(3):
            assert untared.force[i] == pytest.approx(f0[i] + ro[i], abs=2 / CPF)
        sensor.bias()  # on the keep-alive stream of the rig at home
        conn.send(("step", 60))
        last, forces = conn.recv()
        reading = sensor.wait_newer((last - 1) % 2**32, 10.0)
        assert reading.sequence == last and reading.fault is None
        want = [forces[-1][i] - f0[i] for i in range(3)]
        assert max(abs(v) for v in want) > 1e-3  # the hand script moved the force
        for i in range(3):
            assert reading.force[i] == pytest.approx(want[i], abs=3 / CPF)
        assert max(abs(v) for v in reading.torque) < 3 / CPF  # the rig models no moment
