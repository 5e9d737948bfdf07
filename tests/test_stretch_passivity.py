"""The stretch compensation's passivity observer and energy guard (issue 13, item 2), against
independent truth: the true port energy from the plant's true handle velocity, the series formula
of the residual compliance, and the fused path's bit-identical logs."""

import numpy as np
import pytest

from cablehaptics.control import AdmittanceController
from cablehaptics.device.spec import paper_device
from cablehaptics.environment import Plane, Scene, builtin_scene
from cablehaptics.errors import ConfigurationError
from cablehaptics.experiments.metrics import port_energy
from cablehaptics.experiments.recording import record_closed_loop
from cablehaptics.experiments.scenarios import build_session
from cablehaptics.experiments.transparency import measure_felt_stiffness
from cablehaptics.kinematics import directional_stiffness, holding_tensions, structure_stiffness
from cablehaptics.simulation import HandModel

# the round-2 guard and filter (one first-order stage at 10 Hz), which these tests document
GUARDED = {"stretch_compensation": True, "stretch_guard": True, "stretch_filter_hz": 10.0,
           "stretch_filter_order": 1}
UNGUARDED = {"stretch_compensation": True, "stretch_filter_hz": 10.0, "stretch_filter_order": 1}


def _strike(options, stiffness=1.0e5, damping=50.0, duration=0.6, fused=None, observe=False):
    """The Z-width map's strike (impedance hand at ~0.25 m/s into a wall 2 cm below home)."""
    start = paper_device().home_position()
    wall_z = float(start[2]) - 0.02
    wall = Plane((0, 0, wall_z), (0, 0, 1), stiffness=stiffness, damping=damping)
    hand = HandModel.following([(0.0, (0, 0, 0)), (0.1, (0, 0, 0)), (0.4, (0, 0, -0.05))],
                               relative=True)
    rig = build_session(Scene([wall], mass=0.5, damping=4.0), hand=hand, start_position=start,
                        controller_options=options)
    observed = []

    def stop(t, out):
        observed.append(rig.controller.observed_energy)
        return False

    rec = record_closed_loop(rig.device, rig.controller, duration, dt=1e-3, fused=fused,
                             stop=stop if observe else None)
    return rec, np.array(observed)


def _wall_energy(rec):
    """Least true port energy from the first contact on [J] (the Z-width map's observer)."""
    energy = port_energy(rec.time, rec.hand_force, rec.true_velocity)
    c = int(np.nonzero(rec.in_contact)[0][0])
    return float((energy[c:] - energy[c]).min())


def test_observer_follows_the_true_port_energy_and_sees_the_lag_forward_kinematics_hides():
    rec, observed = _strike(GUARDED, stiffness=1.0e5, damping=100.0, observe=True, fused=False)
    contacts = np.nonzero(np.diff(rec.in_contact.astype(int)) == 1)[0] + 1
    first = int(contacts[0])
    # the first contact until the next onset (the observer is re-referenced at each onset)
    end = int(contacts[1]) if contacts.size > 1 else len(rec)
    span = slice(first, end)
    # truth: the sensor force on the plant's TRUE handle velocity (central differences)
    truth = port_energy(rec.time, rec.sensor_force, rec.true_velocity)[span]
    truth = truth - truth[0]
    seen = observed[span] - observed[first]
    scale = np.abs(truth).max()
    assert scale > 0.03  # a real exchange: tens of mJ in and back out
    assert np.abs(seen - truth).max() < 0.2 * scale + 2e-3
    # forward kinematics' position (the filtered estimate) misses the energy given back
    fk = port_energy(rec.time, rec.sensor_force, np.gradient(rec.position, 1e-3, axis=0))[span]
    fk = fk - fk[0]
    assert np.abs(fk - truth).max() > 2 * np.abs(seen - truth).max()
    # the strike gives energy back, and the observer says so
    assert truth.min() < -0.01 and seen.min() < -0.01


