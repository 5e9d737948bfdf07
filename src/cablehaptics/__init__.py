"""cablehaptics: design, self-calibrate, simulate and run admittance-controlled cable haptics.

The data flow is device spec -> kinematics -> control loop (sensor force, environment,
admittance, Jacobian, velocity law, saturation, torques) -> log -> experiments and report, with
calibration feeding back into the device spec. Units are SI throughout; see
:mod:`cablehaptics.kinematics.mechanism` for frames and :mod:`cablehaptics.device.spec` for the
drive-train sign conventions.

The public names below are imported on first use (PEP 562), so ``import cablehaptics`` and every
command's start-up pay only for what they use: ``cablehaptics.Mechanism`` imports the kinematics
(and numba), ``cablehaptics.calibrate`` the calibration (and scipy), and nothing imports
matplotlib, MuJoCo, Dask, the viewer or the drivers until a function needs them.
"""

from __future__ import annotations

import importlib
from typing import TYPE_CHECKING, Any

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

__version__ = "0.1.0"

#: Public name -> the subpackage that defines it (imported when the name is first used).
_LAZY: dict[str, str] = {
    # calibration
    "CalibrationResult": "calibration",
    "Gauge": "calibration",
    "calibrate": "calibration",
    "minimum_poses": "calibration",
    "synthesize": "calibration",
    # control
    "AdmittanceController": "control",
    "AdmittanceModel": "control",
    "ControlOutput": "control",
    # device
    "ActuatorSpec": "device",
    "CableSpec": "device",
    "Device": "device",
    "DeviceSpec": "device",
    "PlatformSpec": "device",
    "ReelSpec": "device",
    "SensorSpec": "device",
    "load_device": "device",
    "paper_device": "device",
    "open_device": "device.backends",
    # environment
    "Box": "environment",
    "Plane": "environment",
    "Scene": "environment",
    "Shape": "environment",
    "Sphere": "environment",
    "builtin_scene": "environment",
    "load_scene": "environment",
    # kinematics
    "ForceBall": "kinematics",
    "ForcePolytope": "kinematics",
    "ForwardKinematicsResult": "kinematics",
    "Mechanism": "kinematics",
    "TensionDistribution": "kinematics",
    "WorkspaceMap": "kinematics",
    "WorkspaceSummary": "kinematics",
    "condition_number_map": "kinematics",
    "distribute_tensions": "kinematics",
    "is_wrench_feasible": "kinematics",
    "renderable_force_radius": "kinematics",
    "workspace_map": "kinematics",
    "workspace_summary": "kinematics",
    # runtime
    "RunLog": "runtime",
    "RunResult": "runtime",
    "SafetySupervisor": "runtime",
    "export_csv": "runtime",
    "load_log": "runtime",
    "run_loop": "runtime",
    # simulation
    "HandModel": "simulation",
    "SimulatedDevice": "simulation",
    "WaypointScript": "simulation",
    "load_hand_script": "simulation",
}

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


def __getattr__(name: str) -> Any:
    subpackage = _LAZY.get(name)
    if subpackage is None:
        raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
    value = getattr(importlib.import_module(f".{subpackage}", __name__), name)
    globals()[name] = value  # later look-ups are plain attribute reads
    return value


def __dir__() -> list[str]:
    return sorted(set(globals()) | set(__all__))


if TYPE_CHECKING:  # static analysers and IDEs see the names without importing them at run time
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
