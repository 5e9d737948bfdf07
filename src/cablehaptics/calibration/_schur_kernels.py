"""Compiled kernels of the pose-eliminated (Schur) calibration solver.

The blocks of the arrowhead normal matrix H^T Q H (see :mod:`.schur`), their pose elimination and
the back-substitution, each as one pass over the poses: O(n m G) work and no (n, m, G)
temporaries, which is what bounds the numpy formulation at n = 100,000. Used by
:class:`~cablehaptics.calibration.schur.ReducedNormalEquations` when numba is installed; without
it the numpy formulation there runs instead (and the parity test compares the two).

Layouts (all float64, C order):

- ``e`` (n, m) residuals, ``g`` (n, m, 3) d e_ij / d p_j, ``c`` (n, m) d e_ij / d rho_i0.
- ``weights`` (n, m) robust-loss weights (read only if ``weighted``).
- ``slots`` (m, 4) int: the geometry parameter index of (a_ix, a_iy, a_iz, rho_i0) of cable i,
  or -1 for a component the gauge prescribes.
- ``V`` (G, G), ``W`` (G, n, 3) geometry-major (``W[q, j]`` is row q of W_j), ``U`` (n, 3, 3),
  ``b_geometry`` (G,), ``b_poses`` (n, 3).
"""

from __future__ import annotations

from .._jit import maybe_jit

__all__ = [
    "normal_blocks",
    "normal_matvec",
    "residual_terms",
    "schur_back_substitute",
    "schur_eliminate",
    "schur_reduce_rhs",
]


@maybe_jit
def normal_blocks(e, g, c, weights, weighted, slots, V, W, U, b_geometry, b_poses):
    """Accumulate the blocks of H^T Q H and H^T Q e into zeroed ``V``, ``W``, ``U``,
    ``b_geometry`` and ``b_poses``.

    The local derivative of e_ij with respect to cable i's (a_i, rho_i0) is (-g_ij, c_ij).
    """
    n, m = e.shape
    jl = [0.0, 0.0, 0.0, 0.0]
    for j in range(n):
        u11 = u12 = u13 = u22 = u23 = u33 = 0.0
        p1 = p2 = p3 = 0.0
        for i in range(m):
            gx = g[j, i, 0]
            gy = g[j, i, 1]
            gz = g[j, i, 2]
            w = weights[j, i] if weighted else 1.0
            we = w * e[j, i]
            jl[0] = -gx
            jl[1] = -gy
            jl[2] = -gz
            jl[3] = c[j, i]
            for a in range(4):
                q = slots[i, a]
                if q < 0:
                    continue
                wa = w * jl[a]
                b_geometry[q] += jl[a] * we
                for b in range(4):
                    r = slots[i, b]
                    if r >= 0:
                        V[q, r] += wa * jl[b]
                W[q, j, 0] = wa * gx
                W[q, j, 1] = wa * gy
                W[q, j, 2] = wa * gz
            u11 += w * gx * gx
            u12 += w * gx * gy
            u13 += w * gx * gz
            u22 += w * gy * gy
            u23 += w * gy * gz
            u33 += w * gz * gz
            p1 += gx * we
            p2 += gy * we
            p3 += gz * we
        U[j, 0, 0] = u11
        U[j, 0, 1] = u12
        U[j, 0, 2] = u13
        U[j, 1, 0] = u12
        U[j, 1, 1] = u22
        U[j, 1, 2] = u23
        U[j, 2, 0] = u13
        U[j, 2, 1] = u23
        U[j, 2, 2] = u33
        b_poses[j, 0] = p1
        b_poses[j, 1] = p2
        b_poses[j, 2] = p3


@maybe_jit
def schur_eliminate(U, W, damping, floor, u_inv, Y, S):
    """Eliminate the poses: U_j^-1 of the damped U_j into ``u_inv``, Y_j = W_j U_j^-1 into
    ``Y`` (geometry-major like ``W``), and subtract sum_j Y_j W_j^T from ``S`` (which holds the
    damped V on entry).

    The damped U_j adds ``damping * max(U_j[k, k], floor)`` to each diagonal entry.

    Returns:
        -1, or the index of the first pose whose damped U_j is singular (its determinant at most
        1e-14 of the cube of its trace, or not finite).
    """
    n = U.shape[0]
    G = W.shape[0]
    for j in range(n):
        a11 = U[j, 0, 0]
        a22 = U[j, 1, 1]
        a33 = U[j, 2, 2]
        if damping > 0.0:
            a11 += damping * max(a11, floor)
            a22 += damping * max(a22, floor)
            a33 += damping * max(a33, floor)
        a12 = U[j, 0, 1]
        a13 = U[j, 0, 2]
        a23 = U[j, 1, 2]
        c11 = a22 * a33 - a23 * a23
        c12 = a13 * a23 - a12 * a33
        c13 = a12 * a23 - a13 * a22
        det = a11 * c11 + a12 * c12 + a13 * c13
        trace = a11 + a22 + a33
        if not (det > 1e-14 * trace * trace * trace) or not (det < 1e300):
            return j
        inv_det = 1.0 / det
        i11 = c11 * inv_det
        i12 = c12 * inv_det
        i13 = c13 * inv_det
        i22 = (a11 * a33 - a13 * a13) * inv_det
        i23 = (a12 * a13 - a11 * a23) * inv_det
        i33 = (a11 * a22 - a12 * a12) * inv_det
        u_inv[j, 0, 0] = i11
        u_inv[j, 0, 1] = i12
        u_inv[j, 0, 2] = i13
        u_inv[j, 1, 0] = i12
        u_inv[j, 1, 1] = i22
        u_inv[j, 1, 2] = i23
        u_inv[j, 2, 0] = i13
        u_inv[j, 2, 1] = i23
        u_inv[j, 2, 2] = i33
        for q in range(G):
            w0 = W[q, j, 0]
            w1 = W[q, j, 1]
            w2 = W[q, j, 2]
            Y[q, j, 0] = w0 * i11 + w1 * i12 + w2 * i13
            Y[q, j, 1] = w0 * i12 + w1 * i22 + w2 * i23
            Y[q, j, 2] = w0 * i13 + w1 * i23 + w2 * i33
        for q in range(G):
            y0 = Y[q, j, 0]
            y1 = Y[q, j, 1]
            y2 = Y[q, j, 2]
            for r in range(q, G):
                s = y0 * W[r, j, 0] + y1 * W[r, j, 1] + y2 * W[r, j, 2]
                S[q, r] -= s
    for q in range(G):
        for r in range(q + 1, G):
            S[r, q] = S[q, r]
    return -1


