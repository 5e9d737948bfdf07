"""Tests of the hand model: impedance step response, scripts, TOML scripts."""

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

import cablehaptics as ch
from cablehaptics.errors import ConfigurationError
from cablehaptics.simulation import HandModel, SimulatedDevice, WaypointScript, load_hand_script
from cablehaptics.simulation.hand import waypoint_table, waypoint_target


def _msd_step(t, step, mass, k, b):
    """Analytic response of m x'' + b x' + k x = k step from rest (underdamped)."""
    wn = math.sqrt(k / mass)
    zeta = b / (2 * math.sqrt(k * mass))
    wd = wn * math.sqrt(1 - zeta * zeta)
    decay = math.exp(-zeta * wn * t)
    return step * (1 - decay * (math.cos(wd * t) + zeta * wn / wd * math.sin(wd * t)))


def test_hand_step_response_is_the_mass_spring_damper():
    """A free platform (cables cut, no gravity) gripped by the hand: the hand's mass, the platform
    and the handle move as one mass-spring-damper towards the target."""
    spec = ch.paper_device()
    step = np.array([0.05, -0.03, 0.02])
    hand = HandModel.following(lambda t: tuple(step), relative=True, stiffness=300, damping=10)
    dev = SimulatedDevice(spec, hand=hand, gravity=False)
    for i in range(4):
        dev.schedule_fault("cable_slack", 0.0, cable=i)
    mass = spec.platform.mass + spec.sensor.handle_mass + hand.mass
    p0 = spec.home_position()
    worst = 0.0
    for _ in range(600):
        dev.advance(1e-3)
        t = dev.time()
        x = np.array(dev.diagnostics()["true_position"]) - p0
        expected = np.array([_msd_step(t, s, mass, 300.0, 10.0) for s in step])
        worst = max(worst, float(np.max(np.abs(x - expected))))
    assert worst < 1e-4  # first-order integrator at 10 kHz: O(omega dt) of the 5 cm step
    # the hand's force on the handle is K (x_t - p) - B v - m_hand a, with p and v at the start
    # of the last physics step (symplectic Euler: p1 = p0 + dt v1, v1 = v0 + dt a)
    d = dev.diagnostics()
    dt = 1e-4
    a = np.array(d["true_acceleration"])
    v1 = np.array(d["true_velocity"])
    p_start = np.array(d["true_position"]) - dt * v1
    v_start = v1 - dt * a
    f = 300 * (step + p0 - p_start) - 10 * v_start - hand.mass * a
    assert np.allclose(d["hand_force"], f, atol=1e-9)


def test_anisotropic_impedance_and_force_at_rest():
    hand = HandModel.following(lambda t: (1.0, 2.0, 3.0), stiffness=(100, 200, 300), damping=5)
    f = hand.force(0.0, (0.9, 2.1, 3.0), (0.1, 0.0, 0.0))
    assert f == pytest.approx((100 * 0.1 - 5 * 0.1, 200 * -0.1, 0.0))


def test_waypoints_linear_and_smooth():
    lin = WaypointScript([0.0, 1.0, 3.0], [(0, 0, 0), (1, 0, 0), (1, 2, 0)], "linear")
    assert lin(0.5) == pytest.approx((0.5, 0, 0))
    assert lin(2.0) == pytest.approx((1, 1, 0))
    assert lin(-1.0) == (0, 0, 0) and lin(9.0) == pytest.approx((1, 2, 0))
    smooth = WaypointScript([0.0, 1.0], [(0, 0, 0), (1, 0, 0)], "smooth")
    assert smooth(0.5) == pytest.approx((0.5, 0, 0))
    assert smooth.rate(0.0) == pytest.approx((0, 0, 0)) and smooth.rate(1.0)[0] == pytest.approx(0)
    # the rate is the derivative (central differences)
    for script in (lin, smooth):
        for t in (0.3, 0.77, 2.2):
            h = 1e-6
            fd = (np.array(script(t + h)) - np.array(script(t - h))) / (2 * h)
            assert np.allclose(script.rate(t), fd, atol=1e-6)


def test_waypoint_validation():
    with pytest.raises(ConfigurationError, match=r"waypoints\[1\].t"):
        WaypointScript([0.0, 0.0], [(0, 0, 0), (1, 0, 0)])
    with pytest.raises(ConfigurationError, match="interpolation"):
        WaypointScript([0.0], [(0, 0, 0)], "cubic")
    with pytest.raises(ConfigurationError, match=r"hand\.stiffness"):
        HandModel.following(lambda t: (0, 0, 0), stiffness=-1.0)
    with pytest.raises(ConfigurationError, match=r"hand\.mode"):
        HandModel(lambda t: (0, 0, 0), mode="push")


