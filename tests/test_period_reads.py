"""The per-period path's one-call reads and cheaper commands against the calls they replace.

``Device.read_sample`` (the loop's one read a period) must give exactly what ``time()``,
``read_cable_lengths()``, ``read_cable_velocities()`` and ``read_force()`` give, on the simulated
device (its own cheaper form) and on any device through the interface's default, in every
period, sensor and encoder faults included. ``command_torques`` keeps a tuple as it is: its
refusals must still name the input.
"""

import math

import pytest

import cablehaptics as ch
from cablehaptics.device import Device
from cablehaptics.errors import DeviceError
from cablehaptics.simulation import HandModel, SimulatedDevice

DT = 1e-3


def _device(spec):
    hand = HandModel.following([(0.0, (0, 0, 0)), (0.2, (0.05, -0.03, 0.02))], relative=True)
    dev = SimulatedDevice(spec, hand=hand, seed=3)
    dev.schedule_fault("encoder_jump", 0.010, cable=1, size=1e-3)
    dev.schedule_fault("sensor_stale", 0.020, duration=0.005)
    dev.schedule_fault("sensor_nan", 0.030, duration=0.003)
    dev.schedule_fault("sensor_saturated", 0.040, duration=0.002)
    dev.schedule_fault("encoder_freeze", 0.050, cable=2)
    return dev


def test_read_sample_is_the_four_reads_in_every_period():
    spec = ch.paper_device()
    dev = _device(spec)
    torques = tuple(dev.plant.initial_torques)
    for _ in range(70):
        t, lengths, rates, force = dev.read_sample()
        # the interface's default, on the same device
        t0, lengths0, rates0, force0 = Device.read_sample(dev)
        assert t == t0 == dev.time()
        assert tuple(lengths) == tuple(lengths0) == tuple(dev.read_cable_lengths())
        assert tuple(rates) == tuple(rates0) == tuple(dev.read_cable_velocities())
        assert len(force) == len(force0) == 3
        assert all(a == b or (math.isnan(a) and math.isnan(b))
                   for a, b in zip(force, force0, strict=True))
        dev.command_torques(torques)
        dev.advance(DT)
    assert all(f.applied for f in dev.faults)


def test_a_tuple_of_torques_is_kept_and_bad_ones_are_refused():
    spec = ch.paper_device()
    dev = SimulatedDevice(spec)
    good = (0.2, 0.3, 0.25, 0.2)
    dev.command_torques(good)
    assert dev.diagnostics()["commanded_torques"] == good
    dev.command_torques([0.2, 0.3, 0.25, 1])  # a list becomes floats
    assert dev.diagnostics()["commanded_torques"] == (0.2, 0.3, 0.25, 1.0)
    for bad, words in (
        ((0.1, "x", 0.1, 0.1), "numbers"),
        ((0.1, 1j, 0.1, 0.1), "numbers"),
        ((0.1, None, 0.1, 0.1), "numbers"),
        ((0.1, math.nan, 0.1, 0.1), r"torques\[1\]"),
        ((0.1, 0.1, 0.1, -math.inf), r"torques\[3\]"),
        ((0.1, 0.1, 0.1), "expected 4"),
    ):
        with pytest.raises(DeviceError, match=words):
            dev.command_torques(bad)
    assert dev.diagnostics()["commanded_torques"] == (0.2, 0.3, 0.25, 1.0)


def test_a_subclass_that_overrides_a_read_gets_it_in_read_sample():
    class Offset(SimulatedDevice):
        def read_force(self):
            x, y, z = super().read_force()
            return (x + 1.0, y, z)

    spec = ch.paper_device()
    plain, offset = SimulatedDevice(spec, seed=2), Offset(spec, seed=2)
    assert offset.read_sample()[3][0] == plain.read_sample()[3][0] + 1.0
    assert tuple(offset.read_sample()[1]) == tuple(plain.read_sample()[1])


def test_direct_entry_is_the_kernel_itself_on_the_same_arrays():
    """The compiled entry gives the very floats the dispatched kernel gives (or is the plain
    function without numba)."""
    import numpy as np

    from cablehaptics._jit import HAVE_NUMBA, direct_entry

    def plain(a):
        return a

    assert direct_entry(plain, 1.0) is plain
    spec = ch.paper_device()
    dev = SimulatedDevice(spec)
    plant = dev.plant
    kernel = type(plant)._packed_kernel
    dev.command_torques(tuple(plant.initial_torques))
    dev.advance(DT)  # the entry is bound on the first period
    if HAVE_NUMBA:
        assert plant._entry is not None and plant._entry is not kernel
    buf_a, io_a = plant._buffer.copy(), dev._io.copy()
    buf_b, io_b = buf_a.copy(), io_a.copy()
    for _ in range(20):
        kernel(buf_a, io_a)
        direct_entry(kernel, buf_b, io_b)(buf_b, io_b)
    assert np.array_equal(buf_a, buf_b) and np.array_equal(io_a, io_b)
    assert not np.array_equal(io_a, dev._io)  # the periods did run


