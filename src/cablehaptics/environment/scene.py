"""A virtual scene: objects, the non-contact force and the virtual mass and damping (Section IV-B).

The force on the virtual object is eq. (24), f = f_s + f_g + f_c: the user's force f_s from the
sensor, a constant non-contact force f_g (the virtual object's weight, base frame, along -z), and
the sum over objects of the penalty contacts f_c = -K_c n g(p) of eq. (25). Each object in contact
also adds c_w n n^T to the admittance damping matrix, eq. (26), so that several contacts add up:
C = c 1 + sum_k c_w,k n_k n_k^T.

Scene files are TOML::

    name = "box_sphere"
    description = "Fig. 7: ..."
    mass = 0.5                      # m_p, the virtual mass [kg]
    damping = 4.0                   # c, the free-space damping [N s/m]
    gravity_force = [0.0, 0.0, 0.0] # f_g, base frame [N]

    [[objects]]
    type = "box"                    # "plane", "sphere" or "box"
    name = "box"
    center = [0.40, 0.70, 0.95]     # [m]
    size = [0.14, 0.14, 0.14]       # [m]
    stiffness = 2.0e4               # K_c [N/m]
    damping = 100.0                 # c_w [N s/m]
    edge_exponent = 2.0             # optional, boxes only: eq. (27)'s p

Planes take ``point`` and ``normal``, spheres ``center`` and ``radius``. Errors name the file, the
object and the field, for example ``objects[2].radius``.
"""

from __future__ import annotations

from collections.abc import Iterable, Mapping
from dataclasses import dataclass
from importlib import resources
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from .._jit import HAVE_NUMBA
from ..config import Table, in_range, load_toml
from ..errors import ConfigurationError
from . import _layout as L
from ._kernels import scene_contact
from .box import Box
from .shape import Shape, _number, _vector

__all__ = [
    "RENDERINGS",
    "Scene",
    "SceneContact",
    "builtin_scene",
    "builtin_scene_names",
    "load_scene",
]

_BUILTIN = ("free", "box_sphere", "floor", "corner", "mesh_table", "push_box", "paddle")
#: The contact laws: the proxy (god-object) of :mod:`.proxy`, or the paper's penalty, eq. (25).
RENDERINGS = ("proxy", "penalty")
#: Standard gravity on movable objects [m/s^2], base frame.
_WORLD_GRAVITY = (0.0, 0.0, -9.81)


@dataclass(frozen=True)
class SceneContact:
    """The environment's share of the admittance model at one point.

    Attributes:
        force: Summed contact force f_c of eq. (25), base frame [N], shape (3,).
        damping_matrix: Summed contact damping sum_k c_w,k n_k n_k^T of eq. (26) [N s/m],
            shape (3, 3); zero out of contact. The free-space c 1 is not included.
        penetration: Deepest penetration max_k(-g_k) over the objects in contact [m], 0 if none.
        objects: Names of the objects in contact, in scene order (empty out of contact).
    """

    force: NDArray[np.float64]
    damping_matrix: NDArray[np.float64]
    penetration: float
    objects: tuple[str, ...]

    @property
    def in_contact(self) -> bool:
        """Whether any object is penetrated (g < 0)."""
        return bool(self.objects)


