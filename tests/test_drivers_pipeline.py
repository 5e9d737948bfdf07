"""The drivers' lean cyclic path: the socketcand raw-mode client's parser, the one-pass RPDO text,
and the pipelined exchange (torques + SYNC sent in ``advance``, the answers taken at the next
reading) against ``cablehaptics emulate`` in ANOTHER PROCESS on 127.0.0.1.

Truth: the waiting exchange (``pipeline = false``) of the same scripted session, bit for bit
(the emulator steps on SYNC, so when the answers are taken does not change them); python-can's
own socketcand parser and the codec's ``encode`` + ``socketcand_text`` for the text; the frames
the parser is given, for its round trip."""

from __future__ import annotations

import struct

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

can = pytest.importorskip("can")
pytest.importorskip("canopen")

from can.interfaces.socketcand import socketcand as python_can_socketcand  # noqa: E402

from cablehaptics.drivers.cia402 import Cia402Config, _Codec  # noqa: E402
from cablehaptics.drivers.socketcand_bus import EXTENDED, parse_frames  # noqa: E402
from cablehaptics.emulator.server import EmulatorProcess  # noqa: E402

frames = st.lists(st.tuples(st.one_of(st.integers(0, 0x7FF), st.integers(0, 0x1FFFFFFF)
                                      .map(lambda v: v | EXTENDED)),
                            st.binary(max_size=8)), max_size=12)


def _text(fr) -> str:
    parts = []
    for ident, data in fr:
        cob = f"{ident & 0x1FFFFFFF:08X}" if ident & EXTENDED else f"{ident:03X}"
        parts.append(f"< frame {cob} 1797358257.422537 {data.hex().upper()} >")
    return "".join(parts)


@settings(max_examples=200, deadline=None)
@given(frames, st.integers(0, 10_000))
def test_parser_returns_the_frames_however_the_stream_is_cut(fr, cut):
    text = _text(fr)
    cut = cut % (len(text) + 1)
    out: list = []
    rest = parse_frames(text[:cut], out)
    rest = parse_frames(rest + text[cut:], out)
    assert rest == "" and out == [(i, bytes(d)) for i, d in fr]
    for (ident, data), t in zip(fr, text.split(">")[:-1], strict=True):
        msg = python_can_socketcand.convert_ascii_message_to_can_message(t + ">")
        assert msg.arbitration_id == ident & 0x1FFFFFFF and bytes(msg.data) == data
        assert msg.is_extended_id == bool(ident & EXTENDED)


@settings(max_examples=300, deadline=None)
@given(st.text(alphabet="<> framerror0123456789ABCDEFabcdefxyz.\n", max_size=200))
def test_parser_raises_only_the_can_error_and_keeps_only_a_suffix(text):
    out: list = []
    try:
        rest = parse_frames(text, out)
    except can.CanOperationError:
        return
    assert text.endswith(rest) and ">" not in rest
    for ident, data in out:
        assert isinstance(data, bytes) and len(data) <= 8 and 0 <= ident <= 1 << 30


@pytest.mark.parametrize("bad", ["< frame 18G 1.0 00 >", "< frame 181 1.0 0 >",
                                 "< frame 181 1.0 000102030405060708 >", "garbage >",
                                 "< frame 181 1.0 00 11 >"])
def test_a_malformed_frame_is_refused(bad):
    with pytest.raises(can.CanOperationError, match="malformed"):
        parse_frames("< frame 181 1.0 0102 >" + bad, [])


def test_other_messages_and_error_frames_are_not_frames():
    out: list = []
    assert parse_frames("< ok >< echo >< error 20000004 1.0 >< frame 080 1.0  >< fr",
                        out) == "< fr"
    assert out == [(1 << 30, b""), (0x080, b"")]


@settings(max_examples=200, deadline=None)
@given(st.lists(st.floats(-20.0, 20.0), min_size=4, max_size=4), st.booleans(),
       st.sampled_from(["off", "tpdo1"]))
