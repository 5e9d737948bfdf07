"""The :class:`Controller` protocol: what :func:`~cablehaptics.runtime.run_loop` asks of a
controller (the :class:`~cablehaptics.control.AdmittanceController` is one).

Structural typing (:class:`typing.Protocol`): any object with a matching ``step`` is a
controller; nothing needs to derive from these classes.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Protocol, runtime_checkable

__all__ = ["ControlResult", "Controller"]


@runtime_checkable
class ControlResult(Protocol):
    """One step's output, as the loop logs it (all vectors base frame, SI units).

    Attributes: ``position`` (3) [m] (the FK estimate of P), ``model_velocity`` (3) [m/s],
    ``sensor_force``, ``gravity_force``, ``contact_force``, ``total_force`` (3 each) [N],
    ``in_contact`` (0/1), ``penetration`` [m], ``fk_residual`` [m] (RMS length residual),
    ``fk_iterations``, ``desired_cable_velocities`` (m) [m/s], ``torques_unsaturated`` (m) and
    ``torques`` (m) [N m] (winding torques, positive pulls).
    """

    position: Sequence[float]
    model_velocity: Sequence[float]
    sensor_force: Sequence[float]
    gravity_force: Sequence[float]
    contact_force: Sequence[float]
    total_force: Sequence[float]
    in_contact: float
    penetration: float
    fk_residual: float
    fk_iterations: float
    desired_cable_velocities: Sequence[float]
    torques_unsaturated: Sequence[float]
    torques: Sequence[float]


@runtime_checkable
class Controller(Protocol):
    """A controller the loop can run: one ``step`` per control period."""

    def step(
        self,
        lengths: Sequence[float],
        cable_velocities: Sequence[float],
        sensor_force: Sequence[float],
    ) -> ControlResult:
        """One control period.

        Args:
            lengths: Encoder cable lengths rho_i [m] (m floats).
            cable_velocities: Cable rates rho_dot_i [m/s], positive pays out.
            sensor_force: The user's force on the handle, base frame [N].

        Returns:
            The step's :class:`ControlResult`; its ``torques`` are commanded.

        Raises:
            CableHapticsError: The step failed (e.g. forward kinematics did not converge); the
                supervisor turns it into a ``controller_error`` stop.
        """
        ...
