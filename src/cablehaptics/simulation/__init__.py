"""The simulated device (the plant): cables, reels, encoders, force sensor, hand, and the
lumped and rigid (MuJoCo) plants behind :class:`SimulatedDevice`."""

from ._jit import HAVE_NUMBA
from .cable import (
    cable_damping_coefficient,
    cable_elastic_energy,
    cable_elastic_tension,
    free_length_for_tension,
)
from .device import FAULTS, PLANTS, Fault, SimulatedDevice
from .encoder import Encoders
from .hand import (
    DEFAULT_HAND_DAMPING,
    DEFAULT_HAND_MASS,
    DEFAULT_HAND_STIFFNESS,
    HandModel,
    WaypointScript,
    load_hand_script,
)
from .lumped import LumpedPlant
from .plant import Plant, start_tensions
from .reel import clip_torque, reel_velocity_step
from .sensor import ForceSensor, lowpass_coefficient

__all__ = [
    "DEFAULT_HAND_DAMPING",
    "DEFAULT_HAND_MASS",
    "DEFAULT_HAND_STIFFNESS",
    "FAULTS",
    "HAVE_NUMBA",
    "PLANTS",
    "Encoders",
    "Fault",
    "ForceSensor",
    "HandModel",
    "LumpedPlant",
    "Plant",
    "SimulatedDevice",
    "WaypointScript",
    "cable_damping_coefficient",
    "cable_elastic_energy",
    "cable_elastic_tension",
    "clip_torque",
    "free_length_for_tension",
    "load_hand_script",
    "lowpass_coefficient",
    "reel_velocity_step",
    "start_tensions",
]
