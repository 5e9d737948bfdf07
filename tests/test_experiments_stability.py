"""The Z-width sweep: the classifier on synthetic signals, and the same classification through
a local Dask cluster and the process pool."""

import json

import numpy as np
import pytest

from cablehaptics.experiments import ProcessExecutor
from cablehaptics.experiments.stability import classify_run, run_stability

PNG = b"\x89PNG\r\n\x1a\n"


def _signals(kind):
    dt = 1e-3
    t = np.arange(0, 0.6, dt)
    pen = np.full_like(t, 1e-3)
    v = np.zeros((t.size, 3))
    f = np.zeros((t.size, 3))
    if kind == "cycle":
        pen = pen + 2e-4 * np.sin(2 * np.pi * 40 * t)
    if kind == "active":
        # The device pushes the hand along its motion: f . v < 0, energy flows out.
        v[:, 2] = 0.1
        f[:, 2] = -1.0
    return t, pen, f, v, dt


@pytest.mark.parametrize("kind, reason", [("still", "stable"), ("cycle", "limit cycle"),
                                          ("active", "active")])
def test_classifier(kind, reason):
    t, pen, f, v, dt = _signals(kind)
    got = classify_run(t, pen, f, v, dt, window=0.1, energy_tolerance=0.01,
                       oscillation_tolerance=2e-5)
    assert got["reason"] == reason
    assert got["stable"] == (reason == "stable")


GRID = {"stiffness": [1.0e4, 2.0e5], "damping": [100.0], "mass": [0.5]}


def test_sweep_same_on_dask_and_process_pool(tmp_path):
    distributed = pytest.importorskip("distributed")
    from cablehaptics.experiments import DaskExecutor

    with distributed.LocalCluster(n_workers=1, processes=False, dashboard_address=None) as cl:
        with DaskExecutor(cl.scheduler_address) as ex:
            on_dask = run_stability(tmp_path / "dask", quick=True, executor=ex, grid=GRID)
    with ProcessExecutor(2) as ex:
        local = run_stability(tmp_path / "local", quick=True, executor=ex, grid=GRID)
    assert [r["reason"] for r in on_dask["runs"]] == [r["reason"] for r in local["runs"]]
    assert on_dask["max_stable_stiffness"] == local["max_stable_stiffness"]
    assert on_dask["executor"].startswith("dask(")
    metrics = json.loads((tmp_path / "local" / "metrics.json").read_text())
    assert (tmp_path / "local" / "zwidth.png").read_bytes().startswith(PNG)
    for run in metrics["runs"]:
        assert run["reason"] in {"stable", "limit cycle", "active", "diverged"}
        if run["reason"] != "diverged":
            assert np.isfinite(run["max_penetration"]) and run["max_penetration"] >= 0
            assert run["min_energy"] <= 0
    # The largest stable stiffness is a grid value (or 0) and consistent with the runs.
    best = metrics["max_stable_stiffness"]["0.5"]["100"]
    assert best in (0.0, *GRID["stiffness"])
    assert metrics["max_stable_stiffness_overall"] == best
