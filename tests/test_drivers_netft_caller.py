"""The Net F/T driver receiving in the caller's thread (``receive_in_caller``, what the hardware
device does in lock-step with the emulator), against the RDT server in ANOTHER PROCESS on
127.0.0.1 (the server and helpers of ``tests/test_netft.py``).

Truth: the faults the server injects (lost and reordered datagrams, counted exactly), the
counts it sends (converted and rotated), its silence (stale), and the same checks on the
receiver thread."""

from __future__ import annotations

import pytest

from cablehaptics.drivers.netft import GRAVITY, NetFtConfig, NetFtSensor
from cablehaptics.errors import DriverIOError, DriverTimeoutError
from test_netft import _fresh, _until, remote  # noqa: F401  (remote is a fixture)


def _open_caller(remote, *, idle_after=1e9, **config) -> NetFtSensor:  # noqa: F811
    server_keys = ("counts_per_force", "counts_per_torque", "force_limit")
    port = remote.start(idle_after=idle_after,
                        **{k: v for k, v in config.items() if k in server_keys})
    config.setdefault("stale_time", 30.0)
    config.setdefault("connect_timeout", 10.0)
    sensor = NetFtSensor(NetFtConfig(host="127.0.0.1", port=port, **config))
    sensor.receive_in_caller()
    sensor.open()
    return sensor


def test_no_thread_and_the_conversion_is_the_threads(remote):  # noqa: F811
    rot = ((0.0, -1.0, 0.0), (1.0, 0.0, 0.0), (0.0, 0.0, 1.0))
    sensor = _open_caller(remote, counts_per_force=123456.0, counts_per_torque=7890.0,
                          rotation=rot, handle_mass=0.5, handle_com=(0.0, 0.0, -0.1))
    try:
        assert sensor._thread is None and not sensor.receiver_thread
        w = 0.5 * GRAVITY
        remote.call("wrench", (2.0, -1.0, 3.0 - w, 0.2, -0.1, 0.3))
        reading = _fresh(sensor, remote, 3)  # wait_newer receives in this thread
        assert reading.fault is None
        for got, want in zip(reading.force, (1.0, 2.0, 3.0), strict=True):
            assert abs(got - want) <= 1 / 123456.0
        for got, want in zip(reading.torque, (0.1, 0.2, 0.3), strict=True):
            assert abs(got - want) <= 1 / 7890.0
        with pytest.raises(DriverIOError, match="before open"):
            sensor.receive_in_caller()
    finally:
        sensor.close()
        sensor.close()


def test_loss_and_reorder_counted_exactly_without_a_thread(remote):  # noqa: F811
    sensor = _open_caller(remote)
    try:
        remote.call("publish", 10)
        remote.call("inject", ("loss", {"n": 7}))
        remote.call("publish", 20)
        remote.call("inject", ("reorder", {"n": 4}))
        remote.call("publish", 20)
        remote.call("inject", ("loss", {"n": 2}))
        last = remote.call("publish", 5)
        total = 1 + 10 + 20 + 20 + 5
        assert last == total
        # nothing is taken until the caller reads: every datagram waits in the socket
        assert _until(lambda: sensor.read() is not None and
                      sensor.statistics()["received"] >= total - 9)
        assert sensor.statistics() == {"received": total - 9, "lost": 9, "out_of_order": 4,
                                       "bad": 0, "errors": 0}
        assert sensor.read().sequence == total
    finally:
        sensor.close()


def test_stale_and_the_wait_times_out_without_records(remote):  # noqa: F811
    sensor = _open_caller(remote, idle_after=0.0, stale_time=0.2)
    try:
        assert _until(lambda: sensor.read().fault is None)
        remote.call("inject", ("silence", {"on": True}))
        assert _until(lambda: sensor.read().fault == "stale")
        seq = sensor.read().sequence
        with pytest.raises(DriverTimeoutError, match=f"no record after sequence {seq}"):
            sensor.wait_newer(seq, 0.05)
        remote.call("inject", ("clear", {}))
        assert sensor.wait_newer(seq, 10.0).sequence != seq
        assert _until(lambda: sensor.read().fault is None)
    finally:
        sensor.close()


def test_client_tare_in_the_caller(remote):  # noqa: F811
    sensor = _open_caller(remote, handle_mass=0.2, bias_samples=20)
    try:
        remote.call("wrench", (0.3, -0.2, 0.1 - 0.2 * GRAVITY, 0.0, 0.0, 0.0))
        remote.call("publish", 1)
        remote.call("idle", 0.0)
        try:
            sensor.bias()
        finally:
            remote.call("idle", 1e9)
        assert sensor.biased
        reading = _fresh(sensor, remote, 1)
        # the tare removes the offset but leaves the weight compensated once
        assert all(abs(v) < 1e-5 for v in reading.force), reading.force
    finally:
        sensor.close()
