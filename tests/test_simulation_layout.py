"""The simulation's tables: PlantOptions, PLANTS, and the one fault vocabulary."""

import dataclasses

import numpy as np
import pytest

from cablehaptics import faults
from cablehaptics.errors import ConfigurationError
from cablehaptics.runtime import safety
from cablehaptics.simulation import FAULTS, PLANTS, PlantOptions, SimulatedDevice
from cablehaptics.simulation.plants import plant_class
from cablehaptics.simulation.plants.lumped import LumpedPlant
from cablehaptics.simulation.plants.rigid_body import RigidBodyPlant


def test_plant_options_are_frozen_and_hold_tuples():
    o = PlantOptions(start_velocity=np.array([0.1, 0.0, 0.0]), start_rotation=np.eye(3))
    assert o.start_velocity == (0.1, 0.0, 0.0)
    assert o.start_rotation == ((1.0, 0.0, 0.0), (0.0, 1.0, 0.0), (0.0, 0.0, 1.0))
    with pytest.raises(dataclasses.FrozenInstanceError):
        o.substeps = 3  # type: ignore[misc]
    hash(o)  # immutable all the way down


def test_options_and_keywords_build_the_same_plant(paper):
    p0 = paper.home_position()
    by_options = LumpedPlant(paper, p0, PlantOptions(substeps=5, gravity=False))
    by_keywords = LumpedPlant(paper, p0, substeps=5, gravity=False)
    for plant in (by_options, by_keywords):
        for _ in range(20):
            plant.step([0.3] * paper.n_cables)
    assert by_options.position == by_keywords.position
    assert by_options.tensions == by_keywords.tensions


def test_device_keywords_and_options_agree(paper):
    a = SimulatedDevice(paper, substeps=4, friction=False, seed=3)
    b = SimulatedDevice(paper, options=PlantOptions(substeps=4, friction=False), seed=3)
    assert a.options == b.options
    for dev in (a, b):
        for _ in range(10):
            dev.command_torques([0.4] * paper.n_cables)
            dev.advance(1e-3)
    assert a.diagnostics_values() == b.diagnostics_values()
    # a keyword beside the options overrides it
    c = SimulatedDevice(paper, options=PlantOptions(substeps=4), substeps=2)
    assert c.options.substeps == 2


def test_plants_table_names_every_backend(paper):
    assert set(PLANTS) == {"lumped", "rigid"}
    assert plant_class("lumped") is LumpedPlant
    assert plant_class("rigid") is RigidBodyPlant
    assert plant_class("rigid", "mujoco").__name__ == "RigidPlant"
    assert PLANTS["rigid"].default_backend == "numba" and PLANTS["rigid"].rigid
    with pytest.raises(ConfigurationError, match="lumped plant"):
        SimulatedDevice(paper, start_rotation=np.eye(3))
    with pytest.raises(ConfigurationError, match="lumped plant"):
        SimulatedDevice(paper, options=PlantOptions(start_rotation=np.eye(3)))
    from cablehaptics.experiments.common import PLANTS as EXPERIMENT_PLANTS

    assert tuple(PLANTS) == EXPERIMENT_PLANTS


def test_one_fault_vocabulary(paper):
    assert safety.FAULTS is faults.FAULTS
    assert FAULTS == faults.INJECTABLE_FAULTS
    assert set(FAULTS) <= set(safety.FAULTS)
    dev = SimulatedDevice(paper)
    for name in FAULTS:
        params = {"cable": 0} if "cable" in faults.FAULTS[name].parameters else {}
        if "size" in faults.FAULTS[name].parameters:
            params["size"] = 0.01
        dev.schedule_fault(name, 1.0, **params)
    with pytest.raises(ConfigurationError, match="fault"):
        dev.schedule_fault("workspace_exit", 1.0)  # detected, but not injectable
    with pytest.raises(ConfigurationError, match=r"sensor_nan\.cable"):
        dev.schedule_fault("sensor_nan", 1.0, cable=0)
