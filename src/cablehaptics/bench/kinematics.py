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
- ``fk_public_us_median`` (and ``_p99``): one warm-started public
  :meth:`Mechanism.forward_kinematics` call along the same path (lengths as a numpy array, the
  previous answer as the guess), as a user calls it; ``fk_public_us_median_baseline``: the public
  call as it was before the one-pose kernel (length checks in numpy, the floats kernel, the
  residuals from the batched ``cable_lengths``), rebuilt here from the same pieces.
- ``lengths_one_us_median``, ``jacobian_one_us_median`` (and ``_p99``): one public
  :meth:`Mechanism.cable_lengths` / :meth:`Mechanism.jacobian` call at one pose; their
  ``_baseline`` is the batched numpy path called with that one pose (shape (1, 3)), the path every
  call took before.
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


def _time_calls(call: Any, arguments: list[tuple[Any, ...]]) -> list[int]:
    """Each ``call(*args)`` timed on its own [ns]."""
    clock = time.perf_counter_ns
    times = []
    for args in arguments:
        t0 = clock()
        call(*args)
        times.append(clock() - t0)
    return times


def _previous_forward_kinematics(mechanism: Mechanism, lengths: np.ndarray,
                                 guess: np.ndarray) -> np.ndarray:
    """The public forward kinematics as it was before the one-pose kernel (the baseline)."""
    rho = np.asarray(lengths, dtype=float)
    if rho.shape != (mechanism.n_cables,) or not np.all(np.isfinite(rho)) or np.any(rho < 0):
        raise ValueError("bad lengths")
    g = np.asarray(guess, dtype=float)
    if g.shape != (3,) or not np.all(np.isfinite(g)):
        raise ValueError("bad guess")
    x, y, z, _rms, _its, _ok = mechanism.fk_floats(rho.tolist(), float(g[0]), float(g[1]),
                                                  float(g[2]))
    p = np.array([x, y, z])
    _residuals = mechanism.cable_lengths(p[None])[0] - rho  # what it computed and returned
    return p


def _percentile(times: list[int], q: float) -> float:
    return float(np.percentile(np.asarray(times, dtype=float), q)) * 1e-3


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

    # The one-pose public calls, as a user makes them, and the paths they replaced.
    n_public = 2000 if quick else 20000
    arrays = list(lengths[1 : n_public + 1])
    guesses = list(path[:n_public])
    fk_args = list(zip(arrays, guesses, strict=True))
    fk = mech.forward_kinematics
    previous = _previous_forward_kinematics
    _time_calls(fk, fk_args[:500])  # warm-up
    _time_calls(lambda rho, g: previous(mech, rho, g), fk_args[:500])
    public_fk = _time_calls(fk, fk_args)
    public_fk_baseline = _time_calls(lambda rho, g: previous(mech, rho, g), fk_args)
    poses = [(p,) for p in path[1 : n_public + 1]]
    batched_poses = [(p[None],) for p in path[1 : n_public + 1]]
    one_pose = {}
    for name, call in (("lengths", mech.cable_lengths), ("jacobian", mech.jacobian)):
        _time_calls(call, poses[:500])
        _time_calls(call, batched_poses[:500])
        one_pose[name] = _time_calls(call, poses)
        one_pose[name + "_baseline"] = _time_calls(call, batched_poses)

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
        "fk_public_us_median": statistics.median(public_fk) * 1e-3,
        "fk_public_us_p99": _percentile(public_fk, 99),
        "fk_public_us_median_baseline": statistics.median(public_fk_baseline) * 1e-3,
        "lengths_one_us_median": statistics.median(one_pose["lengths"]) * 1e-3,
        "lengths_one_us_p99": _percentile(one_pose["lengths"], 99),
        "lengths_one_us_median_baseline": statistics.median(one_pose["lengths_baseline"]) * 1e-3,
        "jacobian_one_us_median": statistics.median(one_pose["jacobian"]) * 1e-3,
        "jacobian_one_us_p99": _percentile(one_pose["jacobian"], 99),
        "jacobian_one_us_median_baseline": statistics.median(one_pose["jacobian_baseline"])
        * 1e-3,
        "lengths_1e6_s": statistics.median(batched),
        "lengths_1e6_s_baseline": statistics.median(naive),
        "lengths_1e6_s_baseline_extrapolated": n_naive < n_points,
        "lengths_baseline_points": n_naive,
    }
