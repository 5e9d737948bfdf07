"""The control step's math as kernels: the one implementation of Section IV-A's per-step code.

Written in the numba-compatible subset of :mod:`cablehaptics._jit`: jitted when numba is present,
plain Python (on lists) otherwise. :class:`~cablehaptics.control.AdmittanceModel` and
:class:`~cablehaptics.control.AdmittanceController` are thin wrappers around these functions; the
module docstrings of ``admittance.py`` and ``controller.py`` give the equations.

Buffers of :func:`control_step` (flat float buffers, preallocated by the controller):

- ``prm``: the parameters, at the ``P_*`` indices, then the m effective anchors b_i = a_i - r_i
  (base frame [m]) from :data:`P_ANCHORS`;
- ``state``: the last position ``[S_X:S_X + 3]`` and the one before ``[S_PX:S_PX + 3]`` [m]
  (the warm start extrapolates them), then scratch: (J^T J)^-1 ``[S_INV:S_INV + 6]`` and the rows
  u_i of J ``[S_UNITS:S_UNITS + 3 m]`` of forward kinematics' last iterate;
- ``out``: what the step computed, at the ``O_*`` indices, then four blocks of m floats: rho_dot_d,
  the unsaturated torques, the torques, the feed-forward tensions.

Cable-stretch compensation (:func:`stretch_lengths`, :func:`stretch_update`) keeps its numbers
after the blocks above, so that the fixed indices do not move: in ``prm`` from
``T0 = P_ANCHORS + 3 m`` (:func:`stretch_base`): the on flag, 1 / EA_c [1/N], the low-pass
coefficient, the tracking torque floor's flag and gain (in units of K_p), the m free-length
offsets c_i [m], then the handle mass m_h [kg], the dead band [N], the guard's flag and its
energy tolerance [J], the number of filter stages (1 or 2, :mod:`._observer_kernels`) and
the two-stage filter's no-force share's low-pass coefficient; in
``state`` from ``U0 = S_UNITS + 3 m``: the m low-passed tension estimates [N], the m corrected
lengths [m] forward kinematics solves for, a flag (1 once a step has completed since the reset,
:func:`torque_floor`), m floats of scratch, then the passivity observer's and guard's
``GUARD_SIZE`` floats (``G_*``, :func:`stretch_observe`), then the two-stage filter's 4 m
floats (:func:`._observer_kernels.cascade_update`). All of it is in ``state``, which the fused
path saves and restores whole for a rollback.
"""

from __future__ import annotations

import math

from .._jit import maybe_jit
from ..environment._world import world_contact
from ..kinematics._kernels import FK_OK, gauss_newton_fk
from ._observer_kernels import cascade_update

# Parameter indices of ``prm``.
P_M = 0  # number of cables m
P_DT = 1  # control period [s]
P_KP = 2  # K_p [N m s/m]
P_TAU_MIN = 3  # [N m]
P_TAU_MAX = 4  # [N m]
P_MASS = 5  # m_p [kg]
P_C = 6  # c [N s/m]
P_FREE_GAIN = 7  # phi(c / m_p) / m_p [s/kg]
P_PHI_FREE = 8  # phi(c / m_p) [s]
P_EXACT = 9  # 1: exact integration, 0: semi-implicit Euler
P_GRAVITY = 10  # f_g, 3 floats [N]
P_STATIC = 13  # 1: force feed-forward on
P_T_REF = 14  # t_ref [N]
P_T_LO = 15  # t_min [N]
P_T_HI = 16  # t_max [N]
P_RADIUS = 17  # reel radius [m]
P_WEIGHT_Z = 18  # -M g if the weight is fed forward, else 0 [N]
P_STATIC_FS = 19  # 1 if the sensor force is fed forward, else 0
P_INERTIAL_MASS = 20  # m if the inertial term is on, else 0 [kg]
P_REEL = 21  # 1: reel-inertia feed-forward on
P_REEL_GAIN = 22  # I / radius [kg m]
P_PLATFORM = 23  # 1: least-norm platform feed-forward on
P_PLATFORM_GAIN = 24  # radius m [kg m]
P_FK_TOL = 25  # [m]
P_FK_MAX = 26  # iteration limit
P_OBJECTS = 27  # number of objects of the packed scene
P_ANCHORS = 28
# State indices of ``state``.
S_X = 0
S_PX = 3
S_INV = 6
S_UNITS = 12  # = S_INV + 6: gauss_newton_fk writes the units after the inverse
# Output indices of ``out``.
O_POS = 0
O_VEL = 3
O_CONTACT = 6
O_FORCE = 9
O_COUNT = 12
O_DEPTH = 13
O_RMS = 14
O_ITER = 15
O_CABLES = 16

OK = 0
FK_FAILED = 1
# The stretch compensation's observer and guard state, ``state[G0:G0 + GUARD_SIZE]`` with
# G0 = U0 + 3 m + 1 (after the estimate's scratch): the observed energy [J], the last observed
# handle position [m] and sensor force [N], a started flag, the last contact count, and the
# guard's last step fraction beta.
G_ENERGY = 0
G_POS = 1
G_FORCE = 4
G_STARTED = 7
G_COUNT = 8
G_BETA = 9
GUARD_SIZE = 10


@maybe_jit
def phi(a, dt):
    """phi(a) = int_0^dt exp(-a s) ds = (1 - exp(-a dt)) / a [s], with phi(0) = dt."""
    if a == 0.0:
        return dt
    return -math.expm1(-a * dt) / a


