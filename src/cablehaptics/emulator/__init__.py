"""The emulator: the simulated plant behind the real wire protocols (Net F/T RDT over UDP,
CiA 402 / ODrive over a socketcand CAN hub), on 127.0.0.1, in a process of its own.

Nothing heavy is imported here: :class:`EmulatedRig` imports the simulation when built.
"""

from .rig import RIG_FAULTS, EmulatedRig

__all__ = ["RIG_FAULTS", "EmulatedRig"]