class Scene:
    """Several objects, the non-contact force and the admittance parameters of one scene.

    Args:
        objects: The shapes; their contacts add up.
        gravity_force: The constant non-contact force f_g, base frame [N] (for gravity,
            (0, 0, -m_p g)).
        mass: The virtual mass m_p of eq. (16) [kg], > 0.
        damping: The free-space damping c of eq. (16) [N s/m], >= 0.
        name: A label.
        description: Free text for reports.
        rendering: ``"proxy"`` (the default: a god-object proxy that never crosses a surface,
            with friction, :mod:`.proxy`) or ``"penalty"`` (the paper's law, eq. (25)).
        world_gravity: The gravity acceleration on movable objects, base frame [m/s^2].

    Raises:
        ConfigurationError: If a parameter is out of range, an object is not a :class:`Shape`,
            or two objects share a name.
    """

    def __init__(
        self,
        objects: Iterable[Shape] = (),
        gravity_force: ArrayLike = (0.0, 0.0, 0.0),
        mass: float = 0.5,
        damping: float = 4.0,
        name: str = "scene",
        description: str = "",
        rendering: str = "proxy",
        world_gravity: ArrayLike = _WORLD_GRAVITY,
    ) -> None:
        objs = tuple(objects)
        seen: set[str] = set()
        if rendering not in RENDERINGS:
            raise ConfigurationError("rendering", rendering, f"one of {list(RENDERINGS)}")
        self._rendering = rendering
        self._world_gravity = _vector("world_gravity", world_gravity, "m/s^2")
        for i, obj in enumerate(objs):
            if not isinstance(obj, Shape):
                raise ConfigurationError(
                    f"objects[{i}]", obj, f"a Shape ({list(Shape.registry)} or your own)"
                )
            if obj.name in seen:
                raise ConfigurationError(
                    f"objects[{i}].name", obj.name, "a name no other object of the scene has"
                )
            seen.add(obj.name)
        self._objects = objs
        self._gravity = _vector("gravity_force", gravity_force, "N")
        self._mass = _number("mass", mass, "kg", positive=True)
        in_range("mass", mass, *_PLAUSIBLE["mass"])
        self._damping = _number("damping", damping, "N s/m", positive=False)
        if not isinstance(name, str):
            raise ConfigurationError("name", name, "a string")
        if not isinstance(description, str):
            raise ConfigurationError("description", description, "a string")
        self._name = name
        self._description = description
        self._compile()

    def _compile(self) -> None:
        """The packed scene of :mod:`._layout` for the kernels.

        One row per object, the world block, then each object's variable-length data (mesh
        trees, motion scripts, rigid bodies) at offsets written into its row. Objects without a
        kernel (code :data:`~._layout.OTHER`) are kept aside and evaluated in Python through
        their own ``contact_floats``.
        """
        n = len(self._objects)
        rows = [obj._packed() for obj in self._objects]
        ext = [0.0] * L.E_SIZE
        ext[L.E_RENDER] = 1.0 if self._rendering == "proxy" else 0.0
        ext[L.E_GRAVITY : L.E_GRAVITY + 3] = self._world_gravity
        ext[L.E_SUBSTEPS] = 4.0
        chunks: list[Any] = []
        offset = n * L.ROW + L.E_SIZE
        bodies = 0
        for i, obj in enumerate(self._objects):
            extra = getattr(obj, "_extra_data", None)
            if extra is not None:
                block = extra()
                rows[i][L.PARAM] = float(offset)
                chunks.append(block)
                offset += len(block)
            if obj.motion is not None:
                block = obj.motion._block(rows[i])
                rows[i][L.MOTION] = float(offset)
                ext[L.E_DYNAMIC] = 1.0
                chunks.append(block)
                offset += len(block)
            if obj.body is not None:
                block = obj.body._block(obj, rows[i], i)
                rows[i][L.BODY] = float(offset)
                if bodies == 0:
                    ext[L.E_BODY0] = float(offset)
                bodies += 1
                ext[L.E_DYNAMIC] = 1.0
                chunks.append(block)
                offset += len(block)
        ext[L.E_BODIES] = float(bodies)
        flat = [v for row in rows for v in row] + ext
        if HAVE_NUMBA:
            parts = [np.asarray(flat, dtype=np.float64)]
            parts += [np.asarray(c, dtype=np.float64).ravel() for c in chunks]
            self._packed = np.concatenate(parts)
        else:
            for c in chunks:
                flat.extend(float(v) for v in np.asarray(c, dtype=float).ravel())
            self._packed = flat
        self._others = tuple(
            (o.contact_floats, o.stiffness, o.damping)
            for o in self._objects
            if o.code == L.OTHER
        )

    @property
    def packed(self) -> Any:
        """The packed scene for the kernels (float64 array under numba, else a list).

        Kernels write to it (a mesh's cached closest triangle; the world state in a controller's
        copy), so a controller works on its own copy.
        """
        return self._packed

    @property
    def has_other_shapes(self) -> bool:
        """Whether an object has no kernel (code ``OTHER``: evaluated outside the kernels)."""
        return bool(self._others)

    @property
    def rendering(self) -> str:
        """``"proxy"`` or ``"penalty"`` (the paper's law, eq. (25))."""
        return self._rendering

    @property
    def world_gravity(self) -> tuple[float, float, float]:
        """Gravity acceleration on movable objects, base frame [m/s^2]."""
        return self._world_gravity

    @property
    def is_dynamic(self) -> bool:
        """Whether an object moves (a scripted motion or a movable body)."""
        return any(o.motion is not None or o.body is not None for o in self._objects)

    # ------------------------------------------------------------------ parameters
    @property
    def objects(self) -> tuple[Shape, ...]:
        """The shapes of the scene."""
        return self._objects

    @property
    def gravity_force(self) -> tuple[float, float, float]:
        """The non-contact force f_g, base frame [N]."""
        return self._gravity

    @property
    def mass(self) -> float:
        """Virtual mass m_p [kg]."""
        return self._mass

    @property
    def damping(self) -> float:
        """Free-space damping c [N s/m]."""
        return self._damping

    @property
    def name(self) -> str:
        return self._name

    @property
    def description(self) -> str:
        return self._description

    def __repr__(self) -> str:
        return (
            f"Scene(name={self._name!r}, objects={len(self._objects)}, mass={self._mass!r}, "
            f"damping={self._damping!r}, gravity_force={self._gravity!r})"
        )

    def __eq__(self, other: object) -> bool:
        if not isinstance(other, Scene):
            return NotImplemented
        return self.to_dict() == other.to_dict()

    __hash__ = None  # type: ignore[assignment]

    def object(self, name: str) -> Shape:
        """The object called ``name``.

        Raises:
            ConfigurationError: If there is none.
        """
        for obj in self._objects:
            if obj.name == name:
                return obj
        raise ConfigurationError("name", name, f"one of {[o.name for o in self._objects]}")

    def with_objects(self, objects: Iterable[Shape]) -> Scene:
        """A copy with other objects (same f_g, m_p, c, name and rendering)."""
        return Scene(
            objects, self._gravity, self._mass, self._damping, self._name, self._description,
            self._rendering, self._world_gravity,
        )

    def with_rendering(self, rendering: str) -> Scene:
        """A copy rendered with ``"proxy"`` or ``"penalty"`` (the paper's law)."""
        return Scene(
            self._objects, self._gravity, self._mass, self._damping, self._name,
            self._description, rendering, self._world_gravity,
        )

    def with_edge_exponent(self, edge_exponent: float | None) -> Scene:
        """A copy whose boxes all use ``edge_exponent`` (``None``: nearest-face normals).

        For Fig. 6: ``builtin_scene("corner").with_edge_exponent(None)`` gives case (a).
        """
        return self.with_objects(
            o.with_edge_exponent(edge_exponent) if isinstance(o, Box) else o
            for o in self._objects
        )

    # ------------------------------------------------------------------ contact
    def contact(self, x: float, y: float, z: float) -> SceneContact:
        """The summed contact at P = (x, y, z) [m, base frame], as arrays.

        Raises:
            ConfigurationError: If a coordinate is not a finite number.
        """
        x, y, z = _vector("position", (x, y, z), "m")
        fx, fy, fz, sxx, sxy, sxz, syy, syz, szz, depth, _ = self.contact_floats(x, y, z)
        names = tuple(o.name for o in self._objects if o.contact_floats(x, y, z)[0] < 0.0)
        return SceneContact(
            force=np.array([fx, fy, fz]),
            damping_matrix=np.array([[sxx, sxy, sxz], [sxy, syy, syz], [sxz, syz, szz]]),
            penetration=depth,
            objects=names,
        )

    def total_force(self, position: ArrayLike, sensor_force: ArrayLike) -> NDArray[np.float64]:
        """Eq. (24), f = f_s + f_g + f_c, base frame [N], shape (3,).

        Args:
            position: Point P in the base frame [m], shape (3,).
            sensor_force: The user's force f_s on the handle, base frame [N], shape (3,).
        """
        x, y, z = _vector("position", position, "m")
        sx, sy, sz = _vector("sensor_force", sensor_force, "N")
        fx, fy, fz = self.contact_floats(x, y, z)[:3]
        gx, gy, gz = self._gravity
        return np.array([sx + gx + fx, sy + gy + fy, sz + gz + fz])

    def contact_floats(self, x: float, y: float, z: float) -> tuple:
        """The summed contact on plain floats: the per-step code path.

        Objects with a bounding sphere are skipped, without evaluating them, when P lies outside
        it (a squared-distance test).

        Args:
            x, y, z: Point P in the base frame [m].

        Returns:
            ``(fx, fy, fz, sxx, sxy, sxz, syy, syz, szz, penetration, count)``: the summed
            contact force f_c of eq. (25) [N, base frame]; the six distinct entries of
            sum_k c_w,k n_k n_k^T of eq. (26) [N s/m]; the deepest penetration [m] (>= 0); the
            number of objects in contact.
        """
        out = scene_contact(self._packed, len(self._objects), x, y, z)
        if self._others:
            out = _add_contacts(out, self._others, x, y, z)
        return out

    # ------------------------------------------------------------------ I/O
    def to_dict(self) -> dict[str, Any]:
        """The scene as plain data, the inverse of :meth:`from_dict`."""
        return {
            "name": self._name,
            "description": self._description,
            "mass": self._mass,
            "damping": self._damping,
            "gravity_force": list(self._gravity),
            "rendering": self._rendering,
            **(
                {"world_gravity": list(self._world_gravity)}
                if self._world_gravity != _WORLD_GRAVITY
                else {}
            ),
            "objects": [o.to_dict() for o in self._objects],
        }

    def to_toml(self, path: str | Path) -> None:
        """Write the scene as a TOML file, loadable by :func:`load_scene`.

        Mesh files are written relative to the new file, as scene files hold them.
        """
        import os

        import tomli_w

        data = self.to_dict()
        where = Path(path).resolve().parent
        for obj in data["objects"]:
            if obj.get("type") == "mesh":
                obj["file"] = Path(os.path.relpath(obj["file"], where)).as_posix()
        Path(path).write_text(tomli_w.dumps(data))

    @classmethod
    def from_dict(cls, data: Mapping[str, Any], source: str | None = None) -> Scene:
        """Build and validate a scene from parsed TOML (see the module docstring).

        Raises:
            ConfigurationError: Naming the file, the object and the field of the first problem.
        """
        root = Table(data, "", source)
        name = root.string("name", "scene")
        description = root.string("description", "")
        mass = root.number("mass", unit="kg", minimum=0.0, exclusive_minimum=True)
        in_range(root.name("mass"), mass, *_PLAUSIBLE["mass"], source=source)
        damping = root.number("damping", unit="N s/m", minimum=0.0, maximum=1e5)
        gravity = root.vector("gravity_force", (0.0, 0.0, 0.0), unit="N", limit=1e4)
        rendering = root.string("rendering", "proxy", choices=RENDERINGS)
        world_gravity = root.vector("world_gravity", _WORLD_GRAVITY, unit="m/s^2", limit=1e3)
        objects = [_read_object(t) for t in root.tables("objects")]
        root.finish()
        try:
            return cls(
                objects, gravity, mass, damping, name, description, rendering, world_gravity
            )
        except ConfigurationError as exc:
            raise ConfigurationError(exc.field, exc.value, exc.expected, source=source) from None


