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
    # The default ball is renderable: the sampled spring's bound c_w > K T / 2 holds.
    assert metrics["damping"] > metrics["sampled_spring_bound_n_s_m"]
    # Gravity during the 22 ms contact, which the restitution formula neglects, lowers the
    # ideal model's apexes below h_0 e^(2k), more at each slower bounce.
    formula = metrics["formula_errors_percent"][:3]
    assert all(-40 < e < 0 for e in formula) and formula[2] < formula[0]
    # With the inertial feed-forward the closed loop renders the ideal ball: its first three
    # apexes within 10 % of the ideal model's.
    assert metrics["feedforward"] == "full"
    assert len(metrics["apex_heights"]) >= 3
    assert all(abs(e) < 10.0 for e in metrics["errors_vs_ideal_percent"][:3])
    # The mechanism: a platform lagging the model injects energy (the delayed spring's -K d
    # damping). The static feed-forward lags by more than a millisecond and overshoots the ideal
    # apexes; the paper's law lags more still.
    cases = metrics["feedforward_cases"]
    lag = {ff: float(np.mean(c["contact_delays_ms"])) for ff, c in cases.items()}
    assert lag["none"] > lag["static"] > 1.0 > abs(lag["full"])
    assert cases["static"]["apex_heights"][0] > 1.5 * metrics["ideal_apex_heights"][0]
    # A free ball matched on the first bounce is close there.
    assert abs(metrics["errors_vs_matched_percent"][0]) < 5.0


def test_bounce_rejects_unknown_override(tmp_path):
    from cablehaptics.experiments.bounce import run_bounce

    with pytest.raises(ConfigurationError, match="bogus"):
        run_bounce(tmp_path, quick=True, bogus=1.0)


def test_edges_quick(tmp_path):
    metrics = run_experiment("edges", tmp_path, quick=True, executor=SerialExecutor())
    _check_common(tmp_path, metrics)
    cases = {c["edge_exponent"]: c for c in metrics["cases"] if c["rendering"] == "penalty"}
    nearest, weighted = cases[None], cases[2.0]
    proxy = next(c for c in metrics["cases"] if c["rendering"] == "proxy")
    # The proxy beside them, on the same path: the force turns smoothly around the edge.
    assert proxy["max_direction_jump_deg"] <= 2.0
    assert proxy["max_direction_jump_deg"] < weighted["max_direction_jump_deg"]
    # Fig. 6(a): the nearest-face normal flips by 90 degrees in one step under the edge.
    assert nearest["max_direction_jump_deg"] == pytest.approx(90.0, abs=5.0)
    assert weighted["max_direction_jump_deg"] < nearest["max_direction_jump_deg"]
    # ... and the sideways push comes on more suddenly than with the weighted normal.
    assert nearest["sideways_push_onset_n_per_step"] > weighted["sideways_push_onset_n_per_step"]
    for c in metrics["cases"]:
        assert c["sideways_push_n"] >= c["sideways_push_onset_n_per_step"] >= 0
        # The impulse is at most the peak times the time spent rounding the corner.
        assert 0 <= c["sideways_impulse_ns"] <= c["sideways_push_n"] * c["corner_time_s"] + 1e-12
        assert 0 < c["max_penetration_m"] < 0.05


def test_trajectory_quick(tmp_path):
    metrics = run_experiment("trajectory", tmp_path, quick=True)
    _check_common(tmp_path, metrics)
    assert set(metrics["max_penetration"]) == {"box", "sphere"}
    for name, depth in metrics["max_penetration"].items():
        assert 0.0 < depth < 0.05, name  # the hand touched each object, none was broken
    assert all(v >= 0 and math.isfinite(v) for v in metrics["surface_oscillation"].values())
    # The demanding controller (inertial feed-forward, 50 N) keeps every cable taut, within the
    # motors' 100 N; so do the defaults (the tracking floor sees the cables' stretch at the
    # presses: issue 13's target is 0.5 t_min at all times; measured t_min).
    t_min = 5.0
    assert t_min - 1e-6 <= metrics["min_tension"] and metrics["max_tension"] < 100.0
    assert metrics["default_controller"]["min_tension"] >= 0.5 * t_min
    assert not any(metrics["sustained_oscillation"].values())
    proxy = metrics["proxy_rendering"]
    assert set(proxy["max_penetration"]) == {"box", "sphere"}
    # The proxy holds the handle like the penalty law does (a lost proxy would let it sink).
    for name, depth in proxy["max_penetration"].items():
        assert 0.0 < depth <= 2.0 * metrics["max_penetration"][name] + 1e-3, name
    assert not any(proxy["sustained_oscillation"].values())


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
    cases = {(c["feedforward"], c["hand"]): c for c in metrics["cases"]}
    assert set(cases) == {(ff, h) for ff in ("none", "static", "full") for h in (False, True)}
    # With the force feed-forward the cables hold the platform's weight and the hand's measured
    # force, so the velocity command is followed at low frequency, hand or not (within 1 dB);
    # the paper's law alone holds every tension with a velocity error and falls short.
    for ff in ("static", "full"):
        for hand in (False, True):
            assert abs(cases[ff, hand]["gain_db"][0]) < 1.0, (ff, hand)
    assert cases["none", False]["gain_db"][0] < cases["static", False]["gain_db"][0] - 1.0
    assert cases["none", True]["gain_db"][0] < -6.0
    # The inertial terms cut the phase lag at the loop's resonance (20 Hz).
    assert cases["full", False]["phase_deg"][2] > cases["static", False]["phase_deg"][2] + 10.0


def test_unknown_experiment_and_plant(tmp_path):
    with pytest.raises(ConfigurationError, match="experiment = 'nope'"):
        run_experiment("nope", tmp_path)
    with pytest.raises(ConfigurationError, match="plant = 'soft'"):
        run_experiment("bounce", tmp_path, plant="soft")
