"""The options every plant takes, in one frozen value: :class:`PlantOptions`."""

from __future__ import annotations

from dataclasses import dataclass, fields
from typing import Any

from ..hand import HandModel

__all__ = ["OPTION_NAMES", "RIGID_ONLY_OPTIONS", "PlantOptions", "plant_options"]


def _frozen(value: Any) -> Any:
    """A list or array (nested) as nested tuples, so that the options stay immutable."""
    if hasattr(value, "tolist"):
        value = value.tolist()
    if isinstance(value, list | tuple):
        return tuple(_frozen(v) for v in value)
    return value


@dataclass(frozen=True)
class PlantOptions:
    """How a plant is simulated (the plants validate the values and raise
    :class:`~cablehaptics.errors.ConfigurationError` on a bad one).

    Attributes:
        hand: The hand holding the handle (bound to the start pose), or ``None``.
        control_dt: Control period [s].
        substeps: Physics steps per control period (10: 10 kHz physics in a 1 kHz loop).
        gravity: Whether real gravity (-z, 9.81 m/s^2) acts on the platform and handle.
        start_velocity: Platform velocity at t = 0, base frame [m/s].
        initial_tension: Least cable tension of the start pretension [N]; ``None`` uses
            ``spec.actuator.min_tension``.
        friction: Whether the reels' viscous and Coulomb friction act.
        cable_damping: Whether the cables' axial damping acts.
        platform_inertia: Rigid plants only: the platform's inertia about P, platform frame
            (3 x 3) [kg m^2]; ``None`` the tetrahedral frame's.
        start_rotation: Rigid plants only: orientation at t = 0 (3 x 3, platform to base frame);
            ``None`` the identity.
        mass_centre: Rigid plants only: the mass centre of the moving body (platform, sensor
            and handle) relative to P, platform frame [m]; ``None`` is P itself.
    """

    hand: HandModel | None = None
    control_dt: float = 1e-3
    substeps: int = 10
    gravity: bool = True
    start_velocity: tuple[float, float, float] = (0.0, 0.0, 0.0)
    initial_tension: float | None = None
    friction: bool = True
    cable_damping: bool = True
    platform_inertia: Any = None
    start_rotation: Any = None
    mass_centre: Any = None

    def __post_init__(self) -> None:
        for name in ("start_velocity", "platform_inertia", "start_rotation", "mass_centre"):
            object.__setattr__(self, name, _frozen(getattr(self, name)))


#: The options only a rigid plant reads.
RIGID_ONLY_OPTIONS = ("platform_inertia", "start_rotation", "mass_centre")
#: Every option's name.
OPTION_NAMES = tuple(f.name for f in fields(PlantOptions))


def plant_options(options: PlantOptions | None, keywords: dict[str, Any]) -> PlantOptions:
    """``options`` (default :class:`PlantOptions`) with the keyword arguments of the older
    per-option signatures applied on top (an unknown keyword is a ``TypeError``, as for any
    call)."""
    base = options if options is not None else PlantOptions()
    if not keywords:
        return base
    for key in keywords:
        if key not in OPTION_NAMES:
            raise TypeError(f"unexpected keyword argument {key!r}")
    values = {f.name: getattr(base, f.name) for f in fields(PlantOptions)}
    values.update(keywords)
    return PlantOptions(**values)
