"""Helpers every experiment shares: the plant names, the device parameters a report shows, figures.

The wiring of a device, a controller and a hand is :func:`~.scenarios.build_session`, the same
for the experiments, ``cablehaptics run``, the demo and the benchmarks.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from ..device.spec import DeviceSpec
from ..errors import ConfigurationError

__all__ = ["PLANTS", "check_plant", "figure", "spec_parameters"]

#: The simulated plants an experiment can run on.
PLANTS = ("lumped", "rigid")


def check_plant(plant: str) -> str:
    """``plant`` if it names a simulated plant, else a :class:`ConfigurationError`."""
    if plant not in PLANTS:
        raise ConfigurationError("plant", plant, f"one of {list(PLANTS)}")
    return plant


def spec_parameters(spec: DeviceSpec) -> dict[str, Any]:
    """The device parameters a report shows, as plain data."""
    data = spec.to_dict()
    data.pop("geometry", None)
    data["anchors_m"] = np.round(spec.mechanism.anchors, 4).tolist()
    return data


def figure(width: float = 7.0, height: float = 4.5):
    """A new matplotlib figure that does not touch pyplot's global state (safe in workers)."""
    from matplotlib.figure import Figure

    return Figure(figsize=(width, height), layout="constrained")
