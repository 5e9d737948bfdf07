"""The emulated CiA 402 drive node, frame by frame, on a simulated clock (deterministic).

Truth: the CiA 402 state machine table (transitions 2-16 with their controlwords and the
statusword of each state, written out here independently of the node), the CiA 301 SDO and PDO
rules (byte layouts built by hand), and hand computations of counts from the reel's payout.
"""

from __future__ import annotations

import math
import struct

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from cablehaptics.emulator.cia402_node import Cia402Node, Cia402NodeConfig, ReelRig
from cablehaptics.emulator.socketcand import CanFrame

NID = 3

# CiA 402 statusword (mask, value) per state, from the profile's table
SW = {
    "NOT READY TO SWITCH ON": (0x4F, 0x00),
    "SWITCH ON DISABLED": (0x4F, 0x40),
    "READY TO SWITCH ON": (0x6F, 0x21),
    "SWITCHED ON": (0x6F, 0x23),
    "OPERATION ENABLED": (0x6F, 0x27),
    "QUICK STOP ACTIVE": (0x6F, 0x07),
    "FAULT REACTION ACTIVE": (0x4F, 0x0F),
    "FAULT": (0x4F, 0x08),
}
SHUTDOWN, SWITCH_ON, ENABLE, DISABLE_VOLTAGE, QUICK_STOP, FAULT_RESET = 6, 7, 15, 0, 2, 0x80

# (from, controlword, to): CiA 402 transitions 2-12 and 16
TABLE = [
    ("SWITCH ON DISABLED", SHUTDOWN, "READY TO SWITCH ON"),  # 2
    ("READY TO SWITCH ON", SWITCH_ON, "SWITCHED ON"),  # 3
    ("READY TO SWITCH ON", ENABLE, "OPERATION ENABLED"),  # 3 + 4
    ("SWITCHED ON", ENABLE, "OPERATION ENABLED"),  # 4
    ("OPERATION ENABLED", SWITCH_ON, "SWITCHED ON"),  # 5
    ("SWITCHED ON", SHUTDOWN, "READY TO SWITCH ON"),  # 6
    ("READY TO SWITCH ON", DISABLE_VOLTAGE, "SWITCH ON DISABLED"),  # 7
    ("READY TO SWITCH ON", QUICK_STOP, "SWITCH ON DISABLED"),  # 7
    ("OPERATION ENABLED", SHUTDOWN, "READY TO SWITCH ON"),  # 8
    ("OPERATION ENABLED", DISABLE_VOLTAGE, "SWITCH ON DISABLED"),  # 9
    ("SWITCHED ON", DISABLE_VOLTAGE, "SWITCH ON DISABLED"),  # 10
    ("SWITCHED ON", QUICK_STOP, "SWITCH ON DISABLED"),  # 10
    ("OPERATION ENABLED", QUICK_STOP, "QUICK STOP ACTIVE"),  # 11
    ("QUICK STOP ACTIVE", DISABLE_VOLTAGE, "SWITCH ON DISABLED"),  # 12
    ("QUICK STOP ACTIVE", ENABLE, "OPERATION ENABLED"),  # 16 (quick stop option 6)
    # commands without a transition from that state
    ("SWITCH ON DISABLED", SWITCH_ON, "SWITCH ON DISABLED"),
    ("SWITCH ON DISABLED", ENABLE, "SWITCH ON DISABLED"),
    ("READY TO SWITCH ON", SHUTDOWN, "READY TO SWITCH ON"),
]
PATH = {  # controlwords that reach each state from Switch on disabled
    "SWITCH ON DISABLED": [],
    "READY TO SWITCH ON": [SHUTDOWN],
    "SWITCHED ON": [SHUTDOWN, SWITCH_ON],
    "OPERATION ENABLED": [SHUTDOWN, SWITCH_ON, ENABLE],
    "QUICK STOP ACTIVE": [SHUTDOWN, SWITCH_ON, ENABLE, QUICK_STOP],
}


class Clock:
    def __init__(self) -> None:
        self.t = 0.0

    def __call__(self) -> float:
        return self.t


