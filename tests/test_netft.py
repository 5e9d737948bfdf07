"""The Net F/T RDT client against the emulated sensor in ANOTHER PROCESS on 127.0.0.1.

The server process (multiprocessing 'spawn') runs :class:`NetFtServer` on a rig stand-in whose
raw sensor wrench the test sets; it dies with the test process (it exits when its pipe closes).
Expected readings are computed by hand from the RDT record layout, the rotation and the
handle's weight.
"""

from __future__ import annotations

import math
import multiprocessing as mp
import socket
import time

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from cablehaptics.config import Table
from cablehaptics.drivers.netft import (
    CMD_SET_SOFTWARE_BIAS,
    CMD_START_STREAMING,
    GRAVITY,
    RECORD_SIZE,
    NetFtConfig,
    NetFtSensor,
    RdtPacketError,
    RdtRecord,
    decode_record,
    decode_request,
    encode_record,
    encode_request,
    measure_decode_cost,
    sequence_delta,
)
from cablehaptics.errors import (
    CableHapticsError,
    ConfigurationError,
    DriverInitializationError,
)

# ------------------------------------------------------------------------------------------
# the server process


class _Wrench:
    """Stands in for EmulatedRig.sensor_wrench(): the raw SENSOR-frame wrench the test sets."""

    def __init__(self) -> None:
        self.wrench = (0.0, 0.0, 0.0, 0.0, 0.0, 0.0)

    def sensor_wrench(self):
        return self.wrench


def _server_main(conn) -> None:
    from cablehaptics.emulator.netft_server import NetFtServer

    rig = _Wrench()
    server = None
    while True:
        try:
            cmd, args = conn.recv()
        except (EOFError, OSError):  # the test process is gone: die with it
            break
        if cmd == "start":
            if server is not None:
                server.stop()
            config_kwargs, server_kwargs = args
            rig.wrench = (0.0,) * 6
            server = NetFtServer(rig, "127.0.0.1", 0, NetFtConfig(**config_kwargs),
                                 **server_kwargs)
            server.start()
            conn.send(server.port)
            continue
        if cmd == "wrench":
            rig.wrench = tuple(args)
        elif cmd == "publish":
            for _ in range(args):
                server.publish()
                time.sleep(0.0002)  # a paced stream, as a 1-5 kHz sensor sends it
            conn.send(server.rdt_sequence)
            continue
        elif cmd == "idle":
            server.set_idle_after(args)
        elif cmd == "inject":
            server.inject(args[0], **args[1])
        elif cmd == "stats":
            conn.send(server.statistics())
            continue
        elif cmd == "quit":
            break
        conn.send("ok")
    if server is not None:
        server.stop()


class _Remote:
    def __init__(self) -> None:
        ctx = mp.get_context("spawn")
        self.conn, child = ctx.Pipe()
        self.proc = ctx.Process(target=_server_main, args=(child,), daemon=True)
        self.proc.start()
        child.close()

    def call(self, cmd, args=None):
        self.conn.send((cmd, args))
        if not self.conn.poll(20.0):
            raise RuntimeError(f"server process did not answer {cmd}")
        return self.conn.recv()

    def start(self, idle_after=1e9, idle_rate=1000.0, **config) -> int:
        return self.call("start", (config, {"idle_after": idle_after, "idle_rate": idle_rate}))


@pytest.fixture(scope="module")
def remote():
    r = _Remote()
    yield r
    try:
        r.conn.send(("quit", None))
    except OSError:
        pass
    r.proc.join(5)
    if r.proc.is_alive():
        r.proc.kill()


def _until(predicate, timeout=10.0):
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        if predicate():
            return True
        time.sleep(0.002)
    return predicate()


