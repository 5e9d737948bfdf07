"""Tests of the lumped plant: energy, unilateral cables, static equilibrium, dynamics."""

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

import cablehaptics as ch
from cablehaptics.errors import ConfigurationError
from cablehaptics.simulation import LumpedPlant, start_tensions
from cablehaptics.simulation.cable import cable_elastic_energy, cable_elastic_tension


@pytest.fixture(scope="module")
def spec():
    return ch.paper_device()


def test_start_is_a_static_equilibrium(spec):
    plant = LumpedPlant(spec, spec.home_position())
    for _ in range(200):
        plant.step(plant.initial_torques)
    assert np.linalg.norm(np.subtract(plant.position, spec.home_position())) < 1e-9
    assert min(plant.tensions) == pytest.approx(spec.actuator.min_tension, rel=1e-9)
    # the cables hold gravity: W t + f_g = 0
    w = spec.mechanism.structure_matrix(plant.position)
    weight = (spec.platform.mass + spec.sensor.handle_mass) * 9.81
    assert np.allclose(w @ np.array(plant.tensions), [0.0, 0.0, weight], atol=1e-9)


def test_without_gravity_the_start_holds_only_pretension(spec):
    plant = LumpedPlant(spec, spec.home_position(), gravity=False)
    w = spec.mechanism.structure_matrix(spec.home_position())
    assert np.allclose(w @ np.array(plant.tensions), 0.0, atol=1e-9)


def test_free_fall_when_every_cable_is_cut(spec):
    plant = LumpedPlant(spec, spec.home_position(), substeps=10)
    for i in range(spec.n_cables):
        plant.cut_cable(i)
    for _ in range(100):
        plant.step([0.0] * spec.n_cables)
    t = plant.time
    z0 = spec.home_position()[2]
    # symplectic Euler on constant acceleration: z = z0 - g t^2 / 2 - g t dt / 2
    dt = plant.dt
    assert plant.position[2] == pytest.approx(z0 - 9.81 * t * t / 2 - 9.81 * t * dt / 2, abs=1e-12)
    assert plant.velocity[2] == pytest.approx(-9.81 * t, rel=1e-12)
    assert plant.tensions == [0.0] * spec.n_cables


@settings(max_examples=20, deadline=None)
@given(
    torque=st.lists(st.floats(-2.0, 2.0), min_size=4, max_size=4),
    vel=st.lists(st.floats(-1.0, 1.0), min_size=3, max_size=3),
)
def test_cables_never_push(spec, torque, vel):
    plant = LumpedPlant(spec, spec.home_position(), start_velocity=vel)
    for _ in range(20):
        plant.step(torque)
        assert all(t >= 0.0 for t in plant.tensions)
        # a cable pulls only while taut
        for rho, free, t in zip(
            plant.cable_lengths(), plant.free_lengths(), plant.tensions, strict=True
        ):
            if rho <= free:
                assert t == 0.0


def test_cable_stretches_max_stretch_at_max_tension(spec):
    ea = spec.cable_stiffness_ea
    free = 1.0
    rho = free * (1.0 + spec.cable.max_stretch)
    assert cable_elastic_tension(rho, free, ea) == pytest.approx(spec.max_tension)
    assert cable_elastic_tension(0.999, free, ea) == 0.0
    # U is the potential of the tension: dU/drho = t (central differences)
    h = 1e-7
    for r in (1.001, 1.004):
        up = cable_elastic_energy(r + h, free, ea)
        du = (up - cable_elastic_energy(r - h, free, ea)) / (2 * h)
        assert du == pytest.approx(cable_elastic_tension(r, free, ea), rel=1e-6)


def test_static_tension_matches_commanded_torque(spec):
    """A platform pulled by constant torques settles where tau_i = radius t_i (1 + strain / 2)."""
    plant = LumpedPlant(spec, spec.home_position(), gravity=False)
    torques = [2.0 * t for t in plant.initial_torques]
    for _ in range(1500):
        plant.step(torques)
    # the stuck reels are held by Coulomb friction: the balance is within tau_c
    r = spec.reel.radius
    for tau, t in zip(torques, plant.tensions, strict=True):
        assert abs(r * t * (1 + t / (2 * spec.cable_stiffness_ea)) - tau) <= (
            spec.reel.coulomb_friction + 1e-6
        )


def test_start_tensions_reject_a_pose_outside_the_workspace(spec):
    with pytest.raises(ConfigurationError, match="start_position"):
        start_tensions(spec.mechanism, (5.0, 5.0, 5.0), (0.0, 0.0, -3.0), 5.0)


def test_bad_options_are_named(spec):
    with pytest.raises(ConfigurationError, match="substeps"):
        LumpedPlant(spec, spec.home_position(), substeps=0)
    with pytest.raises(ConfigurationError, match="control_dt"):
        LumpedPlant(spec, spec.home_position(), control_dt=-1.0)
    with pytest.raises(ConfigurationError, match="start_position"):
        LumpedPlant(spec, (0.5, math.nan, 0.6))
