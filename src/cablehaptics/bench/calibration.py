"""Benchmark of the self-calibration (issue 3 targets: n = 30 in 50 ms, n = 100,000 in 5 s, 2 GB).

Measured on synthetic data of the paper's device (0.5 mm noise, quantisation, stretch, tilt):

- ``calibration_s``: median wall time [s] of the whole :func:`~cablehaptics.calibration.calibrate`
  call with the default method (``"schur"``): step 1 from the visits, forward kinematics of every
  pose, the refinement, the covariance, the condition number and the outlier test.
- ``calibration_s_trf``: the same call with ``method="trf"`` (scipy ``least_squares`` with the
  sparse analytic H and LSMR), up to n = 10,000.
- ``calibration_s_baseline``: the lsqnonlin-style baseline, scipy TRF with a dense
  finite-difference Jacobian and the exact trust-region solver, from the same starting point
  (solve only, which favours the baseline); only at n = 30, since at n = 1,000 each Jacobian
  costs 3,010 residual evaluations and each step a dense SVD of a 4,000 x 3,010 matrix.
- ``calibration_s_baseline_lbfgsb``: L-BFGS-B on the cost with finite-difference gradients, n = 30.
- ``calibration_s_numpy`` and ``calibration_s_compiled``: the same call with ``kernels="numpy"``
  (the cable-major numpy algebra) and ``kernels="compiled"`` (the numba kernels), in the same
  process, so both run warm. The default, ``kernels="auto"``, is the compiled one here, since
  this process has numba loaded, and the numpy one in a fresh process (the command below).
- ``calibration_peak_mb_100000``: peak resident memory [MB] (``VmHWM`` of
  ``/proc/self/status``; ``ru_maxrss`` would include the benchmark process's image, which Linux
  keeps across the child's exec) of a fresh subprocess that generates the n = 100,000 data and
  calibrates it (interpreter and data included).
- ``calibrate_cli_s`` / ``calibrate_cli_s_baseline`` (medians over the repeats, with ``_p99``;
  ``calibrate_cli_s_ratio`` = baseline / new), ``calibrate_cli_peak_mb`` / ``..._baseline``
  (the largest over the repeats): the whole command
  ``cablehaptics calibrate MEASUREMENTS.csv --visits VISITS.csv --out result.json`` as a user
  calls it, each run a fresh interpreter on the CSV files that ``synth-calibration`` writes (n =
  100,000; n = 10,000 with ``quick``), timed around ``subprocess.run``. The baseline is the same
  command with ``--kernels compiled`` (the numba route that was the default before), the two
  runs interleaved, after one warm-up run of each (so numba's on-disk cache is filled, and the
  baseline pays only numba's import and start-up, as a user's second run would).
  ``calibrate_cli_same_result``: whether both wrote the same anchors and initial lengths (to
  1e-12 m). (The ``startup`` topic times the default command alone, for the target row.)
- ``robust_*``: robust losses on the same data with gross errors (one cable of every 20th pose
  off by 5-20 mm), at n = 30 and 1,500 (and 100,000 without ``quick``), for ``soft_l1``,
  ``huber`` and ``cauchy``, keyed ``"<loss>/<n>"``: ``robust_iterations_<route>`` and
  ``robust_s_<route>`` (the whole ``calibrate`` call, median; routes ``numpy`` and
  ``compiled``), ``robust_converged_<route>``, ``robust_cost`` and
  ``robust_routes_max_anchor_diff`` [m]. Baselines in the same run: ``robust_s_linear`` (the
  plain loss on the same data) and, at n = 1,500, ``robust_trf_s`` / ``robust_trf_nfev`` /
  ``robust_trf_converged`` / ``robust_trf_cost`` (scipy's ``least_squares`` with the same loss
  and f_scale, ``method="trf"``, up to 1,000 evaluations).
- ``robust_cli_s`` (keyed by loss, and ``linear`` as the baseline): the whole command
  ``cablehaptics calibrate M.csv --visits V.csv --loss LOSS`` on n = 10,000 poses with gross
  errors (the numpy route, a fresh interpreter per run, median of the repeats after a warm-up);
  ``robust_cli_iterations`` from the written JSON.
"""

