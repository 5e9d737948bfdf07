"""Hardware drivers: the driver interfaces, their configuration and :class:`HardwareDevice`.

Nothing heavy is imported here: the protocol drivers (``netft``, ``cia402``, ``odrive``) and
python-can / canopen are imported only when a device is opened.
"""

from .base import DriveFeedback, ForceSensorDriver, ReelDriveDriver, WrenchReading

__all__ = ["DriveFeedback", "ForceSensorDriver", "ReelDriveDriver", "WrenchReading"]
