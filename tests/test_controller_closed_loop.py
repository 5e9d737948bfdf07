"""Closed-loop rendering on the simulated device: what the force feed-forward buys.

The real :class:`~cablehaptics.simulation.SimulatedDevice` (lumped plant, real gravity, reel
friction, elastic cables, sensor noise, 7.7 um encoder counts) runs with the controller in a plain
1 kHz loop: read, step, command, advance. A force hand pushes with a scripted force.

Measured on the paper device (seed 1), free space (m_p = 0.5 kg, c = 4 N s/m), 2 N along +x,
platform velocity averaged over t in [0.2, 0.45] s against the model's analytic response:

- ``feedforward="none"`` (the paper's P law): the platform lags the model by ~0.04 m/s in x and
  drifts ~0.16 m/s in y: the tensions are held by velocity errors r t / K_p;
- ``feedforward="static"`` (the default, t_ref = 30 N): within 0.0064 m/s of the model and
  0.022 m/s of the analytic response in x (0.016 of it is the sensor's lag, which the model sees
  too), < 0.003 m/s across, direction within 0.1 degree.

Against a 20 kN/m floor, pushed with 10 N, the encoder-side penetration settles at f / K_c to a
few percent with the default and stays still (sub-micrometre standard deviation); with
``"none"`` the weight and pretension that the P law leaves uncompensated add to it.
"""

import numpy as np
import pytest

from cablehaptics.control import AdmittanceController
from cablehaptics.device import paper_device
from cablehaptics.environment import Plane, Scene, builtin_scene
from cablehaptics.simulation import HandModel, SimulatedDevice

DT = 1e-3


def _run(feedforward, force, duration, scene, ramp=0.0, **options):
    """Run the closed loop; returns the log and the controller.

    Log columns: true position (3), true velocity (3), model velocity (3), controller penetration,
    min and max plant tension, min and max commanded tension (torque / radius).
    """
    spec = paper_device()
    f = np.asarray(force, dtype=float)
    hand = HandModel.pushing(lambda t: tuple(f * (min(t / ramp, 1.0) if ramp else 1.0)))
    dev = SimulatedDevice(spec, plant="lumped", hand=hand, seed=1)
    ctrl = AdmittanceController(dev.spec, scene, dt=DT, feedforward=feedforward, **options)
    ctrl.reset(dev.diagnostics()["true_position"])
    radius = spec.reel.radius
    log = []
    for _ in range(round(duration / DT)):
        out = ctrl.step(dev.read_cable_lengths(), dev.read_cable_velocities(), dev.read_force())
        dev.command_torques(out.torques)
        dev.advance(DT)
        d = dev.diagnostics()
        log.append((*d["true_position"], *d["true_velocity"], *out.model_velocity,
                    out.penetration, min(d["tensions"]), max(d["tensions"]),
                    min(out.torques) / radius, max(out.torques) / radius))
    return np.array(log), ctrl


FREE_FORCE = (2.0, 0.0, 0.0)
WINDOW = slice(200, 450)  # t in [0.2, 0.45] s: after the tracking transient, inside the workspace


@pytest.fixture(scope="module")
def free_runs():
    scene = builtin_scene("free")
    return {ff: _run(ff, FREE_FORCE, 0.45, scene)[0] for ff in ("static", "none")}


def _analytic(scene, n):
    t = (np.arange(n) + 1) * DT
    f, m, c = FREE_FORCE[0], scene.mass, scene.damping
    return f / c + (0.0 - f / c) * np.exp(-c * t / m)


def test_free_push_tracks_the_admittance_model(free_runs):
    scene = builtin_scene("free")
    log = free_runs["static"]
    v_an = _analytic(scene, len(log))
    # The model, driven by the *measured* force (the sensor's low-pass and the handle's inertia
    # m_h a delay it by ~0.016 m/s here), stays within 0.02 m/s of the analytic mass-damper.
    assert np.abs(log[WINDOW, 6] - v_an[WINDOW]).max() < 0.02
    # The platform: within 0.03 m/s of the analytic response (measured 0.022) and within
    # 0.01 m/s of the model it renders (measured 0.0064); across, below 0.005 m/s (0.0026);
    # direction within 0.5 degree (0.08).
    v = log[WINDOW, 3:6]
    assert np.abs(v[:, 0] - v_an[WINDOW]).max() < 0.03
    assert np.abs(v[:, 0] - log[WINDOW, 6]).max() < 0.01
    assert np.abs(v[:, 1:]).max() < 0.005
    mean = v.mean(0)
    assert np.degrees(np.arccos(mean[0] / np.linalg.norm(mean))) < 0.5


def test_without_feedforward_the_paper_bias_is_present(free_runs):
    scene = builtin_scene("free")
    log = free_runs["none"]
    v_an = _analytic(scene, len(log))
    v = log[WINDOW, 3:6].mean(0)
    lag = v_an[WINDOW].mean() - v[0]
    sideways = np.linalg.norm(v[1:])
    # The paper's P law holds its tensions by velocity errors: a clear bias, several times the
    # feed-forward's error.
    assert lag > 0.02 and sideways > 0.05
    better = free_runs["static"][WINDOW, 3:6].mean(0)
    assert abs(v_an[WINDOW].mean() - better[0]) < lag / 3
    assert np.linalg.norm(better[1:]) < sideways / 10


@pytest.mark.parametrize(("feedforward", "dip"), [("static", 0.5), ("none", 2.0)])
def test_tensions_stay_within_the_limits(free_runs, feedforward, dip):
    spec = paper_device()
    lo, hi = spec.actuator.min_tension, spec.max_tension
    log = free_runs[feedforward]
    # Commanded tensions: exactly within [t_min, t_max] (eq. 23).
    assert log[:, 12].min() >= lo - 1e-12 and log[:, 13].max() <= hi + 1e-12
    # Plant tensions: the reels' inertia and friction make them differ from the command by
    # (I theta_ddot + friction) / r, so they may dip below t_min while accelerating: measured
    # 5.7 N (no dip) with the feed-forward, 3.4 N with the paper's P law, which sits at t_min.
    assert log[:, 10].min() >= lo - dip and log[:, 11].max() <= hi


def test_wall_push_settles_at_the_penalty_depth():
    home = paper_device().home_position()
    z_wall = home[2] - 0.003
    k_c, push = 2e4, 10.0
    wall = Scene([Plane((0, 0, z_wall), (0, 0, 1), stiffness=k_c, damping=100.0, name="floor")],
                 mass=0.5, damping=4.0)
    results = {}
    for ff in ("static", "none"):
        log, _ = _run(ff, (0.0, 0.0, -push), 1.0, wall, ramp=0.05)
        tail = log[-300:]
        results[ff] = (tail[:, 9].mean(), tail[:, 2].std(), log)
    depth, wobble, log = results["static"]
    assert depth == pytest.approx(push / k_c, rel=0.05)  # f / K_c, eq. (25)
    assert wobble < 5e-6  # no sustained oscillation
    spec = paper_device()
    assert log[:, 12].min() >= spec.actuator.min_tension - 1e-12
    assert log[:, 10].min() >= spec.actuator.min_tension - 0.5
    # Without the feed-forward the controller-side depth is off by the uncompensated weight.
    depth_none = results["none"][0]
    assert abs(depth_none - push / k_c) > 2 * abs(depth - push / k_c)
