"""Movable objects: rigid bodies the user pushes, with mass, inertia, gravity and friction.

A shape with a :class:`Body` (``mass`` in its scene-file table) is integrated in the world step
(:func:`._world.integrate_bodies`, in the same kernel as the control step): its centre of mass is
the origin of its frame (the centre of a box, sphere, cylinder or capsule; a mesh's
``position``), its principal axes are its frame's. Forces on it: minus the user's contact force,
applied once per contact at the proxy (the god-object's contact point) or, with the penalty law,
at the handle's point; gravity (the scene's ``world_gravity``); and penalty contacts with the
static world (every object that is not movable, moving ones included) at its contact points,
with that object's K_c and c_w and Coulomb friction with the body's own ``static_friction`` and
``dynamic_friction``. Bodies do not collide with each other.

The user's contact with a movable body is a pure spring (its c_w is not added to the admittance
damping): the damping of eq. (26) is a force against the base frame, which would not be felt
back by the body, and the contact must conserve momentum.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np

from ..config import finite_number, vector3
from ..errors import ConfigurationError
from ._layout import POSE
from ._world import B_HEADER, B_INERTIA, B_MASS, B_MU_D, B_MU_S, B_NPTS, B_OBJ, B_PTS, B_QUAT

__all__ = ["Body", "quaternion_of"]


@dataclass(frozen=True)
class Body:
    """The rigid-body parameters of a movable object.

    Attributes:
        mass: Mass [kg], > 0.
        inertia: Principal moments of inertia about the object's frame axes [kg m^2], or
            ``None`` for the object's solid of uniform density (boxes, spheres, cylinders;
            capsules as the cylinder of their whole length; meshes as their bounding box).
    """

    mass: float
    inertia: tuple[float, float, float] | None = None

    def __post_init__(self) -> None:
        object.__setattr__(self, "mass", finite_number("mass", self.mass, "kg", positive=True))
        if self.inertia is not None:
            moments = vector3("inertia", self.inertia, "kg m^2")
            if not min(moments) > 0.0:
                raise ConfigurationError("inertia", list(moments), "3 positive moments [kg m^2]")
            object.__setattr__(self, "inertia", moments)

    @classmethod
    def from_table(cls, t: Any) -> Body:
        mass = t.number("mass", unit="kg", minimum=0.0, exclusive_minimum=True)
        inertia = t.vector("inertia", None, unit="kg m^2", limit=1e3) if t.has("inertia") else None
        return cls(mass, inertia)

    def to_dict(self) -> dict[str, Any]:
        out: dict[str, Any] = {"mass": self.mass}
        if self.inertia is not None:
            out["inertia"] = list(self.inertia)
        return out

    def moments(self, shape: Any) -> tuple[float, float, float]:
        """The principal moments [kg m^2] used for ``shape``."""
        if self.inertia is not None:
            return self.inertia
        pts = np.array([p[:3] for p in shape._contact_points()])
        radius = max(p[3] for p in shape._contact_points())
        kind = shape.kind
        m = self.mass
        if kind == "sphere":
            return (0.4 * m * radius * radius,) * 3
        if kind == "cylinder":
            r, length = shape.radius, shape.length
            side = m * (3 * r * r + length * length) / 12.0
            return side, side, 0.5 * m * r * r
        if kind == "capsule":
            r, length = shape.radius, shape.length + 2 * shape.radius
            side = m * (3 * r * r + length * length) / 12.0
            return side, side, 0.5 * m * r * r
        size = pts.max(axis=0) - pts.min(axis=0) + 2 * radius
        a, b, c = (float(s) for s in size)
        return m * (b * b + c * c) / 12.0, m * (a * a + c * c) / 12.0, m * (a * a + b * b) / 12.0

    def _block(self, shape: Any, row: list[float], index: int) -> list[float]:
        """The body's block of the packed scene (:mod:`._world`)."""
        points = shape._contact_points()
        block = [0.0] * (B_HEADER + 4 * len(points))
        block[B_OBJ] = float(index)
        block[B_MASS] = self.mass
        block[B_INERTIA : B_INERTIA + 3] = self.moments(shape)
        rot = np.array(row[POSE + 3 : POSE + 12]).reshape(3, 3)
        block[B_QUAT : B_QUAT + 4] = quaternion_of(rot)
        block[B_MU_S] = shape.static_friction
        block[B_MU_D] = shape.dynamic_friction
        block[B_NPTS] = float(len(points))
        for k, p in enumerate(points):
            block[B_PTS + 4 * k : B_PTS + 4 * k + 4] = p
        return block


def quaternion_of(rot: Any) -> tuple[float, float, float, float]:
    """The unit quaternion (w, x, y, z) of a rotation matrix (Shepperd's method)."""
    r = np.asarray(rot, float)
    tr = r[0, 0] + r[1, 1] + r[2, 2]
    if tr > 0:
        s = math.sqrt(tr + 1.0) * 2
        q = (0.25 * s, (r[2, 1] - r[1, 2]) / s, (r[0, 2] - r[2, 0]) / s, (r[1, 0] - r[0, 1]) / s)
    elif r[0, 0] > r[1, 1] and r[0, 0] > r[2, 2]:
        s = math.sqrt(1.0 + r[0, 0] - r[1, 1] - r[2, 2]) * 2
        q = ((r[2, 1] - r[1, 2]) / s, 0.25 * s, (r[0, 1] + r[1, 0]) / s, (r[0, 2] + r[2, 0]) / s)
    elif r[1, 1] > r[2, 2]:
        s = math.sqrt(1.0 + r[1, 1] - r[0, 0] - r[2, 2]) * 2
        q = ((r[0, 2] - r[2, 0]) / s, (r[0, 1] + r[1, 0]) / s, 0.25 * s, (r[1, 2] + r[2, 1]) / s)
    else:
        s = math.sqrt(1.0 + r[2, 2] - r[0, 0] - r[1, 1]) * 2
        q = ((r[1, 0] - r[0, 1]) / s, (r[0, 2] + r[2, 0]) / s, (r[1, 2] + r[2, 1]) / s, 0.25 * s)
    norm = math.sqrt(sum(v * v for v in q))
    return tuple(float(v / norm) for v in q)  # type: ignore[return-value]