class Bench:
    """A node on a reel stand-in, fed frames by hand."""

    def __init__(self, direction: int = 1) -> None:
        self.clock = Clock()
        self.rig = ReelRig(1)
        self.cfg = Cia402NodeConfig(counts_per_turn=4096, reel_radius=0.02,
                                    direction=direction, rated_torque=0.5)
        self.node = Cia402Node(NID, self.rig, 0, self.cfg, clock=self.clock)
        self.node.tick()  # boot-up sent, Not ready -> Switch on disabled

    def send(self, cob: int, data: bytes) -> list[CanFrame]:
        return self.node.on_frame(CanFrame(cob, bytes(data)))

    def sdo(self, req: bytes) -> bytes:
        out = [f for f in self.send(0x600 + NID, req) if f.cob_id == 0x580 + NID]
        assert len(out) == 1
        return out[0].data

    def write(self, index: int, sub: int, fmt: str, value: int) -> int:
        """Expedited download; returns 0 or the abort code."""
        payload = struct.pack(fmt, value)
        cmd = 0x23 | ((4 - len(payload)) << 2)
        reply = self.sdo(struct.pack("<BHB", cmd, index, sub) + payload.ljust(4, b"\0"))
        if reply[0] == 0x80:
            return struct.unpack_from("<I", reply, 4)[0]
        assert reply[:4] == struct.pack("<BHB", 0x60, index, sub)
        return 0

    def read(self, index: int, sub: int = 0) -> int | tuple[str, int]:
        reply = self.sdo(struct.pack("<BHB4x", 0x40, index, sub))
        if reply[0] == 0x80:
            return ("abort", struct.unpack_from("<I", reply, 4)[0])
        assert reply[0] & 0xE3 == 0x43  # expedited, size indicated
        n = 4 - ((reply[0] >> 2) & 3)
        return int.from_bytes(reply[4 : 4 + n], "little", signed=False)

    def state(self) -> str:
        sw = self.read(0x6041)
        matches = [s for s, (m, v) in SW.items() if sw & m == v]
        assert len(matches) == 1, hex(sw)
        return matches[0]

    def to(self, state: str) -> None:
        for cw in PATH[state]:
            assert self.write(0x6040, 0, "<H", cw) == 0
        assert self.state() == state

    def nmt(self, cs: int) -> list[CanFrame]:
        return self.send(0x000, bytes([cs, NID]))

    def map_cst(self) -> None:
        """The driver's mapping, written the CiA 301 way."""
        w = self.write
        assert w(0x1400, 1, "<I", 0x80000000 | 0x200 + NID) == 0
        assert w(0x1600, 0, "<B", 0) == 0
        assert w(0x1600, 1, "<I", 0x60710010) == 0
        assert w(0x1600, 0, "<B", 1) == 0
        assert w(0x1400, 1, "<I", 0x200 + NID) == 0
        assert w(0x1800, 1, "<I", 0x80000000 | 0x180 + NID) == 0
        assert w(0x1A00, 0, "<B", 0) == 0
        assert w(0x1A00, 1, "<I", 0x60640020) == 0
        assert w(0x1A00, 2, "<I", 0x606C0020) == 0
        assert w(0x1A00, 0, "<B", 2) == 0
        assert w(0x1800, 2, "<B", 1) == 0
        assert w(0x1800, 1, "<I", 0x180 + NID) == 0
        assert w(0x6060, 0, "<b", 10) == 0


@pytest.mark.parametrize(("start", "cw", "end"), TABLE)
def test_state_machine_follows_the_cia402_table(start, cw, end):
    b = Bench()
    b.to(start)
    b.write(0x6040, 0, "<H", cw)
    assert b.state() == end


def test_boot_goes_through_not_ready_and_fault_reset_needs_a_rising_edge():
    rig = ReelRig(1)
    node = Cia402Node(NID, rig, 0, clock=Clock())
    assert node.state == "NOT READY TO SWITCH ON"
    assert CanFrame(0x700 + NID, b"\x00") in node.tick()  # boot-up message
    assert node.state == "SWITCH ON DISABLED"
    b = Bench()
    b.to("OPERATION ENABLED")
    b.node.inject("drive_fault", code=0x2310)
    assert b.node.state == "FAULT REACTION ACTIVE" and b.rig.torque(0) == 0.0
    out = b.node.tick()  # the EMCY goes out; transition 14
    assert CanFrame(0x80 + NID, struct.pack("<HB5x", 0x2310, 0x03)) in out
    assert b.state() == "FAULT"
    assert b.read(0x603F) == 0x2310
    b.write(0x6040, 0, "<H", ENABLE)  # no transition out of Fault but fault reset
    assert b.state() == "FAULT"
    out = b.send(0x600 + NID, struct.pack("<BHBH2x", 0x2B, 0x6040, 0, FAULT_RESET))
    assert CanFrame(0x80 + NID, bytes(8)) in out  # EMCY "error reset"
    assert b.state() == "SWITCH ON DISABLED"  # rising edge of bit 7: transition 15
    b.write(0x6040, 0, "<H", FAULT_RESET)  # bit 7 held: nothing more
    assert b.state() == "SWITCH ON DISABLED"