def _open(remote, *, idle_after=1e9, **config) -> NetFtSensor:
    """Start a fresh server (keep-alive stream off unless ``idle_after`` is small) and open a
    client on it; the server sends its first record as soon as the start request arrives."""
    server_keys = ("counts_per_force", "counts_per_torque", "force_limit")
    port = remote.start(idle_after=idle_after,
                        **{k: v for k, v in config.items() if k in server_keys})
    config.setdefault("stale_time", 30.0)
    config.setdefault("connect_timeout", 10.0)
    sensor = NetFtSensor(NetFtConfig(host="127.0.0.1", port=port, **config))
    sensor.open()
    return sensor


def _fresh(sensor, remote, n=1):
    """Publish ``n`` records (keep-alive off) and return the reading of the last one."""
    last = remote.call("publish", n)
    reading = sensor.wait_newer((last - 1) % 2**32, 10.0)
    assert reading.sequence == last
    return reading


def _tare(sensor, remote):
    """Tare on the keep-alive stream of the last published sample, then stop the stream."""
    remote.call("publish", 1)
    remote.call("idle", 0.0)
    try:
        sensor.bias()
    finally:
        remote.call("idle", 1e9)


# ------------------------------------------------------------------------------------------
# protocol units (no network)


def test_request_and_record_layout_match_the_rdt_spec():
    assert encode_request(CMD_START_STREAMING, 0) == bytes.fromhex("1234000200000000")
    assert encode_request(CMD_SET_SOFTWARE_BIAS, 0) == bytes.fromhex("1234004200000000")
    assert decode_request(bytes.fromhex("1234000200000005")) == (2, 5)
    rec = RdtRecord(1, 2, 0x80000000, -1, 2, -3, 4, -5, 6)
    data = encode_record(rec)
    assert len(data) == RECORD_SIZE == 36
    assert data[:12] == bytes.fromhex("00000001" "00000002" "80000000")
    assert data[12:16] == bytes.fromhex("ffffffff")  # Fx = -1, big-endian two's complement
    assert decode_record(data) == rec


def test_sequence_delta_wraps_at_32_bits():
    assert sequence_delta(0, 0xFFFFFFFF) == 1
    assert sequence_delta(5, 0xFFFFFFFE) == 7
    assert sequence_delta(0xFFFFFFFF, 0) == -1
    assert sequence_delta(10, 10) == 0


def test_ingest_counts_gaps_reorders_and_wrap_from_sequences():
    s = NetFtSensor(NetFtConfig())
    seqs = [0xFFFFFFFD, 0xFFFFFFFE, 0, 0xFFFFFFFF, 1, 4, 3, 3, 2, 5]
    # 0xFFFFFFFF late (fills a gap), 2 and 3 late (fill gaps), 3 duplicated
    taken = [s.ingest(encode_record((q, q, 0, 0, 0, 0, 0, 0, 0)), 0.0) for q in seqs]
    assert taken == [True, True, True, False, True, True, False, False, False, True]
    assert s.statistics() == {"received": 10, "lost": 0, "out_of_order": 4, "bad": 0,
                              "errors": 0}
    assert s._newest.record.rdt_sequence == 5
    s.ingest(encode_record((9, 9, 0, 0, 0, 0, 0, 0, 0)), 0.0)
    assert s.statistics()["lost"] == 3


def test_config_from_table_names_file_and_field():
    t = Table({"type": "netft", "counts_per_force": 1e6, "counts_per_torque": 2e5,
               "rotation": [[0, -1, 0], [1, 0, 0], [0, 0, 1]], "handle_mass": 0.05,
               "stale_time": 0.005, "force_limit": 100.0, "host": "127.0.0.1", "port": 49152},
              "hardware.sensor", "H.toml")
    cfg = NetFtConfig.from_table(t)
    assert cfg.counts_per_torque == 2e5 and cfg.rotation[0] == (0.0, -1.0, 0.0)
    with pytest.raises(ConfigurationError, match=r"H.toml: hardware.sensor.counts_per_force"):
        NetFtConfig.from_table(Table({"counts_per_force": 0}, "hardware.sensor", "H.toml"))
    with pytest.raises(ConfigurationError, match="orthonormal"):
        NetFtConfig.from_table(Table({"rotation": [[1, 0, 0], [0, 2, 0], [0, 0, 1]]},
                                     "hardware.sensor", "H.toml"))
    with pytest.raises(ConfigurationError, match="reflection"):
        NetFtConfig.from_table(Table({"rotation": [[1, 0, 0], [0, 1, 0], [0, 0, -1]]},
                                     "hardware.sensor", "H.toml"))
    with pytest.raises(ConfigurationError, match=r"hardware.sensor.counts_per_forse.*no such"):
        NetFtConfig.from_table(Table({"counts_per_forse": 1e6}, "hardware.sensor", "H.toml"))
    with pytest.raises(ConfigurationError, match=r"hardware\.sensor\.port"):
        NetFtConfig.from_table(Table({"port": 70000}, "hardware.sensor", "H.toml"))