@maybe_jit
def symmetric_eigen_floats(axx, axy, axz, ayy, ayz, azz):
    """Cyclic Jacobi eigen-decomposition of a symmetric 3x3 matrix.

    Returns:
        12 floats: the three eigenvalues, then the three unit eigenvectors (x, y, z each).
    """
    a = [axx, axy, axz, axy, ayy, ayz, axz, ayz, azz]  # row-major 3x3
    v = [1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0]
    scale = axx * axx + ayy * ayy + azz * azz + 2.0 * (axy * axy + axz * axz + ayz * ayz)
    for _sweep in range(32):
        off = a[1] * a[1] + a[2] * a[2] + a[5] * a[5]
        if off <= 1e-36 * scale or off == 0.0:
            break
        for pair in range(3):
            p = 0 if pair < 2 else 1
            q = 1 if pair == 0 else 2
            apq = a[3 * p + q]
            if apq == 0.0:
                continue
            theta = (a[3 * q + q] - a[3 * p + p]) / (2.0 * apq)
            t = math.copysign(1.0, theta) / (abs(theta) + math.hypot(theta, 1.0))
            cos = 1.0 / math.sqrt(t * t + 1.0)
            sin = t * cos
            for k in range(3):  # A <- A P
                akp = a[3 * k + p]
                akq = a[3 * k + q]
                a[3 * k + p] = cos * akp - sin * akq
                a[3 * k + q] = sin * akp + cos * akq
            for k in range(3):  # A <- P^T A
                apk = a[3 * p + k]
                aqk = a[3 * q + k]
                a[3 * p + k] = cos * apk - sin * aqk
                a[3 * q + k] = sin * apk + cos * aqk
            a[3 * p + q] = 0.0
            a[3 * q + p] = 0.0
            for k in range(3):  # V <- V P
                vkp = v[3 * k + p]
                vkq = v[3 * k + q]
                v[3 * k + p] = cos * vkp - sin * vkq
                v[3 * k + q] = sin * vkp + cos * vkq
    return (
        a[0], a[4], a[8],
        v[0], v[3], v[6],
        v[1], v[4], v[7],
        v[2], v[5], v[8],
    )  # fmt: skip


@maybe_jit
def semi_implicit_step(vx, vy, vz, fx, fy, fz, m, c, dt, sxx, sxy, sxz, syy, syz, szz):
    """Solve (m 1 + dt C) v' = m v + dt f, C = c 1 + S, by the adjugate of the 3x3 matrix."""
    a11 = m + dt * (c + sxx)
    a22 = m + dt * (c + syy)
    a33 = m + dt * (c + szz)
    a12 = dt * sxy
    a13 = dt * sxz
    a23 = dt * syz
    bx = m * vx + dt * fx
    by = m * vy + dt * fy
    bz = m * vz + dt * fz
    c11 = a22 * a33 - a23 * a23
    c12 = a13 * a23 - a12 * a33
    c13 = a12 * a23 - a13 * a22
    c22 = a11 * a33 - a13 * a13
    c23 = a12 * a13 - a11 * a23
    c33 = a11 * a22 - a12 * a12
    inv = 1.0 / (a11 * c11 + a12 * c12 + a13 * c13)
    return (
        (c11 * bx + c12 * by + c13 * bz) * inv,
        (c12 * bx + c22 * by + c23 * bz) * inv,
        (c13 * bx + c23 * by + c33 * bz) * inv,
    )


@maybe_jit
def admittance_step(
    vx, vy, vz, fx, fy, fz, m, c, dt, sxx, sxy, sxz, syy, syz, szz, rank, exact, free_gain,
    phi_free,
):
    """One step of eq. (19) with C = c 1 + S for f held over dt; the new velocity (3 floats).

    ``rank``: 0 for S = 0, 1 for S = c_w n n^T with a unit n, else a general symmetric S.
    ``free_gain`` = phi(c/m)/m and ``phi_free`` = phi(c/m) for this dt (exact method).
    """
    if rank == 0 or (rank == 1 and sxx + syy + szz == 0.0):
        if exact:
            # Phi = phi(c/m) 1: v + phi/m (f - c v)
            k = free_gain
        else:
            k = dt / (m + dt * c)
        return vx + k * (fx - c * vx), vy + k * (fy - c * vy), vz + k * (fz - c * vz)
    if not exact:
        return semi_implicit_step(vx, vy, vz, fx, fy, fz, m, c, dt, sxx, sxy, sxz, syy, syz, szz)
    # Residual force w = f - C v [N], with C = c 1 + S, eq. (17) times m_p.
    wx = fx - c * vx - (sxx * vx + sxy * vy + sxz * vz)
    wy = fy - c * vy - (sxy * vx + syy * vy + syz * vz)
    wz = fz - c * vz - (sxz * vx + syz * vy + szz * vz)
    inv_m = 1.0 / m
    if rank == 1:
        # Phi = phi1 1 + (phi2 - phi1) S / c_w with c_w = trace(S)
        cw = sxx + syy + szz
        phi1 = phi_free
        phi2 = phi((c + cw) * inv_m, dt)
        k1 = phi1 * inv_m
        k2 = (phi2 - phi1) * inv_m / cw
        return (
            vx + k1 * wx + k2 * (sxx * wx + sxy * wy + sxz * wz),
            vy + k1 * wy + k2 * (sxy * wx + syy * wy + syz * wz),
            vz + k1 * wz + k2 * (sxz * wx + syz * wy + szz * wz),
        )
    # Phi = sum_k phi(lambda_k / m) e_k e_k^T over the eigenpairs of C
    e = symmetric_eigen_floats(c + sxx, sxy, sxz, c + syy, syz, c + szz)
    for k in range(3):
        ex = e[3 + 3 * k]
        ey = e[4 + 3 * k]
        ez = e[5 + 3 * k]
        gain = phi(e[k] * inv_m, dt) * inv_m * (ex * wx + ey * wy + ez * wz)
        vx += gain * ex
        vy += gain * ey
        vz += gain * ez
    return vx, vy, vz


@maybe_jit
def stretch_base(m):
    """Offsets (T0 in ``prm``, U0 in ``state``) of the stretch-compensation numbers."""
    return P_ANCHORS + 3 * m, S_UNITS + 3 * m