def test_torque_only_in_operation_enabled_with_sign_and_limit():
    b = Bench(direction=-1)
    b.nmt(0x01)
    b.map_cst()
    b.send(0x200 + NID, struct.pack("<h", 400))
    assert b.rig.torque(0) == 0.0  # Switch on disabled: no torque
    b.to("OPERATION ENABLED")
    b.send(0x200 + NID, struct.pack("<h", 400))
    # drive +400 per mille of 0.5 N m toward positive counts; direction -1: that winds in
    assert b.rig.torque(0) == pytest.approx(+0.2)
    b.send(0x200 + NID, struct.pack("<h", -32000))  # clamped to 0x6072 = 3000 per mille
    assert b.rig.torque(0) == pytest.approx(-1.5)
    b.write(0x6040, 0, "<H", QUICK_STOP)
    assert b.rig.torque(0) == 0.0


def test_tpdo_uses_the_written_mapping_and_the_reel_payout():
    b = Bench(direction=1)
    assert b.node.on_sync() == []  # pre-operational: no PDO
    b.nmt(0x01)
    assert b.node.on_sync() == []  # factory TPDO1 is event-driven (255)...
    b.write(0x1800, 2, "<B", 1)  # ...made synchronous: the factory mapping, the statusword
    (frame,) = b.node.on_sync()
    assert frame.cob_id == 0x180 + NID
    assert frame.data == struct.pack("<H", 0x0240)  # Switch on disabled, remote
    b.map_cst()
    b.to("OPERATION ENABLED")
    b.send(0x200 + NID, struct.pack("<h", 100))  # toward + counts: pays out (direction +1)
    for _ in range(50):
        b.rig.step()
    (frame,) = b.node.on_sync()
    pos, vel = struct.unpack("<ii", frame.data)
    per_count = 2 * math.pi * 0.02 / 4096
    assert b.rig.payout(0) > 0
    assert pos == round(b.rig.payout(0) / per_count)
    assert vel == round(b.rig.payout_rate(0) / per_count)
    b.node.inject("encoder_freeze")
    b.rig.step()
    (frame,) = b.node.on_sync()
    assert struct.unpack("<ii", frame.data) == (pos, 0)


def test_pdo_mapping_rules_of_cia301():
    b = Bench()
    assert b.write(0x1A00, 1, "<I", 0x60640020) == 0x08000022  # PDO valid: no change
    b.write(0x1800, 1, "<I", 0x80000000 | 0x180 + NID)
    assert b.write(0x1A00, 1, "<I", 0x60640020) == 0x08000022  # count not 0 yet
    b.write(0x1A00, 0, "<B", 0)
    assert b.write(0x1A00, 1, "<I", 0x60710010) == 0x06040041  # target torque is not a TPDO object
    assert b.write(0x1A00, 1, "<I", 0x60640010) == 0x06070010  # wrong bit length
    for s, entry in enumerate((0x60640020, 0x606C0020, 0x60640020), start=1):
        assert b.write(0x1A00, s, "<I", entry) == 0
    assert b.write(0x1A00, 0, "<B", 3) == 0x06040042  # 96 bits > 64
    assert b.write(0x1A00, 0, "<B", 9) == 0x06090030
    assert b.write(0x1800, 1, "<I", 0x20000000 | 0x180) == 0x06090030  # 29-bit id
    assert b.write(0x1800, 2, "<B", 252) == 0x06090030
    assert b.write(0x1400, 1, "<I", 0x333) == 0x06090030  # new COB-ID while valid
    assert b.read(0x9999) == ("abort", 0x06020000)
    assert b.read(0x6041, 5) == ("abort", 0x06090011)
    assert b.write(0x6041, 0, "<H", 1) == 0x06010002
    assert b.write(0x6060, 0, "<b", 1) == 0x06090030  # profile position: not supported


def test_rpdo_of_the_wrong_length_is_not_processed():
    b = Bench()
    b.nmt(0x01)
    b.map_cst()
    b.to("OPERATION ENABLED")
    b.send(0x200 + NID, struct.pack("<h", 200))
    held = b.rig.torque(0)
    assert b.send(0x200 + NID, b"\x01") == [CanFrame(0x80 + NID, struct.pack("<HB5x", 0x8210,
                                                                              0x11))]
    assert b.send(0x200 + NID, b"\x01\x02\x03") == [CanFrame(0x80 + NID,
                                                             struct.pack("<HB5x", 0x8220, 0x11))]
    assert b.rig.torque(0) == held


