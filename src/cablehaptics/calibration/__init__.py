"""Self-calibration from encoders alone (Section III): steps 1-2, diagnostics, synthetic data."""

from .alignment import RigidAlignment, align_result, rigid_fit
from .data import read_readings
from .diagnostics import jacobian_condition_number, outlier_poses
from .gauge import Gauge
from .initial_estimate import InitialEstimate, initial_estimate, initial_positions
from .plausibility import check_plausible
from .problem import CalibrationProblem, minimum_poses
from .result import CalibrationResult
from .solver import calibrate
from .study import run_calibration_study
from .synthetic import SyntheticCalibrationData, synthesize
from .uncertainty import cramer_rao_covariance

__all__ = [
    "CalibrationProblem",
    "CalibrationResult",
    "Gauge",
    "InitialEstimate",
    "RigidAlignment",
    "SyntheticCalibrationData",
    "align_result",
    "calibrate",
    "check_plausible",
    "cramer_rao_covariance",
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
