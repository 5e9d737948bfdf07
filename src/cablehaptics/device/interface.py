"""The device interface: the one boundary between the control loop and a device.

A simulated device and every hardware driver implement :class:`Device`. The runtime talks to a
device only through these methods, so it cannot tell a simulation from hardware.

Conventions (see :mod:`cablehaptics.device.spec` for the drive-train signs):

- Cable lengths come from the encoders: rho_i = rho_i0 + (length paid out since initialisation)
  [m].
- Cable velocities rho_dot_i [m/s] are positive when cable i pays out (gets longer).
- The force is the one the user applies to the handle, as the sensor reports it, in the base frame
  [N] (a driver rotates the sensor's own frame into the base frame).
- Torques are motor winding torques [N m]: positive winds cable in, i.e. pulls.

One control period is: ``read_*`` (sample), compute, ``command_torques``, then ``advance(dt)``.
A simulated device integrates its physics over ``dt`` in ``advance``; a hardware device's time
passes by itself, so its ``advance`` only books the period (the runtime paces to the wall clock).
"""

from __future__ import annotations

from abc import ABC, abstractmethod
from collections.abc import Sequence

__all__ = ["Device"]


class Device(ABC):
    """Abstract device: encoders, force sensor, motors and a clock."""

    #: Whether ``advance`` integrates a model (True) or real time passes by itself (False).
    simulated: bool = False

    @property
    @abstractmethod
    def n_cables(self) -> int:
        """Number of cables m. Raises nothing."""

    @abstractmethod
    def read_cable_lengths(self) -> list[float]:
        """Encoder cable lengths rho_i [m], m floats: this period's sample (every read within a
        period returns the same values).

        Raises:
            DeviceError: The device is closed or was never activated (a hardware device; a
                simulated device keeps returning its last sample). A drive fault is not raised
                here: a hardware device reports it as NaN lengths and in :meth:`fault`, so that
                the safety supervisor takes its defined safe action.
        """

    @abstractmethod
    def read_cable_velocities(self) -> list[float]:
        """Cable length rates rho_dot_i [m/s], as the drives estimate them, m floats.

        Raises:
            DeviceError: As :meth:`read_cable_lengths`.
        """

    @abstractmethod
    def read_force(self) -> tuple[float, float, float]:
        """Force applied by the user on the handle, base frame [N], as the sensor reads it.

        Raises:
            DeviceError: As :meth:`read_cable_lengths`. A sensor fault (status word, stale
                stream, saturation) is reported as NaN force and in :meth:`fault`, not raised.
        """

    @abstractmethod
    def command_torques(self, torques: Sequence[float]) -> None:
        """Command winding torques tau_i [N m] (positive pulls), held until the next command.

        Raises:
            DeviceError: Not m torques, a non-finite torque, or the device is closed.
        """

    @abstractmethod
    def advance(self, dt: float) -> None:
        """Let the device move on by one control period dt [s].

        A simulated device integrates over dt; a hardware device exchanges the period's
        commands and feedback with the drives and the sensor (its time passes by itself).

        Raises:
            DeviceError: dt is not the device's control period, or the device is closed.
            DriverTimeoutError: A hardware device's drives did not answer within their timeout.
            DriverIOError: A hardware device's bus or socket failed.
        """

    @abstractmethod
    def time(self) -> float:
        """Device clock [s]: simulated time, or seconds since the device was activated (a
        hardware device counts control periods, so the log's time is the period count times
        dt). Raises nothing."""

    def read_sample(
        self,
    ) -> tuple[float, Sequence[float], Sequence[float], tuple[float, float, float]]:
        """This period's sample in one call: ``(time(), read_cable_lengths(),
        read_cable_velocities(), read_force())``, what the control loop reads each period. This
        default calls the four; a device may override it with a cheaper form that gives the
        same values (any sequences of the same floats). Raises what they raise."""
        return (self.time(), self.read_cable_lengths(), self.read_cable_velocities(),
                self.read_force())

    def diagnostics(self) -> dict[str, object]:
        """Extra signals for the log, by name (floats or tuples of floats); empty by default.

        A simulated device reports its ground truth here (true position, cable tensions, applied
        torques, the hand's force); a hardware driver may report drive currents or temperatures.
        The control loop never uses these values, only the log does.
        """
        return {}

    def diagnostics_values(self) -> tuple[float, ...]:
        """The values of :meth:`diagnostics` as one flat tuple, in its key order (each vector's
        components in order): what the log records each period. This default flattens the dict;
        a device may override it with a cheaper form that gives the same values."""
        out: list[float] = []
        for value in self.diagnostics().values():
            if isinstance(value, int | float):
                out.append(value)
            else:
                out.extend(value)  # type: ignore[call-overload]
        return tuple(out)

    def fault(self) -> str | None:
        """The device's latched fault, as a text naming the part and the fault (a drive's EMCY
        code, a sensor's status word, a stale stream), or ``None``; the safety supervisor
        checks it. A simulated device has none (its faults show in the readings). Raises
        nothing."""
        return None

    def close(self) -> None:  # noqa: B027 - optional hook, a no-op by default
        """Release the hardware: command zero torque, disable the drives, disconnect.
        Idempotent: a second call does nothing.

        Raises:
            Nothing on hardware errors (they are logged in :meth:`fault` and swallowed, so that
            a failing device still gets its zero-torque command and the rest is released).
        """

    def __enter__(self) -> Device:
        """The device itself; ``with`` closes it on leaving."""
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()
