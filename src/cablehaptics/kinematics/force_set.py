"""Sets of forces that the cables must be able to apply, for wrench-feasibility tests.

A force set is a set of forces that **the cables apply to the platform** [N, base frame]. To hold a
payload of mass m against gravity (along -z) while a user pushes with any force up to R, the cables
must produce every force in the ball of radius R around (0, 0, m g): see :meth:`ForceBall.holding`.

Two kinds of set are supported:

- :class:`ForceBall`, a ball (centre, radius), tested exactly against the facets of the available
  force zonotope.
- :class:`ForcePolytope`, the convex hull of a list of force vectors (for example a box of forces,
  :meth:`ForcePolytope.box`). Because the set of forces the cables can produce is convex, a convex
  force set is feasible if and only if all its vertices are, so only the listed vectors are tested.
"""

from __future__ import annotations

import itertools
import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray

from ..errors import ConfigurationError

__all__ = ["STANDARD_GRAVITY", "ForceBall", "ForcePolytope", "ForceSet"]

#: Standard gravity g [m/s^2]; gravity acts along -z of the base frame.
STANDARD_GRAVITY = 9.80665


@dataclass(frozen=True)
class ForceBall:
    """Every force within ``radius`` of ``center``.

    Attributes:
        radius: Ball radius [N], >= 0.
        center: Ball centre, base frame [N], shape (3,).
    """

    radius: float
    center: NDArray[np.float64] = (0.0, 0.0, 0.0)  # type: ignore[assignment]

    def __post_init__(self) -> None:
        r = self.radius
        if isinstance(r, bool) or not isinstance(r, int | float | np.floating):
            raise ConfigurationError("force_set.radius", r, "a finite number >= 0 [N]")
        if not math.isfinite(r) or r < 0:
            raise ConfigurationError("force_set.radius", r, "a finite number >= 0 [N]")
        object.__setattr__(self, "radius", float(r))
        object.__setattr__(self, "center", _vector("force_set.center", self.center))

    @classmethod
    def holding(cls, mass: float, radius: float) -> ForceBall:
        """The ball of radius ``radius`` [N] around the force (0, 0, mass g) that holds ``mass``.

        Args:
            mass: Supported mass, for example the platform and handle [kg], >= 0.
            radius: Largest force in any direction on top of that [N], >= 0.
        """
        if isinstance(mass, bool) or not isinstance(mass, int | float | np.floating):
            raise ConfigurationError("mass", mass, "a finite mass >= 0 [kg]")
        if not math.isfinite(mass) or mass < 0:
            raise ConfigurationError("mass", mass, "a finite mass >= 0 [kg]")
        return cls(radius, (0.0, 0.0, float(mass) * STANDARD_GRAVITY))


@dataclass(frozen=True)
class ForcePolytope:
    """The convex hull of a list of force vectors; any list of forces can be given.

    Attributes:
        vertices: The force vectors, base frame [N], shape (k, 3), k >= 1.
    """

    vertices: NDArray[np.float64]

    def __post_init__(self) -> None:
        try:
            v = np.array(self.vertices, dtype=float)
        except (TypeError, ValueError) as exc:
            raise ConfigurationError(
                "force_set.vertices", self.vertices, "a k x 3 array of forces [N]"
            ) from exc
        if v.ndim != 2 or v.shape[1] != 3 or v.shape[0] < 1:
            raise ConfigurationError(
                "force_set.vertices", v.shape, "a k x 3 array of forces [N], k >= 1"
            )
        if not np.all(np.isfinite(v)):
            raise ConfigurationError("force_set.vertices", v.tolist(), "finite forces [N]")
        v.setflags(write=False)
        object.__setattr__(self, "vertices", v)

    @property
    def center(self) -> NDArray[np.float64]:
        """Mean of the vertices, base frame [N], shape (3,)."""
        return self.vertices.mean(axis=0)

    @classmethod
    def box(cls, half_widths: ArrayLike, center: ArrayLike = (0.0, 0.0, 0.0)) -> ForcePolytope:
        """The axis-aligned box of forces ``center +- half_widths`` (its 8 corners).

        Args:
            half_widths: Half side lengths along x, y, z of the base frame [N], each >= 0.
            center: Box centre, base frame [N].
        """
        h = _vector("force_set.half_widths", half_widths)
        if np.any(h < 0):
            raise ConfigurationError("force_set.half_widths", h.tolist(), "3 numbers >= 0 [N]")
        c = _vector("force_set.center", center)
        corners = [c + h * np.array(s) for s in itertools.product((-1.0, 1.0), repeat=3)]
        return cls(np.array(corners))


#: Either kind of force set.
ForceSet = ForceBall | ForcePolytope


def _vector(field: str, value: ArrayLike) -> NDArray[np.float64]:
    try:
        v = np.array(value, dtype=float)
    except (TypeError, ValueError) as exc:
        raise ConfigurationError(field, value, "3 finite numbers [N]") from exc
    if v.shape != (3,) or not np.all(np.isfinite(v)):
        raise ConfigurationError(field, value, "3 finite numbers [N], base frame")
    v.setflags(write=False)
    return v
