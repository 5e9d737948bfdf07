"""The socketcand CAN hub: python-can clients here, the hub in ANOTHER process on 127.0.0.1.

Truth: python-can's own socketcand client (it must connect, send and receive), the protocol
text as python-can writes and parses it (round trips in both directions), and the bus rules
(every other client gets a frame, the sender does not, dropped frames reach nobody).
"""

from __future__ import annotations

import re
import socket
import time

import can
import pytest
from can.interfaces.socketcand import socketcand as pc
from hypothesis import given, settings
from hypothesis import strategies as st

from _can_emulator import CanEmulator
from cablehaptics.emulator.socketcand import CanFrame, SocketcandHub, _format_frame, _parse_send


@pytest.fixture(scope="module")
def emulator():
    emu = CanEmulator("--nodes", "1,2")
    yield emu
    emu.close()


def _bus(port: int) -> can.BusABC:
    bus = can.Bus(interface="socketcand", host="127.0.0.1", port=port, channel="can0",
                  tcp_tune=True)
    bus.send(can.Message(arbitration_id=0x7E0, data=b"", is_extended_id=False))  # go live
    return bus


def _drain(bus: can.BusABC, wait: float = 0.2) -> list[can.Message]:
    out = []
    while (msg := bus.recv(wait)) is not None:
        out.append(msg)
    return out


def test_every_other_client_gets_a_frame_and_the_sender_does_not(emulator):
    a, b, c = (_bus(emulator.port) for _ in range(3))
    try:
        _drain(a), _drain(b), _drain(c)
        a.send(can.Message(arbitration_id=0x123, data=b"\x01\x02\xff", is_extended_id=False))
        for other in (b, c):
            msg = other.recv(5.0)
            assert msg is not None and msg.arbitration_id == 0x123
            assert bytes(msg.data) == b"\x01\x02\xff" and not msg.is_extended_id
        assert _drain(a) == []
        b.send(can.Message(arbitration_id=0x1ABCDE, data=b"\x07", is_extended_id=True))
        msg = a.recv(5.0)
        assert msg.arbitration_id == 0x1ABCDE and msg.is_extended_id
    finally:
        for bus in (a, b, c):
            bus.shutdown()


def test_sync_steps_the_rig_and_dropped_frames_reach_nobody(emulator):
    a, b = _bus(emulator.port), _bus(emulator.port)
    try:
        before = int(emulator.cmd("rig").split()[0].split("=")[1])
        for _ in range(3):
            a.send(can.Message(arbitration_id=0x080, data=b"", is_extended_id=False))
            assert b.recv(5.0).arbitration_id == 0x080
        after = int(emulator.cmd("rig").split()[0].split("=")[1])
        assert after - before == 3
        emulator.cmd("drop 0x321 2")
        for k in range(3):
            a.send(can.Message(arbitration_id=0x321, data=bytes([k]), is_extended_id=False))
        msgs = [m for m in _drain(b, 0.5) if m.arbitration_id == 0x321]
        assert [bytes(m.data) for m in msgs] == [b"\x02"]
        emulator.cmd("drop 0x080 1")  # a lost SYNC does not step the rig either
        a.send(can.Message(arbitration_id=0x080, data=b"", is_extended_id=False))
        time.sleep(0.2)
        assert int(emulator.cmd("rig").split()[0].split("=")[1]) == after
    finally:
        a.shutdown()
        b.shutdown()


def test_nodes_answer_through_the_hub(emulator):
    a = _bus(emulator.port)
    try:
        _drain(a)
        # SDO upload of 0x1000 from node 2, bytes by hand
        a.send(can.Message(arbitration_id=0x602, data=b"\x40\x00\x10\x00\0\0\0\0",
                           is_extended_id=False))
        msg = a.recv(5.0)
        assert msg.arbitration_id == 0x582
        assert bytes(msg.data) == b"\x43\x00\x10\x00\x92\x01\x02\x00"  # 0x00020192
    finally:
        a.shutdown()


def _raw(port: int) -> socket.socket:
    s = socket.create_connection(("127.0.0.1", port), timeout=5.0)
    assert s.recv(64) == b"< hi >"
    return s


