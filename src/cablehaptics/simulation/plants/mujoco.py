"""The rigid-body plant's MuJoCo backend: a 6-DOF platform, its attachments moving with it.

Selected by ``SimulatedDevice(spec, plant="rigid", rigid_backend="mujoco")``; the default backend
is the numba kernel of :mod:`.rigidbody`, and this one is its independent reference.

The paper assumes a constant platform orientation and blames the unconstrained rotations for its
10 Hz bandwidth limit; this plant lets the platform rotate. It needs the ``rigid`` extra (MuJoCo).

MuJoCo model (built from the spec):

- the platform is a free body whose origin is the handle point P, with mass
  ``platform.mass + sensor.handle_mass`` (+ the hand's mass at P) and, unless given, the
  tetrahedral-frame inertia of :func:`.rigidbody.frame_inertia` (the same as the default backend);
- cable i is a **spatial tendon** from a drum site, over the anchor site a_i, to the attachment
  site R r_i on the platform. Its span length is rho_i = |p + R r_i - a_i| exactly (MuJoCo's tendon
  length minus the straight drum segment; the tests check it);
- each reel is a slide joint q_i along the line from the platform through the anchor, past the
  anchor (a drum "behind" the pulley): winding in (q up) pulls the tendon, so the paid-out length is
  -q_i. Its armature is the reflected inertia I / radius^2, its damping b / radius^2 and its
  ``frictionloss`` (MuJoCo's constraint-based, stick-slip-correct dry friction) tau_c / radius;
  the motor is a force tau / radius on the slide;
- the cable's elasticity is a tendon spring with a **dead band** ``springlength = (0, C_i)``: it
  pulls with k_i (length - C_i) only when stretched, and never pushes. The stiffness
  k_i = EA / L_i follows the free span length, refreshed every control period.

Deviations from the lumped plant: the cables are undamped (MuJoCo's tendon damping acts in both
directions, so it could push), the cable's t^2 / (2 EA) drum term is left out, and the hand's
force and the sensor's low-pass are updated once per control period (zero-order hold), while
MuJoCo sub-steps the mechanics with semi-implicit Euler at control_dt / substeps. After a
period, the acceleration, span lengths and tensions are those MuJoCo computed at the start of the
period's last sub-step (a full extra forward pass would cost about 10 %).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import Any

import numpy as np
from numpy.typing import ArrayLike

from ...device.spec import DeviceSpec
from ...errors import ConfigurationError
from ...kinematics.mechanism import Mechanism
from ..sensor import lowpass_coefficient
from .base import GRAVITY, Plant, start_tensions
from .options import PlantOptions, plant_options
from .rigid_body import check_inertia, check_rotation

__all__ = ["RigidPlant", "rotation_matrix"]

#: Length of the straight drum segment behind each anchor [m].
_DRUM_SEGMENT = 0.1


def _import_mujoco():
    try:
        import mujoco
    except ImportError as exc:
        raise ConfigurationError(
            "plant",
            "rigid",
            "the 'rigid' extra to be installed (pip install 'cablehaptics[rigid]', MuJoCo), or "
            "plant='lumped'",
        ) from exc
    return mujoco


def rotation_matrix(axis: ArrayLike, angle: float) -> np.ndarray:
    """Rotation by ``angle`` [rad] about ``axis`` (base frame), shape (3, 3) (Rodrigues)."""
    a = np.asarray(axis, dtype=float)
    a = a / np.linalg.norm(a)
    k = np.array([[0.0, -a[2], a[1]], [a[2], 0.0, -a[0]], [-a[1], a[0], 0.0]])
    return np.eye(3) + math.sin(angle) * k + (1.0 - math.cos(angle)) * (k @ k)


def _fmt(v: Sequence[float]) -> str:
    return " ".join(repr(float(x)) for x in v)


class RigidPlant(Plant):
    """6-DOF rigid platform on m elastic cables and m reels, simulated by MuJoCo.

    Args:
        spec: The device.
        start_position: Platform point P at t = 0, base frame [m].
        hand: The hand on the handle (bound to the start pose), or ``None``.
        control_dt: Control period [s].
        substeps: MuJoCo steps per control period.
        gravity: Whether real gravity (-z, 9.81 m/s^2) acts on the platform and handle.
        start_velocity: Velocity of P at t = 0, base frame [m/s].
        initial_tension: Least start pretension [N]; ``None`` uses ``actuator.min_tension``.
        friction: Whether the reels' viscous and Coulomb friction act.
        cable_damping: Accepted for symmetry with the lumped plant; the rigid plant's cables are
            undamped (see the module docstring).
        platform_inertia: Platform inertia about P in the platform frame [kg m^2], (3, 3), or
            ``None`` for :func:`.rigidbody.frame_inertia`.
        start_rotation: Platform orientation R at t = 0 (platform to base frame), (3, 3), or
            ``None`` for the identity (the paper's constant orientation).

    Raises:
        ConfigurationError: If MuJoCo is missing or an option is malformed.
    """

    def __init__(
        self,
        spec: DeviceSpec,
        start_position: Sequence[float],
        options: PlantOptions | None = None,
        **keywords: Any,
    ) -> None:
        o = plant_options(options, keywords)
        hand, control_dt, substeps, gravity = o.hand, o.control_dt, o.substeps, o.gravity
        start_velocity, initial_tension = o.start_velocity, o.initial_tension
        friction = o.friction  # the cables are undamped here (see the module docstring)
        platform_inertia, start_rotation = o.platform_inertia, o.start_rotation
        mujoco = _import_mujoco()
        super().__init__(spec, start_position, hand, control_dt, substeps, gravity)
        self._mj = mujoco
        m = self.n_cables
        mech = spec.mechanism
        reel = spec.reel
        r = reel.radius
        ea = spec.cable_stiffness_ea
        rot = check_rotation(start_rotation)
        moving = spec.platform.mass + spec.sensor.handle_mass
        hand_mass = hand.mass if hand is not None else 0.0
        self.physical_mass = moving
        self.total_mass = moving + hand_mass
        attach = mech.attachments
        inertia = check_inertia(spec, platform_inertia)
        p0 = self.start_position
        world_attach = p0 + attach @ rot.T
        gz = -moving * GRAVITY if gravity else 0.0
        self.gravity_force_z = gz
        rotated = Mechanism(mech.anchors, attach @ rot.T)
        tensions = start_tensions(rotated, p0, (0.0, 0.0, gz), (
            spec.actuator.min_tension if initial_tension is None else float(initial_tension)
        ))
        rho0 = np.linalg.norm(world_attach - mech.anchors, axis=1)
        free0 = rho0 * ea / (ea + tensions)
        self.start_lengths = [float(v) for v in rho0]
        self._free0 = [float(v) for v in free0]
        # unstretched tendon length C_i at q = 0
        self._total = [float(v) + _DRUM_SEGMENT for v in free0]
        self._ea = ea
        self._radius = r
        quat = np.empty(4)
        mujoco.mju_mat2Quat(quat, rot.ravel())
        reflected = reel.rotor_inertia / r**2
        damping = reel.viscous_friction / r**2 if friction else 0.0
        dry = reel.coulomb_friction / r if friction else 0.0
        g = "0 0 -9.81" if gravity else "0 0 0"
        bodies, tendons, motors, anchors = [], [], [], []
        for i in range(m):
            a = mech.anchors[i]
            e = a - world_attach[i]
            e = e / np.linalg.norm(e)
            drum = a + _DRUM_SEGMENT * e
            anchors.append(f'<site name="a{i}" pos="{_fmt(a)}"/>')
            bodies.append(
                f'<body name="drum{i}" pos="{_fmt(drum)}" gravcomp="1">'
                f'<joint name="q{i}" type="slide" axis="{_fmt(e)}" armature="{reflected!r}" '
                f'damping="{damping!r}" frictionloss="{dry!r}"/>'
                '<inertial pos="0 0 0" mass="1e-6" diaginertia="1e-9 1e-9 1e-9"/>'
                f'<site name="d{i}" pos="0 0 0"/></body>'
            )
            k = float(ea / free0[i])
            total = self._total[i]
            tendons.append(
                f'<spatial name="c{i}" stiffness="{k!r}" springlength="0 {total!r}">'
                f'<site site="d{i}"/><site site="a{i}"/><site site="r{i}"/></spatial>'
            )
            motors.append(f'<motor name="m{i}" joint="q{i}" gear="1"/>')
        sites = "".join(f'<site name="r{i}" pos="{_fmt(q)}"/>' for i, q in enumerate(attach))
        full = inertia
        six = [full[0, 0], full[1, 1], full[2, 2], full[0, 1], full[0, 2], full[1, 2]]
        xml = f"""<mujoco model="cablehaptics-rigid">
  <option timestep="{self.dt!r}" gravity="{g}" integrator="Euler" jacobian="dense">
    <flag contact="disable"/>
  </option>
  <worldbody>
    {''.join(anchors)}
    <body name="platform" pos="{_fmt(p0)}" quat="{_fmt(quat)}">
      <freejoint name="platform"/>
      <inertial pos="0 0 0" mass="{self.total_mass!r}"
        fullinertia="{_fmt(six)}"/>
      {sites}
    </body>
    {''.join(bodies)}
  </worldbody>
  <tendon>{''.join(tendons)}</tendon>
  <actuator>{''.join(motors)}</actuator>
</mujoco>"""
        self.xml = xml
        self.model = mujoco.MjModel.from_xml_string(xml)
        self.data = mujoco.MjData(self.model)
        v0 = [float(v) for v in start_velocity]
        if len(v0) != 3 or not all(math.isfinite(v) for v in v0):
            raise ConfigurationError("start_velocity", list(start_velocity), "3 finite numbers")
        self.data.qvel[0:3] = v0
        self._body = self.model.body("platform").id
        self._cut = [False] * m
        self._hand_up = hand_mass * GRAVITY if gravity else 0.0
        self._alpha = lowpass_coefficient(spec.sensor.bandwidth, self.control_dt)
        self.initial_torques = [float(r * t) for t in tensions]
        self._applied = list(self.initial_torques)
        self._hand_force = (0.0, 0.0, 0.0)
        self.sensor_state = (0.0, 0.0, 0.0)
        mujoco.mj_forward(self.model, self.data)
        self._read_state()

    # ------------------------------------------------------------------ stepping
    def step(self, torques: Sequence[float]) -> None:
        """Advance one control period with the applied torques [N m] (positive winds in)."""
        mj, model, data = self._mj, self.model, self.data
        m = self.n_cables
        r = self._radius
        self._applied = [float(t) for t in torques]
        data.ctrl[:] = [t / r for t in torques]
        # cable stiffness EA / L for the current free span length
        q = self._q
        ea = self._ea
        model.tendon_stiffness[:] = [
            0.0 if self._cut[i] else ea / max(self._free0[i] - q[i], 1e-3) for i in range(m)
        ]
        hand = self.hand
        spring = (0.0, 0.0, 0.0)
        if hand is not None:
            t_mid = self.time + 0.5 * self.control_dt
            if hand.mode == "force":
                spring = hand.target(t_mid)
            else:
                spring = hand.force(t_mid, self.position, self.velocity)
            data.xfrc_applied[self._body, 0:3] = (spring[0], spring[1], spring[2] + self._hand_up)
        mj.mj_step(model, data, nstep=self.substeps)
        self._steps += 1
        self.time = self._steps * self.control_dt
        self._read_state()
        a = self.acceleration
        hm = hand.mass if hand is not None else 0.0
        self._hand_force = tuple(spring[k] - hm * a[k] for k in range(3))
        mh = self.spec.sensor.handle_mass
        al = self._alpha
        s = self.sensor_state
        self.sensor_state = tuple(
            s[k] + al * (self._hand_force[k] - mh * a[k] - s[k]) for k in range(3)
        )

    def _read_state(self) -> None:
        d = self.data
        m = self.n_cables
        qpos = d.qpos.tolist()
        qvel = d.qvel.tolist()
        self.position = (qpos[0], qpos[1], qpos[2])
        self.quaternion = (qpos[3], qpos[4], qpos[5], qpos[6])
        self.velocity = (qvel[0], qvel[1], qvel[2])
        self.angular_velocity = (qvel[3], qvel[4], qvel[5])
        acc = d.qacc.tolist()
        self.acceleration = (acc[0], acc[1], acc[2])
        r = self._radius
        self._q = qpos[7 : 7 + m]
        self.paid_out = [-v for v in self._q]
        self.reel_angles = [s / r for s in self.paid_out]
        self.reel_rates = [-v / r for v in qvel[6 : 6 + m]]
        lengths = d.ten_length.tolist()
        self._spans = [lengths[i] - (_DRUM_SEGMENT + qpos[7 + i]) for i in range(m)]
        stiff = self.model.tendon_stiffness.tolist()
        self._tensions = [
            0.0 if self._cut[i] else stiff[i] * max(0.0, lengths[i] - self._total[i])
            for i in range(m)
        ]

    # ------------------------------------------------------------------ poses, faults, truth
    def set_pose(self, position: Sequence[float], rotation: ArrayLike | None = None) -> None:
        """Place the platform at ``position`` [m] with orientation ``rotation`` (3 x 3, platform
        to base frame), at rest, and recompute the kinematics (for studies and tests)."""
        mj = self._mj
        rot = np.eye(3) if rotation is None else np.asarray(rotation, dtype=float)
        quat = np.empty(4)
        mj.mju_mat2Quat(quat, rot.ravel())
        self.data.qpos[0:3] = [float(v) for v in position]
        self.data.qpos[3:7] = quat
        self.data.qvel[:] = 0.0
        mj.mj_forward(self.model, self.data)
        self._read_state()

    def cut_cable(self, cable: int) -> None:
        """Detach cable ``cable`` (0-based): its tendon spring is removed."""
        self._cut[cable] = True
        self.model.tendon_stiffness[cable] = 0.0

    @property
    def rotation(self) -> np.ndarray:
        """Platform orientation R (platform to base frame), shape (3, 3)."""
        mat = np.empty(9)
        self._mj.mju_quat2Mat(mat, np.array(self.quaternion))
        return mat.reshape(3, 3)

    @property
    def tilt(self) -> float:
        """Rotation angle of the platform from the base frame's orientation [rad]."""
        return 2.0 * math.acos(min(1.0, abs(self.quaternion[0])))

    @property
    def tensions(self) -> list[float]:
        """Cable tensions [N] at the end of the period (>= 0)."""
        return list(self._tensions)

    @property
    def applied_torques(self) -> list[float]:
        """Motor torques applied over the last period [N m]."""
        return list(self._applied)

    @property
    def hand_force(self) -> tuple[float, float, float]:
        """The hand's force on the handle, base frame [N]."""
        return self._hand_force  # type: ignore[return-value]

    def cable_lengths(self) -> list[float]:
        """Span lengths rho_i = |p + R r_i - a_i| from MuJoCo's tendons [m]."""
        return list(self._spans)

    def diagnostics(self) -> dict[str, object]:
        """Ground truth, plus ``platform_rotation`` (9, row-major R) and ``platform_tilt`` [rad]
        and ``angular_velocity`` (3, platform frame) [rad/s]."""
        out = super().diagnostics()
        out["platform_rotation"] = tuple(self.rotation.ravel().tolist())
        out["platform_tilt"] = self.tilt
        out["angular_velocity"] = self.angular_velocity
        return out
