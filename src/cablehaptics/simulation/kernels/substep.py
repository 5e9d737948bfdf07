"""Physics pieces shared by the plants' sub-step kernels (numba-compatible, jitted or not).

The lumped kernel (:func:`~cablehaptics.simulation.plants.lumped.lumped_substeps`) and the
rigid-body kernel (:func:`~cablehaptics.simulation.plants.rigid_body.rigid_substeps`) differ only
in the platform's kinematics and equations of motion; the cable tension, the reels with their
friction and motor work, the hand's force and the sensor's low-pass are these functions, which
numba inlines into both kernels. See :mod:`..cable`, :mod:`..reel`, :mod:`..hand` and
:mod:`..sensor` for the models.
"""

from __future__ import annotations

import math

from .._jit import maybe_jit
from ..cable import cable_damping_coefficient, cable_elastic_tension
from ..reel import reel_velocity_step
from .layout import STATE_A, STATE_P, STATE_SENSOR, STATE_V, STATE_WORK, out_hand_force

__all__ = [
    "cable_pull",
    "damped_tension",
    "drum_drive",
    "hand_force",
    "hand_spans",
    "hand_spring_force",
    "handle_readout",
    "kernel_scalars",
    "load_translation",
    "lowpass_step",
    "reel_step",
    "reels_step",
    "store_translation",
]

# the scalar parameters both kernels read (the layout of :func:`..plants.lumped.kernel_params`)
_DT, _RADIUS, _INERTIA, _VISCOUS, _COULOMB, _EA, _ZETA, _MEFF, _MTOT, _FGZ = range(10)
_MHANDLE, _ALPHA, _HMODE, _HK, _HB, _HMASS = 10, 11, 12, 13, 16, 19


@maybe_jit
def kernel_scalars(params):
    """The shared scalar parameters, read once per kernel call: (dt [s], radius [m], inertia
    [kg m^2], viscous [N m s/rad], coulomb [N m], EA [N], zeta, meff [kg], 1 / M [1/kg],
    f_gravity_z [N], m_handle [kg], alpha, hand mode, m_hand [kg], kx, ky, kz [N/m],
    bx, by, bz [N s/m])."""
    return (
        params[_DT], params[_RADIUS], params[_INERTIA], params[_VISCOUS], params[_COULOMB],
        params[_EA], params[_ZETA], params[_MEFF], 1.0 / params[_MTOT], params[_FGZ],
        params[_MHANDLE], params[_ALPHA], params[_HMODE], params[_HMASS],
        params[_HK], params[_HK + 1], params[_HK + 2],
        params[_HB], params[_HB + 1], params[_HB + 2],
    )


@maybe_jit
def cable_pull(dx, dy, dz, cx, cy, cz, free, reel_speed, ea, zeta, meff):
    """One cable's tension from its span vector: (t [N], t_el [N], ux, uy, uz), with u the unit
    vector from the anchor to the attachment (base frame) and t = 0, u = 0 when slack.

    Args:
        dx, dy, dz: Attachment minus anchor, base frame [m] (rho = its norm, eq. 1).
        cx, cy, cz: Velocity of the attachment, base frame [m/s].
        free: Unstretched length L [m].
        reel_speed: Pay-out speed radius * theta_dot [m/s].
        ea, zeta, meff: As :func:`damped_tension`.
    """
    rho = math.sqrt(dx * dx + dy * dy + dz * dz)
    el = cable_elastic_tension(rho, free, ea)
    if el > 0.0:
        inv = 1.0 / rho
        ux = dx * inv
        uy = dy * inv
        uz = dz * inv
        rate = ux * cx + uy * cy + uz * cz - reel_speed
        return damped_tension(el, rate, free, ea, zeta, meff), el, ux, uy, uz
    return 0.0, el, 0.0, 0.0, 0.0