def test_the_observer_is_zero_after_a_reset_and_without_compensation():
    spec = paper_device()
    ctrl = AdmittanceController(spec, builtin_scene("free"), **GUARDED)
    assert ctrl.stretch_guard and ctrl.observed_energy == 0.0
    lengths = list(spec.initial_lengths)
    for k in range(5):
        ctrl.step(lengths, [0.0] * 4, (0.0, 0.0, -10.0 * k))
    ctrl.reset(spec.home_position())
    assert ctrl.observed_energy == 0.0
    off = AdmittanceController(spec, builtin_scene("free"))
    off.step(lengths, [0.0] * 4, (0.0, 0.0, -10.0))
    assert off.observed_energy == 0.0 and not off.stretch_guard
    with pytest.raises(ConfigurationError, match="stretch_guard"):
        AdmittanceController(spec, builtin_scene("free"), stretch_guard=1)
    with pytest.raises(ConfigurationError, match="stretch_guard_tolerance"):
        AdmittanceController(spec, builtin_scene("free"), stretch_guard_tolerance=-1.0)


@pytest.mark.parametrize("stiffness", [5.0e4, 1.0e5])
def test_a_steady_press_keeps_the_static_felt_stiffness_of_the_series_formula(stiffness):
    """No power flows in a held press, so the guard leaves the estimate to settle: the felt
    stiffness is the wall in series with the residual compliance (1 - EA / EA_c) / K_z that the
    2 % EA margin leaves."""
    spec = paper_device()
    p = spec.home_position()
    weight = (spec.platform.mass + spec.sensor.handle_mass) * 9.81
    t = holding_tensions(spec.mechanism, p, (0.0, 0.0, -weight), spec.actuator.min_tension)
    k_z = directional_stiffness(structure_stiffness(spec.mechanism, p, t,
                                                    spec.cable_stiffness_ea), (0, 0, 1))
    ea_c = AdmittanceController(spec, builtin_scene("free"), **GUARDED).stretch_ea
    residual = (1.0 - spec.cable_stiffness_ea / ea_c) / k_z
    expected = 1.0 / (1.0 / stiffness + residual) / stiffness
    guarded = measure_felt_stiffness(stiffness, controller_options=GUARDED)
    free = measure_felt_stiffness(stiffness, controller_options=UNGUARDED)
    assert guarded.stable and guarded.min_energy >= -0.01
    assert guarded.ratio == pytest.approx(expected, abs=0.03)
    assert guarded.ratio == pytest.approx(free.ratio, abs=0.01)


def test_the_guard_cuts_the_energy_a_strike_gives_back():
    """Measured, not the target: the guard cuts the energy the compensated device gives back in
    the strike by more than 5 x, but it stays above the 10 mJ tolerance (docs/transparency.md);
    without the compensation the strike is passive."""
    guarded = _wall_energy(_strike(GUARDED, duration=1.0)[0])
    unguarded = _wall_energy(_strike(UNGUARDED, duration=1.0)[0])
    off = _wall_energy(_strike({"stretch_compensation": False}, duration=1.0)[0])
    assert unguarded < -0.3
    assert guarded > unguarded / 5.0
    assert off > -0.01


def test_fused_and_per_period_paths_agree_bit_for_bit_with_the_guard():
    a, _ = _strike(GUARDED, duration=0.5)
    b, _ = _strike(GUARDED, duration=0.5, fused=False)
    for name in ("position", "true_position", "model_velocity", "sensor_force", "torques",
                 "tensions", "hand_force"):
        np.testing.assert_array_equal(getattr(a, name), getattr(b, name), err_msg=name)


