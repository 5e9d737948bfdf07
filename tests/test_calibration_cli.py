"""Calibration data files, the calibrate and synth-calibration commands, the study."""

import json

import numpy as np
import pytest

from cablehaptics.calibration import run_calibration_study
from cablehaptics.calibration.data import read_measurements, read_visits, write_readings
from cablehaptics.cli.main import main
from cablehaptics.device import load_device
from cablehaptics.errors import ConfigurationError


def test_readings_round_trip(tmp_path):
    values = np.random.default_rng(0).normal(size=(13, 4))
    write_readings(tmp_path / "m.csv", values)
    assert (tmp_path / "m.csv").read_text().splitlines()[0] == "d_rho_1,d_rho_2,d_rho_3,d_rho_4"
    np.testing.assert_array_equal(read_measurements(tmp_path / "m.csv", 4), values)


@pytest.mark.parametrize(
    "text, match",
    [
        ("d_rho_1,d_rho_2,d_rho_3,d_rho_4\n1,2,x,4\n", r"row 1, column d_rho_3 = 'x'.*finite"),
        ("d_rho_1,d_rho_2,d_rho_3,d_rho_4\n1,2,3,4\n1,nan,3,4\n", "row 2, column d_rho_2"),
        ("d_rho_1,d_rho_2,d_rho_3,d_rho_4\n1,2,3,inf\n", "row 1, column d_rho_4 = 'inf'"),
        ("d_rho_1,d_rho_2,d_rho_3\n1,2,3\n", "header.*4 columns.*4-cable device, got 3"),
        ("d_rho_1,d_rho_2,d_rho_3,d_rho_4\n1,2,3\n", "row 1.*4 cells.*got 3"),
        ("a,b,c,d\n1,2,3,4\n", "header = 'a,b,c,d'"),
        ("", "empty file"),
    ],
)
def test_bad_measurement_files(tmp_path, text, match):
    path = tmp_path / "bad.csv"
    path.write_text(text)
    with pytest.raises(ConfigurationError, match=match):
        read_measurements(path, 4)


def test_visits_shape(tmp_path):
    write_readings(tmp_path / "v.csv", np.zeros((3, 4)))
    with pytest.raises(ConfigurationError, match=r"rows = 3: expected exactly m = 4 rows"):
        read_visits(tmp_path / "v.csv", 4)
    with pytest.raises(ConfigurationError, match="an existing CSV file"):
        read_visits(tmp_path / "missing.csv", 4)


def test_synth_then_calibrate_flow(tmp_path, paper):
    d = tmp_path / "data"
    assert main(["synth-calibration", str(d), "--poses", "40", "--seed", "3"]) == 0
    truth = json.loads((d / "truth.json").read_text())
    out, dev = tmp_path / "result.json", tmp_path / "cal.toml"
    code = main(["calibrate", str(d / "measurements.csv"), "--visits", str(d / "visits.csv"),
                 "--out", str(out), "--write-device", str(dev), "--quiet"])
    assert code == 0
    result = json.loads(out.read_text())
    for key in ("anchors", "initial_lengths", "anchor_std", "initial_length_std", "rms_residual",
                "condition_number", "n_poses", "converged"):
        assert key in result
    assert result["n_poses"] == 40 and result["converged"]
    err = np.abs(np.array(result["anchors"]) - np.array(truth["anchors"]))
    assert np.all(err <= 5 * np.array(result["anchor_std"]) + 1e-12)
    spec = load_device(dev)
    np.testing.assert_allclose(spec.mechanism.anchors, result["anchors"])
    np.testing.assert_allclose(spec.mechanism.attachments, paper.mechanism.attachments)


def test_calibrate_command_errors_write_nothing(tmp_path, capsys):
    data = synthesize_files(tmp_path, 12)
    out = tmp_path / "r.json"
    few = tmp_path / "few.csv"
    few.write_text("\n".join(data.read_text().splitlines()[:10]) + "\n")  # 9 poses
    assert main(["calibrate", str(few), "--visits", str(tmp_path / "visits.csv"),
                 "--out", str(out)]) == 2
    assert "at least 10 poses" in capsys.readouterr().err
    bad = tmp_path / "bad.csv"
    bad.write_text(data.read_text().replace("\n", "\nnope,1,2,3\n", 1))
    assert main(["calibrate", str(bad), "--out", str(out)]) == 2
    assert "row 1, column d_rho_1" in capsys.readouterr().err
    visits3 = tmp_path / "v3.csv"
    visits3.write_text("\n".join((tmp_path / "visits.csv").read_text().splitlines()[:4]) + "\n")
    assert main(["calibrate", str(data), "--visits", str(visits3), "--out", str(out)]) == 2
    assert "exactly m = 4 rows" in capsys.readouterr().err
    assert not out.exists()


def synthesize_files(tmp_path, n):
    assert main(["synth-calibration", str(tmp_path), "--poses", str(n)]) == 0
    return tmp_path / "measurements.csv"


def test_study_quick(tmp_path):
    m = run_calibration_study(tmp_path, quick=True, n_values=[10, 30], draws=3, crb_draws=40)
    for name in ("fig3_anchor_coordinate.png", "fig4_rms_residual.png", "crb_ratio.png",
                 "metrics.json"):
        assert (tmp_path / name).stat().st_size > 0
    saved = json.loads((tmp_path / "metrics.json").read_text())
    assert saved["summary"] == m["summary"]
    assert m["fig3_fig4"]["n"] == [10, 30]
    assert len(m["fig3_fig4"]["length"]["anchor_coordinate"]) == 2
    assert m["crb"]["length"]["max_ratio"] <= 1.3  # 40 draws: loose; the solver test is tight
    assert 0.5 < m["crb"]["length"]["aggregate_ratio"] < 1.3