@maybe_jit
def handle_readout(gx, gy, gz, ax, ay, az, hmass, mhandle, sx, sy, sz, alpha):
    """The hand's force on the handle g - m_hand a and the sensor's low-pass of it minus the
    handle's inertia, base frame [N]: (hfx, hfy, hfz, sx, sy, sz)."""
    hfx = gx - hmass * ax
    hfy = gy - hmass * ay
    hfz = gz - hmass * az
    return (
        hfx, hfy, hfz,
        lowpass_step(sx, hfx - mhandle * ax, alpha),
        lowpass_step(sy, hfy - mhandle * ay, alpha),
        lowpass_step(sz, hfz - mhandle * az, alpha),
    )


@maybe_jit
def load_translation(state):
    """p (3) [m], p_dot (3) [m/s], the sensor's low-pass (3) [N] and the motor work [J] from
    ``state`` (the layout both kernels share; p_ddot, at 6..8, is only written)."""
    return (
        state[STATE_P], state[STATE_P + 1], state[STATE_P + 2],
        state[STATE_V], state[STATE_V + 1], state[STATE_V + 2],
        state[STATE_SENSOR], state[STATE_SENSOR + 1], state[STATE_SENSOR + 2], state[STATE_WORK],
    )


@maybe_jit
def store_translation(state, outputs, m, px, py, pz, vx, vy, vz, ax, ay, az, sx, sy, sz, work,
                      hfx, hfy, hfz):
    """Write p, p_dot, p_ddot, the sensor's low-pass and the motor work to ``state[0:13]`` and
    the hand's force to ``outputs[m:m + 3]`` (the layout both kernels share)."""
    state[STATE_P] = px
    state[STATE_P + 1] = py
    state[STATE_P + 2] = pz
    state[STATE_V] = vx
    state[STATE_V + 1] = vy
    state[STATE_V + 2] = vz
    state[STATE_A] = ax
    state[STATE_A + 1] = ay
    state[STATE_A + 2] = az
    state[STATE_SENSOR] = sx
    state[STATE_SENSOR + 1] = sy
    state[STATE_SENSOR + 2] = sz
    state[STATE_WORK] = work
    h = out_hand_force(m)
    outputs[h] = hfx
    outputs[h + 1] = hfy
    outputs[h + 2] = hfz


@maybe_jit
def lowpass_step(y: float, x: float, alpha: float) -> float:
    """One exact step of the sensor's first-order low-pass, y + alpha (x - y) (:mod:`.sensor`)."""
    return y + alpha * (x - y)


@maybe_jit
def damped_tension(
    elastic: float, rate: float, free_length: float, ea: float, zeta: float, meff: float
) -> float:
    """Tension of a taut cable with axial damping, clipped at zero: max(0, t_el + c rate) [N].

    Args:
        elastic: Elastic tension t_el > 0 [N] (:func:`.cable.cable_elastic_tension`).
        rate: Stretch rate rho_dot - L_dot [m/s].
        free_length: Unstretched span length L [m].
        ea: Axial stiffness EA [N].
        zeta: Damping ratio of the cable mode.
        meff: Reduced mass of the cable mode [kg].
    """
    tension = elastic + cable_damping_coefficient(free_length, ea, zeta, meff) * rate
    if tension < 0.0:
        return 0.0
    return tension


@maybe_jit
def drum_drive(tension: float, elastic: float, radius: float, ea: float, torque: float) -> float:
    """Net torque on a drum, Q_cable - tau [N m]: the cable's pull radius (t + t_el^2 / (2 EA))
    (the generalised force of the elastic energy, see :mod:`.cable`) minus the motor torque."""
    return radius * (tension + elastic * elastic / (2.0 * ea)) - torque


@maybe_jit
def reels_step(state, th0, om0, drives, d0, torques, inertia, viscous, coulomb, dt, m):
    """Advance the m reels by one physics step (implicit friction, then the angle with the new
    rate: symplectic Euler), in place; returns the motors' work over the step [J].

    Args:
        state: Array holding theta_i at ``th0 + i`` [rad] and theta_dot_i at ``om0 + i`` [rad/s].
        drives: Array holding Q_cable - tau of reel i at ``d0 + i`` [N m].
        torques: Motor torques tau_i at index i [N m] (positive winds in).
        inertia, viscous, coulomb: Reel inertia [kg m^2], viscous [N m s/rad] and Coulomb
            [N m] friction.
        dt: Physics step [s].
        m: Number of reels.
    """
    work = 0.0
    for i in range(m):
        work -= torques[i] * reel_step(state, th0 + i, om0 + i, drives[d0 + i], inertia, viscous,
                                       coulomb, dt) * dt
    return work


