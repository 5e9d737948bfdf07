"""``experiment`` and ``report`` on a lab's own device (``--device``)."""

import sys
import tomllib
from pathlib import Path

import numpy as np
import pytest

import cablehaptics as ch
from cablehaptics.cli.main import main
from cablehaptics.experiments import ProcessExecutor
from cablehaptics.experiments.scenarios import build_session
from cablehaptics.experiments.target import describe, experiment_device, targeting

sys.path.insert(0, str(Path(__file__).parent))
from test_calibration_frame import cube_device


def _device_name(_task):
    return experiment_device().name, build_session("free", hand=None).spec.n_cables


def test_targeting_reaches_the_pool_workers_and_build_session():
    spec = cube_device()
    with targeting(spec, source="box8.toml"):
        assert describe() == {"name": "box-8", "source": "box8.toml", "n_cables": 8}
        got = ProcessExecutor(2).map(_device_name, range(4))
    assert got == [("box-8", 8)] * 4
    assert experiment_device().name == ch.paper_device().name  # restored after the block
    assert ProcessExecutor(2).map(_device_name, range(2))[0][1] == 4


def test_device_without_initial_lengths_or_with_dask_is_refused(tmp_path, capsys):
    d = tomllib.loads(cube_device().to_toml_text())
    del d["geometry"]["initial_lengths"]
    import tomli_w

    (tmp_path / "dev.toml").write_text(tomli_w.dumps(d))
    code = main(["experiment", "stability", "--quick", "--device", str(tmp_path / "dev.toml"),
                 "--out", str(tmp_path / "out")])
    err = capsys.readouterr().err.strip().splitlines()
    assert code == 2 and len(err) == 1 and "initial_lengths" in err[0] and "calibrate" in err[0]
    cube_device().to_toml(tmp_path / "ok.toml")
    code = main(["report", "--quick", "--device", str(tmp_path / "ok.toml"), "--dask",
                 "tcp://127.0.0.1:1", "--out", str(tmp_path / "rep")])
    err = capsys.readouterr().err.strip().splitlines()
    assert code == 2 and len(err) == 1 and "--device" in err[0] and "--dask" in err[0]
    assert not (tmp_path / "out").exists() and not (tmp_path / "rep").exists()


@pytest.mark.parametrize("name", ["bounce"])
def test_experiment_runs_on_the_given_device_and_says_so(tmp_path, capsys, name):
    import json

    cube_device().to_toml(tmp_path / "box8.toml")
    code = main(["experiment", name, "--quick", "--workers", "1", "--device",
                 str(tmp_path / "box8.toml"), "--out", str(tmp_path / "exp")])
    assert code == 0, capsys.readouterr().err
    metrics = json.loads((tmp_path / "exp" / "metrics.json").read_text())
    assert metrics["device"] == {"name": "box-8", "source": str(tmp_path / "box8.toml"),
                                 "n_cables": 8}


def test_trajectory_explores_a_lab_scene_on_a_lab_device(tmp_path, capsys):
    import json

    spec = cube_device()
    home = spec.home_position()
    ball = ch.Scene([ch.Sphere(center=np.add(home, (0.15, 0.0, 0.0)), radius=0.08, stiffness=2e3,
                               damping=20.0, name="ball")], name="lab_ball")
    ball.to_toml(tmp_path / "ball.toml")
    spec.to_toml(tmp_path / "box8.toml")
    code = main(["experiment", "trajectory", "--quick", "--device", str(tmp_path / "box8.toml"),
                 "--scene", str(tmp_path / "ball.toml"), "--out", str(tmp_path / "tr")])
    assert code == 0, capsys.readouterr().err
    metrics = json.loads((tmp_path / "tr" / "metrics.json").read_text())
    assert metrics["device"]["name"] == "box-8" and metrics["device"]["scene"] == "lab_ball"
    # The hand pressed into the lab's ball (about 2 cm against 2e3 N/m), and only that object.
    assert set(metrics["max_penetration"]) == {"ball"}
    assert 1e-3 < metrics["max_penetration"]["ball"] < 0.05