@maybe_jit
def stretch_lengths(lengths, prm, state):
    """The geometric cable lengths forward kinematics solves for [m], in ``state[U0 + m:]``.

    The encoders measure the reels: l_i = rho_i0 + radius theta_i, with rho_i0 the geometric
    length at encoder initialisation, where the tension was t_i0. The free length is then
    L_i = l_i - c_i with c_i = rho_i0 t_i0 / (EA + t_i0), and the cable, stretched by the tension
    t_i, is L_i (1 + t_i / EA) long: the correction d_i = L_i (1 + t_i / EA) - l_i. Only its
    share in the range of J moves the platform; the rest (the null space of J^T, for m = 4 one
    direction) changes no position forward kinematics can find, only its residual, which the
    supervisor reads to detect slack cables. So the lengths are l + J (J^T J)^-1 J^T d, with J of
    the last step's forward kinematics (in ``state``): the same position to first order, and the
    residual of the encoders alone, even when the estimate is wrong (a saturated sensor while the
    supervisor holds tau_min). With the compensation off, the lengths are l exactly.
    """
    m = int(prm[P_M])
    t0, u0 = stretch_base(m)
    on = prm[t0] != 0.0 and state[u0 + 2 * m] != 0.0
    inv_ea = prm[t0 + 1]
    gx = gy = gz = 0.0
    for i in range(m):
        state[u0 + m + i] = lengths[i]
        if on:
            d = (lengths[i] - prm[t0 + 5 + i]) * (1.0 + state[u0 + i] * inv_ea) - lengths[i]
            u = S_UNITS + 3 * i
            gx += state[u] * d
            gy += state[u + 1] * d
            gz += state[u + 2] * d
    if on:
        sx = state[S_INV] * gx + state[S_INV + 1] * gy + state[S_INV + 2] * gz
        sy = state[S_INV + 1] * gx + state[S_INV + 3] * gy + state[S_INV + 4] * gz
        sz = state[S_INV + 2] * gx + state[S_INV + 4] * gy + state[S_INV + 5] * gz
        # a failed forward kinematics (non-finite lengths) leaves a non-finite J in the
        # scratch: correct nothing this step, so that the next good lengths solve again
        if not abs(sx) + abs(sy) + abs(sz) < math.inf:
            return state[u0 + m : u0 + 2 * m]
        for i in range(m):
            u = S_UNITS + 3 * i
            state[u0 + m + i] += state[u] * sx + state[u + 1] * sy + state[u + 2] * sz
    return state[u0 + m : u0 + 2 * m]


@maybe_jit
def stretch_update(prm, state, out, fsx, fsy, fsz, ax, ay, az, vx, vy, vz):
    """Move the tension estimate toward this step's static tensions [N], within the guard.

    The target is the tensions that balance the user's force and the platform's weight: what the
    cables carry while the user presses. That is the force feed-forward's distribution
    (:func:`static_tensions`, closest to t_ref within the bounds) of h = f_s + m_h a + M g: the
    sensor reading f_s less the handle's inertia it reads (-m_h a, m_h = ``prm[T0 + 5 + m]``,
    ``sensor.handle_mass``, a the model's acceleration (ax, ay, az) [m/s^2], base frame), with no
    inertial share of the platform. The filter is first order, t <- t + beta (t_target - t),
    beta = alpha = 1 - exp(-2 pi f_c dt). Fast changes are left out on purpose: within a 20 ms
    contact the platform lags the drums through the cables (the platform-on-cables mode,
    ~55 Hz), and compensating that part shows the controller the lagging platform, a delayed
    spring that gives energy (measured: a bouncing ball 80 % too high with the inertial share
    compensated). The target is computed into the scratch ``state[U0 + 2 m + 1:U0 + 3 m + 1]``.

    The guard (``prm[T0 + 7 + m]``, docs/transparency.md). A step of the estimate moves forward
    kinematics' position by beta s, s = (J^T J)^-1 J^T dd with dd_i = (l_i - c_i) (t_target_i -
    t_i) / EA_c [m]; the wall then pushes the handle back by about as much, so closing the whole
    lag costs the user's side f_s . s [J]: with a wall stiffer than the structure, a lagging
    estimate that rises under a high force and falls under a low one gives that energy away.
    The budget is the energy the observer (:func:`stretch_observe`) finds in the device less
    what a passive wall may give back of it (the model's kinetic energy m_p |x_dot|^2 / 2 [J],
    x_dot = (vx, vy, vz) [m/s], and the wall's spring energy |f_c| depth / 2), plus a tolerance
    ``prm[T0 + 8 + m]`` [J]. The filter's step is taken while the budget covers closing the
    whole lag at the present force, and scaled by budget / (f_s . s) otherwise (held while
    there is none): under a fast strike the estimate waits, and catches up once the force has
    settled, when that costs little. A step that gives energy back is the filter's. In a
    steady press no energy moves and the estimate settles fully: the static felt stiffness is
    the unguarded one.
    """
    m = int(prm[P_M])
    t0, u0 = stretch_base(m)
    if prm[t0] == 0.0:
        return
    mh = prm[t0 + 5 + m]
    scratch = u0 + 2 * m + 1
    # the user's force, its magnitude shrunk by the dead band f_0 (``prm[T0 + 6 + m]``)
    ux = fsx + mh * ax
    uy = fsy + mh * ay
    uz = fsz + mh * az
    norm = math.sqrt(ux * ux + uy * uy + uz * uz)
    band = prm[t0 + 6 + m]
    keep = 0.0 if norm <= band else 1.0 - band / norm
    static_tensions(
        prm, state, S_UNITS, state, S_INV, keep * ux, keep * uy, keep * uz,
        0.0, 0.0, 0.0, state, scratch,
    )
    alpha = prm[t0 + 2]
    inv_ea = prm[t0 + 1]
    # s: the shift of forward kinematics' position that the whole step to the target makes
    gx = gy = gz = 0.0
    for i in range(m):
        dd = (state[u0 + m + i] - prm[t0 + 5 + i]) * (state[scratch + i] - state[u0 + i]) * inv_ea
        u = S_UNITS + 3 * i
        gx += state[u] * dd
        gy += state[u + 1] * dd
        gz += state[u + 2] * dd
    sx = _inv_row(state, 0, gx, gy, gz)
    sy = _inv_row(state, 1, gx, gy, gz)
    sz = _inv_row(state, 2, gx, gy, gz)
    # the observer's handle position: forward kinematics' (with the estimate before the step)
    # plus s, i.e. with the unfiltered estimate
    e = stretch_observe(
        prm, state, out[O_POS] + sx, out[O_POS + 1] + sy, out[O_POS + 2] + sz, fsx, fsy, fsz,
        vx, vy, vz, out[O_COUNT],
    )
    beta = alpha
    if prm[t0 + 7 + m] != 0.0:
        fcx = out[O_CONTACT]
        fcy = out[O_CONTACT + 1]
        fcz = out[O_CONTACT + 2]
        budget = (
            e + prm[t0 + 8 + m] - 0.5 * prm[P_MASS] * (vx * vx + vy * vy + vz * vz)
            - 0.5 * math.sqrt(fcx * fcx + fcy * fcy + fcz * fcz) * out[O_DEPTH]
        )
        work = fsx * sx + fsy * sy + fsz * sz
        if work > 0.0 and work > budget:
            beta = alpha * max(budget, 0.0) / work
    state[stretch_base(m)[1] + 3 * m + 1 + G_BETA] = beta
    # one first-order stage, or two in cascade on the user's share (prm[T0 + 9 + m]; its 4 m
    # floats after the guard's; control._observer_kernels), with t*_0 the target at no force
    c0 = u0 + 3 * m + 1 + GUARD_SIZE
    if prm[t0 + 9 + m] >= 2.0:
        static_tensions(prm, state, S_UNITS, state, S_INV, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, state,
                        c0 + 2 * m)
    cascade_update(state, u0, c0, scratch, m, alpha, beta, prm[t0 + 9 + m], prm[t0 + 10 + m],
                   prm[t0 + 11 + m], prm[t0 + 12 + m], prm[t0 + 13 + m], prm[t0 + 14 + m],
                   prm[t0 + 15 + m])


