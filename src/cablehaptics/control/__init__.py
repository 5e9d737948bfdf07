"""Admittance control (Section IV-A): the virtual mass-damper, the velocity loop, one control step.

The data flow of one step is sensor force -> environment (:mod:`cablehaptics.environment`) ->
admittance model -> Jacobian -> velocity law -> saturation -> motor torques.
"""

from .admittance import AdmittanceModel, symmetric_eigen
from .controller import AdmittanceController, ControlOutput, default_velocity_gain
from .stretch_observer import DrumTensionObserver, LoopPrediction, linearised_loop
from .velocity_loop import VelocityLoop, saturate, velocity_law

__all__ = [
    "AdmittanceController",
    "AdmittanceModel",
    "ControlOutput",
    "DrumTensionObserver",
    "LoopPrediction",
    "VelocityLoop",
    "default_velocity_gain",
    "linearised_loop",
    "saturate",
    "symmetric_eigen",
    "velocity_law",
]
