"""The lumped plant: a point-mass platform on m unilateral elastic cables driven by m reels.

State (base frame): the platform point P's position p [m] and velocity p_dot [m/s], and each reel's
angle theta_i [rad] (0 at the start pose, increasing when paying out) and rate theta_dot_i
[rad/s]. The platform and handle move as one point mass m_p + m_h (``platform.mass`` +
``sensor.handle_mass``), plus the hand's mass when an impedance hand grips the handle. Real gravity
(-z, 9.81 m/s^2, optional) acts on the platform and handle only.

Per physics step dt = control_dt / substeps (default 1e-4 s: 10 sub-steps in a 1 kHz period):

1. cable tensions t_i from the cable model (:mod:`.cable`), with free length
   L_i = L_i0 + radius theta_i;
2. platform: M p_ddot = sum_i (-t_i u_i) + f_gravity + f_hand_spring (W t of the contract);
3. reels: I theta_ddot_i = radius (t_i + t_el,i^2 / (2 EA)) - tau_i - b theta_dot_i - Coulomb,
   friction implicit (:mod:`.reel`);
4. **symplectic (semi-implicit) Euler**: velocities first, then positions with the new
   velocities. It is symplectic, so with friction and damping off the energy error stays bounded
   (no drift), and it costs one force evaluation per step. Its stability limit is
   omega_max dt < 2 for the stiffest mode. The stiffest mode is a short cable against the drum's
   reflected inertia I / radius^2 and the platform: k = EA / L = 20 kN/m / L [m] on the paper
   device, omega = sqrt(k / m_red) ~ 560 rad/s / sqrt(L) with m_red ~ 0.10 kg, so
   omega dt ~ 0.06 / sqrt(L) at 10 kHz: a stability margin of about 30 (cables down to 1 mm
   before the limit) and a phase error of the cable mode of order (omega dt)^2 / 24 < 0.1 %.
5. the sensor's first-order low-pass of f_hand - m_h p_ddot (:mod:`.sensor`) at the physics rate.

The hand's target (position and velocity, or force) is interpolated linearly across the control
period. Motor torques are held over the period (zero-order hold, as a drive does).

The sub-step kernel :func:`lumped_substeps` is numba-jitted when numba is installed (the ``fast``
extra) and runs as plain Python otherwise; see :mod:`._jit`.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import Any

from ...device.spec import DeviceSpec
from ...errors import ConfigurationError
from .._jit import maybe_jit
from ..hand import HandModel
from ..kernels.layout import STATE_P, STATE_TRANSLATION, STATE_V, out_lengths, out_paid
from ..kernels.period import begin_period, end_period, unpack_buffer
from ..kernels.substep import (
    _ALPHA,
    _COULOMB,
    _DT,
    _EA,
    _FGZ,
    _HB,
    _HK,
    _HMASS,
    _HMODE,
    _INERTIA,
    _MEFF,
    _MHANDLE,
    _MTOT,
    _RADIUS,
    _VISCOUS,
    _ZETA,
    cable_pull,
    drum_drive,
    hand_force,
    hand_spans,
    handle_readout,
    kernel_scalars,
    load_translation,
    reel_step,
    store_translation,
)
from ..sensor import lowpass_coefficient
from .base import KernelPlant, checked_velocity
from .options import RIGID_ONLY_OPTIONS, PlantOptions, plant_options

__all__ = ["LumpedPlant", "lumped_period", "lumped_run", "lumped_substeps"]

# state layout: the shared head (:mod:`..kernels.layout`), then theta (m), theta_dot (m)
_P, _V, _TH = STATE_P, STATE_V, STATE_TRANSLATION
# params layout: that of :func:`._substep.kernel_scalars`
_NPARAMS = 20
# cables layout: 5 numbers per cable
_CB = 5


@maybe_jit
def lumped_substeps(state, cables, params, inputs, outputs, m, nsub):
    """Advance the lumped plant by ``nsub`` physics steps (numba-compatible kernel).

    Args:
        state: p(3), p_dot(3), p_ddot(3), sensor low-pass(3), motor work [J], theta(m),
            theta_dot(m); updated in place.
        cables: Per cable: effective anchor b_i = a_i - r_i (3) [m], free length at theta = 0
            L_i0 [m], active flag (1 attached, 0 cut).
        params: Scalars (see the layout constants of this module).
        inputs: Torques tau (m) [N m], then the hand's target at the period's start
            x0(3), v0(3) and end x1(3), v1(3) (position mode) or forces f0 in x0, f1 in x1.
        outputs: Tensions (m) [N] and the hand's force on the handle (3) [N] at the last step,
            then scratch (m), then the cable paid out radius * theta (m) [m], then the true
            geometric cable lengths |p - b_i| at the end (m) [m].
        m: Number of cables.
        nsub: Number of physics steps.
    """
    (dt, radius, inertia, viscous, coulomb, ea, zeta, meff, inv_mass, fgz, mhandle, alpha,
     mode, hmass, kx, ky, kz, bx_, by_, bz_) = kernel_scalars(params)
    px, py, pz, vx, vy, vz, sx, sy, sz, work = load_translation(state)
    th0 = _TH
    om0 = _TH + m
    d0 = m + 3
    hfx = 0.0
    hfy = 0.0
    hfz = 0.0
    ax = 0.0
    ay = 0.0
    az = 0.0
    # the hand's target over the period (the inputs do not change within the call)
    hx0, hy0, hz0, hu0, hv0, hw0, hdx, hdy, hdz, hdu, hdv, hdw = hand_spans(inputs, m)
    for k in range(nsub):
        s = (k + 0.5) / nsub
        fx = 0.0
        fy = 0.0
        fz = fgz
        work_k = 0.0
        # per cable: its tension from the state at the step's start, then its reel's step (a
        # reel's update reads only its own cable's drive, so it runs in the same pass: the
        # floats of a tensions-then-reels order, in one loop)
        for i in range(m):
            base = i * _CB
            tension = 0.0
            el = 0.0
            if cables[base + 4] > 0.5:
                tension, el, ux, uy, uz = cable_pull(
                    px - cables[base], py - cables[base + 1], pz - cables[base + 2], vx, vy, vz,
                    cables[base + 3] + radius * state[th0 + i], radius * state[om0 + i],
                    ea, zeta, meff,
                )
                if el > 0.0:
                    fx -= tension * ux
                    fy -= tension * uy
                    fz -= tension * uz
            outputs[i] = tension
            torque = inputs[i]
            drive = drum_drive(tension, el, radius, ea, torque)
            outputs[d0 + i] = drive
            work_k -= torque * reel_step(
                state, th0 + i, om0 + i, drive, inertia, viscous, coulomb, dt
            ) * dt
        gx, gy, gz = hand_force(
            mode, s, hx0, hy0, hz0, hu0, hv0, hw0, hdx, hdy, hdz, hdu, hdv, hdw,
            kx, ky, kz, bx_, by_, bz_, px, py, pz, vx, vy, vz,
        )
        ax = (fx + gx) * inv_mass
        ay = (fy + gy) * inv_mass
        az = (fz + gz) * inv_mass
        # symplectic Euler: velocities, then positions with the new velocities
        vx += dt * ax
        vy += dt * ay
        vz += dt * az
        px += dt * vx
        py += dt * vy
        pz += dt * vz
        work += work_k
        # the hand's force on the handle and the sensor's low-pass
        hfx, hfy, hfz, sx, sy, sz = handle_readout(
            gx, gy, gz, ax, ay, az, hmass, mhandle, sx, sy, sz, alpha
        )
    store_translation(
        state, outputs, m, px, py, pz, vx, vy, vz, ax, ay, az, sx, sy, sz, work, hfx, hfy, hfz
    )
    paid = out_paid(m)
    lengths = out_lengths(m)
    for i in range(m):
        outputs[paid + i] = radius * state[th0 + i]
        base = i * _CB
        dx = px - cables[base]
        dy = py - cables[base + 1]
        dz = pz - cables[base + 2]
        outputs[lengths + i] = math.sqrt(dx * dx + dy * dy + dz * dz)


@maybe_jit
def lumped_period(state, cables, params, inputs, outputs, io, m, nsub):
    """One control period of the simulated device on the lumped plant (see :mod:`..kernels.period`):
    torques and hand target from ``io``, ``nsub`` physics steps (0: only the read-out), then the
    encoders, the force sensor and the ground truth into ``io``'s report."""
    if nsub > 0:
        begin_period(io, inputs, m)
        lumped_substeps(state, cables, params, inputs, outputs, m, nsub)
    end_period(io, state, outputs, inputs, m, _TH)


