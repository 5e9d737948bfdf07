"""Tests of the rigid-body plant's default (numba kernel) backend: geometry, conservation,
orthonormal rotations, the tetrahedral-frame inertia, and agreement with MuJoCo."""

import dataclasses
import math

import numpy as np
import pytest

import cablehaptics as ch
from cablehaptics.errors import ConfigurationError
from cablehaptics.simulation import HandModel, SimulatedDevice
from cablehaptics.simulation.plants.mujoco import RigidPlant, rotation_matrix
from cablehaptics.simulation.plants.rigid_body import RigidBodyPlant, frame_inertia


@pytest.fixture(scope="module")
def spec():
    return ch.paper_device()


@pytest.mark.parametrize("backend", ["numba", "mujoco"])
def test_cable_lengths_follow_the_rotating_attachments(spec, backend):
    if backend == "mujoco":
        pytest.importorskip("mujoco")
        plant = RigidPlant(spec, spec.home_position())
    else:
        plant = RigidBodyPlant(spec, spec.home_position())
    rng = np.random.default_rng(5)
    mech = spec.mechanism
    for _ in range(20):
        p = spec.home_position() + rng.uniform(-0.15, 0.15, 3)
        rot = rotation_matrix(rng.normal(size=3), rng.uniform(-2.0, 2.0))
        plant.set_pose(p, rot)
        expected = np.linalg.norm(p + mech.attachments @ rot.T - mech.anchors, axis=1)
        assert np.allclose(plant.cable_lengths(), expected, atol=1e-12)
        assert np.allclose(plant.rotation, rot, atol=1e-12)
        angle = math.acos(np.clip((np.trace(rot) - 1) / 2, -1, 1))
        assert plant.tilt == pytest.approx(angle, abs=1e-7)


def test_frame_inertia_matches_quadrature_over_the_struts(spec):
    """Independent truth: the struts sampled at 4000 midpoints each, as point masses."""
    att = spec.mechanism.attachments
    pairs = [(i, j) for i in range(4) for j in range(i + 1, 4)]
    lengths = [np.linalg.norm(att[j] - att[i]) for i, j in pairs]
    n = 4000
    u = (np.arange(n) + 0.5) / n
    inertia = np.zeros((3, 3))
    for (i, j), length in zip(pairs, lengths, strict=True):
        pts = att[i] + u[:, None] * (att[j] - att[i])
        dm = spec.platform.mass * length / sum(lengths) / n
        for q in pts:
            inertia += dm * (q @ q * np.eye(3) - np.outer(q, q))
    assert np.allclose(frame_inertia(spec), inertia, rtol=1e-6)


def test_a_point_platform_needs_an_explicit_inertia(spec):
    flat = dataclasses.replace(
        spec, mechanism=ch.Mechanism(spec.mechanism.anchors, np.zeros((4, 3)))
    )
    with pytest.raises(ConfigurationError, match="platform_inertia"):
        frame_inertia(flat)
    # with one given, the point platform runs (and cannot be spun by its cables)
    plant = RigidBodyPlant(flat, spec.home_position(), platform_inertia=1e-3 * np.eye(3))
    plant.step(plant.initial_torques)
    assert plant.tilt == 0.0


def test_the_rotation_stays_orthonormal(spec):
    dev = SimulatedDevice(spec, plant="rigid", gravity=False)
    rng = np.random.default_rng(3)
    for _ in range(2000):
        dev.command_torques(rng.uniform(0.0, 1.0, 4).tolist())
        dev.advance(1e-3)
    rot = np.reshape(dev.diagnostics()["platform_rotation"], (3, 3))
    assert dev.diagnostics()["platform_tilt"] > 0.05
    assert np.abs(rot @ rot.T - np.eye(3)).max() < 1e-14
    assert np.linalg.det(rot) == pytest.approx(1.0, abs=1e-14)
    assert np.linalg.norm(dev.plant.quaternion) == pytest.approx(1.0, abs=1e-15)


def test_agrees_with_mujoco_on_a_short_trajectory(spec):
    """Same torques and a force hand, 0.1 s of an 11 cm, 0.8 degree motion: cable lengths
    within 0.3 mm, position within 0.2 mm and tilt within 1 % (measured: 0.15 mm, 0.08 mm, 0.2 %).

    The backends differ by design in small ways (MuJoCo: no t^2 / (2 EA) drum term, stiffness
    EA / L refreshed per period, hand force held per period), so exact agreement is not expected;
    the gap is well below the motion (centimetres, tenths of a radian here)."""
    push = HandModel.pushing([(0.0, (0.0, 0.0, 0.0)), (0.1, (2.0, -1.0, 1.5))])
    runs = {}
    for backend in ("numba", "mujoco"):
        pytest.importorskip("mujoco") if backend == "mujoco" else None
        dev = SimulatedDevice(spec, plant="rigid", rigid_backend=backend, hand=push,
                              friction=False, cable_damping=False)
        rng = np.random.default_rng(7)
        lengths, positions, tilts = [], [], []
        for _ in range(100):
            dev.command_torques(rng.uniform(0.1, 0.8, 4).tolist())
            dev.advance(1e-3)
            d = dev.diagnostics()
            lengths.append(d["true_cable_lengths"])
            positions.append(d["true_position"])
            tilts.append(d["platform_tilt"])
        runs[backend] = np.array(lengths), np.array(positions), np.array(tilts)
    (ln, pn, tn), (lm, pm, tm) = runs["numba"], runs["mujoco"]
    assert np.ptp(pn, axis=0).max() > 0.05 and tn.max() > 0.01  # it really moved and tilted
    assert np.abs(ln - lm).max() < 3e-4
    assert np.abs(pn - pm).max() < 2e-4
    assert np.abs(tn - tm).max() < 0.01 * tn.max()


def test_diagnostics_values_flatten_the_dict_in_order(spec):
    for plant in ("lumped", "rigid"):
        dev = SimulatedDevice(spec, plant=plant, hand=HandModel.holding())
        dev.command_torques([0.1, 0.2, 0.3, 0.4])
        dev.advance(1e-3)
        d = dev.diagnostics()
        flat = []
        for value in d.values():
            flat.extend(value if isinstance(value, tuple) else [value])
        assert dev.diagnostics_values() == tuple(flat)
        layout = dev.diagnostics_layout()
        assert [k for k, _ in layout] == list(d)
        assert sum(max(n, 1) for _, n in layout) == len(flat)


def test_an_unknown_backend_is_named(spec):
    with pytest.raises(ConfigurationError, match="rigid_backend"):
        SimulatedDevice(spec, plant="rigid", rigid_backend="bullet")