@maybe_jit
def _inv_row(state, r, gx, gy, gz):
    """Row r of the symmetric (J^T J)^-1 (``state[S_INV:S_INV + 6]``) times (gx, gy, gz)."""
    c = S_INV
    if r == 0:
        return state[c] * gx + state[c + 1] * gy + state[c + 2] * gz
    if r == 1:
        return state[c + 1] * gx + state[c + 3] * gy + state[c + 4] * gz
    return state[c + 2] * gx + state[c + 4] * gy + state[c + 5] * gz


@maybe_jit
def stretch_observe(prm, state, px, py, pz, fsx, fsy, fsz, vx, vy, vz, count):
    """The passivity observer of the stretch compensation: the energy into the device [J].

    E = sum over periods of f_s . (p_k - p_(k-1)) (trapezoid: f_s the mean sensor force over the
    period [N]), p = (px, py, pz) the handle position [m] (base frame) that forward kinematics
    gives with the UNFILTERED tension estimate: the filtered position would hide exactly the
    loop area that the lagging estimate generates. The stretch share of p is a static function
    of f_s, so its share of E is an exact differential (sum f C df = C f^2 / 2), without the
    growth of the sensor noise that differentiating it would bring. At a contact onset (the
    scene's contact count ``count`` rising from 0), E is lowered to the model's kinetic energy
    m_p |x_dot|^2 / 2, x_dot = (vx, vy, vz) [m/s]: what a passive wall may give back of the
    energy it is handed, so that the energy the free-space damping absorbed does not pay for the
    wall. The state is ``state[G0:G0 + GUARD_SIZE]``, G0 = U0 + 3 m + 1 (the ``G_*`` offsets).
    """
    m = int(prm[P_M])
    g = stretch_base(m)[1] + 3 * m + 1
    e = state[g + G_ENERGY]
    if state[g + G_STARTED] != 0.0:
        e += 0.5 * (
            (fsx + state[g + G_FORCE]) * (px - state[g + G_POS])
            + (fsy + state[g + G_FORCE + 1]) * (py - state[g + G_POS + 1])
            + (fsz + state[g + G_FORCE + 2]) * (pz - state[g + G_POS + 2])
        )
    if count > 0.0 and state[g + G_COUNT] == 0.0:
        e = min(e, 0.5 * prm[P_MASS] * (vx * vx + vy * vy + vz * vz))
    state[g + G_COUNT] = count
    state[g + G_STARTED] = 1.0
    state[g + G_POS] = px
    state[g + G_POS + 1] = py
    state[g + G_POS + 2] = pz
    state[g + G_FORCE] = fsx
    state[g + G_FORCE + 1] = fsy
    state[g + G_FORCE + 2] = fsz
    state[g + G_ENERGY] = e
    return e


@maybe_jit
def torque_floor(rates, prm, state, out, i, lo, cx=0.0, cy=0.0, cz=0.0):
    """The least torque of cable i this step [N m]: tau_min, raised while the cable slackens.

    The cause of slack cables. When the admittance model stops at a contact faster than the
    hand, the hand carries the platform on toward some anchor; the velocity law, tracking the
    stopped model, drops that cable's torque from r t (tens of N) to tau_min in one period. The
    drum (reflected mass I / r^2, 0.15 kg on the paper device) on the cable's spring (EA / rho,
    about 16 kN/m), no longer damped by the saturated law, swings past the new equilibrium by
    about as much as the drop (a ~50 Hz mode), and tau_min can wind it back in at only
    t_min r^2 / I (33 m/s^2): the cable goes slack 5-30 ms after the contact starts.

    The floor. The drum should then follow the platform, not the model. With v the platform
    velocity of forward kinematics over the last period (base frame; with the stretch
    compensation on, of the stretch-corrected lengths, so close to the true handle's) and u_i
    the cable's unit vector, rho_dot_i - u_i . v is the rate at which the drum pays out against
    the platform's motion: the rate at which the cable's stretch shrinks, positive when it
    slackens. The floor is raised to tau_min + g K_p (rho_dot_i - u_i . v) when that is larger
    (g = ``prm[T0 + 4]``, :data:`~cablehaptics.control.controller.FLOOR_GAIN`): the damping of
    the drum-on-cable mode that the saturated law no longer gives. It never lowers tau_min, is
    tau_min while the drums move with the platform, and is off on the first step after a
    reset (no last position to take v from; the flag ``state[U0 + 2 m]``).

    (cx, cy, cz) [m/s], base frame, is added to v: the platform's motion that the encoders
    cannot see, the structure's compliance times the rate of the force on it
    (:func:`compliance_rate`).
    """
    m = int(prm[P_M])
    t0, u0 = stretch_base(m)
    if prm[t0 + 3] == 0.0 or state[u0 + 2 * m] == 0.0:
        return lo
    u = S_UNITS + 3 * i
    plat = (
        state[u] * (out[O_POS] - state[S_X])
        + state[u + 1] * (out[O_POS + 1] - state[S_X + 1])
        + state[u + 2] * (out[O_POS + 2] - state[S_X + 2])
    ) / prm[P_DT] + state[u] * cx + state[u + 1] * cy + state[u + 2] * cz
    return max(lo, lo + prm[t0 + 4] * prm[P_KP] * (rates[i] - plat))


