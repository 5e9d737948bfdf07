"""cablehaptics: design, self-calibrate, simulate and run admittance-controlled cable haptics.

The data flow is device spec -> kinematics -> control loop (sensor force, environment,
admittance, Jacobian, velocity law, saturation, torques) -> log -> experiments and report, with
calibration feeding back into the device spec. Units are SI throughout; see
:mod:`cablehaptics.kinematics.mechanism` for frames and :mod:`cablehaptics.device.spec` for the
drive-train sign conventions.
"""

from .device import (
    ActuatorSpec,
    CableSpec,
    Device,
    DeviceSpec,
    PlatformSpec,
    ReelSpec,
    SensorSpec,
    load_device,
    paper_device,
)
from .errors import (
    CableHapticsError,
    CalibrationError,
    ConfigurationError,
    DeviceError,
    KinematicsError,
    SafetyError,
)
from .kinematics import ForwardKinematicsResult, Mechanism

__version__ = "0.1.0"

__all__ = [
    "ActuatorSpec",
    "CableHapticsError",
    "CableSpec",
    "CalibrationError",
    "ConfigurationError",
    "Device",
    "DeviceError",
    "DeviceSpec",
    "ForwardKinematicsResult",
    "KinematicsError",
    "Mechanism",
    "PlatformSpec",
    "ReelSpec",
    "SafetyError",
    "SensorSpec",
    "__version__",
    "load_device",
    "paper_device",
]
