"""The run, demo, plot and export commands (kept short with --duration)."""

import csv
import json

import numpy as np

from cablehaptics.cli.main import main
from cablehaptics.runtime import load_log


def test_demo_writes_log_figures_and_summary(tmp_path, capsys):
    out = tmp_path / "demo"
    assert main(["demo", "--out", str(out), "--duration", "0.5", "--quiet"]) == 0
    text = capsys.readouterr().out
    assert "largest penetration" in text and "minimum cable tension" in text
    log = load_log(out / "log")
    assert len(log) == 500 and log.timing["n_steps"] == 500
    assert log.metadata["job"] == "demo" and log.metadata["scene"]["name"] == "box_sphere"
    for name in ("trajectory", "forces", "tensions", "timing"):
        png = out / "figures" / f"{name}.png"
        assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    summary = json.loads((out / "summary.json").read_text())
    assert summary["steps"] == 500
    assert summary["min_tension_n"] == np.min(log.per_cable("tension"))
    assert summary["max_penetration_m"] == np.max(log["penetration"])
    assert (out / "summary.txt").read_text().startswith("steps: 500")
    # Running it again replaces the old log.
    assert main(["demo", "--out", str(out), "--duration", "0.2", "--quiet", "--no-figures"]) == 0
    assert len(load_log(out / "log")) == 200


def test_commands_say_whether_the_stretch_compensation_is_on(tmp_path, capsys):
    """The controller's configuration is printed and recorded in the log header, from the
    controller that ran (its own properties), for the default and for the flag."""
    from cablehaptics.control import AdmittanceController
    from cablehaptics.device.spec import paper_device
    from cablehaptics.environment import Scene

    for flag, word in ((None, "off"), ("--stretch-compensation", "on")):
        out = tmp_path / f"run-{word}"
        argv = ["run", "--scene", "floor", "--hand", "none", "--duration", "0.05", "--quiet",
                "--out", str(out)] + ([flag] if flag else [])
        assert main(argv) == 0
        line = [t for t in capsys.readouterr().out.splitlines() if t.startswith("controller:")]
        assert len(line) == 1 and f"stretch compensation {word}" in line[0]
        assert load_log(out).metadata["controller"] == line[0]
    ctrl = AdmittanceController(paper_device(), Scene([]))
    text = ctrl.describe()
    assert f"tension floor {ctrl.spec.actuator.min_tension:g} N" in text
    assert f"pretension {ctrl.pretension:g} N" in text and repr(ctrl.feedforward) in text


def test_run_then_plot_then_export(tmp_path, capsys):
    run_dir = tmp_path / "run"
    code = main(["run", "--scene", "floor", "--hand", "none", "--duration", "0.3", "--out",
                 str(run_dir)])
    assert code == 0
    captured = capsys.readouterr()
    assert "[" in captured.err and "100%" in captured.err  # the progress bar
    assert "real time" in captured.out and "events:" in captured.out
    assert main(["plot", str(run_dir)]) == 0
    assert sorted(p.name for p in (run_dir / "figures").iterdir()) == [
        "forces.png", "tensions.png", "timing.png", "trajectory.png"]
    assert main(["export", str(run_dir), "--csv"]) == 0
    with (run_dir / "run.csv").open() as fh:
        rows = list(csv.reader(fh))
    header = rows[0]
    for name in ("t", "p_x", "p_y", "p_z", "tension_1", "tension_4", "torque_command_1"):
        assert name in header
    assert len(rows) == 301
    log = load_log(run_dir)
    np.testing.assert_array_equal([float(r[header.index("p_z")]) for r in rows[1:]], log["p_z"])
    sub = tmp_path / "sub.csv"
    assert main(["export", str(run_dir), "--csv", str(sub), "--columns", "t,tension_2"]) == 0
    assert sub.read_text().splitlines()[0] == "t,tension_2"


def test_command_errors_are_one_line(tmp_path, capsys):
    assert main(["run", "--scene", "nope", "--out", str(tmp_path / "x"), "--quiet"]) == 2
    assert "scene = 'nope': expected one of" in capsys.readouterr().err
    run_dir = tmp_path / "r"
    assert main(["run", "--hand", "none", "--duration", "0.01", "--out", str(run_dir),
                 "--quiet"]) == 0
    assert main(["run", "--hand", "none", "--duration", "0.01", "--out", str(run_dir),
                 "--quiet"]) == 2
    assert "already holds a log" in capsys.readouterr().err
    assert main(["export", str(tmp_path / "missing"), "--csv"]) == 2
    assert "expected a log directory holding header.json" in capsys.readouterr().err
    assert main(["export", str(run_dir), "--columns", "t,nope"]) == 2
    assert "columns = 'nope'" in capsys.readouterr().err
