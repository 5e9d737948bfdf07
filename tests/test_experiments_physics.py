"""Quick modes of the closed-loop experiments: metrics keys, finite and physically sensible
numbers, valid PNG figures."""

import itertools
import json
import math

import numpy as np
import pytest

from cablehaptics.errors import ConfigurationError
from cablehaptics.experiments import SerialExecutor, run_experiment
from cablehaptics.experiments.bounce import ideal_bounce
from cablehaptics.experiments.metrics import (
    apex_heights,
    contact_restitution,
    reference_apex_heights,
)

PNG = b"\x89PNG\r\n\x1a\n"


def _check_common(out, metrics):
    on_disk = json.loads((out / "metrics.json").read_text())
    assert on_disk["experiment"] == metrics["experiment"]
    for name in metrics["figures"]:
        data = (out / name).read_bytes()
        assert data.startswith(PNG) and len(data) > 5000
    for row in metrics["summary"]:
        assert {"quantity", "value", "unit", "paper"} <= set(row)


def test_ideal_bounce_matches_the_restitution_formula_for_a_stiff_contact():
    # With a very stiff contact, gravity during contact matters little (g / (omega v) ~ 1 %):
    # h_k = h_0 e^(2k).
    m, k, c, h0 = 1.0, 1.0e6, 100.0, 0.1
    _t, h = ideal_bounce(m, k, c, 0.0, h0, 9.81, 0.8, step=2e-6)
    e = contact_restitution(m, k, c)
    got = apex_heights(h)
    np.testing.assert_allclose(got[:3], reference_apex_heights(h0, e, 3), rtol=0.02)


def test_bounce_quick(tmp_path):
    metrics = run_experiment("bounce", tmp_path, quick=True)
    _check_common(tmp_path, metrics)
    for key in ("apex_heights", "reference_apex_heights", "mass", "stiffness", "damping",
                "restitution", "ideal_apex_heights", "apex_errors_percent"):
        assert key in metrics
    zeta = metrics["damping"] / (2 * math.sqrt(metrics["stiffness"] * metrics["mass"]))
    assert metrics["restitution"] == pytest.approx(
        math.exp(-zeta * math.pi / math.sqrt(1 - zeta**2)))
    ref = metrics["reference_apex_heights"]
    assert all(b < a for a, b in itertools.pairwise(ref))
    # The ideal model differs from the formula only by gravity during contact: a few percent.
    np.testing.assert_allclose(metrics["ideal_apex_heights"][:3], ref[:3], rtol=0.06)
    assert metrics["apex_heights"] and all(np.isfinite(metrics["apex_heights"]))
    assert all(h > 0 for h in metrics["apex_heights"])


def test_bounce_rejects_unknown_override(tmp_path):
    from cablehaptics.experiments.bounce import run_bounce

    with pytest.raises(ConfigurationError, match="bogus"):
        run_bounce(tmp_path, quick=True, bogus=1.0)


def test_edges_quick(tmp_path):
    metrics = run_experiment("edges", tmp_path, quick=True, executor=SerialExecutor())
    _check_common(tmp_path, metrics)
    cases = {c["edge_exponent"]: c for c in metrics["cases"]}
    nearest, weighted = cases[None], cases[2.0]
    # Fig. 6(a): the nearest-face normal flips by 90 degrees in one step under the edge.
    assert nearest["max_direction_jump_deg"] == pytest.approx(90.0, abs=5.0)
    assert weighted["max_direction_jump_deg"] < nearest["max_direction_jump_deg"]
    for c in metrics["cases"]:
        assert c["sideways_push_n"] >= 0 and math.isfinite(c["sideways_impulse_ns"])
        assert 0 < c["max_penetration_m"] < 0.05


def test_trajectory_quick(tmp_path):
    metrics = run_experiment("trajectory", tmp_path, quick=True)
    _check_common(tmp_path, metrics)
    assert set(metrics["max_penetration"]) == {"box", "sphere"}
    for name, depth in metrics["max_penetration"].items():
        assert 0.0 < depth < 0.05, name  # the hand touched each object, none was broken
    assert 0.0 <= metrics["min_tension"] < 100.0
    assert all(v >= 0 and math.isfinite(v) for v in metrics["surface_oscillation"].values())


def test_bandwidth_quick(tmp_path):
    metrics = run_experiment("bandwidth", tmp_path, quick=True, executor=SerialExecutor())
    _check_common(tmp_path, metrics)
    assert len(metrics["frequencies_hz"]) == len(metrics["gain_db"]) == len(metrics["phase_deg"])
    assert all(math.isfinite(g) and -60 < g < 12 for g in metrics["gain_db"])
    assert all(-180 <= p <= 180 for p in metrics["phase_deg"])
    bw = metrics["bandwidth_hz"]
    assert bw is None or bw > 0
    # The loop lags more at high frequency: phase at the top below phase at the bottom.
    assert metrics["phase_deg"][-1] < metrics["phase_deg"][0]
    assert len(metrics["cases"]) == 4


def test_unknown_experiment_and_plant(tmp_path):
    with pytest.raises(ConfigurationError, match="experiment = 'nope'"):
        run_experiment("nope", tmp_path)
    with pytest.raises(ConfigurationError, match="plant = 'soft'"):
        run_experiment("bounce", tmp_path, plant="soft")
