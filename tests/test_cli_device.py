"""``cablehaptics device``: output, exit codes and one-line errors."""

import re
import subprocess
import sys

import pytest

import cablehaptics as ch
from cablehaptics.cli.main import main
from reference import PAPER_ANCHORS


def run(capsys, *argv):
    rc = main(["device", *argv])
    out, err = capsys.readouterr()
    return rc, out, err


def test_default_is_the_paper_device_with_its_summary(capsys):
    rc, out, err = run(capsys, "--resolution", "0.1")
    assert rc == 0 and err == ""
    assert "m = 4" in out
    for anchor in PAPER_ANCHORS:
        assert "(" + ", ".join(f"{v:.4f}" for v in anchor) + ")" in out
    assert "1.2410" in out and "0.9770" in out  # Table II
    spec = ch.paper_device()
    summary = ch.workspace_summary(
        spec.mechanism,
        ch.ForceBall.holding(spec.platform.mass + spec.sensor.handle_mass, 10.0),
        min_tension=spec.actuator.min_tension,
        max_tension=spec.max_tension,
        resolution=0.1,
    )
    assert f"{summary.feasible_volume:.4f} m^3" in out
    assert f"{summary.hull_volume:.4f} m^3" in out
    assert f"{summary.condition_number_min:.3f} .. {summary.condition_number_max:.3f}" in out
    forces = re.findall(r"largest force in every direction at the centre: ([0-9.]+) N", out)
    assert float(forces[0]) == pytest.approx(summary.max_force_center, abs=0.01)


def test_a_config_file_is_used(capsys, tmp_path):
    spec = ch.paper_device().with_geometry(PAPER_ANCHORS * 1.5, None)
    path = tmp_path / "big.toml"
    spec.to_toml(path)
    rc, out, _ = run(capsys, "--config", str(path), "--resolution", "0.15")
    assert rc == 0
    assert str(path) in out and "(2.8290, 1.4040, 2.5695)" in out
    assert "home position" not in out  # no initial lengths in this file


@pytest.mark.parametrize(
    ("content", "match"),
    [
        ("[geometry\nanchors = 1", r"file = .*expected valid TOML"),
        ("[geometry]\nanchors = [[0.0, 0.0, 0.0]]\n", r"geometry.attachments = '<missing>'"),
        (
            "[geometry]\nanchors = [[0, 1.8, 0], [0, 0, 0], [1.9, 0.9, 1.7], [0, 0.9, 2.0, 1]]\n"
            "attachments = [[0.1, 0, 0], [0, 0.1, 0], [0, 0, 0.1], [0.1, 0.1, 0]]\n",
            r"geometry.anchors\[3\] = \[0, 0.9, 2.0, 1\]: expected 3 numbers",
        ),
        (
            "[geometry]\nanchors = [[0, 1.8, 0], [0, 0, 0], [1.9, 0.9, 1.7], [0, 0.9, 2.0]]\n"
            "attachments = [[0.1, 0, 0], [0, 0.1, 0], [0, 0, 0.1]]\n",
            r"geometry.attachments = .*at least 4 points",
        ),
        (
            "[geometry]\nanchors = [[0, 1.8, 0], [0, 0, 0], [1.9, 0.9, 1.7], [0, 0.9, 2.0]]\n"
            "attachments = [[0.1, 0, 0], [0, 0.1, 0], [0, 0, 0.1], [0.1, 0.1, 0]]\n"
            "[reel]\nradius = 'big'\n",
            r"reel.radius = 'big': expected a finite number",
        ),
        ("name = 'x'\nspeed = 2\n", r"geometry = '<missing>': expected this required field"),
    ],
)
def test_bad_files_give_a_one_line_error_and_exit_code_2(capsys, tmp_path, content, match):
    path = tmp_path / "dev.toml"
    path.write_text(content)
    rc, out, err = run(capsys, "--config", str(path))
    assert rc == 2 and out == ""
    assert err.count("\n") == 1 and err.startswith("cablehaptics device: error: ")
    assert re.search(match, err), err


@pytest.mark.parametrize(
    ("argv", "match"),
    [
        (["--config", "/nonexistent/dev.toml"], "expected an existing TOML file"),
        (["--config", "."], "expected a readable TOML file"),
        (["--force", "-5"], r"force_set.radius = -5.0"),
        (["--resolution", "0"], r"resolution = 0.0: expected a positive cell size"),
    ],
)
def test_bad_arguments_give_a_one_line_error(capsys, argv, match):
    rc, _out, err = run(capsys, *argv)
    assert rc == 2 and err.count("\n") == 1
    assert re.search(match, err), err


def test_help_lists_the_device_command(capsys):
    with pytest.raises(SystemExit) as info:
        main(["--help"])
    assert info.value.code == 0
    assert "device" in capsys.readouterr().out


def test_console_script_runs_in_a_fresh_process(tmp_path):
    bad = tmp_path / "bad.toml"
    bad.write_text("[geometry]\nanchors = 3\n")
    proc = subprocess.run(
        [sys.executable, "-m", "cablehaptics.cli.main", "device", "--config", str(bad)],
        capture_output=True,
        text=True,
        check=False,
    )
    assert proc.returncode == 2
    assert "geometry.anchors = 3" in proc.stderr and "Traceback" not in proc.stderr