def test_segmented_sdo_upload_and_download_and_toggle_errors():
    b = Bench()
    reply = b.sdo(struct.pack("<BHB4x", 0x40, 0x1008, 0))
    assert reply[0] == 0x41  # segmented, size indicated
    size = struct.unpack_from("<I", reply, 4)[0]
    text, toggle = b"", 0
    while True:
        seg = b.sdo(bytes([0x60 | toggle << 4]) + bytes(7))
        assert seg[0] >> 5 == 0 and (seg[0] >> 4) & 1 == toggle
        n = 7 - ((seg[0] >> 1) & 7)
        text += seg[1 : 1 + n]
        toggle ^= 1
        if seg[0] & 1:
            break
    assert len(text) == size and text == b"cablehaptics emulated CiA 402 drive"
    assert b.sdo(struct.pack("<BHBI", 0x21, 0x6071, 0, 2))[0] == 0x60
    assert b.sdo(bytes([(5 << 1) | 1]) + struct.pack("<h", -123) + bytes(5))[0] == 0x20
    assert b.read(0x6071) == (-123) & 0xFFFF
    b.sdo(struct.pack("<BHB4x", 0x40, 0x1008, 0))
    bad = b.sdo(bytes([0x70]) + bytes(7))  # toggle must start at 0
    assert bad[0] == 0x80 and struct.unpack_from("<I", bad, 4)[0] == 0x05030000
    block = b.sdo(struct.pack("<BHB4x", 0xA0, 0x1008, 0))  # block upload: refused
    assert struct.unpack_from("<I", block, 4)[0] == 0x05040001


def test_heartbeat_consumer_quick_stops_after_the_configured_time():
    b = Bench()
    b.nmt(0x01)
    b.map_cst()
    assert b.write(0x1016, 1, "<I", 127 << 16 | 50) == 0
    b.to("OPERATION ENABLED")
    b.send(0x200 + NID, struct.pack("<h", 300))
    b.clock.t = 10.0  # no heartbeat seen yet: monitoring not started
    assert b.node.tick() == [] and b.node.state == "OPERATION ENABLED"
    b.send(0x77F, b"\x05")  # controller heartbeat (node 127) at t = 10
    b.clock.t = 10.049
    assert b.node.tick() == [] and b.node.state == "OPERATION ENABLED"
    b.send(0x77F, b"\x05")  # at 10.049
    b.clock.t = 10.0985
    assert b.node.tick() == []
    b.send(0x77E, b"\x05")  # another node's heartbeat does not count
    b.clock.t = 10.0995
    out = b.node.tick()
    assert out == [CanFrame(0x80 + NID, struct.pack("<HB5x", 0x8130, 0x11))]
    assert b.node.state == "QUICK STOP ACTIVE" and b.rig.torque(0) == 0.0
    b.clock.t = 20.0
    assert b.node.tick() == []  # one event per loss; re-armed by the next heartbeat


def test_heartbeat_producer_and_nmt_reset():
    b = Bench()
    assert b.write(0x1017, 0, "<H", 100) == 0
    b.clock.t = 1.0
    assert b.node.tick() == [CanFrame(0x700 + NID, b"\x7f")]  # pre-operational
    b.clock.t = 1.05
    assert b.node.tick() == []
    b.clock.t = 1.1
    b.nmt(0x01)
    assert b.node.tick() == [CanFrame(0x700 + NID, b"\x05")]
    b.nmt(0x02)  # stopped: SDO silent
    assert b.send(0x600 + NID, struct.pack("<BHB4x", 0x40, 0x1017, 0)) == []
    assert b.nmt(0x81) == [CanFrame(0x700 + NID, b"\x00")]  # reset node: boot-up
    assert b.read(0x1017) == 0  # defaults again
    assert b.node.nmt_state == 0x7F


@settings(max_examples=300, deadline=None)
@given(st.integers(0, 0x7FF), st.binary(max_size=8), st.sampled_from(["SWITCH ON DISABLED",
                                                                       "OPERATION ENABLED"]))
def test_fuzzed_frames_never_break_the_node(cob, data, state):
    b = Bench()
    b.nmt(0x01)
    b.map_cst()
    b.to(state)
    out = b.node.on_frame(CanFrame(cob, data)) + b.node.on_sync() + b.node.tick()
    for f in out:
        assert 0 <= f.cob_id <= 0x7FF and len(f.data) <= 8
    assert b.node.state in SW
