"""The device: its specification (geometry and parameters) and the interface to a device."""

from .interface import Device
from .spec import (
    ActuatorSpec,
    CableSpec,
    DeviceSpec,
    PlatformSpec,
    ReelSpec,
    SensorSpec,
    load_device,
    paper_device,
)

__all__ = [
    "ActuatorSpec",
    "CableSpec",
    "Device",
    "DeviceSpec",
    "PlatformSpec",
    "ReelSpec",
    "SensorSpec",
    "load_device",
    "paper_device",
]
