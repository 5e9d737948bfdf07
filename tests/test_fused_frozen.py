"""The supervisor's ``encoder_frozen`` count kept by the fused kernel: the same floats, events
and stops as the period-by-period loop (the reference), while the count starts, resets and
fires."""

import numpy as np
import pytest

from cablehaptics.experiments.scenarios import build_session
from cablehaptics.runtime import run_loop
from cablehaptics.simulation import HAVE_NUMBA

pytestmark = pytest.mark.skipif(not HAVE_NUMBA, reason="the fused path needs numba")

_TIMING = ("wall_time", "compute_time", "lateness")


def _run(plant, fused, duration, **supervisor_options):
    s = build_session("box_sphere", plant=plant, supervisor_options=supervisor_options)
    res = run_loop(s.device, s.controller, duration=duration, supervisor=s.supervisor,
                   fused=fused)
    return res, s.supervisor


def _assert_same(a, b):
    ta = np.column_stack([a.log[c] for c in a.log.columns if c not in _TIMING])
    tb = np.column_stack([b.log[c] for c in b.log.columns if c not in _TIMING])
    assert ta.shape == tb.shape
    np.testing.assert_array_equal(ta, tb)  # bit-identical, NaN where NaN
    assert a.n_steps == b.n_steps and a.stopped_by == b.stopped_by
    assert a.supervisor_mode == b.supervisor_mode
    assert a.events == b.events  # the same events, steps, times and details


def _count_steps(log, m, follow_speed):
    """From a log alone: per period k >= 1, per cable, whether the supervisor's count moves
    (the length read in k equals the one read in k - 1 while period k - 1 asked that cable to
    wind in faster than ``follow_speed``) -> (counted, started, reset) boolean arrays
    (periods x cables), replaying the count's rule on the logged columns."""
    lengths = np.column_stack([log[f"length_{i + 1}"] for i in range(m)])
    desired = np.column_stack([log[f"cable_velocity_desired_{i + 1}"] for i in range(m)])
    same = lengths[1:] == lengths[:-1]
    counted = same & (desired[:-1] < -follow_speed)
    counts = np.zeros(m, dtype=int)
    started = np.zeros_like(counted)
    reset = np.zeros_like(counted)
    for k in range(len(counted)):
        started[k] = counted[k] & (counts == 0)
        reset[k] = ~same[k] & (counts > 0)
        counts = np.where(~same[k], 0, counts + counted[k])
    return counted, started, reset


@pytest.mark.parametrize("plant", ["lumped", "rigid"])
def test_a_count_that_starts_and_resets_stays_fused(plant):
    ref, sup = _run(plant, False, 5.0)
    fused, _ = _run(plant, None, 5.0)
    _assert_same(ref, fused)
    assert ref.stopped_by is None and not ref.events
    _, started, reset = _count_steps(ref.log, sup.n_cables, sup.follow_speed)
    assert started.sum() >= 2 and reset.sum() >= 2  # the demo does start and reset counts
    # only the run's first period is left to the reference code: the count is the kernel's
    assert fused.path == "fused" and fused.fused_periods == fused.n_steps - 1


@pytest.mark.parametrize("plant", ["lumped", "rigid"])
def test_a_count_that_fires_stops_the_same_way(plant):
    # two counted periods fire the check: the demo's own stand-stills then stop the loop
    ref, sup = _run(plant, False, 5.0, follow_steps=2)
    fused, _ = _run(plant, None, 5.0, follow_steps=2)
    _assert_same(ref, fused)
    assert ref.stopped_by == "encoder_frozen"
    first = ref.events[0]
    assert first["name"] == "encoder_frozen" and first["detail"]["periods"] == 2
    # the firing period is the second counted period of that cable in the log (an event in
    # the input checks is stamped with the previous step)
    counted, started, _ = _count_steps(ref.log, sup.n_cables, sup.follow_speed)
    cable = first["detail"]["cable"]
    k_fire = first["step"] + 1
    starts = np.flatnonzero(started[:, cable]) + 1  # period indices in the log
    k_start = int(starts[starts < k_fire][-1])
    assert k_fire == k_start + 1 and counted[k_start - 1, cable] and counted[k_fire - 1, cable]
    # the count started in a fused period, the check fired in the next (the reference's): the
    # stop ramp starts from the torques the kernel handed over (sent before the count started)
    assert fused.fused_periods >= k_start
    sent = np.column_stack([ref.log[f"torque_command_{i + 1}"] for i in range(sup.n_cables)])
    n = sup.ramp_steps
    np.testing.assert_allclose(sent[k_fire], sent[k_start - 1] * (1 - 1 / n), rtol=1e-12,
                               atol=0)


@pytest.mark.parametrize(
    ("options", "stop"),
    [({"follow_steps": 3}, None),  # counts reach two and reset: nothing fires
     ({"follow_steps": 50, "follow_distance": 1.0e-4}, "encoder_frozen"),  # one fast period
     # a sum over several counted periods, carried across kernel calls, fires
     ({"follow_steps": 50, "follow_distance": 4.0e-5, "follow_speed": 0.01}, "encoder_frozen")],
)
def test_other_limits_of_the_count_give_the_same_run(options, stop):
    ref, _ = _run("lumped", False, 5.0, **options)
    fused, _ = _run("lumped", None, 5.0, **options)
    _assert_same(ref, fused)
    assert ref.stopped_by == stop
    if stop is None:
        assert fused.fused_periods == fused.n_steps - 1
    else:
        first = ref.events[0]
        assert first["name"] == stop and fused.fused_periods >= first["step"]
