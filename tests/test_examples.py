"""Every example runs from a clean process and prints what it promises."""

import subprocess
import sys
from pathlib import Path

import pytest

EXAMPLES = Path(__file__).resolve().parent.parent / "examples"


def _run(name, *args):
    proc = subprocess.run(
        [sys.executable, str(EXAMPLES / name), *args],
        capture_output=True, text=True, timeout=300, check=False,
    )
    assert proc.returncode == 0, proc.stderr
    return proc.stdout


def test_every_example_is_listed_in_the_readme():
    listed = (EXAMPLES / "README.md").read_text()
    for path in EXAMPLES.glob("*.py"):
        assert f"`{path.name}`" in listed


def test_kinematics_example():
    out = _run("01_kinematics.py")
    assert "feasible: True" in out and "wrench-feasible volume" in out


def test_self_calibration_example():
    out = _run("02_self_calibration.py")
    assert "converged: True" in out


@pytest.mark.slow
def test_closed_loop_example(tmp_path):
    out = _run("03_closed_loop.py", str(tmp_path / "run"))
    assert "'events': {}" in out
    assert (tmp_path / "run" / "header.json").is_file()


def test_eight_cable_example():
    out = _run("04_eight_cables.py")
    assert "8 cables" in out and "converged: True" in out
    error_mm = float(out.split("largest anchor error ")[1].split(" mm")[0])
    assert error_mm < 5.0
