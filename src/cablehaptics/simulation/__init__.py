"""The simulated device (the plant): cables, reels, encoders, force sensor, hand, and the
lumped and rigid plants (numba kernel, or MuJoCo) behind :class:`SimulatedDevice`.

Layout: the component models (:mod:`.cable`, :mod:`.reel`, :mod:`.encoder`, :mod:`.sensor`,
:mod:`.hand`) at the top; the plants and their table in :mod:`.plants` (:mod:`.plants.lumped`,
:mod:`.plants.rigid_body`, :mod:`.plants.mujoco`, :class:`PlantOptions`); the kernels the plants
share in :mod:`.kernels` (:mod:`.kernels.substep`, :mod:`.kernels.period`); the Device in
:mod:`.device`.
"""

from ._jit import HAVE_NUMBA
from .cable import (
    cable_damping_coefficient,
    cable_elastic_energy,
    cable_elastic_tension,
    free_length_for_tension,
)
from .device import FAULTS, PLANTS, RIGID_BACKENDS, Fault, ScheduledFault, SimulatedDevice
from .encoder import Encoders
from .hand import (
    DEFAULT_HAND_DAMPING,
    DEFAULT_HAND_MASS,
    DEFAULT_HAND_STIFFNESS,
    HandModel,
    WaypointScript,
    load_hand_script,
)
from .plants import PlantKind, PlantOptions
from .plants.base import Plant, start_tensions
from .plants.lumped import LumpedPlant
from .plants.rigid_body import RigidBodyPlant, frame_inertia
from .reel import clip_torque, reel_velocity_step
from .sensor import NOISE_BLOCK, ForceSensor, lowpass_coefficient

__all__ = [
    "DEFAULT_HAND_DAMPING",
    "DEFAULT_HAND_MASS",
    "DEFAULT_HAND_STIFFNESS",
    "FAULTS",
    "HAVE_NUMBA",
    "NOISE_BLOCK",
    "PLANTS",
    "RIGID_BACKENDS",
    "Encoders",
    "Fault",
    "ForceSensor",
    "HandModel",
    "LumpedPlant",
    "Plant",
    "PlantKind",
    "PlantOptions",
    "RigidBodyPlant",
    "ScheduledFault",
    "SimulatedDevice",
    "WaypointScript",
    "cable_damping_coefficient",
    "cable_elastic_energy",
    "cable_elastic_tension",
    "clip_torque",
    "frame_inertia",
    "free_length_for_tension",
    "load_hand_script",
    "lowpass_coefficient",
    "reel_velocity_step",
    "start_tensions",
]
