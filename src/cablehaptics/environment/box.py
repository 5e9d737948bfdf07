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

from numpy.typing import ArrayLike

from ..errors import ConfigurationError
from ._kernels import BOX, PARAM, box_contact
from .shape import Shape, _number, _vector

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

    Raises:
        ConfigurationError: If a vector is malformed, a size is not positive, or the exponent is
            not a positive number.
    """

    kind = "box"

    def __init__(
        self,
        center: ArrayLike,
        size: ArrayLike,
        stiffness: float = 2.0e4,
        damping: float = 100.0,
        name: str = "box",
        edge_exponent: float | None = None,
    ) -> None:
        super().__init__(stiffness, damping, name)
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

    def with_edge_exponent(self, edge_exponent: float | None) -> Box:
        """A copy of this box with another normal rule (``None``: nearest face)."""
        return Box(
            self._center, self._size, self.stiffness, self.damping, self.name, edge_exponent
        )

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
        return box_contact(x, y, z, *self._args)

    def _packed(self) -> list[float]:
        # A hair beyond the bound, so that a point on the bounding sphere is still evaluated.
        row = self._packed_common(BOX, self._center, self._bound * self._bound * (1.0 + 1e-12))
        row[PARAM : PARAM + 7] = self._args
        return row

    def to_dict(self) -> dict[str, Any]:
        out: dict[str, Any] = {
            "type": self.kind,
            **self._common_dict(),
            "center": list(self._center),
            "size": list(self._size),
        }
        if self._edge_exponent is not None:
            out["edge_exponent"] = self._edge_exponent
        return out

