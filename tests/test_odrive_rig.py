"""The ODrive driver against emulated ODrive nodes on the real emulated rig, in another process.

The child process runs a socketcand hub, the :class:`~cablehaptics.emulator.rig.EmulatedRig`
(stepped on each SYNC, reset on each NMT reset) and one node per cable built from the same
``[hardware.drives]`` configuration as the driver. The driver's payouts must be the rig's true
payouts within the encoder quantum, period by period.
"""

from __future__ import annotations

import math
import multiprocessing as mp

import pytest

from cablehaptics.drivers.odrive import OdriveConfig, OdriveDrives

pytest.importorskip("can")

CPT = 8192


def _config(port: int, m: int) -> OdriveConfig:
    return OdriveConfig(interface="socketcand", host="127.0.0.1", port=port,
                        node_ids=tuple(range(1, m + 1)), direction=tuple((1, -1)[i % 2]
                                                                         for i in range(m)),
                        sync_timeout=5.0, heartbeat_ms=20.0, heartbeat_timeout=5.0,
                        enable_timeout=10.0, rate=500.0)


def _rig_main(conn) -> None:
    from cablehaptics.emulator.odrive_node import attach_odrive_nodes
    from cablehaptics.emulator.rig import EmulatedRig
    from cablehaptics.emulator.socketcand import SocketcandHub

    rig = EmulatedRig(hand="explore")
    payouts: list[list[float]] = []

    def on_sync() -> None:
        rig.step()
        payouts.append([rig.payout(i) for i in range(rig.n_cables)])

    hub = SocketcandHub(on_sync=on_sync,
                        on_nmt=lambda cs, nid: (rig.reset(), payouts.clear()) if cs == 0x81
                        else None)
    hub.start()
    cfg = _config(hub.port, rig.n_cables)
    attach_odrive_nodes(hub, rig, cfg, float(rig.spec.reel.radius), counts_per_turn=CPT,
                        watchdog_ms=5000.0)  # a stalled controller is not a dead one
    conn.send((hub.port, rig.n_cables, float(rig.spec.reel.radius)))
    while True:
        try:
            cmd = conn.recv()
        except (EOFError, OSError):
            break
        if cmd == "quit":
            break
        with hub.lock:
            conn.send((list(payouts), rig.resets))
    hub.stop()


@pytest.fixture(scope="module")
def rig_hub():
    ctx = mp.get_context("spawn")
    conn, child = ctx.Pipe()
    proc = ctx.Process(target=_rig_main, args=(child,), daemon=True)
    proc.start()
    child.close()
    if not conn.poll(120.0):
        proc.kill()
        pytest.fail("the rig process did not start")
    port, m, radius = conn.recv()
    yield conn, port, m, radius
    conn.send("quit")
    proc.join(10)
    if proc.is_alive():
        proc.kill()


def test_payouts_follow_the_rig_period_by_period(rig_hub):
    conn, port, m, radius = rig_hub
    quantum = 2 * math.pi * radius / CPT
    drives = OdriveDrives(_config(port, m), reel_radius=radius)
    with drives:
        drives.enable()
        feedback = [drives.cycle([0.05] * m) for _ in range(40)]
        conn.send("payouts")
        truth, resets = conn.recv()
    assert resets == 1  # the driver's NMT reset restarted the plant for this session
    assert len(truth) == 40  # one physics step per period
    moved = max(abs(truth[-1][i] - truth[0][i]) for i in range(m))
    assert moved > 10 * quantum  # the hand script and the torques moved the reels
    for fb, true in zip(feedback, truth, strict=True):
        assert fb.fault is None
        for i in range(m):
            assert abs(fb.payout[i] - true[i]) <= quantum / 2 + 1e-7
