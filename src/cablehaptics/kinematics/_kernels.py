"""Gauss-Newton forward kinematics as a kernel: the one implementation of the least-squares
inverse of eq. (1), rho_i = |p - b_i|, with the effective anchors b_i = a_i - r_i.

Written in the numba-compatible subset of :mod:`cablehaptics._jit`: jitted when numba is present,
plain Python (on lists or tuples) otherwise. Called by :class:`~cablehaptics.kinematics.Mechanism`
(``fk_floats``, ``fk_floats_jacobian``, ``solve_forward_kinematics``) and by the control step's
``fk_stage`` (:mod:`cablehaptics.control._kernels`), which numba compiles together with it.

Each iteration solves the normal equations (J^T J) s = -J^T e of the residuals
e_i = |p - b_i| - rho_i, with the rows u_i^T of J (eq. 4), by the adjugate of the symmetric 3x3
matrix, and moves p by s.
"""

from __future__ import annotations

import math

from .._jit import maybe_jit

__all__ = [
    "FK_FAILED",
    "FK_OK",
    "FK_SINGULAR",
    "QUADRATIC_EE",
    "QUADRATIC_STEP2",
    "gauss_newton_fk",
]

#: Early-exit thresholds of the Gauss-Newton loop: squared step [m^2] and mean squared residual
#: [m^2] below which quadratic convergence makes the next step negligible.
QUADRATIC_STEP2 = 1e-12
QUADRATIC_EE = 1e-8
#: Squared step [m^2] accepted when the iteration limit is reached (slow, linear convergence on
#: inconsistent lengths): a nanometre.
_SLOW_STEP2 = 1e-18
#: Smallest determinant of J^T J taken as non-singular.
_MIN_DET = 1e-14

#: Status: converged.
FK_OK = 0
#: Status: no convergence within the iteration limit (or a non-finite iterate); the unit vectors
#: and (J^T J)^-1 of the last iterate are written.
FK_FAILED = 1
#: Status: the last iterate lies on an effective anchor (rho_i = 0) or J^T J is singular there;
#: (J^T J)^-1 is not written, the unit vectors only up to the failing cable.
FK_SINGULAR = 2