def test_one_pass_text_equals_the_frames_encoded_then_written(torques, beat, actual):
    cfg = Cia402Config(node_ids=(1, 2, 3, 4), counts_per_turn=(16384,) * 4,
                       direction=(1, -1, 1, -1), torque_actual=actual)
    a = _Codec(cfg, [500, 500, 800, 500], [3000, 1000, 3000, 32767], can)
    b = _Codec(cfg, [500, 500, 800, 500], [3000, 1000, 3000, 32767], can)
    a.encode(torques)
    assert b.encode_text(torques, beat) == a.socketcand_text(beat)
    assert b.sent == a.sent
    for msg, p in zip(a.rpdo, b.sent, strict=True):  # the bytes are the clamped per mille
        assert struct.unpack("<h", msg.data)[0] == p


def test_one_pass_text_refuses_a_non_finite_torque():
    cfg = Cia402Config(node_ids=(1, 2), counts_per_turn=(16384,) * 2, direction=(1, 1))
    c = _Codec(cfg, [500, 500], [3000, 3000], can)
    for bad in (float("nan"), float("inf")):
        with pytest.raises(ValueError, match="not finite"):
            c.encode_text([0.1, bad], False)
    with pytest.raises(ValueError, match="torques for 2 drives"):
        c.encode_text([0.1], False)


@pytest.fixture(scope="module")
def explore(tmp_path_factory):
    with EmulatorProcess(tmp_path_factory.mktemp("emu")) as emu:
        yield emu


def _waiting(emu, tmp_path):
    """The emulator's hardware file with ``pipeline = false``."""
    path = tmp_path / "waiting.toml"
    text = emu.hardware.read_text()
    path.write_text(text.replace("[hardware]\n", "[hardware]\npipeline = false\n", 1))
    return path


def _session(hardware, pipelined, duration=0.6, fault=None, emu=None, **params):
    from cablehaptics.experiments.scenarios import build_session, run_session

    if fault is not None:
        emu.request(cmd="unschedule")
        emu.request(cmd="schedule", fault=fault, at=0.3, **params)
    try:
        session = build_session("box_sphere", hardware=hardware)
        assert session.device.pipeline is pipelined
        return run_session(session, None, duration=duration)
    finally:
        if fault is not None:
            emu.request(cmd="unschedule")


def test_pipelined_exchange_reads_what_the_waiting_one_reads(explore, tmp_path):
    waiting = _session(_waiting(explore, tmp_path), False)
    piped = _session(explore.hardware, True)
    assert waiting.n_steps == piped.n_steps == 600
    assert waiting.stopped_by is None and piped.stopped_by is None
    # the timing, and the sensor's record numbers (they count its idle stream before the
    # session too, whose length is wall-clock time)
    timing = {"wall_time", "lateness", "compute_time", "exchange_time", "sensor_sequence"}
    compared = [c for c in piped.log.columns if c not in timing]
    assert {"length_1", "cable_velocity_4", "f_sensor_z", "torque_command_2",
            "p_x"} <= set(compared)
    for col in compared:
        np.testing.assert_array_equal(piped.log[col], waiting.log[col], err_msg=col)
    # every period took a record newer than the last period's (the record sent after its
    # SYNC; on a stalled machine the emulator's keep-alive stream may add records between)
    for run in (piped, waiting):
        assert (np.diff(run.log["sensor_sequence"]) >= 1.0).all()
    assert np.ptp(piped.log["length_1"]) > 1e-4  # the handle moved: a real comparison


@pytest.mark.parametrize(("fault", "params", "event", "mode"), [
    ("drive_fault", {"cable": 2, "code": 0x2310}, "drive_fault", "stop"),
    ("can_drop", {"cob_id": 0x181, "n": -1}, "drive_fault", "stop"),
    ("sensor_status", {"word": 0x100}, "sensor_fault", "hold"),
])
def test_a_fault_reaches_the_supervisor_in_the_same_period_either_way(explore, tmp_path, fault,
                                                                     params, event, mode):
    runs = [_session(h, p, 0.5, fault, explore, **params)
            for h, p in ((explore.hardware, True), (_waiting(explore, tmp_path), False))]
    first = [next(e for e in r.events if e["name"] == event) for r in runs]
    assert first[0]["t"] == first[1]["t"] and 0.3 <= first[0]["t"] < 0.4
    assert runs[0].supervisor_mode == runs[1].supervisor_mode == mode
    assert runs[0].stopped_by == runs[1].stopped_by
    assert runs[0].n_steps == runs[1].n_steps
    st_ = explore.status()
    assert st_["torques"] == [0.0] * 4 and "OPERATION ENABLED" not in st_["states"]
