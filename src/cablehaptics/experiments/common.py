"""Helpers every experiment shares: the plant names, the device parameters a report shows, figures.

The wiring of a device, a controller and a hand is :func:`~.scenarios.build_session`, the same
for the experiments, ``cablehaptics run``, the demo and the benchmarks.
"""

from __future__ import annotations

from typing import TYPE_CHECKING, Any

import numpy as np

from ..errors import ConfigurationError
from ..simulation.plants import PLANTS as _PLANT_TABLE

if TYPE_CHECKING:
    from ..device.spec import DeviceSpec

__all__ = ["PLANTS", "check_plant", "equal_aspect_3d", "figure", "spec_parameters"]

#: The simulated plants an experiment can run on (the names of :data:`..simulation.PLANTS`).
PLANTS = tuple(_PLANT_TABLE)


def check_plant(plant: str) -> str:
    """``plant`` if it names a simulated plant, else a :class:`ConfigurationError`."""
    if plant not in PLANTS:
        raise ConfigurationError("plant", plant, f"one of {list(PLANTS)}")
    return plant


def spec_parameters(spec: DeviceSpec) -> dict[str, Any]:
    """The device parameters a report shows, as plain data, every name with its unit
    (``"mass [kg]"``; ``[-]`` for counts and ratios)."""
    from ..device.spec import _SECTIONS

    data = spec.to_dict()
    data.pop("geometry", None)
    for key, _kind, fields in _SECTIONS:
        part = data.get(key)
        if isinstance(part, dict):
            units = dict(fields)
            data[key] = {f"{name} [{units.get(name) or '-'}]": value
                         for name, value in part.items()}
    data["anchors [m]"] = np.round(spec.mechanism.anchors, 4).tolist()
    return data


def figure(width: float = 7.0, height: float = 4.5):
    """A new matplotlib figure that does not touch pyplot's global state (safe in workers)."""
    from matplotlib.figure import Figure

    return Figure(figsize=(width, height), layout="constrained")


def equal_aspect_3d(ax, points: np.ndarray, margin: float = 0.02) -> tuple[float, float, float]:
    """Give a 3D axes the limits of ``points`` and a box aspect equal to their ranges.

    One metre is then as long on every axis, so spheres look round and boxes keep their shape.

    Args:
        ax: A matplotlib 3D axes.
        points: The points to frame, shape (n, 3) [m]; non-finite rows are ignored.
        margin: Added on each side of every axis [m].

    Returns:
        The box aspect set: the x, y and z ranges [m].
    """
    pts = np.asarray(points, dtype=float).reshape(-1, 3)
    pts = pts[np.all(np.isfinite(pts), axis=1)]
    lo = pts.min(axis=0) - margin
    hi = pts.max(axis=0) + margin
    ax.set_xlim(lo[0], hi[0])
    ax.set_ylim(lo[1], hi[1])
    ax.set_zlim(lo[2], hi[2])
    ranges = tuple(float(v) for v in hi - lo)
    ax.set_box_aspect(ranges)
    return ranges
