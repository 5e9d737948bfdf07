"""Tests of the control step: consistency of every output, the closed loop, the feed-forward."""

import numpy as np
import pytest

from cablehaptics.control import (
    AdmittanceController,
    AdmittanceModel,
    ControlOutput,
    default_velocity_gain,
)
from cablehaptics.environment import Box, Plane, Scene, Sphere, builtin_scene
from cablehaptics.errors import ConfigurationError, DeviceError, KinematicsError


def _scene(home):
    return Scene(
        [
            Plane(home - [0, 0, 0.02], [0, 0, 1], stiffness=2e4, damping=100.0, name="floor"),
            Sphere(home + np.array([0.1, 0.0, 0.0]), 0.08, stiffness=2e4, damping=80.0,
                   name="ball"),
            Box(home + np.array([0.0, 0.12, 0.0]), [0.1, 0.1, 0.1], stiffness=3e4, damping=60.0,
                name="box", edge_exponent=2.0),
        ],
        gravity_force=[0.0, 0.0, -2.0],
        mass=0.5,
        damping=4.0,
        rendering="penalty",  # these tests check the step against eqs. (24)-(26) themselves
    )


def test_outputs_are_consistent_along_a_path(paper):
    mech = paper.mechanism
    home = paper.home_position()
    scene = _scene(home)
    ctrl = AdmittanceController(paper, scene, dt=1e-3, feedforward="none")
    shadow = AdmittanceModel(scene.mass, scene.damping)
    ctrl.reset(home)
    rng = np.random.default_rng(7)
    t = np.arange(400) * 1e-3
    path = home + 0.06 * np.stack([np.sin(9 * t), np.sin(7 * t), -np.abs(np.sin(5 * t))], 1)
    contacts = 0
    for p in path:
        lengths = mech.cable_lengths(p).tolist()
        rho_dot = rng.normal(scale=0.05, size=4).tolist()
        force = tuple(rng.normal(scale=5.0, size=3))
        out = ctrl.step(lengths, rho_dot, force)
        assert isinstance(out, ControlOutput)
        np.testing.assert_allclose(out.position, p, atol=1e-9)
        assert out.fk_residual < 1e-9
        assert out.fk_iterations >= 1
        # The environment, eq. (24)-(26).
        contact = scene.contact(*out.position)
        np.testing.assert_allclose(out.contact_force, contact.force, atol=1e-9)
        assert out.in_contact == contact.in_contact
        assert out.penetration == pytest.approx(contact.penetration)
        np.testing.assert_allclose(
            out.total_force, np.add(force, scene.gravity_force) + contact.force, atol=1e-9
        )
        assert out.sensor_force == force and out.gravity_force == scene.gravity_force
        # The admittance step, through the model's public array API with the full C.
        cmat = scene.damping * np.eye(3) + contact.damping_matrix
        v = shadow.step(out.total_force, 1e-3, damping=cmat)
        np.testing.assert_allclose(out.model_velocity, v, rtol=1e-9, atol=1e-12)
        # rho_dot_d = J xd (eq. 20), tau = K_p (rho_dot - rho_dot_d) (eq. 21), eq. (23).
        # J comes from forward kinematics' last iterate, one ~um step before p: O(1e-5) relative.
        desired = mech.jacobian(out.position) @ v
        np.testing.assert_allclose(out.desired_cable_velocities, desired,
                                   atol=1e-4 * np.linalg.norm(v) + 1e-12)
        raw = ctrl.velocity_gain * (np.array(rho_dot) - np.array(out.desired_cable_velocities))
        np.testing.assert_allclose(out.torques_unsaturated, raw, atol=1e-12)
        np.testing.assert_allclose(out.torques, np.clip(raw, paper.min_torque, 2.0))
        assert min(out.torques) >= paper.min_torque and max(out.torques) <= 2.0
        contacts += out.in_contact
    assert 0 < contacts < len(path)  # the path went in and out of contact


