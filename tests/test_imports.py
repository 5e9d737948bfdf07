"""Start-up: what `import cablehaptics` and `cablehaptics --help` import (checked in a fresh
interpreter, so the test sees the real import graph, not this process's)."""

from __future__ import annotations

import json
import os
import subprocess
import sys

import pytest

import cablehaptics

HEAVY = ("scipy", "numba", "matplotlib", "mujoco", "dask", "viser", "can", "canopen", "trimesh")


def _modules_after(code: str) -> set[str]:
    env = dict(os.environ)
    probe = code + "\nimport json, sys\nprint(json.dumps(sorted(sys.modules)))"
    out = subprocess.run([sys.executable, "-c", probe], capture_output=True, text=True, env=env,
                         check=True, timeout=120)
    return set(json.loads(out.stdout.strip().splitlines()[-1]))


def _heavy(modules: set[str]) -> list[str]:
    return sorted(m for m in modules if m.split(".")[0] in HEAVY)


def test_import_cablehaptics_imports_no_heavy_library():
    modules = _modules_after("import cablehaptics")
    assert _heavy(modules) == []
    assert "numpy" not in modules


def test_help_imports_no_heavy_library():
    code = (
        "import contextlib, io, sys\n"
        "from cablehaptics.cli.main import main\n"
        "with contextlib.redirect_stdout(io.StringIO()):\n"
        "    try:\n"
        "        main(['--help'])\n"
        "    except SystemExit:\n"
        "        pass\n"
    )
    assert _heavy(_modules_after(code)) == []


def test_every_public_name_resolves_and_is_listed():
    for name in cablehaptics.__all__:
        assert getattr(cablehaptics, name) is not None, name
    assert len(cablehaptics.__all__) == len(set(cablehaptics.__all__))  # no name twice
    assert set(cablehaptics._LAZY) <= set(cablehaptics.__all__)  # every lazy name is public
    assert set(cablehaptics.__all__) <= set(dir(cablehaptics))
    for package in ("calibration", "experiments"):  # the lazy subpackages, likewise
        module = getattr(__import__(f"cablehaptics.{package}"), package)
        assert set(module._LAZY) <= set(module.__all__) | {"EXPERIMENTS"}
        for name in module.__all__:
            assert getattr(module, name) is not None, f"{package}.{name}"


def test_unknown_attribute_is_an_attribute_error():
    with pytest.raises(AttributeError, match="no_such_name"):
        cablehaptics.no_such_name  # noqa: B018


def test_lazy_name_is_the_defining_object():
    from cablehaptics.kinematics import Mechanism

    assert cablehaptics.Mechanism is Mechanism


def test_experiment_registry_is_lazy_and_complete():
    modules = _modules_after("from cablehaptics.experiments import EXPERIMENTS; list(EXPERIMENTS)")
    assert "cablehaptics.experiments.stability" not in modules
    from cablehaptics.experiments import EXPERIMENTS

    assert list(EXPERIMENTS) == ["bandwidth", "trajectory", "edges", "bounce", "calibration",
                                 "stability"]
    assert all(callable(EXPERIMENTS[name]) for name in EXPERIMENTS)
    with pytest.raises(KeyError):
        EXPERIMENTS["nope"]
    assert json.dumps(list(EXPERIMENTS))
