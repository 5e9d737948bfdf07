"""Tests of the rigid plant (MuJoCo, and both backends): tendon lengths, the 15 degree tilt
claim, dynamics."""

import builtins

import numpy as np
import pytest

import cablehaptics as ch
from cablehaptics.errors import ConfigurationError
from cablehaptics.simulation import SimulatedDevice

pytest.importorskip("mujoco")

from cablehaptics.simulation.plants.mujoco import RigidPlant, rotation_matrix

BACKENDS = pytest.mark.parametrize("backend", ["numba", "mujoco"])


@pytest.fixture(scope="module")
def spec():
    return ch.paper_device()


@pytest.fixture(scope="module")
def plant(spec):
    return RigidPlant(spec, spec.home_position())


def test_a_15_degree_tilt_moves_the_constant_orientation_estimate_by_under_10_mm(spec, plant):
    """The paper: a change of 15 degrees in orientation induces an error in p of under 10 mm."""
    p = spec.home_position()
    worst = 0.0
    for axis in [*np.eye(3).tolist(), [1, 1, 0], [1, 0, 1], [0, 1, 1], [1, 1, 1]]:
        plant.set_pose(p, rotation_matrix(axis, np.radians(15.0)))
        estimate = spec.mechanism.forward_kinematics(plant.cable_lengths())
        worst = max(worst, float(np.linalg.norm(estimate - p)))
    assert 1e-4 < worst < 0.010  # measured: about 6 mm at the home pose


@BACKENDS
def test_the_start_pose_is_held(spec, backend):
    dev = SimulatedDevice(spec, plant="rigid", rigid_backend=backend)
    for _ in range(200):
        dev.advance(1e-3)
    d = dev.diagnostics()
    assert np.linalg.norm(np.subtract(d["true_position"], spec.home_position())) < 1e-5
    assert d["platform_tilt"] < 1e-3
    assert all(t > 4.0 for t in d["tensions"])


@BACKENDS
def test_free_fall_when_every_cable_is_cut(spec, backend):
    dev = SimulatedDevice(spec, plant="rigid", rigid_backend=backend)
    for i in range(spec.n_cables):
        dev.schedule_fault("cable_slack", 0.0, cable=i)
    for _ in range(100):
        dev.advance(1e-3)
    d = dev.diagnostics()
    assert d["tensions"] == (0.0,) * 4
    assert d["true_velocity"][2] == pytest.approx(-9.81 * 0.1, rel=1e-9)


@BACKENDS
def test_cables_never_push_and_the_platform_rotates_under_an_off_centre_pull(spec, backend):
    dev = SimulatedDevice(spec, plant="rigid", rigid_backend=backend, gravity=False)
    rng = np.random.default_rng(2)
    for _ in range(100):
        dev.command_torques(rng.uniform(-0.2, 1.0, 4).tolist())
        dev.advance(1e-3)
        assert all(t >= 0.0 for t in dev.diagnostics()["tensions"])
    assert dev.diagnostics()["platform_tilt"] > 1e-3


def test_missing_mujoco_is_a_clear_error(spec, monkeypatch):
    real = builtins.__import__

    def fake(name, *args, **kwargs):
        if name == "mujoco":
            raise ImportError("no mujoco")
        return real(name, *args, **kwargs)

    monkeypatch.setattr(builtins, "__import__", fake)
    with pytest.raises(ConfigurationError, match="rigid' extra"):
        SimulatedDevice(spec, plant="rigid", rigid_backend="mujoco")
    # the default rigid backend needs no MuJoCo
    assert SimulatedDevice(spec, plant="rigid").rigid_backend == "numba"


@BACKENDS
def test_bad_rigid_options_are_named(spec, backend):
    with pytest.raises(ConfigurationError, match="start_rotation"):
        SimulatedDevice(spec, plant="rigid", rigid_backend=backend, start_rotation=np.ones((3, 3)))
    with pytest.raises(ConfigurationError, match="platform_inertia"):
        SimulatedDevice(spec, plant="rigid", rigid_backend=backend, platform_inertia=-np.eye(3))
