"""The runtime with the real controller and simulated device: faults, free-space response."""

import numpy as np
import pytest

import cablehaptics as ch
from cablehaptics.environment import builtin_scene
from cablehaptics.experiments.scenarios import build_session, run_session
from cablehaptics.simulation import HandModel


def _balance_point(spec):
    """Where equal cable tensions cancel: the geometric median of the effective anchors.

    Computed independently by Weiszfeld's iteration; there sum_i u_i = 0, so the minimum
    tensions the saturation of eq. (23) leaves on every cable push the platform nowhere.
    """
    b = spec.mechanism.effective_anchors
    x = b.mean(axis=0)
    for _ in range(300):
        w = 1.0 / np.linalg.norm(b - x, axis=1)
        x = (b * w[:, None]).sum(axis=0) / w.sum()
    return x


@pytest.mark.parametrize(
    ("fault", "params", "action", "stops"),
    [
        ("sensor_nan", {}, "hold", False),
        ("sensor_stale", {}, "hold", False),
        ("sensor_saturated", {}, "hold", False),
        ("encoder_jump", {"cable": 1, "size": 0.01}, "stop", True),
        ("cable_slack", {"cable": 2}, "stop", True),
    ],
)
def test_injected_device_faults_get_their_behaviour(fault, params, action, stops):
    session = build_session("box_sphere", hand=HandModel.holding())
    session.device.schedule_fault(fault, 0.2, **params)
    res = run_session(session, None, duration=0.6)
    first = res.events[0]
    assert first["name"] == fault and first["action"] == action
    tau = res.log.per_cable("torque_command")
    spec = session.spec
    k = first["step"]
    if fault == "sensor_stale":
        assert 200 + 45 <= k <= 200 + 50  # 50 identical readings (the sensor has noise)
    elif fault == "cable_slack":
        assert 200 < k <= 250  # the detached reel is found within 50 ms
        assert first["detail"]["fk_residual"] > session.supervisor.slack_residual
    else:
        assert k == 200
    assert np.all(tau[:k] >= spec.min_torque - 1e-15)
    if stops:
        assert res.stopped_by == fault
        assert res.n_steps == k + 200  # ramp_time 0.2 s to zero torque, then the loop ends
        np.testing.assert_array_equal(tau[-1], 0.0)
        assert np.all(np.diff(tau[k:], axis=0) <= 1e-12)  # monotone ramp down
    else:
        assert res.stopped_by is None and res.n_steps == 600
        np.testing.assert_array_equal(tau[k:], spec.min_torque)  # hold at minimum tension
        # The device's own ground truth: the hold settles every cable at the minimum tension
        # (after the transient of the torque step, in which a cable may go briefly slack).
        np.testing.assert_allclose(
            res.log.per_cable("tension")[-50:], spec.actuator.min_tension, rtol=0.2
        )


def test_leaving_the_workspace_ramps_to_minimum_tension():
    spec = ch.paper_device()
    start = spec.home_position()
    far = start + np.array([0.0, 0.0, -0.9])  # well below the lower anchors
    hand = HandModel.following([(0.0, tuple(start)), (1.5, tuple(far))], stiffness=600.0)
    session = build_session("free", hand=hand, supervisor_options={"ramp_time": 0.1})
    res = run_session(session, None, duration=2.0)
    ev = next(e for e in res.events if e["name"] == "workspace_exit")
    assert ev["action"] == "ramp"
    assert session.spec.mechanism.contains(ev["detail"]["position"])  # still inside, in margin
    tau = res.log.per_cable("torque_command")
    np.testing.assert_allclose(tau[ev["step"] + 100 :], session.spec.min_torque)


def test_closed_loop_free_space_matches_the_admittance_model():
    """A constant force on the handle, free space, from the balance point, no real gravity.

    The admittance model m_p xdd + c xd = F (eq. 15) from rest gives
    xd(t) = F / c (1 - exp(-c t / m_p)) and x(t) = x0 + F / c (t - m_p / c (1 - exp(-c t / m_p))).
    Stated tolerances: the controller's model velocity (driven by the simulated sensor: noise
    0.05 N, 500 Hz bandwidth, and the handle inertia it subtracts while the platform accelerates)
    within 0.015 m/s (6 % of |F| / c); the platform's
    true position within 0.03 m over a 0.145 m travel (the P velocity loop with the
    minimum-tension saturation lags the model, as Section IV-A says it may) and moving within 25
    degrees of F.
    """
    spec = ch.paper_device()
    scene = builtin_scene("free")
    m, c = scene.mass, scene.damping
    force = np.array([1.0, 0.5, -0.5])
    session = build_session(
        scene,
        hand=HandModel.pushing(lambda t: tuple(force)),
        start_position=_balance_point(spec),
        device_options={"gravity": False},
    )
    res = run_session(session, None, duration=0.6)
    log = res.log
    t = log.time
    decay = 1.0 - np.exp(-c * (t + session.dt) / m)  # the model has integrated one step at t
    v_model = np.outer(decay, force / c)
    np.testing.assert_allclose(log.vector("v"), v_model, atol=0.015)
    x0 = session.start_position
    x_model = x0 + np.outer(t - m / c * (1.0 - np.exp(-c * t / m)), force / c)
    travel = x_model[-1] - x0
    err = np.linalg.norm(log.vector("true_p") - x_model, axis=1)
    assert np.linalg.norm(travel) == pytest.approx(0.1454, abs=1e-3)
    assert err.max() < 0.03
    moved = log.vector("true_p")[-1] - x0
    cos = moved @ force / np.linalg.norm(moved) / np.linalg.norm(force)
    assert np.degrees(np.arccos(cos)) < 25.0
    # The encoders' FK agrees with the truth to the cables' stretch (sub-mm here).
    assert np.abs(log.vector("p") - log.vector("true_p")).max() < 1e-3
    assert res.events == []
