"""Physics pieces shared by the plants' sub-step kernels (numba-compatible, jitted or not).

The lumped kernel (:func:`~cablehaptics.simulation.lumped.lumped_substeps`) and the rigid-body
kernel (:func:`~cablehaptics.simulation.rigidbody.rigid_substeps`) differ only in the platform's
kinematics and equations of motion; the cable tension, the reels with their friction and motor
work, the hand's force and the sensor's low-pass are these functions, which numba inlines into
both kernels. See :mod:`.cable`, :mod:`.reel`, :mod:`.hand` and :mod:`.sensor` for the models.
"""

from __future__ import annotations

from ._jit import maybe_jit
from .cable import cable_damping_coefficient
from .reel import reel_velocity_step

__all__ = ["damped_tension", "drum_drive", "hand_spring_force", "lowpass_step", "reels_step"]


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
        omega = reel_velocity_step(state[om0 + i], drives[d0 + i], inertia, viscous, coulomb, dt)
        state[om0 + i] = omega
        state[th0 + i] += dt * omega
        work -= torques[i] * omega * dt
    return work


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
    if mode == 1.0:
        tx = inputs[h0] + s * (inputs[h0 + 6] - inputs[h0])
        ty = inputs[h0 + 1] + s * (inputs[h0 + 7] - inputs[h0 + 1])
        tz = inputs[h0 + 2] + s * (inputs[h0 + 8] - inputs[h0 + 2])
        wx = inputs[h0 + 3] + s * (inputs[h0 + 9] - inputs[h0 + 3])
        wy = inputs[h0 + 4] + s * (inputs[h0 + 10] - inputs[h0 + 4])
        wz = inputs[h0 + 5] + s * (inputs[h0 + 11] - inputs[h0 + 5])
        return (
            kx * (tx - px) + bx * (wx - vx),
            ky * (ty - py) + by * (wy - vy),
            kz * (tz - pz) + bz * (wz - vz),
        )
    if mode == 2.0:
        return (
            inputs[h0] + s * (inputs[h0 + 6] - inputs[h0]),
            inputs[h0 + 1] + s * (inputs[h0 + 7] - inputs[h0 + 1]),
            inputs[h0 + 2] + s * (inputs[h0 + 8] - inputs[h0 + 2]),
        )
    return (0.0, 0.0, 0.0)


@maybe_jit
def lowpass_step(y: float, x: float, alpha: float) -> float:
    """One exact step of the sensor's first-order low-pass, y + alpha (x - y) (:mod:`.sensor`)."""
    return y + alpha * (x - y)
