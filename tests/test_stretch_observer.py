"""The model-based tension estimate and the linearised loop of the stretch compensation
(issue 13, round 3), against independent truth: the plant's true tensions, and the closed-loop
simulation that the linear analysis must predict (stable or not, with the exact handle position
fed to the compensation)."""

import numpy as np
import pytest

from cablehaptics.control import AdmittanceController, DrumTensionObserver, linearised_loop
from cablehaptics.control import _kernels as K
from cablehaptics.control.stretch_observer import stable_share
from cablehaptics.device.spec import paper_device
from cablehaptics.environment import Plane, Scene, builtin_scene
from cablehaptics.errors import ConfigurationError
from cablehaptics.experiments.transparency import measure_felt_stiffness
from cablehaptics.kinematics import directional_stiffness, holding_tensions, structure_stiffness
from cablehaptics.simulation import HandModel, SimulatedDevice


def _k_z(spec):
    p = spec.home_position()
    weight = (spec.platform.mass + spec.sensor.handle_mass) * 9.81
    t = holding_tensions(spec.mechanism, p, (0.0, 0.0, -weight), spec.actuator.min_tension)
    return directional_stiffness(structure_stiffness(spec.mechanism, p, t,
                                                     spec.cable_stiffness_ea), (0, 0, 1))


def test_the_drum_observer_tracks_the_true_tensions_without_the_filters_bias():
    """In the press test (10 N then 30 N on a 50 kN/m floor), fed only the encoder lengths and
    the torques commanded, the observer's estimate is unbiased against the plant's true
    tensions, where the sensor-based filtered estimate is biased (the platform's inertia and the
    dead band it leaves out)."""
    spec = paper_device()
    start = spec.home_position()
    wall = Plane((0, 0, start[2] - 0.002), (0, 0, 1), stiffness=5e4, damping=50.0)
    hand = HandModel.pushing([(0, (0, 0, 0)), (0.15, (0, 0, -10)), (0.5, (0, 0, -10)),
                              (0.65, (0, 0, -30)), (1.0, (0, 0, -30))])
    device = SimulatedDevice(spec, hand=hand, start_position=start, seed=0)
    ctrl = AdmittanceController(device.spec, Scene([wall], mass=0.5, damping=4.0),
                                stretch_compensation=True)
    ctrl.reset(start)
    observer = DrumTensionObserver(device.spec)
    observer.reset(device.read_cable_lengths(), ctrl.tension_estimate)
    torques = None
    seen, filtered, truth = [], [], []
    for _ in range(1000):
        lengths = device.read_cable_lengths()
        seen.append(observer.update(lengths, torques) if torques is not None
                    else observer.tensions)
        filtered.append(ctrl.tension_estimate)
        truth.append(device.diagnostics()["tensions"])
        out = ctrl.step(lengths, device.read_cable_velocities(), device.read_force())
        device.command_torques(out.torques)
        torques = out.torques
        device.advance(1e-3)
    seen, filtered, truth = map(np.array, (seen, filtered, truth))
    assert np.ptp(truth[:, 3]) > 25.0  # the tensions really swing
    err = seen - truth
    assert np.abs(err.mean(axis=0)).max() < 0.2
    assert np.sqrt((err**2).mean(axis=0)).max() < 1.2
    assert np.abs((filtered - truth).mean(axis=0)).max() > 1.0


def test_the_observer_gain_is_the_steady_state_kalman_gain():
    """The gain solves the Riccati equation: one more predict-correct cycle of the covariance
    leaves it unchanged (a fixed point), checked by iterating the filter's recursion."""
    spec = paper_device()
    obs = DrumTensionObserver(spec, tension_rate=500.0)
    k1 = obs.gain
    a, dt = obs._a, 1e-3
    g = np.array([dt**2 / (2 * obs._mr), dt / obs._mr, 1.0])
    q = 500.0**2 * dt * np.outer(g, g)
    count = 2 * np.pi * spec.reel.radius / spec.reel.encoder_counts_per_turn
    r = count**2 / 12
    p = np.eye(3)
    for _ in range(20000):
        pm = a @ p @ a.T + q
        k = pm[:, 0] / (pm[0, 0] + r)
        p = pm - np.outer(k, pm[0])
    np.testing.assert_allclose(k1, k, rtol=1e-6)
    with pytest.raises(ConfigurationError, match="tension_rate"):
        DrumTensionObserver(spec, tension_rate=0.0)


