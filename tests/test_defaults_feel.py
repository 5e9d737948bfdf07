"""Issue 13, items 4-5: the defaults a new user gets render best, checked against independent truth.

- The bounce against the ideal ball (the same contact law integrated without a device, 10 us).
- The least TRUE cable tension (the plant's) in the demo and the Fig. 7 tour, contact onsets
  included, against 0.5 t_min.
- No limit cycle in a 30 N hold on a 200 kN/m wall: the true height's ripple below one encoder
  count; the Z-width strike classified stable (passivity observer, limit-cycle test).
- The kernels of the tracking floor's compliance term and the inertial share against their
  formulas (numpy's structure stiffness, min(1, w^2 m_p / K_c)).

Every closed-loop case runs with the stretch compensation off AND on (issue 13 makes it the
default elsewhere; these defaults must hold either way).
"""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np
import pytest

from cablehaptics.control import AdmittanceController
from cablehaptics.control import _kernels as K
from cablehaptics.control.controller import FLOOR_COMPLIANCE_SHARE, INERTIAL_CONTACT_RATE
from cablehaptics.device.spec import paper_device
from cablehaptics.environment import Plane, Scene, builtin_scene
from cablehaptics.experiments import bounce as B
from cablehaptics.experiments.metrics import apex_heights
from cablehaptics.experiments.recording import record_closed_loop
from cablehaptics.experiments.scenarios import build_session
from cablehaptics.kinematics import structure_stiffness

COMPENSATION = [False, True]


def _bounce_errors(stretch: bool) -> tuple[list[float], float]:
    p = dict(B.BOUNCE_DEFAULTS)
    start = paper_device().home_position()
    floor_z = float(start[2]) - p["drop_height"]
    floor = Plane((0.0, 0.0, floor_z), (0.0, 0.0, 1.0), stiffness=p["stiffness"],
                  damping=p["damping"], name="floor")
    scene = Scene([floor], gravity_force=(0.0, 0.0, -p["mass"] * p["gravity"]), mass=p["mass"],
                  damping=p["model_damping"], name="bounce")
    # the controller's defaults: no feedforward keyword
    rig = build_session(scene, hand=None, start_position=start, seed=0,
                        controller_options={"stretch_compensation": stretch})
    rec = record_closed_loop(rig.device, rig.controller, 1.0, dt=rig.dt)
    _, h_ideal = B.ideal_bounce(p["mass"], p["stiffness"], p["damping"], p["model_damping"],
                                p["drop_height"], p["gravity"], 1.0)
    ideal = apex_heights(h_ideal)[:3]
    measured = apex_heights(rec.position[:, 2] - floor_z)[:3]  # as the paper: the encoders
    assert len(ideal) == 3 and len(measured) == 3
    errors = [100.0 * (a - r) / r for a, r in zip(measured, ideal, strict=True)]
    true = apex_heights(rec.true_position[:, 2] - floor_z)[:3]
    true_errors = [100.0 * (a - r) / r for a, r in zip(true, ideal, strict=True)]
    return errors, max(abs(e) for e in true_errors)


@pytest.mark.parametrize("stretch", COMPENSATION)
def test_default_bounce_within_5_percent_of_the_ideal_ball(stretch):
    errors, true_worst = _bounce_errors(stretch)
    assert all(abs(e) <= 5.0 for e in errors), errors
    assert true_worst <= 5.0  # the true handle too, not only forward kinematics


def test_the_paper_law_and_the_static_feedforward_do_not_bounce_like_a_ball():
    """Why the default is not "static" (nor the paper's law): the platform lags the model in
    the contacts, a delayed spring that gives energy (apexes far above the ideal ball's)."""
    p = dict(B.BOUNCE_DEFAULTS)
    rec, floor_z, _, _ = B._drop(p, "lumped", "static", 1.0)
    _, h_ideal = B.ideal_bounce(p["mass"], p["stiffness"], p["damping"], p["model_damping"],
                                p["drop_height"], p["gravity"], 1.0)
    first = apex_heights(rec.position[:, 2] - floor_z)[0]
    assert first > 1.3 * apex_heights(h_ideal)[0]