def _simulate(ctrl, spec, start, force, duration, substeps=10):
    """An ideal plant for the tests: a point platform on rigid cables with inertial reels.

    Reel i: I theta_ddot = r t_i - tau_i - b theta_dot with rho_i = r theta_i; platform:
    m p_ddot = f_hand - sum t_i u_i. Eliminating t gives
    (m 1 + I/r^2 J^T J) p_ddot = f_hand - J^T tau / r - I/r^2 J^T Jdot pdot - b/r^2 J^T J pdot.
    """
    mech = spec.mechanism
    inertia, radius = spec.reel.rotor_inertia, spec.reel.radius
    b, mass = spec.reel.viscous_friction, spec.platform.mass
    p, v = np.array(start, dtype=float), np.zeros(3)
    ctrl.reset(p)
    dt = ctrl.dt
    h = dt / substeps
    log = []
    for k in range(round(duration / dt)):
        jac = mech.jacobian(p)
        out = ctrl.step(mech.cable_lengths(p).tolist(), (jac @ v).tolist(), force(k * dt))
        tau = np.array(out.torques)
        for _ in range(substeps):
            jac = mech.jacobian(p)
            rho = mech.cable_lengths(p)
            jdot_v = (v @ v - (jac @ v) ** 2) / rho
            mmat = mass * np.eye(3) + inertia / radius**2 * jac.T @ jac
            q = (np.asarray(force(k * dt)) - jac.T @ (tau / radius)
                 - inertia / radius**2 * jac.T @ jdot_v - b / radius**2 * jac.T @ (jac @ v))
            v = v + h * np.linalg.solve(mmat, q)
            p = p + h * v
            if not np.all(np.isfinite(p)) or np.abs(v).max() > 50:
                return np.array(log), False
        log.append((*p, *v, out.penetration))
    return np.array(log), True


def test_closed_loop_contact_is_stable_and_the_wrong_sign_is_not(paper):
    home = paper.home_position()
    floor = Scene([Plane(home - [0, 0, 0.01], [0, 0, 1], stiffness=2e4, damping=100.0)],
                  mass=0.5, damping=4.0)
    push = lambda t: (0.0, 0.0, -20.0)  # noqa: E731
    ctrl = AdmittanceController(paper, floor, feedforward="none")
    log, ok = _simulate(ctrl, paper, home, push, 0.6)
    assert ok
    z = log[:, 2]
    assert z[-150:].std() < 2e-5  # settled, no vibration on the surface
    depth = (home[2] - 0.01) - z[-1]
    assert 20.0 / 2e4 * 0.9 < depth < 5e-3  # held near the wall, past K_c's own 1 mm
    flipped = AdmittanceController(paper, floor, feedforward="none")
    flipped._kp = -flipped.velocity_gain  # the sign mistake the convention guards against
    log, ok = _simulate(flipped, paper, home, push, 0.6)
    assert not ok or np.abs(log[-1, :3] - log[0, :3]).max() > 0.05


def test_feedforward_matches_a_direct_implementation(paper):
    mech = paper.mechanism
    inertia, radius, mass = paper.reel.rotor_inertia, paper.reel.radius, paper.platform.mass
    rng = np.random.default_rng(3)
    for _ in range(5):
        p = paper.home_position() + rng.normal(scale=0.05, size=3)
        v = rng.normal(scale=0.3, size=3)
        a = rng.normal(scale=3.0, size=3)
        jac = mech.jacobian(p)
        # rho_ddot = J a + Jdot v, with Jdot v by central finite differences of J(p + v s) v.
        s = 1e-6
        jdot_v = (mech.jacobian(p + v * s) @ v - mech.jacobian(p - v * s) @ v) / (2 * s)
        rho_ddot = jac @ a + jdot_v
        reel = -(inertia / radius) * rho_ddot
        platform = -radius * mass * jac @ np.linalg.solve(jac.T @ jac, a)
        # The platform term makes the cables supply m a: W t_ff = -J^T tau_ff / r = m a.
        np.testing.assert_allclose(-jac.T @ platform / radius, mass * a, rtol=1e-10)
        for mode, truth in (("reel", reel), ("platform", platform), ("both", reel + platform)):
            ctrl = AdmittanceController(paper, builtin_scene("free"), feedforward=mode)
            np.testing.assert_allclose(ctrl.feedforward_torques(p, v, a), truth, rtol=1e-6,
                                       atol=1e-10)