def test_protocol_errors_do_not_break_the_hub(emulator):
    s = _raw(emulator.port)
    s.sendall(b"< open vcan9 >")
    assert s.recv(64).startswith(b"< error")
    s.sendall(b"< open can0 >")
    assert s.recv(64) == b"< ok >"
    s.sendall(b"< send 123 1 01 >")  # not in raw mode yet
    assert s.recv(64).startswith(b"< error")
    s.sendall(b"< rawmode >")
    assert s.recv(64) == b"< ok >"
    for bad in (b"< send 123 3 01 02 >", b"< send 12345678901 0 >", b"< send 7FF 9 " +
                b"00 " * 9 + b">", b"< send xyz 1 01 >", b"< bogus >", b"<>"):
        s.sendall(bad)
        assert s.recv(64).startswith(b"< error"), bad
    s.sendall(b"< send 7ff 2 a b >")  # python-can writes bytes unpadded, lower case
    peer = _bus(emulator.port)
    try:
        s.sendall(b"garbage without brackets < send 456 2 0a 0b >")
        msg = peer.recv(5.0)
        assert msg.arbitration_id == 0x456 and bytes(msg.data) == b"\x0a\x0b"
        peer.send(can.Message(arbitration_id=0x12, data=b"\xab\xcd", is_extended_id=False))
        text = b""
        while b"< frame 012" not in text:
            text += s.recv(4096)
        assert re.search(rb"< frame 012 \d+\.\d{6} ABCD >", text)
    finally:
        peer.shutdown()
        s.close()


def test_the_hub_binds_loopback_by_default_and_picks_a_free_port():
    hub = SocketcandHub().start()
    try:
        assert hub.host == "127.0.0.1" and hub.port > 0
        assert hub._listener.getsockname()[0] == "127.0.0.1"
        bus = _bus(hub.port)
        bus.shutdown()
    finally:
        hub.stop()
    hub.stop()  # idempotent


_ids = st.one_of(st.tuples(st.integers(0, 0x7FF), st.just(False)),
                 st.tuples(st.integers(0, 0x1FFFFFFF), st.just(True)))


@settings(max_examples=200, deadline=None)
@given(_ids, st.binary(max_size=8))
def test_protocol_text_round_trips_with_python_can(ident, data):
    cob, ext = ident
    msg = can.Message(arbitration_id=cob, data=data, is_extended_id=ext)
    text = pc.convert_can_message_to_ascii_message(msg)  # what python-can sends
    tokens = text.encode()[1:-1].split()
    assert _parse_send(tokens) == CanFrame(cob, data, ext)
    back = pc.convert_ascii_message_to_can_message(  # what python-can receives
        _format_frame(CanFrame(cob, data, ext), 12, 345678).decode())
    assert back.arbitration_id == cob and bytes(back.data) == data
    assert back.is_extended_id == ext and back.timestamp == pytest.approx(12.345678)


@settings(max_examples=300, deadline=None)
@given(st.lists(st.binary(max_size=12), max_size=12))
def test_fuzzed_send_commands_parse_or_are_refused(tokens):
    frame = _parse_send([b"send", *tokens])
    if frame is not None:
        assert len(frame.data) <= 8 and 0 <= frame.cob_id <= 0x1FFFFFFF


def test_a_failing_rig_takes_the_bus_down_loudly():
    def broken_step():
        raise RuntimeError("the plant diverged")

    hub = SocketcandHub(on_sync=broken_step).start()
    try:
        bus = _bus(hub.port)
        bus.send(can.Message(arbitration_id=0x080, data=b"", is_extended_id=False))
        with pytest.raises(OSError):  # the connection drops: python-can's send says so
            deadline = time.monotonic() + 10.0
            while time.monotonic() < deadline:
                bus.recv(0.1)
                bus.send(can.Message(arbitration_id=0x080, data=b"", is_extended_id=False))
        assert isinstance(hub.error, RuntimeError)
        bus.shutdown()
    finally:
        hub.stop()
