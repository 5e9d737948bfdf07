"""The handle and force sensor below the platform, as the paper builds them (for the rigid plant).

The paper: "The platform itself consists of a handle mounted on a force sensor, which is attached
to the platform frame. The handle is positioned at the centroid of the tetrahedron" (Section II).
It gives no dimensions; the ones chosen here (documented in ``docs/transparency.md``):

- the force sensor, ``sensor_mass`` = 0.06 kg of the spec's ``platform.mass`` (a small six-axis
  sensor with its adapter plates), a disc whose centre lies ``sensor_offset`` = 0.02 m below P;
- the handle, the spec's ``sensor.handle_mass`` (0.05 kg), a grip of length ``handle_length`` =
  0.10 m hanging below the sensor, its centre ``handle_offset`` = 0.07 m below P (the point P,
  where the cables' lines meet at home, is where the user's force is referred to);
- the frame: the rest of ``platform.mass`` spread over the tetrahedron's struts, as
  :func:`~.plants.rigid_body.frame_inertia`.

:func:`handle_assembly` returns the mass centre and the inertia about P of the whole (platform
frame, z along the base z at R = 1), the ``mass_centre`` and ``platform_inertia`` options of the
rigid plant (``SimulatedDevice(..., plant="rigid", **handle_assembly(spec).plant_options())``).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from ..device.spec import DeviceSpec
from ..errors import ConfigurationError

__all__ = ["HandleAssembly", "handle_assembly"]


@dataclass(frozen=True)
class HandleAssembly:
    """Platform frame, sensor and handle as one rigid body.

    Attributes:
        mass: Total mass [kg] (``platform.mass`` + ``sensor.handle_mass``).
        mass_centre: Mass centre relative to P, platform frame [m], (3,).
        inertia: Inertia about P, platform frame [kg m^2], (3, 3).
    """

    mass: float
    mass_centre: NDArray[np.float64]
    inertia: NDArray[np.float64]

    def plant_options(self) -> dict[str, object]:
        """The rigid plant's keyword options for this body."""
        return {"mass_centre": self.mass_centre.tolist(), "platform_inertia": self.inertia}


def handle_assembly(
    spec: DeviceSpec,
    *,
    sensor_mass: float = 0.06,
    sensor_offset: float = 0.02,
    handle_offset: float = 0.07,
    handle_length: float = 0.10,
    sensor_radius: float = 0.02,
) -> HandleAssembly:
    """The paper-like platform + sensor + handle (module docstring); lengths [m], masses [kg].

    Raises:
        ConfigurationError: If the sensor is heavier than the platform or a size is negative.
    """
    from .plants.rigid_body import frame_inertia

    mp = spec.platform.mass
    mh = spec.sensor.handle_mass
    for name, value in (("sensor_mass", sensor_mass), ("sensor_offset", sensor_offset),
                        ("handle_offset", handle_offset), ("handle_length", handle_length),
                        ("sensor_radius", sensor_radius)):
        if not (isinstance(value, int | float) and value >= 0.0):
            raise ConfigurationError(name, value, "a non-negative number")
    if sensor_mass >= mp:
        raise ConfigurationError("sensor_mass", sensor_mass, f"below platform.mass = {mp:g} kg")
    frame = frame_inertia(spec) * ((mp - sensor_mass) / mp)
    zs = np.array([0.0, 0.0, -float(sensor_offset)])
    zh = np.array([0.0, 0.0, -float(handle_offset)])

    def point(mass: float, at: NDArray[np.float64]) -> NDArray[np.float64]:
        return mass * (float(at @ at) * np.eye(3) - np.outer(at, at))

    # a disc (axis z) and a thin rod (along z) about their own centres
    disc = sensor_mass * np.diag([sensor_radius**2 / 4, sensor_radius**2 / 4,
                                  sensor_radius**2 / 2])
    rod = mh * np.diag([handle_length**2 / 12, handle_length**2 / 12, 0.0])
    inertia = frame + disc + point(sensor_mass, zs) + rod + point(mh, zh)
    centre = (sensor_mass * zs + mh * zh) / (mp + mh)
    return HandleAssembly(mp + mh, centre, inertia)
