"""The abstract shape of the virtual environment: a signed distance, an outward normal, a contact.

Every shape of a scene (Section IV-B) defines

- a signed distance g(p) [m], negative inside the object, zero on its surface, positive outside;
- a unit outward normal n(p) (base frame);
- its own contact stiffness K_c [N/m] and normal contact damping c_w [N s/m].

Its penalty contact force is eq. (25): f_c = -K_c n g(p) while g(p) < 0 and zero otherwise, which
pushes the point outward. While in contact the admittance model's damping matrix gains c_w n n^T,
eq. (26).

The hot method :meth:`Shape.contact_floats` works on plain floats for the 1-10 kHz control step;
the array methods check their input and return numpy arrays.
"""

from __future__ import annotations

import copy
import math
from abc import ABC, abstractmethod
from collections.abc import Callable, Sequence
from typing import TYPE_CHECKING, Any, ClassVar

import numpy as np
from numpy.typing import ArrayLike, NDArray

from ..config import finite_number as _number
from ..config import vector3 as _vector
from ..errors import ConfigurationError
from ._layout import (
    BODY,
    BOUND,
    DAMPING,
    KIND,
    MOTION,
    MU_D,
    MU_S,
    OTHER,
    PARAM,
    POSE,
    POSED,
    PREV,
    ROW,
    STIFFNESS,
)

if TYPE_CHECKING:
    from ..config import Table
    from .movable import Body
    from .moving import Motion

__all__ = ["Pose", "Shape", "rotation_matrix"]

#: A pose: translation t [m] and rotation R (rows), p_base = R p_local + t.
Pose = tuple[tuple[float, float, float], tuple[tuple[float, float, float], ...]]
_IDENTITY = ((1.0, 0.0, 0.0), (0.0, 1.0, 0.0), (0.0, 0.0, 1.0))
#: Margin of the packed bounding spheres [m] (larger than the proxy's touch distance).
_BOUND_MARGIN = 1e-5


