"""The lean control-step path (``control/_step_path.py``) against the checked path it bypasses.

:meth:`AdmittanceController.step` packs its inputs into one buffer and calls one kernel; every
input it declines goes to the checked path (``_step_checked``, the code every step took before).
The reference here is that checked path on a second controller fed the same inputs: every field
of every :class:`ControlOutput` must be the same floats. Bad inputs must still raise the error
naming the input, with the controller's state unchanged.
"""

import dataclasses
import math
import struct
import sys

import numpy as np
import pytest

from cablehaptics._jit import HAVE_NUMBA
from cablehaptics.control import AdmittanceController, ControlOutput
from cablehaptics.control import _kernels as K
from cablehaptics.device import paper_device
from cablehaptics.environment import Box, Plane, Scene, Sphere
from cablehaptics.errors import DeviceError, KinematicsError

_CONFIGS = (
    {"feedforward": "static"},
    {"feedforward": "none"},
    {"feedforward": "full"},
    {"feedforward": "static", "stretch_compensation": True},
    {"feedforward": "static", "rendering": "penalty"},
)


def _scene(home, rendering: str = "proxy") -> Scene:
    hx, hy, hz = home
    return Scene(
        [
            Plane((hx, hy, hz - 0.03), (0.0, 0.0, 1.0), name="floor"),
            Sphere((hx - 0.05, hy, hz + 0.05), 0.03, name="ball"),
            Box((hx, hy, hz + 0.065), (0.04, 0.04, 0.04), name="box", edge_exponent=2.0),
        ],
        gravity_force=(0.0, 0.0, -2.0),
        rendering=rendering,
    )


def _inputs(n: int = 300, seed: int = 5):
    """Quantised encoder lengths along a path through the contacts, noisy rates and forces."""
    spec = paper_device()
    mech = spec.mechanism
    rng = np.random.default_rng(seed)
    home = spec.home_position()
    w = 2 * np.pi / 0.3
    t = np.arange(n) * 1e-3
    path = home + 0.05 * np.stack([np.sin(w * t), 0.2 * np.sin(2 * w * t), -np.cos(w * t)], 1)
    count = spec.reel.length_per_count
    steps = []
    for p in path:
        lengths = (np.round(mech.cable_lengths(p) / count) * count).tolist()
        rates = rng.normal(scale=0.05, size=4).tolist()
        force = tuple(rng.normal(scale=5.0, size=3).tolist())
        steps.append((lengths, rates, force))
    return spec, home, path, steps


def _pair(config):
    spec, home, path, steps = _inputs()
    config = dict(config)
    rendering = config.pop("rendering", "proxy")
    lean = AdmittanceController(spec, _scene(home, rendering), **config)
    ref = AdmittanceController(spec, _scene(home, rendering), **config)
    for c in (lean, ref):
        c.reset(path[0], velocity=(0.05, 0.0, 0.0))
    return lean, ref, steps


def _same(a: ControlOutput, b: ControlOutput) -> None:
    for f in dataclasses.fields(ControlOutput):
        va, vb = getattr(a, f.name), getattr(b, f.name)
        assert type(va) is type(vb), f.name
        assert va == vb, f.name  # the same floats (tuples compare element by element)


@pytest.mark.parametrize("config", _CONFIGS, ids=lambda c: "+".join(map(str, c.values())))
def test_lean_step_equals_the_checked_step_field_by_field(config):
    lean, ref, steps = _pair(config)
    contacts = 0
    for lengths, rates, force in steps:
        a = lean.step(lengths, rates, force)
        b = ref._step_checked(lengths, rates, force)
        _same(a, b)
        contacts += a.in_contact
    assert 10 < contacts < len(steps)  # the path goes in and out of contact
    assert lean.model.velocity_floats == ref.model.velocity_floats
    assert np.array_equal(lean.position, ref.position)
    assert np.array_equal(lean._state, ref._state)
    assert np.array_equal(lean._scene_data, ref._scene_data)


@pytest.mark.skipif(not HAVE_NUMBA, reason="the lean path needs numba")
def test_the_lean_path_is_taken_after_the_first_step(monkeypatch):
    lean, _ref, steps = _pair({})
    lean.step(*steps[0])  # a cold start or not, the first step may take the checked path
    calls = []
    monkeypatch.setattr(lean, "_step_checked", lambda *a: calls.append(a))
    lean.step(*steps[1])
    lean.step(tuple(steps[2][0]), np.array(steps[2][1]), list(steps[2][2]))
    assert calls == []


