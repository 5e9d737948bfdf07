"""Kernels of the stretch compensation's tension filter beyond its first stage.

Written in the numba-compatible subset of :mod:`cablehaptics._jit` (jitted when numba is present,
plain Python otherwise), called from :func:`._kernels.stretch_update`. The offsets come in as
arguments, so that this module needs nothing of :mod:`._kernels`.

The filter. With one stage (the round-2 compensation) the estimate t moves toward the target
tensions t* by t <- t + beta (t* - t), a first-order low-pass (beta = alpha, or less under the
passivity guard). With two stages, the user's share of the target goes through two first-order
low-passes in cascade, a critically damped second-order filter (:func:`cascade_update`). At the
same settling time it has far less gain at the 10-60 Hz modes the compensation must not feed
(the hand on the wall, the platform on the cables): the linearised loop
(:func:`.stretch_observer.linearised_loop`) and docs/transparency.md.
"""

from __future__ import annotations

from .._jit import maybe_jit


@maybe_jit
def cascade_update(state, estimate0, stage0, target0, m, alpha, beta, stages, gamma,
                   damped=0.0, a11=0.0, a12=0.0, a21=0.0, a22=0.0):
    """One period of the tension filter, in place in ``state``.

    One stage: t <- t + beta (t* - t). Two stages: the target splits into the tensions that
    hold the platform with no user force at this pose, t*_0 (the weight and the pretension's
    distribution; a function of the measured pose, outside the loop through the hand and the
    wall), and the user's share. t*_0 has a first-order low-pass of its own,
    b <- b + gamma (t*_0 - b) (10 Hz by default); the user's share x = t* - b goes through two
    stages in cascade, s <- s + alpha (x - s) and u <- u + beta (s - u); the estimate is
    t = b + u. Measured on the bouncing ball (no user force; lumped plant): t*_0 through the two
    5 Hz stages as well raised the apexes by up to 15 %, t*_0 unfiltered lowered them by up
    to 5.7 %, b at 10 Hz leaves them within 2.8 % of the ideal ball.

    Damped (``damped`` != 0, ``stretch_filter_damping`` zeta < 1): the user's share goes
    through the second-order low-pass w_n^2 / (s^2 + 2 zeta w_n s + w_n^2) instead, as the two
    stages tau s_dot = (1 + k) x - s - k u, tau u_dot = s - u with tau = 1 / (zeta w_n) and
    k = 1 / zeta^2 - 1, discretised exactly for x held over the period:
    (s, u) <- A (s, u) + (I - A)(x, x), A = ((a11, a12), (a21, a22)) (the controller computes
    it); under the guard the step of u is scaled by beta / alpha.

    Args:
        state: The controller's state buffer.
        estimate0: Offset of the m tension estimates t [N] (what forward kinematics uses).
        stage0: Offset of the filter's 4 m floats: the first stage s, the filtered user's share
            u, t*_0 of this period [N] (the caller writes it there) and its low-passed value.
        target0: Offset of the m target tensions t* [N] of this period.
        m: Number of cables.
        alpha: The first stage's coefficient, 1 - exp(-2 pi f_c dt).
        beta: The second stage's (alpha, or the guard's share of it).
        stages: 1 or 2 (as a float from the parameter buffer).
        gamma: The coefficient of t*_0's own first-order low-pass (two stages; 1: none), whose
            value is the 4th block of m floats at ``stage0``.
        damped: Non-zero for the damped second-order filter (two stages).
        a11, a12, a21, a22: Its transition matrix over one period.
    """
    if stages >= 2.0:
        share = beta / alpha if alpha > 0.0 else 1.0
        for i in range(m):
            base = state[stage0 + 3 * m + i]
            base += gamma * (state[stage0 + 2 * m + i] - base)
            state[stage0 + 3 * m + i] = base
            s = state[stage0 + i]
            u_old = state[stage0 + m + i]
            x = state[target0 + i] - base
            if damped != 0.0:
                u = u_old + share * (a21 * s + a22 * u_old + (1.0 - a21 - a22) * x - u_old)
                state[stage0 + i] = a11 * s + a12 * u_old + (1.0 - a11 - a12) * x
            else:
                u = u_old + beta * (s - u_old)
                state[stage0 + i] = s + alpha * (x - s)
            state[stage0 + m + i] = u
            state[estimate0 + i] = base + u
    else:
        for i in range(m):
            state[estimate0 + i] += beta * (state[target0 + i] - state[estimate0 + i])