# ------------------------------------------------------------------------------------------
# hypothesis: the parsers never raise a foreign error and never take a reading from a bad packet


@settings(max_examples=300, deadline=None)
@given(st.binary(min_size=0, max_size=100))
def test_fuzz_record_parser(data):
    s = NetFtSensor(NetFtConfig())
    before = s.read()
    try:
        rec = decode_record(data)
    except RdtPacketError:
        assert len(data) != RECORD_SIZE
        assert s.ingest(data, 0.0) is False
        assert s.statistics()["bad"] == 1 and s.statistics()["received"] == 0
        assert s.read() == before  # no reading from a bad packet
    else:
        assert len(data) == RECORD_SIZE
        assert encode_record(rec) == data  # a 36-byte record round-trips exactly
        assert s.ingest(data, 0.0) is True


@settings(max_examples=300, deadline=None)
@given(st.one_of(
    st.binary(min_size=0, max_size=40),
    st.tuples(st.integers(0, 0xFFFF), st.integers(0, 0xFFFF), st.integers(0, 2**32 - 1)).map(
        lambda t: bytes.fromhex(f"{t[0]:04x}{t[1]:04x}{t[2]:08x}")),
))
def test_fuzz_request_parser(data):
    try:
        command, count = decode_request(data)
    except RdtPacketError as exc:
        assert isinstance(exc, CableHapticsError)
        assert (len(data) != 8 or data[:2] != b"\x12\x34"
                or int.from_bytes(data[2:4], "big") not in (0, 2, 0x42))
    else:
        assert data[:2] == b"\x12\x34" and command in (0, 2, 0x42)
        assert encode_request(command, count) == data


@settings(max_examples=100, deadline=None)
@given(st.lists(st.one_of(
    st.binary(max_size=80).filter(lambda b: len(b) != RECORD_SIZE),
    st.integers(0, 2**32 - 1).map(lambda q: encode_record((q, q, 0, 1, 2, 3, 4, 5, 6))),
), max_size=30))
def test_fuzz_stream_only_good_records_become_readings(packets):
    s = NetFtSensor(NetFtConfig(stale_time=1e9))
    newest = None
    for p in packets:
        if s.ingest(p, 0.0):
            newest = p
    stats = s.statistics()
    assert stats["bad"] == sum(len(p) != RECORD_SIZE for p in packets)
    assert stats["received"] == sum(len(p) == RECORD_SIZE for p in packets)
    if newest is None:
        assert s.read().fault == "stale" and s.read().sequence == -1
    else:
        assert s.read().sequence == decode_record(newest).rdt_sequence


def test_decode_cost_helper_returns_positive_medians():
    cost = measure_decode_cost(200)
    assert set(cost) == {"ingest", "read", "total"}
    assert 0 < cost["ingest"] and 0 < cost["read"]
    assert math.isclose(cost["total"], cost["ingest"] + cost["read"])


# ------------------------------------------------------------------------------------------
# against the server process


