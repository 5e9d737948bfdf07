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
- every factor is the median over ``sim_fused_<plant>_repeats`` timed runs of each path,
  alternated (a shared machine's load hits both alike); ``_cpu_realtime_factor`` the same on
  the process's CPU time (``time.process_time``);
- ``sim_fused_<plant>_kernel_us_per_period``: CPU time per period spent inside the fused
  kernel's calls (the control step, the plant's period, the supervisor's tests, the record),
  ``sim_fused_<plant>_outside_us_per_period`` the rest of the whole call (Python between the
  chunks, the reference periods, the log and timing set-up and summary), both medians over
  separate instrumented runs (not the timed ones);
- ``sim_fused_rigid_*``: the same on the rigid-body plant (numba backend);
- ``stability_map_10000_s``: wall time of a 10,000-cell Z-width map (``run_stability`` with a
  100 x 50 x 2 grid of 1.5 s wall strikes, a local process pool of 2 workers, figure and
  metrics written); with ``quick`` a 10 x 10 x 2 grid (200 cells) is run and its time scaled
  to 10,000 cells (``stability_map_cells`` says how many ran, ``stability_map_extrapolated``
  whether it was scaled); ``_baseline`` the same machinery on the per-period path
  (``fused=False``), on a smaller grid (``stability_map_cells_baseline``) scaled the same way;
  a scaled time is ``stability_map_fixed_s`` (the wall time of a 2-cell map: the pool's
  start-up, the figure, the metrics, paid once by a map of any size) plus the rest scaled;
  ``stability_map_cpu_ms_per_cell`` (and ``_per_period_path``) the CPU time of one cell, and
  ``stability_map_10000_cpu_s_per_worker`` the map's CPU time per worker it implies (what the
  wall time would be on two otherwise idle cores, pool start-up aside);
  ``stability_map_cpu_ms_per_cell_in_kernel`` the part of a cell's CPU time inside the fused
  kernel's calls (the rest is the cell's Python: set-up of the two sessions, the press test's
  per-period stop predicate, the classification).
"""

from __future__ import annotations

import contextlib
import time
from collections.abc import Iterator
from typing import Any

import numpy as np

__all__ = ["run"]

_TIMING = ("wall_time", "compute_time", "lateness")


def _closed_loop(plant: str, duration: float, fused: bool | None) -> tuple[float, Any, float]:
    """One timed ``run_loop`` call (a fresh session, not timed, before it): the real-time
    factors on wall and CPU time and the result."""
    from ..experiments.scenarios import build_session
    from ..runtime import run_loop

    s = build_session("box_sphere", plant=plant)
    t0 = time.perf_counter()
    c0 = time.process_time()
    res = run_loop(s.device, s.controller, duration=duration, supervisor=s.supervisor,
                   fused=fused)
    wall = time.perf_counter() - t0
    cpu = time.process_time() - c0
    return res.n_steps * 1e-3 / wall, res, res.n_steps * 1e-3 / cpu


def _kernel_share(plant: str, duration: float) -> tuple[float, float]:
    """CPU time per period [us] inside the fused kernel's calls and outside them (the rest of
    the whole ``run_loop`` call), in one instrumented run."""
    from ..experiments.scenarios import build_session
    from ..runtime import run_loop

    s = build_session("box_sphere", plant=plant)
    with _kernel_cpu() as spent:
        c0 = time.process_time()
        res = run_loop(s.device, s.controller, duration=duration, supervisor=s.supervisor)
        total = time.process_time() - c0
    n = res.n_steps
    return 1e6 * spent[0] / n, 1e6 * (total - spent[0]) / n


@contextlib.contextmanager
def _kernel_cpu() -> Iterator[list[float]]:
    """While open, the fused kernel's calls are timed: yields ``[CPU seconds inside them]``."""
    from ..fused import runner as fused_runner_module

    kernel = fused_runner_module.closed_loop_periods
    spent = [0.0]

    def timed(*args: Any) -> Any:
        c0 = time.process_time()
        out = kernel(*args)
        spent[0] += time.process_time() - c0
        return out

    fused_runner_module.closed_loop_periods = timed  # type: ignore[assignment]
    try:
        yield spent
    finally:
        fused_runner_module.closed_loop_periods = kernel  # type: ignore[assignment]