class Shape(ABC):
    """A rigid virtual object with a penalty contact.

    Args:
        stiffness: Contact stiffness K_c of eq. (25) [N/m], > 0.
        damping: Normal contact damping c_w of eq. (26) [N s/m], >= 0.
        name: A label for logs and error messages.
        static_friction: Coulomb coefficient mu_s of the proxy's stick phase [-], >= 0.
        dynamic_friction: Coulomb coefficient mu_d of its slip phase [-], in [0, mu_s];
            ``None`` for mu_s.

    Raises:
        ConfigurationError: If the stiffness or damping is out of range, or the name is not a
            string.

    Every concrete subclass that sets ``kind`` and defines (or inherits) its own
    :meth:`from_table` is registered in
    :attr:`registry` under it: the scene reader finds it there (``type = kind``) and calls its
    :meth:`from_table`.
    """

    #: The ``type`` of the shape in scene TOML files.
    kind: str = "shape"
    #: The shape's code in the kernels' dispatch table (:func:`._kernels.shape_query`).
    code: float = OTHER
    #: Every registered shape class by ``kind``, in definition order.
    registry: ClassVar[dict[str, type[Shape]]] = {}

    def __init_subclass__(cls, **kwargs: Any) -> None:
        super().__init_subclass__(**kwargs)
        if "kind" in cls.__dict__ and cls.from_table.__func__ is not Shape.from_table.__func__:
            Shape.registry[cls.kind] = cls

    def __init__(
        self,
        stiffness: float,
        damping: float,
        name: str,
        static_friction: float = 0.0,
        dynamic_friction: float | None = None,
    ) -> None:
        self._stiffness = _number("stiffness", stiffness, "N/m", positive=True)
        self._damping = _number("damping", damping, "N s/m", positive=False)
        if not isinstance(name, str) or not name:
            raise ConfigurationError("name", name, "a non-empty string")
        self._name = name
        mu_s = _number("static_friction", static_friction, "", positive=False)
        mu_d = mu_s if dynamic_friction is None else dynamic_friction
        mu_d = _number("dynamic_friction", mu_d, "", positive=False)
        if mu_d > mu_s:
            raise ConfigurationError(
                "dynamic_friction", mu_d, f"a coefficient <= static_friction ({mu_s:g})"
            )
        self._mu = (mu_s, mu_d)
        self._motion: Motion | None = None
        self._body: Body | None = None

    # ------------------------------------------------------------------ reading scene files
    @classmethod
    def from_table(cls, t: Table, common: dict[str, Any]) -> Shape:
        """The shape of a scene file's object table ``t`` (``type = kind``).

        Args:
            t: The table; read every field the shape takes (the scene reader calls
                ``t.finish()`` afterwards).
            common: The validated common fields (name, stiffness, damping, friction), to pass
                to the constructor as keywords.
        """
        raise ConfigurationError(t.name("type"), cls.kind, "a shape that scene files can hold")

    # ------------------------------------------------------------------ parameters
    @property
    def stiffness(self) -> float:
        """Contact stiffness K_c [N/m]."""
        return self._stiffness

    @property
    def damping(self) -> float:
        """Normal contact damping c_w [N s/m], added along n while in contact, eq. (26)."""
        return self._damping

    @property
    def name(self) -> str:
        """Label of the object."""
        return self._name

    @property
    def static_friction(self) -> float:
        """mu_s [-]: the proxy sticks while the tangential force <= mu_s times the normal one."""
        return self._mu[0]

    @property
    def dynamic_friction(self) -> float:
        """mu_d [-]: the tangential force while the proxy slides is mu_d times the normal one."""
        return self._mu[1]

    @property
    def motion(self) -> Motion | None:
        """The scripted motion of a moving object (``None``: static or movable)."""
        return self._motion

    @property
    def body(self) -> Body | None:
        """The rigid-body parameters of a movable object (``None``: not movable)."""
        return self._body

    def with_motion(self, motion: Motion | None) -> Shape:
        """A copy that moves along the scripted ``motion`` (:class:`~.moving.Motion`)."""
        from .moving import Motion

        if motion is not None and not isinstance(motion, Motion):
            raise ConfigurationError("motion", motion, "a Motion or None")
        if motion is not None and self._body is not None:
            raise ConfigurationError("motion", motion, "no motion on a movable object")
        out = copy.copy(self)
        out._motion = motion
        return out

    def with_body(self, body: Body | None) -> Shape:
        """A copy that is a movable rigid body (:class:`~.movable.Body`), pushed by the user."""
        from .movable import Body

        if body is not None and not isinstance(body, Body):
            raise ConfigurationError("mass", body, "a Body or None")
        if body is not None and self._motion is not None:
            raise ConfigurationError("mass", body, "no mass on a scripted (moving) object")
        if body is not None and not self._contact_points():
            raise ConfigurationError(
                "mass", body.mass, f"a shape that can move (not a {self.kind})"
            )
        out = copy.copy(self)
        out._body = body
        return out

    @property
    def bounding_sphere(self) -> tuple[tuple[float, float, float], float] | None:
        """``(center, radius)`` of a sphere [m, base frame] holding the object, or ``None``.

        Outside that sphere g > 0, so the scene can skip the object without evaluating it.
        ``None`` means unbounded (a half-space).
        """
        return None

    # ------------------------------------------------------------------ geometry
    @abstractmethod
    def contact_floats(self, x: float, y: float, z: float) -> tuple[float, float, float, float]:
        """Signed distance and outward normal on plain floats: the per-step code path.

        Args:
            x, y, z: Point P in the base frame [m].

        Returns:
            ``(g, nx, ny, nz)``: the signed distance g [m] (negative inside) and the unit outward
            normal n in the base frame.
        """

    def signed_distance(self, position: ArrayLike) -> float:
        """Signed distance g(p) [m]: negative inside, zero on the surface, positive outside.

        Args:
            position: Point P in the base frame [m], shape (3,).
        """
        x, y, z = _point(position)
        return self.contact_floats(x, y, z)[0]

    def normal(self, position: ArrayLike) -> NDArray[np.float64]:
        """Unit outward normal n(p) in the base frame, shape (3,).

        Args:
            position: Point P in the base frame [m], shape (3,).
        """
        x, y, z = _point(position)
        _, nx, ny, nz = self.contact_floats(x, y, z)
        return np.array([nx, ny, nz])

    def contact_force(self, position: ArrayLike) -> NDArray[np.float64]:
        """Penalty contact force f_c of eq. (25) in the base frame [N], shape (3,).

        Args:
            position: Point P in the base frame [m], shape (3,).
        """
        x, y, z = _point(position)
        g, nx, ny, nz = self.contact_floats(x, y, z)
        if not g < 0.0:
            return np.zeros(3)
        k = -self._stiffness * g  # eq. (25): f_c = -K_c n g(p), g < 0
        return np.array([k * nx, k * ny, k * nz])

    def damping_matrix(self, position: ArrayLike) -> NDArray[np.float64]:
        """The contact's share of C in eq. (26), c_w n n^T [N s/m] (zero out of contact), (3, 3).

        Args:
            position: Point P in the base frame [m], shape (3,).
        """
        x, y, z = _point(position)
        g, nx, ny, nz = self.contact_floats(x, y, z)
        if not g < 0.0:
            return np.zeros((3, 3))
        n = np.array([nx, ny, nz])
        return self._damping * np.outer(n, n)

    # ------------------------------------------------------------------ packing for the kernels
    def _kernel_row(self, posed: bool) -> tuple[list[float], Pose | None, tuple, float]:
        """The kernel parameters of this shape (see :mod:`._kernels`).

        Args:
            posed: Whether the parameters must be given in the object's own frame with a pose
                (moving and movable objects), rather than in the base frame.

        Returns:
            ``(params, pose, bound_center, bound_radius)``: at most ``NPARAM`` floats; the pose
            (``None``: parameters in the base frame); a bounding sphere's centre [m] in the frame
            of the parameters and its radius [m] (``inf``: unbounded).
        """
        return [], None, (0.0, 0.0, 0.0), math.inf

    def _contact_points(self) -> list[tuple[float, float, float, float]]:
        """Points ``(x, y, z, radius)`` of the posed object's frame [m] whose spheres cover it.

        A movable object touches the static world through them; empty if it cannot move.
        """
        return []

    def _packed(self, posed: bool = False) -> list[float]:
        """This object as a row of a packed scene (:mod:`._layout`).

        Shapes without a kernel (``code`` :data:`~._layout.OTHER`) are evaluated by the scene
        through their ``contact_floats``.
        """
        row = [0.0] * ROW
        row[KIND] = self.code
        row[STIFFNESS] = self._stiffness
        row[DAMPING] = self._damping
        row[MU_S], row[MU_D] = self._mu
        row[MOTION] = -1.0
        row[BODY] = -1.0
        if self.code == OTHER:
            row[BOUND + 3] = math.inf
            return row
        posed = posed or self._motion is not None or self._body is not None
        params, pose, center, radius = self._kernel_row(posed)
        row[PARAM : PARAM + len(params)] = params
        # 10 um beyond the bound: a point on the surface is still evaluated, and so is the
        # proxy, which rests just outside it (it must see g < _world.TOUCH to be constrained).
        row[BOUND : BOUND + 3] = center
        row[BOUND + 3] = (radius + _BOUND_MARGIN) ** 2 if radius < math.inf else math.inf
        if pose is not None:
            t, rot = pose
            flat = [*t, *rot[0], *rot[1], *rot[2]]
            row[POSED] = 1.0
            row[POSE : POSE + 12] = flat
            row[PREV : PREV + 12] = flat
        return row

    # ------------------------------------------------------------------ exploring
    def explore(
        self,
        go: Callable[..., None],
        here: np.ndarray,
        start: Sequence[float],
        depth: float,
        clearance: float,
        dwell: float,
        slide_angle: float,
    ) -> None:
        """Append the waypoints of a hand exploring this object (``exploration_script``).

        The default approaches the surface point nearest the hand ``here`` along its normal,
        presses ``depth`` [m] inside for ``dwell`` [s] and leaves: it works for every shape.

        Args:
            go: ``go(point, pause=0.0)`` appends a waypoint (base frame [m]) and a pause [s].
            here: The hand's last waypoint, base frame [m].
            start: The script's start pose, base frame [m].
            depth, clearance: Press depth and approach distance [m].
            dwell: Pause at the press [s].
            slide_angle: Arc of a slide over a curved surface [degrees] (where it applies).
        """
        g, nx, ny, nz = self.contact_floats(float(here[0]), float(here[1]), float(here[2]))
        if not math.isfinite(g):
            return
        n = np.array([nx, ny, nz])
        foot = np.asarray(here, dtype=float) - g * n
        go(foot + n * clearance)
        go(foot - n * depth, dwell)
        go(foot + n * clearance)

    # ------------------------------------------------------------------ I/O
    @abstractmethod
    def to_dict(self) -> dict[str, Any]:
        """The shape as a scene-file table (``type`` included), the inverse of the scene reader."""

    def _common_dict(self) -> dict[str, Any]:
        out: dict[str, Any] = {
            "name": self._name, "stiffness": self._stiffness, "damping": self._damping
        }
        if self._mu != (0.0, 0.0):
            out["static_friction"], out["dynamic_friction"] = self._mu
        if self._motion is not None:
            out["motion"] = self._motion.to_dict()
        if self._body is not None:
            out.update(self._body.to_dict())
        return out

    def __repr__(self) -> str:
        fields = ", ".join(f"{k}={v!r}" for k, v in self.to_dict().items() if k != "type")
        return f"{type(self).__name__}({fields})"

    def __eq__(self, other: object) -> bool:
        if not isinstance(other, Shape):
            return NotImplemented
        return type(self) is type(other) and self.to_dict() == other.to_dict()

    def __hash__(self) -> int:
        return hash((type(self).__name__, self._name))