def test_load_hand_script_round_trip(tmp_path):
    path = tmp_path / "hand.toml"
    path.write_text(
        'mode = "position"\nrelative = true\ninterpolation = "linear"\nstiffness = 250.0\n'
        "[[waypoints]]\nt = 0.0\nposition = [0.0, 0.0, 0.0]\n"
        "[[waypoints]]\nt = 2.0\nposition = [0.2, 0.0, -0.1]\n"
    )
    hand = load_hand_script(path)
    assert hand.stiffness == (250.0, 250.0, 250.0) and hand.relative
    bound = hand.bound((1.0, 1.0, 1.0))
    assert bound.target(1.0) == pytest.approx((1.1, 1.0, 0.95))
    assert bound.target_rate(1.0) == pytest.approx((0.1, 0.0, -0.05))


@pytest.mark.parametrize(
    ("text", "field"),
    [
        ('mode = "wave"\n[[waypoints]]\nt = 0.0\nposition = [0, 0, 0]\n', "mode"),
        ("[[waypoints]]\nt = 0.0\nposition = [0, 0]\n", r"waypoints\[0\].position"),
        ("[[waypoints]]\nt = 1.0\nposition = [0, 0, 0]\n[[waypoints]]\nt = 0.5\n"
         "position = [0, 0, 0]\n", r"waypoints\[1\].t"),
        ("stiffnes = 3.0\n[[waypoints]]\nt = 0.0\nposition = [0, 0, 0]\n", "stiffnes"),
        ("mass = -1.0\n[[waypoints]]\nt = 0.0\nposition = [0, 0, 0]\n", "mass"),
        ('mode = "force"\n[[waypoints]]\nt = 0.0\nposition = [0, 0, 0]\n', "force"),
        ("relative = 1\n[[waypoints]]\nt = 0.0\nposition = [0, 0, 0]\n", "relative"),
        ("mode = \"position\"\n", "waypoints"),
    ],
)
def test_load_hand_script_names_the_bad_field(tmp_path, text, field):
    path = tmp_path / "bad.toml"
    path.write_text(text)
    with pytest.raises(ConfigurationError, match=field):
        load_hand_script(path)


def test_force_script_from_toml_drives_the_device(tmp_path):
    path = tmp_path / "push.toml"
    path.write_text('mode = "force"\n[[waypoints]]\nt = 0.0\nforce = [0.0, 0.0, 4.0]\n')
    dev = SimulatedDevice(ch.paper_device(), hand=path, gravity=False)
    for _ in range(20):
        dev.advance(1e-3)
    assert dev.diagnostics()["hand_force"] == pytest.approx((0.0, 0.0, 4.0))


@settings(max_examples=40, deadline=None)
@given(
    gaps=st.lists(st.floats(0.01, 2.0), min_size=0, max_size=6),
    queries=st.lists(st.floats(-1.0, 12.0), min_size=1, max_size=40),
    linear=st.booleans(),
    data=st.data(),
)
def test_cached_segment_gives_the_values_of_a_fresh_search(gaps, queries, linear, data):
    """The waypoint script caches its current segment; in any order of calls (forward sweeps,
    jumps back, the ends and the waypoint times themselves) it answers exactly as a fresh
    script searching from scratch, and ``evaluate`` is ``(*script(t), *script.rate(t))``."""
    times = np.concatenate([[0.5], 0.5 + np.cumsum(gaps)]).tolist()
    values = [(float(i), -2.0 * i, 0.5 * i * i) for i in range(len(times))]
    kind = "linear" if linear else "smooth"
    cached = WaypointScript(times, values, kind)
    sweep = sorted(queries) + queries + times + data.draw(st.permutations(times))
    # and the kernel's copy (numba, or the same function in Python) on the table of a hand
    hand = HandModel.following(cached, relative=True).bound((0.3, -0.2, 0.1))
    table = np.array([0.0, *waypoint_table(hand), 0.0, 0.0, 0.0, 0.0, 0.0, 0.0])
    out = len(table) - 6
    for t in sweep:
        fresh = WaypointScript(times, values, kind)
        both = cached.evaluate(t)
        assert both == (*fresh(t), *fresh.rate(t))
        assert both == (*cached(t), *cached.rate(t))
        waypoint_target(table, 1, t, out)
        assert tuple(table[out:].tolist()) == hand.target_and_rate(t)


def test_hand_target_and_rate_is_target_then_rate():
    hand = HandModel.following(
        [(0.0, (0, 0, 0)), (0.4, (0.1, 0.0, -0.05)), (1.0, (0.0, 0.1, 0.0))], relative=True
    ).bound((0.5, 0.6, 0.7))
    push = HandModel.pushing([(0.0, (0, 0, 0)), (1.0, (2.0, -1.0, 3.0))])
    curve = HandModel.following(lambda t: (math.sin(t), math.cos(t), t * t))
    for t in (-0.1, 0.0, 0.2, 0.4, 0.77, 1.0, 3.0):
        assert hand.target_and_rate(t) == hand.target(t) + hand.target_rate(t)
        assert push.target_and_rate(t) == (*push.target(t), 0.0, 0.0, 0.0)
        assert curve.target_and_rate(t) == curve.target(t) + curve.target_rate(t)
    rate = curve.target_and_rate(0.3)[3:]
    assert rate == pytest.approx((math.cos(0.3), -math.sin(0.3), 0.6), abs=1e-8)
