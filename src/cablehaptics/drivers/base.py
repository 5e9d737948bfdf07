"""The driver interfaces under :class:`~cablehaptics.drivers.hardware_device.HardwareDevice`.

A hardware device is composed of one force sensor driver and one reel drive driver. Both speak a
real wire protocol (ATI Net F/T RDT over UDP, CiA 402 or ODrive CANSimple over CAN) and convert
their units to the package's SI units and sign conventions here, at the driver boundary:

- forces are those of the user on the handle, in the BASE frame [N] (after tare, the sensor ->
  base rotation and the handle's weight compensation), torques about the sensor origin in the
  base frame [N m];
- payouts are the cable paid out by each reel since the drive's raw zero [m], positive when cable
  pays out; payout rates [m/s] likewise;
- torques commanded to the drives are motor winding torques [N m], positive winds cable in
  (pulls).

Errors are the phase-specific :class:`~cablehaptics.errors.DriverError` subclasses:
:class:`~cablehaptics.errors.DriverNotAvailableError` (missing extra or library),
:class:`~cablehaptics.errors.DriverInitializationError` (bring-up),
:class:`~cablehaptics.errors.DriverIOError` (operation),
:class:`~cablehaptics.errors.DriverTimeoutError` (no answer in time).
"""

from __future__ import annotations

from abc import ABC, abstractmethod
from collections.abc import Sequence
from dataclasses import dataclass

__all__ = ["DriveFeedback", "ForceSensorDriver", "ReelDriveDriver", "WrenchReading"]


@dataclass(frozen=True, slots=True)
class WrenchReading:
    """One force/torque sensor record, converted.

    Attributes:
        force: Force of the user on the handle, base frame [N] (after tare, sensor -> base
            rotation and handle-weight compensation).
        torque: Torque, base frame [N m].
        stamp: ``time.monotonic()`` when the record arrived [s].
        sequence: The record's sequence number (``rdt_sequence``, or a counter).
        fault: ``None``, or ``"status"`` (non-zero status word), ``"stale"`` (no record for the
            configured stale time), ``"saturated"`` (a reading at the configured limit).
        status: The raw status word.
    """

    force: tuple[float, float, float]
    torque: tuple[float, float, float]
    stamp: float
    sequence: int
    fault: str | None
    status: int = 0


class ForceSensorDriver(ABC):
    """A six-axis force/torque sensor under the handle.

    Attributes:
        name: Short name of the driver for messages, e.g. ``"netft"``.
        address: Where the sensor is reached, e.g. ``"127.0.0.1:49152"``.
    """

    name: str
    address: str

    @abstractmethod
    def open(self) -> None:
        """Connect and start streaming.

        Raises:
            DriverNotAvailableError: A library it needs is missing.
            DriverInitializationError: No record arrives, or the sensor refuses to stream.
        """

    @abstractmethod
    def bias(self) -> None:
        """Tare the sensor with the handle free (nobody touching it).

        Raises:
            DriverIOError, DriverTimeoutError: The tare could not be taken.
        """

    @abstractmethod
    def read(self) -> WrenchReading:
        """The newest record; never blocks on the wire. ``fault == "stale"`` when no record
        arrived for the configured stale time."""

    @abstractmethod
    def statistics(self) -> dict[str, int]:
        """Counters since :meth:`open`: ``received``, ``lost``, ``out_of_order``, ``bad``."""

    @abstractmethod
    def close(self) -> None:
        """Stop streaming and release the socket; idempotent."""


@dataclass(frozen=True, slots=True)
class DriveFeedback:
    """The feedback of every drive for one period.

    Attributes:
        payout: Cable paid out by each reel since the drive's raw zero [m], positive pays out
            (counts -> m through counts per turn, reel radius and the drive's direction sign).
        payout_rate: Its rate [m/s], positive pays out.
        fault: ``None``, or a text naming the drive and its fault (e.g. the EMCY code).
        statuswords: The drives' raw status words (0x6041), when the protocol has them.
        torque_commanded: The winding torque each drive was sent this period, as the drive
            received it (after the protocol's rounding and clamping) [N m], positive pulls;
            empty when the drives report no torque.
        torque_actual: The winding torque each drive reports it produces (CiA 402 torque
            actual 0x6077, ODrive torque estimate) [N m], positive pulls; empty when not
            mapped. A drive that does not follow its commands shows here.
    """

    payout: tuple[float, ...]
    payout_rate: tuple[float, ...]
    fault: str | None
    statuswords: tuple[int, ...] = ()
    torque_commanded: tuple[float, ...] = ()
    torque_actual: tuple[float, ...] = ()


class ReelDriveDriver(ABC):
    """The set of reel drives (one per cable) on one bus, exchanged synchronously each period.

    Attributes:
        name: Short name for messages, e.g. ``"cia402"``.
        address: Where the bus is reached, e.g. ``"socketcand 127.0.0.1:29536 can0"``.
        n_drives: Number of drives (= cables), in cable order.
    """

    name: str
    address: str
    n_drives: int

    @abstractmethod
    def open(self) -> None:
        """Connect, reset the nodes (NMT), write and read back the PDO mapping, configure the
        heartbeat consumer and check the bus load.

        Raises:
            DriverNotAvailableError: python-can / canopen missing.
            DriverInitializationError: A node does not answer, the mapping read back differs,
                or the bus load is over the safe limit.
        """

    @abstractmethod
    def enable(self) -> None:
        """Bring every drive to Operation Enabled at zero torque.

        Raises:
            DriverInitializationError: A drive refuses a state transition or the mode.
        """

    @abstractmethod
    def cycle(self, torques: Sequence[float]) -> DriveFeedback:
        """One period: send the winding torques [N m] (positive pulls), then SYNC, then wait for
        the feedback of every drive.

        Raises:
            DriverTimeoutError: A drive's feedback did not arrive within the configured timeout.
            DriverIOError: The bus failed.
        """

    @abstractmethod
    def quick_stop(self) -> None:
        """Command every drive to quick stop (torque off, brake where fitted)."""

    @abstractmethod
    def disable(self) -> None:
        """Bring every drive to Switch On Disabled, torque off."""

    @abstractmethod
    def close(self) -> None:
        """Zero torque, disable, disconnect; idempotent."""