def test_exact_compensation_is_stable_below_the_structure_stiffness_only_as_predicted():
    """The prediction of the linearised loop, tested in the lumped simulation with the plant's
    TRUE tensions fed to the compensation (what a perfect observer would give): a 10 kN/m wall
    (below K_z, 24 kN/m) stable and felt as asked, a 20 kN/m wall unstable, in both."""
    spec = paper_device()
    assert linearised_loop(spec, 1.0e4, estimate="truth").stable
    assert not linearised_loop(spec, 2.0e4, estimate="truth").stable
    low = measure_felt_stiffness(1.0e4, tension_source="truth")
    high = measure_felt_stiffness(2.0e4, tension_source="truth")
    assert low.stable and low.ratio > 0.97
    assert not high.stable and high.min_energy < -0.1


def test_no_share_of_exact_compensation_is_stable_and_felt_much_stiffer_than_the_structure():
    """The bound: for each wall, the largest share of the exact stretch the linearised press
    allows leaves the wall in series with the rest of the compliance; that is never felt much
    stiffer than K_z, so 0.9 of 100 kN/m (90 kN/m) is out of reach of any estimate."""
    spec = paper_device()
    k_z = _k_z(spec)
    assert 2.0e4 < k_z < 3.0e4
    for k_w in (2.0e4, 5.0e4, 1.0e5):
        s = stable_share(spec, k_w, estimate="truth", steps=25)
        felt = 1.0 / (1.0 / k_w + (1.0 - s) / k_z)
        assert felt < 1.1 * k_z
    # without compensation the analysis finds the default loop stable up to 100 kN/m
    assert linearised_loop(spec, 1.0e5, estimate="none").stable
    assert not linearised_loop(spec, 1.0e5, estimate="filter", hand="impedance").stable


def test_bad_inputs_are_refused():
    spec = paper_device()
    ctrl = AdmittanceController(spec, builtin_scene("free"), stretch_compensation=True)
    with pytest.raises(ConfigurationError, match="tension_estimate"):
        ctrl.tension_estimate = [1.0, 2.0]
    with pytest.raises(ConfigurationError, match="tension_estimate"):
        ctrl.tension_estimate = [1.0, 2.0, float("nan"), 3.0]
    ctrl.tension_estimate = [10.0, 20.0, 30.0, 40.0]
    np.testing.assert_array_equal(ctrl.tension_estimate, [10.0, 20.0, 30.0, 40.0])
    with pytest.raises(ConfigurationError, match="tension_source"):
        measure_felt_stiffness(1e4, tension_source="oracle")
    with pytest.raises(ConfigurationError, match="estimate"):
        linearised_loop(spec, 1e4, estimate="kalman")
    with pytest.raises(ConfigurationError, match="hand"):
        linearised_loop(spec, 1e4, hand="soft")


def test_the_two_stage_filter_is_two_first_order_low_passes_in_cascade():
    """The kernel against scipy's lfilter of the same two first-order stages: a no-force share
    t*_0 (low-passed at its own rate) plus the user's share t* - t*_0 through both stages."""
    from scipy.signal import lfilter

    from cablehaptics.control._observer_kernels import cascade_update

    m, n = 2, 400
    alpha, gamma = 0.03, 0.06
    rng = np.random.default_rng(5)
    base = np.cumsum(rng.normal(size=(n, m)), axis=0)  # t*_0, every period
    target = base + 10.0 * (np.arange(n)[:, None] > 50) + rng.normal(size=(n, m))
    e0, c0, g0 = 0, m, 5 * m  # the estimates, the filter's 4 m floats, the targets
    state = np.zeros(g0 + m)
    state[c0 + 3 * m : c0 + 4 * m] = base[0]
    seen = []
    for k in range(n):
        state[c0 + 2 * m : c0 + 3 * m] = base[k]
        state[g0 : g0 + m] = target[k]
        cascade_update(state, e0, c0, g0, m, alpha, alpha, 2.0, gamma)
        seen.append(state[e0 : e0 + m].copy())
    seen = np.array(seen)
    # truth, y[k] = y[k-1] + a (x[k] - y[k-1]) as lfilter: the no-force share low-passed, the
    # rest through a first stage and (one period later) a second
    slow = lfilter([gamma], [1.0, gamma - 1.0], base, axis=0,
                   zi=((1.0 - gamma) * base[0])[None, :])[0]
    first = lfilter([alpha], [1.0, alpha - 1.0], target - slow, axis=0)
    user = lfilter([alpha], [1.0, alpha - 1.0], np.vstack([np.zeros((1, m)), first[:-1]]),
                   axis=0)
    np.testing.assert_allclose(seen, slow + user, atol=1e-9)
    # one stage is the round-2 filter: t <- t + beta (t* - t)
    state[:] = 0.0
    state[g0 : g0 + m] = 1.0
    cascade_update(state, e0, c0, g0, m, alpha, 0.5, 1.0, gamma)
    np.testing.assert_allclose(state[e0 : e0 + m], 0.5)