def test_streaming_counts_and_rotation_with_weight_compensation(remote):
    # sensor x = base y, sensor y = base -x (90 degrees about z); 0.5 kg handle below the sensor
    rot = ((0.0, -1.0, 0.0), (1.0, 0.0, 0.0), (0.0, 0.0, 1.0))
    sensor = _open(remote, counts_per_force=123456.0, counts_per_torque=7890.0, rotation=rot,
                   handle_mass=0.5, handle_com=(0.0, 0.0, -0.1))
    try:
        assert sensor._sock.getsockname()[0] == "127.0.0.1"
        w = 0.5 * GRAVITY
        # user force (1, 2, 3) N in base; the sensor reads f_user + weight in its own frame:
        # R^T (1, 2, 3 - w) = (2, -1, 3 - w). Torque: user (0.1, 0.2, 0.3) N m plus the
        # weight's torque (R c) x w_vec = (0, 0, -0.1) x (0, 0, -w) = 0 -> R^T (0.1, 0.2, 0.3)
        remote.call("wrench", (2.0, -1.0, 3.0 - w, 0.2, -0.1, 0.3))
        reading = _fresh(sensor, remote, 3)
        assert reading.fault is None and reading.status == 0
        for got, want in zip(reading.force, (1.0, 2.0, 3.0), strict=True):
            assert abs(got - want) <= 1 / 123456.0
        for got, want in zip(reading.torque, (0.1, 0.2, 0.3), strict=True):
            assert abs(got - want) <= 1 / 7890.0
        assert sensor.statistics()["lost"] == 0 and sensor.statistics()["bad"] == 0
    finally:
        sensor.close()
        sensor.close()  # idempotent


def test_weight_torque_of_an_offset_handle(remote):
    # identity rotation, 1 kg at c = (0.1, 0, 0) m: its weight (0, 0, -g) gives a torque
    # c x w = (0, 0.1 g, 0) that the client removes; the raw torque is exactly that.
    sensor = _open(remote, handle_mass=1.0, handle_com=(0.1, 0.0, 0.0))
    try:
        remote.call("wrench", (0.0, 0.0, -GRAVITY, 0.0, 0.1 * GRAVITY, 0.0))
        r = _fresh(sensor, remote)
        assert max(abs(v) for v in r.force) < 2e-6
        assert max(abs(v) for v in r.torque) < 2e-6
    finally:
        sensor.close()


def test_client_tare_removes_offset_but_not_twice_the_weight(remote):
    rot = ((0.0, 0.0, 1.0), (0.0, 1.0, 0.0), (-1.0, 0.0, 0.0))  # 90 degrees about y
    sensor = _open(remote, rotation=rot, handle_mass=0.2, bias_samples=20)
    try:
        w = 0.2 * GRAVITY
        offset = (0.7, -0.3, 0.25)
        # at rest the sensor reads offset + R^T (0, 0, -w) = offset + (w, 0, 0)
        rest = (offset[0] + w, offset[1], offset[2], 0.01, 0.02, 0.03)
        remote.call("wrench", rest)
        assert _fresh(sensor, remote).force[2] != 0.0  # untared: the offset shows
        _tare(sensor, remote)
        assert sensor.biased
        # the user pushes (0, 0, 5) N in base: R^T (0, 0, 5) = (-5, 0, 0) added to the rest
        remote.call("wrench", (rest[0] - 5.0, rest[1], rest[2], 0.01, 0.02, 0.03))
        r = _fresh(sensor, remote)
        assert r.fault is None
        for got, want in zip(r.force, (0.0, 0.0, 5.0), strict=True):
            assert abs(got - want) < 1e-5
        assert max(abs(v) for v in r.torque) < 1e-5
    finally:
        sensor.close()


def test_sensor_side_bias_command(remote):
    sensor = _open(remote, handle_mass=0.1, bias_mode="sensor", bias_samples=3)
    try:
        w = 0.1 * GRAVITY
        rest = (0.4, 0.5, 0.6 - w, 0.0, 0.0, 0.0)
        remote.call("wrench", rest)
        _tare(sensor, remote)  # sends 0x42: the server zeroes its output at the current load
        remote.call("wrench", (rest[0] + 1.0, rest[1], rest[2], 0.0, 0.0, 0.0))
        r = _fresh(sensor, remote)
        for got, want in zip(r.force, (1.0, 0.0, 0.0), strict=True):
            assert abs(got - want) < 1e-5
    finally:
        sensor.close()


