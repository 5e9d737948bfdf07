"""Benchmark topic ``transparency``: the felt stiffness of virtual walls on the true handle.

For each wall stiffness K_w of the grid, the press test of
:func:`cablehaptics.experiments.transparency.measure_felt_stiffness` (a force hand pressing 10 N
then 30 N into a floor) with the defaults a new user gets (the stretch compensation off), with
the opt-in compensation, and the series prediction 1 / (1 / K_w + 1 / K_z)
from the structure stiffness along z at home. Keys: ``felt_ratio.<K>`` (the defaults, felt /
virtual: the headline), ``felt_ratio_compensated.<K>`` (``stretch_compensation=True``; its
baseline ``felt_ratio_compensated_baseline.<K>`` is the uncompensated value,
``stretch_compensation=False``), ``series_ratio.<K>`` (the
prediction for the uncompensated device), ``felt_stable.<K>`` and ``felt_stable_compensated.<K>``,
and ``structure_stiffness_z`` [N/m]. These are simulated physics, not
timings: the machine's load does not change them.
"""

from __future__ import annotations

from typing import Any

__all__ = ["run"]


def run(quick: bool) -> dict[str, Any]:
    """The felt-stiffness table; ``quick`` uses three walls (50, 100 and 200 kN/m) instead of
    five."""
    from ..device.spec import paper_device
    from ..experiments.transparency import measure_felt_stiffness
    from ..kinematics import (
        directional_stiffness,
        holding_tensions,
        series_stiffness,
        structure_stiffness,
    )

    spec = paper_device()
    p = spec.home_position()
    weight = (spec.platform.mass + spec.sensor.handle_mass) * 9.81
    t = holding_tensions(spec.mechanism, p, (0.0, 0.0, -weight), spec.actuator.min_tension)
    kz = directional_stiffness(structure_stiffness(spec.mechanism, p, t,
                                                   spec.cable_stiffness_ea), (0.0, 0.0, 1.0))
    walls = (5.0e4, 1.0e5, 2.0e5) if quick else (5.0e3, 2.0e4, 5.0e4, 1.0e5, 2.0e5)
    out: dict[str, Any] = {"structure_stiffness_z": kz, "felt_ratio": {},
                           "felt_ratio_compensated": {}, "felt_ratio_compensated_baseline": {},
                           "series_ratio": {}, "felt_stable": {}, "felt_stable_compensated": {}}
    for k in walls:
        key = f"{k:g}"
        default = measure_felt_stiffness(k)  # the defaults a new user gets
        on = measure_felt_stiffness(k, controller_options={"stretch_compensation": True})
        off = measure_felt_stiffness(k, controller_options={"stretch_compensation": False})
        out["felt_ratio"][key] = default.ratio
        out["felt_ratio_compensated"][key] = on.ratio
        out["felt_ratio_compensated_baseline"][key] = off.ratio
        out["series_ratio"][key] = series_stiffness(k, kz) / k
        out["felt_stable"][key] = bool(default.stable)
        out["felt_stable_compensated"][key] = bool(on.stable)
    return out
