"""One control step of the haptic device (Section IV, Fig. 5): the object the runtime calls.

Per step, in one call of the kernel :func:`._kernels.control_step` (compiled by numba when it is
installed, the ``fast`` extra; the same function in plain Python otherwise), on preallocated
float buffers; :meth:`AdmittanceController.step` checks the inputs, calls it once and builds the
:class:`ControlOutput` (:meth:`ControlOutput.from_buffer`, the kernel's named offsets). With numba,
after the first step, the step takes a lean path (:mod:`._step_path`): the inputs are packed into
one preallocated buffer by one ``struct.pack_into`` (which also checks that they are numbers and
converts them as ``float()`` does), one kernel call on one array (every buffer of the step a
view of it, the model's velocity too) checks their finiteness and steps, and one
``unpack_from`` reads the outputs back; anything it declines (a wrong count, a
non-number, a non-finite rate or force, a scene with shapes of its own) takes the checked path,
which raises the same errors as before. Both give the same floats
(``tests/test_step_fastpath.py``).

1. forward kinematics from the encoder lengths, warm-started at the last position advanced by the
   model velocity over dt (Gauss-Newton as ``Mechanism.fk_floats_jacobian``);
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

Both terms are added before the saturation, so the torque limits still hold. In a contact
stiffer than K_c = w^2 m_p (:data:`INERTIAL_CONTACT_RATE`) they follow only the share
w^2 m_p / K_c of the model's acceleration (:func:`._kernels.inertial_share`): beyond it the
feed-forward, a spring on the drums driven by their own encoders, rang in a limit cycle.

The default is ``"full"`` (``"static+inertial+reel"``) with the tracking floor: chosen from the
measurements in ``docs/transparency.md`` ("Defaults"): a bouncing ball within 5 % of the ideal
one, every cable taut in the demo and the Fig. 7 tour, the Z-width strike stable.

Force feed-forward (``"static"``, ``"static+inertial"``, ``"full"``, the default). The paper's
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

import functools
import itertools
import math
import struct
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from .._jit import HAVE_NUMBA, direct_entry, float_buffer
from ..device.spec import DeviceSpec
from ..environment._world import world_contact as _world_contact
from ..environment.scene import Scene, _add_contacts
from ..errors import ConfigurationError, DeviceError, KinematicsError
from . import _kernels as K
from ._kernels import control_step as _control_step
from ._kernels import finish_stage as _finish_stage
from ._kernels import fk_stage as _fk_stage
from ._kernels import inertial_feedforward as _inertial_feedforward
from ._kernels import static_tensions as _static_tensions
from ._step_path import HEADER, buffer_bounds, input_offsets, input_size, packed_size
from ._step_path import packed_step as _packed_step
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
#: The upper triangle of a symmetric 3x3 matrix: (xx, xy, xz, yy, yz, zz).
_UPPER = ((0, 0), (0, 1), (0, 2), (1, 1), (1, 2), (2, 2))
#: Element types passed to the step kernel as they are.
_FLOATS = frozenset((float, np.float64))
_OK = K.OK
_FK_FAILED = K.FK_FAILED
_O_COUNT = K.O_COUNT
_O_DEPTH = K.O_DEPTH
_O_RMS = K.O_RMS
_O_ITER = K.O_ITER

#: Default cut-off of each stage of the stretch compensation's tension low-pass [Hz]. With the
#: default two stages (:data:`STRETCH_FILTER_ORDER`), 5 Hz is the fastest measured at which every
#: Z-width strike of 20-200 kN/m (c_w 20-100 N s/m) stays passive and still on both plants, and
#: the press settles within its holds (felt 0.93 of 100 kN/m); 6-7 Hz leaves 60-160 um
#: oscillations after a strike, and one stage at 10 Hz gives 0.1-2 J back
#: (docs/transparency.md, "Two stages").
STRETCH_FILTER_HZ = 5.0
#: Default number of first-order stages of that low-pass (:mod:`._observer_kernels`).
STRETCH_FILTER_ORDER = 2
#: Default damping ratio of the two-stage filter (``stretch_filter_damping``; 1: the critically
#: damped cascade of two equal stages).
STRETCH_FILTER_DAMPING = 1.0
#: Cut-off [Hz] of the first-order low-pass of the two-stage filter's no-force share (the
#: weight and the pretension's distribution at the measured pose), which the user's force does
#: not drive.
STRETCH_POSE_FILTER_HZ = 10.0
#: Default EA_c / EA of the stretch compensation: compensating with EA scaled up by this safety
#: factor under-compensates slightly, the safe side (over-compensation is non-passive).
STRETCH_EA_MARGIN = 1.02

#: The tracking floor's gain, in units of K_p (see ``tracking_floor``).
FLOOR_GAIN = 3.0

#: Share of the structure's compliance that the tracking floor adds to the platform velocity
#: it tracks (:func:`._kernels.compliance_rate`). Measured on the paper device (lumped plant,
#: ``docs/transparency.md``, "Defaults"): 1.0 keeps every cable taut but makes the Z-width
#: strike active (the drums, raised with the hand's force, pull the platform along: negative
#: damping), 0.7 makes it active at 100-200 kN/m, 0.3 leaves the demo at 1.35 N; 0.55 keeps
#: the demo at 3.5-4.5 N over five noise seeds and the strike passive.
FLOOR_COMPLIANCE_SHARE = 0.55
#: The same share with the stretch compensation on. With the round-2 filter (one stage at
#: 10 Hz) 0.25 was best (0.5 counted the stretch twice: a false ``encoder_frozen`` stopped the
#: demo). The default filter's two 5 Hz stages show forward kinematics little of a contact
#: onset's stretch, so the floor needs the uncompensated share again: measured (lumped, seed 0)
#: 0.25 leaves the demo at 0.46 N, 0.4 at 1.88 N, 0.55 at 3.4 N with the bounce within 2.8 %.
FLOOR_COMPLIANCE_SHARE_COMPENSATED = 0.55

#: w^2 [1/s^2] of the inertial feed-forward's contact limit (:func:`._kernels.inertial_share`):
#: in a contact stiffer than K_c = w^2 m_p it follows only w^2 m_p / K_c of the model's
#: acceleration.
INERTIAL_CONTACT_RATE = 2.0e5

#: Dead band of the tracking floor's compliance term (:func:`._kernels.compliance_rate`), in
#: units of the sensor's noise (``sensor.noise_std``, per axis): the user's force changes by
#: less than this in one period are ignored. The difference of two samples has the noise
#: sqrt(2) sigma per axis; its norm exceeds 6 sigma = 4.2 sqrt(2) sigma once in about 1000
#: periods (chi-square, 3 degrees of freedom), so noise alone almost never raises the floor.
FLOOR_FORCE_BAND = 6.0

#: Dead band on the user's force in the stretch compensation's tension estimate [N]: its
#: magnitude is shrunk by this much (the stretch of 2 N is 0.08 mm on the paper device; the
#: change between two presses, the felt stiffness, is untouched), so that the handle's
#: unmodelled inertia and the sensor noise do not move the platform in free flight.
STRETCH_DEAD_BAND = 2.0

#: Fraction of the reel-only velocity-loop pole per step used by :func:`default_velocity_gain`.
_GAIN_FRACTION = 1.0


@dataclass(slots=True)
class ControlOutput:
    """Everything one control step computed, for the device and the log.

    Attributes:
        position: Platform position p from forward kinematics, base frame [m].
        model_velocity: Admittance-model velocity xd at the end of the step, base frame [m/s].
        sensor_force: The user's force f_s, as given (as floats), base frame [N].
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

    @classmethod
    def from_buffer(
        cls,
        values: Sequence[float],
        n_cables: int,
        sensor_force: Sequence[float],
        gravity_force: tuple[float, float, float],
        *,
        tensions: bool = True,
    ) -> ControlOutput:
        """The output of a step from the step kernel's ``out`` buffer
        (:func:`._kernels.control_step`), read at its named offsets ``O_*``.

        Args:
            values: The buffer's floats (a tuple is used as it is, anything else is copied into
                one); entries after the kernel's block are ignored.
            n_cables: m.
            sensor_force: f_s as given to the step, base frame [N], 3 floats.
            gravity_force: The scene's f_g, base frame [N].
            tensions: Whether the force feed-forward's tensions block is filled (else
                ``feedforward_tensions`` is empty).
        """
        v = values if type(values) is tuple else tuple(values)
        return _from_values(v, output_slices(n_cables, tensions), tuple(sensor_force),
                            gravity_force)