@maybe_jit
def gauss_newton_fk(lengths, anchors, a0, m, x, y, z, tol, max_iterations, linearised, work, w0):
    """Warm-started Gauss-Newton forward kinematics.

    Converged when the step is below ``tol``, or when it is below 1 um with the lengths
    consistent to 0.1 mm (:data:`QUADRATIC_STEP2`, :data:`QUADRATIC_EE`), where quadratic
    convergence leaves an error of order step^2 / rho, far below ``tol``. At the iteration
    limit a nanometre step is accepted (slow, linear convergence on inconsistent lengths).

    Args:
        lengths: Cable lengths rho [m], m floats.
        anchors: Float buffer holding the effective anchors b_i (base frame [m]) as
            ``anchors[a0 + 3 i:a0 + 3 i + 3]``.
        a0: Offset of b_0 in ``anchors``.
        m: Number of cables.
        x, y, z: Starting platform position in the base frame [m].
        tol: Convergence threshold on the step length [m].
        max_iterations: Iteration limit.
        linearised: On an early exit, report the residual at the answer linearised,
            |e + J s|^2 = |e|^2 + (J^T e) . s (exact to second order in s), instead of the
            residual |e| of the iterate one step before the answer.
        work: Float buffer receiving, if ``w0 >= 0``, the six distinct entries
            (xx, xy, xz, yy, yz, zz) of (J^T J)^-1 at ``work[w0:w0 + 6]`` and the unit vectors
            u_i (rows of J, base frame) at ``work[w0 + 6 + 3 i:w0 + 9 + 3 i]``, both of the last
            iterate (one step before the answer).
        w0: Offset in ``work``, or -1 to write nothing.

    Returns:
        ``(x, y, z, rms, iterations, status)``: the position in the base frame [m], the RMS
        length residual [m] (infinite on :data:`FK_SINGULAR` or a non-finite iterate), the
        iterations taken and :data:`FK_OK`, :data:`FK_FAILED` or :data:`FK_SINGULAR`.
    """
    store = w0 >= 0
    tol2 = tol * tol
    step2 = math.inf
    c11 = c12 = c13 = c22 = c23 = c33 = 0.0
    iteration = 0
    while iteration < max_iterations:
        iteration += 1
        # Normal equations (J^T J) s = -J^T e, accumulated in floats.
        a11 = a12 = a13 = a22 = a23 = a33 = 0.0
        g1 = g2 = g3 = 0.0
        ee = 0.0
        k = a0
        for i in range(m):
            dx = x - anchors[k]
            dy = y - anchors[k + 1]
            dz = z - anchors[k + 2]
            k += 3
            rho = math.sqrt(dx * dx + dy * dy + dz * dz)
            if rho == 0.0:
                return x, y, z, math.inf, iteration, FK_SINGULAR
            inv = 1.0 / rho
            ux = dx * inv
            uy = dy * inv
            uz = dz * inv
            if store:
                u = w0 + 6 + 3 * i
                work[u] = ux
                work[u + 1] = uy
                work[u + 2] = uz
            e = rho - lengths[i]
            a11 += ux * ux
            a12 += ux * uy
            a13 += ux * uz
            a22 += uy * uy
            a23 += uy * uz
            a33 += uz * uz
            g1 += ux * e
            g2 += uy * e
            g3 += uz * e
            ee += e * e
        # Solve the symmetric 3x3 system by its adjugate (Cramer's rule).
        c11 = a22 * a33 - a23 * a23
        c12 = a13 * a23 - a12 * a33
        c13 = a12 * a23 - a13 * a22
        det = a11 * c11 + a12 * c12 + a13 * c13
        if not det > _MIN_DET:
            return x, y, z, math.inf, iteration, FK_SINGULAR
        inv_det = 1.0 / det
        c11 *= inv_det
        c12 *= inv_det
        c13 *= inv_det
        c22 = (a11 * a33 - a13 * a13) * inv_det
        c23 = (a12 * a13 - a11 * a23) * inv_det
        c33 = (a11 * a22 - a12 * a12) * inv_det
        sx = -(c11 * g1 + c12 * g2 + c13 * g3)
        sy = -(c12 * g1 + c22 * g2 + c23 * g3)
        sz = -(c13 * g1 + c23 * g2 + c33 * g3)
        x += sx
        y += sy
        z += sz
        step2 = sx * sx + sy * sy + sz * sz
        if step2 <= tol2 or (step2 <= QUADRATIC_STEP2 and ee <= QUADRATIC_EE * m):
            if linearised:
                ee = ee + g1 * sx + g2 * sy + g3 * sz
            rms = math.sqrt(ee / m) if ee > 0.0 else 0.0
            if store:
                _store_inverse(work, w0, c11, c12, c13, c22, c23, c33)
            return x, y, z, rms, iteration, FK_OK
    if store:
        _store_inverse(work, w0, c11, c12, c13, c22, c23, c33)
    if not math.isfinite(x + y + z):
        return x, y, z, math.inf, max_iterations, FK_FAILED
    # Slow (linear) convergence on inconsistent lengths: accept a nanometre step.
    total = 0.0
    k = a0
    for i in range(m):
        dx = x - anchors[k]
        dy = y - anchors[k + 1]
        dz = z - anchors[k + 2]
        k += 3
        e = math.sqrt(dx * dx + dy * dy + dz * dz) - lengths[i]
        total += e * e
    rms = math.sqrt(total / m)
    status = FK_OK if step2 <= _SLOW_STEP2 else FK_FAILED
    return x, y, z, rms, max_iterations, status


@maybe_jit
def _store_inverse(work, w0, c11, c12, c13, c22, c23, c33):
    work[w0] = c11
    work[w0 + 1] = c12
    work[w0 + 2] = c13
    work[w0 + 3] = c22
    work[w0 + 4] = c23
    work[w0 + 5] = c33