@pytest.mark.parametrize("stiffness, damping, least", [(1.0e5, 50.0, 0.9), (2.0e5, 20.0, 0.8)])
def test_the_two_stages_strike_passively_and_are_felt_as_stiff_as_asked(stiffness, damping, least):
    """The Z-width map's cell with the compensation on (its default filter, two 5 Hz stages):
    the strike stable and passive (passivity observer on the true port), the press felt as
    asked."""
    from cablehaptics.experiments.stability import _strike

    run = _strike({"plant": "lumped", "stiffness": stiffness, "damping": damping, "mass": 0.5,
                   "duration": 1.5, "window": 0.25, "seed": 0, "energy_tolerance": 0.01,
                   "oscillation_tolerance": 2e-5, "model_damping": 4.0,
                   "controller_options": {"stretch_compensation": True}})
    assert run["reason"] == "stable", run
    assert run["felt_stable"] and run["felt_ratio"] >= least
    # passive by the map's criterion: no more back than 10 mJ plus the model's kinetic energy
    assert run["min_energy"] >= -(0.01 + run["energy_allowance"])


def test_the_linearised_loop_predicts_which_filter_the_strike_tolerates():
    """The prediction that chose the default, against the simulation's verdicts (the test above
    and tests/test_stretch_compensation.py): one 10 Hz stage unstable in the strike at
    100 kN/m, two 5 Hz stages stable in the strike and the press."""
    spec = paper_device()
    assert not linearised_loop(spec, 1.0e5, estimate="filter", filter_hz=10.0,
                               hand="impedance").stable
    for hand in ("force", "impedance"):
        assert linearised_loop(spec, 1.0e5, estimate="filter", filter_hz=5.0, filter_order=2,
                               hand=hand).stable


def test_fused_and_per_period_paths_agree_bit_for_bit_with_two_stages():
    from cablehaptics.experiments.recording import record_closed_loop
    from cablehaptics.experiments.scenarios import build_session

    start = paper_device().home_position()
    runs = []
    for fused in (None, False):
        wall = Plane((0, 0, float(start[2]) - 0.02), (0, 0, 1), stiffness=1e5, damping=50.0)
        hand = HandModel.following([(0.0, (0, 0, 0)), (0.1, (0, 0, 0)), (0.4, (0, 0, -0.05))],
                                   relative=True)
        rig = build_session(Scene([wall], mass=0.5, damping=4.0), hand=hand,
                            start_position=start,
                            controller_options={"stretch_compensation": True})
        assert rig.controller.stretch_filter_order == 2
        runs.append(record_closed_loop(rig.device, rig.controller, 0.5, dt=1e-3, fused=fused))
    for name in ("position", "true_position", "torques", "tensions"):
        np.testing.assert_array_equal(getattr(runs[0], name), getattr(runs[1], name),
                                      err_msg=name)


@pytest.mark.parametrize("command", [["run", "--scene", "free"], ["demo", "--out", "x"],
                                     ["experiment", "bounce", "--out", "x"]])
def test_the_commands_take_the_compensation_flag_both_ways(command):
    from cablehaptics.cli.main import build_parser

    parser = build_parser()
    assert parser.parse_args(command).stretch_compensation is None  # the controller's default
    assert parser.parse_args([*command, "--no-stretch-compensation"]).stretch_compensation is False
    assert parser.parse_args([*command, "--stretch-compensation"]).stretch_compensation is True


def test_the_observer_refuses_bad_start_values():
    obs = DrumTensionObserver(paper_device())
    with pytest.raises(ConfigurationError, match="lengths"):
        obs.reset([1.0, 1.0], [10.0] * 4)
    with pytest.raises(ConfigurationError, match="tensions"):
        obs.reset([1.0] * 4, [10.0, float("nan"), 10.0, 10.0])