@maybe_jit
def lumped_run(buf, io):
    """:func:`lumped_period` on the plant's arrays packed in one buffer (one cheap call from
    Python; layout in :meth:`~.plant.KernelPlant._pack_arrays`)."""
    state, cables, params, inputs, outputs, m, nsub = unpack_buffer(buf)
    lumped_period(state, cables, params, inputs, outputs, io, m, nsub)


def kernel_params(
    spec: DeviceSpec,
    dt: float,
    hand: HandModel | None,
    total_mass: float,
    gravity_force_z: float,
    moving_mass: float,
    friction: bool,
    cable_damping: bool,
    size: int,
) -> list[float]:
    """The scalar parameters shared by the lumped and rigid-body kernels (this module's layout),
    in a list of ``size`` floats; the rigid-body kernel appends its own after index 19.
    ``moving_mass`` [kg] (platform + handle) and the drum's reflected inertia I / radius^2 give
    the reduced mass of the cable mode."""
    reel = spec.reel
    reflected = reel.rotor_inertia / reel.radius**2
    meff = moving_mass * reflected / (moving_mass + reflected)
    params = [0.0] * size
    params[_DT] = dt
    params[_RADIUS] = reel.radius
    params[_INERTIA] = reel.rotor_inertia
    params[_VISCOUS] = reel.viscous_friction if friction else 0.0
    params[_COULOMB] = reel.coulomb_friction if friction else 0.0
    params[_EA] = spec.cable_stiffness_ea
    params[_ZETA] = spec.cable.damping_ratio if cable_damping else 0.0
    params[_MEFF] = meff
    params[_MTOT] = total_mass
    params[_FGZ] = gravity_force_z
    params[_MHANDLE] = spec.sensor.handle_mass
    params[_ALPHA] = lowpass_coefficient(spec.sensor.bandwidth, dt)
    if hand is not None:
        params[_HMODE] = 1.0 if hand.mode == "position" else 2.0
        params[_HK : _HK + 3] = list(hand.stiffness)
        params[_HB : _HB + 3] = list(hand.damping)
        params[_HMASS] = hand.mass
    return params


