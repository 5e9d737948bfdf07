"""Batched sweeps: many runs per executor task, results in task order."""

import tempfile

import pytest

from cablehaptics.experiments.executor import ProcessExecutor, SerialExecutor, batches


def _square(x):
    return x * x


def test_batches_keep_order_and_cover_every_task():
    tasks = list(range(103))
    parts = batches(tasks, 2)
    assert [t for part in parts for t in part] == tasks
    assert len(parts) <= 8 and all(parts)
    assert batches([], 2) == [] and batches([1], 4) == [[1]]
    assert len(batches(list(range(10)), 1, per_worker=20)) == 10  # never an empty batch


@pytest.mark.parametrize("make", [SerialExecutor, lambda: ProcessExecutor(2)])
def test_map_batched_equals_map(make):
    tasks = list(range(37))
    with make() as ex:
        assert ex.map_batched(_square, tasks) == [t * t for t in tasks]
        assert ex.map_batched(_square, []) == []


def test_a_batched_stability_sweep_equals_cell_by_cell_runs():
    from cablehaptics.experiments.stability import _strike, run_stability

    grid = {"stiffness": [1.0e4, 5.0e5], "damping": [0.0, 100.0], "mass": [0.5]}
    with tempfile.TemporaryDirectory() as tmp:
        metrics = run_stability(tmp, grid=grid, quick=True, executor=SerialExecutor())
    runs = metrics["runs"]
    assert [(r["stiffness"], r["damping"]) for r in runs] == [
        (1.0e4, 0.0), (5.0e5, 0.0), (1.0e4, 100.0), (5.0e5, 100.0)]
    for r in runs:  # each cell alone, on the period-by-period path: the same verdict and floats
        task = {"plant": "lumped", "stiffness": r["stiffness"], "damping": r["damping"],
                "mass": 0.5, "duration": 0.8, "window": 0.15, "seed": 0, "model_damping": 4.0,
                "energy_tolerance": 0.01, "oscillation_tolerance": 2.0e-5, "fused": False}
        alone = _strike(task)
        assert alone.keys() == r.keys()
        for key, value in alone.items():
            assert value == r[key] or (value != value and r[key] != r[key]), key