def test_one_non_finite_length_does_not_stop_the_compensated_controller():
    """A failed forward kinematics leaves a non-finite J in the scratch; the compensation's
    range-space correction must not carry it into the next good step (before the fix every
    later step failed too)."""
    from cablehaptics.errors import KinematicsError

    spec = paper_device()
    ctrl = AdmittanceController(spec, builtin_scene("free"), stretch_compensation=True)
    lengths = list(spec.initial_lengths)
    for _ in range(3):
        ctrl.step(lengths, [0.0] * 4, (0.0, 0.0, -5.0))
    with pytest.raises(KinematicsError):
        ctrl.step([float("nan"), *lengths[1:]], [0.0] * 4, (0.0, 0.0, -5.0))
    out = ctrl.step(lengths, [0.0] * 4, (0.0, 0.0, -5.0))
    assert np.all(np.isfinite(out.position))
    assert np.linalg.norm(np.array(out.position) - spec.home_position()) < 1e-3


@pytest.mark.parametrize("zeta", [0.35, 0.5, 0.7])
def test_the_damped_two_stage_filter_is_the_second_order_low_pass_it_names(zeta):
    """The kernel with ``stretch_filter_damping`` zeta < 1 (the controller's coefficients)
    against scipy's zero-order-hold discretisation of the continuous filter
    w_n^2 / (s^2 + 2 zeta w_n s + w_n^2), and against its analytic step and ramp: the overshoot
    exp(-pi zeta / sqrt(1 - zeta^2)), the peak time pi / (w_n sqrt(1 - zeta^2)), a ramp's steady
    lag 2 zeta / w_n. zeta = 1 is the cascade (the
    test above)."""
    from scipy.signal import cont2discrete, dlsim

    from cablehaptics.control._observer_kernels import cascade_update

    spec = paper_device()
    ctrl = AdmittanceController(spec, builtin_scene("free"), stretch_compensation=True,
                                stretch_filter_damping=zeta)
    t0 = K.stretch_base(4)[0]
    alpha = ctrl._prm[t0 + 2]
    coeffs = [ctrl._prm[t0 + 11 + 4 + i] for i in range(5)]
    assert coeffs[0] == 1.0
    dt, w_n = 1e-3, 2.0 * np.pi * ctrl._stretch_hz

    def response(signal):
        state = np.zeros(6)  # m = 1: the estimate, the filter's 4 floats, the target
        out = []
        for x in signal:
            state[5] = x  # the target; the no-force share t*_0 stays 0
            cascade_update(state, 0, 1, 5, 1, alpha, alpha, 2.0, 1.0, *coeffs)
            out.append(state[0])
        return np.array(out)

    n = 3000
    rng = np.random.default_rng(2)
    noise = np.cumsum(rng.normal(size=n))
    # a second-order low-pass as the two coupled first-order stages, ZOH-discretised by scipy
    a = np.array([[-2.0 * zeta * w_n, -w_n**2], [1.0, 0.0]])
    b = np.array([[w_n**2], [0.0]])
    ad, bd, cd, dd, _ = cont2discrete((a, b, np.array([[0.0, 1.0]]), np.zeros((1, 1))), dt,
                                      method="zoh")
    truth = dlsim((ad, bd, cd, dd, dt), noise, x0=np.zeros(2))[1][:, 0]
    np.testing.assert_allclose(response(noise)[:-1], truth[1:], atol=1e-8 * np.abs(noise).max())
    step = response(np.ones(n))
    wd = w_n * np.sqrt(1.0 - zeta**2)
    assert step.max() - 1.0 == pytest.approx(np.exp(-np.pi * zeta / np.sqrt(1 - zeta**2)),
                                             abs=0.002)
    assert (np.argmax(step) + 1) * dt == pytest.approx(np.pi / wd, abs=1.5 * dt)
    assert step[-1] == pytest.approx(1.0, abs=1e-3)
    t = np.arange(n) * dt
    # the estimate is the end of the period (t + dt) of a sample held over it (lag dt / 2)
    assert t[-1] - response(t)[-1] == pytest.approx(2.0 * zeta / w_n - 0.5 * dt, rel=0.002)


def test_the_damped_filter_is_refused_out_of_range():
    spec = paper_device()
    for bad in (0.0, 1.5, -0.2, float("nan"), "half"):
        with pytest.raises(ConfigurationError, match="stretch_filter_damping"):
            AdmittanceController(spec, builtin_scene("free"), stretch_compensation=True,
                                 stretch_filter_damping=bad)
