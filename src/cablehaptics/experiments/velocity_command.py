"""The velocity loop G_c alone, driven by a velocity command: the paper's bandwidth test.

Section V: "the device was subjected to a sinusoidal velocity command of increasing frequency,
without any human intervention". The command is the input of the low-level velocity loop
(Fig. 5), not a force on the admittance model: :class:`VelocityCommandLoop` replaces the
admittance model's velocity xd by a scripted v(t) and keeps the rest of the controller's step,
built from its public pieces: forward kinematics of the encoder lengths, rho_dot_d = J v (eq. 20),
tau = r t_ff + K_p (rho_dot - rho_dot_d) [+ tau_ff] (eq. 21) and the saturation of eq. (23), with
the controller's own force feed-forward t_ff (sensor force, platform weight, and with
``"inertial"`` the platform's share -m a of the command's acceleration) and reel term.

Why not a force injected into the sensor reading (which drives the admittance model to any
velocity)? With a force feed-forward (``"static"``, and the default ``"full"``) the controller
balances the sensor force with the cables, so an injected force is also pushed onto the real
platform as if a hand applied it: the platform is then driven twice (measured: +2.5 dB at 20 Hz
without a hand). A real force source on the handle (a shaker) pushes the platform directly, past
the loop (+1.4 dB at 5 Hz with the paper's law). Commanding the velocity loop measures the loop.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence

from ..control import AdmittanceController
from ..control.controller import ControlOutput
from ..errors import ConfigurationError, KinematicsError

__all__ = ["VelocityCommandLoop", "sine_command"]

_ZERO3 = (0.0, 0.0, 0.0)


class VelocityCommandLoop:
    """A controller-like object whose ``step`` tracks a scripted velocity command.

    Args:
        controller: The ``AdmittanceController`` whose gains, limits, feed-forward and
            kinematics are used; its admittance model is bypassed.
        command: v(t), the commanded platform velocity at time t [s], base frame [m/s].
        start_position: The platform's start pose, base frame [m] (the FK warm start).

    The command of step k (at t_k = k dt) is v(t_k + dt), the velocity to reach by the end of
    the period, and its acceleration (v(t_k + dt) - v(t_k)) / dt, the controller's convention.
    """

    def __init__(
        self,
        controller: AdmittanceController,
        command: Callable[[float], Sequence[float]],
        start_position: Sequence[float],
    ) -> None:
        if not isinstance(controller, AdmittanceController):
            raise ConfigurationError("controller", controller, "an AdmittanceController")
        if not callable(command):
            raise ConfigurationError("command", command, "a function of time [s] -> 3 floats")
        self._c = controller
        self._command = command
        self._dt = controller.dt
        self._k = 0
        self._x, self._y, self._z = (float(v) for v in start_position)
        self._fk = controller.spec.mechanism.fk_floats_jacobian
        try:  # whether the controller has a force feed-forward (static and/or inertial)
            controller.feedforward_tensions((self._x, self._y, self._z), _ZERO3)
            self._static = True
        except ConfigurationError:
            self._static = False
        self._radius = controller.spec.reel.radius

    def step(
        self,
        lengths: Sequence[float],
        cable_velocities: Sequence[float],
        sensor_force: Sequence[float],
    ) -> ControlOutput:
        """One control period (the ``AdmittanceController.step`` interface)."""
        c = self._c
        dt = self._dt
        t = self._k * dt
        v0 = tuple(float(v) for v in self._command(t))
        v = tuple(float(u) for u in self._command(t + dt))
        a = tuple((p - q) / dt for p, q in zip(v, v0, strict=True))
        x, y, z, rms, iterations, converged, units, _ = self._fk(
            lengths, self._x, self._y, self._z, 1e-6, 20
        )
        if not converged:
            raise KinematicsError(f"velocity command: forward kinematics failed at t = {t:.4f} s",
                                  lengths=list(lengths), residual=rms)
        p = (x, y, z)
        desired = [ux * v[0] + uy * v[1] + uz * v[2] for ux, uy, uz in units]
        kp = c.velocity_gain
        raw = [kp * (rd - d) for rd, d in zip(cable_velocities, desired, strict=True)]
        tensions: tuple[float, ...] = ()
        if self._static:
            tensions = tuple(float(s) for s in c.feedforward_tensions(p, sensor_force, a))
            raw = [r + self._radius * s for r, s in zip(raw, tensions, strict=True)]
        ff = c.feedforward_torques(p, v, a)
        raw = [r + float(f) for r, f in zip(raw, ff, strict=True)]
        lo, hi = c.min_torque, c.max_torque
        torques = tuple(lo if not r > lo else (hi if r > hi else r) for r in raw)
        self._x, self._y, self._z = x, y, z
        self._k += 1
        fs = tuple(float(f) for f in sensor_force)
        return ControlOutput(p, v, fs, _ZERO3, _ZERO3, fs, False, 0.0, tuple(desired),
                             tuple(raw), torques, rms, iterations, tensions)


def sine_command(amplitude: float, frequency: float, axis: int = 0):
    """v(t) = amplitude sin(2 pi f t) along base axis ``axis`` [m/s]."""
    w = 2.0 * math.pi * frequency

    def command(t: float) -> tuple[float, float, float]:
        out = [0.0, 0.0, 0.0]
        out[axis] = amplitude * math.sin(w * t)
        return (out[0], out[1], out[2])

    return command
