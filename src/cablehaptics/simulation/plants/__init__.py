"""The simulated plants and their one table, :data:`PLANTS`.

============  ==========  =====================================================================
plant         backend     model (module)
============  ==========  =====================================================================
``lumped``    ``numba``   point-mass platform (:mod:`.lumped`)
``rigid``     ``numba``   6-DOF rigid platform, attachments moving with it (:mod:`.rigid_body`)
``rigid``     ``mujoco``  the same model in MuJoCo, the independent reference (:mod:`.mujoco`,
                          the ``rigid`` extra)
============  ==========  =====================================================================

Every plant takes ``(spec, start_position, options)`` with one frozen :class:`PlantOptions`.
The numba backends run as plain Python without numba.
"""

from __future__ import annotations

import importlib
from dataclasses import dataclass
from typing import Any

from .base import KernelPlant, Plant, start_tensions
from .options import OPTION_NAMES, RIGID_ONLY_OPTIONS, PlantOptions, plant_options

__all__ = [
    "OPTION_NAMES",
    "PLANTS",
    "RIGID_BACKENDS",
    "RIGID_ONLY_OPTIONS",
    "KernelPlant",
    "Plant",
    "PlantKind",
    "PlantOptions",
    "plant_class",
    "plant_options",
    "start_tensions",
]


@dataclass(frozen=True)
class PlantKind:
    """One plant model of :data:`PLANTS`.

    Attributes:
        name: Its name (``SimulatedDevice(plant=name)``, ``--plant``).
        description: One line on the model.
        backends: ``{backend: "module:Class"}``, the module relative to this package; the first
            is the default.
        rigid: Whether it is a rigid body (it reads the rigid-only options).
    """

    name: str
    description: str
    backends: dict[str, str]
    rigid: bool

    @property
    def default_backend(self) -> str:
        """The backend used when none is given."""
        return next(iter(self.backends))


#: Every plant model by name.
PLANTS: dict[str, PlantKind] = {
    "lumped": PlantKind("lumped", "point-mass platform on elastic cables",
                        {"numba": "lumped:LumpedPlant"}, rigid=False),
    "rigid": PlantKind("rigid", "6-DOF rigid platform, its attachments moving with it",
                       {"numba": "rigid_body:RigidBodyPlant", "mujoco": "mujoco:RigidPlant"},
                       rigid=True),
}
#: The rigid plant's backends: the numba kernel (the default) and MuJoCo, its reference.
RIGID_BACKENDS: tuple[str, ...] = tuple(PLANTS["rigid"].backends)


def plant_class(plant: str, backend: str | None = None) -> Any:
    """The plant class of ``plant`` on ``backend`` (``None``: its default); imported when asked
    for (MuJoCo only then). Raises ``KeyError`` on an unknown name (callers check first)."""
    kind = PLANTS[plant]
    where = kind.backends[backend or kind.default_backend]
    module, name = where.split(":")
    return getattr(importlib.import_module(f"{__name__}.{module}"), name)
