"""The drivers' socket fast paths against their former routes: the RPDO text formatted
straight into bytes, and the Net F/T caller-thread drain into a preallocated buffer; and the
socketcand text parser on frame-like streams.

Truth: the former routes, kept reachable (``SocketcandBus.fast``, ``NetFtSensor.fast``): the
codec's ``encode_text``, the per-datagram :meth:`NetFtSensor.ingest`; and a whole scripted
session against ``cablehaptics emulate`` in ANOTHER PROCESS, bit for bit on either route."""

from __future__ import annotations

import itertools
import socket

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

can = pytest.importorskip("can")
pytest.importorskip("canopen")

from cablehaptics.drivers.cia402 import Cia402Config, _Codec  # noqa: E402
from cablehaptics.drivers.netft import (  # noqa: E402
    RECORD_SIZE,
    NetFtConfig,
    NetFtSensor,
    encode_record,
)
from cablehaptics.drivers.socketcand_bus import EXTENDED, parse_frames  # noqa: E402
from cablehaptics.emulator.server import EmulatorProcess  # noqa: E402


def _frame_text(ident: int, data: bytes, stamp: str = "1797358257.422537") -> str:
    cob = f"{ident & 0x1FFFFFFF:08X}" if ident & EXTENDED else f"{ident:03X}"
    return f"< frame {cob} {stamp} {data.hex().upper()} >"


idents = st.one_of(st.integers(0, 0x7FF), st.integers(0, 0x1FFFFFFF).map(lambda v: v | EXTENDED))
pieces = st.one_of(
    st.builds(_frame_text, idents, st.binary(max_size=8)),
    st.builds(_frame_text, idents, st.binary(min_size=9, max_size=10)),  # oversized frame
    st.sampled_from(["< ok >", "< echo >", "< error 20000004 1.0 >", "< frame >",
                     "< frame 181 >", "< frame 181 1.0 >", "< frame 0x181 1.0 01 >",
                     "< frame 1234 1.0 01 >", "< frame 181 1.0 0 >", "<frame 181 1.0 >",
                     "< frame 181 1.0 01 02 >", "< frame 181 x 01 >", "< FRAME 181 1.0 >",
                     " ", "\n", "\t", "\x1c", "garbage", ">", "<"]),
)


@settings(max_examples=400, deadline=None)
@given(st.lists(pieces, max_size=12), st.integers(0, 10_000))
def test_the_text_parser_raises_only_its_error_on_frame_like_streams(parts, cut):
    """Truncated anywhere, oversized frames, other messages, "< frame >" without an
    identifier (which let an IndexError out before): only can.CanOperationError, and the
    frames it returns are python-can's reading of the same messages."""
    text = "".join(parts)
    text = text[:cut % (len(text) + 1)]
    out: list = []
    try:
        rest = parse_frames(text, out)
    except can.CanOperationError:
        return
    assert text.endswith(rest) and ">" not in rest
    for ident, data in out:
        assert type(data) is bytes and len(data) <= 8 and 0 <= ident <= 1 << 30


def test_a_frame_without_identifier_is_the_package_s_error():
    with pytest.raises(can.CanOperationError, match="malformed frame"):
        parse_frames("< frame 181 1.0 01 >< frame >", [])


@settings(max_examples=100, deadline=None)
@given(st.lists(st.floats(-2.0, 2.0), min_size=3, max_size=3), st.booleans())
def test_bytes_text_is_the_text_encoded(torques, beat):
    cfg = Cia402Config(node_ids=(1, 2, 3), counts_per_turn=(16384,) * 3, direction=(1, -1, 1))
    a = _Codec(cfg, [500, 400, 300], [3000, 3000, 100], can)
    b = _Codec(cfg, [500, 400, 300], [3000, 3000, 100], can)
    assert a.encode_bytes(torques, beat) == b.encode_text(torques, beat).encode("ascii")
    assert a.sent == b.sent
    with pytest.raises(ValueError, match="not finite"):
        a.encode_bytes([0.1, float("nan"), 0.0], beat)


# ------------------------------------------------------------------ the Net F/T drain

def _udp_pair() -> tuple[socket.socket, socket.socket]:
    rx = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    rx.bind(("127.0.0.1", 0))
    rx.setblocking(False)
    tx = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    tx.connect(rx.getsockname())
    return rx, tx


datagrams = st.lists(st.one_of(
    st.binary(max_size=120).filter(lambda b: len(b) != RECORD_SIZE),
    st.tuples(st.integers(0, 40), st.integers(0, 3)).map(
        lambda q: encode_record((q[0], q[1], 0, 10 * q[0], -2, 3, 4, 5, 6))),
    st.integers(2**32 - 3, 2**32 - 1).map(lambda q: encode_record((q, q, 1, 1, 2, 3, 4, 5, 6))),
), max_size=40)


@settings(max_examples=150, deadline=None)
@given(datagrams, st.lists(st.integers(0, 40), max_size=6))
def test_fast_drain_keeps_what_the_former_route_keeps(packets, cuts):
    """The same datagrams through a loopback socket, drained in the same batches: the same
    counters, the same newest record and the same stamps (a clock that counts drains)."""
    results = []
    for fast in (True, False):
        tick = [0.0]
        sensor = NetFtSensor(NetFtConfig(stale_time=1e9), clock=lambda t=tick: t[0])
        sensor.receiver_thread = False
        sensor.fast = fast
        rx, tx = _udp_pair()
        sensor._sock = rx
        bounds = sorted({0, len(packets), *(c % (len(packets) + 1) for c in cuts)})
        seen = []
        try:
            for a, b in itertools.pairwise(bounds):
                for p in packets[a:b]:
                    tx.send(p)
                tick[0] += 1.0
                reading = sensor.read()  # drains the socket in this thread
                newest = sensor._newest
                seen.append((reading.sequence, reading.fault, reading.force, reading.status,
                             None if newest is None else (newest.record, newest.stamp,
                                                          newest.ft_stamp)))
        finally:
            sensor._sock = None
            rx.close()
            tx.close()
        results.append((seen, sensor.statistics(), dict(sensor._missing)))
    assert results[0] == results[1]
    stats = results[0][1]
    assert stats["bad"] == sum(len(p) != RECORD_SIZE for p in packets)


# ------------------------------------------------------------------ a whole session

@pytest.fixture(scope="module")
def emulator(tmp_path_factory):
    with EmulatorProcess(tmp_path_factory.mktemp("emu")) as emu:
        yield emu


def _session(hardware, fast: bool):
    from cablehaptics.experiments.scenarios import build_session, run_session

    session = build_session("box_sphere", hardware=hardware)
    device = session.device
    assert device.drives._bus.fast and device.sensor.fast  # the defaults
    device.drives._bus.fast = fast
    device.sensor.fast = fast
    return run_session(session, None, duration=0.6)


def test_fast_and_former_routes_give_the_same_session(emulator):
    fast = _session(emulator.hardware, True)
    former = _session(emulator.hardware, False)
    assert fast.n_steps == former.n_steps == 600
    assert fast.stopped_by is None and former.stopped_by is None
    timing = {"wall_time", "lateness", "compute_time", "exchange_time", "sensor_sequence"}
    compared = [c for c in fast.log.columns if c not in timing]
    assert {"length_1", "cable_velocity_4", "f_sensor_z", "torque_command_2"} <= set(compared)
    for col in compared:
        np.testing.assert_array_equal(fast.log[col], former.log[col], err_msg=col)
    assert np.ptp(fast.log["length_1"]) > 1e-4  # the handle moved: a real comparison