@maybe_jit
def reel_step(state, th, om, drive, inertia, viscous, coulomb, dt):
    """Advance one reel by one physics step in place (implicit friction, then the angle with the
    new rate: symplectic Euler); returns its new rate theta_dot [rad/s] (the motor's work over
    the step is -tau theta_dot dt).

    Args:
        state: Array holding the reel's theta at ``th`` [rad] and theta_dot at ``om`` [rad/s].
        drive: Q_cable - tau of the reel [N m] (:func:`drum_drive`).
        inertia, viscous, coulomb, dt: As :func:`reels_step`.
    """
    omega = reel_velocity_step(state[om], drive, inertia, viscous, coulomb, dt)
    state[om] = omega
    state[th] += dt * omega
    return omega


@maybe_jit
def hand_spans(inputs, h0):
    """The hand's target over the period, read once per kernel call for :func:`hand_force`:
    the start x0 (3), v0 (3) and the spans x1 - x0 (3), v1 - v0 (3) of ``inputs[h0:h0 + 12]``
    (the layout of :func:`hand_spring_force`; in force mode the forces' start and span), base
    frame [m, m/s or N]: 12 floats."""
    return (
        inputs[h0], inputs[h0 + 1], inputs[h0 + 2],
        inputs[h0 + 3], inputs[h0 + 4], inputs[h0 + 5],
        inputs[h0 + 6] - inputs[h0], inputs[h0 + 7] - inputs[h0 + 1],
        inputs[h0 + 8] - inputs[h0 + 2], inputs[h0 + 9] - inputs[h0 + 3],
        inputs[h0 + 10] - inputs[h0 + 4], inputs[h0 + 11] - inputs[h0 + 5],
    )  # fmt: skip


@maybe_jit
def hand_force(mode, s, x0, y0, z0, u0, v0, w0, dx, dy, dz, du, dv, dw, kx, ky, kz, bx, by, bz,
               px, py, pz, vx, vy, vz):
    """:func:`hand_spring_force` on the target's start and spans of :func:`hand_spans` (the
    same floats: x0 + s (x1 - x0) is the same sum either way), scalars only, so that a sub-step
    loop reads its inputs once and numba inlines it."""
    if mode == 1.0:
        return (
            kx * ((x0 + s * dx) - px) + bx * ((u0 + s * du) - vx),
            ky * ((y0 + s * dy) - py) + by * ((v0 + s * dv) - vy),
            kz * ((z0 + s * dz) - pz) + bz * ((w0 + s * dw) - vz),
        )
    if mode == 2.0:
        return x0 + s * dx, y0 + s * dy, z0 + s * dz
    return (0.0, 0.0, 0.0)


@maybe_jit
def hand_spring_force(mode, s, inputs, h0, kx, ky, kz, bx, by, bz, px, py, pz, vx, vy, vz):
    """The hand's force on the handle without its inertia, base frame [N] (a 3-tuple).

    Args:
        mode: 0 no hand, 1 impedance hand K (x_t - p) + B (v_t - p_dot), 2 force hand.
        s: Fraction of the control period at which the scripted target is interpolated.
        inputs: Array holding, from ``h0``, the target at the period's start x0(3), v0(3) and
            end x1(3), v1(3) (position mode) or the forces f0 in x0 and f1 in x1 (force mode).
        kx, ky, kz: Arm stiffness per base axis [N/m]; bx, by, bz: damping [N s/m].
        px, py, pz: Handle position [m]; vx, vy, vz: its velocity [m/s], base frame.
    """
    x0, y0, z0, u0, v0, w0, dx, dy, dz, du, dv, dw = hand_spans(inputs, h0)
    return hand_force(
        mode, s, x0, y0, z0, u0, v0, w0, dx, dy, dz, du, dv, dw, kx, ky, kz, bx, by, bz,
        px, py, pz, vx, vy, vz,
    )