@pytest.mark.parametrize("stretch", COMPENSATION)
def test_default_demo_keeps_every_cable_taut(stretch):
    rig = build_session("box_sphere", controller_options={"stretch_compensation": stretch})
    rec = record_closed_loop(rig.device, rig.controller, rig.duration, dt=rig.dt)
    t_min = rig.spec.actuator.min_tension
    assert bool(np.any(rec.in_contact))  # the hand pressed into the objects
    least = float(np.nanmin(rec.tensions))  # the plant's true tensions, every period
    assert least >= 0.5 * t_min, least


@pytest.mark.parametrize("stretch", COMPENSATION)
def test_default_tour_keeps_every_cable_taut(stretch):
    from cablehaptics.experiments import trajectory as T

    path = T._path(1.0)
    rec = T._tour(builtin_scene("box_sphere"), path, "lumped", path[-1][0] + 0.3,
                  {"stretch_compensation": stretch})[0]
    assert float(np.nanmin(rec.tensions)) >= 0.5 * paper_device().actuator.min_tension


def _hold(stiffness: float, stretch: bool):
    """A force hand presses 10 N, then holds 30 N on a wall 2 mm below home (the press test)."""
    from cablehaptics.simulation import HandModel, SimulatedDevice

    spec = paper_device()
    start = spec.home_position()
    wall = Plane((0.0, 0.0, float(start[2]) - 0.002), (0.0, 0.0, 1.0), stiffness=stiffness,
                 damping=50.0)
    scene = Scene([wall], mass=0.5, damping=4.0)
    hand = HandModel.pushing([(0.0, (0, 0, 0)), (0.15, (0, 0, -10.0)), (0.5, (0, 0, -10.0)),
                              (0.65, (0, 0, -30.0)), (1.0, (0, 0, -30.0))])
    device = SimulatedDevice(spec, hand=hand, start_position=start, seed=0)
    ctrl = AdmittanceController(replace(spec, initial_lengths=device.spec.initial_lengths),
                                scene, stretch_compensation=stretch)
    ctrl.reset(start)
    return record_closed_loop(device, ctrl, 1.0, dt=1e-3), spec


@pytest.mark.parametrize("stretch", COMPENSATION)
def test_no_limit_cycle_holding_30_n_on_a_200_kn_m_wall(stretch):
    """The full feed-forward rang at 45-50 Hz here (30-100 um RMS) before the inertial share."""
    rec, spec = _hold(2.0e5, stretch)
    count = 2.0 * math.pi * spec.reel.radius / spec.reel.encoder_counts_per_turn  # 7.7 um
    last = rec.true_position[-140:, 2]
    assert float(np.std(last)) < count  # below what the encoders can resolve
    assert float(np.nanmin(rec.tensions)) >= 0.5 * spec.actuator.min_tension


def test_without_the_inertial_share_full_rings_on_the_stiff_wall(monkeypatch):
    """The cause, shown: the same hold with the inertial terms following all of the model's
    acceleration in contact (the old "full") is a limit cycle several counts wide."""
    import cablehaptics.control.controller as C

    monkeypatch.setattr(C, "INERTIAL_CONTACT_RATE", math.inf)
    rec, spec = _hold(2.0e5, False)
    count = 2.0 * math.pi * spec.reel.radius / spec.reel.encoder_counts_per_turn
    assert float(np.std(rec.true_position[-140:, 2])) > 3.0 * count


def test_without_the_compliance_term_the_demo_slackens(monkeypatch):
    """The cause, shown: the tracking floor on forward kinematics alone (the old floor) lets a
    cable go slack at a contact onset of the demo."""
    import cablehaptics.control.controller as C

    monkeypatch.setattr(C, "FLOOR_COMPLIANCE_SHARE", 0.0)
    monkeypatch.setattr(C, "FLOOR_COMPLIANCE_SHARE_COMPENSATED", 0.0)  # the compensation is on
    rig = build_session("box_sphere")
    rec = record_closed_loop(rig.device, rig.controller, rig.duration, dt=rig.dt)
    assert float(np.nanmin(rec.tensions)) < 0.5 * rig.spec.actuator.min_tension