def test_other_element_types_give_the_floats_they_convert_to():
    """ints, bools, numpy scalars and arrays, float32: the same step as their float() values."""
    lean, ref, steps = _pair({})
    for k, (lengths, rates, force) in enumerate(steps[:40]):
        kind = k % 5
        if kind == 0:
            args = (np.array(lengths), np.array(rates), np.array(force))
        elif kind == 1:
            args = ([np.float64(v) for v in lengths], tuple(rates), force)
        elif kind == 2:  # float32 readings: converted exactly, as float() does
            args = (np.array(lengths, np.float32), np.array(rates, np.float32), force)
        elif kind == 3:
            args = (lengths, [0, 1, 0, -1], (1, 0, True))
        else:
            args = (lengths, rates, [np.float32(v) for v in force])
        as_floats = tuple([float(v) for v in x] for x in args)
        _same(lean.step(*args), ref._step_checked(*as_floats))


_BAD = (
    ("short lengths", lambda n, r, f: (n[:3], r, f), DeviceError, "cable lengths"),
    ("long rates", lambda n, r, f: (n, [*r, 0.0], f), DeviceError, "velocities"),
    ("2-vector force", lambda n, r, f: (n, r, f[:2]), DeviceError, "force"),
    ("4-vector force", lambda n, r, f: (n, r, (*f, 0.0)), DeviceError, "force"),
    ("nan rate", lambda n, r, f: (n, [r[0], math.nan, r[2], r[3]], f), DeviceError,
     "cable velocities"),
    ("inf rate", lambda n, r, f: (n, [r[0], r[1], r[2], -math.inf], f), DeviceError,
     "cable velocities"),
    ("nan force", lambda n, r, f: (n, r, (f[0], math.nan, f[2])), DeviceError, "sensor force"),
    ("inf force", lambda n, r, f: (n, r, (math.inf, f[1], f[2])), DeviceError, "sensor force"),
    ("string lengths", lambda n, r, f: ("abcd", r, f), DeviceError, "sequences of numbers"),
    ("string element", lambda n, r, f: ([n[0], "x", n[2], n[3]], r, f), DeviceError,
     "sequences of numbers"),
    ("None force", lambda n, r, f: (n, r, None), DeviceError, "sequences of numbers"),
    ("huge int length", lambda n, r, f: ([10**400, *n[1:]], r, f), DeviceError,
     "sequences of numbers"),
    ("nan length", lambda n, r, f: ([math.nan, *n[1:]], r, f), KinematicsError,
     "forward kinematics"),
    ("inf length", lambda n, r, f: ([*n[:3], math.inf], r, f), KinematicsError,
     "forward kinematics"),
)


@pytest.mark.parametrize("case", _BAD, ids=[c[0] for c in _BAD])
def test_bad_inputs_raise_naming_the_input_and_change_nothing(case):
    _name, corrupt, error, words = case
    lean, ref, steps = _pair({})
    for k in range(3):
        _same(lean.step(*steps[k]), ref._step_checked(*steps[k]))
    state = lean._state.copy()
    velocity = lean.model.velocity_floats
    with pytest.raises(error, match=words):
        lean.step(*corrupt(*steps[3]))
    # the positions (a failed forward kinematics leaves its scratch: J, (J^T J)^-1)
    assert np.array_equal(lean._state[: K.S_INV], state[: K.S_INV])
    if error is DeviceError:
        assert np.array_equal(lean._state, state)
    assert lean.model.velocity_floats == velocity
    for k in range(3, 8):  # and the next good steps are the reference's
        _same(lean.step(*steps[k]), ref._step_checked(*steps[k]))