def test_loss_and_reorder_counts_equal_what_was_injected(remote):
    sensor = _open(remote)
    try:
        remote.call("publish", 10)
        remote.call("inject", ("loss", {"n": 7}))
        remote.call("publish", 20)  # 7 of these are dropped
        remote.call("inject", ("reorder", {"n": 4}))
        remote.call("publish", 20)  # 4 pairs swapped
        remote.call("inject", ("loss", {"n": 2}))
        last = remote.call("publish", 5)
        assert remote.call("stats")["dropped"] == 9
        total = 1 + 10 + 20 + 20 + 5  # with the first record, sent on the start request
        assert last == total
        assert _until(lambda: sensor.statistics()["received"] >= total - 9)
        s = sensor.statistics()
        assert s == {"received": total - 9, "lost": 9, "out_of_order": 4, "bad": 0,
                     "errors": 0}
        assert sensor.read().sequence == total  # the newest is the last one sent
    finally:
        sensor.close()


def test_stale_when_the_sensor_stops_sending(remote):
    sensor = _open(remote, idle_after=0.0, stale_time=0.2)
    try:
        assert _until(lambda: sensor.read().fault is None)  # the stream is live
        remote.call("inject", ("silence", {"on": True}))
        assert _until(lambda: sensor.read().fault == "stale")
        remote.call("inject", ("clear", {}))
        assert _until(lambda: sensor.read().fault is None)
    finally:
        sensor.close()


def test_frozen_sensor_goes_stale_although_records_arrive(remote):
    sensor = _open(remote, idle_after=0.0, stale_time=0.2)
    try:
        assert _until(lambda: sensor.read().fault is None)
        remote.call("inject", ("freeze", {"on": True}))
        n0 = sensor.statistics()["received"]
        assert _until(lambda: sensor.read().fault == "stale")
        assert sensor.statistics()["received"] > n0  # records kept coming
    finally:
        sensor.close()


def test_saturation_and_status_faults(remote):
    sensor = _open(remote, force_limit=50.0)
    try:
        remote.call("wrench", (0.0, 0.0, 80.0, 0.0, 0.0, 0.0))  # beyond the gauge: clipped
        r = _fresh(sensor, remote)
        assert r.fault == "saturated" and abs(r.force[2] - 50.0) < 1e-5
        remote.call("wrench", (1.0, 0.0, 0.0, 0.0, 0.0, 0.0))
        assert _fresh(sensor, remote).fault is None
        remote.call("inject", ("saturate", {"on": True}))
        r = _fresh(sensor, remote)
        assert r.fault == "saturated" and abs(r.force[0] - 50.0) < 1e-5
        remote.call("inject", ("clear", {}))
        remote.call("inject", ("status", {"word": 0x40000001}))
        r = _fresh(sensor, remote)
        assert r.fault == "status" and r.status == 0x40000001
        assert abs(r.force[0] - 1.0) < 1e-5
        remote.call("inject", ("clear", {}))
        assert _fresh(sensor, remote).fault is None
    finally:
        sensor.close()


def test_server_ignores_bad_requests_and_counts_them(remote):
    sensor = _open(remote)
    try:
        port = sensor.config.port
        with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
            for junk in (b"", b"\x12\x34\x00", bytes.fromhex("4321000200000000"),
                         bytes.fromhex("1234007700000000"), b"\x12\x34\x00\x02" + b"\0" * 20):
                s.sendto(junk, ("127.0.0.1", port))
        assert _until(lambda: remote.call("stats")["bad_requests"] == 5)
        assert _fresh(sensor, remote).fault is None  # still streaming to the client
    finally:
        sensor.close()


