"""Cable-stretch compensation: the felt stiffness on the true handle, its EA margins, free space,
force reversals, and the kernel's length correction against the cable model."""

import numpy as np
import pytest

from cablehaptics.control import AdmittanceController
from cablehaptics.control import _kernels as K
from cablehaptics.device.spec import paper_device
from cablehaptics.environment import builtin_scene
from cablehaptics.errors import ConfigurationError
from cablehaptics.experiments.transparency import measure_felt_stiffness, measure_force_reversal
from cablehaptics.kinematics import (
    directional_stiffness,
    holding_tensions,
    series_stiffness,
    structure_stiffness,
)

TOLERANCE = 0.01  # [J], the Z-width map's passivity-observer tolerance
ON = {"stretch_compensation": True}  # the default filter: two stages at 5 Hz
#: The round-2 filter (one first-order stage at 10 Hz), which the tests below still document.
ONE_STAGE = {"stretch_compensation": True, "stretch_filter_hz": 10.0, "stretch_filter_order": 1}
OFF = {"stretch_compensation": False}


def _structure_z():
    spec = paper_device()
    p = spec.home_position()
    weight = (spec.platform.mass + spec.sensor.handle_mass) * 9.81
    t = holding_tensions(spec.mechanism, p, (0.0, 0.0, -weight), spec.actuator.min_tension)
    return directional_stiffness(structure_stiffness(spec.mechanism, p, t,
                                                     spec.cable_stiffness_ea), (0, 0, 1))


def test_without_compensation_the_wall_is_felt_in_series_with_the_structure():
    # issue 13: 16.3 kN/m felt for a 50 kN/m wall; the series formula with K_z ~ 24 kN/m
    r = measure_felt_stiffness(5.0e4, controller_options=OFF)
    assert r.stable
    assert r.rendered == pytest.approx(5.0e4, rel=0.02)  # the controller renders what it is asked
    assert r.felt == pytest.approx(series_stiffness(5.0e4, _structure_z()), rel=0.05)
    assert r.ratio < 0.4


@pytest.mark.parametrize("stiffness, least", [(1.0e5, 0.9), (2.0e5, 0.8)])
def test_compensated_walls_are_felt_as_stiff_as_asked(stiffness, least):
    r = measure_felt_stiffness(stiffness, controller_options=ON)
    assert r.stable and r.min_energy >= -TOLERANCE
    assert r.ratio >= least
    assert r.ratio <= 1.1  # not over-compensated either


def test_ea_over_estimated_by_30_percent_still_felt_and_stable():
    # the controller's EA is 1.3 x the true one: under-compensation
    r = measure_felt_stiffness(5.0e4, true_ea_factor=1.0 / 1.3, controller_options=ON)
    assert r.stable and r.ratio >= 0.6


def test_ea_under_estimated_by_30_percent_stays_stable():
    # over-compensation: stiffer than asked, yet bounded, passive and still at 50 kN/m
    r = measure_felt_stiffness(5.0e4, true_ea_factor=1.0 / 0.7, controller_options=ON)
    assert r.stable and r.min_energy >= -TOLERANCE
    assert r.ratio > 1.0


def test_force_reversals_keep_forward_kinematics_within_1_mm_with_one_fast_stage():
    on = measure_force_reversal(20.0, controller_options=ONE_STAGE)
    off = measure_force_reversal(20.0, controller_options=OFF)
    assert on.stable and off.stable
    assert on.max_fk_error < 1.0e-3 < off.max_fk_error
    assert on.min_tension >= 2.5


def test_force_reversals_with_the_default_filter():
    """Measured, not the target: the default's two 5 Hz stages lag a 0.1 s reversal more than
    one 10 Hz stage (forward kinematics 1.1 mm off at 20 N, docs/transparency.md), still
    closer to the true handle than no compensation."""
    on = measure_force_reversal(20.0, controller_options=ON)
    off = measure_force_reversal(20.0, controller_options=OFF)
    assert on.stable and on.min_tension >= 2.5
    assert on.max_fk_error < 0.8 * off.max_fk_error


def test_free_space_motion_is_unchanged():
    from cablehaptics.experiments.recording import record_closed_loop
    from cablehaptics.experiments.scenarios import build_session
    from cablehaptics.simulation import HandModel

    path = [(0.0, (0, 0, 0)), (0.4, (0.08, 0.05, 0.1)), (0.8, (-0.05, 0.1, 0.0)),
            (1.2, (0.0, 0.0, -0.08))]
    true = {}
    for on in (True, False):
        s = build_session("free", hand=HandModel.following(path, relative=True),
                          controller_options={"stretch_compensation": on})
        assert s.controller.stretch_compensation is on
        rec = record_closed_loop(s.device, s.controller, 1.2, dt=s.dt)
        true[on] = rec.true_position
    assert np.linalg.norm(true[True] - true[False], axis=1).max() < 0.5e-3


