"""The experimental rig: a simulated paper device, a scene, an admittance controller, a hand.

Every closed-loop experiment builds its rig here so that the wiring is the same everywhere. The
encoders are initialised at the start pose (the device spec's ``initial_lengths`` are set to the
true cable lengths there), so forward kinematics of the encoder lengths gives the true start pose.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from ..device.spec import DeviceSpec, paper_device
from ..errors import ConfigurationError

__all__ = ["PLANTS", "Rig", "build_rig", "check_plant", "figure", "spec_parameters"]

#: The simulated plants an experiment can run on.
PLANTS = ("lumped", "rigid")


def check_plant(plant: str) -> str:
    """``plant`` if it names a simulated plant, else a :class:`ConfigurationError`."""
    if plant not in PLANTS:
        raise ConfigurationError("plant", plant, f"one of {list(PLANTS)}")
    return plant


@dataclass
class Rig:
    """A device and its controller, ready to run from ``start_position``.

    Attributes:
        spec: The device spec, with initial lengths at the start pose.
        device: The ``SimulatedDevice``.
        controller: The ``AdmittanceController``, reset at the start pose.
        start_position: Start pose of P, base frame [m], shape (3,).
        dt: Control period [s].
    """

    spec: DeviceSpec
    device: Any
    controller: Any
    start_position: np.ndarray
    dt: float


def build_rig(
    scene,
    *,
    plant: str = "lumped",
    hand=None,
    start_position: Sequence[float] | None = None,
    dt: float = 1e-3,
    seed: int = 0,
    spec: DeviceSpec | None = None,
    controller_options: dict[str, Any] | None = None,
    device_options: dict[str, Any] | None = None,
) -> Rig:
    """Wire a simulated device, a scene and an admittance controller.

    Args:
        scene: The ``Scene`` the controller renders.
        plant: ``"lumped"`` or ``"rigid"``.
        hand: A ``HandModel`` holding the handle, or ``None`` for a free handle.
        start_position: Start pose of P in the base frame [m]; default: the spec's home pose.
        dt: Control period [s].
        seed: Seed of the device's noise.
        spec: Device spec (default: the paper's device).
        controller_options: Extra keyword arguments of ``AdmittanceController``.
        device_options: Extra keyword arguments of ``SimulatedDevice``.
    """
    from ..control import AdmittanceController
    from ..simulation import SimulatedDevice

    check_plant(plant)
    base = paper_device() if spec is None else spec
    start = base.home_position() if start_position is None else np.asarray(start_position, float)
    device = SimulatedDevice(
        base,
        plant=plant,
        hand=hand,
        start_position=start,
        control_dt=dt,
        seed=seed,
        **(device_options or {}),
    )
    # The device's spec has initial_lengths = the true lengths at the start pose (its encoders
    # were initialised there); the controller must use the same.
    rig_spec = device.spec
    controller = AdmittanceController(rig_spec, scene, dt=dt, **(controller_options or {}))
    controller.reset(start)
    return Rig(rig_spec, device, controller, start, dt)


def spec_parameters(spec: DeviceSpec) -> dict[str, Any]:
    """The device parameters a report shows, as plain data."""
    data = spec.to_dict()
    data.pop("geometry", None)
    data["anchors_m"] = np.round(spec.mechanism.anchors, 4).tolist()
    return data


def figure(width: float = 7.0, height: float = 4.5):
    """A new matplotlib figure that does not touch pyplot's global state (safe in workers)."""
    from matplotlib.figure import Figure

    return Figure(figsize=(width, height), layout="constrained")
