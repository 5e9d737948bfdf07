"""A recorded closed-loop run: the signals the experiments measure, sampled every control step.

:func:`record_closed_loop` drives a :class:`~cablehaptics.device.Device` with an
``AdmittanceController`` in the same order as the runtime's loop (sample the encoders and the
sensor, compute one control step, command the torques, let the device advance one period), as
fast as the computer allows, and keeps every signal an experiment needs: the controller's outputs
and the simulated device's ground truth from ``diagnostics()``. It can also add a scripted force
to the sensor reading, which is how the bandwidth experiment commands a velocity to the admittance
model.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field

import numpy as np
from numpy.typing import NDArray

from ..device.interface import Device
from ..errors import ConfigurationError, DeviceError

__all__ = ["Recording", "record_closed_loop"]


@dataclass(frozen=True)
class Recording:
    """Signals of one closed-loop run, one row per control step (before the device advances).

    Attributes:
        time: Device time at each sample [s], shape (n,).
        position: Platform position from forward kinematics of the encoders, base frame [m],
            shape (n, 3).
        true_position: True position of the handle point P (simulated device), base frame [m],
            shape (n, 3); equal to ``position`` if the device reports no ground truth.
        model_velocity: Admittance model velocity x_dot commanded this step, base frame [m/s],
            shape (n, 3).
        sensor_force: Force the controller used as f_s (sensor plus any injected force), base
            frame [N], shape (n, 3).
        contact_force: Summed contact force f_c, base frame [N], shape (n, 3).
        in_contact: Whether any object was in contact, shape (n,).
        penetration: Deepest penetration (>= 0) [m], shape (n,).
        torques: Commanded (saturated) winding torques [N m], shape (n, m).
        tensions: True cable tensions [N], shape (n, m), or NaN if the device does not report them.
        hand_force: True force of the hand on the handle, base frame [N], shape (n, 3), or the
            sensor force if the device does not report it.
        dt: Control period [s].
        extra: Further ``diagnostics()`` signals asked for by name, each an array with one row
            per step (NaN where the device did not report it).
    """

    time: NDArray[np.float64]
    position: NDArray[np.float64]
    true_position: NDArray[np.float64]
    model_velocity: NDArray[np.float64]
    sensor_force: NDArray[np.float64]
    contact_force: NDArray[np.float64]
    in_contact: NDArray[np.bool_]
    penetration: NDArray[np.float64]
    torques: NDArray[np.float64]
    tensions: NDArray[np.float64]
    hand_force: NDArray[np.float64]
    dt: float
    extra: dict[str, NDArray[np.float64]] = field(default_factory=dict)

    @property
    def true_velocity(self) -> NDArray[np.float64]:
        """Velocity of P from central differences of ``true_position``, base frame [m/s], (n, 3)."""
        return np.gradient(self.true_position, self.dt, axis=0)

    def __len__(self) -> int:
        return int(self.time.size)


def record_closed_loop(
    device: Device,
    controller,
    duration: float,
    *,
    dt: float,
    injected_force: Callable[[float], tuple[float, float, float]] | None = None,
    stop: Callable[[float, object], bool] | None = None,
    extra: Sequence[str] = (),
) -> Recording:
    """Run the closed loop for ``duration`` seconds and record it.

    Args:
        device: The device (usually a ``SimulatedDevice``), at its start pose.
        controller: An ``AdmittanceController`` already reset to the device's start pose; its
            ``step(lengths, cable_velocities, sensor_force)`` returns a ``ControlOutput``.
        duration: Simulated time to run [s].
        dt: Control period [s]; the device advances by dt each step.
        injected_force: Optional function of time [s] returning a force [N, base frame] added to
            the sensor reading before the controller sees it.
        stop: Optional predicate ``stop(t, output)`` ending the run early (for example when the
            platform leaves the workspace).
        extra: Names of further ``diagnostics()`` signals to record (for example
            ``"platform_tilt"`` of the rigid plant).

    Returns:
        The recording (possibly shorter than ``duration`` if ``stop`` fired).

    Raises:
        ConfigurationError: If duration or dt is not positive.
        DeviceError: If the device returns non-finite lengths (a diverged simulation).
    """
    if not (isinstance(duration, int | float) and duration > 0 and math.isfinite(duration)):
        raise ConfigurationError("duration", duration, "a positive number of seconds")
    if not (isinstance(dt, int | float) and dt > 0 and math.isfinite(dt)):
        raise ConfigurationError("dt", dt, "a positive control period [s]")
    steps = max(1, round(duration / dt))
    m = device.n_cables
    time, pos, true_pos, vel, fs, fc, contact, pen, tau, ten, hand = ([] for _ in range(11))
    nan_m = (math.nan,) * m
    extras: dict[str, list] = {name: [] for name in extra}
    for _ in range(steps):
        t = device.time()
        lengths = device.read_cable_lengths()
        if not all(math.isfinite(v) for v in lengths):
            raise DeviceError(f"the device returned non-finite cable lengths at t = {t:.4f} s")
        rates = device.read_cable_velocities()
        force = device.read_force()
        if injected_force is not None:
            fx, fy, fz = injected_force(t)
            force = (force[0] + fx, force[1] + fy, force[2] + fz)
        out = controller.step(lengths, rates, force)
        device.command_torques(out.torques)
        diag = device.diagnostics()
        time.append(t)
        pos.append(out.position)
        true_pos.append(tuple(diag.get("true_position", out.position)))
        vel.append(out.model_velocity)
        fs.append(force)
        fc.append(out.contact_force)
        contact.append(out.in_contact)
        pen.append(out.penetration)
        tau.append(tuple(out.torques))
        ten.append(tuple(diag.get("tensions", nan_m)))
        hand.append(tuple(diag.get("hand_force", force)))
        for name, values in extras.items():
            values.append(diag.get(name, math.nan))
        if stop is not None and stop(t, out):
            break
        device.advance(dt)
    return Recording(
        time=np.array(time),
        position=np.array(pos, dtype=float),
        true_position=np.array(true_pos, dtype=float),
        model_velocity=np.array(vel, dtype=float),
        sensor_force=np.array(fs, dtype=float),
        contact_force=np.array(fc, dtype=float),
        in_contact=np.array(contact, dtype=bool),
        penetration=np.array(pen, dtype=float),
        torques=np.array(tau, dtype=float),
        tensions=np.array(ten, dtype=float),
        hand_force=np.array(hand, dtype=float),
        dt=float(dt),
        extra={name: np.array(values, dtype=float) for name, values in extras.items()},
    )