def _fused_against_per_period(plant: str, duration: float, repeats: int) -> dict[str, Any]:
    """The ``sim_fused_<plant>_*`` keys: both paths alternated ``repeats`` times, medians."""
    import statistics

    for fused in (None, False):  # warm-up: kernels loaded, first-call costs paid
        _closed_loop(plant, 0.05, fused)
    walls: dict[Any, list[float]] = {None: [], False: []}
    cpus: dict[Any, list[float]] = {None: [], False: []}
    last: dict[Any, Any] = {}
    for _ in range(repeats):
        for fused in (None, False):
            wall, res, cpu = _closed_loop(plant, duration, fused)
            walls[fused].append(wall)
            cpus[fused].append(cpu)
            last[fused] = res
    shares = [_kernel_share(plant, duration) for _ in range(max(1, repeats // 2))]
    key = f"sim_fused_{plant}"
    fused_factor = statistics.median(walls[None])
    base_factor = statistics.median(walls[False])
    return {
        f"{key}_realtime_factor": fused_factor,
        f"{key}_realtime_factor_baseline": base_factor,
        f"{key}_cpu_realtime_factor": statistics.median(cpus[None]),
        f"{key}_cpu_realtime_factor_baseline": statistics.median(cpus[False]),
        f"{key}_speedup": fused_factor / base_factor,
        f"{key}_repeats": repeats,
        f"{key}_periods": last[None].fused_periods,
        f"{key}_identical": _same(last[None], last[False]),
        f"{key}_kernel_us_per_period": statistics.median(k for k, _ in shares),
        f"{key}_outside_us_per_period": statistics.median(o for _, o in shares),
    }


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
    # what a map pays once whatever its size (the pool's start-up, the figure, the metrics),
    # from a 2-cell map: a smaller map is scaled to 10,000 cells without scaling this part
    fixed, _, _ = _map_seconds(1, 1, None)

    def scaled(seconds: float, n: int) -> float:
        if n == 10000:
            return seconds
        return fixed + max(0.0, seconds - fixed) * 10000 / n
    # CPU per cell on both paths, a few cells in this process (robust to a loaded machine)
    tasks = [{"plant": "lumped", "stiffness": k, "damping": c, "mass": 0.5, "duration": 1.5,
              "window": 0.25, "seed": 0, "model_damping": 4.0, "energy_tolerance": 0.01,
              "oscillation_tolerance": 2.0e-5} for k in (1.0e4, 1.0e5) for c in (20.0, 100.0)]
    import statistics

    cpu = {}
    for fused in (None, False):
        batch = [{**t, "fused": fused} for t in tasks]
        _strike_batch(batch[:1])
        per_cell = []
        for _ in range(3 if fused is None else 1):
            c0 = time.process_time()
            _strike_batch(batch)
            per_cell.append((time.process_time() - c0) / len(batch))
        cpu[fused] = statistics.median(per_cell)
    # the fused kernel's share of a cell's CPU time (one more, instrumented, batch)
    with _kernel_cpu() as spent:
        _strike_batch([{**t, "fused": None} for t in tasks])
    return {
        "stability_map_10000_s": scaled(wall, cells),
        "stability_map_10000_s_baseline": scaled(base_wall, base_cells),
        "stability_map_fixed_s": fixed,
        "stability_map_cells": cells,
        "stability_map_cells_baseline": base_cells,
        "stability_map_extrapolated": cells != 10000,
        "stability_map_10000_cpu_s_per_worker": cpu[None] * 10000 / 2,
        "stability_map_cpu_ms_per_cell": 1e3 * cpu[None],
        "stability_map_cpu_ms_per_cell_in_kernel": 1e3 * spent[0] / len(tasks),
        "stability_map_cpu_ms_per_cell_per_period_path": 1e3 * cpu[False],
        "stability_map_stable_cells": stable,
    }


def run(quick: bool) -> dict[str, Any]:
    """Run the simulation benchmarks (see the module docstring for the keys)."""
    results: dict[str, Any] = {}
    for plant, duration, repeats in (("lumped", 5.0, 5) if quick else ("lumped", 20.0, 9),
                                     ("rigid", 3.0, 3) if quick else ("rigid", 10.0, 7)):
        results.update(_fused_against_per_period(plant, duration, repeats))
    results.update(_stability_map(quick))
    return results