from __future__ import annotations

import json
import resource
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

import numpy as np
from scipy.optimize import least_squares, minimize

from ..calibration import CalibrationProblem, calibrate, initial_estimate, initial_positions
from ..calibration.synthetic import synthesize
from ..device.spec import paper_device

__all__ = ["run"]

_SIZES = (30, 1000, 10000, 100000)


def _median_time(fn, repeats: int) -> float:
    fn()  # warm-up
    times = []
    for _ in range(repeats):
        t = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t)
    return statistics.median(times)


def _peak_memory_mb(n: int) -> float:
    code = (
        "import resource\n"
        "from cablehaptics.calibration import calibrate, synthesize\n"
        "from cablehaptics.device import paper_device\n"
        f"d = synthesize(paper_device(), {n}, seed=1, noise_std=5e-4)\n"
        "calibrate(d.measurements, d.attachments, visits=d.visits)\n"
        "print(next(int(line.split()[1]) for line in open('/proc/self/status')\n"
        "           if line.startswith('VmHWM:')))\n"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    return float(out.stdout.strip().splitlines()[-1]) / 1024.0  # Linux reports KiB


def _whole_command(n: int, repeats: int) -> dict[str, Any]:
    """Time ``cablehaptics calibrate`` of n poses, default against ``--kernels compiled``."""
    from .startup import _timed  # a fresh interpreter per run, with its own peak memory

    out: dict[str, Any] = {}
    with tempfile.TemporaryDirectory(prefix="cablehaptics-bench-calibrate-") as tmp:
        data = Path(tmp) / f"n{n}"
        _timed(["synth-calibration", "--poses", str(n), "--seed", "1", str(data)])
        common = ["calibrate", str(data / "measurements.csv"), "--visits",
                  str(data / "visits.csv"), "--quiet", "--out"]
        routes = {"new": [], "baseline": ["--kernels", "compiled"]}
        times: dict[str, list[float]] = {k: [] for k in routes}
        peaks: dict[str, list[float]] = {k: [] for k in routes}
        for k in range(repeats + 1):  # the first round warms the caches
            for name, extra in routes.items():
                seconds, peak = _timed([*common, str(Path(tmp) / f"{name}.json"), *extra])
                if k:
                    times[name].append(seconds)
                    peaks[name].append(peak)
        new = json.loads((Path(tmp) / "new.json").read_text())
        old = json.loads((Path(tmp) / "baseline.json").read_text())
    same = all(np.allclose(new[key], old[key], rtol=0, atol=1e-12)
               for key in ("anchors", "initial_lengths"))
    key = str(n)
    out["calibrate_cli_s"] = {key: statistics.median(times["new"])}
    out["calibrate_cli_s_p99"] = {key: float(np.percentile(times["new"], 99))}
    out["calibrate_cli_s_baseline"] = {key: statistics.median(times["baseline"])}
    out["calibrate_cli_s_baseline_p99"] = {key: float(np.percentile(times["baseline"], 99))}
    out["calibrate_cli_s_ratio"] = {
        key: out["calibrate_cli_s_baseline"][key] / out["calibrate_cli_s"][key]}
    out["calibrate_cli_peak_mb"] = {key: max(peaks["new"])}
    out["calibrate_cli_peak_mb_baseline"] = {key: max(peaks["baseline"])}
    out["calibrate_cli_same_result"] = bool(same)
    out["calibrate_cli_repeats"] = repeats
    return out


def run(quick: bool) -> dict[str, Any]:
    """Run the calibration benchmark; ``quick`` skips n = 100,000 and uses fewer repeats."""
    from .. import _jit

    # numba loaded, as the topics before this one leave it in a full run, so that the default
    # (kernels="auto") is the compiled route here whether or not this topic runs alone; the
    # numpy route, a fresh session's default, is timed beside it (calibration_s_numpy).
    _jit.HAVE_NUMBA  # noqa: B018 (loads numba)
    spec = paper_device()
    sizes = _SIZES[:-1] if quick else _SIZES
    repeats = {30: 5, 1000: 3, 10000: 1, 100000: 1} if quick else {
        30: 21, 1000: 7, 10000: 3, 100000: 3}
    data = {n: synthesize(spec, n, seed=1, noise_std=5e-4) for n in sizes}
    out: dict[str, Any] = {"calibration_s": {}, "calibration_s_numpy": {},
                           "calibration_s_compiled": {}, "calibration_s_trf": {}}
    for n in sizes:
        d = data[n]
        out["calibration_s"][str(n)] = _median_time(
            lambda d=d: calibrate(d.measurements, d.attachments, visits=d.visits), repeats[n]
        )
        for kernels in ("numpy", "compiled"):
            out[f"calibration_s_{kernels}"][str(n)] = _median_time(
                lambda d=d, k=kernels: calibrate(d.measurements, d.attachments, visits=d.visits,
                                                 kernels=k), repeats[n]
            )
        if n <= 10000:
            out["calibration_s_trf"][str(n)] = _median_time(
                lambda d=d: calibrate(d.measurements, d.attachments, visits=d.visits,
                                      method="trf"),
                1 if n >= 10000 else max(1, repeats[n] // 2),
            )
    # Baselines at n = 30, from the same start as calibrate.
    d = data[30]
    est = initial_estimate(d.visits, d.attachments)
    problem = CalibrationProblem(d.measurements, d.attachments, est.anchors)
    p0 = initial_positions(est.anchors, d.attachments, d.measurements + est.initial_lengths)
    x0 = problem.pack(est.anchors, est.initial_lengths, p0)

    def dense_fd():
        return least_squares(problem.residuals, x0, jac="2-point", method="trf",
                             tr_solver="exact", x_scale="jac", ftol=1e-10, xtol=1e-10)

    def lbfgsb():
        return minimize(lambda x: 0.5 * float(np.sum(problem.residuals(x) ** 2)), x0,
                        method="L-BFGS-B", options={"maxiter": 3000, "maxfun": 1_000_000,
                                                     "ftol": 1e-15, "gtol": 1e-10})

    out["calibration_s_baseline"] = {"30": _median_time(dense_fd, 3 if quick else 5)}
    t = time.perf_counter()
    lb = lbfgsb()
    out["calibration_s_baseline_lbfgsb"] = {"30": time.perf_counter() - t}
    ours = calibrate(d.measurements, d.attachments, visits=d.visits)
    out["calibration_baseline_lbfgsb_cost_ratio_30"] = float(lb.fun / ours.cost)
    out["calibration_speedup_vs_dense_fd_30"] = (
        out["calibration_s_baseline"]["30"] / out["calibration_s"]["30"]
    )
    if quick:
        out["calibration_peak_mb_100000"] = None
        out["calibration_note"] = "quick: n = 100,000 skipped (time and memory); fewer repeats"
    else:
        out["calibration_peak_mb_100000"] = _peak_memory_mb(100000)
        out["calibration_note"] = f"repeats per n: {repeats}"
    out.update(_whole_command(10_000 if quick else 100_000, 3 if quick else 5))
    out.update(_robust(spec, quick))
    out["calibration_bench_process_maxrss_mb"] = (
        resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0
    )
    return out


_ROBUST = ("soft_l1", "huber", "cauchy")


def _with_gross_errors(spec, n: int):
    """Synthetic data (0.5 mm noise) with one cable of every 20th pose off by 5-20 mm."""
    d = synthesize(spec, n, seed=1, noise_std=5e-4)
    meas = d.measurements.copy()
    rng = np.random.default_rng(3)
    k = max(1, n // 20)
    rows = rng.choice(n, k, replace=False)
    meas[rows, rng.integers(0, meas.shape[1], k)] += rng.choice([-1, 1], k) * rng.uniform(
        5e-3, 2e-2, k)
    return d, meas


def _robust(spec, quick: bool) -> dict[str, Any]:
    """The robust-loss rows (see the module docstring)."""
    sizes = (30, 1500) if quick else (30, 1500, 100000)
    repeats = {30: 5, 1500: 3, 100000: 1}
    keys = ("robust_iterations_numpy", "robust_iterations_compiled", "robust_s_numpy",
            "robust_s_compiled", "robust_converged_numpy", "robust_converged_compiled",
            "robust_cost", "robust_routes_max_anchor_diff", "robust_s_linear", "robust_trf_s",
            "robust_trf_nfev", "robust_trf_converged", "robust_trf_cost")
    out: dict[str, Any] = {k: {} for k in keys}
    for n in sizes:
        d, meas = _with_gross_errors(spec, n)

        def call(loss, kernels="auto", method="schur", d=d, meas=meas):
            return calibrate(meas, d.attachments, visits=d.visits, loss=loss, kernels=kernels,
                             method=method, raise_on_failure=False,
                             max_iterations=1000 if method == "trf" else 200)

        out["robust_s_linear"][str(n)] = _median_time(lambda: call("linear"), repeats[n])
        for loss in _ROBUST:
            key = f"{loss}/{n}"
            results = {}
            for kernels in ("numpy", "compiled"):
                r = results[kernels] = call(loss, kernels)
                out[f"robust_iterations_{kernels}"][key] = r.iterations
                out[f"robust_converged_{kernels}"][key] = r.converged
                out[f"robust_s_{kernels}"][key] = _median_time(
                    lambda loss=loss, k=kernels: call(loss, k), repeats[n])
            out["robust_cost"][key] = results["numpy"].cost
            out["robust_routes_max_anchor_diff"][key] = float(
                np.abs(results["numpy"].anchors - results["compiled"].anchors).max())
            if n == 1500:
                t = time.perf_counter()
                ref = call(loss, method="trf")
                out["robust_trf_s"][key] = time.perf_counter() - t
                out["robust_trf_nfev"][key] = ref.nfev
                out["robust_trf_converged"][key] = ref.converged
                out["robust_trf_cost"][key] = ref.cost
    out.update(_robust_command(spec, 3 if quick else 5))
    return out


def _robust_command(spec, repeats: int) -> dict[str, Any]:
    from .startup import _timed

    n = 10_000
    d, meas = _with_gross_errors(spec, n)
    header = ",".join(f"d_rho_{i + 1}" for i in range(meas.shape[1]))
    times: dict[str, float] = {}
    iterations: dict[str, int] = {}
    with tempfile.TemporaryDirectory(prefix="cablehaptics-bench-robust-") as tmp:
        m_csv, v_csv = Path(tmp) / "m.csv", Path(tmp) / "v.csv"
        np.savetxt(m_csv, meas, delimiter=",", header=header, comments="", fmt="%.9e")
        np.savetxt(v_csv, d.visits, delimiter=",", header=header, comments="", fmt="%.9e")
        for loss in ("linear", *_ROBUST):
            result = Path(tmp) / f"{loss}.json"
            argv = ["calibrate", str(m_csv), "--visits", str(v_csv), "--quiet", "--loss", loss,
                    "--max-residual", "1.0", "--out", str(result)]
            _timed(argv)  # warm-up
            times[loss] = statistics.median(_timed(argv)[0] for _ in range(repeats))
            iterations[loss] = json.loads(result.read_text())["iterations"]
    return {"robust_cli_s": times, "robust_cli_iterations": iterations,
            "robust_cli_poses": n, "robust_cli_repeats": repeats}
