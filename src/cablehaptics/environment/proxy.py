"""Proxy (god-object) rendering, friction, moving and movable objects: the world in time.

Why a proxy. The paper's penalty law, eq. (25), pushes the handle's point P out along the normal
of the surface nearest P: at a box edge the nearest face, hence the force direction, jumps
(90 degrees with the nearest face, 28 per step with the weighted normal of eqs. (27)-(28) on the
edges experiment); a thin plate is popped through once P passes its middle plane (the force
flips); and a fast-moving surface can jump over P. The proxy (Zilles and Salisbury 1995, Ruspini
et al. 1997; CHAI3D's finger proxy) is a point that follows P but never enters an object: each
step it moves to the point nearest P allowed by the tangent planes of the surfaces it touches (at
most three: faces, edges, concave corners), stopping where its path would enter a surface
(:func:`._world.proxy_step`). Its contact force is a spring between it and P.

How the constraint acts on the admittance model. In admittance control the goal is the model's
virtual position (the platform position P that the model's velocity commands, which forward
kinematics measures each step), not a device position. We keep the model an unconstrained mass
and let the proxy act on it through a spring, f_c = K_c (x_proxy - P), with eq. (26)'s normal
damping c_w n n^T for each constraint plane P penetrates: (i) it is exactly the penalty law of
eq. (25) on a single flat face (the proxy is P's projection), so the paper's stability analysis
and K_c, c_w keep their meaning; (ii) it is smooth where the penalty law is not (edges,
corners, thin objects); (iii) a hard constraint on the model's state (zeroing its normal
velocity, with the impulse as the constraint force) would ask the device to stop in one period,
which the cable device cannot do (its velocity loop has a bandwidth): the model would lead the
platform into the surface and the impulse would be rendered as a force spike. The spring keeps
the force continuous in time.

Which law is the default. ``rendering = "proxy"`` (the default of :class:`~.scene.Scene` and of
scene files without the key) renders best: it equals the penalty law on faces and removes its
artefacts at edges, corners, thin and moving objects, and it carries friction.
``rendering = "penalty"`` keeps the paper's law exactly (the shipped paper scenes ``box_sphere``,
``floor`` and ``corner`` use it, to reproduce Figs. 6-8).

Friction (stick-slip rule, on the proxy, per object of the first constraint plane): with the
frictionless target T, the goal's depth d_n = |T - P| and the slide s = |T - x|, the proxy
sticks while s <= mu_s d_n (the tangential force K_c s is within the static cone of the normal
force K_c d_n); beyond, it slides to mu_d d_n short of T, so the tangential force is mu_d times
the normal one, until s <= mu_d d_n, when it sticks again.

Moving objects follow a :class:`~.moving.Motion`; before each proxy step the proxy is remapped
by every object that moved (:func:`._world.remap_proxy`). Movable objects (:class:`~.movable.Body`)
are integrated in the same kernel and receive minus the user's contact force, once per contact.

:class:`World` steps a scene's world state from Python (tests, tools); the controller runs the
same kernel, :func:`._world.world_contact`, inside its step.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from .._jit import HAVE_NUMBA
from ..config import finite_number, vector3
from ..errors import ConfigurationError
from . import _layout as L
from . import _world as W
from .scene import Scene

__all__ = ["BodyState", "World", "WorldContact"]


@dataclass(frozen=True)
class WorldContact:
    """The contact on the user after one world step.

    Attributes:
        force: Contact force on the user f_c [N], base frame, shape (3,).
        damping_matrix: Contact damping sum c_w n n^T [N s/m], (3, 3).
        penetration: Depth of the goal behind the proxy (or in the penalty law, of P) [m].
        count: Number of constraint planes (or objects) in contact.
        proxy: The proxy position [m], base frame, shape (3,) (the goal with the penalty law).
    """

    force: NDArray[np.float64]
    damping_matrix: NDArray[np.float64]
    penetration: float
    count: int
    proxy: NDArray[np.float64]


@dataclass(frozen=True)
class BodyState:
    """A movable object's state.

    Attributes:
        position: Centre of mass [m], base frame.
        rotation: Orientation (rows), base frame.
        velocity: [m/s], base frame.
        angular_velocity: [rad/s], base frame.
        user_impulse: Accumulated impulse of the user's contact force on it [N s].
        world_impulse: Accumulated impulse of gravity and the static world on it [N s].
        mass: [kg].
    """

    position: NDArray[np.float64]
    rotation: NDArray[np.float64]
    velocity: NDArray[np.float64]
    angular_velocity: NDArray[np.float64]
    user_impulse: NDArray[np.float64]
    world_impulse: NDArray[np.float64]
    mass: float


class World:
    """A scene's world state (time, proxy, moving and movable objects) stepped in time.

    Args:
        scene: The scene; its packed buffer is copied, the scene is not changed.

    Raises:
        ConfigurationError: If ``scene`` is not a :class:`~.scene.Scene`.
    """

    def __init__(self, scene: Scene) -> None:
        if not isinstance(scene, Scene):
            raise ConfigurationError("scene", scene, "a Scene")
        self._scene = scene
        self._n = len(scene.objects)
        self.reset()

    def reset(self) -> None:
        """Back to time 0: the proxy unplaced, every object at its scene pose and at rest."""
        packed = self._scene.packed
        self._data = packed.copy() if HAVE_NUMBA else list(packed)

    @property
    def data(self) -> Any:
        """The world's packed buffer (what the kernels advance)."""
        return self._data

    @property
    def time(self) -> float:
        """Scene time [s]."""
        return float(self._data[self._n * L.ROW + L.E_TIME])

    @property
    def proxy(self) -> NDArray[np.float64] | None:
        """The proxy position [m], base frame, or ``None`` before the first step."""
        e = self._n * L.ROW
        if self._data[e + L.E_INIT] == 0.0:
            return None
        return np.array(self._data[e + L.E_PROXY : e + L.E_PROXY + 3], dtype=float)

    @property
    def sticking(self) -> bool:
        """Whether the proxy sticks (static friction) rather than slides."""
        return bool(self._data[self._n * L.ROW + L.E_STICK] != 0.0)

    def step(self, goal: ArrayLike, dt: float) -> WorldContact:
        """One world step toward the goal P (base frame [m]) over dt [s] (see the module docs).

        Raises:
            ConfigurationError: If the goal or dt is malformed.
        """
        x, y, z = vector3("goal", goal, "m")
        dt = finite_number("dt", dt, "s", positive=True)
        fx, fy, fz, sxx, sxy, sxz, syy, syz, szz, depth, count = W.world_contact(
            self._data, self._n, x, y, z, dt
        )
        e = self._n * L.ROW
        if self._scene.rendering == "proxy":
            proxy = np.array(self._data[e + L.E_PROXY : e + L.E_PROXY + 3], dtype=float)
        else:
            proxy = np.array([x, y, z])
        return WorldContact(
            np.array([fx, fy, fz]),
            np.array([[sxx, sxy, sxz], [sxy, syy, syz], [sxz, syz, szz]]),
            float(depth),
            int(count),
            proxy,
        )

    def pose(self, name: str) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        """The current pose ``(t, R)`` of object ``name`` (base frame [m], R rows)."""
        i = self._index(name)
        o = i * L.ROW
        row = np.array(self._data[o + L.POSE : o + L.POSE + 12], dtype=float)
        return row[:3], row[3:].reshape(3, 3)

    def body(self, name: str) -> BodyState:
        """The state of the movable object ``name``.

        Raises:
            ConfigurationError: If there is no such movable object.
        """
        i = self._index(name)
        b = int(self._data[i * L.ROW + L.BODY])
        if b < 0:
            raise ConfigurationError("name", name, "a movable object (with a mass)")
        d = self._data
        t, r = self.pose(name)

        def vec(k: int) -> NDArray[np.float64]:
            return np.array(d[b + k : b + k + 3], dtype=float)

        return BodyState(
            t, r, vec(W.B_VEL), vec(W.B_OMEGA), vec(W.B_USER_IMPULSE), vec(W.B_WORLD_IMPULSE),
            float(d[b + W.B_MASS]),
        )

    def _index(self, name: str) -> int:
        for i, obj in enumerate(self._scene.objects):
            if obj.name == name:
                return i
        raise ConfigurationError("name", name, f"one of {[o.name for o in self._scene.objects]}")
