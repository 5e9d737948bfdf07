"""Kinematics benchmarks: warm-started forward kinematics and batched cable lengths.

Keys (see :mod:`cablehaptics.bench.runner` for the targets):

- ``fk_us_median``: median time [us] of one warm-started :meth:`Mechanism.fk_floats` call on the
  paper device, along a realistic path (successive poses 0.1 mm apart, each solve started from the
  previous answer, as in the 1 kHz loop). Each call is timed on its own with
  ``time.perf_counter_ns``, so the figure includes the timer's own overhead (~0.1 us).
- ``fk_us_median_baseline``: the same, solving each pose with ``scipy.optimize.least_squares``
  (analytic Jacobian, warm-started), as general cable-robot packages do it.
- ``fk_iterations_median``, ``fk_iterations_max``, ``fk_error_max_m``: Gauss-Newton iterations
  per call and the largest position error [m] against the true path, to show that speed was not
  bought with accuracy.
- ``lengths_1e6_s``: median time [s] of :meth:`Mechanism.cable_lengths` on 1e6 points.
- ``lengths_1e6_s_baseline``: a naive Python loop over points and cables; it is timed on a subset
  and scaled linearly to 1e6 points, flagged by ``lengths_1e6_s_baseline_extrapolated``.
"""

from __future__ import annotations

import math
import statistics
import time
from typing import Any

import numpy as np
from scipy.optimize import least_squares

from ..device import paper_device
from ..kinematics import Mechanism

__all__ = ["fk_path", "run"]

#: Distance between successive poses of the benchmark path [m] (0.1 mm: 0.1 m/s at 1 kHz).
PATH_STEP = 1e-4


def fk_path(mechanism: Mechanism, n_poses: int, step: float = PATH_STEP) -> np.ndarray:
    """Poses along a tilted circle of radius 0.2 m around the workspace centre, ``step`` apart.

    Returns:
        Platform positions in the base frame [m], shape (n_poses, 3).
    """
    radius = 0.2
    angle = step / radius * np.arange(n_poses)
    e1 = np.array([1.0, 0.0, 0.3]) / math.hypot(1.0, 0.3)
    e2 = np.cross(e1, [0.0, 1.0, 0.0])
    e2 /= np.linalg.norm(e2)
    return mechanism.center + radius * (
        np.cos(angle)[:, None] * e1 + np.sin(angle)[:, None] * e2
    )


def _time_fk_floats(mechanism: Mechanism, lengths: list[list[float]], start: np.ndarray):
    clock = time.perf_counter_ns
    fk = mechanism.fk_floats
    x, y, z = (float(v) for v in start)
    times, iterations, answers = [], [], []
    for rho in lengths:
        t0 = clock()
        x, y, z, _rms, its, ok = fk(rho, x, y, z)
        times.append(clock() - t0)
        if not ok:
            raise RuntimeError(f"benchmark path left the workspace at lengths {rho}")
        iterations.append(its)
        answers.append((x, y, z))
    return times, iterations, np.array(answers)


def _time_least_squares(mechanism: Mechanism, lengths: np.ndarray, start: np.ndarray):
    b = mechanism.effective_anchors
    clock = time.perf_counter_ns
    guess = np.array(start, dtype=float)
    times = []
    for rho in lengths:

        def residual(p, rho=rho):
            return np.linalg.norm(p - b, axis=1) - rho

        def jacobian(p):
            v = p - b
            return v / np.linalg.norm(v, axis=1)[:, None]

        t0 = clock()
        guess = least_squares(residual, guess, jac=jacobian, method="lm", xtol=1e-12).x
        times.append(clock() - t0)
    return times


def _naive_lengths(mechanism: Mechanism, points: list[list[float]]) -> list[list[float]]:
    b = mechanism.effective_anchors.tolist()
    out = []
    for x, y, z in points:
        out.append([math.sqrt((x - bx) ** 2 + (y - by) ** 2 + (z - bz) ** 2) for bx, by, bz in b])
    return out


def run(quick: bool) -> dict[str, Any]:
    """Run the kinematics benchmarks on the paper device.

    Args:
        quick: Fewer poses and repeats (seconds instead of tens of seconds).

    Returns:
        The keys listed in the module docstring.
    """
    mech = paper_device().mechanism
    rng = np.random.default_rng(0)

    # Forward kinematics along the path, warm-started from the previous pose.
    n_fk = 3000 if quick else 30000
    path = fk_path(mech, n_fk + 1)
    lengths = mech.cable_lengths(path)
    as_lists = lengths.tolist()
    _time_fk_floats(mech, as_lists[: min(500, n_fk)], path[0])  # warm-up
    times, iterations, answers = _time_fk_floats(mech, as_lists[1:], path[0])
    n_ls = 200 if quick else 2000
    _time_least_squares(mech, lengths[1:20], path[0])  # warm-up
    ls_times = _time_least_squares(mech, lengths[1 : n_ls + 1], path[0])

    # Batched cable lengths for 1e6 points versus a naive loop.
    n_points = 1_000_000
    box = mech.effective_anchors
    points = rng.uniform(box.min(axis=0), box.max(axis=0), size=(n_points, 3))
    mech.cable_lengths(points[:1000])  # warm-up
    repeats = 3 if quick else 7
    batched = []
    for _ in range(repeats):
        t0 = time.perf_counter_ns()
        mech.cable_lengths(points)
        batched.append((time.perf_counter_ns() - t0) * 1e-9)
    n_naive = 20_000 if quick else 200_000
    subset = points[:n_naive].tolist()
    _naive_lengths(mech, subset[:1000])  # warm-up
    naive = []
    for _ in range(3 if quick else 5):
        t0 = time.perf_counter_ns()
        _naive_lengths(mech, subset)
        naive.append((time.perf_counter_ns() - t0) * 1e-9 * n_points / n_naive)

    return {
        "fk_us_median": statistics.median(times) * 1e-3,
        "fk_us_median_baseline": statistics.median(ls_times) * 1e-3,
        "fk_iterations_median": float(statistics.median(iterations)),
        "fk_iterations_max": int(max(iterations)),
        "fk_error_max_m": float(np.abs(answers - path[1:]).max()),
        "fk_calls": n_fk,
        "lengths_1e6_s": statistics.median(batched),
        "lengths_1e6_s_baseline": statistics.median(naive),
        "lengths_1e6_s_baseline_extrapolated": n_naive < n_points,
        "lengths_baseline_points": n_naive,
    }
