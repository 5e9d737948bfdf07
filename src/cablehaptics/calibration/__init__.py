"""Self-calibration from encoders alone (Section III): steps 1-2, diagnostics, synthetic data."""

from .diagnostics import jacobian_condition_number, outlier_poses
from .gauge import Gauge
from .initial_estimate import InitialEstimate, initial_estimate, initial_positions
from .problem import CalibrationProblem, minimum_poses
from .result import CalibrationResult
from .solver import calibrate
from .stiffness_identification import StiffnessIdentification, identify_cable_stiffness
from .study import run_calibration_study
from .synthetic import SyntheticCalibrationData, synthesize
from .uncertainty import cramer_rao_covariance

__all__ = [
    "CalibrationProblem",
    "CalibrationResult",
    "Gauge",
    "InitialEstimate",
    "StiffnessIdentification",
    "SyntheticCalibrationData",
    "calibrate",
    "cramer_rao_covariance",
    "identify_cable_stiffness",
    "initial_estimate",
    "initial_positions",
    "jacobian_condition_number",
    "minimum_poses",
    "outlier_poses",
    "run_calibration_study",
    "synthesize",
]
