"""The velocity-command loop of the bandwidth experiment against the controller's own step."""

import math

import numpy as np
import pytest

from cablehaptics.environment import Scene
from cablehaptics.errors import ConfigurationError
from cablehaptics.experiments.recording import record_closed_loop
from cablehaptics.experiments.scenarios import build_session
from cablehaptics.experiments.velocity_command import VelocityCommandLoop, sine_command


@pytest.mark.parametrize("feedforward", ["none", "static", "full"])
def test_constant_command_gives_the_controllers_torques(feedforward):
    # An undamped free model with no force keeps its velocity: the controller's step then
    # commands exactly what the velocity loop does for that constant velocity command.
    v = (0.03, -0.02, 0.01)
    scene = Scene([], mass=0.5, damping=0.0)
    session = build_session(scene, hand=None, controller_options={"feedforward": feedforward})
    controller = session.controller
    controller.reset(session.start_position, v)
    loop = VelocityCommandLoop(controller, lambda t: v, session.start_position)
    dev = session.device
    lengths = dev.read_cable_lengths()
    rates = [0.01, -0.02, 0.005, 0.0]
    ours = loop.step(lengths, rates, (0.0, 0.0, 0.0))
    theirs = controller.step(lengths, rates, (0.0, 0.0, 0.0))
    assert theirs.model_velocity == pytest.approx(v, abs=1e-12)
    np.testing.assert_allclose(ours.position, theirs.position, atol=1e-9)
    # The controller's J is the one of its last Gauss-Newton iterate (a step of ~um before the
    # answer): the same to about 1e-6.
    np.testing.assert_allclose(ours.desired_cable_velocities, theirs.desired_cable_velocities,
                               atol=1e-5)
    np.testing.assert_allclose(ours.torques, theirs.torques, atol=1e-4)
    assert max(abs(t) for t in theirs.torques) > 0.05  # not trivially zero


def test_slow_sine_is_followed_and_bad_input_is_refused():
    session = build_session("free", hand=None)
    f, amp = 2.0, 0.05
    loop = VelocityCommandLoop(session.controller, sine_command(amp, f), session.start_position)
    rec = record_closed_loop(session.device, loop, 1.0, dt=session.dt)
    assert np.allclose(rec.model_velocity[:, 1:], 0.0)
    # The platform moved by the integral of the command: amp / (2 pi f) peak to peak x 2.
    x = rec.true_position[:, 0] - rec.true_position[0, 0]
    assert np.ptp(x) == pytest.approx(2 * amp / (2 * math.pi * f), rel=0.1)
    with pytest.raises(ConfigurationError, match="controller"):
        VelocityCommandLoop(object(), sine_command(amp, f), session.start_position)
    with pytest.raises(ConfigurationError, match="command"):
        VelocityCommandLoop(session.controller, 3.0, session.start_position)