def load_scene(path: str | Path) -> Scene:
    """Load and validate a scene TOML file.

    Raises:
        ConfigurationError: If the file is missing or malformed, or a field is missing or
            invalid; the message names the file, the object and the field.
    """
    return Scene.from_dict(load_toml(path), source=str(path))


def builtin_scene_names() -> tuple[str, ...]:
    """Names accepted by :func:`builtin_scene`."""
    return _BUILTIN


def builtin_scene(name: str) -> Scene:
    """One of the paper's scenes, shipped in ``cablehaptics/data/scenes``.

    - ``free``: free space (Section IV-B.1).
    - ``box_sphere``: a box with flat faces and sharp edges next to a sphere (Fig. 7).
    - ``floor``: a horizontal floor under virtual gravity, the bouncing ball (Fig. 8).
    - ``corner``: the top edge of a box with the weighted normal, Fig. 6(b); use
      ``.with_edge_exponent(None)`` for Fig. 6(a).
    - ``mesh_table``: a ring (a triangle mesh) lying on a table, with friction (proxy).
    - ``push_box``: a movable box on a table, to push (proxy).
    - ``paddle``: a scripted paddle swinging in front of the handle (proxy).

    The paper's four use ``rendering = "penalty"`` (its law, eq. (25)), the others the proxy.

    Raises:
        ConfigurationError: If ``name`` is not one of them.
    """
    if name not in _BUILTIN:
        raise ConfigurationError("scene", name, f"one of {list(_BUILTIN)}")
    import tomllib

    resource = resources.files("cablehaptics").joinpath(f"data/scenes/{name}.toml")
    with resources.as_file(resource) as path:
        # The file's own path as the source: mesh files are found relative to it.
        return Scene.from_dict(tomllib.loads(path.read_text()), source=str(path))


