"""The reel: drum, rotor inertia, viscous and Coulomb friction, torque limits.

Sign convention of the contract: theta [rad] increases when cable pays out, rho = rho_0 +
radius (theta - theta_0); a positive motor torque tau [N m] winds cable in. The reel's equation
of motion is

    I theta_ddot = Q_cable - tau - b theta_dot - tau_c sign(theta_dot),

with Q_cable the cable's pull on the drum (radius * t in the static limit; see
:mod:`cablehaptics.simulation.cable` for the exact generalised force).

Friction is integrated **implicitly** over each physics step, which is exact for the set-valued
Coulomb law and stick-slip correct, with no regularisation: first the free velocity
w* = (w + dt (Q - tau) / I) / (1 + dt b / I) (viscous part by backward Euler, unconditionally
stable); then if the Coulomb impulse dt tau_c / I can stop the drum, it sticks (w = 0, the friction
torque takes the value that balances the others, |.| <= tau_c), otherwise it slips with
w = w* - sign(w*) dt tau_c / I. Friction can therefore never reverse the drum or add energy.
Torque limits are applied to the command by :func:`clip_torque`.
"""

from __future__ import annotations

from ._jit import maybe_jit

__all__ = ["clip_torque", "reel_velocity_step"]


@maybe_jit
def reel_velocity_step(
    omega: float,
    drive_torque: float,
    inertia: float,
    viscous: float,
    coulomb: float,
    dt: float,
) -> float:
    """Reel rate after one implicit friction step [rad/s].

    Args:
        omega: Reel rate theta_dot at the start of the step [rad/s] (positive pays out).
        drive_torque: Q_cable - tau, the cable's pull minus the motor torque [N m].
        inertia: Rotor plus drum inertia I [kg m^2].
        viscous: Viscous friction b [N m s/rad].
        coulomb: Coulomb friction torque tau_c [N m].
        dt: Step [s].
    """
    h = dt / inertia
    free = (omega + h * drive_torque) / (1.0 + h * viscous)
    impulse = h * coulomb / (1.0 + h * viscous)
    if free > impulse:
        return free - impulse
    if free < -impulse:
        return free + impulse
    return 0.0


def clip_torque(torque: float, max_torque: float) -> float:
    """The torque the amplifier delivers: the command clipped to [-max_torque, max_torque] [N m]."""
    if torque > max_torque:
        return max_torque
    if torque < -max_torque:
        return -max_torque
    return torque
