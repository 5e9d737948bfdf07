"""Energy balance of the kernel plants: conserved without friction and damping (first order in
dt, symplectic), dissipated with them. The lumped plant's run slackens a cable on the way; the
rigid-body plant's starts tilted, so it spins and its rotational energy is in the balance."""

import math

import numpy as np
import pytest

import cablehaptics as ch
from cablehaptics.simulation import LumpedPlant
from cablehaptics.simulation.plants.mujoco import rotation_matrix
from cablehaptics.simulation.plants.rigid_body import RigidBodyPlant

PLANTS = pytest.mark.parametrize("kind", ["lumped", "rigidbody"])


@pytest.fixture(scope="module")
def spec():
    return ch.paper_device()


def _energy_run(spec, kind, substeps, *, friction, damping, steps=300):
    """Constant torques 1.5x the holding ones from a moving start; returns the total energy per
    period [J], the plant, the lowest tension seen [N] and the largest rotational energy [J]."""
    options = dict(
        substeps=substeps, friction=friction, cable_damping=damping,
        start_velocity=(0.3, -0.2, 0.1),
    )
    if kind == "lumped":
        plant = LumpedPlant(spec, spec.home_position(), **options)
    else:
        rot = rotation_matrix((1.0, 2.0, 0.5), 0.2)
        plant = RigidBodyPlant(spec, spec.home_position(), start_rotation=rot, **options)
    torques = [1.5 * t for t in plant.initial_torques]  # constant torques do work
    energy = [plant.energy()["total"]]
    lowest = math.inf
    rotation = 0.0
    for _ in range(steps):
        plant.step(torques)
        e = plant.energy()
        energy.append(e["total"])
        lowest = min(lowest, min(plant.tensions))
        rotation = max(rotation, e.get("rotation", 0.0))
    return np.array(energy), plant, lowest, rotation


@PLANTS
def test_energy_is_conserved_without_friction_and_damping(spec, kind):
    energy, plant, lowest, rotation = _energy_run(spec, kind, 10, friction=False, damping=False)
    exchanged = abs(plant.energy()["motor_work"])
    assert exchanged > 0.1  # the torques did real work, and the platform moved
    if kind == "lumped":
        assert lowest == 0.0  # a cable went slack on the way: the unilateral kink is covered too
    else:
        assert rotation > 1e-3  # the platform really spun: rotational energy is in the balance
    # symplectic Euler: bounded error, 0.1 % of the energy exchanged at 10 kHz
    assert np.ptp(energy) < 2e-3 * exchanged
    # and first order: doubling the physics rate halves the error
    energy2 = _energy_run(spec, kind, 20, friction=False, damping=False)[0]
    assert 1.6 < np.ptp(energy) / np.ptp(energy2) < 2.5


@PLANTS
def test_energy_is_dissipated_with_friction_and_damping(spec, kind):
    energy = _energy_run(spec, kind, 10, friction=True, damping=True)[0]
    assert energy[-1] < energy[0] - 0.01
    # and never created: the total never rises by more than the conservative scheme's error
    assert np.max(np.diff(energy)) < 1e-5