@functools.lru_cache(maxsize=64)
def output_slices(n_cables: int, tensions: bool = True) -> tuple[slice, ...]:
    """The slices of the step kernel's ``out`` buffer, by its named offsets ``O_*``: the position,
    the model velocity, the contact force, the total force, then the m-float blocks of the
    desired cable velocities, the unsaturated torques, the torques and the feed-forward
    tensions (empty when ``tensions`` is false)."""
    m = n_cables
    c = K.O_CABLES
    return (
        slice(K.O_POS, K.O_POS + 3),
        slice(K.O_VEL, K.O_VEL + 3),
        slice(K.O_CONTACT, K.O_CONTACT + 3),
        slice(K.O_FORCE, K.O_FORCE + 3),
        slice(c, c + m),
        slice(c + m, c + 2 * m),
        slice(c + 2 * m, c + 3 * m),
        slice(c + 3 * m, c + 4 * m) if tensions else slice(0, 0),
    )


def _from_values(v: tuple[float, ...], slices: tuple[slice, ...], sensor_force: tuple,
                 gravity_force: tuple) -> ControlOutput:
    """:meth:`ControlOutput.from_buffer` on a tuple and its :func:`output_slices`."""
    pos, vel, contact, total, desired, raw, torques, tensions = slices
    return ControlOutput(
        v[pos], v[vel], sensor_force, gravity_force, v[contact], v[total],
        v[_O_COUNT] > 0.0, v[_O_DEPTH], v[desired], v[raw], v[torques], v[_O_RMS],
        int(v[_O_ITER]), v[tensions],
    )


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
        feedforward: ``"full"`` (the default: ``"static+inertial+reel"``), ``"static"``
            (tensions balancing the sensor force and the platform's weight),
            ``"static+inertial"`` (plus the platform's share of the model's acceleration),
            ``"none"`` (the paper's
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
        stretch_compensation: Correct the encoder lengths for the cables' stretch before forward
            kinematics (``docs/transparency.md``): each cable's tension is estimated from the
            user's force and the platform's weight (the force feed-forward's distribution),
            low-passed at ``stretch_filter_hz``, and its length is scaled by 1 + t / EA_c from
            the free length the encoders imply (their initialisation at ``initial_tensions``).
            Needs the ``static`` feed-forward and ``spec.initial_lengths``; ``None`` turns it on
            wherever it can run. Off by default: with the default filter (two stages at 5 Hz)
            walls are felt as stiff as asked (0.92 of 100 kN/m instead of 0.19) and the
            Z-width strikes at 20-200 kN/m, c_w 20-100 stay passive (with
            ``stretch_lag_damping`` also a 2 kg model on an undamped 20 kN/m wall), but a
            free push drifts more, a fast force reversal leaves forward kinematics over 1 mm
            off, and an EA 30 % low makes stiff walls yield (docs/transparency.md, "Round 4").
        stretch_filter_hz: Cut-off of each stage of the tension estimate's low-pass [Hz].
        stretch_ea: EA_c [N] the compensation uses; ``None`` for ``spec.cable_stiffness_ea``
            times :data:`STRETCH_EA_MARGIN`. Under-estimating EA over-compensates, which is not
            passive (see ``docs/transparency.md``); identify it with ``cablehaptics identify``.
        initial_tensions: The cable tensions [N], m floats, when the encoders were initialised at
            the pose of ``spec.initial_lengths``; ``None`` for the least-total tensions >=
            ``actuator.min_tension`` that hold the platform's weight there
            (:func:`~cablehaptics.kinematics.holding_tensions`, what a simulated device holds).
        tracking_floor: Raise a cable's torque floor when its drum winds slower than the
            platform (as forward kinematics sees it, plus :data:`FLOOR_COMPLIANCE_SHARE` of the
            structure's compliance times the rate of the user's force: the stretch the encoders
            miss) approaches its anchor, by :data:`FLOOR_GAIN` K_p times the difference, so
            that a cable the hand shortens faster than the model (contact onsets) stays taut
            instead of going slack
            (:func:`._kernels.torque_floor`); ``False`` is the paper's fixed floor tau_min;
            ``None`` (the default) turns it on with the ``static`` feed-forward, so that
            ``feedforward="none"`` is the paper's law exactly.
        stretch_guard: With the compensation, cut every update of the tension estimate that
            would take more energy from the device than its passivity observer
            (:attr:`observed_energy`) finds there, less what a passive wall may give back
            (:func:`._kernels.stretch_update`). It cuts the energy a striking hand gets back
            many times over and leaves the static felt stiffness as it is, but the estimate can
            stall where no energy flows (force reversals), so it is off by default; the
            measurements are in docs/transparency.md. With two filter stages it scales the
            second stage's step.
        stretch_guard_tolerance: Energy [J] the guard lets the compensation take beyond the
            observed budget.
        stretch_filter_order: The tension estimate's low-pass: 1 (one first-order stage at
            ``stretch_filter_hz``) or 2 (two such stages in cascade, critically damped; far
            less gain at the hand-on-wall and platform-on-cable modes for the same settling
            time; ``control._observer_kernels``, docs/transparency.md).
        stretch_filter_damping: With two stages, their damping ratio zeta in (0, 1]: 1 (the
            default) is the critically damped cascade; below 1 the user's share goes through
            the second-order low-pass of natural frequency ``stretch_filter_hz`` and damping
            zeta (the same attenuation far above it, a lag 2 zeta / w_n instead of 2 / w_n).
            Measured (docs/transparency.md): 0.5 cuts forward kinematics' error in a 20 N force
            reversal from 1.15 to 0.90 mm, but the bounce's apexes fall 7-11 % below the ideal
            ball, so the default stays 1.
        stretch_lag_damping: With the compensation, give a contact the damping that the tension
            filter's lag takes from it (:func:`._kernels.lag_damping`: K_w^2 C_n |Im H| / w at
            the contact's frequency w = sqrt(K_w / m_p), scaled by the user's share of the
            wall's force), added to the contact force along its normal. It is what keeps a
            2 kg model on an undamped 20 kN/m wall from ringing in a limit cycle (7 N s/m
            there; under 0.5 N s/m in every cell with m_p = 0.5 kg).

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
        feedforward: str = "full",
        pretension: float | None = None,
        max_torque: float | None = None,
        fk_tolerance: float = 1e-4,
        fk_max_iterations: int = 20,
        stretch_compensation: bool | None = False,
        stretch_filter_hz: float = STRETCH_FILTER_HZ,
        stretch_ea: float | None = None,
        initial_tensions: Sequence[float] | None = None,
        tracking_floor: bool | None = None,
        stretch_guard: bool = False,
        stretch_guard_tolerance: float = 0.005,
        stretch_filter_order: int = STRETCH_FILTER_ORDER,
        stretch_filter_damping: float = STRETCH_FILTER_DAMPING,
        stretch_lag_damping: bool = True,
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
        self._gravity = scene.gravity_force
        self._static_ff = "static" in terms or "inertial" in terms
        t_lo = spec.actuator.min_tension
        t_hi = self._loop.max_torque / spec.reel.radius
        if pretension is None:
            pretension = max(_PRETENSION_FRACTION * t_hi, t_lo)
        t_ref = _scalar("pretension", pretension, "N", positive=False)
        if not t_lo <= t_ref <= t_hi:
            raise ConfigurationError(
                "pretension", pretension, f"a tension in [{t_lo:g}, {t_hi:g}] N"
            )
        self._t_ref = t_ref
        m = self._m
        stretch = self._stretch_parameters(
            "static" in terms, stretch_compensation, stretch_filter_hz, stretch_ea,
            initial_tensions,
        )
        if tracking_floor is None:
            tracking_floor = "static" in terms
        if not isinstance(tracking_floor, bool):
            raise ConfigurationError("tracking_floor", tracking_floor, "True, False or None")
        self._tracking_floor = tracking_floor
        stretch[3:3] = [2.0 if tracking_floor else 0.0,
                        FLOOR_GAIN]
        stretch += self._guard_parameters(stretch_guard, stretch_guard_tolerance)
        stretch.append(float(self._filter_order(stretch_filter_order)))
        stretch.append(-math.expm1(-2.0 * math.pi * STRETCH_POSE_FILTER_HZ * self._dt))
        stretch += self._damping_parameters(stretch_filter_damping)
        if not isinstance(stretch_lag_damping, bool):
            raise ConfigurationError("stretch_lag_damping", stretch_lag_damping, "True or False")
        self._stretch_lag_damping = stretch_lag_damping
        stretch += [1.0 if stretch_lag_damping else 0.0,
                    1.0 / (2.0 * math.pi * self._stretch_hz), self._stretch_zeta]
        # The stretch block (and its guard) from T0, the floor's block the last FF_PARAMS.
        self._prm = float_buffer(self._parameters(terms, t_lo, t_hi) + stretch
                                 + self._floor_parameters(tracking_floor))
        # The controller's own copy: the world step keeps the proxy and moving objects in it.
        self._scene_data = _copy(scene.packed)
        self._state = float_buffer(
            [0.0] * (K.S_UNITS + 6 * m + 1 + K.GUARD_SIZE + 4 * m + K.FF_STATE)
        )
        self._reset_stretch()
        self._out = float_buffer([0.0] * (K.O_CABLES + 4 * m))
        self._snapshot = self._out.tolist if HAVE_NUMBA else self._out.copy
        self._others = scene.has_other_shapes
        self._coerce = False
        self._started = False
        self._setup_step_path()

    def _setup_step_path(self) -> None:
        """The lean step path's buffers (:mod:`._step_path`): one float64 array holding the
        kernel's ``out`` block, the packed inputs, the model velocity, ``prm``, the state and
        the world, so that the kernel takes one argument and one ``unpack_from`` reads the
        outputs and the sensor force after them as floats. ``_out``, ``_prm``, ``_state`` and
        ``_scene_data`` become views of their blocks (changed in place from then on, never
        rebound: ``reset`` copies the scene into its block), and the model keeps its velocity
        in its slot (:attr:`AdmittanceModel.velocity_buffer`).

        The lean step keeps references to the whole array, its kernel's compiled entry for it
        (:func:`cablehaptics._jit.direct_entry`: no dispatch per call) and ``_gravity``, which are
        bound once here."""
        m = self._m
        self._lean = None
        if not HAVE_NUMBA or self._others:
            return
        blocks = (self._out, None, self._prm, self._state, self._scene_data)
        sizes = [input_size(m) if b is None else len(b) for b in blocks]
        bounds = buffer_bounds(sizes[0], m, *sizes[2:])
        whole = np.zeros(bounds[-1])
        whole[:HEADER] = bounds
        views = [whole[lo:hi] for lo, hi in itertools.pairwise(bounds)]
        for view, block in zip(views, blocks, strict=True):
            if block is not None:
                view[:] = block
        self._out, inp, self._prm, self._state, self._scene_data = views
        self._snapshot = self._out.tolist
        _f, _l, _r, vel = input_offsets(m)
        model = self._model
        self._model = AdmittanceModel(
            model.mass, model.damping, method=model.method, velocity=model.velocity_floats,
            velocity_buffer=inp[vel : vel + 3],
        )
        n_out = sizes[0]
        # everything the lean step reads, in one tuple (one attribute load); the outputs are
        # read back up to the sensor force that follows them
        self._lean = (
            whole,
            direct_entry(_packed_step, whole),
            8 * bounds[1],
            struct.Struct(f"{packed_size(m)}d").pack_into,
            struct.Struct(f"{n_out + 3}d").unpack_from,
            8 * bounds[0],
            slice(n_out, n_out + 3),
            output_slices(m, self._static_ff),
            self._gravity,
        )

    def _parameters(self, terms: frozenset[str], t_lo: float, t_hi: float) -> list[float]:
        """The kernels' parameter buffer (indices ``P_*`` of :mod:`._kernels`)."""
        spec = self._spec
        model = self._model
        prm = [0.0] * (K.P_ANCHORS + 3 * self._m)
        prm[K.P_M] = self._m
        prm[K.P_DT] = self._dt
        prm[K.P_KP] = self._loop.gain
        prm[K.P_TAU_MIN] = self._loop.min_torque
        prm[K.P_TAU_MAX] = self._loop.max_torque
        prm[K.P_MASS] = model.mass
        prm[K.P_C] = model.damping
        prm[K.P_PHI_FREE], prm[K.P_FREE_GAIN] = model.free_space_coefficients(self._dt)
        prm[K.P_EXACT] = 1.0 if model.method == "exact" else 0.0
        prm[K.P_GRAVITY : K.P_GRAVITY + 3] = self._gravity
        prm[K.P_STATIC] = 1.0 if self._static_ff else 0.0
        prm[K.P_T_REF] = self._t_ref
        prm[K.P_T_LO] = t_lo
        prm[K.P_T_HI] = t_hi
        prm[K.P_RADIUS] = spec.reel.radius
        weight = (spec.platform.mass + spec.sensor.handle_mass) * GRAVITY
        prm[K.P_WEIGHT_Z] = -weight if "static" in terms else 0.0
        prm[K.P_STATIC_FS] = 1.0 if "static" in terms else 0.0
        prm[K.P_INERTIAL_MASS] = spec.platform.mass if "inertial" in terms else 0.0
        prm[K.P_REEL] = 1.0 if "reel" in terms else 0.0
        prm[K.P_REEL_GAIN] = spec.reel.rotor_inertia / spec.reel.radius
        prm[K.P_PLATFORM] = 1.0 if "platform" in terms else 0.0
        prm[K.P_PLATFORM_GAIN] = spec.reel.radius * spec.platform.mass
        prm[K.P_FK_TOL] = self._fk_tol
        prm[K.P_FK_MAX] = self._fk_max
        prm[K.P_OBJECTS] = len(self._scene.objects)
        prm[K.P_ANCHORS :] = [float(v) for v in self._mechanism.effective_anchors.ravel()]
        return prm

    def _floor_parameters(self, on: bool) -> list[float]:
        """The tracking floor's compliance term, the last floats of ``prm``
        (:func:`._kernels.ffwd_base`, :func:`._kernels.compliance_rate`); a smaller share with
        the stretch compensation, whose corrected lengths already show forward kinematics the
        low-passed stretch (:data:`FLOOR_COMPLIANCE_SHARE_COMPENSATED`)."""
        spec = self._spec
        share = FLOOR_COMPLIANCE_SHARE_COMPENSATED if self._stretch else FLOOR_COMPLIANCE_SHARE
        out = [share if on else 0.0, spec.cable_stiffness_ea,
               spec.sensor.handle_mass,
               FLOOR_FORCE_BAND * spec.sensor.noise_std,
               INERTIAL_CONTACT_RATE]
        assert len(out) == K.FF_PARAMS
        return out

    def _stretch_parameters(self, static, enabled, filter_hz, ea, initial) -> list[float]:
        """The stretch compensation's ``prm`` tail (:func:`._kernels.stretch_base`)."""
        spec = self._spec
        m = self._m
        rho0 = spec.initial_lengths
        if enabled is None:  # the default: on wherever it can run
            enabled = bool(static) and rho0 is not None
        if not isinstance(enabled, bool):
            raise ConfigurationError("stretch_compensation", enabled, "True, False or None")
        elif enabled and not static:
            raise ConfigurationError(
                "stretch_compensation", enabled,
                "False with a feed-forward without 'static' (its tension estimate is t_ff)",
            )
        elif enabled and rho0 is None:
            raise ConfigurationError(
                "stretch_compensation", enabled,
                "False for a spec without initial_lengths (the encoder initialisation pose)",
            )
        hz = _scalar("stretch_filter_hz", filter_hz, "Hz", positive=True)
        ea_c = spec.cable_stiffness_ea * STRETCH_EA_MARGIN if ea is None else ea
        ea_c = _scalar("stretch_ea", ea_c, "N", positive=True)
        self._stretch = bool(enabled)
        self._stretch_ea = ea_c
        self._stretch_hz = hz
        t0 = [0.0] * m
        offsets = [0.0] * m
        if enabled:
            if initial is None:
                from ..kinematics.stiffness import holding_tensions

                weight = (spec.platform.mass + spec.sensor.handle_mass) * GRAVITY
                t0 = [float(v) for v in holding_tensions(
                    self._mechanism, spec.home_position(), (0.0, 0.0, -weight),
                    spec.actuator.min_tension,
                )]
            else:
                t0 = [float(v) for v in initial]
                if len(t0) != m or not all(math.isfinite(v) and v >= 0.0 for v in t0):
                    raise ConfigurationError(
                        "initial_tensions", initial, f"{m} finite tensions >= 0 [N]"
                    )
            offsets = [float(r) * t / (ea_c + t) for r, t in zip(rho0, t0, strict=True)]
        self._t0 = t0
        alpha = -math.expm1(-2.0 * math.pi * hz * self._dt)
        return [1.0 if enabled else 0.0, 1.0 / ea_c, alpha, *offsets, spec.sensor.handle_mass,
                STRETCH_DEAD_BAND]

    def _guard_parameters(self, enabled, tolerance) -> list[float]:
        """The passivity guard's ``prm`` tail (:func:`._kernels.stretch_update`)."""
        if not isinstance(enabled, bool):
            raise ConfigurationError("stretch_guard", enabled, "True or False")
        tol = _scalar("stretch_guard_tolerance", tolerance, "J", positive=False)
        self._stretch_guard = enabled
        return [1.0 if enabled else 0.0, tol]

    def _filter_order(self, order) -> int:
        """The tension filter's number of first-order stages (``stretch_filter_order``)."""
        if isinstance(order, bool) or order not in (1, 2):
            raise ConfigurationError("stretch_filter_order", order, "1 or 2")
        self._stretch_order = int(order)
        return self._stretch_order

    def _damping_parameters(self, zeta) -> list[float]:
        """The two-stage filter's damping ratio zeta (``stretch_filter_damping``): a flag and
        the transition matrix over one period of its two coupled stages
        (:func:`._observer_kernels.cascade_update`): with tau = 1 / (zeta w_n), k = 1 / zeta^2
        - 1 and w = sqrt(k) / tau, A = exp(-dt / tau) ((c, -k q), (q, c)), c = cos(w dt),
        q = sin(w dt) / (w tau); zeta = 1 is the cascade of two equal stages (flag 0)."""
        zeta = _scalar("stretch_filter_damping", zeta, "", positive=True)
        if zeta > 1.0:
            raise ConfigurationError("stretch_filter_damping", zeta, "a damping ratio in (0, 1]")
        self._stretch_zeta = zeta
        if self._stretch_order != 2 or zeta == 1.0:
            return [0.0] * 5
        tau = 1.0 / (2.0 * math.pi * self._stretch_hz * zeta)
        k = 1.0 / (zeta * zeta) - 1.0
        w = math.sqrt(k) / tau
        e = math.exp(-self._dt / tau)
        c = math.cos(w * self._dt)
        q = math.sin(w * self._dt) / (w * tau)
        return [1.0, e * c, -e * k * q, e * q, e * c]

    def _reset_stretch(self) -> None:
        """Start the tension estimate at the encoder-initialisation tensions."""
        m = self._m
        u0 = K.S_UNITS + 3 * m
        self._state[u0 : u0 + m] = self._t0
        self._state[u0 + 2 * m] = 0.0
        g0 = u0 + 3 * m + 1
        self._state[g0 : g0 + K.GUARD_SIZE] = [0.0] * K.GUARD_SIZE
        # the two-stage filter's user share starts at zero, its no-force share at t0
        # (control._observer_kernels)
        c0 = g0 + K.GUARD_SIZE
        self._state[c0 : c0 + 3 * m] = [0.0] * (3 * m)
        self._state[c0 + 3 * m : c0 + 4 * m] = self._t0

    # ------------------------------------------------------------------ parameters and state
    @property
    def stretch_compensation(self) -> bool:
        """Whether the encoder lengths are corrected for the cables' stretch."""
        return self._stretch

    @property
    def stretch_ea(self) -> float:
        """EA_c [N] the stretch compensation uses."""
        return self._stretch_ea

    @property
    def stretch_filter_order(self) -> int:
        """The number of first-order stages of the tension estimate's low-pass (1 or 2)."""
        return self._stretch_order

    @property
    def stretch_guard(self) -> bool:
        """Whether the stretch compensation's passivity guard is on."""
        return self._stretch_guard

    @property
    def observed_energy(self) -> float:
        """The stretch compensation's passivity observer: the energy that flowed into the device
        over the handle since the reset (lowered at each contact onset to the model's kinetic
        energy) [J], from the sensor force and the handle position with the unfiltered stretch
        estimate (:func:`._kernels.stretch_observe`); 0 with the compensation off."""
        return float(self._state[K.S_UNITS + 6 * self._m + 1 + K.G_ENERGY])

    @property
    def tension_estimate(self) -> NDArray[np.float64]:
        """The stretch compensation's low-passed tension estimate [N], shape (m,)
        (:func:`._kernels.stretch_update`); settable between steps (m finite floats), for an
        estimate from outside the step (:mod:`.stretch_observer`)."""
        u0 = K.S_UNITS + 3 * self._m
        return np.array(self._state[u0 : u0 + self._m], dtype=float)

    @tension_estimate.setter
    def tension_estimate(self, values: ArrayLike) -> None:
        # An estimate from outside (control.stretch_observer), set between steps: the next
        # step's forward kinematics uses it; then the step's filter moves it (one stage) or
        # writes its own over it (two stages).
        t = [float(v) for v in np.asarray(values, dtype=float).ravel()]
        if len(t) != self._m or not all(math.isfinite(v) for v in t):
            raise ConfigurationError("tension_estimate", values, f"{self._m} finite tensions [N]")
        u0 = K.S_UNITS + 3 * self._m
        self._state[u0 : u0 + self._m] = t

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
    def _kp(self) -> float:
        return self._prm[K.P_KP]

    @_kp.setter
    def _kp(self, value: float) -> None:
        # The step kernel reads K_p from the parameter buffer (tests set it to check the sign).
        self._prm[K.P_KP] = float(value)

    @property
    def min_torque(self) -> float:
        """tau_min [N m]."""
        return self._loop.min_torque

    @property
    def max_torque(self) -> float:
        """tau_max [N m]."""
        return self._loop.max_torque

    def describe(self) -> str:
        """One line on the configuration that shapes what the user feels: the feed-forward, the
        tension floor t_min and the pretension [N], and whether the cable-stretch compensation
        is on (the commands print it beside their summary and the log header records it)."""
        stretch = (f"on (EA_c {self._stretch_ea:.4g} N)" if self._stretch
                   else "off (the walls are felt in series with the cables' stiffness)")
        return (f"controller: feed-forward {self._feedforward!r}, tension floor "
                f"{self._prm[K.P_T_LO]:g} N, pretension {self._t_ref:g} N, "
                f"stretch compensation {stretch}")

    @property
    def feedforward(self) -> str:
        """The feed-forward configuration, as given."""
        return self._feedforward

    @property
    def force_feedforward(self) -> bool:
        """Whether the static force feed-forward is on (``ControlOutput.feedforward_tensions``
        is then filled): the velocity loop then tracks its cable-velocity commands closely."""
        return self._static_ff

    @property
    def pretension(self) -> float:
        """The force feed-forward's reference tension t_ref [N] (settable between steps, within
        [t_min, t_max]: the internal tension the cables hold; EA identification steps it)."""
        return self._t_ref

    @pretension.setter
    def pretension(self, value: float) -> None:
        t = _scalar("pretension", value, "N", positive=False)
        lo, hi = self._prm[K.P_T_LO], self._prm[K.P_T_HI]
        if not lo <= t <= hi:
            raise ConfigurationError("pretension", value, f"a tension in [{lo:g}, {hi:g}] N")
        self._t_ref = t
        self._prm[K.P_T_REF] = t

    @property
    def model(self) -> AdmittanceModel:
        """The admittance model (its velocity is the controller's state)."""
        return self._model

    @property
    def position(self) -> NDArray[np.float64] | None:
        """Last platform position, base frame [m], shape (3,); ``None`` before the first step."""
        return np.array(self._state[K.S_X : K.S_X + 3]) if self._started else None

    def reset(self, position: ArrayLike, velocity: ArrayLike = (0.0, 0.0, 0.0)) -> None:
        """Start from a known platform position and model velocity.

        Args:
            position: Platform position p, base frame [m], shape (3,) (the FK warm start).
            velocity: Model velocity xd, base frame [m/s], shape (3,).

        Raises:
            ConfigurationError: If a vector is malformed.
        """
        x, y, z = _vec3("position", position, "m")
        self._model.reset(velocity)
        vx, vy, vz = self._model.velocity_floats
        dt = self._dt
        # The warm start extrapolates from the position one step back along the velocity.
        self._state[K.S_X : K.S_X + 6] = (x, y, z, x - vx * dt, y - vy * dt, z - vz * dt)
        self._reset_stretch()
        self._started = True
        # The world starts again: time 0, the proxy unplaced, the objects at their scene poses.
        if self._lean is not None:
            self._scene_data[:] = self._scene.packed  # its block of the lean step's array
        else:
            self._scene_data = _copy(self._scene.packed)

    @property
    def proxy_position(self) -> NDArray[np.float64] | None:
        """The proxy (god-object) position [m], base frame; ``None`` with the penalty law or
        before the first step."""
        from ..environment import _layout as L

        e = len(self._scene.objects) * L.ROW
        if self._scene.rendering != "proxy" or self._scene_data[e + L.E_INIT] == 0.0:
            return None
        return np.array(self._scene_data[e + L.E_PROXY : e + L.E_PROXY + 3], dtype=float)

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
        # The lean path (module _step_path), after the first step: one pack_into checks that
        # the inputs hold 2 m + 3 numbers and converts each as float() does (the lengths check
        # the split), and the kernel checks finiteness before it changes anything. Whatever it
        # declines goes to the checked path below, which raises the error naming the input (or
        # takes the step, for what it alone handles).
        lean = self._lean
        if lean is not None and self._started:
            whole, packed_step, inp_at, pack, unpack, out_at, force_at, slices, gravity = lean
            try:
                if len(lengths) == m and len(cable_velocities) == m:
                    pack(whole, inp_at, *sensor_force, *lengths, *cable_velocities)
                    status = packed_step(whole)
                else:
                    status = -1
            except (struct.error, TypeError, OverflowError):
                status = -1
            if status == _OK:
                # the kernel advanced the model's velocity in its slot
                v = unpack(whole, out_at)
                # _from_values, inline (a call less per step)
                pos, vel, contact, total, desired, raw, torques, tensions = slices
                return ControlOutput(
                    v[pos], v[vel], v[force_at], gravity, v[contact], v[total],
                    v[_O_COUNT] > 0.0, v[_O_DEPTH], v[desired], v[raw], v[torques], v[_O_RMS],
                    int(v[_O_ITER]), v[tensions],
                )
            if status == _FK_FAILED:
                self._fk_failed(lengths, self._snapshot())
        return self._step_checked(lengths, cable_velocities, sensor_force)

    def _step_checked(
        self,
        lengths: Sequence[float],
        cable_velocities: Sequence[float],
        sensor_force: Sequence[float],
    ) -> ControlOutput:
        """:meth:`step` with every check in Python, for any input and any controller."""
        m = self._m
        try:
            if isinstance(lengths, str | bytes) or isinstance(cable_velocities, str | bytes):
                raise TypeError
            n_rho, n_rate = len(lengths), len(cable_velocities)
            if isinstance(sensor_force, str | bytes) or len(sensor_force) != 3:
                raise TypeError
            fsx, fsy, fsz = sensor_force
            force_ok = abs(fsx) + abs(fsy) + abs(fsz) < _INF
            rates_ok = n_rate == m and abs(sum(cable_velocities)) < _INF
        except TypeError:
            raise _not_numbers(m, lengths, cable_velocities, sensor_force) from None
        if n_rho != m or n_rate != m:
            raise DeviceError(
                f"controller step: expected {m} cable lengths and velocities, got "
                f"{n_rho} and {n_rate}"
            )
        if not rates_ok:
            raise DeviceError(
                f"controller step: cable velocities {tuple(cable_velocities)!r} [m/s] are not "
                "all finite"
            )
        if not force_ok:
            raise DeviceError(
                f"controller step: sensor force {tuple(sensor_force)!r} [N] is not finite"
            )
        model = self._model
        vx0, vy0, vz0 = model.velocity_floats
        state = self._state
        # The kernel is compiled for float tuples; other element types (ints, float32) would
        # compile another specialisation in the middle of the loop, so they become floats.
        rho = tuple(lengths)
        rates = tuple(cable_velocities)
        try:
            if self._coerce or type(rho[0]) not in _FLOATS or type(rates[0]) not in _FLOATS:
                rho = tuple([float(v) for v in rho])
                rates = tuple([float(v) for v in rates])
            fsx = float(fsx)
            fsy = float(fsy)
            fsz = float(fsz)
        except (TypeError, ValueError, OverflowError):
            raise _not_numbers(m, lengths, cable_velocities, sensor_force) from None
        if not self._started:
            x, y, z = self._cold_start(lengths)
            state[K.S_X : K.S_X + 6] = (x, y, z, x, y, z)  # no extrapolation from a cold start
        out = self._out
        prm = self._prm
        try:
            if self._others:
                status = self._step_with_other_shapes(
                    rho, rates, fsx, fsy, fsz, vx0, vy0, vz0, prm, state, out
                )
            else:
                # 1.-6. in one kernel (module docstring; ._kernels.control_step)
                status = _control_step(
                    rho, rates, fsx, fsy, fsz, vx0, vy0, vz0, prm, self._scene_data, state, out
                )
        except Exception:
            if not HAVE_NUMBA or self._coerce:
                raise
            # numba cannot type a tuple mixing ints and floats: pass floats from now on.
            self._coerce = True
            return self.step(lengths, cable_velocities, sensor_force)
        v = self._snapshot()
        if status != K.OK:
            self._fk_failed(lengths, v)
        model.velocity_floats = v[K.O_VEL : K.O_VEL + 3]
        self._started = True
        return ControlOutput.from_buffer(
            v, m, (fsx, fsy, fsz), self._gravity, tensions=self._static_ff
        )

    def _fk_failed(self, lengths: Sequence[float], v: Sequence[float]) -> None:
        """Raise the KinematicsError of a step whose forward kinematics failed (``v``: the
        kernel's ``out`` buffer)."""
        raise KinematicsError(
            f"controller step: forward kinematics failed for lengths {list(lengths)!r} [m] "
            f"(RMS residual {v[K.O_RMS]:.3e} m after {int(v[K.O_ITER])} iterations)",
            lengths=list(lengths),
            residual=v[K.O_RMS],
        )

    def kernel_buffers(self) -> tuple[Any, Any, Any, Any] | None:
        """The buffers ``(prm, scene, state, out)`` of the control step's kernel
        (:func:`._kernels.control_step`), for a caller that runs this very step inside its own
        compiled loop (the fused simulation, :mod:`cablehaptics.simulation.fused`), with the
        model velocity in and out through :attr:`model` (``velocity_floats`` / ``reset``).

        ``None`` when the step is not one kernel call: without numba, with a scene that has
        shapes of its own, or before the first step (a cold start solves in Python).
        """
        if not HAVE_NUMBA or self._others or not self._started or self._coerce:
            return None
        return self._prm, self._scene_data, self._state, self._out

    def _step_with_other_shapes(self, rho, rates, fsx, fsy, fsz, vx0, vy0, vz0, prm, state, out):
        """The step in two kernels, with the scene's contact (shapes of its own) in between."""
        status = _fk_stage(rho, prm, state, out)
        if status != K.OK:
            return status
        x, y, z = out[K.O_POS], out[K.O_POS + 1], out[K.O_POS + 2]
        contact = _world_contact(self._scene_data, len(self._scene.objects), x, y, z, self._dt)
        contact = _add_contacts(contact, self._scene._others, x, y, z)
        _finish_stage(rates, fsx, fsy, fsz, vx0, vy0, vz0, prm, state, out, contact)
        return K.OK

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
        inv = float_buffer(inv_mat[i, j] for i, j in _UPPER)
        units = float_buffer(jac.ravel())
        out = float_buffer([0.0] * self._m)
        _static_tensions(self._prm, units, 0, inv, 0, fx, fy, fz, ax, ay, az, out, 0)
        return np.array(out, dtype=float)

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
        jac = self._mechanism.jacobian((x, y, z))
        inv_mat = np.linalg.inv(jac.T @ jac)
        inv = float_buffer(inv_mat[i, j] for i, j in _UPPER)
        out = float_buffer([0.0] * self._m)
        _inertial_feedforward(
            self._prm, inv, 0, x, y, z, vx, vy, vz, vx - ax * dt, vy - ay * dt, vz - az * dt,
            out, 0,
        )
        return np.array(out, dtype=float)

    def _cold_start(self, lengths: Sequence[float]) -> tuple[float, float, float]:
        values = [float(v) for v in lengths]
        if not all(math.isfinite(v) for v in values):
            raise KinematicsError(
                f"controller step: cable lengths {values!r} [m] are not finite", lengths=values
            )
        p = self._mechanism.initial_position(values)
        return float(p[0]), float(p[1]), float(p[2])


def _not_numbers(m: int, lengths: Any, rates: Any, force: Any) -> DeviceError:
    """The step's error for inputs that are not sequences of numbers."""
    return DeviceError(
        f"controller step: expected {m} cable lengths [m], {m} cable velocities [m/s] "
        f"and 3 force components [N] as sequences of numbers, got "
        f"{type(lengths).__name__}, {type(rates).__name__} and {type(force).__name__}"
    )


def _copy(packed):
    """A copy of a packed scene (a float64 array under numba, else a list)."""
    return packed.copy() if HAVE_NUMBA else list(packed)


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