@maybe_jit
def schur_reduce_rhs(Y, rhs_geometry, rhs_poses, out):
    """out = rhs_geometry - sum_j Y_j rhs_poses_j, the reduced system's right-hand side (G,)."""
    G, n, _ = Y.shape
    for q in range(G):
        total = rhs_geometry[q]
        for j in range(n):
            total -= (Y[q, j, 0] * rhs_poses[j, 0] + Y[q, j, 1] * rhs_poses[j, 1]
                      + Y[q, j, 2] * rhs_poses[j, 2])
        out[q] = total


@maybe_jit
def schur_back_substitute(u_inv, W, xg, rhs_poses, out):
    """The poses' solution x_j = U_j^-1 (rhs_poses_j - W_j^T xg) into ``out`` (n, 3)."""
    G, n, _ = W.shape
    for j in range(n):
        r0 = rhs_poses[j, 0]
        r1 = rhs_poses[j, 1]
        r2 = rhs_poses[j, 2]
        for q in range(G):
            x = xg[q]
            r0 -= W[q, j, 0] * x
            r1 -= W[q, j, 1] * x
            r2 -= W[q, j, 2] * x
        for k in range(3):
            out[j, k] = u_inv[j, k, 0] * r0 + u_inv[j, k, 1] * r1 + u_inv[j, k, 2] * r2


@maybe_jit
def normal_matvec(V, W, U, vg, vp, out_g, out_p):
    """The product of the arrowhead matrix [[V, W], [W^T, diag(U_j)]] with (vg (G,), vp (n, 3)):
    ``out_g`` = V vg + sum_j W_j vp_j, ``out_p[j]`` = W_j^T vg + U_j vp_j."""
    G, n, _ = W.shape
    for q in range(G):
        total = 0.0
        for r in range(G):
            total += V[q, r] * vg[r]
        out_g[q] = total
    for j in range(n):
        v0 = vp[j, 0]
        v1 = vp[j, 1]
        v2 = vp[j, 2]
        o0 = U[j, 0, 0] * v0 + U[j, 0, 1] * v1 + U[j, 0, 2] * v2
        o1 = U[j, 1, 0] * v0 + U[j, 1, 1] * v1 + U[j, 1, 2] * v2
        o2 = U[j, 2, 0] * v0 + U[j, 2, 1] * v1 + U[j, 2, 2] * v2
        for q in range(G):
            w0 = W[q, j, 0]
            w1 = W[q, j, 1]
            w2 = W[q, j, 2]
            out_g[q] += w0 * v0 + w1 * v1 + w2 * v2
            x = vg[q]
            o0 += w0 * x
            o1 += w1 * x
            o2 += w2 * x
        out_p[j, 0] = o0
        out_p[j, 1] = o1
        out_p[j, 2] = o2


@maybe_jit
def residual_terms(b, rho0, positions, measurements, squared, e, g, c):
    """Residuals and per-row derivatives of eqs. (6)-(9), (14) into ``e`` (n, m), ``g`` (n, m, 3)
    and ``c`` (n, m), from the effective anchors ``b`` (m, 3) = a_i - r_i [m], ``rho0`` (m,)
    [m], ``positions`` (n, 3) [m] and ``measurements`` (n, m) [m].

    ``squared`` False is the length residual |p_j - b_i| - (Delta rho_ij + rho_i0) with
    g = unit vector (zero where p_j = b_i) and c = -1; True is the squared residual of eq. (9)
    with g = 2 (p_j - b_i) and c = -2 (Delta rho_ij + rho_i0).
    """
    n, m = measurements.shape
    for j in range(n):
        px = positions[j, 0]
        py = positions[j, 1]
        pz = positions[j, 2]
        for i in range(m):
            vx = px - b[i, 0]
            vy = py - b[i, 1]
            vz = pz - b[i, 2]
            measured = measurements[j, i] + rho0[i]
            sq = vx * vx + vy * vy + vz * vz
            if squared:
                e[j, i] = sq - measured * measured
                g[j, i, 0] = 2.0 * vx
                g[j, i, 1] = 2.0 * vy
                g[j, i, 2] = 2.0 * vz
                c[j, i] = -2.0 * measured
            else:
                dist = sq**0.5
                e[j, i] = dist - measured
                inv = 1.0 / dist if dist > 0.0 else 0.0
                g[j, i, 0] = vx * inv
                g[j, i, 1] = vy * inv
                g[j, i, 2] = vz * inv
                c[j, i] = -1.0