#: Number of floats of the feed-forward's own parameters, the last of ``prm``
#: (:func:`ffwd_base`): the compliance term's share g, EA [N], m_h [kg], the dead band [N], then
#: w^2 of :func:`inertial_share` [1/s^2].
FF_PARAMS = 5
#: Number of floats of the feed-forward's own state, the last of ``state``: the user's force
#: of the last step [N] (3 floats, base frame; :func:`compliance_rate`).
FF_STATE = 3


@maybe_jit
def ffwd_base(prm, state):
    """Offsets in ``prm`` and ``state`` of the feed-forward's own numbers: the LAST
    :data:`FF_PARAMS` floats of ``prm`` and :data:`FF_STATE` of ``state`` (after the stretch
    compensation's)."""
    return len(prm) - FF_PARAMS, len(state) - FF_STATE


@maybe_jit
def structure_adjugate(prm, m, x, y, z, ea):
    """The elastic structure stiffness K = sum_i (EA / rho_i) u_i u_i^T at (x, y, z) [m] (base
    frame, anchors from ``prm``), as its adjugate (c11, c12, c13, c22, c23, c33) and determinant:
    K^-1 = adj / det [m/N]."""
    kxx = kxy = kxz = kyy = kyz = kzz = 0.0
    for i in range(m):
        b = P_ANCHORS + 3 * i
        dx = x - prm[b]
        dy = y - prm[b + 1]
        dz = z - prm[b + 2]
        rho2 = dx * dx + dy * dy + dz * dz
        k = ea / (rho2 * math.sqrt(rho2))  # (EA / rho) u u^T = EA d d^T / rho^3
        kxx += k * dx * dx
        kxy += k * dx * dy
        kxz += k * dx * dz
        kyy += k * dy * dy
        kyz += k * dy * dz
        kzz += k * dz * dz
    c11 = kyy * kzz - kyz * kyz
    c12 = kxz * kyz - kxy * kzz
    c13 = kxy * kyz - kxz * kyy
    c22 = kxx * kzz - kxz * kxz
    c23 = kxy * kxz - kxx * kyz
    c33 = kxx * kyy - kxy * kxy
    det = kxx * c11 + kxy * c12 + kxz * c13
    return c11, c12, c13, c22, c23, c33, det


@maybe_jit
def lag_damping(prm, x, y, z, fcx, fcy, fcz, depth, count, hx, hy, hz):
    """The wall damping c_l [N s/m] that gives back what the compensation's filter lag takes.

    The compensation renders the wall on x + H F C_n, with F the user's force, H the tension
    estimate's low-pass (one period late) and C_n = n^T K^-1 n [m/N] the compliance it
    compensates along the contact's normal n (K of :func:`structure_adjugate` with the
    compensation's EA_c). Pressing the wall, F ~ K_w x, so the wall's force holds
    K_w^2 C_n H(j w) x: its quadrature part is a damping K_w^2 C_n Im H(j w) / w, negative for
    a lagging H. At the contact's own frequency w = sqrt(K_w / m_p) (K_w = |f_c| / depth of
    this step's contact, m_p the model's mass) c_l = max(0, -K_w^2 C_n Im H_d(j w) / w), with
    H_d = H exp(-j w dt): the first-order stage 1 / (1 + j w tau), or the second-order
    1 / (1 - (w tau)^2 + 2 j zeta w tau) of the two stages (tau = 1 / (2 pi f_c)), with
    ``prm[T0 + 16 + m:]`` = (on, tau, zeta). Only the user's force feeds the filter, so c_l is
    scaled by the share of the wall's force that the user's push carries, min(1, max(0,
    -h . n - f_0) / |f_c|) with h = (hx, hy, hz) [N] the estimate's input (the sensor less the
    handle's inertia, f_s + m_h a, of the last step: :func:`compliance_rate` keeps it) and f_0
    the estimate's dead band: all of it in a press, next to nothing when a ball the hand does
    not hold bounces. 0 out of contact, with it off, or with the compensation off.
    """
    m = int(prm[P_M])
    t0 = stretch_base(m)[0]
    if prm[t0] == 0.0 or prm[t0 + 16 + m] == 0.0 or count == 0.0 or not depth > 0.0:
        return 0.0
    f = math.sqrt(fcx * fcx + fcy * fcy + fcz * fcz)
    if not f > 0.0:
        return 0.0
    kw = f / depth
    c11, c12, c13, c22, c23, c33, det = structure_adjugate(prm, m, x, y, z, 1.0 / prm[t0 + 1])
    if not det > 0.0:
        return 0.0
    nx = fcx / f
    ny = fcy / f
    nz = fcz / f
    push = -(hx * nx + hy * ny + hz * nz) - prm[t0 + 6 + m]
    if not push > 0.0:
        return 0.0
    share = push / f if push < f else 1.0
    cn = (nx * (c11 * nx + c12 * ny + c13 * nz) + ny * (c12 * nx + c22 * ny + c23 * nz)
          + nz * (c13 * nx + c23 * ny + c33 * nz)) / det
    w = math.sqrt(kw / prm[P_MASS])
    q = w * prm[t0 + 17 + m]
    if prm[t0 + 9 + m] >= 2.0:
        re = 1.0 - q * q
        im = 2.0 * prm[t0 + 18 + m] * q
    else:
        re = 1.0
        im = q
    mag = re * re + im * im
    # H = (re - j im) / mag, times exp(-j w dt)
    wd = w * prm[P_DT]
    im_h = (-im * math.cos(wd) - re * math.sin(wd)) / mag
    c = -share * kw * kw * cn * im_h / w
    return c if c > 0.0 else 0.0


