"""The rigid-body plant's default backend: a 6-DOF platform in a numba-compatible kernel.

The same device as the lumped plant (:mod:`.lumped`: unilateral elastic cables with axial
damping, reels with implicit viscous and Coulomb friction, the hand, the sensor's low-pass at the
physics rate, encoders and sensor read-out in :class:`~.device.SimulatedDevice`), but the platform
is a rigid body that can rotate, its attachments r_i (platform frame) moving with it:

- pose: the handle point P, position p (base frame), and the orientation R (platform to base
  frame), stored as a unit quaternion q = (w, x, y, z);
- cable i spans from the anchor a_i to the attachment p + R r_i: rho_i = |p + R r_i - a_i|
  (eq. 1 without the constant-orientation assumption), u_i its unit vector, and its stretch rate
  is u_i . (p_dot + omega x R r_i) - radius theta_dot_i;
- P is the mass centre of the platform, the handle and the gripping hand, so the Newton-Euler
  equations about P decouple: M p_ddot = sum_i (-t_i u_i) + f_gravity + f_hand and
  I omega_dot = tau - omega x I omega in the platform frame, with
  tau = R^T sum_i (R r_i) x (-t_i u_i) (gravity and the hand act at P: no moment);
- the default inertia I (:func:`frame_inertia`) is a **tetrahedral frame**: the platform's mass
  ``platform.mass`` spread uniformly (per length) over the straight struts joining every pair of
  attachment points (the 6 edges of the tetrahedron r_1..r_4 on the paper's device), the handle
  (``sensor.handle_mass``) and the hand point masses at P, which add mass but no inertia about P.
  The frame is taken about P, not its own centroid (3 cm away on the paper's device: 8 % of its
  inertia). On the paper's device this gives principal moments of about 1.0e-3 to 1.3e-3 kg m^2.

Integration per physics step dt (symplectic-Euler-like, one force evaluation per step):
the translational and angular velocities first (omega in the platform frame, with the explicit
gyroscopic term), then the position with the new velocity and the orientation by the exact
exponential map of the new angular velocity, q <- q (cos(|omega| dt / 2),
sin(|omega| dt / 2) omega / |omega|), renormalised every step, so R stays orthonormal to rounding.
The reels and the sensor are the lumped kernel's own code (:mod:`..kernels.substep`).

MuJoCo (:mod:`.mujoco`, ``rigid_backend="mujoco"``) simulates the same model independently and is
the reference of the tests; it leaves out the cable damping and the t^2 / (2 EA) drum term and
holds the hand's force over a control period.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import Any

import numpy as np
from numpy.typing import ArrayLike

from ...device.spec import DeviceSpec
from ...errors import ConfigurationError
from ...kinematics.mechanism import Mechanism
from .._jit import maybe_jit
from ..kernels.layout import STATE_P, STATE_TRANSLATION, STATE_V, out_lengths, out_own, out_paid
from ..kernels.period import begin_period, end_period, unpack_buffer
from ..kernels.substep import (
    cable_pull,
    drum_drive,
    hand_force,
    hand_spans,
    handle_readout,
    kernel_scalars,
    load_translation,
    reels_step,
    store_translation,
)
from .base import KernelPlant, checked_velocity
from .lumped import kernel_params
from .options import PlantOptions, plant_options

__all__ = ["RigidBodyPlant", "frame_inertia", "rigid_period", "rigid_run", "rigid_substeps"]

# state layout: p, p_dot, p_ddot, sensor low-pass, motor work, quaternion, omega (platform frame)
# (the shared head of :mod:`..kernels.layout`, then q at _Q, omega at _OM, theta, theta_dot)
_P, _V = STATE_P, STATE_V
_Q, _OM, _TH = STATE_TRANSLATION, STATE_TRANSLATION + 4, STATE_TRANSLATION + 7
# params layout: the lumped kernel's 20, then the inertia I about P and the inverse of the
# inertia about the mass centre (row-major; the same when the mass centre is P), then the mass
# centre c relative to P (platform frame) [m]
_I, _IINV, _MC = 20, 29, 38
_NPARAMS = 41
# cables layout: anchor a_i (3), attachment r_i in the platform frame (3), L_i0, active flag
_CB = 8


@maybe_jit
def rotation_of(qw, qx, qy, qz):
    """The rotation R (platform to base frame) of the unit quaternion (w, x, y, z), row-major
    (r00, r01, r02, r10, r11, r12, r20, r21, r22)."""
    return (
        1.0 - 2.0 * (qy * qy + qz * qz),
        2.0 * (qx * qy - qw * qz),
        2.0 * (qx * qz + qw * qy),
        2.0 * (qx * qy + qw * qz),
        1.0 - 2.0 * (qx * qx + qz * qz),
        2.0 * (qy * qz - qw * qx),
        2.0 * (qx * qz - qw * qy),
        2.0 * (qy * qz + qw * qx),
        1.0 - 2.0 * (qx * qx + qy * qy),
    )


@maybe_jit
def symmetric_3x3(params, at):
    """The upper triangle (a00, a01, a02, a11, a12, a22) of the symmetric 3 x 3 matrix stored
    row-major in ``params[at : at + 9]``."""
    return (
        params[at], params[at + 1], params[at + 2], params[at + 4], params[at + 5], params[at + 8]
    )


@maybe_jit
def offset_mass_terms(bx, by, bz, fx, fy, fz, wx, wy, wz, cx, cy, cz, inv_mass,
                      r00, r01, r02, r10, r11, r12, r20, r21, r22):
    """The moment terms of a mass centre c off P (platform frame) [N m], and omega x (omega x c).

    With the mass centre at c (platform frame), the Newton-Euler equations about P couple:
    M (p_ddot + R (alpha x c + omega x (omega x c))) = F and
    I_P alpha + omega x I_P omega + M c x R^T p_ddot = tau_P, where tau_P includes the weight's
    moment c x R^T M g. Eliminating p_ddot: I_c alpha = b - c x R^T F' + M c x (omega x
    (omega x c)), with I_c = I_P + M [c]_x [c]_x the inertia about the mass centre, b = R^T tau
    - omega x I_P omega the cables' moment less the gyroscopic term, and F' the forces other than
    gravity (the weight's moment about P cancels against its share of c x F).

    Args:
        bx, by, bz: b, platform frame [N m]. fx, fy, fz: F', base frame [N].
        wx, wy, wz: omega, platform frame [rad/s]. cx, cy, cz: c [m]. inv_mass: 1 / M [1/kg].
        r00..r22: R, row-major.

    Returns:
        The moment I_c alpha (3) and omega x (omega x c) (3), platform frame.
    """
    mass = 1.0 / inv_mass
    # F' in the platform frame
    gx = r00 * fx + r10 * fy + r20 * fz
    gy = r01 * fx + r11 * fy + r21 * fz
    gz = r02 * fx + r12 * fy + r22 * fz
    # omega x c, then omega x (omega x c)
    ox = wy * cz - wz * cy
    oy = wz * cx - wx * cz
    oz = wx * cy - wy * cx
    ex = wy * oz - wz * oy
    ey = wz * ox - wx * oz
    ez = wx * oy - wy * ox
    bx += -(cy * gz - cz * gy) + mass * (cy * ez - cz * ey)
    by += -(cz * gx - cx * gz) + mass * (cz * ex - cx * ez)
    bz += -(cx * gy - cy * gx) + mass * (cx * ey - cy * ex)
    return bx, by, bz, ex, ey, ez


@maybe_jit
def offset_acceleration(ax, ay, az, dwx, dwy, dwz, ex, ey, ez, cx, cy, cz,
                        r00, r01, r02, r10, r11, r12, r20, r21, r22):
    """P's acceleration with the mass centre off P: F / M - R (alpha x c + omega x (omega x c))
    [m/s^2], base frame; (ax, ay, az) = F / M, alpha = (dwx, dwy, dwz) and omega x (omega x c)
    = (ex, ey, ez) in the platform frame."""
    sx = dwy * cz - dwz * cy + ex
    sy = dwz * cx - dwx * cz + ey
    sz = dwx * cy - dwy * cx + ez
    return (
        ax - (r00 * sx + r01 * sy + r02 * sz),
        ay - (r10 * sx + r11 * sy + r12 * sz),
        az - (r20 * sx + r21 * sy + r22 * sz),
    )


@maybe_jit
def rigid_substeps(state, cables, params, inputs, outputs, m, nsub):
    """Advance the rigid-body plant by ``nsub`` physics steps (numba-compatible kernel).

    Args:
        state: p(3), p_dot(3), p_ddot(3), sensor low-pass(3), motor work [J], quaternion
            (w, x, y, z), omega in the platform frame (3) [rad/s], theta(m), theta_dot(m);
            updated in place.
        cables: Per cable: anchor a_i (3) [m], attachment r_i (3, platform frame) [m], free length
            at theta = 0 L_i0 [m], active flag (1 attached, 0 cut).
        params: Scalars: the lumped kernel's layout, then I (9) and I^-1 (9) [kg m^2].
        inputs: Torques tau (m) [N m], then the hand's targets as in the lumped kernel.
        outputs: Tensions (m) [N], the hand's force (3) [N], scratch (m), paid out (m) [m], true
            cable lengths (m) [m] and R (9, row-major) at the end.
        m: Number of cables.
        nsub: Number of physics steps (0 only refreshes the lengths and R).
    """
    (dt, radius, inertia, viscous, coulomb, ea, zeta, meff, inv_mass, fgz, mhandle, alpha,
     mode, hmass, kx, ky, kz, bx_, by_, bz_) = kernel_scalars(params)
    i00, i01, i02, i11, i12, i22 = symmetric_3x3(params, _I)
    j00, j01, j02, j11, j12, j22 = symmetric_3x3(params, _IINV)
    cx = params[_MC]
    cy = params[_MC + 1]
    cz = params[_MC + 2]
    has_offset = cx != 0.0 or cy != 0.0 or cz != 0.0
    px, py, pz, vx, vy, vz, sx, sy, sz, work = load_translation(state)
    qw = state[_Q]
    qx = state[_Q + 1]
    qy = state[_Q + 2]
    qz = state[_Q + 3]
    wx = state[_OM]
    wy = state[_OM + 1]
    wz = state[_OM + 2]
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
        # R from q
        r00, r01, r02, r10, r11, r12, r20, r21, r22 = rotation_of(qw, qx, qy, qz)
        # angular velocity in the base frame
        ox = r00 * wx + r01 * wy + r02 * wz
        oy = r10 * wx + r11 * wy + r12 * wz
        oz = r20 * wx + r21 * wy + r22 * wz
        fx = 0.0
        fy = 0.0
        fz = fgz
        tx = 0.0
        ty = 0.0
        tz = 0.0
        for i in range(m):
            base = i * _CB
            tension = 0.0
            el = 0.0
            if cables[base + 7] > 0.5:
                rx = cables[base + 3]
                ry = cables[base + 4]
                rz = cables[base + 5]
                ex = r00 * rx + r01 * ry + r02 * rz
                ey = r10 * rx + r11 * ry + r12 * rz
                ez = r20 * rx + r21 * ry + r22 * rz
                # the attachment's velocity p_dot + omega x (R r_i) gives the stretch rate
                tension, el, ux, uy, uz = cable_pull(
                    px + ex - cables[base], py + ey - cables[base + 1], pz + ez - cables[base + 2],
                    vx + oy * ez - oz * ey, vy + oz * ex - ox * ez, vz + ox * ey - oy * ex,
                    cables[base + 6] + radius * state[th0 + i], radius * state[om0 + i],
                    ea, zeta, meff,
                )
                if el > 0.0:
                    gx_ = -tension * ux
                    gy_ = -tension * uy
                    gz_ = -tension * uz
                    fx += gx_
                    fy += gy_
                    fz += gz_
                    tx += ey * gz_ - ez * gy_
                    ty += ez * gx_ - ex * gz_
                    tz += ex * gy_ - ey * gx_
            outputs[i] = tension
            outputs[d0 + i] = drum_drive(tension, el, radius, ea, inputs[i])
        gx, gy, gz = hand_force(
            mode, s, hx0, hy0, hz0, hu0, hv0, hw0, hdx, hdy, hdz, hdu, hdv, hdw,
            kx, ky, kz, bx_, by_, bz_, px, py, pz, vx, vy, vz,
        )
        ax = (fx + gx) * inv_mass
        ay = (fy + gy) * inv_mass
        az = (fz + gz) * inv_mass
        # moment in the platform frame, R^T tau, minus the gyroscopic term omega x I omega
        bx = r00 * tx + r10 * ty + r20 * tz
        by = r01 * tx + r11 * ty + r21 * tz
        bz = r02 * tx + r12 * ty + r22 * tz
        lx = i00 * wx + i01 * wy + i02 * wz
        ly = i01 * wx + i11 * wy + i12 * wz
        lz = i02 * wx + i12 * wy + i22 * wz
        bx -= wy * lz - wz * ly
        by -= wz * lx - wx * lz
        bz -= wx * ly - wy * lx
        if has_offset:
            bx, by, bz, ex_, ey_, ez_ = offset_mass_terms(
                bx, by, bz, fx + gx, fy + gy, fz - fgz + gz, wx, wy, wz, cx, cy, cz, inv_mass,
                r00, r01, r02, r10, r11, r12, r20, r21, r22,
            )
        # velocities first (symplectic Euler) ...
        dwx = j00 * bx + j01 * by + j02 * bz
        dwy = j01 * bx + j11 * by + j12 * bz
        dwz = j02 * bx + j12 * by + j22 * bz
        if has_offset:
            ax, ay, az = offset_acceleration(
                ax, ay, az, dwx, dwy, dwz, ex_, ey_, ez_, cx, cy, cz,
                r00, r01, r02, r10, r11, r12, r20, r21, r22,
            )
        vx += dt * ax
        vy += dt * ay
        vz += dt * az
        wx += dt * dwx
        wy += dt * dwy
        wz += dt * dwz
        # ... then the pose with the new velocities: exact exponential map of omega dt
        px += dt * vx
        py += dt * vy
        pz += dt * vz
        wn = math.sqrt(wx * wx + wy * wy + wz * wz)
        half = 0.5 * wn * dt
        if wn > 1e-300:
            f = math.sin(half) / wn
        else:
            f = 0.5 * dt
        cw = math.cos(half)
        dx_ = f * wx
        dy_ = f * wy
        dz_ = f * wz
        nw = qw * cw - qx * dx_ - qy * dy_ - qz * dz_
        nx = qw * dx_ + qx * cw + qy * dz_ - qz * dy_
        ny = qw * dy_ + qy * cw + qz * dx_ - qx * dz_
        nz = qw * dz_ + qz * cw + qx * dy_ - qy * dx_
        norm = 1.0 / math.sqrt(nw * nw + nx * nx + ny * ny + nz * nz)
        qw = nw * norm
        qx = nx * norm
        qy = ny * norm
        qz = nz * norm
        work += reels_step(state, th0, om0, outputs, d0, inputs, inertia, viscous, coulomb, dt, m)
        hfx, hfy, hfz, sx, sy, sz = handle_readout(
            gx, gy, gz, ax, ay, az, hmass, mhandle, sx, sy, sz, alpha
        )
    store_translation(
        state, outputs, m, px, py, pz, vx, vy, vz, ax, ay, az, sx, sy, sz, work, hfx, hfy, hfz
    )
    state[_Q] = qw
    state[_Q + 1] = qx
    state[_Q + 2] = qy
    state[_Q + 3] = qz
    state[_OM] = wx
    state[_OM + 1] = wy
    state[_OM + 2] = wz
    r00, r01, r02, r10, r11, r12, r20, r21, r22 = rotation_of(qw, qx, qy, qz)
    paid = out_paid(m)
    lengths = out_lengths(m)
    for i in range(m):
        outputs[paid + i] = radius * state[th0 + i]
        base = i * _CB
        rx = cables[base + 3]
        ry = cables[base + 4]
        rz = cables[base + 5]
        dx = px + r00 * rx + r01 * ry + r02 * rz - cables[base]
        dy = py + r10 * rx + r11 * ry + r12 * rz - cables[base + 1]
        dz = pz + r20 * rx + r21 * ry + r22 * rz - cables[base + 2]
        outputs[lengths + i] = math.sqrt(dx * dx + dy * dy + dz * dz)
    o = out_own(m)
    outputs[o] = r00
    outputs[o + 1] = r01
    outputs[o + 2] = r02
    outputs[o + 3] = r10
    outputs[o + 4] = r11
    outputs[o + 5] = r12
    outputs[o + 6] = r20
    outputs[o + 7] = r21
    outputs[o + 8] = r22


@maybe_jit
def rigid_period(state, cables, params, inputs, outputs, io, m, nsub):
    """One control period of the simulated device on the rigid-body plant (see
    :mod:`..kernels.period`): as :func:`~.lumped.lumped_period`, and the ground truth adds R (9,
    row-major), the tilt [rad] and omega (3, platform frame) [rad/s]."""
    if nsub > 0:
        begin_period(io, inputs, m)
        rigid_substeps(state, cables, params, inputs, outputs, m, nsub)
    d = end_period(io, state, outputs, inputs, m, _TH)
    o = out_own(m)
    for k in range(9):
        io[d + k] = outputs[o + k]
    io[d + 9] = 2.0 * math.acos(min(1.0, abs(state[_Q])))
    io[d + 10] = state[_OM]
    io[d + 11] = state[_OM + 1]
    io[d + 12] = state[_OM + 2]


@maybe_jit
def rigid_run(buf, io):
    """:func:`rigid_period` on the plant's arrays packed in one buffer (one cheap call from
    Python; layout in :meth:`~.plant.KernelPlant._pack_arrays`)."""
    state, cables, params, inputs, outputs, m, nsub = unpack_buffer(buf)
    rigid_period(state, cables, params, inputs, outputs, io, m, nsub)


def frame_inertia(spec: DeviceSpec) -> np.ndarray:
    """Inertia about P of the platform as a tetrahedral frame, platform frame [kg m^2], (3, 3).

    ``platform.mass`` is spread uniformly per length over the straight struts joining every pair
    of attachment points r_i (the tetrahedron's 6 edges for 4 cables). A strut from A to B of
    mass mu has the second moment S = mu (A A^T + B B^T) / 3 + mu (A B^T + B A^T) / 6 about P
    and the inertia tr(S) 1 - S. The handle and the hand are point masses at P (no inertia).

    Raises:
        ConfigurationError: If the attachments do not span a body with a positive-definite
            inertia (coincident or collinear attachments): pass ``platform_inertia``.
    """
    att = np.asarray(spec.mechanism.attachments, dtype=float)
    pairs = [(i, j) for i in range(len(att)) for j in range(i + 1, len(att))]
    lengths = [float(np.linalg.norm(att[j] - att[i])) for i, j in pairs]
    total = sum(lengths)
    second = np.zeros((3, 3))
    if total > 0.0:
        for (i, j), length in zip(pairs, lengths, strict=True):
            mu = spec.platform.mass * length / total
            a, b = att[i], att[j]
            second += mu * (np.outer(a, a) + np.outer(b, b)) / 3.0
            second += mu * (np.outer(a, b) + np.outer(b, a)) / 6.0
    inertia = np.trace(second) * np.eye(3) - second
    if not np.all(np.linalg.eigvalsh(inertia) > 1e-12):
        raise ConfigurationError(
            "platform_inertia",
            None,
            "an explicit 3 x 3 inertia [kg m^2]: the attachments (coincident or collinear) "
            "give the tetrahedral frame no rotational inertia",
        )
    return inertia


def mass_centre_of_moving(offset: ArrayLike, moving: float, total: float) -> np.ndarray:
    """The mass centre of everything moving [m], platform frame: the platform-sensor-handle
    body's ``offset`` (its mass ``moving`` [kg]) with a gripping hand's point mass at P, so
    c = offset moving / total (``total`` [kg] with the hand)."""
    c = np.asarray(offset, dtype=float)
    if c.shape != (3,) or not np.all(np.isfinite(c)):
        raise ConfigurationError("mass_centre", np.asarray(offset).tolist(), "3 finite numbers [m]")
    return c * (moving / total)


def check_rotation(rotation: ArrayLike | None) -> np.ndarray:
    """A 3 x 3 rotation matrix from ``rotation`` (``None``: identity), or a ConfigurationError."""
    rot = np.eye(3) if rotation is None else np.asarray(rotation, dtype=float)
    if rot.shape != (3, 3) or not np.all(np.isfinite(rot)) or not np.allclose(
        rot @ rot.T, np.eye(3), atol=1e-9
    ) or not (np.linalg.det(rot) > 0):
        raise ConfigurationError(
            "start_rotation", np.asarray(rotation).tolist(), "a 3 x 3 rotation matrix"
        )
    return rot


def check_inertia(spec: DeviceSpec, inertia: ArrayLike | None) -> np.ndarray:
    """The platform inertia [kg m^2]: :func:`frame_inertia` for ``None``, else validated."""
    if inertia is None:
        return frame_inertia(spec)
    full = np.asarray(inertia, dtype=float)
    if full.shape != (3, 3) or not np.all(np.isfinite(full)) or not np.allclose(
        full, full.T
    ) or np.any(np.linalg.eigvalsh(full) <= 0):
        raise ConfigurationError(
            "platform_inertia",
            np.asarray(inertia).tolist(),
            "a symmetric positive-definite 3 x 3 inertia [kg m^2]",
        )
    return full


def quaternion_from_matrix(rot: np.ndarray) -> list[float]:
    """Unit quaternion (w, x, y, z) of a rotation matrix (Shepperd's method)."""
    t = float(np.trace(rot))
    if t > 0.0:
        s = 2.0 * math.sqrt(1.0 + t)
        q = [0.25 * s, (rot[2, 1] - rot[1, 2]) / s, (rot[0, 2] - rot[2, 0]) / s,
             (rot[1, 0] - rot[0, 1]) / s]
    else:
        k = int(np.argmax(np.diag(rot)))
        i, j = (k + 1) % 3, (k + 2) % 3
        s = 2.0 * math.sqrt(1.0 + rot[k, k] - rot[i, i] - rot[j, j])
        q = [0.0] * 4
        q[0] = (rot[j, i] - rot[i, j]) / s
        q[1 + k] = 0.25 * s
        q[1 + i] = (rot[i, k] + rot[k, i]) / s
        q[1 + j] = (rot[j, k] + rot[k, j]) / s
    norm = math.sqrt(sum(v * v for v in q))
    return [float(v) / norm for v in q]


class RigidBodyPlant(KernelPlant):
    """6-DOF rigid platform on m elastic cables and m reels (see the module docstring).

    Args:
        spec: The device.
        start_position: Platform point P at t = 0, base frame [m].
        hand: The hand on the handle (bound to the start pose), or ``None``.
        control_dt: Control period [s]; torques are held over it.
        substeps: Physics steps per control period.
        gravity: Whether real gravity (-z, 9.81 m/s^2) acts on the platform and handle.
        start_velocity: Velocity of P at t = 0, base frame [m/s].
        initial_tension: Least start pretension [N]; ``None`` uses ``actuator.min_tension``.
            The start tensions balance gravity (the force); the cables' moment about P, if any,
            is balanced by a small rotation as the platform settles.
        friction: Whether the reels' viscous and Coulomb friction act.
        cable_damping: Whether the cables' axial damping acts.
        platform_inertia: Inertia about P in the platform frame [kg m^2], (3, 3), or ``None`` for
            :func:`frame_inertia`.
        start_rotation: Orientation R at t = 0 (platform to base frame), (3, 3), or ``None`` for
            the identity (the paper's constant orientation).
        mass_centre: Mass centre of the platform, sensor and handle relative to P, platform
            frame [m] (default P itself; :func:`~.handle.handle_assembly` gives the paper-like
            handle and sensor hung below P). A gripping hand's mass sits at P. With an offset,
            ``energy()``'s rotational term includes the translation-rotation coupling, but its
            gravity term is still that of P.

    Raises:
        ConfigurationError: If an option is malformed or the start pose cannot be held.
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
        platform_inertia, start_rotation = o.platform_inertia, o.start_rotation
        mass_centre = (0.0, 0.0, 0.0) if o.mass_centre is None else o.mass_centre
        super().__init__(spec, start_position, hand, control_dt, substeps, gravity)
        m = self.n_cables
        mech = spec.mechanism
        ea = spec.cable_stiffness_ea
        rot = check_rotation(start_rotation)
        inertia = check_inertia(spec, platform_inertia)
        v0 = checked_velocity(start_velocity)
        moving = self._set_masses(hand, gravity)
        self.inertia = inertia
        p0 = self.start_position
        attach = np.asarray(mech.attachments, dtype=float)
        rho0 = np.linalg.norm(p0 + attach @ rot.T - mech.anchors, axis=1)
        tensions, free0 = self._pretension(
            Mechanism(mech.anchors, attach @ rot.T), rho0, initial_tension
        )
        params = kernel_params(
            spec, self.dt, hand, self.total_mass, self.gravity_force_z, moving, friction,
            cable_damping, _NPARAMS,
        )
        params[_I : _I + 9] = inertia.ravel().tolist()
        centre = mass_centre_of_moving(mass_centre, moving, self.total_mass)
        about_centre = inertia - self.total_mass * (
            float(centre @ centre) * np.eye(3) - np.outer(centre, centre))
        if not np.all(np.linalg.eigvalsh(about_centre) > 0.0):
            raise ConfigurationError(
                "mass_centre", list(np.ravel(mass_centre)),
                "an offset whose parallel-axis share fits in the inertia about P",
            )
        self.mass_centre = centre
        params[_IINV : _IINV + 9] = np.linalg.inv(about_centre).ravel().tolist()
        params[_MC : _MC + 3] = centre.tolist()
        cables: list[float] = []
        for i in range(m):
            cables += [float(v) for v in mech.anchors[i]]
            cables += [float(v) for v in attach[i]]
            cables += [float(free0[i]), 1.0]
        state = [0.0] * (_TH + 2 * m)
        state[_P : _P + 3] = [float(v) for v in p0]
        state[_V : _V + 3] = v0
        state[_Q : _Q + 4] = quaternion_from_matrix(rot)
        outputs = [0.0] * (4 * m + 12)
        outputs[:m] = [float(t) for t in tensions]
        self._pack_arrays(m, state, cables, params, [0.0] * (m + 12), outputs)
        self._ea = ea
        self._start_holding(m, tensions, hand)
        self._refresh()

    # ------------------------------------------------------------------ stepping
    _TH_AT = _TH
    _CABLE_STRIDE = _CB
    _FREE_AT = 6
    _ACTIVE_AT = 7
    _substep_kernel = staticmethod(rigid_substeps)
    _period_kernel = staticmethod(rigid_period)
    _packed_kernel = staticmethod(rigid_run)

    def _refresh(self) -> None:
        """Recompute the lengths and R of the current pose without stepping."""
        keep = list(self._outputs[: self._m + 3])
        rigid_substeps(self._state, self._cables, self._params, self._inputs, self._outputs,
                       self._m, 0)
        self._outputs[: self._m + 3] = keep
        self._read_state()

    def set_pose(self, position: Sequence[float], rotation: ArrayLike | None = None) -> None:
        """Place the platform at ``position`` [m] with orientation ``rotation`` (3 x 3, platform
        to base frame), at rest (for studies and tests); tensions refresh at the next step."""
        rot = check_rotation(rotation)
        s = self._state
        s[_P : _P + 3] = [float(v) for v in position]
        s[_V : _V + 3] = [0.0, 0.0, 0.0]
        s[_Q : _Q + 4] = quaternion_from_matrix(rot)
        s[_OM : _OM + 3] = [0.0, 0.0, 0.0]
        self._refresh()

    # ------------------------------------------------------------------ state
    @property
    def quaternion(self) -> tuple[float, float, float, float]:
        """Orientation as a unit quaternion (w, x, y, z), platform to base frame."""
        s = self._s
        return (s[_Q], s[_Q + 1], s[_Q + 2], s[_Q + 3])

    @property
    def angular_velocity(self) -> tuple[float, float, float]:
        """Angular velocity omega, platform frame [rad/s]."""
        s = self._s
        return (s[_OM], s[_OM + 1], s[_OM + 2])

    @property
    def rotation(self) -> np.ndarray:
        """Platform orientation R (platform to base frame), shape (3, 3)."""
        o = 4 * self._m + 3
        return np.array(self._o[o : o + 9]).reshape(3, 3)

    @property
    def tilt(self) -> float:
        """Rotation angle of the platform from the base frame's orientation [rad]."""
        return 2.0 * math.acos(min(1.0, abs(self._s[_Q])))

    def _diagnostics_list(self) -> list[float]:
        o = self._o
        m = self._m
        return (
            super()._diagnostics_list() + o[out_own(m) : out_own(m) + 9] + [self.tilt]
            + self._s[_OM : _OM + 3]
        )

    def diagnostics(self) -> dict[str, object]:
        """Ground truth (see :class:`~.plant.Plant`), plus ``platform_rotation`` (9, row-major
        R), ``platform_tilt`` [rad] and ``angular_velocity`` (3, platform frame) [rad/s]."""
        diagnostics = super().diagnostics()
        v = self.diagnostics_values()
        n = 12 + 4 * self._m
        diagnostics["platform_rotation"] = v[n : n + 9]
        diagnostics["platform_tilt"] = v[n + 9]
        diagnostics["angular_velocity"] = v[n + 10 : n + 13]
        return diagnostics

    def _rotation_energy(self) -> float:
        """Rotational kinetic energy 1/2 omega . I omega [J] (omega in the platform frame), plus
        the coupling M p_dot . R (omega x c) of a mass centre c off P."""
        w = np.array(self.angular_velocity)
        coupling = self.total_mass * float(
            np.array(self.velocity) @ (self.rotation @ np.cross(w, self.mass_centre)))
        return 0.5 * float(w @ self.inertia @ w) + coupling
