"""An axis-aligned box: flat faces and sharp edges (Section IV-B.3, Fig. 6 and Fig. 7).

Geometry. With the half sizes h = size / 2 and d = p - center (base frame), each of the six faces
k has a plane with outward normal n_k (+-x, +-y, +-z) and a signed plane distance
d_k = +-d_axis - h_axis, negative on the inner side of that plane. The box's signed distance is the
exact Euclidean one: with q = |d| - h (per axis),
g = |max(q, 0)| + min(max(q_x, q_y, q_z), 0), which inside is the largest d_k (minus the depth under
the nearest face) and outside the distance to the nearest point of the box, edges and corners
included.

Normal. With ``edge_exponent=None`` the normal inside is that of the nearest face, the face with
the largest d_k (the paper's Section IV-B.3 baseline); it jumps by 90 degrees where two faces are
equally near, as in Fig. 6(a). Outside it is the gradient of g, the direction from the nearest point
of the box to p, which equals the nearest face's normal over a face. With an ``edge_exponent`` p the
normal is the paper's inverse-distance weighting over the six faces, eqs. (27)-(28):
eta = sum_k n_k / |d_k|^p, n = eta / |eta|, which turns continuously around edges (Fig. 6(b)). It is
computed as sum_k n_k (d_min / |d_k|)^p with d_min the smallest |d_k|, the same direction without
overflow; on a face plane (d_k = 0) it takes its limit, the normal of that face (or the normalised
sum of the normals of the faces through the point).
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np
from numpy.typing import ArrayLike

from ..errors import ConfigurationError
from ._kernels import BOX, box_contact
from .shape import Shape, _number, _vector, rotation_matrix

__all__ = ["Box"]


class Box(Shape):
    """A solid axis-aligned box.

    Args:
        center: Centre in the base frame [m], shape (3,).
        size: Full edge lengths along x, y and z [m], shape (3,), each > 0.
        stiffness: Contact stiffness K_c [N/m].
        damping: Normal contact damping c_w [N s/m].
        name: A label.
        edge_exponent: The exponent p of eq. (27) (> 0) for the inverse-distance-weighted normal,
            or ``None`` for the normal of the nearest face.
        static_friction, dynamic_friction: Coulomb coefficients mu_s, mu_d (see :class:`Shape`).
        rotation: Orientation as a rotation vector (axis times angle [rad], base frame) of the
            box's axes; ``(0, 0, 0)``, the default, is axis-aligned.

    Raises:
        ConfigurationError: If a vector is malformed, a size is not positive, or the exponent is
            not a positive number.
    """

    kind = "box"
    code = BOX

    def __init__(
        self,
        center: ArrayLike,
        size: ArrayLike,
        stiffness: float = 2.0e4,
        damping: float = 100.0,
        name: str = "box",
        edge_exponent: float | None = None,
        static_friction: float = 0.0,
        dynamic_friction: float | None = None,
        rotation: ArrayLike = (0.0, 0.0, 0.0),
    ) -> None:
        super().__init__(stiffness, damping, name, static_friction, dynamic_friction)
        self._rotation = _vector("rotation", rotation, "rad")
        self._rot = rotation_matrix(self._rotation)
        self._center = _vector("center", center, "m")
        self._size = _vector("size", size, "m")
        if not min(self._size) > 0.0:
            raise ConfigurationError("size", list(self._size), "3 positive edge lengths [m]")
        if edge_exponent is not None:
            edge_exponent = _number("edge_exponent", edge_exponent, "", positive=True)
        self._edge_exponent = edge_exponent
        self._half = (0.5 * self._size[0], 0.5 * self._size[1], 0.5 * self._size[2])
        hx, hy, hz = self._half
        self._bound = math.sqrt(hx * hx + hy * hy + hz * hz)
        # p = 0 selects the nearest-face normal in the kernel (a given exponent is > 0).
        self._args = (*self._center, hx, hy, hz, 0.0 if edge_exponent is None else edge_exponent)

    @property
    def center(self) -> tuple[float, float, float]:
        """Centre, base frame [m]."""
        return self._center

    @property
    def size(self) -> tuple[float, float, float]:
        """Full edge lengths along the base axes [m]."""
        return self._size

    @property
    def edge_exponent(self) -> float | None:
        """The exponent p of eq. (27), or ``None`` (nearest-face normal)."""
        return self._edge_exponent

    @property
    def bounding_sphere(self) -> tuple[tuple[float, float, float], float]:
        return self._center, self._bound

    @property
    def rotation(self) -> tuple[float, float, float]:
        """Orientation as a rotation vector [rad], base frame."""
        return self._rotation

    def with_edge_exponent(self, edge_exponent: float | None) -> Box:
        """A copy of this box with another normal rule (``None``: nearest face)."""
        out = Box(
            self._center, self._size, self.stiffness, self.damping, self.name, edge_exponent,
            self.static_friction, self.dynamic_friction, self._rotation,
        )
        out._motion = self._motion
        out._body = self._body
        return out

    @classmethod
    def from_table(cls, t: Any, common: dict[str, Any]) -> Box:
        args: dict[str, Any] = {
            "center": t.vector("center", unit="m", limit=1e3),
            "size": t.vector("size", unit="m", limit=1e3),
        }
        if t.has("edge_exponent"):
            args["edge_exponent"] = t.number(
                "edge_exponent", minimum=0.0, exclusive_minimum=True
            )
        if t.has("rotation"):
            args["rotation"] = t.vector("rotation", unit="rad", limit=1e3)
        return cls(**args, **common)

    def _kernel_row(self, posed: bool) -> tuple:
        if not posed and self._rot == ((1.0, 0.0, 0.0), (0.0, 1.0, 0.0), (0.0, 0.0, 1.0)):
            return list(self._args), None, self._center, self._bound
        origin = (0.0, 0.0, 0.0)
        return [*origin, *self._args[3:]], (self._center, self._rot), origin, self._bound

    def _contact_points(self) -> list[tuple[float, float, float, float]]:
        hx, hy, hz = self._half
        return [(sx * hx, sy * hy, sz * hz, 0.0) for sx in (-1, 1) for sy in (-1, 1)
                for sz in (-1, 1)]

    def face_distances(self, x: float, y: float, z: float) -> tuple[float, ...]:
        """Signed distances d_k to the six face planes [m], in the order +x, -x, +y, -y, +z, -z.

        Negative on the inner side of a plane; P is inside the box when all six are negative.
        """
        cx, cy, cz = self._center
        hx, hy, hz = self._half
        dx = x - cx
        dy = y - cy
        dz = z - cz
        return dx - hx, -dx - hx, dy - hy, -dy - hy, dz - hz, -dz - hz

    def contact_floats(self, x: float, y: float, z: float) -> tuple[float, float, float, float]:
        """``(g, nx, ny, nz)`` at P = (x, y, z) [m, base frame]; see the module docstring."""
        if self._rotation == (0.0, 0.0, 0.0):
            return box_contact(x, y, z, *self._args)
        return box_contact_rotated(self, x, y, z)

    def explore(self, go, here, start, depth, clearance, dwell, slide_angle) -> None:
        """A press on the face toward the hand, a slide over an edge and a press on the next."""
        c = np.asarray(self._center, dtype=float)
        h = 0.5 * np.asarray(self._size, dtype=float)
        # The face turned toward the hand: the axis where the hand is farthest out, in half sizes.
        rel = (here - c) / h
        axis = int(np.argmax(np.abs(rel)))
        sign = 1.0 if rel[axis] >= 0 else -1.0
        n = np.zeros(3)
        n[axis] = sign
        # The slide goes over the edge toward +z (or toward +x when pressing on a z face).
        over = 2 if axis != 2 else 0
        t = np.zeros(3)
        t[over] = 1.0
        face = c + n * h
        go(face + n * clearance)  # approach
        go(face - n * depth, dwell)  # press on the face
        slide_end = face - n * depth + t * (h[over] + clearance)
        go(c + n * (h - depth) + t * 0.5 * h[over])  # slide along the face toward the edge
        go(slide_end)  # over the edge: the target passes the edge, the handle follows round it
        top = c + t * h[over]
        go(top - t * depth + n * 0.5 * h[axis], dwell)  # press on the next face, near the edge
        go(top - t * depth)  # slide across it to its middle
        go(top + t * clearance)  # leave

    def to_dict(self) -> dict[str, Any]:
        out: dict[str, Any] = {
            "type": self.kind,
            **self._common_dict(),
            "center": list(self._center),
            "size": list(self._size),
        }
        if self._edge_exponent is not None:
            out["edge_exponent"] = self._edge_exponent
        if self._rotation != (0.0, 0.0, 0.0):
            out["rotation"] = list(self._rotation)
        return out


def box_contact_rotated(box: Box, x: float, y: float, z: float) -> tuple:
    """The rotated box's contact evaluated in its own frame (no bounding-sphere cull)."""
    rot = box._rot
    cx, cy, cz = box.center
    dx, dy, dz = x - cx, y - cy, z - cz
    lx = rot[0][0] * dx + rot[1][0] * dy + rot[2][0] * dz
    ly = rot[0][1] * dx + rot[1][1] * dy + rot[2][1] * dz
    lz = rot[0][2] * dx + rot[1][2] * dy + rot[2][2] * dz
    hx, hy, hz = box._half
    g, nx, ny, nz = box_contact(lx, ly, lz, 0.0, 0.0, 0.0, hx, hy, hz, box._args[6])
    return (
        g,
        rot[0][0] * nx + rot[0][1] * ny + rot[0][2] * nz,
        rot[1][0] * nx + rot[1][1] * ny + rot[1][2] * nz,
        rot[2][0] * nx + rot[2][1] * ny + rot[2][2] * nz,
    )