@maybe_jit
def compliance_rate(prm, state, x, y, z, fsx, fsy, fsz, ax, ay, az):
    """The platform's velocity [m/s] that the encoders cannot see: C dh/dt, base frame.

    With the reels held, the platform moves under a force change dh by K^-1 dh, with the
    structure stiffness K = sum_i (EA / rho_i) u_i u_i^T (the elastic term of
    :func:`~cablehaptics.kinematics.structure_stiffness`; the tension term is 1-3 % of it): the
    cables' stretch, which forward kinematics of the encoders does not see. At a contact onset
    the user's force on the handle changes by tens of N in a few ms while the model stops: the
    platform runs on by millimetres that the encoders do not show, and the tracking floor
    (:func:`torque_floor`) needs that motion to know that a drum must keep winding.

    h is the user's force f_s + m_h a: the sensor reading (fsx, fsy, fsz) [N] less the handle's
    inertia it reads, m_h = ``prm[ffwd_base + 2]`` and a = (ax, ay, az) the model's acceleration
    [m/s^2], base frame. The platform's own inertia is left out on purpose: the feed-forward
    makes the drums supply the model's accelerations, so the stretch they cause is the drums'
    own doing, and counting it raised the floor through every contact of a bouncing ball
    (measured without the dead band: the first three apexes +85/+187/+395 % with it,
    +12/+24/+50 % with f_s alone, +1/+8/+36 % with f_s + m_h a). The per-period change dh is
    shrunk by a dead band of ``prm[ffwd_base + 3]`` [N]
    (:data:`~cablehaptics.control.controller.FLOOR_FORCE_BAND` sensor noise sigmas) so that
    the sensor noise does not raise the floor. The result is g K^-1 dh / dt at the position
    (x, y, z) [m], with the share g = ``prm[ffwd_base]``
    (:data:`~cablehaptics.control.controller.FLOOR_COMPLIANCE_SHARE`; all of it made the
    Z-width strike active). With the stretch compensation on, whose corrected lengths already
    show forward kinematics the low-passed stretch, the controller gives a smaller share
    (:data:`~cablehaptics.control.controller.FLOOR_COMPLIANCE_SHARE_COMPENSATED`).

    0 when off (g = 0) and on the first step after a reset (the flag
    ``state[U0 + 2 m]``). Stores this step's h in ``state[ffwd_base:]`` for the next.
    """
    f0, s0 = ffwd_base(prm, state)
    m = int(prm[P_M])
    u0 = stretch_base(m)[1]
    ka = prm[f0 + 2]
    fx = fsx + ka * ax
    fy = fsy + ka * ay
    fz = fsz + ka * az
    hx = fx - state[s0]
    hy = fy - state[s0 + 1]
    hz = fz - state[s0 + 2]
    state[s0] = fx
    state[s0 + 1] = fy
    state[s0 + 2] = fz
    if prm[f0] == 0.0 or state[u0 + 2 * m] == 0.0:
        return 0.0, 0.0, 0.0
    norm = math.sqrt(hx * hx + hy * hy + hz * hz)
    band = prm[f0 + 3]
    if norm <= band:
        return 0.0, 0.0, 0.0
    keep = 1.0 - band / norm
    hx *= keep
    hy *= keep
    hz *= keep
    c11, c12, c13, c22, c23, c33, det = structure_adjugate(prm, m, x, y, z, prm[f0 + 1])
    if not det > 0.0:
        return 0.0, 0.0, 0.0
    g = prm[f0] / (det * prm[P_DT])
    return (
        (c11 * hx + c12 * hy + c13 * hz) * g,
        (c12 * hx + c22 * hy + c23 * hz) * g,
        (c13 * hx + c23 * hy + c33 * hz) * g,
    )


@maybe_jit
def inertial_share(prm, fcx, fcy, fcz, depth, count):
    """The share (0, 1] of the model's acceleration that the inertial feed-forward follows.

    In contact with a wall of stiffness K_c the model's acceleration holds -K_c / m_p times
    the penetration that forward kinematics reports. Fed forward through the platform's mass
    and the reels' inertia (m_ff, about 0.4 kg at the cables on the paper device), it acts as a
    spring m_ff K_c / m_p on the drums, driven by their own encoders one period late; beside the
    drum-on-cable mode (about 50 Hz) that loop rings once K_c / m_p passes a few 1e5 s^-2
    (measured: a 30-100 um limit cycle at 45-50 Hz under a 30 N press on 200 kN/m with
    m_p = 0.5 kg, none at 100 kN/m). So the share is min(1, w^2 m_p / K_c), with
    w^2 = ``prm[ffwd_base + 4]`` [1/s^2] (:data:`~cablehaptics.control.controller.
    INERTIAL_CONTACT_RATE`) and K_c = |f_c| / depth of this step's contact (f_c [N], base
    frame, depth [m]): the feed-forward renders a contact up to the natural frequency w of the
    model and holds its stiffness there above. 1 out of contact.
    """
    if count == 0.0 or not depth > 0.0:
        return 1.0
    k = math.sqrt(fcx * fcx + fcy * fcy + fcz * fcz) / depth
    lim = prm[len(prm) - FF_PARAMS + 4] * prm[P_MASS]
    if k <= lim:
        return 1.0
    return lim / k


@maybe_jit
def fk_stage(lengths, prm, state, out):
    """Warm-started Gauss-Newton forward kinematics, as ``Mechanism.fk_floats_jacobian``.

    The kernel :func:`cablehaptics.kinematics._kernels.gauss_newton_fk` started at the last
    position extrapolated by the last FK motion (``state``); writes the position, RMS residual
    (linearised at the answer) and iteration count to ``out`` and the rows u_i of J and
    (J^T J)^-1 of the last iterate to the scratch of ``state``; the position state itself is not
    changed.

    Returns:
        :data:`OK`, or :data:`FK_FAILED` if it did not converge.
    """
    x0 = state[S_X]
    y0 = state[S_X + 1]
    z0 = state[S_X + 2]
    m = int(prm[P_M])
    t0, u0 = stretch_base(m)
    if prm[t0] != 0.0 and state[u0 + 2 * m] != 0.0:
        rho = stretch_lengths(lengths, prm, state)
    else:  # what stretch_lengths does with the compensation off (without a call's cost)
        for i in range(m):
            state[u0 + m + i] = lengths[i]
        rho = state[u0 + m : u0 + 2 * m]
    x, y, z, rms, iterations, status = gauss_newton_fk(
        rho, prm, P_ANCHORS, m, x0 + x0 - state[S_PX],
        y0 + y0 - state[S_PX + 1], z0 + z0 - state[S_PX + 2], prm[P_FK_TOL],
        int(prm[P_FK_MAX]), True, state, S_INV,
    )
    out[O_POS] = x
    out[O_POS + 1] = y
    out[O_POS + 2] = z
    out[O_RMS] = rms
    out[O_ITER] = iterations
    return OK if status == FK_OK else FK_FAILED


