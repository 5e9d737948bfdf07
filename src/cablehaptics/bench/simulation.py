"""Simulation benchmarks: the fused simulation path against the period-by-period path.

Keys (``run(quick)``), every closed loop the box-and-sphere scene with the exploring hand, the
admittance controller, the supervisor and the in-memory log (what ``cablehaptics run`` does),
timed after a warm-up run, the two paths in the same run:

- ``sim_fused_lumped_realtime_factor``: device time / wall time of the whole ``run_loop`` call
  on the lumped plant with the fused path (the default in simulation);
  ``sim_fused_lumped_realtime_factor_baseline`` the same run with ``fused=False`` (the
  per-period ``Device`` path); ``sim_fused_lumped_speedup`` their ratio;
  ``sim_fused_lumped_identical`` whether the two logs are the same floats (timing columns
  aside);
- ``sim_fused_rigid_*``: the same on the rigid-body plant (numba backend).
"""

from __future__ import annotations

import time
from typing import Any

import numpy as np

__all__ = ["run"]

_TIMING = ("wall_time", "compute_time", "lateness")


def _closed_loop(plant: str, duration: float, fused: bool | None) -> tuple[float, Any]:
    from ..experiments.scenarios import build_session
    from ..runtime import run_loop

    s = build_session("box_sphere", plant=plant)
    run_loop(s.device, s.controller, duration=0.05, supervisor=s.supervisor, fused=fused)
    s = build_session("box_sphere", plant=plant)
    t0 = time.perf_counter()
    res = run_loop(s.device, s.controller, duration=duration, supervisor=s.supervisor,
                   fused=fused)
    wall = time.perf_counter() - t0
    return res.n_steps * 1e-3 / wall, res


def _same(a: Any, b: Any) -> bool:
    la, lb = a.log, b.log
    cols = [c for c in la.columns if c not in _TIMING]
    return len(la) == len(lb) and all(
        np.array_equal(la[c], lb[c], equal_nan=True) for c in cols
    )


def run(quick: bool) -> dict[str, Any]:
    """Run the simulation benchmarks (see the module docstring for the keys)."""
    results: dict[str, Any] = {}
    for plant, duration in (("lumped", 10.0 if quick else 60.0), ("rigid", 5.0 if quick else 30.0)):
        key = f"sim_fused_{plant}_realtime_factor"
        fused_factor, fused = _closed_loop(plant, duration, None)
        base_factor, base = _closed_loop(plant, duration, False)
        results[key] = fused_factor
        results[f"{key}_baseline"] = base_factor
        results[f"sim_fused_{plant}_speedup"] = fused_factor / base_factor
        results[f"sim_fused_{plant}_periods"] = fused.fused_periods
        results[f"sim_fused_{plant}_identical"] = _same(fused, base)
    return results
