"""The kernel bodies' speed work keeps the floats: the hand's force from its target read once
(``hand_spans`` + ``hand_force``) against the formula on the raw inputs, the control step's
forward-kinematics stage without the stretch kernel's call when the compensation is off against
the stretch kernel's own lengths, the stretch update's early return, and numpy's division
semantics of the compiled kernels (``_jit.maybe_jit``)."""

import math

import numpy as np
import pytest

from cablehaptics.simulation import HAVE_NUMBA

pytestmark = pytest.mark.skipif(not HAVE_NUMBA, reason="the compiled kernels need numba")


def _hand_reference(mode, s, inputs, h0, k, b, p, v):
    """The hand's force on the handle written out on the raw inputs (plain Python floats: the
    same IEEE operations as the compiled kernel without fastmath)."""
    if mode == 1.0:
        out = []
        for j in range(3):
            target = inputs[h0 + j] + s * (inputs[h0 + 6 + j] - inputs[h0 + j])
            rate = inputs[h0 + 3 + j] + s * (inputs[h0 + 9 + j] - inputs[h0 + 3 + j])
            out.append(k[j] * (target - p[j]) + b[j] * (rate - v[j]))
        return tuple(out)
    if mode == 2.0:
        return tuple(inputs[h0 + j] + s * (inputs[h0 + 6 + j] - inputs[h0 + j]) for j in range(3))
    return (0.0, 0.0, 0.0)


@pytest.mark.parametrize("mode", [0.0, 1.0, 2.0])
def test_hand_force_from_spans_is_the_formula_on_the_inputs(mode):
    from cablehaptics.simulation.kernels.substep import hand_force, hand_spans, hand_spring_force

    rng = np.random.default_rng(7)
    for _ in range(200):
        h0 = int(rng.integers(0, 5))
        inputs = rng.normal(size=h0 + 12) * rng.choice([1e-3, 1.0, 1e3])
        k = rng.uniform(0.0, 2e3, 3)
        b = rng.uniform(0.0, 50.0, 3)
        p = rng.normal(size=3)
        v = rng.normal(size=3)
        nsub = int(rng.integers(1, 20))
        for step in range(nsub):
            s = (step + 0.5) / nsub
            want = _hand_reference(mode, s, inputs.tolist(), h0, k, b, p, v)
            spans = hand_spans(inputs, h0)
            got = hand_force(mode, s, *spans, *k, *b, *p, *v)
            assert got == want  # bit for bit
            assert hand_spring_force(mode, s, inputs, h0, *k, *b, *p, *v) == want


def _started_controller():
    from cablehaptics.experiments.scenarios import build_session
    from cablehaptics.runtime import run_loop

    s = build_session("box_sphere", plant="lumped")
    run_loop(s.device, s.controller, duration=0.05, supervisor=s.supervisor, fused=False)
    buffers = s.controller.kernel_buffers()
    assert buffers is not None
    return s, buffers


def _fk_stage_reference(lengths, prm, state, out):
    """The forward-kinematics stage as it was: always through ``stretch_lengths``."""
    from cablehaptics.control import _kernels as K
    from cablehaptics.kinematics._kernels import FK_OK, gauss_newton_fk

    x0, y0, z0 = state[K.S_X], state[K.S_X + 1], state[K.S_X + 2]
    rho = K.stretch_lengths(lengths, prm, state)
    x, y, z, rms, iterations, status = gauss_newton_fk(
        rho, prm, K.P_ANCHORS, int(prm[K.P_M]), x0 + x0 - state[K.S_PX],
        y0 + y0 - state[K.S_PX + 1], z0 + z0 - state[K.S_PX + 2], prm[K.P_FK_TOL],
        int(prm[K.P_FK_MAX]), True, state, K.S_INV,
    )
    out[K.O_POS], out[K.O_POS + 1], out[K.O_POS + 2] = x, y, z
    out[K.O_RMS] = rms
    out[K.O_ITER] = iterations
    return K.OK if status == FK_OK else K.FK_FAILED


@pytest.mark.parametrize("compensation", [False, True])
def test_fk_stage_equals_the_stretch_kernels_lengths(compensation):
    from cablehaptics.control import _kernels as K

    _, (prm, _scene, state, out) = _started_controller()
    prm = prm.copy()
    m = int(prm[K.P_M])
    t0, u0 = K.stretch_base(m)
    assert prm[t0] == 0.0  # the defaults run without the compensation
    rng = np.random.default_rng(3)
    if compensation:
        prm[t0] = 1.0
        prm[t0 + 1] = 1.0 / 2.0e4  # 1 / EA
        prm[t0 + 5 : t0 + 5 + m] = rng.uniform(0.0, 1e-3, m)  # free-length offsets c_i
    base_lengths = state[u0 + m : u0 + 2 * m].copy()
    for _ in range(20):
        s1, s2 = state.copy(), state.copy()
        if compensation:
            s1[u0 : u0 + m] = s2[u0 : u0 + m] = rng.uniform(5.0, 60.0, m)  # estimates [N]
        lengths = base_lengths + rng.normal(scale=2e-4, size=m)
        o1, o2 = out.copy(), out.copy()
        assert K.fk_stage(lengths, prm, s1, o1) == _fk_stage_reference(lengths, prm, s2, o2)
        np.testing.assert_array_equal(o1, o2)
        np.testing.assert_array_equal(s1, s2)
        if not compensation:
            np.testing.assert_array_equal(s1[u0 + m : u0 + 2 * m], lengths)


def test_stretch_update_does_nothing_when_off():
    """The control step skips the call when the compensation is off: it must change nothing."""
    from cablehaptics.control import _kernels as K

    _, (prm, _scene, state, out) = _started_controller()
    s1, o1 = state.copy(), out.copy()
    K.stretch_update(prm, s1, o1, 1.0, -2.0, 3.0, 0.1, 0.2, 0.3, 0.01, 0.02, 0.03)
    np.testing.assert_array_equal(s1, state)
    np.testing.assert_array_equal(o1, out)


def test_compiled_kernels_divide_by_zero_as_ieee():
    """``error_model="numpy"``: a zero free length gives an infinite tension (IEEE), where the
    plain-Python twin raises; the kernels test divisors and finiteness themselves."""
    from cablehaptics._jit import plain_kernels
    from cablehaptics.simulation.cable import cable_elastic_tension

    assert cable_elastic_tension(1.0, 0.0, 2.0e4) == math.inf
    assert cable_elastic_tension(1.0, 0.5, 2.0e4) == 2.0e4 * 0.5 / 0.5
    plain = plain_kernels("cablehaptics.simulation.cable")
    with pytest.raises(ZeroDivisionError):
        plain.cable_elastic_tension(1.0, 0.0, 2.0e4)


def test_a_borrowed_view_is_the_same_memory():
    """``fused._borrow.borrowed``: reads and writes go to the caller's array, slices too."""
    import numba

    from cablehaptics.fused._borrow import borrowed

    @numba.njit(cache=False)
    def fill(a, b):
        v = borrowed(a)
        w = borrowed(b)
        tail = v[2:]
        for i in range(tail.shape[0]):
            tail[i] = 10.0 * i + w[i, 1]
        return v.shape[0], v[0]

    a = np.arange(6.0)
    b = np.arange(12.0).reshape(6, 2)
    assert fill(a, b) == (6, 0.0)
    np.testing.assert_array_equal(a, [0.0, 1.0, 1.0, 13.0, 25.0, 37.0])