@pytest.mark.parametrize("stiffness, damping", [(1.0e5, 50.0), (2.0e5, 0.0)])
def test_default_wall_strike_is_stable(stiffness, damping):
    from cablehaptics.experiments.stability import _strike

    run = _strike({"plant": "lumped", "stiffness": stiffness, "damping": damping, "mass": 0.5,
                   "duration": 1.5, "window": 0.25, "seed": 0, "model_damping": 4.0,
                   "energy_tolerance": 0.01, "oscillation_tolerance": 2.0e-5})
    assert run["reason"] == "stable", run


def test_inertial_share_against_its_formula():
    spec = paper_device()
    ctrl = AdmittanceController(spec, builtin_scene("free"))
    prm = ctrl._prm
    m_p = prm[K.P_MASS]
    assert K.inertial_share(prm, 0.0, 0.0, 0.0, 0.0, 0) == 1.0  # out of contact
    for k_c in (1.0e3, 1.0e4, 5.0e4, 1.0e5, 2.0e5, 5.0e5, 1.0e6):
        depth = 1.3e-3
        f = k_c * depth * np.array([0.6, 0.0, 0.8])
        expected = min(1.0, INERTIAL_CONTACT_RATE * m_p / k_c)
        assert K.inertial_share(prm, f[0], f[1], f[2], depth, 1) == pytest.approx(expected)


def test_compliance_rate_is_the_structure_compliance_times_the_force_rate():
    spec = paper_device()
    ctrl = AdmittanceController(spec, builtin_scene("free"))
    prm, state = ctrl._prm, ctrl._state
    m = spec.mechanism.n_cables
    f0, s0 = K.ffwd_base(prm, state)
    prm[f0 + 3] = 0.0  # no dead band: the formula alone
    p = spec.home_position() + np.array([0.02, -0.01, 0.03])
    u0 = K.stretch_base(m)[1]
    rng = np.random.default_rng(3)
    ea = spec.cable_stiffness_ea
    # taut cables (a tension of 1 nN: only the elastic term EA / rho_i counts)
    kmat = structure_stiffness(spec.mechanism, p, np.full(m, 1e-9), ea, geometric=False)
    for _ in range(5):
        f_old, f_new, a = rng.normal(scale=10.0, size=(3, 3))
        state[s0 : s0 + 3] = f_old
        state[u0 + 2 * m] = 1.0  # a step has completed since the reset
        c = K.compliance_rate(prm, state, *p, *f_new, *a)
        user = f_new + spec.sensor.handle_mass * a  # the sensor less the handle's inertia
        expected = FLOOR_COMPLIANCE_SHARE * np.linalg.solve(kmat, user - f_old) / ctrl.dt
        np.testing.assert_allclose(c, expected, rtol=1e-9)
        np.testing.assert_allclose(state[s0 : s0 + 3], user)  # kept for the next step
    # the dead band: a change below it (the sensor noise) moves nothing
    prm[f0 + 3] = 0.3
    state[s0 : s0 + 3] = (1.0, 2.0, 3.0)
    assert K.compliance_rate(prm, state, *p, 1.1, 2.1, 3.1, 0.0, 0.0, 0.0) == (0.0, 0.0, 0.0)
    # off without the tracking floor (the paper's law)
    plain = AdmittanceController(spec, builtin_scene("free"), feedforward="none")
    assert plain._prm[K.ffwd_base(plain._prm, plain._state)[0]] == 0.0


def test_defaults_and_the_paper_law():
    ctrl = AdmittanceController(paper_device(), builtin_scene("free"))
    assert ctrl.feedforward == "full"
    assert ctrl.pretension == pytest.approx(30.0)
    paper = AdmittanceController(paper_device(), builtin_scene("free"), feedforward="none")
    assert not paper.force_feedforward