@maybe_jit
def static_tensions(prm, units, u0, inv, i0, fsx, fsy, fsz, ax, ay, az, out, o0):
    """The force feed-forward's tensions t_ff [N] into ``out[o0:o0 + m]`` (controller docs).

    J^T t_ff = h with h = f_s + M g - m a, closest to t_ref 1 within [t_min, t_max]: the rows
    u_i of J are ``units[u0 + 3 i:u0 + 3 i + 3]``, (J^T J)^-1 is ``inv[i0:i0 + 6]`` (xx, xy, xz,
    yy, yz, zz), (ax, ay, az) the model's acceleration [m/s^2], base frame.
    """
    m = int(prm[P_M])
    t_ref = prm[P_T_REF]
    k = prm[P_STATIC_FS]
    mass = prm[P_INERTIAL_MASS]
    lo = prm[P_T_LO]
    hi = prm[P_T_HI]
    sx = sy = sz = 0.0
    for i in range(m):
        u = u0 + 3 * i
        sx += units[u]
        sy += units[u + 1]
        sz += units[u + 2]
    # h - t_ref J^T 1, with h = f_s + M g - m a
    hx = k * fsx - mass * ax
    hy = k * fsy - mass * ay
    hz = k * fsz + prm[P_WEIGHT_Z] - mass * az
    qx = hx - t_ref * sx
    qy = hy - t_ref * sy
    qz = hz - t_ref * sz
    c11 = inv[i0]
    c12 = inv[i0 + 1]
    c13 = inv[i0 + 2]
    c22 = inv[i0 + 3]
    c23 = inv[i0 + 4]
    c33 = inv[i0 + 5]
    yx = c11 * qx + c12 * qy + c13 * qz
    yy = c12 * qx + c22 * qy + c23 * qz
    yz = c13 * qx + c23 * qy + c33 * qz
    feasible = True
    for i in range(m):
        u = u0 + 3 * i
        t = t_ref + units[u] * yx + units[u + 1] * yy + units[u + 2] * yz
        out[o0 + i] = t
        if not (t >= lo and t <= hi):
            feasible = False
    if feasible:
        return
    # A bound is active: clip lambda of t_p + lambda d to the interval the bounds allow.
    px = c11 * hx + c12 * hy + c13 * hz
    py = c12 * hx + c22 * hy + c23 * hz
    pz = c13 * hx + c23 * hy + c33 * hz
    wx = c11 * sx + c12 * sy + c13 * sz
    wy = c12 * sx + c22 * sy + c23 * sz
    wz = c13 * sx + c23 * sy + c33 * sz
    lam_lo = -math.inf
    lam_hi = math.inf
    for i in range(m):
        u = u0 + 3 * i
        ux = units[u]
        uy = units[u + 1]
        uz = units[u + 2]
        tp = ux * px + uy * py + uz * pz
        d = 1.0 - (ux * wx + uy * wy + uz * wz)
        if d > 1e-12:
            lam_lo = max(lam_lo, (lo - tp) / d)
            lam_hi = min(lam_hi, (hi - tp) / d)
        elif d < -1e-12:
            lam_lo = max(lam_lo, (hi - tp) / d)
            lam_hi = min(lam_hi, (lo - tp) / d)
    if lam_lo <= lam_hi:
        lam = min(max(t_ref, lam_lo), lam_hi)
    elif math.isfinite(lam_lo + lam_hi):
        lam = 0.5 * (lam_lo + lam_hi)  # infeasible: split the violation
    else:
        lam = t_ref
    for i in range(m):
        u = u0 + 3 * i
        ux = units[u]
        uy = units[u + 1]
        uz = units[u + 2]
        tp = ux * px + uy * py + uz * pz
        d = 1.0 - (ux * wx + uy * wy + uz * wz)
        out[o0 + i] = min(max(tp + lam * d, lo), hi)


@maybe_jit
def inertial_feedforward(prm, inv, i0, x, y, z, vx, vy, vz, vx0, vy0, vz0, out, o0):
    """Add the reel and platform inertial feed-forward tau_ff [N m] to ``out[o0:o0 + m]``.

    At the position p = (x, y, z) [m], for the model velocity going from v0 to v over dt (base
    frame [m/s]); the terms selected by ``prm``; see the controller's module docstring.
    ``inv[i0:i0 + 6]`` is (J^T J)^-1 (upper triangle, row by row), which the control step takes
    from forward kinematics rather than building it again.
    """
    m = int(prm[P_M])
    inv_dt = 1.0 / prm[P_DT]
    ax = (vx - vx0) * inv_dt
    ay = (vy - vy0) * inv_dt
    az = (vz - vz0) * inv_dt
    vv = vx * vx + vy * vy + vz * vz
    reel = prm[P_REEL] != 0.0
    platform = prm[P_PLATFORM] != 0.0
    sx = sy = sz = 0.0
    if platform:
        # s = (J^T J)^-1 a, then tau_ff = -radius m J s
        c11 = inv[i0]
        c12 = inv[i0 + 1]
        c13 = inv[i0 + 2]
        c22 = inv[i0 + 3]
        c23 = inv[i0 + 4]
        c33 = inv[i0 + 5]
        sx = c11 * ax + c12 * ay + c13 * az
        sy = c12 * ax + c22 * ay + c23 * az
        sz = c13 * ax + c23 * ay + c33 * az
    for i in range(m):
        b = P_ANCHORS + 3 * i
        dx = x - prm[b]
        dy = y - prm[b + 1]
        dz = z - prm[b + 2]
        rho = math.sqrt(dx * dx + dy * dy + dz * dz)
        ux = dx / rho
        uy = dy / rho
        uz = dz / rho
        ff = 0.0
        if reel:
            uv = ux * vx + uy * vy + uz * vz
            rho_ddot = ux * ax + uy * ay + uz * az + (vv - uv * uv) / rho
            ff -= prm[P_REEL_GAIN] * rho_ddot  # tau_ff = -(I / radius) rho_ddot_d
        if platform:
            ff -= prm[P_PLATFORM_GAIN] * (ux * sx + uy * sy + uz * sz)
        out[o0 + i] += ff