class LumpedPlant(KernelPlant):
    """Point-mass platform + handle, m elastic cables, m reels (see the module docstring).

    Args:
        spec: The device.
        start_position: Platform point P at t = 0, base frame [m], shape (3,).
        hand: The hand on the handle (already bound to the start pose), or ``None``.
        control_dt: Control period [s]; torques are held over it.
        substeps: Physics steps per control period.
        gravity: Whether real gravity (-z, 9.81 m/s^2) acts on the platform and handle.
        start_velocity: Platform velocity at t = 0, base frame [m/s].
        initial_tension: Least cable tension of the static pretension at t = 0 [N]; ``None`` uses
            ``spec.actuator.min_tension``. The start is a static equilibrium (gravity held by the
            cables) when the initial torques are applied.
        friction: Whether the reels' viscous and Coulomb friction act.
        cable_damping: Whether the cables' axial damping acts.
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
        friction, cable_damping = o.friction, o.cable_damping
        for name in RIGID_ONLY_OPTIONS:
            if getattr(o, name) is not None:
                raise ConfigurationError(
                    name, getattr(o, name), "no such option for the lumped plant"
                )
        super().__init__(spec, start_position, hand, control_dt, substeps, gravity)
        m = self.n_cables
        mech = spec.mechanism
        ea = spec.cable_stiffness_ea
        p0 = self.start_position
        moving = self._set_masses(hand, gravity)
        rho0 = mech.cable_lengths(p0)
        tensions, free0 = self._pretension(mech, rho0, initial_tension)
        params = kernel_params(
            spec, self.dt, hand, self.total_mass, self.gravity_force_z, moving, friction,
            cable_damping, _NPARAMS,
        )
        cables = []
        for i in range(m):
            b = mech.effective_anchors[i]
            cables += [float(b[0]), float(b[1]), float(b[2]), float(free0[i]), 1.0]
        state = [0.0] * (_TH + 2 * m)
        v0 = checked_velocity(start_velocity)
        state[_P : _P + 3] = [float(v) for v in p0]
        state[_V : _V + 3] = v0
        outputs = [0.0] * (4 * m + 3)
        outputs[:m] = [float(t) for t in tensions]
        outputs[3 * m + 3 :] = [float(v) for v in rho0]
        self._pack_arrays(m, state, cables, params, [0.0] * (m + 12), outputs)
        self._ea = ea
        self._start_holding(m, tensions, hand)
        self._read_state()

    # ------------------------------------------------------------------ stepping
    _TH_AT = _TH
    _CABLE_STRIDE = _CB
    _FREE_AT = 3
    _ACTIVE_AT = 4
    _substep_kernel = staticmethod(lumped_substeps)
    _period_kernel = staticmethod(lumped_period)
    _packed_kernel = staticmethod(lumped_run)
