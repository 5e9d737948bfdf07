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
    "POSE_BAD_INPUT",
    "POSE_OK",
    "POSE_ON_ANCHOR",
    "QUADRATIC_EE",
    "QUADRATIC_STEP2",
    "gauss_newton_fk",
    "pose_forward_kinematics",
    "pose_jacobian",
    "pose_lengths",
    "poses_forward_kinematics",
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


# ---------------------------------------------------------------------- one pose, public calls
#: Status of the one-pose kernels: done.
POSE_OK = 0
#: Status: an input is not finite (or a length is negative).
POSE_BAD_INPUT = 1
#: Status: the position lies on an effective anchor (J undefined there).
POSE_ON_ANCHOR = 2


@maybe_jit
def pose_lengths(anchors, m, p, out):
    """Cable lengths rho_i = |p - b_i| at one pose, eq. (1), into ``out[0:m]`` [m].

    Args:
        anchors: Effective anchors b_i, flat (b_0x, b_0y, b_0z, b_1x, ...), base frame [m].
        m: Number of cables.
        p: Platform position P, base frame [m], 3 floats.
        out: Float buffer of at least m entries.

    A non-finite p gives non-finite lengths, as the batched path does.
    """
    x = p[0]
    y = p[1]
    z = p[2]
    k = 0
    for i in range(m):
        dx = x - anchors[k]
        dy = y - anchors[k + 1]
        dz = z - anchors[k + 2]
        k += 3
        out[i] = math.sqrt(dx * dx + dy * dy + dz * dz)


@maybe_jit
def pose_jacobian(anchors, m, p, out):
    """The Jacobian of eq. (4) at one pose, rows u_i = (p - b_i) / rho_i, into the (m, 3) array
    ``out`` (base frame, dimensionless).

    Returns:
        :data:`POSE_OK`, :data:`POSE_BAD_INPUT` if p is not finite, or :data:`POSE_ON_ANCHOR` if
        p coincides with an effective anchor.
    """
    x = p[0]
    y = p[1]
    z = p[2]
    if not math.isfinite(x + y + z):
        return POSE_BAD_INPUT
    k = 0
    for i in range(m):
        dx = x - anchors[k]
        dy = y - anchors[k + 1]
        dz = z - anchors[k + 2]
        k += 3
        rho = math.sqrt(dx * dx + dy * dy + dz * dz)
        if rho == 0.0:
            return POSE_ON_ANCHOR
        inv = 1.0 / rho
        out[i, 0] = dx * inv
        out[i, 1] = dy * inv
        out[i, 2] = dz * inv
    return POSE_OK


@maybe_jit
def pose_forward_kinematics(lengths, anchors, m, guess, cold, pinv, squares, tol,
                            max_iterations, out):
    """Forward kinematics of one pose, the public call's whole work in one kernel.

    Checks the lengths (finite, non-negative), starts from ``guess`` or, if ``cold``, from the
    exact linear solution of the differences of squared lengths
    2 (b_i - b_0) . p = |b_i|^2 - |b_0|^2 - (rho_i^2 - rho_0^2), i = 1..m-1, solved with its
    pseudo-inverse ``pinv`` (3 x (m - 1), row-major), then runs :func:`gauss_newton_fk` and
    writes the answer p (base frame [m]) to ``out[0:3]`` and the per-cable residuals
    rho_i(p) - lengths_i [m] at the answer to ``out[3:3 + m]``.

    Args:
        lengths: Cable lengths rho [m], m floats.
        anchors: Effective anchors b_i, flat, base frame [m].
        m: Number of cables.
        guess: Starting position, base frame [m], 3 floats (ignored if ``cold``).
        cold: Start from the linear solution instead of ``guess``.
        pinv: Pseudo-inverse of the linear system's matrix, flat, 3 (m - 1) floats.
        squares: |b_i|^2 [m^2], m floats.
        tol: Convergence threshold on the Gauss-Newton step [m].
        max_iterations: Iteration limit.
        out: Float buffer of at least 3 + m entries.

    Returns:
        ``(status, rms, iterations)``: :data:`FK_OK`, :data:`FK_FAILED` or :data:`FK_SINGULAR`
        from :func:`gauss_newton_fk`, or ``-1`` for a bad input (a length not finite or
        negative, or a guess not finite); the RMS of the residuals at the answer [m] (infinite
        on :data:`FK_SINGULAR`); the iterations taken.
    """
    for i in range(m):
        r = lengths[i]
        if not (math.isfinite(r) and r >= 0.0):
            return -1, math.inf, 0
    if cold:
        r0 = lengths[0] * lengths[0]
        x = 0.0
        y = 0.0
        z = 0.0
        n = m - 1
        for i in range(n):
            rhs = squares[i + 1] - squares[0] - (lengths[i + 1] * lengths[i + 1] - r0)
            x += pinv[i] * rhs
            y += pinv[n + i] * rhs
            z += pinv[2 * n + i] * rhs
    else:
        x = guess[0]
        y = guess[1]
        z = guess[2]
        if not math.isfinite(x + y + z):
            return -1, math.inf, 0
    x, y, z, rms, iterations, status = gauss_newton_fk(
        lengths, anchors, 0, m, x, y, z, tol, max_iterations, False, out, -1
    )
    out[0] = x
    out[1] = y
    out[2] = z
    if status == FK_SINGULAR:
        return status, rms, iterations
    total = 0.0
    k = 0
    for i in range(m):
        dx = x - anchors[k]
        dy = y - anchors[k + 1]
        dz = z - anchors[k + 2]
        k += 3
        e = math.sqrt(dx * dx + dy * dy + dz * dz) - lengths[i]
        out[3 + i] = e
        total += e * e
    return status, math.sqrt(total / m), iterations


@maybe_jit
def poses_forward_kinematics(lengths, anchors, m, pinv, squares, tol, max_iterations, out):
    """Cold-started forward kinematics of many poses: row j of ``lengths`` (n, m) [m] gives
    ``out[j]`` (n, 3), base frame [m], as :func:`pose_forward_kinematics` does for one pose.

    A pose whose iteration fails keeps its last iterate (its residual shows it).
    """
    n = lengths.shape[0]
    n1 = m - 1
    for j in range(n):
        row = lengths[j]
        r0 = row[0] * row[0]
        x = 0.0
        y = 0.0
        z = 0.0
        for i in range(n1):
            rhs = squares[i + 1] - squares[0] - (row[i + 1] * row[i + 1] - r0)
            x += pinv[i] * rhs
            y += pinv[n1 + i] * rhs
            z += pinv[2 * n1 + i] * rhs
        x, y, z, _rms, _iterations, _status = gauss_newton_fk(
            row, anchors, 0, m, x, y, z, tol, max_iterations, False, out, -1
        )
        out[j, 0] = x
        out[j, 1] = y
        out[j, 2] = z