@pytest.mark.parametrize("order, zeta", [(2, 1.0), (1, 1.0), (2, 0.5)])
def test_lag_damping_is_the_quadrature_part_the_filter_lag_gives_the_wall(order, zeta):
    """The kernel's c_l against its formula evaluated independently: numpy's structure
    stiffness (taut cables: the elastic term) for C_n, scipy's frequency response of the
    continuous filter for H, times the period's delay; scaled by the user's share of the wall's
    force; zero without a push, out of contact and with the option off."""
    from scipy.signal import freqs

    from cablehaptics.control import _kernels as K

    spec = paper_device()
    opts = {"stretch_compensation": True, "stretch_filter_order": order,
            "stretch_filter_damping": zeta}
    ctrl = AdmittanceController(spec, builtin_scene("free"), **opts)
    prm = np.asarray(ctrl._prm).copy()
    p = spec.home_position() + np.array([0.02, -0.01, 0.03])
    k_s = structure_stiffness(spec.mechanism, p, np.full(4, 1e-9), ctrl.stretch_ea,
                              geometric=False)
    n = np.array([0.3, -0.2, 0.9])
    n /= np.linalg.norm(n)
    c_n = n @ np.linalg.solve(k_s, n)
    tau = 1.0 / (2.0 * np.pi * 5.0)
    den = [tau**2, 2.0 * zeta * tau, 1.0] if order == 2 else [tau, 1.0]
    for k_w, m_p in [(1.0e4, 0.5), (2.0e4, 2.0), (5.0e4, 2.0), (2.0e5, 0.5)]:
        prm[K.P_MASS] = m_p
        depth = 2e-3
        f_c = k_w * depth * n
        w = np.sqrt(k_w / m_p)
        h = freqs([1.0], den, worN=[w])[1][0] * np.exp(-1j * w * 1e-3)
        expected = max(0.0, -k_w**2 * c_n * h.imag / w)
        push = -(k_w * depth + 2.0) * n  # the user carries the whole wall force (+ dead band)
        got = K.lag_damping(prm, *p, *f_c, depth, 1.0, *push)
        assert got == pytest.approx(expected, rel=1e-9, abs=1e-12)
        half = -(0.5 * k_w * depth + 2.0) * n
        assert K.lag_damping(prm, *p, *f_c, depth, 1.0, *half) == pytest.approx(0.5 * expected)
        assert K.lag_damping(prm, *p, *f_c, depth, 1.0, 0.0, 0.0, 0.0) == 0.0
        assert K.lag_damping(prm, *p, *f_c, 0.0, 0.0, *push) == 0.0
    prm[K.P_MASS] = 2.0
    assert K.lag_damping(prm, *p, *(2e4 * depth * n), depth, 1.0, *(-50.0 * n)) > 3.0
    off = AdmittanceController(spec, builtin_scene("free"), stretch_lag_damping=False, **opts)
    prm_off = np.asarray(off._prm).copy()
    prm_off[K.P_MASS] = 2.0
    assert K.lag_damping(prm_off, *p, *(2e4 * depth * n), depth, 1.0, *(-50.0 * n)) == 0.0


def test_the_lag_damping_turns_the_ringing_heavy_model_strike_into_a_decaying_one():
    """The Z-width cell that rang with the compensation (m_p = 2 kg, 20 kN/m, c_w = 0): a limit
    cycle without the lag damping, a decaying ring with it (the verdict from the plant's true
    penetration and the true port energy)."""
    from cablehaptics.experiments.stability import _strike

    runs = {}
    for on in (True, False):
        runs[on] = _strike({
            "plant": "lumped", "stiffness": 2.0e4, "damping": 0.0, "mass": 2.0,
            "duration": 1.5, "window": 0.25, "seed": 0, "energy_tolerance": 0.01,
            "oscillation_tolerance": 2e-5, "model_damping": 4.0,
            "controller_options": {"stretch_compensation": True, "stretch_lag_damping": on}})
    assert runs[False]["reason"] == "limit cycle", runs[False]
    assert runs[True]["reason"] == "stable", runs[True]
    assert runs[True]["oscillation_rms"] < 0.65 * runs[True]["oscillation_previous_rms"]
    assert runs[True]["felt_ratio"] >= 0.95  # the press still felt as asked
