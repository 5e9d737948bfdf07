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

from abc import ABC, abstractmethod
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from ..config import finite_number as _number
from ..config import vector3 as _vector
from ..errors import ConfigurationError
from ._kernels import DAMPING, KIND, OTHER, ROW, STIFFNESS

__all__ = ["Shape"]


class Shape(ABC):
    """A rigid virtual object with a penalty contact.

    Args:
        stiffness: Contact stiffness K_c of eq. (25) [N/m], > 0.
        damping: Normal contact damping c_w of eq. (26) [N s/m], >= 0.
        name: A label for logs and error messages.

    Raises:
        ConfigurationError: If the stiffness or damping is out of range, or the name is not a
            string.
    """

    #: The ``type`` of the shape in scene TOML files.
    kind: str = "shape"

    def __init__(self, stiffness: float, damping: float, name: str) -> None:
        self._stiffness = _number("stiffness", stiffness, "N/m", positive=True)
        self._damping = _number("damping", damping, "N s/m", positive=False)
        if not isinstance(name, str) or not name:
            raise ConfigurationError("name", name, "a non-empty string")
        self._name = name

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

    def _packed(self) -> list[float]:
        """This object as a row of a packed scene (:mod:`._kernels`).

        The built-in shapes return their kernel parameters; any other shape is marked
        :data:`~._kernels.OTHER` and evaluated by the scene through its ``contact_floats``.
        """
        return self._packed_common(OTHER, (0.0, 0.0, 0.0), 0.0)

    def _packed_common(
        self, kind: float, center: tuple[float, float, float], bound2: float
    ) -> list[float]:
        row = [0.0] * ROW
        row[KIND] = kind
        row[STIFFNESS] = self._stiffness
        row[DAMPING] = self._damping
        row[3:7] = [center[0], center[1], center[2], bound2]
        return row

    # ------------------------------------------------------------------ I/O
    @abstractmethod
    def to_dict(self) -> dict[str, Any]:
        """The shape as a scene-file table (``type`` included), the inverse of the scene reader."""

    def _common_dict(self) -> dict[str, Any]:
        return {"name": self._name, "stiffness": self._stiffness, "damping": self._damping}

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