def test_from_buffer_reads_the_named_offsets():
    """Each field comes from its own offset of the kernel's ``out`` (distinct values)."""
    m = 5
    values = [1000.0 + i for i in range(K.O_CABLES + 4 * m)]
    values[K.O_COUNT] = 2.0
    values[K.O_ITER] = 3.0
    out = ControlOutput.from_buffer(values, m, (1, 2, 3), (0.0, 0.0, -9.0))
    c = K.O_CABLES
    assert out.position == tuple(values[K.O_POS : K.O_POS + 3])
    assert out.model_velocity == tuple(values[K.O_VEL : K.O_VEL + 3])
    assert out.contact_force == tuple(values[K.O_CONTACT : K.O_CONTACT + 3])
    assert out.total_force == tuple(values[K.O_FORCE : K.O_FORCE + 3])
    assert out.sensor_force == (1, 2, 3) and out.gravity_force == (0.0, 0.0, -9.0)
    assert out.in_contact is True and out.penetration == values[K.O_DEPTH]
    assert out.fk_residual == values[K.O_RMS]
    assert out.fk_iterations == 3 and type(out.fk_iterations) is int
    assert out.desired_cable_velocities == tuple(values[c : c + m])
    assert out.torques_unsaturated == tuple(values[c + m : c + 2 * m])
    assert out.torques == tuple(values[c + 2 * m : c + 3 * m])
    assert out.feedforward_tensions == tuple(values[c + 3 * m : c + 4 * m])
    values[K.O_COUNT] = 0.0
    quiet = ControlOutput.from_buffer(tuple(values), m, (0, 0, 0), (0, 0, 0), tensions=False)
    assert quiet.in_contact is False and quiet.feedforward_tensions == ()


def test_the_step_leaves_no_memory_behind():
    """Steps whose outputs are dropped leave the number of allocated blocks where it was:
    nothing grows per period (the preallocated buffers are reused)."""
    lean, _ref, steps = _pair({})
    for lengths, rates, force in steps[:50]:
        lean.step(lengths, rates, force)
    step = lean.step
    rest = steps[50:]
    before = sys.getallocatedblocks()
    for lengths, rates, force in rest:
        step(lengths, rates, force)
    grown = sys.getallocatedblocks() - before
    assert grown < 20, f"{grown} blocks after {len(rest)} steps"


# ---------------------------------------------------------------- the per-period record blocks
_TIMING = ("wall_time", "compute_time", "lateness")


def test_record_blocks_hand_every_row_to_the_writer_once():
    """Rows packed into blocks of 3, handed over at arbitrary points and when full: the writer
    holds every record once, in order, as the values packed."""
    from cablehaptics.runtime.log import LogWriter
    from cablehaptics.runtime.recording import RecordBlocks

    writer = LogWriter(None, ["a", "b"])
    blocks = RecordBlocks(writer, block_records=3)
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
    blocks.hand_over(off)  # twice: nothing more
    data = writer.to_runlog().to_numpy()
    np.testing.assert_array_equal(data, [[float(k), -0.5 * k] for k in range(11)])


def _session():
    from cablehaptics.experiments.scenarios import build_session

    return build_session("box_sphere", plant="lumped")


def test_the_per_period_log_on_disk_and_in_memory_are_the_same(tmp_path):
    """2500 periods (blocks of 1024 filled twice): every record reaches the file, the same
    floats as the in-memory log, at the device times k dt."""
    from cablehaptics.runtime import load_log, run_loop

    runs = []
    for log in (None, tmp_path / "run"):
        s = _session()
        res = run_loop(s.device, s.controller, duration=2.5, supervisor=s.supervisor,
                       fused=False, log=log)
        runs.append(res.log if log is None else load_log(log))
    a, b = runs
    assert len(a) == len(b) == 2500
    np.testing.assert_array_equal(a["t"], np.arange(2500) * 1e-3)
    for c in a.columns:
        if c not in _TIMING:
            np.testing.assert_array_equal(a[c], b[c], err_msg=c)


class _Shrinking:
    """A simulated device whose diagnostics lose a value from period ``at`` on."""

    def __init__(self, device, at):
        self._device, self._at = device, at

    def __getattr__(self, name):
        return getattr(self._device, name)

    def diagnostics_values(self):
        d = self._device.diagnostics_values()
        return d[:-1] if self._device.steps >= self._at else d


def test_a_failure_after_a_full_block_loses_no_record(tmp_path):
    from cablehaptics.runtime import load_log, run_loop

    s = _session()
    with pytest.raises(DeviceError, match="step 1500: a diagnostics value"):
        run_loop(_Shrinking(s.device, 1500), s.controller, duration=3.0,
                 supervisor=s.supervisor, log=tmp_path / "run", fused=False)
    log = load_log(tmp_path / "run")
    assert len(log) == 1500 and log.timing is None
    np.testing.assert_array_equal(log["t"], np.arange(1500) * 1e-3)
