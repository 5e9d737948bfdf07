"""The exception hierarchy of cablehaptics.

Every error the library raises on purpose derives from :class:`CableHapticsError`, so that a caller
can catch the library's errors in one clause. Errors about bad input also derive from
:class:`ValueError`. Each error carries its data as attributes and says them in its message: the
field, the value and what was expected.
"""

from __future__ import annotations

from typing import Any

__all__ = [
    "CableHapticsError",
    "CalibrationError",
    "ConfigurationError",
    "DeviceError",
    "DriverError",
    "DriverIOError",
    "DriverInitializationError",
    "DriverNotAvailableError",
    "DriverTimeoutError",
    "KinematicsError",
    "OutputError",
    "SafetyError",
]


class CableHapticsError(Exception):
    """Base class of every error raised by cablehaptics."""


class ConfigurationError(CableHapticsError, ValueError):
    """A device spec, scene, script or argument is malformed.

    Attributes:
        field: Dotted name of the offending field, for example ``"geometry.anchors"``.
        value: The value that was given (possibly abbreviated).
        expected: What would have been accepted.
        source: The file the field came from, or ``None`` for values given in code.
    """

    def __init__(
        self,
        field: str,
        value: Any,
        expected: str,
        *,
        source: str | None = None,
    ) -> None:
        self.field = field
        self.value = value
        self.expected = expected
        self.source = source
        shown = _abbreviate(value)
        where = f"{_one_line(source)}: " if source else ""
        super().__init__(f"{where}{_one_line(field)} = {shown}: expected {_one_line(expected)}")


class KinematicsError(CableHapticsError):
    """Forward kinematics did not converge, or a pose is outside the model's domain.

    Attributes:
        lengths: The cable lengths that were given [m], or ``None``.
        residual: RMS cable-length residual at the last iterate [m], or ``None``.
    """

    def __init__(
        self,
        message: str,
        *,
        lengths: Any = None,
        residual: float | None = None,
    ) -> None:
        self.lengths = lengths
        self.residual = residual
        super().__init__(message)


class CalibrationError(CableHapticsError):
    """Calibration data are unusable, or the identification did not converge.

    Attributes:
        status: Solver status code, when the solver ran, else ``None``.
        cost: Last value of the cost function, when the solver ran, else ``None``.
    """

    def __init__(self, message: str, *, status: int | None = None, cost: float | None = None):
        self.status = status
        self.cost = cost
        super().__init__(message)


class DeviceError(CableHapticsError):
    """A device (simulated or hardware) failed to read or to accept a command."""


class DriverError(DeviceError):
    """A hardware driver failed. The base of the phase-specific driver errors below.

    Attributes:
        device: Name of the device or driver, for example ``"netft"`` or ``"cia402 node 3"``.
        address: Where it was reached, for example ``"127.0.0.1:49152"`` or ``"socketcand
            127.0.0.1:29536 can0"``, or ``None``.
        expected: What the driver expected and did not get, or ``None``.
        code: A device error code (an EMCY code, a status word), or ``None``.
    """

    def __init__(
        self,
        message: str,
        *,
        device: str,
        address: str | None = None,
        expected: str | None = None,
        code: int | None = None,
    ) -> None:
        self.device = device
        self.address = address
        self.expected = expected
        self.code = code
        where = f" at {address}" if address else ""
        wanted = f": expected {expected}" if expected else ""
        coded = f" (code 0x{code:04X})" if code is not None else ""
        super().__init__(f"{device}{where}: {message}{wanted}{coded}")


class DriverNotAvailableError(DriverError):
    """A driver cannot be used here: its optional extra or library is missing, or the backend
    name is unknown. The message says the command that fixes it."""


class DriverInitializationError(DriverError):
    """A driver was reachable but could not be configured or brought up (wrong mapping read
    back, a drive that refuses a mode, no answer to the first request, a bus load too high)."""


class DriverIOError(DriverError):
    """A driver failed during operation: a malformed packet, a lost link, a drive fault."""


class DriverTimeoutError(DriverError, TimeoutError):
    """A driver waited longer than its configured time for an answer from the device."""


class SafetyError(CableHapticsError):
    """The safety supervisor stopped the loop.

    Attributes:
        event: Name of the event that stopped the loop, for example ``"cable_slack"``.
    """

    def __init__(self, message: str, *, event: str) -> None:
        self.event = event
        super().__init__(message)


class OutputError(CableHapticsError, OSError):
    """An output file or directory could not be written (disk full, no permission, in use).

    Attributes:
        path: The file or directory.
        reason: Why, in words ("no space left on the device").
        errno_code: The operating system's error number, or ``None``.
    """

    def __init__(self, path: str, reason: str, *, errno_code: int | None = None) -> None:
        self.path = path
        self.reason = reason
        self.errno_code = errno_code
        super().__init__(f"{path}: cannot write: {reason}")

    def __str__(self) -> str:
        return f"{self.path}: cannot write: {self.reason}"


def _one_line(text: Any) -> str:
    """``text`` as given when it is printable, else with its control characters escaped (a
    field named by a file's key may hold a newline): the message stays one line."""
    text = str(text)
    return text if text.isprintable() else text.encode("unicode_escape").decode("ascii")


def _abbreviate(value: Any, limit: int = 120) -> str:
    if isinstance(value, str):
        return repr(value)  # names and paths are shown whole
    text = " ".join(repr(value).split())  # one line, even for a numpy array
    return text if len(text) <= limit else text[: limit - 3] + "..."
