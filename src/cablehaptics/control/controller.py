"""One control step of the haptic device (Section IV, Fig. 5): the object the runtime calls.

Per step, on plain floats:

1. forward kinematics from the encoder lengths, warm-started at the last position advanced by the
   model velocity over dt (``Mechanism.fk_floats``);
2. the environment force at that position: f = f_s + f_g + f_c, eq. (24), with the penalty
   contacts of eq. (25) and their normal damping c_w n n^T, eq. (26);
3. the admittance step, eq. (19), integrated exactly for f held over dt (or semi-implicitly);
4. the desired cable velocities rho_dot_d = J xd, eq. (20), with J's rows u_i^T at the position
   of step 1;
5. the velocity law tau = K_p (rho_dot - rho_dot_d) [+ tau_ff], eq. (21) in our sign convention;
6. the saturation to [tau_min, tau_max], eq. (23).

Feed-forward inertial term (the paper's future work, Section VI), ``feedforward=`` one of
``"none"``, ``"reel"``, ``"platform"``, ``"both"``. Let a = (xd(t + dt) - xd(t)) / dt be the model's
mean acceleration over the step and v = xd(t + dt).

- Reel inertia. To pay cable out with the desired acceleration rho_ddot_d the reel needs
  I theta_ddot = I rho_ddot_d / radius = radius t - tau, so holding the tension t unchanged asks
  the motor for tau_ff,i = -(I / radius) rho_ddot_d,i, where differentiating rho_dot = J p_dot gives
  rho_ddot_d,i = u_i . a + (|v|^2 - (u_i . v)^2) / rho_i (the second term is J_dot v, since
  du_i/dt = (1 - u_i u_i^T) v / rho_i).
- Platform mass. The platform of mass m (``spec.platform.mass``, below the sensor) obeys
  m p_ddot = f_s + W t with W = -J^T. For the cables to supply m a themselves the tensions need
  -J^T t_ff = m a; the least-norm solution is t_ff = -m J (J^T J)^-1 a, so
  tau_ff = radius t_ff = -radius m J (J^T J)^-1 a.

Both terms are added before the saturation, so the torque limits still hold.

Force feed-forward (``"static"``, the default, and ``"static+inertial"``, ``"full"``). The paper's
P law alone must hold every cable's tension t with a velocity error r t / K_p (0.13 m/s for 20 N
on the paper device at 1 kHz, where K_p is bounded by about I / (r dt)), so the platform moves
slower than the model and sags under its own weight. The static term supplies the tensions that
balance what is known: the measured sensor force f_s and the physical weight M g of the platform
and handle (M = ``platform.mass + sensor.handle_mass``, g = (0, 0, -9.81) m/s^2 in the base frame;
with ``"inertial"`` also the platform's share -m a of the model's acceleration a, m =
``platform.mass``, since the handle's inertia is inside the sensor reading). The platform obeys
m p_ddot = W t + M g + f_s with W = -J^T, so the tensions must solve

    J^T t_ff = h,   h = f_s + M g [- m a],   t_min <= t_ff,i <= t_max,

and the torque is tau = r t_ff + K_p (rho_dot - rho_dot_d) [+ reel term], then saturated. Of the
solutions, the one closest to the reference tension t_ref 1 (``pretension``) is, unconstrained,

    t_ff = t_ref 1 + J (J^T J)^-1 (h - t_ref J^T 1)

(the residual t_ff - t_ref 1 lies in the range of J, orthogonal to the null space): one 3 x 3
product with the (J^T J)^-1 that forward kinematics already formed, and one dot product per cable.
If a bound is violated, the family t_p + lambda d, with the minimum-norm t_p = J (J^T J)^-1 h and
the null-space vector d = 1 - J (J^T J)^-1 J^T 1 (lambda = t_ref gives the formula above), is
clipped to the interval of lambda the bounds allow. For m = 4 the null space is one-dimensional,
d spans it, and this is exactly the constrained optimum of
:func:`~cablehaptics.kinematics.distribute_tensions` (which uses t_ref = the middle of the range).
For m > 4 it is the optimum within the line t_p + lambda d only: exact while no bound is active,
otherwise feasible but not always optimal, and it can miss a solution the full QP would find
(then, as for an infeasible request, lambda is the middle of the empty interval and the tensions
are clipped to the bounds, so the force is only approximated).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray

from ..device.spec import DeviceSpec
from ..environment.scene import Scene
from ..errors import ConfigurationError, DeviceError, KinematicsError
from .admittance import AdmittanceModel, _scalar, _vec3
from .velocity_loop import VelocityLoop

__all__ = ["AdmittanceController", "ControlOutput", "default_velocity_gain"]

#: Named feed-forward configurations; any "+"-joined set of :data:`_TERMS` is accepted too.
_FEEDFORWARD = ("none", "static", "static+inertial", "full", "reel", "platform", "both")
_TERMS = ("static", "inertial", "reel", "platform")
_ALIASES = {"none": (), "both": ("reel", "platform"), "full": ("static", "inertial", "reel")}
#: Default pretension t_ref as a fraction of t_max (see ``pretension``).
_PRETENSION_FRACTION = 0.3
#: Standard gravity [m/s^2], along -z of the base frame.
GRAVITY = 9.81
_INF = math.inf

#: Fraction of the reel-only velocity-loop pole per step used by :func:`default_velocity_gain`.
_GAIN_FRACTION = 1.0


@dataclass(slots=True)
class ControlOutput:
    """Everything one control step computed, for the device and the log.

    Attributes:
        position: Platform position p from forward kinematics, base frame [m].
        model_velocity: Admittance-model velocity xd at the end of the step, base frame [m/s].
        sensor_force: The user's force f_s, as given, base frame [N].
        gravity_force: The scene's non-contact force f_g, base frame [N].
        contact_force: The summed contact force f_c of eq. (25), base frame [N].
        total_force: f = f_s + f_g + f_c, eq. (24), base frame [N].
        in_contact: Whether any object is penetrated.
        penetration: Deepest penetration over the objects in contact [m], >= 0 (0 if none).
        desired_cable_velocities: rho_dot_d = J xd, eq. (20) [m/s], m floats.
        torques_unsaturated: tau of eq. (21) plus any feed-forward [N m], m floats.
        torques: tau after the saturation to [tau_min, tau_max], eq. (23) [N m], m floats; the
            torques to command (positive winds in).
        fk_residual: RMS of rho_i(p) - lengths_i at the returned position [m].
        fk_iterations: Gauss-Newton iterations forward kinematics took.
        feedforward_tensions: The force feed-forward's tensions t_ff [N], m floats, within
            [t_min, t_max]; empty when the static/inertial feed-forward is off.
    """

    position: tuple[float, float, float]
    model_velocity: tuple[float, float, float]
    sensor_force: tuple[float, float, float]
    gravity_force: tuple[float, float, float]
    contact_force: tuple[float, float, float]
    total_force: tuple[float, float, float]
    in_contact: bool
    penetration: float
    desired_cable_velocities: tuple[float, ...]
    torques_unsaturated: tuple[float, ...]
    torques: tuple[float, ...]
    fk_residual: float
    fk_iterations: int
    feedforward_tensions: tuple[float, ...] = ()


def default_velocity_gain(spec: DeviceSpec, dt: float) -> float:
    """The default K_p [N m s/m]: half the gain at which the reel's own loop oscillates.

    With the reel alone, the velocity error e obeys (I / radius) e_dot = -K_p e (the rotor
    inertia I seen at the cable is I / radius^2); held for dt, the error shrinks by
    1 - K_p radius dt / I per step, which needs K_p < 2 I / (radius dt) to be stable and
    K_p = I / (radius dt) to be dead-beat. The default takes half of the dead-beat gain,
    K_p = 0.5 I / (radius dt), which leaves room for the platform, the cables and one sample of
    delay: 1.5 N m s/m (75 N s/m at the cable) on the paper device at 1 kHz.
    """
    dt = _scalar("dt", dt, "s", positive=True)
    return _GAIN_FRACTION * spec.reel.rotor_inertia / (spec.reel.radius * dt)


class AdmittanceController:
    """The admittance controller of Section IV: sensor force in, motor torques out.

    Args:
        spec: The device (mechanism, reels, actuator limits, platform mass).
        scene: The virtual environment; its ``mass`` and ``damping`` are m_p and c.
        dt: Control period [s], > 0.
        velocity_gain: K_p of eq. (21) [N m s/m]; ``None`` for :func:`default_velocity_gain`.
        method: Admittance integration, ``"exact"`` or ``"semi_implicit"``.
        feedforward: ``"static"`` (the default: tensions balancing the sensor force and the
            platform's weight), ``"static+inertial"`` (plus the platform's share of the model's
            acceleration), ``"full"`` (``"static+inertial+reel"``), ``"none"`` (the paper's
            P law exactly), ``"reel"``, ``"platform"``, ``"both"`` (the least-norm inertial terms),
            or any ``"+"``-joined set of ``static``, ``inertial``, ``reel``, ``platform`` (not
            both ``inertial`` and ``platform``). See the module docstring.
        pretension: The reference tension t_ref [N] that the force feed-forward stays closest
            to, in [t_min, t_max]; ``None`` for 0.3 t_max (30 N on the paper device; at least
            t_min). Measured on the simulated paper device (2 N free push): the platform's
            largest velocity error against the model was 0.075, 0.037, 0.014, 0.006 and
            0.007 m/s for t_ref = 10, 15, 20, 30 and 52.5 N: with a low t_ref the cable with
            little null-space share sits at t_min, where the P correction saturates.
        max_torque: tau_max [N m]; ``None`` for ``spec.actuator.max_torque``.
        fk_tolerance: Forward-kinematics step threshold [m]. Gauss-Newton converges
            quadratically on these lengths: after a step s the position error is about
            s^2 / rho (1e-8 m for s = 1e-4 m), so the default 1e-4 m still gives the position to
            nanometres (far below the 7.7 um encoder count) in one iteration.
        fk_max_iterations: Forward-kinematics iteration limit.

    Raises:
        ConfigurationError: If a parameter is out of range.
    """

    def __init__(
        self,
        spec: DeviceSpec,
        scene: Scene,
        *,
        dt: float = 1e-3,
        velocity_gain: float | None = None,
        method: str = "exact",
        feedforward: str = "static",
        pretension: float | None = None,
        max_torque: float | None = None,
        fk_tolerance: float = 1e-4,
        fk_max_iterations: int = 20,
    ) -> None:
        if not isinstance(spec, DeviceSpec):
            raise ConfigurationError("spec", spec, "a DeviceSpec")
        if not isinstance(scene, Scene):
            raise ConfigurationError("scene", scene, "a Scene")
        terms = _feedforward_terms(feedforward)
        if (
            isinstance(fk_max_iterations, bool)
            or not isinstance(fk_max_iterations, int)
            or fk_max_iterations < 1
        ):
            raise ConfigurationError("fk_max_iterations", fk_max_iterations, "an integer >= 1")
        self._spec = spec
        self._scene = scene
        self._dt = _scalar("dt", dt, "s", positive=True)
        gain = default_velocity_gain(spec, self._dt) if velocity_gain is None else velocity_gain
        tau_max = spec.actuator.max_torque if max_torque is None else max_torque
        self._loop = VelocityLoop(gain, spec.min_torque, tau_max)
        self._model = AdmittanceModel(scene.mass, scene.damping, method=method)
        self._feedforward = feedforward
        self._fk_tol = _scalar("fk_tolerance", fk_tolerance, "m", positive=True)
        self._fk_max = fk_max_iterations
        mech = spec.mechanism
        self._mechanism = mech
        self._m = mech.n_cables
        b = mech.effective_anchors
        self._b_rows = tuple((float(r[0]), float(r[1]), float(r[2])) for r in b)
        self._fk = mech.fk_floats
        self._contact = scene.contact_floats
        self._model_step = self._model.step_floats
        self._gravity = scene.gravity_force
        self._kp = self._loop.gain
        self._tau_min = self._loop.min_torque
        self._tau_max = self._loop.max_torque
        self._reel_ff = "reel" in terms
        self._platform_ff = "platform" in terms
        self._static_ff = "static" in terms or "inertial" in terms
        self._weight_ff = "static" in terms
        self._inertial_ff = "inertial" in terms
        t_lo = spec.actuator.min_tension
        t_hi = self._tau_max / spec.reel.radius
        if pretension is None:
            pretension = max(_PRETENSION_FRACTION * t_hi, t_lo)
        t_ref = _scalar("pretension", pretension, "N", positive=False)
        if not t_lo <= t_ref <= t_hi:
            raise ConfigurationError(
                "pretension", pretension, f"a tension in [{t_lo:g}, {t_hi:g}] N"
            )
        self._t_ref = t_ref
        self._t_lo = t_lo
        self._t_hi = t_hi
        self._radius = spec.reel.radius
        weight = (spec.platform.mass + spec.sensor.handle_mass) * GRAVITY
        self._weight_z = -weight if self._weight_ff else 0.0
        self._static_fs = 1.0 if self._weight_ff else 0.0
        self._inertial_mass = spec.platform.mass if self._inertial_ff else 0.0
        self._fkj = mech.fk_floats_jacobian
        self._reel_ff_gain = spec.reel.rotor_inertia / spec.reel.radius
        self._platform_ff_gain = spec.reel.radius * spec.platform.mass
        self._zeros = (0.0,) * self._m
        self._free_inline = method == "exact"
        self._model._cache(self._dt)
        self._started = False
        self._x = self._y = self._z = 0.0
        self._px = self._py = self._pz = 0.0

    # ------------------------------------------------------------------ parameters and state
    @property
    def spec(self) -> DeviceSpec:
        return self._spec

    @property
    def scene(self) -> Scene:
        return self._scene

    @property
    def dt(self) -> float:
        """Control period [s]."""
        return self._dt

    @property
    def velocity_gain(self) -> float:
        """K_p [N m s/m]."""
        return self._kp

    @property
    def min_torque(self) -> float:
        """tau_min [N m]."""
        return self._tau_min

    @property
    def max_torque(self) -> float:
        """tau_max [N m]."""
        return self._tau_max

    @property
    def feedforward(self) -> str:
        """The feed-forward configuration, as given."""
        return self._feedforward

    @property
    def pretension(self) -> float:
        """The force feed-forward's reference tension t_ref [N]."""
        return self._t_ref

    @property
    def model(self) -> AdmittanceModel:
        """The admittance model (its velocity is the controller's state)."""
        return self._model

    @property
    def position(self) -> NDArray[np.float64] | None:
        """Last platform position, base frame [m], shape (3,); ``None`` before the first step."""
        return np.array([self._x, self._y, self._z]) if self._started else None

    def reset(self, position: ArrayLike, velocity: ArrayLike = (0.0, 0.0, 0.0)) -> None:
        """Start from a known platform position and model velocity.

        Args:
            position: Platform position p, base frame [m], shape (3,) (the FK warm start).
            velocity: Model velocity xd, base frame [m/s], shape (3,).

        Raises:
            ConfigurationError: If a vector is malformed.
        """
        self._x, self._y, self._z = _vec3("position", position, "m")
        self._model.reset(velocity)
        vx, vy, vz = self._model.velocity_floats
        dt = self._dt
        self._px = self._x - vx * dt
        self._py = self._y - vy * dt
        self._pz = self._z - vz * dt
        self._started = True

    # ------------------------------------------------------------------ the control step
    def step(
        self,
        lengths: Sequence[float],
        cable_velocities: Sequence[float],
        sensor_force: Sequence[float],
    ) -> ControlOutput:
        """One control period: encoder lengths and sensor force in, torques out.

        Args:
            lengths: Encoder cable lengths rho [m], m floats.
            cable_velocities: Measured rho_dot [m/s], m floats, positive paying out.
            sensor_force: The user's force f_s on the handle, base frame [N], 3 floats.

        Returns:
            The :class:`ControlOutput` of this step; command its ``torques``.

        Raises:
            DeviceError: If the inputs have the wrong length or the force is not finite.
            KinematicsError: If forward kinematics fails (non-finite or inconsistent lengths).
            In both cases the controller's state is unchanged.
        """
        m = self._m
        if len(lengths) != m or len(cable_velocities) != m:
            raise DeviceError(
                f"controller step: expected {m} cable lengths and velocities, got "
                f"{len(lengths)} and {len(cable_velocities)}"
            )
        fsx, fsy, fsz = sensor_force
        if not abs(fsx) + abs(fsy) + abs(fsz) < _INF:
            raise DeviceError(
                f"controller step: sensor force {tuple(sensor_force)!r} [N] is not finite"
            )
        dt = self._dt
        model = self._model
        vx0 = model._vx
        vy0 = model._vy
        vz0 = model._vz
        if self._started:
            # Warm start: the last position extrapolated by the last FK motion (second order
            # accurate, a few um at 1 kHz, so one Gauss-Newton step usually converges).
            x = self._x
            y = self._y
            z = self._z
            x, y, z = x + x - self._px, y + y - self._py, z + z - self._pz
        else:
            x, y, z = self._cold_start(lengths)
            self._x, self._y, self._z = x, y, z
        # 1. forward kinematics, warm-started; it returns the rows u_i of J (eq. 4) and
        # (J^T J)^-1 it used, one Gauss-Newton step (~ um) before the answer.
        x, y, z, rms, iterations, converged, units, inv = self._fkj(
            lengths, x, y, z, self._fk_tol, self._fk_max
        )
        if not converged:
            raise KinematicsError(
                f"controller step: forward kinematics failed for lengths {list(lengths)!r} [m] "
                f"(RMS residual {rms:.3e} m after {iterations} iterations)",
                lengths=list(lengths),
                residual=rms,
            )
        # 2. environment, eq. (24)-(26)
        fcx, fcy, fcz, sxx, sxy, sxz, syy, syz, szz, depth, count = self._contact(x, y, z)
        gravity = self._gravity
        fx = fsx + gravity[0] + fcx
        fy = fsy + gravity[1] + fcy
        fz = fsz + gravity[2] + fcz
        # 3. admittance, eq. (19)
        if count == 0 and self._free_inline:
            # Free space, exact: v + phi(c/m)/m (f - c v), inlined (the model's own fast path).
            k = model._free_gain
            c = model._c
            vx = vx0 + k * (fx - c * vx0)
            vy = vy0 + k * (fy - c * vy0)
            vz = vz0 + k * (fz - c * vz0)
            model._vx = vx
            model._vy = vy
            model._vz = vz
        else:
            vx, vy, vz = self._model_step(fx, fy, fz, dt, sxx, sxy, sxz, syy, syz, szz, count)
        # 4.-6. rho_dot_d = J xd (eq. 20), tau = r t_ff + K_p (rho_dot - rho_dot_d) (eq. 21),
        # saturated to [tau_min, tau_max] (eq. 23)
        kp = self._kp
        desired = [ux * vx + uy * vy + uz * vz for ux, uy, uz in units]
        if self._static_ff:
            tensions = self._static_tensions(
                units, inv, fsx, fsy, fsz, (vx - vx0) / dt, (vy - vy0) / dt, (vz - vz0) / dt
            )
            r = self._radius
            raw = [
                r * t + kp * (rd - d)
                for t, rd, d in zip(tensions, cable_velocities, desired)  # noqa: B905
            ]
        else:
            tensions = ()
            raw = [kp * (rd - d) for rd, d in zip(cable_velocities, desired)]  # noqa: B905
        if self._reel_ff or self._platform_ff:
            ff = self._feedforward_torques(x, y, z, vx, vy, vz, vx0, vy0, vz0)
            raw = [t + f for t, f in zip(raw, ff, strict=True)]
        lo = self._tau_min
        hi = self._tau_max
        self._px = self._x
        self._py = self._y
        self._pz = self._z
        self._x = x
        self._y = y
        self._z = z
        self._started = True
        return ControlOutput(
            (x, y, z),
            (vx, vy, vz),
            (fsx, fsy, fsz),
            gravity,
            (fcx, fcy, fcz),
            (fx, fy, fz),
            count > 0,
            depth,
            tuple(desired),
            tuple(raw),
            tuple([(hi if t > hi else t) if t > lo else lo for t in raw]),  # NaN -> lo
            rms,
            iterations,
            tensions,
        )

    def _static_tensions(self, units, inv, fsx, fsy, fsz, ax, ay, az) -> tuple[float, ...]:
        """Tensions t_ff [N] with J^T t_ff = h, closest to t_ref 1 within the bounds (module doc).

        ``units`` are the rows of J, ``inv`` the entries of (J^T J)^-1, (ax, ay, az) the model's
        acceleration [m/s^2], base frame.
        """
        t_ref = self._t_ref
        k = self._static_fs
        mass = self._inertial_mass
        sx = sy = sz = 0.0
        for ux, uy, uz in units:
            sx += ux
            sy += uy
            sz += uz
        # h - t_ref J^T 1, with h = f_s + M g - m a
        hx = k * fsx - mass * ax
        hy = k * fsy - mass * ay
        hz = k * fsz + self._weight_z - mass * az
        qx = hx - t_ref * sx
        qy = hy - t_ref * sy
        qz = hz - t_ref * sz
        c11, c12, c13, c22, c23, c33 = inv
        yx = c11 * qx + c12 * qy + c13 * qz
        yy = c12 * qx + c22 * qy + c23 * qz
        yz = c13 * qx + c23 * qy + c33 * qz
        t = tuple([t_ref + ux * yx + uy * yy + uz * yz for ux, uy, uz in units])
        lo = self._t_lo
        hi = self._t_hi
        if min(t) >= lo and max(t) <= hi:
            return t
        # A bound is active: clip lambda of t_p + lambda d to the interval the bounds allow.
        px = c11 * hx + c12 * hy + c13 * hz
        py = c12 * hx + c22 * hy + c23 * hz
        pz = c13 * hx + c23 * hy + c33 * hz
        wx = c11 * sx + c12 * sy + c13 * sz
        wy = c12 * sx + c22 * sy + c23 * sz
        wz = c13 * sx + c23 * sy + c33 * sz
        lam_lo = -_INF
        lam_hi = _INF
        pairs = []
        for ux, uy, uz in units:
            tp = ux * px + uy * py + uz * pz
            d = 1.0 - (ux * wx + uy * wy + uz * wz)
            pairs.append((tp, d))
            if d > 1e-12:
                lam_lo = max(lam_lo, (lo - tp) / d)
                lam_hi = min(lam_hi, (hi - tp) / d)
            elif d < -1e-12:
                lam_lo = max(lam_lo, (hi - tp) / d)
                lam_hi = min(lam_hi, (lo - tp) / d)
        if lam_lo <= lam_hi:
            lam = min(max(t_ref, lam_lo), lam_hi)
        elif math.isfinite(lam_lo + lam_hi):
            lam = 0.5 * (lam_lo + lam_hi)  # infeasible: split the violation
        else:
            lam = t_ref
        return tuple([min(max(tp + lam * d, lo), hi) for tp, d in pairs])

    def feedforward_tensions(
        self,
        position: ArrayLike,
        sensor_force: ArrayLike,
        acceleration: ArrayLike = (0.0, 0.0, 0.0),
    ) -> NDArray[np.float64]:
        """The force feed-forward's tensions t_ff [N], shape (m,), as the step computes them.

        Args:
            position: Platform position p, base frame [m], shape (3,).
            sensor_force: The user's force f_s on the handle, base frame [N], shape (3,).
            acceleration: The model's acceleration a, base frame [m/s^2], shape (3,) (used with
                the ``inertial`` term).

        Raises:
            ConfigurationError: If the static/inertial feed-forward is off or a vector is bad.
            KinematicsError: If p lies on an effective anchor.
        """
        if not self._static_ff:
            raise ConfigurationError(
                "feedforward", self._feedforward, "a configuration with 'static' or 'inertial'"
            )
        x, y, z = _vec3("position", position, "m")
        fx, fy, fz = _vec3("sensor_force", sensor_force, "N")
        ax, ay, az = _vec3("acceleration", acceleration, "m/s^2")
        jac = self._mechanism.jacobian((x, y, z))
        inv_mat = np.linalg.inv(jac.T @ jac)
        inv = tuple(float(inv_mat[i, j]) for i, j in ((0, 0), (0, 1), (0, 2), (1, 1), (1, 2),
                                                      (2, 2)))
        units = [tuple(float(v) for v in row) for row in jac]
        return np.array(self._static_tensions(units, inv, fx, fy, fz, ax, ay, az))

    def feedforward_torques(
        self, position: ArrayLike, velocity: ArrayLike, acceleration: ArrayLike
    ) -> NDArray[np.float64]:
        """The inertial feed-forward tau_ff [N m], shape (m,), for the selected terms.

        Args:
            position: Platform position p, base frame [m], shape (3,).
            velocity: Desired platform velocity v, base frame [m/s], shape (3,).
            acceleration: Desired platform acceleration a, base frame [m/s^2], shape (3,).
        """
        x, y, z = _vec3("position", position, "m")
        vx, vy, vz = _vec3("velocity", velocity, "m/s")
        ax, ay, az = _vec3("acceleration", acceleration, "m/s^2")
        dt = self._dt
        return np.array(
            self._feedforward_torques(x, y, z, vx, vy, vz, vx - ax * dt, vy - ay * dt, vz - az * dt)
        )

    def _feedforward_torques(self, x, y, z, vx, vy, vz, vx0, vy0, vz0) -> list[float]:
        inv_dt = 1.0 / self._dt
        ax = (vx - vx0) * inv_dt
        ay = (vy - vy0) * inv_dt
        az = (vz - vz0) * inv_dt
        vv = vx * vx + vy * vy + vz * vz
        rows = []
        for bx, by, bz in self._b_rows:
            dx = x - bx
            dy = y - by
            dz = z - bz
            rho = math.sqrt(dx * dx + dy * dy + dz * dz)
            rows.append((dx / rho, dy / rho, dz / rho, rho))
        out = [0.0] * len(rows)
        if self._reel_ff:
            k = self._reel_ff_gain
            for i, (ux, uy, uz, rho) in enumerate(rows):
                uv = ux * vx + uy * vy + uz * vz
                rho_ddot = ux * ax + uy * ay + uz * az + (vv - uv * uv) / rho
                out[i] -= k * rho_ddot  # tau_ff = -(I / radius) rho_ddot_d
        if self._platform_ff:
            # s = (J^T J)^-1 a by the adjugate, then tau_ff = -radius m J s
            a11 = a12 = a13 = a22 = a23 = a33 = 0.0
            for ux, uy, uz, _ in rows:
                a11 += ux * ux
                a12 += ux * uy
                a13 += ux * uz
                a22 += uy * uy
                a23 += uy * uz
                a33 += uz * uz
            c11 = a22 * a33 - a23 * a23
            c12 = a13 * a23 - a12 * a33
            c13 = a12 * a23 - a13 * a22
            c22 = a11 * a33 - a13 * a13
            c23 = a12 * a13 - a11 * a23
            c33 = a11 * a22 - a12 * a12
            inv = 1.0 / (a11 * c11 + a12 * c12 + a13 * c13)
            sx = (c11 * ax + c12 * ay + c13 * az) * inv
            sy = (c12 * ax + c22 * ay + c23 * az) * inv
            sz = (c13 * ax + c23 * ay + c33 * az) * inv
            k = self._platform_ff_gain
            for i, (ux, uy, uz, _) in enumerate(rows):
                out[i] -= k * (ux * sx + uy * sy + uz * sz)
        return out

    def _cold_start(self, lengths: Sequence[float]) -> tuple[float, float, float]:
        values = [float(v) for v in lengths]
        if not all(math.isfinite(v) for v in values):
            raise KinematicsError(
                f"controller step: cable lengths {values!r} [m] are not finite", lengths=values
            )
        p = self._mechanism.initial_position(values)
        return float(p[0]), float(p[1]), float(p[2])


def _feedforward_terms(feedforward) -> frozenset[str]:
    """The set of feed-forward terms of a configuration name, or a ConfigurationError."""
    expected = (
        f"one of {list(_FEEDFORWARD)} or a '+'-joined set of {list(_TERMS)} (not both "
        "'inertial' and 'platform')"
    )
    if not isinstance(feedforward, str):
        raise ConfigurationError("feedforward", feedforward, expected)
    terms: set[str] = set()
    for part in feedforward.split("+"):
        part = part.strip()
        if part in _ALIASES:
            terms.update(_ALIASES[part])
        elif part in _TERMS:
            terms.add(part)
        else:
            raise ConfigurationError("feedforward", feedforward, expected)
    if {"inertial", "platform"} <= terms:
        raise ConfigurationError("feedforward", feedforward, expected)
    return frozenset(terms)