@maybe_jit
def finish_stage(rates, fsx, fsy, fsz, vx0, vy0, vz0, prm, state, out, contact):
    """Steps 2-6 of the control step after :func:`fk_stage` (the controller's module docs).

    ``contact`` is the scene's summed contact at the FK position (:func:`scene_contact`'s 11
    values). Writes everything to ``out`` and advances the position state.
    """
    m = int(prm[P_M])
    dt = prm[P_DT]
    x = out[O_POS]
    y = out[O_POS + 1]
    z = out[O_POS + 2]
    fcx, fcy, fcz, sxx, sxy, sxz, syy, syz, szz, depth, count = contact
    # 2. environment, eq. (24); with the compensation, the damping its lag takes, given back
    # along the contact's normal (lag_damping), never pulling the handle into the wall
    s0 = ffwd_base(prm, state)[1]  # the last step's user's force h (compliance_rate)
    cl = lag_damping(prm, x, y, z, fcx, fcy, fcz, depth, count, state[s0], state[s0 + 1],
                     state[s0 + 2])
    if cl > 0.0:
        f = math.sqrt(fcx * fcx + fcy * fcy + fcz * fcz)
        nx = fcx / f
        ny = fcy / f
        nz = fcz / f
        extra = max(-cl * (nx * vx0 + ny * vy0 + nz * vz0), -f)
        fcx += extra * nx
        fcy += extra * ny
        fcz += extra * nz
    fx = fsx + prm[P_GRAVITY] + fcx
    fy = fsy + prm[P_GRAVITY + 1] + fcy
    fz = fsz + prm[P_GRAVITY + 2] + fcz
    # 3. admittance, eq. (19)
    vx, vy, vz = admittance_step(
        vx0, vy0, vz0, fx, fy, fz, prm[P_MASS], prm[P_C], dt, sxx, sxy, sxz, syy, syz, szz,
        count, prm[P_EXACT] != 0.0, prm[P_FREE_GAIN], prm[P_PHI_FREE],
    )
    out[O_VEL] = vx
    out[O_VEL + 1] = vy
    out[O_VEL + 2] = vz
    out[O_CONTACT] = fcx
    out[O_CONTACT + 1] = fcy
    out[O_CONTACT + 2] = fcz
    out[O_FORCE] = fx
    out[O_FORCE + 1] = fy
    out[O_FORCE + 2] = fz
    out[O_COUNT] = count
    out[O_DEPTH] = depth
    # 4. rho_dot_d = J xd, eq. (20), with the rows of J from forward kinematics
    desired = O_CABLES
    raw = O_CABLES + m
    torques = O_CABLES + 2 * m
    tensions = O_CABLES + 3 * m
    if prm[stretch_base(m)[0]] != 0.0:  # the compensation is on (stretch_update's own test)
        stretch_update(
            prm, state, out, fsx, fsy, fsz, (vx - vx0) / dt, (vy - vy0) / dt, (vz - vz0) / dt,
            vx, vy, vz,
        )
    for i in range(m):
        u = S_UNITS + 3 * i
        out[desired + i] = state[u] * vx + state[u + 1] * vy + state[u + 2] * vz
    # 5. tau = r t_ff + K_p (rho_dot - rho_dot_d), eq. (21), + inertial terms
    kp = prm[P_KP]
    # the inertial terms follow the model's acceleration a = (v - v0) / dt, scaled in a stiff
    # contact (inertial_share): a_ff = share a, i.e. the start velocity v - share (v - v0)
    share = inertial_share(prm, fcx, fcy, fcz, depth, count)
    ux0 = vx - share * (vx - vx0)
    uy0 = vy - share * (vy - vy0)
    uz0 = vz - share * (vz - vz0)
    if prm[P_STATIC] != 0.0:
        static_tensions(
            prm, state, S_UNITS, state, S_INV, fsx, fsy, fsz, (vx - ux0) / dt, (vy - uy0) / dt,
            (vz - uz0) / dt, out, tensions,
        )
        r = prm[P_RADIUS]
        for i in range(m):
            out[raw + i] = r * out[tensions + i] + kp * (rates[i] - out[desired + i])
    else:
        for i in range(m):
            out[raw + i] = kp * (rates[i] - out[desired + i])
    if prm[P_REEL] != 0.0 or prm[P_PLATFORM] != 0.0:
        inertial_feedforward(prm, state, S_INV, x, y, z, vx, vy, vz, ux0, uy0, uz0, out, raw)
    # 6. saturation, eq. (23): min(max(tau, tau_min), tau_max), NaN -> tau_min, with the
    # tracking floor, which sees the structure's compliance
    hi = prm[P_TAU_MAX]
    cx, cy, cz = compliance_rate(
        prm, state, x, y, z, fsx, fsy, fsz, (vx - vx0) / dt, (vy - vy0) / dt, (vz - vz0) / dt
    )
    for i in range(m):
        lo = min(torque_floor(rates, prm, state, out, i, prm[P_TAU_MIN], cx, cy, cz), hi)
        t = out[raw + i]
        out[torques + i] = (hi if t > hi else t) if t > lo else lo
    state[stretch_base(m)[1] + 2 * m] = 1.0  # a last position exists (torque_floor)
    state[S_PX] = state[S_X]
    state[S_PX + 1] = state[S_X + 1]
    state[S_PX + 2] = state[S_X + 2]
    state[S_X] = x
    state[S_X + 1] = y
    state[S_X + 2] = z


@maybe_jit
def control_step(lengths, rates, fsx, fsy, fsz, vx0, vy0, vz0, prm, scene, state, out):
    """One whole control step: forward kinematics, the scene, the admittance step, J, the velocity
    law, the feed-forward and the saturation.

    Args:
        lengths: Encoder lengths rho [m], m floats.
        rates: Measured rho_dot [m/s], m floats.
        fsx, fsy, fsz: Sensor force f_s, base frame [N].
        vx0, vy0, vz0: Model velocity at the start of the step, base frame [m/s].
        prm, state, out: The buffers of the module docstring.
        scene: The packed scene of :mod:`cablehaptics.environment._layout`; its world block
            (proxy, time, moving and movable objects) is advanced in place.

    Returns:
        :data:`OK` (``out`` and ``state`` updated) or :data:`FK_FAILED` (position state
        unchanged; ``out`` holds forward kinematics' last iterate, residual and iterations).
    """
    status = fk_stage(lengths, prm, state, out)
    if status != OK:
        return status
    # The environment: the penalty sum, or the proxy / moving / movable world step (its state
    # lives in ``scene``), environment._world.world_contact.
    contact = world_contact(
        scene, int(prm[P_OBJECTS]), out[O_POS], out[O_POS + 1], out[O_POS + 2], prm[P_DT]
    )
    finish_stage(rates, fsx, fsy, fsz, vx0, vy0, vz0, prm, state, out, contact)
    return OK
