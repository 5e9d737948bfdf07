"""The benchmark command: every key present and finite (no timing is asserted here)."""

import json
import math

import pytest

from cablehaptics.bench.runner import TARGETS, BenchReport, Target, _flatten
from cablehaptics.cli.main import main

KEYS = [
    "fk_us_median",
    "fk_public_us_median",
    "lengths_one_us_median",
    "jacobian_one_us_median",
    "help_s",
    "device_s",
    "lengths_1e6_s",
    "control_step_us_median",
    "control_step_us_p99",
    "sim_lumped_realtime_factor",
    "sim_rigid_realtime_factor",
    "loop_lateness_us_p99",
    "loop_overrun_fraction",
]
BASELINED = [
    "fk_us_median",
    "fk_public_us_median",
    "lengths_one_us_median",
    "jacobian_one_us_median",
    "help_s",
    "lengths_1e6_s",
    "control_step_us_median",
    "control_step_us_p99",
    "loop_lateness_us_p99",
    "loop_overrun_fraction",
]


def test_target_comparison_directions():
    upper = Target("x", 10.0, True, "x", "us")
    lower = Target("y", 100.0, False, "y", "x")
    assert upper.met(9.9) and not upper.met(10.1)
    assert lower.met(120.0) and not lower.met(99.0)


def test_flatten_keeps_calibration_map_and_its_entries():
    flat = _flatten({"calibration_s": {"30": 0.01, "1000": 0.2}, "fk_us_median": 5.0})
    assert flat["calibration_s"] == {"30": 0.01, "1000": 0.2}
    assert flat["calibration_s.30"] == 0.01
    assert flat["fk_us_median"] == 5.0


def test_markdown_marks_missed_and_unrun_targets():
    report = BenchReport({"fk_us_median": 50.0, "fk_us_median_baseline": 500.0}, {}, {}, 1.0)
    table = report.markdown()
    row = next(line for line in table.splitlines() if "forward kinematics" in line)
    assert "| no |" in row and "10x better" in row
    assert "not run" in table


@pytest.mark.slow
def test_bench_quick_writes_every_key(tmp_path, capsys):
    out = tmp_path / "bench.json"
    rc = main(["bench", "--quick", "--json", str(out)])
    data = json.loads(out.read_text())
    assert data["errors"] == {}, data["errors"]
    assert rc == 0
    results = data["results"]
    for key in KEYS:
        assert math.isfinite(results[key]), key
    for key in BASELINED:
        assert math.isfinite(results[f"{key}_baseline"]), key
    calib = results["calibration_s"]
    assert {"30", "1000", "10000"} <= set(calib)
    assert all(math.isfinite(v) and v > 0 for v in calib.values())
    assert isinstance(results["calibration_s_baseline"], dict)
    assert set(data["targets"]) == {t.key for t in TARGETS}
    assert data["machine"]["cores"] >= 1
    assert (tmp_path / "bench.md").read_text().startswith("| benchmark |")
