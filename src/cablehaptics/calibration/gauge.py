"""The gauge: the six anchor components prescribed to fix the calibration frame (Section III).

Cable lengths are unchanged when every anchor and every pose moves by the same rigid motion, so six
components of the anchors a_i must be prescribed (eq. 7). The paper's frame, that of Table I, fixes

- the *origin* anchor at the origin (3 components: x, y and z are zero),
- the *axis* anchor on the +y axis (2 components: x and z are zero),
- the *plane* anchor in the plane x = 0 with z > 0 (1 component: x is zero),

and the remaining anchors lie at x > 0. With the paper's numbering (1-based) these are a_2, a_1
and a_4, that is the 0-based indices ``Gauge(origin=1, axis=0, plane=3)``, the default.

The discrete choices (a_axis at +y, a_plane at z > 0, the others at x > 0) pick one of the mirror
images of the geometry; they are imposed by the initial estimate and kept by the refinement.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from ..errors import ConfigurationError

__all__ = ["Gauge"]


@dataclass(frozen=True)
class Gauge:
    """Which anchors fix the calibration frame, by 0-based cable index.

    Attributes:
        origin: Anchor placed at the origin of the base frame (its x, y and z are prescribed).
        axis: Anchor placed on the +y axis (its x and z are prescribed).
        plane: Anchor placed in the plane x = 0 with z > 0 (its x is prescribed).
    """

    origin: int = 1
    axis: int = 0
    plane: int = 3

    def __post_init__(self) -> None:
        for name in ("origin", "axis", "plane"):
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, int | np.integer) or value < 0:
                raise ConfigurationError(f"gauge.{name}", value, "a non-negative anchor index")
            object.__setattr__(self, name, int(value))
        if len({self.origin, self.axis, self.plane}) != 3:
            raise ConfigurationError(
                "gauge", (self.origin, self.axis, self.plane), "three distinct anchor indices"
            )

    def check(self, n_cables: int) -> None:
        """Raise if an index is not a cable of an ``n_cables``-cable device.

        Raises:
            ConfigurationError: Naming the offending index.
        """
        for name in ("origin", "axis", "plane"):
            value = getattr(self, name)
            if value >= n_cables:
                raise ConfigurationError(
                    f"gauge.{name}", value, f"an anchor index in 0..{n_cables - 1}"
                )

    @property
    def fixed_components(self) -> tuple[tuple[int, int], ...]:
        """The six prescribed components as (anchor index, axis 0=x 1=y 2=z) pairs."""
        return (
            (self.origin, 0),
            (self.origin, 1),
            (self.origin, 2),
            (self.axis, 0),
            (self.axis, 2),
            (self.plane, 0),
        )

    def free_mask(self, n_cables: int) -> NDArray[np.bool_]:
        """Boolean mask of the free anchor components, shape (m, 3)."""
        self.check(n_cables)
        mask = np.ones((n_cables, 3), dtype=bool)
        for i, k in self.fixed_components:
            mask[i, k] = False
        return mask

    def frame_transform(
        self, points: NDArray[np.float64]
    ) -> tuple[NDArray[np.float64], NDArray[np.float64], bool]:
        """The proper rigid motion that puts ``points`` into this gauge's frame.

        Args:
            points: Anchor estimates in any frame [m], shape (m, 3).

        Returns:
            ``(rotation, origin, mirrored)``: the points in the gauge frame are
            ``(points - origin) @ rotation.T``; ``mirrored`` is True when the remaining anchors
            then lie at x < 0, i.e. the configuration is the mirror image of the gauge's (the
            caller must reflect it, since a proper rotation cannot).
        """
        o = points[self.origin]
        ey = points[self.axis] - o
        ey = ey / np.linalg.norm(ey)
        w = points[self.plane] - o
        ez = w - ey * float(ey @ w)
        ez = ez / np.linalg.norm(ez)
        ex = np.cross(ey, ez)
        rotation = np.vstack([ex, ey, ez])
        rest = [i for i in range(len(points)) if i not in (self.origin, self.axis, self.plane)]
        x_rest = ((points[rest] - o) @ ex).sum() if rest else 1.0
        return rotation, o, bool(x_rest < 0.0)
