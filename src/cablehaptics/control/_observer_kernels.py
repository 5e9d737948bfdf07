"""Kernels of the stretch compensation's tension filter beyond its first stage.

Written in the numba-compatible subset of :mod:`cablehaptics._jit` (jitted when numba is present,
plain Python otherwise), called from :func:`._kernels.stretch_update`. The offsets come in as
arguments, so that this module needs nothing of :mod:`._kernels`.

The filter. With one stage (the round-2 compensation) the estimate t moves toward the target
tensions t* by t <- t + beta (t* - t), a first-order low-pass (beta = alpha, or less under the
passivity guard). With two stages, a first stage s <- s + alpha (t* - s) feeds the estimate,
t <- t + beta (s - t): two first-order low-passes in cascade, a critically damped second-order
filter. At the same settling time it has far less gain at the 10-60 Hz modes the compensation
must not feed (the hand on the wall, the platform on the cables): the linearised loop
(:func:`.stretch_observer.linearised_loop`) and docs/transparency.md.
"""

from __future__ import annotations

from .._jit import maybe_jit


@maybe_jit
def cascade_update(state, estimate0, stage0, target0, m, alpha, beta, stages):
    """One period of the tension filter, in place in ``state``.

    Args:
        state: The controller's state buffer.
        estimate0: Offset of the m tension estimates t [N] (what forward kinematics uses).
        stage0: Offset of the m first-stage values s [N] (used with two stages).
        target0: Offset of the m target tensions t* [N] of this period.
        m: Number of cables.
        alpha: The first stage's coefficient, 1 - exp(-2 pi f_c dt).
        beta: The estimate's coefficient (alpha, or the guard's share of it).
        stages: 1 or 2 (as a float from the parameter buffer).
    """
    if stages >= 2.0:
        for i in range(m):
            s = state[stage0 + i]
            state[estimate0 + i] += beta * (s - state[estimate0 + i])
            state[stage0 + i] = s + alpha * (state[target0 + i] - s)
    else:
        for i in range(m):
            state[estimate0 + i] += beta * (state[target0 + i] - state[estimate0 + i])
