"""The emulated rig: the simulated device's physics, stepped one control period at a time.

:class:`EmulatedRig` is what the emulator process puts behind the real wire protocols: the
emulated drive nodes read the reels' TRUE payouts from it (and quantise them into encoder counts
themselves, as a real drive does) and set its motor torques; the emulated Net F/T server reads its
raw sensor wrench in the sensor frame (and converts it to counts, applies its software bias).

The physics is exactly :class:`~cablehaptics.simulation.SimulatedDevice`'s, built by the same
wiring as ``cablehaptics run`` (:func:`~cablehaptics.experiments.scenarios.build_session`: same
device, scene, scripted hand, plant and seed), so a run through the emulator can be compared
with a run on the simulated device period by period. One :meth:`EmulatedRig.step` is one
``command_torques`` + ``advance(control_dt)`` of that device with the torques held by
:meth:`set_torque`; until the first :meth:`set_torque` after a :meth:`reset` the motors hold the
simulated device's start pretension (the lab's "handle held at home" before the loop starts).

Raw sensor wrench (sensor frame, before tare): ``R^T (f + m_h g)`` with ``f`` the simulated
sensor's reading (the user's force minus the handle's inertia, low-passed, with noise and
saturation; base frame), ``m_h`` the handle mass (``spec.sensor.handle_mass``), ``g`` = (0, 0,
-9.81) m/s^2 and ``R`` the sensor -> base rotation, plus a constant ``sensor_offset`` (the
zero offset a real gauge has, removed by the tare). The plants model no moment at the sensor, so
the torques are zero.

Plant-level faults (:meth:`EmulatedRig.inject`):

==================  ==========================================================================
``cable_cut``       cable ``cable`` is cut (detached from the platform) at once
``encoder_freeze``  reel ``cable``'s payout reads its value at injection from now on (the drive
                    node reports a frozen position and zero rate)
``torque_ignored``  reel ``cable``'s motor keeps its torque at injection, whatever is commanded
``clear``           remove the encoder and torque faults (not a cut)
==================  ==========================================================================
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import Any

from ..errors import ConfigurationError

__all__ = ["RIG_FAULTS", "EmulatedRig"]

#: The fault names of :meth:`EmulatedRig.inject`.
RIG_FAULTS = ("cable_cut", "encoder_freeze", "torque_ignored", "clear")

_G = 9.81


class EmulatedRig:
    """The simulated plant of ``cablehaptics run``, one control period per :meth:`step`.

    Args:
        spec: A DeviceSpec, a device TOML path, or ``None`` (the paper's device).
        plant: ``"lumped"`` or ``"rigid"``.
        hand: ``"explore"`` (the scene's exploration script, as ``cablehaptics run``), a hand
            script TOML path, a HandModel, or ``None``/``"none"`` (nobody holds the handle).
        scene: Scene name or TOML path the exploration script explores.
        seed: Sensor noise seed.
        control_dt: Control period [s]: the time one :meth:`step` advances.
        sensor_rotation: Rotation sensor frame -> base frame (3x3, rows), default identity.
        sensor_offset: Constant raw offset of the gauge (Fx, Fy, Fz [N], Tx, Ty, Tz [N m]).

    Raises:
        ConfigurationError: On a bad plant, scene, hand, or rotation.
    """

    def __init__(
        self,
        spec: Any = None,
        *,
        plant: str = "lumped",
        hand: Any = "explore",
        scene: Any = "box_sphere",
        seed: int = 0,
        control_dt: float = 1e-3,
        sensor_rotation: Sequence[Sequence[float]] | None = None,
        sensor_offset: Sequence[float] = (0.0, 0.0, 0.0, 0.0, 0.0, 0.0),
    ) -> None:
        if hand == "none":
            hand = None
        self._options = dict(device=spec, hand=hand, plant=plant, dt=float(control_dt),
                             seed=int(seed))
        self._scene = scene
        self.plant_name = plant
        self.seed = int(seed)
        self.dt = float(control_dt)
        rot = [[1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]]
        if sensor_rotation is not None:
            try:
                rot = [[float(v) for v in row] for row in sensor_rotation]
            except (TypeError, ValueError):
                rot = []
            if len(rot) != 3 or any(len(r) != 3 for r in rot) or not _is_rotation(rot):
                raise ConfigurationError("sensor_rotation", sensor_rotation,
                                         "a 3x3 rotation matrix (rows)")
        self._rot = rot
        off = tuple(float(v) for v in sensor_offset)
        if len(off) != 6 or not all(math.isfinite(v) for v in off):
            raise ConfigurationError("sensor_offset", sensor_offset, "6 finite numbers")
        self._offset = off
        self.resets = 0
        self.reset()
        self.warm_up()
        self.resets = 0

    # ------------------------------------------------------------------ lifecycle
    def reset(self) -> None:
        """Back to home: a new simulated device at the start pose, the hand script at t = 0,
        the noise generator at its seed; faults cleared."""
        from ..experiments.scenarios import build_session

        session = build_session(self._scene, **self._options)  # type: ignore[arg-type]
        dev = self.device = session.device
        self.spec = session.spec
        self.scene = session.scene
        self.duration = session.duration
        self.start_position = session.start_position
        plant = self._plant = dev._plant
        self.n_cables = dev.n_cables
        self._radius = float(self.spec.reel.radius)
        self._torques = list(dev._commanded)
        self._frozen: dict[int, float] = {}
        self._ignored: dict[int, float] = {}
        self._cut: set[int] = set()
        self._m_h = float(self.spec.sensor.handle_mass)
        self._paid = [float(v) for v in plant.paid_out]
        self._rates = [float(v) * self._radius for v in plant.reel_rates]
        self._force = dev.read_force()
        self.resets += 1

    def warm_up(self) -> None:
        """Run one period and the ground truth, then :meth:`reset` (called at construction).

        The first period of a process loads or compiles the plant's kernels (seconds, a minute
        on a cold kernel cache under load): done here, before the emulator listens, it never
        delays a controller's first SYNC past the drivers' timeouts. The rig is left exactly as
        a fresh one (a new simulated device at home, the hand script at t = 0, the noise
        generator at its seed).
        """
        self.step()
        self.truth()
        self.reset()

    @property
    def initial_lengths(self) -> list[float]:
        """True cable lengths at home, where a run's encoders are initialised [m]."""
        return [float(v) for v in self.spec.initial_lengths]

    # ------------------------------------------------------------------ I/O
    def set_torque(self, i: int, tau: float) -> None:
        """Motor winding torque of reel i [N m] (positive pulls), held until changed; the
        amplifier clips it to the device's torque limit. A non-finite torque is taken as 0."""
        if i in self._ignored:
            return
        t = float(tau)
        self._torques[i] = t if math.isfinite(t) else 0.0

    def torque(self, i: int) -> float:
        """The torque reel i's motor holds [N m]."""
        return self._torques[i]

    def step(self) -> None:
        """Advance one control period with the held torques."""
        dev = self.device
        dev.command_torques(self._torques)
        dev.advance(self.dt)
        plant = self._plant
        r = self._radius
        paid = [float(v) for v in plant.paid_out]
        rates = [float(v) * r for v in plant.reel_rates]
        for i, value in self._frozen.items():
            paid[i] = value
            rates[i] = 0.0
        self._paid = paid
        self._rates = rates
        self._force = dev.read_force()

    def payout(self, i: int) -> float:
        """True cable length paid out by reel i since reset [m] (positive pays out)."""
        return self._paid[i]

    def payout_rate(self, i: int) -> float:
        """True payout rate of reel i [m/s]."""
        return self._rates[i]

    def sensor_wrench(self) -> tuple[float, float, float, float, float, float]:
        """Raw sensor reading in the SENSOR frame before tare: (Fx, Fy, Fz [N], Tx, Ty, Tz
        [N m]) (see the module docstring)."""
        fx, fy, fz = self._force
        w = self._m_h * _G
        bx, by, bz = fx, fy, fz - w
        R = self._rot
        o = self._offset
        # R^T b: sensor frame components of the base-frame vector b
        return (
            R[0][0] * bx + R[1][0] * by + R[2][0] * bz + o[0],
            R[0][1] * bx + R[1][1] * by + R[2][1] * bz + o[1],
            R[0][2] * bx + R[1][2] * by + R[2][2] * bz + o[2],
            o[3],
            o[4],
            o[5],
        )

    def time(self) -> float:
        """Rig time since reset [s]."""
        return float(self.device.time())

    def truth(self) -> dict[str, object]:
        """The simulated device's ground truth (true position, tensions, ...) for tests."""
        return self.device.diagnostics()

    # ------------------------------------------------------------------ faults
    def inject(self, name: str, **params: Any) -> None:
        """Inject a plant-level fault (see the module docstring).

        Raises:
            ConfigurationError: On an unknown fault or a bad cable index.
        """
        if name not in RIG_FAULTS:
            raise ConfigurationError("fault", name, f"one of {list(RIG_FAULTS)}")
        if name == "clear":
            self._frozen.clear()
            self._ignored.clear()
            return
        cable = params.get("cable")
        m = self.n_cables
        if isinstance(cable, bool) or not isinstance(cable, int) or not 0 <= cable < m:
            raise ConfigurationError(f"{name}.cable", cable, f"a cable index 0..{m - 1}")
        extra = set(params) - {"cable"}
        if extra:
            key = sorted(extra)[0]
            raise ConfigurationError(f"{name}.{key}", params[key], "only the parameter 'cable'")
        if name == "cable_cut":
            if cable not in self._cut:
                self._cut.add(cable)
                self._plant.cut_cable(cable)
        elif name == "encoder_freeze":
            self._frozen[cable] = self._paid[cable]
            self._rates[cable] = 0.0
        else:
            self._ignored[cable] = self._torques[cable]

    @property
    def faults(self) -> dict[str, list[int]]:
        """Active faults by name: the cables concerned."""
        return {
            "cable_cut": sorted(self._cut),
            "encoder_freeze": sorted(self._frozen),
            "torque_ignored": sorted(self._ignored),
        }


def _is_rotation(R: list[list[float]]) -> bool:
    for i in range(3):
        for j in range(3):
            dot = sum(R[k][i] * R[k][j] for k in range(3))
            if not math.isfinite(dot) or abs(dot - (1.0 if i == j else 0.0)) > 1e-6:
                return False
    det = (R[0][0] * (R[1][1] * R[2][2] - R[1][2] * R[2][1])
           - R[0][1] * (R[1][0] * R[2][2] - R[1][2] * R[2][0])
           + R[0][2] * (R[1][0] * R[2][1] - R[1][1] * R[2][0]))
    return abs(det - 1.0) < 1e-6