def test_open_without_a_sensor_fails_with_the_initialisation_error():
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        s.bind(("127.0.0.1", 0))
        port = s.getsockname()[1]  # a port where nobody answers RDT
        sensor = NetFtSensor(NetFtConfig(port=port, connect_timeout=0.3))
        with pytest.raises(DriverInitializationError, match=r"netft at 127.0.0.1:\d+"):
            sensor.open()
    sensor.close()


def test_random_loss_is_counted_exactly(remote):
    sensor = _open(remote)
    try:
        remote.call("inject", ("loss", {"probability": 0.3, "seed": 7}))
        remote.call("publish", 150)
        remote.call("inject", ("clear", {}))
        last = remote.call("publish", 1)  # a last record closes any trailing gap
        dropped = remote.call("stats")["dropped"]
        assert 20 < dropped < 80
        assert _until(lambda: sensor.read().sequence == last)
        assert sensor.statistics()["lost"] == dropped
        assert sensor.statistics()["received"] == last - dropped
    finally:
        sensor.close()


def test_delayed_stream_goes_stale_then_recovers(remote):
    sensor = _open(remote, idle_after=0.0, stale_time=0.2)
    try:
        assert _until(lambda: sensor.read().fault is None)
        remote.call("inject", ("delay", {"seconds": 1.0}))
        assert _until(lambda: sensor.read().fault == "stale")
        n = sensor.statistics()["received"]
        assert _until(lambda: sensor.statistics()["received"] > n)  # late records arrive
        remote.call("inject", ("delay", {"seconds": 0.0}))
        assert _until(lambda: sensor.read().fault is None)
        # the records still in the delay line now arrive after newer ones: counted, ignored
        newest = sensor.read().sequence
        assert _until(lambda: sensor.read().sequence > newest)
    finally:
        sensor.close()


def test_a_request_for_n_samples_gets_exactly_n(remote):
    port = remote.start()
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        s.connect(("127.0.0.1", port))
        s.settimeout(10.0)
        s.send(encode_request(CMD_START_STREAMING, 4))
        first = decode_record(s.recv(64))  # sent at once on the request
        remote.call("publish", 10)
        got = [first] + [decode_record(s.recv(64)) for _ in range(3)]
        assert [r.rdt_sequence for r in got] == [1, 2, 3, 4]
        s.settimeout(0.3)
        with pytest.raises(TimeoutError):
            s.recv(64)  # the stream ended after 4
    assert remote.call("stats")["sent"] == 4


def test_tare_refuses_a_faulted_sensor_and_times_out_without_records(remote):
    from cablehaptics.errors import DriverIOError, DriverTimeoutError

    sensor = _open(remote, bias_samples=5)
    try:
        with pytest.raises(DriverTimeoutError, match=r"0 of 5 records"):
            sensor.bias(timeout=0.3)  # keep-alive off and nothing published: no record comes
        remote.call("inject", ("status", {"word": 0x80000000}))
        remote.call("publish", 1)
        with pytest.raises(DriverIOError, match="status word set during the tare"):
            _tare(sensor, remote)
        assert not sensor.biased
    finally:
        sensor.close()
    with pytest.raises(DriverIOError, match="not open"):
        sensor.bias()


@pytest.mark.parametrize("size", [0, 12, 35, 37, 72, 500])
def test_truncated_and_oversized_datagrams_on_the_wire_never_become_readings(remote, size):
    sensor = _open(remote)
    try:
        r0 = _fresh(sensor, remote)
        remote.call("wrench", (9.0, 9.0, 9.0, 0.0, 0.0, 0.0))
        remote.call("inject", ("corrupt", {"n": 3, "size": size}))
        remote.call("publish", 3)
        assert _until(lambda: sensor.statistics()["bad"] == 3)
        r1 = sensor.read()
        assert r1.sequence == r0.sequence and r1.force == r0.force  # nothing taken from them
        r = _fresh(sensor, remote)  # the next good record: 3 sequence numbers skipped
        assert r.sequence == r0.sequence + 4 and abs(r.force[0] - 9.0) < 1e-5
        assert sensor.statistics()["lost"] == 3 and sensor.statistics()["bad"] == 3
    finally:
        sensor.close()
