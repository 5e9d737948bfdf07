"""CAN frame bit counts and bus load, against an independent bit-level frame builder.

The builder assembles real classical CAN frames bit by bit (SOF, identifier, RTR, IDE, r0, DLC,
data, the CRC-15 of ISO 11898-1 with polynomial 0x4599, delimiters, ACK, EOF, intermission) and
stuffs them with the real rule (a complementary bit after five equal bits in SOF..CRC). Every
stuffed frame must fit the worst-case count of :func:`frame_bits`, and the bound must be tight
within the few bits that the CRC's bits leave to chance.
"""

from __future__ import annotations

import random
import socket

import pytest

from cablehaptics.drivers.canbus import FrameSpec, bus_load, frame_bits, open_bus
from cablehaptics.errors import DriverInitializationError


def _crc15(bits: list[int]) -> list[int]:
    crc = 0
    for b in bits:
        nxt = b ^ ((crc >> 14) & 1)
        crc = (crc << 1) & 0x7FFF
        if nxt:
            crc ^= 0x4599
    return [(crc >> (14 - i)) & 1 for i in range(15)]


def _frame(ident: int, data: bytes) -> tuple[list[int], int]:
    """(stuffable bits SOF..CRC, bits after the CRC) of a standard data frame."""
    bits = [0]  # SOF
    bits += [(ident >> (10 - i)) & 1 for i in range(11)]
    bits += [0, 0, 0]  # RTR, IDE, r0
    bits += [(len(data) >> (3 - i)) & 1 for i in range(4)]
    for byte in data:
        bits += [(byte >> (7 - i)) & 1 for i in range(8)]
    bits += _crc15(bits)
    return bits, 1 + 2 + 7 + 3  # CRC delimiter, ACK slot + delimiter, EOF, intermission


def _stuffed_length(bits: list[int]) -> int:
    out, run, last = 0, 0, None
    for b in bits:
        out += 1
        run = run + 1 if b == last else 1
        last = b
        if run == 5:  # insert the complement, which starts a new run
            out += 1
            last, run = 1 - b, 1
    return out


def test_nominal_bits_equal_the_field_sum():
    for n in range(9):
        stuffable, tail = _frame(0x123, bytes(n))
        assert frame_bits(n, stuffing=False) == len(stuffable) + tail == 47 + 8 * n


def _greedy_worst_data(ident: int, n: int) -> bytes:
    """Data bits chosen to repeat the last bit on the wire: one stuff bit per four bits."""
    head = [0] + [(ident >> (10 - i)) & 1 for i in range(11)] + [0, 0, 0]
    head += [(n >> (3 - i)) & 1 for i in range(4)]
    run, last = 0, None
    for b in head:
        run = run + 1 if b == last else 1
        last = b
        if run == 5:
            last, run = 1 - b, 1
    bits = []
    for _ in range(8 * n):
        b = last
        bits.append(b)
        run += 1
        if run == 5:
            last, run = 1 - b, 1
    return bytes(int("".join(map(str, bits[8 * k : 8 * k + 8])), 2) for k in range(n))


def test_worst_case_bounds_every_real_frame_and_is_nearly_attained():
    rng = random.Random(3)
    for n in (0, 2, 8):
        bound = frame_bits(n)
        worst_seen = 0
        for k in range(1200):
            ident = rng.randrange(0x800)
            if k % 2:
                data = bytes(rng.randrange(256) for _ in range(n))
            else:
                data = _greedy_worst_data(ident, n)
            stuffable, tail = _frame(ident, data)
            total = _stuffed_length(stuffable) + tail
            assert total <= bound
            worst_seen = max(worst_seen, total)
        assert bound - worst_seen <= 4  # tight but for the stuff bits of the CRC field


def test_hand_computed_frame_sizes():
    # 47 + 8n + floor((34 + 8n - 1) / 4)
    assert [frame_bits(n) for n in (0, 1, 2, 4, 8)] == [55, 65, 75, 95, 135]
    assert frame_bits(8, extended=True) == 67 + 64 + (54 + 64 - 1) // 4
    with pytest.raises(ValueError, match=r"0\.\.8"):
        frame_bits(9)


def test_bus_load_of_the_default_cia402_schedule_by_hand():
    # 4 drives at 1 kHz, RPDO 2 bytes + TPDO 8 bytes each, one SYNC, heartbeat 1 byte at 40 Hz
    load = bus_load([FrameSpec("rpdo", 2, 4, 1000.0), FrameSpec("sync", 0, 1, 1000.0),
                     FrameSpec("tpdo", 8, 4, 1000.0), FrameSpec("hb", 1, 1, 40.0)], 1_000_000)
    assert load.worst_case == pytest.approx((4 * 75 + 55 + 4 * 135) / 1000 + 65 * 40 / 1e6)
    assert load.nominal == pytest.approx((4 * 63 + 47 + 4 * 111) / 1000 + 55 * 40 / 1e6)
    assert "89.76%" in load.table()
    assert bus_load([FrameSpec("x", 8, 1, 1000.0)], 500_000).worst_case == pytest.approx(0.27)


def test_open_bus_refuses_udp_multicast_and_reports_a_missing_server():
    with pytest.raises(DriverInitializationError, match="loopback"):
        open_bus("udp_multicast", "239.0.0.1")
    with socket.socket() as s:  # a port nobody listens on
        s.bind(("127.0.0.1", 0))
        port = s.getsockname()[1]
    with pytest.raises(DriverInitializationError, match="emulator or socketcand running"):
        open_bus("socketcand", "can0", host="127.0.0.1", port=port)