def test_kernel_length_correction_inverts_the_cable_model():
    spec = paper_device()
    mech = spec.mechanism
    t0 = np.array([8.0, 9.0, 10.0, 11.0])
    ctrl = AdmittanceController(spec, builtin_scene("free"), initial_tensions=t0.tolist(),
                                stretch_compensation=True)
    ea = ctrl.stretch_ea
    assert ea == pytest.approx(1.02 * spec.cable_stiffness_ea)
    rho0 = np.array(spec.initial_lengths)
    free0 = rho0 * ea / (ea + t0)  # the unstretched lengths at the encoder initialisation
    paid = np.array([0.01, -0.02, 0.005, 0.0])
    t = np.array([20.0, 35.0, 50.0, 5.0])
    encoder = rho0 + paid  # what the encoders read: no stretch
    # one step there fills J and (J^T J)^-1 of that pose in the state
    ctrl.step(encoder.tolist(), [0.0] * 4, (0.0, 0.0, 0.0))
    state = ctrl._state
    _, u0 = K.stretch_base(4)
    state[u0 : u0 + 4] = t
    got = np.array(K.stretch_lengths(tuple(encoder.tolist()), ctrl._prm, state))
    stretched = (free0 + paid) * (1.0 + t / ea)  # the stretched geometric lengths
    jac = np.array(state[K.S_UNITS : K.S_UNITS + 12]).reshape(4, 3)
    projected = encoder + jac @ np.linalg.pinv(jac) @ (stretched - encoder)
    np.testing.assert_allclose(got, projected, rtol=0, atol=1e-12)
    # the null-space share moves no position: forward kinematics agrees to 10 um (second order
    # in the 2.6 mm null-space share over the 1 m cables)
    guess = spec.home_position()
    p_full = mech.forward_kinematics(stretched, guess=guess)
    p_proj = mech.forward_kinematics(got, guess=guess)
    assert np.linalg.norm(p_full - p_proj) < 1e-5
    assert np.linalg.norm(p_full - mech.forward_kinematics(encoder, guess=guess)) > 1e-4
    off = AdmittanceController(spec, builtin_scene("free"))
    np.testing.assert_array_equal(
        np.array(K.stretch_lengths(tuple(encoder.tolist()), off._prm, off._state)), encoder)


def test_configuration_errors():
    spec = paper_device()
    scene = builtin_scene("free")
    assert not AdmittanceController(spec, scene).stretch_compensation  # off by default
    assert AdmittanceController(spec, scene, **ON).stretch_filter_order == 2
    # None: on only where it can run, not with the paper's law, nor without initial lengths
    auto = {"stretch_compensation": None}
    assert AdmittanceController(spec, scene, **auto).stretch_compensation
    assert not AdmittanceController(spec, scene, feedforward="none", **auto).stretch_compensation
    from dataclasses import replace

    bare = replace(spec, initial_lengths=None)
    assert not AdmittanceController(bare, scene, **auto).stretch_compensation
    with pytest.raises(ConfigurationError, match="stretch_compensation"):
        AdmittanceController(bare, scene, **ON)
    with pytest.raises(ConfigurationError, match="stretch_filter_order"):
        AdmittanceController(spec, scene, stretch_filter_order=3)
    with pytest.raises(ConfigurationError, match="stretch_compensation"):
        AdmittanceController(spec, scene, feedforward="none", stretch_compensation=True)
    with pytest.raises(ConfigurationError, match="initial_tensions"):
        AdmittanceController(spec, scene, initial_tensions=[1.0, 2.0], **ON)
    with pytest.raises(ConfigurationError, match="stretch_filter_hz"):
        AdmittanceController(spec, scene, stretch_filter_hz=0.0)


def test_one_fast_stage_is_active_against_a_striking_stiff_hand_the_default_is_not():
    """Why the round-2 filter stayed off: the Z-width strike (impedance hand, 0.25 m/s into a
    50 kN/m wall, then pressing) gives energy with one 10 Hz stage, none without compensation
    and none with the default's two 5 Hz stages."""
    from cablehaptics.environment import Plane, Scene
    from cablehaptics.experiments.metrics import port_energy
    from cablehaptics.experiments.recording import record_closed_loop
    from cablehaptics.experiments.scenarios import build_session
    from cablehaptics.simulation import HandModel

    start = paper_device().home_position()
    wall_z = float(start[2]) - 0.02
    least = {}
    for on, options in (("one", ONE_STAGE), ("default", ON), (False, OFF)):
        wall = Plane((0, 0, wall_z), (0, 0, 1), stiffness=5e4, damping=50.0)
        hand = HandModel.following([(0.0, (0, 0, 0)), (0.1, (0, 0, 0)), (0.4, (0, 0, -0.05))],
                                   relative=True)
        rig = build_session(Scene([wall], mass=0.5, damping=4.0), hand=hand,
                            start_position=start, controller_options=options)
        rec = record_closed_loop(rig.device, rig.controller, 1.0, dt=1e-3)
        energy = port_energy(rec.time, rec.hand_force, rec.true_velocity)
        least[on] = float((energy[250:] - energy[250]).min())
    assert least[False] > -TOLERANCE
    assert least["default"] > -TOLERANCE
    assert least["one"] < -10 * TOLERANCE