def _point(position: ArrayLike) -> tuple[float, float, float]:
    return _vector("position", position, "m")


def rotation_matrix(rotation: ArrayLike) -> tuple[tuple[float, float, float], ...]:
    """The rotation matrix (rows) of a rotation vector (axis times angle [rad], Rodrigues)."""
    wx, wy, wz = _vector("rotation", rotation, "rad")
    angle = math.sqrt(wx * wx + wy * wy + wz * wz)
    if angle == 0.0:
        return _IDENTITY
    kx, ky, kz = wx / angle, wy / angle, wz / angle
    c = math.cos(angle)
    s = math.sin(angle)
    v = 1.0 - c
    return (
        (c + kx * kx * v, kx * ky * v - kz * s, kx * kz * v + ky * s),
        (ky * kx * v + kz * s, c + ky * ky * v, ky * kz * v - kx * s),
        (kz * kx * v - ky * s, kz * ky * v + kx * s, c + kz * kz * v),
    )


def frame_of_axis(axis: ArrayLike) -> tuple[tuple[float, float, float], ...]:
    """A rotation (rows) whose third column is the unit ``axis`` (for axisymmetric shapes)."""
    a = np.asarray(_vector("axis", axis, ""), dtype=float)
    norm = float(np.linalg.norm(a))
    if not norm > 1e-12:
        raise ConfigurationError("axis", list(a), "a non-zero vector")
    ez = a / norm
    ref = np.array([1.0, 0.0, 0.0]) if abs(ez[0]) < 0.9 else np.array([0.0, 1.0, 0.0])
    ex = np.cross(ref, ez)
    ex /= np.linalg.norm(ex)
    ey = np.cross(ez, ex)
    m = np.column_stack([ex, ey, ez])
    return tuple(tuple(float(v) for v in row) for row in m)


