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
- ``sim_fused_rigid_*``: the same on the rigid-body plant (numba backend);
- ``stability_map_10000_s``: wall time of a 10,000-cell Z-width map (``run_stability`` with a
  100 x 50 x 2 grid of 1.5 s wall strikes, a local process pool of 2 workers, figure and
  metrics written); with ``quick`` a 10 x 10 x 2 grid (200 cells) is run and its time scaled
  to 10,000 cells (``stability_map_cells`` says how many ran, ``stability_map_extrapolated``
  whether it was scaled); ``_baseline`` the same machinery on the per-period path
  (``fused=False``), on a smaller grid (``stability_map_cells_baseline``) scaled the same way;
  ``stability_map_cpu_ms_per_cell`` (and ``_per_period_path``) the CPU time of one cell, and
  ``stability_map_10000_cpu_s_per_worker`` the map's CPU time per worker it implies (what the
  wall time would be on two otherwise idle cores, pool start-up aside).
"""

from __future__ import annotations

import time
from typing import Any

import numpy as np

__all__ = ["run"]

_TIMING = ("wall_time", "compute_time", "lateness")


def _closed_loop(plant: str, duration: float, fused: bool | None) -> tuple[float, Any, float]:
    from ..experiments.scenarios import build_session
    from ..runtime import run_loop

    s = build_session("box_sphere", plant=plant)
    run_loop(s.device, s.controller, duration=0.05, supervisor=s.supervisor, fused=fused)
    s = build_session("box_sphere", plant=plant)
    t0 = time.perf_counter()
    c0 = time.process_time()
    res = run_loop(s.device, s.controller, duration=duration, supervisor=s.supervisor,
                   fused=fused)
    wall = time.perf_counter() - t0
    cpu = time.process_time() - c0
    return res.n_steps * 1e-3 / wall, res, res.n_steps * 1e-3 / cpu


def _same(a: Any, b: Any) -> bool:
    la, lb = a.log, b.log
    cols = [c for c in la.columns if c not in _TIMING]
    return len(la) == len(lb) and all(
        np.array_equal(la[c], lb[c], equal_nan=True) for c in cols
    )


def _map_seconds(n_k: int, n_c: int, fused: bool | None) -> tuple[float, int, int]:
    """Wall time [s] of a Z-width map of n_k x n_c x 2 cells on 2 workers, the cell count and
    how many were stable."""
    import tempfile

    from ..experiments.executor import ProcessExecutor
    from ..experiments.stability import run_stability

    grid = {"stiffness": np.geomspace(5.0e3, 5.0e5, n_k).tolist(),
            "damping": np.linspace(0.0, 200.0, n_c).tolist(), "mass": [0.5, 2.0]}
    with tempfile.TemporaryDirectory() as tmp, ProcessExecutor(2) as ex:
        t0 = time.perf_counter()
        metrics = run_stability(tmp, grid=grid, executor=ex, fused=fused)
        wall = time.perf_counter() - t0
    return wall, n_k * n_c * 2, sum(1 for r in metrics["runs"] if r["stable"])


def _stability_map(quick: bool) -> dict[str, Any]:
    from ..experiments.stability import _strike_batch

    wall, cells, stable = _map_seconds(*((10, 10) if quick else (100, 50)), None)
    base_wall, base_cells, _ = _map_seconds(*((4, 3) if quick else (10, 10)), False)
    # CPU per cell on both paths, a few cells in this process (robust to a loaded machine)
    tasks = [{"plant": "lumped", "stiffness": k, "damping": c, "mass": 0.5, "duration": 1.5,
              "window": 0.25, "seed": 0, "model_damping": 4.0, "energy_tolerance": 0.01,
              "oscillation_tolerance": 2.0e-5} for k in (1.0e4, 1.0e5) for c in (20.0, 100.0)]
    cpu = {}
    for fused in (None, False):
        batch = [{**t, "fused": fused} for t in tasks]
        _strike_batch(batch[:1])
        c0 = time.process_time()
        _strike_batch(batch)
        cpu[fused] = (time.process_time() - c0) / len(batch)
    return {
        "stability_map_10000_s": wall * 10000 / cells,
        "stability_map_10000_s_baseline": base_wall * 10000 / base_cells,
        "stability_map_cells": cells,
        "stability_map_cells_baseline": base_cells,
        "stability_map_extrapolated": cells != 10000,
        "stability_map_10000_cpu_s_per_worker": cpu[None] * 10000 / 2,
        "stability_map_cpu_ms_per_cell": 1e3 * cpu[None],
        "stability_map_cpu_ms_per_cell_per_period_path": 1e3 * cpu[False],
        "stability_map_stable_cells": stable,
    }


def run(quick: bool) -> dict[str, Any]:
    """Run the simulation benchmarks (see the module docstring for the keys)."""
    results: dict[str, Any] = {}
    for plant, duration in (("lumped", 5.0 if quick else 60.0), ("rigid", 3.0 if quick else 30.0)):
        key = f"sim_fused_{plant}_realtime_factor"
        fused_factor, fused, fused_cpu = _closed_loop(plant, duration, None)
        base_factor, base, base_cpu = _closed_loop(plant, duration, False)
        results[key] = fused_factor
        results[f"{key}_baseline"] = base_factor
        results[f"sim_fused_{plant}_cpu_realtime_factor"] = fused_cpu
        results[f"sim_fused_{plant}_cpu_realtime_factor_baseline"] = base_cpu
        results[f"sim_fused_{plant}_speedup"] = fused_factor / base_factor
        results[f"sim_fused_{plant}_periods"] = fused.fused_periods
        results[f"sim_fused_{plant}_identical"] = _same(fused, base)
    results.update(_stability_map(quick))
    return results