def test_feedforward_enters_the_step_before_saturation(paper):
    mech = paper.mechanism
    home = paper.home_position()
    plain = AdmittanceController(paper, builtin_scene("free"), feedforward="none")
    ff = AdmittanceController(paper, builtin_scene("free"), feedforward="both")
    for ctrl in (plain, ff):
        ctrl.reset(home)
    lengths = mech.cable_lengths(home).tolist()
    a = plain.step(lengths, [0.0] * 4, (10.0, -5.0, 3.0))
    b = ff.step(lengths, [0.0] * 4, (10.0, -5.0, 3.0))
    accel = np.array(b.model_velocity) / 1e-3
    expected = np.array(a.torques_unsaturated) + ff.feedforward_torques(
        b.position, b.model_velocity, accel
    )
    np.testing.assert_allclose(b.torques_unsaturated, expected, rtol=1e-9, atol=1e-12)
    assert min(b.torques) >= paper.min_torque


def test_cold_start_and_reset_agree(paper):
    mech = paper.mechanism
    home = paper.home_position()
    lengths = mech.cable_lengths(home + np.array([0.01, 0.0, 0.0])).tolist()
    warm = AdmittanceController(paper, builtin_scene("corner"))
    warm.reset(home)
    cold = AdmittanceController(paper, builtin_scene("corner"))
    assert cold.position is None
    a = warm.step(lengths, [0.0] * 4, (1.0, 0.0, 0.0))
    b = cold.step(lengths, [0.0] * 4, (1.0, 0.0, 0.0))
    np.testing.assert_allclose(a.position, b.position, atol=1e-9)
    np.testing.assert_allclose(a.torques, b.torques, atol=1e-3)  # J of different FK iterates


def test_semi_implicit_option_runs_the_model_semi_implicitly(paper):
    home = paper.home_position()
    ctrl = AdmittanceController(paper, builtin_scene("free"), method="semi_implicit",
                                feedforward="none")
    ctrl.reset(home)
    out = ctrl.step(paper.mechanism.cable_lengths(home).tolist(), [0.0] * 4, (2.0, 0.0, 0.0))
    assert out.model_velocity[0] == pytest.approx(1e-3 * 2.0 / (0.5 + 1e-3 * 4.0))


def test_default_gain_is_the_reel_dead_beat_gain(paper):
    gain = default_velocity_gain(paper, 1e-3)
    assert gain == pytest.approx(paper.reel.rotor_inertia / (paper.reel.radius * 1e-3))
    assert AdmittanceController(paper, builtin_scene("free")).velocity_gain == gain


def test_bad_inputs_leave_the_state_unchanged(paper):
    mech = paper.mechanism
    home = paper.home_position()
    ctrl = AdmittanceController(paper, builtin_scene("free"))
    ctrl.reset(home, velocity=(0.1, 0.0, 0.0))
    lengths = mech.cable_lengths(home).tolist()
    with pytest.raises(DeviceError, match=r"sensor force \(nan, 0\.0, 0\.0\) \[N\] is not fin"):
        ctrl.step(lengths, [0.0] * 4, (float("nan"), 0.0, 0.0))
    with pytest.raises(DeviceError, match=r"expected 4 cable lengths and velocities, got 3"):
        ctrl.step(lengths[:3], [0.0] * 4, (0.0, 0.0, 0.0))
    with pytest.raises(KinematicsError, match=r"forward kinematics failed for lengths \[nan"):
        ctrl.step([float("nan")] * 4, [0.0] * 4, (0.0, 0.0, 0.0))
    np.testing.assert_allclose(ctrl.position, home)
    np.testing.assert_allclose(ctrl.model.velocity, [0.1, 0.0, 0.0])


