"""Self-calibration from encoders alone (Section III): steps 1-2, diagnostics, synthetic data.

The names below are imported on first use (PEP 562), so that reading a constant of
:mod:`.data` or :mod:`.plausibility` (as the command line does when it builds its parser) does
not import the solver, the kinematics and numba.
"""

from __future__ import annotations

import importlib
import sys
import types
from typing import TYPE_CHECKING, Any

__all__ = [
    "CalibrationProblem",
    "CalibrationResult",
    "Gauge",
    "InitialEstimate",
    "RigidAlignment",
    "StiffnessIdentification",
    "SyntheticCalibrationData",
    "align_result",
    "calibrate",
    "check_plausible",
    "cramer_rao_covariance",
    "identify_cable_stiffness",
    "initial_estimate",
    "initial_positions",
    "jacobian_condition_number",
    "minimum_poses",
    "outlier_poses",
    "read_readings",
    "rigid_fit",
    "run_calibration_study",
    "synthesize",
]

#: Public name -> the module of this package that defines it.
_LAZY = {
    "CalibrationProblem": "problem",
    "CalibrationResult": "result",
    "Gauge": "gauge",
    "RigidAlignment": "alignment",
    "align_result": "alignment",
    "rigid_fit": "alignment",
    "read_readings": "data",
    "check_plausible": "plausibility",
    "InitialEstimate": "initial_estimate",
    "StiffnessIdentification": "stiffness_identification",
    "SyntheticCalibrationData": "synthetic",
    "calibrate": "solver",
    "cramer_rao_covariance": "uncertainty",
    "identify_cable_stiffness": "stiffness_identification",
    "initial_estimate": "initial_estimate",
    "initial_positions": "initial_estimate",
    "jacobian_condition_number": "diagnostics",
    "minimum_poses": "problem",
    "outlier_poses": "diagnostics",
    "run_calibration_study": "study",
    "synthesize": "synthetic",
}


def __getattr__(name: str) -> Any:
    module = _LAZY.get(name)
    if module is None:
        raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
    value = getattr(importlib.import_module(f".{module}", __name__), name)
    globals()[name] = value
    return value


def __dir__() -> list[str]:
    return sorted(set(globals()) | set(__all__))


class _Package(types.ModuleType):
    """This package's module type: the function ``initial_estimate`` shares its name with the
    module that defines it, and importing that module would bind the package attribute to the
    module; the binding is skipped so the name stays the (lazily imported) function."""

    def __setattr__(self, name: str, value: Any) -> None:
        if name in _LAZY and isinstance(value, types.ModuleType):
            return  # the submodule stays reachable in sys.modules
        super().__setattr__(name, value)


sys.modules[__name__].__class__ = _Package

if TYPE_CHECKING:
    from .alignment import RigidAlignment, align_result, rigid_fit
    from .data import read_readings
    from .diagnostics import jacobian_condition_number, outlier_poses
    from .gauge import Gauge
    from .initial_estimate import InitialEstimate, initial_estimate, initial_positions
    from .plausibility import check_plausible
    from .problem import CalibrationProblem, minimum_poses
    from .result import CalibrationResult
    from .solver import calibrate
    from .stiffness_identification import StiffnessIdentification, identify_cable_stiffness
    from .study import run_calibration_study
    from .synthetic import SyntheticCalibrationData, synthesize
    from .uncertainty import cramer_rao_covariance
