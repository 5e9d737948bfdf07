"""cablehaptics: design, self-calibrate, simulate and run admittance-controlled cable haptics.

The data flow is device spec -> kinematics -> control loop (sensor force, environment,
admittance, Jacobian, velocity law, saturation, torques) -> log -> experiments and report, with
calibration feeding back into the device spec. Units are SI throughout; see
:mod:`cablehaptics.kinematics.mechanism` for frames and :mod:`cablehaptics.device.spec` for the
drive-train sign conventions.
"""

from .calibration import CalibrationResult, Gauge, calibrate, minimum_poses, synthesize
from .control import AdmittanceController, AdmittanceModel, ControlOutput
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
from .device.backends import open_device
from .environment import Box, Plane, Scene, Shape, Sphere, builtin_scene, load_scene
from .errors import (
    CableHapticsError,
    CalibrationError,
    ConfigurationError,
    DeviceError,
    DriverError,
    DriverInitializationError,
    DriverIOError,
    DriverNotAvailableError,
    DriverTimeoutError,
    KinematicsError,
    SafetyError,
)
from .kinematics import (
    ForceBall,
    ForcePolytope,
    ForwardKinematicsResult,
    Mechanism,
    TensionDistribution,
    WorkspaceMap,
    WorkspaceSummary,
    condition_number_map,
    distribute_tensions,
    is_wrench_feasible,
    renderable_force_radius,
    workspace_map,
    workspace_summary,
)
from .runtime import RunLog, RunResult, SafetySupervisor, export_csv, load_log, run_loop
from .simulation import HandModel, SimulatedDevice, WaypointScript, load_hand_script

__version__ = "0.1.0"

__all__ = [
    "ActuatorSpec",
    "AdmittanceController",
    "AdmittanceModel",
    "Box",
    "CableHapticsError",
    "CableSpec",
    "CalibrationError",
    "CalibrationResult",
    "ConfigurationError",
    "ControlOutput",
    "Device",
    "DeviceError",
    "DeviceSpec",
    "DriverError",
    "DriverIOError",
    "DriverInitializationError",
    "DriverNotAvailableError",
    "DriverTimeoutError",
    "ForceBall",
    "ForcePolytope",
    "ForwardKinematicsResult",
    "Gauge",
    "HandModel",
    "KinematicsError",
    "Mechanism",
    "Plane",
    "PlatformSpec",
    "ReelSpec",
    "RunLog",
    "RunResult",
    "SafetyError",
    "SafetySupervisor",
    "Scene",
    "SensorSpec",
    "Shape",
    "SimulatedDevice",
    "Sphere",
    "TensionDistribution",
    "WaypointScript",
    "WorkspaceMap",
    "WorkspaceSummary",
    "__version__",
    "builtin_scene",
    "calibrate",
    "condition_number_map",
    "distribute_tensions",
    "export_csv",
    "is_wrench_feasible",
    "load_device",
    "load_hand_script",
    "load_log",
    "load_scene",
    "minimum_poses",
    "open_device",
    "paper_device",
    "renderable_force_radius",
    "run_loop",
    "synthesize",
    "workspace_map",
    "workspace_summary",
]