@pytest.mark.parametrize("planned", [None, 11, 5, 12])
def test_record_blocks_in_one_table_give_every_row_once(planned):
    """Blocks of 3 rows cut from one table planned for ``planned`` records (fewer than packed:
    separate blocks after it), handed over at arbitrary points: every record once, in order;
    with a table large enough the in-memory log is that table, not a copy."""
    import struct

    import numpy as np

    from cablehaptics.runtime.log import LogWriter
    from cablehaptics.runtime.recording import RecordBlocks

    writer = LogWriter(None, ["a", "b"])
    blocks = RecordBlocks(writer, block_records=3, records=planned)
    block, off = blocks.block, 0
    for k in range(11):
        blocks.pack_into(block, off, float(k), -0.5 * k)
        assert blocks.record(off) == struct.pack("<2d", float(k), -0.5 * k)
        off += blocks.size
        if off == blocks.end:
            block, off = blocks.next_block(off)
        if k in (1, 4, 5, 9):
            blocks.hand_over(off)
            writer.flush()
    blocks.hand_over(off)
    data = writer.to_runlog().to_numpy()
    np.testing.assert_array_equal(data, [[float(k), -0.5 * k] for k in range(11)])
    table = blocks._table
    assert (table is not None) == (planned is not None)
    if planned is not None:
        assert np.shares_memory(writer.to_runlog().data, table) == (planned >= 11)


def test_an_on_disk_log_gets_no_table(tmp_path):
    from cablehaptics.runtime.log import LogWriter
    from cablehaptics.runtime.recording import RecordBlocks

    writer = LogWriter(tmp_path / "run", ["a", "b"])
    assert RecordBlocks(writer, block_records=3, records=100)._table is None
    writer.close()


@pytest.mark.parametrize("plant", ["lumped", "rigid"])
def test_diagnostics_into_writes_the_packed_diagnostics_values(plant):
    """The record's diagnostics columns as the device writes them (a byte copy from its period
    array, then the commands and the sensor state) are the bytes of diagnostics_values()
    packed, in every period; the bytes around them are left alone."""
    import struct

    import numpy as np

    spec = ch.paper_device()
    dev = _device(spec) if plant == "lumped" else SimulatedDevice(spec, plant="rigid", seed=1)
    n = len(dev.diagnostics_values())
    block = np.full((4, n + 5), -7.0)
    for k in range(40):
        torques = tuple(0.2 + 0.01 * ((k + i) % 5) for i in range(4))
        dev.command_torques(torques if k % 3 else list(torques))
        row = k % 4
        if k == 17:
            block = np.full((4, n + 5), -7.0)  # a new block: a new byte view
        dev.diagnostics_into(block, block.strides[0] * row + 8 * 2)
        want = struct.pack(f"{n}d", *dev.diagnostics_values())
        assert block[row, 2 : 2 + n].tobytes() == want
        assert np.all(block[row, :2] == -7.0) and np.all(block[row, 2 + n :] == -7.0)
        dev.advance(DT)


class _Wrapper:
    """A duck-typed device that delegates everything to a simulated one but its force reading
    or its flat diagnostics (the loop must record these, not the wrapped device's)."""

    def __init__(self, device, what):
        self._device, self._what = device, what

    def __getattr__(self, name):
        if name == self._what:
            return getattr(self, "_own_" + name)
        return getattr(self._device, name)

    def _own_read_force(self):
        x, y, z = self._device.read_force()
        return (x + 2.0, y, z)

    def _own_diagnostics_values(self):
        d = self._device.diagnostics_values()
        return (d[0] + 1.0, *d[1:])


@pytest.mark.parametrize("what", ["read_force", "diagnostics_values"])
def test_the_loop_records_a_wrappers_own_reads_and_diagnostics(what):
    import numpy as np

    from cablehaptics.experiments.scenarios import build_session
    from cablehaptics.runtime import run_loop

    runs = []
    for wrap in (False, True):
        s = build_session("box_sphere")
        dev = _Wrapper(s.device, what) if wrap else s.device
        runs.append(run_loop(dev, s.controller, duration=0.05, supervisor=s.supervisor,
                             fused=False).log)
    plain, wrapped = runs
    if what == "diagnostics_values":  # the same run, its first diagnostic raised by 1
        first = plain.columns[plain.columns.index("supervisor_mode") + 1]
        np.testing.assert_array_equal(wrapped[first], plain[first] + 1.0)
        np.testing.assert_array_equal(wrapped["p_x"], plain["p_x"])
    else:  # the controller got the wrapper's force from the first period on
        assert wrapped["f_sensor_x"][0] == plain["f_sensor_x"][0] + 2.0


def test_a_subclass_with_its_own_diagnostics_gets_them_into_the_record():
    import numpy as np

    class Scaled(SimulatedDevice):
        def diagnostics_values(self):
            return tuple(2.0 * v for v in super().diagnostics_values())

    dev = Scaled(ch.paper_device(), seed=4)
    n = len(dev.diagnostics_values())
    block = np.zeros((1, n))
    dev.diagnostics_into(block, 0)
    np.testing.assert_array_equal(block[0], dev.diagnostics_values())