def _read_object(t: Table) -> Shape:
    """One ``[[objects]]`` table: the registered shape class of its ``type`` reads the rest."""
    kind = t.string("type", choices=tuple(Shape.registry))
    common: dict[str, Any] = {
        "name": t.string("name", kind),
        "stiffness": t.number("stiffness", unit="N/m", minimum=0.0, exclusive_minimum=True,
                              maximum=_PLAUSIBLE["stiffness"][1]),
        "damping": t.number("damping", unit="N s/m", minimum=0.0, maximum=1e5),
    }
    if t.has("static_friction"):
        common["static_friction"] = t.number("static_friction", minimum=0.0)
    if t.has("dynamic_friction"):
        common["dynamic_friction"] = t.number("dynamic_friction", minimum=0.0)
    try:
        obj = Shape.registry[kind].from_table(t, common)
        if t.has("motion"):
            from .moving import Motion

            obj = obj.with_motion(Motion.from_table(t.table("motion")))
        if t.has("mass"):
            from .movable import Body

            obj = obj.with_body(Body.from_table(t))
    except ConfigurationError as exc:
        if exc.source is not None:
            raise
        raise ConfigurationError(
            t.name(exc.field), exc.value, exc.expected, source=t.source
        ) from None
    t.finish()
    return obj


def _add_contacts(total: tuple, others: tuple, x: float, y: float, z: float) -> tuple:
    """Add the contacts of shapes outside the kernels to a :func:`scene_contact` result."""
    fx, fy, fz, sxx, sxy, sxz, syy, syz, szz, depth, count = total
    for contact, stiffness, cw in others:
        g, nx, ny, nz = contact(x, y, z)
        if not g < 0.0:
            continue
        k = -stiffness * g  # eq. (25)
        fx += k * nx
        fy += k * ny
        fz += k * nz
        sxx += cw * nx * nx  # eq. (26)
        sxy += cw * nx * ny
        sxz += cw * nx * nz
        syy += cw * ny * ny
        syz += cw * ny * nz
        szz += cw * nz * nz
        depth = max(depth, -g)
        count += 1
    return fx, fy, fz, sxx, sxy, sxz, syy, syz, szz, depth, count


#: Plausible ranges (low, high, unit) of scene values a haptic loop can render: a virtual mass
#: below a gram or a wall stiffer than 1e7 N/m is a typo or a wrong unit.
_PLAUSIBLE = {"mass": (1e-3, 1e3, "kg"), "stiffness": (0.0, 1e7, "N/m")}