@pytest.mark.parametrize(
    ("kwargs", "match"),
    [
        ({"dt": 0.0}, r"dt = 0\.0: expected a positive"),
        ({"velocity_gain": -1.0}, r"velocity_gain = -1\.0: expected a positive"),
        ({"method": "euler"}, r"method = 'euler': expected one of"),
        ({"feedforward": "all"}, r"feedforward = 'all': expected one of \['none'"),
        ({"feedforward": "inertial+platform"}, r"feedforward = 'inertial\+platform': expected"),
        ({"pretension": 500.0}, r"pretension = 500\.0: expected a tension in \[5, 100\] N"),
        ({"max_torque": 0.05}, r"max_torque = 0\.05: expected more than min_torque"),
        ({"fk_max_iterations": 0}, r"fk_max_iterations = 0: expected an integer >= 1"),
    ],
)
def test_bad_parameters_are_rejected(paper, kwargs, match):
    with pytest.raises(ConfigurationError, match=match):
        AdmittanceController(paper, builtin_scene("free"), **kwargs)
    with pytest.raises(ConfigurationError, match=r"scene = 'free': expected a Scene"):
        AdmittanceController(paper, "free")


def test_static_feedforward_matches_the_exact_tension_solver(paper):
    from cablehaptics.kinematics.tension import distribute_tensions

    lo, hi = paper.actuator.min_tension, paper.max_tension
    mid = 0.5 * (lo + hi)
    ctrl = AdmittanceController(paper, builtin_scene("free"), pretension=mid)
    weight = (paper.platform.mass + paper.sensor.handle_mass) * 9.81
    rng = np.random.default_rng(11)
    active = 0
    for scale in (2.0, 40.0, 70.0, 100.0):  # small forces: no bound active; large: bounds active
        for _ in range(25):
            p = paper.home_position() + rng.normal(scale=0.05, size=3)
            fs = rng.normal(scale=scale, size=3)
            t = ctrl.feedforward_tensions(p, fs)
            h = fs + np.array([0.0, 0.0, -weight])  # J^T t = f_s + M g
            exact = distribute_tensions(paper.mechanism, p, -h, min_tension=lo, max_tension=hi)
            assert t.min() >= lo and t.max() <= hi
            if exact.feasible:
                np.testing.assert_allclose(t, exact.tensions, atol=1e-7)
                np.testing.assert_allclose(paper.mechanism.jacobian(p).T @ t, h, atol=1e-7)
                active += bool(np.any(np.isclose(exact.tensions, lo) | np.isclose(
                    exact.tensions, hi)))
    assert active > 0  # the clipped branch was exercised


def test_static_feedforward_enters_the_step(paper):
    home = paper.home_position()
    lengths = paper.mechanism.cable_lengths(home).tolist()
    plain = AdmittanceController(paper, builtin_scene("free"), feedforward="none")
    ff = AdmittanceController(paper, builtin_scene("free"), feedforward="static")
    for ctrl in (plain, ff):
        ctrl.reset(home)
    force = (3.0, -1.0, 2.0)
    a = plain.step(lengths, [0.01, 0.0, -0.02, 0.0], force)
    b = ff.step(lengths, [0.01, 0.0, -0.02, 0.0], force)
    t = ff.feedforward_tensions(b.position, force)
    np.testing.assert_allclose(b.feedforward_tensions, t, rtol=1e-6)
    np.testing.assert_allclose(
        b.torques_unsaturated, np.array(a.torques_unsaturated) + paper.reel.radius * t,
        rtol=1e-9, atol=1e-12,
    )
    assert a.feedforward_tensions == ()
    assert ff.feedforward == "static" and ff.pretension == pytest.approx(30.0)