def pose_contact(pose: Pose, contact: Callable[..., tuple], x: float, y: float, z: float, *args):
    """``contact(lx, ly, lz, *args)`` in the frame of ``pose``, the normal back in the base frame.

    Args:
        pose: ``(t, R)``: p_base = R p_local + t (R as rows).
        contact: A kernel returning ``(g, nx, ny, nz)`` in the object's frame.
        x, y, z: Point P in the base frame [m].
    """
    (tx, ty, tz), rot = pose
    dx, dy, dz = x - tx, y - ty, z - tz
    lx = rot[0][0] * dx + rot[1][0] * dy + rot[2][0] * dz
    ly = rot[0][1] * dx + rot[1][1] * dy + rot[2][1] * dz
    lz = rot[0][2] * dx + rot[1][2] * dy + rot[2][2] * dz
    g, nx, ny, nz = contact(lx, ly, lz, *args)
    return (
        g,
        rot[0][0] * nx + rot[0][1] * ny + rot[0][2] * nz,
        rot[1][0] * nx + rot[1][1] * ny + rot[1][2] * nz,
        rot[2][0] * nx + rot[2][1] * ny + rot[2][2] * nz,
    )


class AxialShape(Shape):
    """Base of the solids around an axis segment (:class:`Cylinder`, :class:`Capsule`).

    The shape's own frame has its origin at ``center`` and its z axis along ``axis``; the
    subclass gives the own-frame contact kernel ``_contact(x, y, z, r, h)`` -> ``(g, nx, ny,
    nz)`` (h half the length), the bounding sphere's radius, and whether a zero length is allowed
    (``_length_positive``).

    Args:
        center: Middle of the axis, base frame [m], shape (3,).
        radius: Radius [m], > 0.
        length: Length along the axis [m] (see the subclass).
        axis: Direction of the axis, base frame (any non-zero length); default +z.
        stiffness, damping, name, static_friction, dynamic_friction: As for :class:`Shape`.

    Raises:
        ConfigurationError: If a vector is malformed or a size is out of range.
    """

    #: Whether the length must be > 0 (else >= 0).
    _length_positive: ClassVar[bool] = True
    #: The own-frame contact kernel, ``(x, y, z, r, h) -> (g, nx, ny, nz)``.
    _contact: ClassVar[Callable[..., tuple]]

    def __init__(
        self,
        center: ArrayLike,
        radius: float,
        length: float,
        axis: ArrayLike = (0.0, 0.0, 1.0),
        stiffness: float = 2.0e4,
        damping: float = 100.0,
        name: str | None = None,
        static_friction: float = 0.0,
        dynamic_friction: float | None = None,
    ) -> None:
        super().__init__(
            stiffness, damping, self.kind if name is None else name, static_friction,
            dynamic_friction,
        )
        self._center = _vector("center", center, "m")
        self._radius = _number("radius", radius, "m", positive=True)
        self._length = _number("length", length, "m", positive=self._length_positive)
        self._frame = frame_of_axis(axis)
        self._axis = tuple(row[2] for row in self._frame)

    @property
    def center(self) -> tuple[float, float, float]:
        """Middle of the axis, base frame [m]."""
        return self._center

    @property
    def radius(self) -> float:
        """Radius [m]."""
        return self._radius

    @property
    def length(self) -> float:
        """Length along the axis [m] (of the axis segment, for a capsule)."""
        return self._length

    @property
    def axis(self) -> tuple[float, float, float]:
        """Unit axis direction, base frame."""
        return self._axis

    def contact_floats(self, x: float, y: float, z: float) -> tuple[float, float, float, float]:
        """``(g, nx, ny, nz)`` at P = (x, y, z) [m, base frame]; see the module docstring."""
        return pose_contact(
            (self._center, self._frame), type(self)._contact, x, y, z, self._radius,
            0.5 * self._length,
        )

    @classmethod
    def from_table(cls, t: Table, common: dict[str, Any]) -> AxialShape:
        return cls(
            t.vector("center", unit="m", limit=1e3),
            t.number("radius", unit="m", minimum=0.0, exclusive_minimum=True, maximum=1e3),
            t.number(
                "length", unit="m", minimum=0.0, exclusive_minimum=cls._length_positive,
                maximum=1e3,
            ),
            t.vector("axis", (0.0, 0.0, 1.0), limit=1e3),
            **common,
        )

    def _kernel_row(self, posed: bool) -> tuple:
        return (
            [self._radius, 0.5 * self._length], (self._center, self._frame), (0.0, 0.0, 0.0),
            self.bounding_sphere[1],
        )

    def to_dict(self) -> dict[str, Any]:
        return {
            "type": self.kind,
            **self._common_dict(),
            "center": list(self._center),
            "radius": self._radius,
            "length": self._length,
            "axis": list(self._axis),
        }
