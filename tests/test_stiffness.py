"""Structure stiffness K against finite differences of the lumped plant's cable forces."""

import numpy as np
import pytest

from cablehaptics.device.spec import paper_device
from cablehaptics.errors import ConfigurationError
from cablehaptics.kinematics import (
    directional_stiffness,
    holding_tensions,
    series_stiffness,
    structure_stiffness,
)
from cablehaptics.simulation.cable import cable_elastic_tension
from cablehaptics.simulation.plants.lumped import LumpedPlant


def _cable_force(plant, spec, p):
    """Sum of the plant's cable forces -t_i u_i on the platform at p, reels held [N]."""
    b = spec.mechanism.effective_anchors
    ea = spec.cable_stiffness_ea
    f = np.zeros(3)
    for i, free in enumerate(plant.free_lengths()):
        d = p - b[i]
        rho = np.linalg.norm(d)
        f -= cable_elastic_tension(rho, free, ea) * d / rho
    return f


@pytest.mark.parametrize("offset", [(0.0, 0.0, 0.0), (0.08, -0.05, 0.04)])
def test_structure_stiffness_matches_plant_finite_differences(offset):
    spec = paper_device()
    p0 = spec.home_position() + np.array(offset)
    plant = LumpedPlant(spec, p0, initial_tension=12.0)
    tensions = np.array(plant.tensions)
    assert tensions.min() >= 12.0 - 1e-6
    h = 1e-6
    fd = np.zeros((3, 3))
    for j in range(3):
        e = np.zeros(3)
        e[j] = h
        up, down = _cable_force(plant, spec, p0 + e), _cable_force(plant, spec, p0 - e)
        fd[:, j] = -(up - down) / (2 * h)
    k = structure_stiffness(spec.mechanism, p0, tensions, spec.cable_stiffness_ea)
    assert np.allclose(k, fd, rtol=1e-5, atol=1e-3 * np.abs(fd).max())
    assert np.allclose(k, k.T)
    # without the tension term the error is the size of t / rho, visible at this precision
    k_axial = structure_stiffness(spec.mechanism, p0, tensions, spec.cable_stiffness_ea,
                                  geometric=False)
    assert np.abs(k_axial - fd).max() > 5.0


def test_home_z_stiffness_is_the_issue_value_and_series_formula():
    spec = paper_device()
    p = spec.home_position()
    weight = (spec.platform.mass + spec.sensor.handle_mass) * 9.81
    t = holding_tensions(spec.mechanism, p, (0.0, 0.0, -weight), spec.actuator.min_tension)
    # holds the weight: J^T t = (0, 0, -weight) ... W t + f = 0 with W = -J^T
    assert np.allclose(spec.mechanism.structure_matrix(p) @ t + (0, 0, -weight), 0.0, atol=1e-8)
    kz = directional_stiffness(structure_stiffness(spec.mechanism, p, t, spec.cable_stiffness_ea),
                               (0.0, 0.0, 1.0))
    assert 23.0e3 < kz < 25.5e3  # "about 24 kN/m in z at home" (issue 13)
    assert series_stiffness(5.0e3, kz) == pytest.approx(1.0 / (1 / 5.0e3 + 1 / kz))
    with pytest.raises(ConfigurationError):
        structure_stiffness(spec.mechanism, p, -t, 2.0e4)


def test_device_command_prints_the_structure_stiffness(capsys):
    import re

    from cablehaptics.cli.main import main

    assert main(["device", "--resolution", "0.15"]) == 0
    out = capsys.readouterr().out
    kz = float(re.findall(r"along z \(pressing down\): +([0-9.]+) kN/m", out)[0])
    spec = paper_device()
    p = spec.home_position()
    weight = (spec.platform.mass + spec.sensor.handle_mass) * 9.81
    t = holding_tensions(spec.mechanism, p, (0.0, 0.0, -weight), spec.actuator.min_tension)
    k = structure_stiffness(spec.mechanism, p, t, spec.cable_stiffness_ea)
    assert kz == pytest.approx(directional_stiffness(k, (0, 0, 1)) / 1e3, abs=0.01)
