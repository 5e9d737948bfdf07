"""A Z-width cell without the work it does not need (no supervisor for the strike, no copy of
the paper's device for the press test, one diagnostics builder per layout): every result is
the one the former code path gives, computed in the same run."""

import dataclasses
import math

import pytest

from cablehaptics.experiments import scenarios, stability, transparency
from cablehaptics.simulation import device as device_module


def _task(plant, k, cw, m):
    return {"plant": plant, "stiffness": k, "damping": cw, "mass": m, "duration": 1.5,
            "window": 0.25, "seed": 3, "model_damping": 4.0, "energy_tolerance": 0.01,
            "oscillation_tolerance": 2.0e-5}


def _same(a, b):
    assert a.keys() == b.keys()
    for key in a:
        x, y = a[key], b[key]
        if isinstance(x, float) and math.isnan(x):
            assert isinstance(y, float) and math.isnan(y), key
        else:
            assert x == y and type(x) is type(y), key


def _former_path(monkeypatch):
    """The code path before the trim: the strike's session with its supervisor, the press
    test's device on a copy of the paper's spec, a diagnostics builder generated per device."""
    built = []

    def with_supervisor(*args, supervised=True, **kwargs):
        s = scenarios.build_session(*args, **kwargs)  # supervised, as it always was
        built.append(s.supervisor)
        return s

    monkeypatch.setattr(stability, "build_session", with_supervisor)
    monkeypatch.setattr(transparency, "_true_spec", transparency.scaled_ea_spec)
    monkeypatch.setattr(device_module, "_dict_builder", device_module._dict_builder.__wrapped__)
    return built


@pytest.mark.parametrize(
    "cell",
    [("lumped", 1.0e4, 20.0, 0.5), ("lumped", 1.0e5, 100.0, 2.0),
     ("lumped", 5.0e5, 0.0, 0.5), ("rigid", 2.0e4, 50.0, 0.5)],
)
def test_a_cell_gives_the_former_code_paths_result(cell, monkeypatch):
    task = _task(*cell)
    now = stability._strike(task)
    with monkeypatch.context() as mp:
        built = _former_path(mp)
        before = stability._strike(task)
    assert built and built[0] is not None  # the former path did build the supervisor
    _same(now, before)
    _same(now, dataclasses.asdict(stability.StabilityRun(**now)))  # the fields, in order
    assert list(now) == [f.name for f in dataclasses.fields(stability.StabilityRun)]


def test_the_cells_cover_stable_and_unstable_verdicts(monkeypatch):
    verdicts = {stability._strike(_task("lumped", k, cw, 0.5))["reason"]
                for k, cw in ((1.0e4, 20.0), (5.0e5, 0.0))}
    assert "stable" in verdicts and len(verdicts) == 2


def test_a_press_test_on_scaled_cables_still_scales_them():
    # the trimmed branch is factor 1 only: EA off by 30 % changes what is felt
    nominal = transparency.measure_felt_stiffness(2.0e4, seed=1)
    scaled = transparency.measure_felt_stiffness(2.0e4, seed=1, true_ea_factor=1.3)
    assert scaled.felt != nominal.felt


def test_an_unsupervised_session_has_no_supervisor():
    assert scenarios.build_session("box_sphere", supervised=False).supervisor is None
    assert scenarios.build_session("box_sphere").supervisor is not None
