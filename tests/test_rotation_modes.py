"""The platform's rotation modes: predicted from the geometry and tensions, against the free
response of the rigid-body plant (numba backend), and the 6 x 6 stiffness against finite
differences of the cables' wrench."""

import numpy as np
import pytest

from cablehaptics.device.spec import paper_device
from cablehaptics.kinematics.modes import platform_modes, platform_stiffness_6
from cablehaptics.simulation.cable import cable_elastic_tension
from cablehaptics.simulation.plants.rigid_body import RigidBodyPlant, frame_inertia


def _rotation(v):
    from scipy.spatial.transform import Rotation

    return Rotation.from_rotvec(v).as_matrix()


def test_six_by_six_stiffness_matches_the_cable_wrench():
    spec = paper_device()
    p0 = spec.home_position()
    plant = RigidBodyPlant(spec, p0, initial_tension=15.0, gravity=False)
    free = np.array(plant.free_lengths())
    ea = spec.cable_stiffness_ea
    mech = spec.mechanism

    def wrench(q):
        p, rot = p0 + q[:3], _rotation(q[3:])
        f, m = np.zeros(3), np.zeros(3)
        for a, r, length in zip(mech.anchors, mech.attachments, free, strict=True):
            b = rot @ r
            d = p + b - a
            rho = np.linalg.norm(d)
            fi = -cable_elastic_tension(rho, length, ea) * d / rho
            f += fi
            m += np.cross(b, fi)
        return np.concatenate([f, m])

    h = 1e-7
    fd = np.zeros((6, 6))
    for j in range(6):
        e = np.zeros(6)
        e[j] = h
        fd[:, j] = -(wrench(e) - wrench(-e)) / (2 * h)
    k = platform_stiffness_6(mech, p0, np.array(plant.tensions), ea)
    np.testing.assert_allclose(k, 0.5 * (fd + fd.T), rtol=1e-4, atol=1e-4 * np.abs(fd).max())


@pytest.mark.parametrize("tension", [8.0, 30.0])
def test_rigid_plant_rings_at_the_predicted_rotation_modes(tension):
    spec = paper_device()
    p = spec.home_position()
    mass = spec.platform.mass + spec.sensor.handle_mass
    inertia = frame_inertia(spec)
    still = RigidBodyPlant(spec, p, initial_tension=tension)
    modes = platform_modes(spec.mechanism, p, np.array(still.tensions), spec.cable_stiffness_ea,
                           mass, inertia)
    predicted = modes.rotation_modes()
    assert predicted.size == 3 and np.all((predicted > 5.0) & (predicted < 25.0))
    # excite along the slowest rotation mode's axis; the reels hold their start torques
    shape = modes.shapes[:, int(np.nanargmin(np.where(modes.rotation_share > 0.5,
                                                      modes.frequencies, np.nan)))]
    axis = shape[3:] / np.linalg.norm(shape[3:])
    plant = RigidBodyPlant(spec, p, initial_tension=tension, start_rotation=_rotation(0.01 * axis))
    omega = []
    for _ in range(1500):
        plant.step(plant.initial_torques)
        omega.append(plant.diagnostics()["angular_velocity"])
    x = np.array(omega) @ axis
    x = (x - x.mean()) * np.hanning(x.size)
    freqs = np.fft.rfftfreq(8 * x.size, 1e-3)  # zero-padded: 0.08 Hz bins
    peak = freqs[np.argmax(np.abs(np.fft.rfft(x, 8 * x.size)))]
    assert peak == pytest.approx(predicted.min(), rel=0.05)


def test_bandwidth_run_on_the_rigid_plant_rings_at_a_predicted_rotation_mode():
    from cablehaptics.experiments.bandwidth import _tone, predicted_rotation_modes

    predicted = np.array(predicted_rotation_modes())
    assert predicted.min() == pytest.approx(10.0, abs=2.5)  # the paper's "10 Hz"
    task = {"plant": "rigid", "hand": False, "feedforward": "static", "frequency": 8.0}
    static = _tone(task)
    assert np.min(np.abs(predicted - static["tilt_ring_hz"])) < 0.1 * static["tilt_ring_hz"]
    # the paper's law holds the cables near t_min: softer rotations, ringing lower and larger
    paper = _tone({**task, "feedforward": "none"})
    assert paper["tilt_ring_hz"] < 0.7 * predicted.min()
    assert paper["tilt_rms_rad"] > 2.0 * static["tilt_rms_rad"]
    # a holding hand damps the paper's law's rotation
    held = _tone({**task, "feedforward": "none", "hand": True})
    assert held["tilt_rms_rad"] < 0.7 * paper["tilt_rms_rad"]
