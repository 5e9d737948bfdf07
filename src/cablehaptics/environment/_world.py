"""The world step as kernels: proxy (god-object) rendering with friction, scripted motion,
movable rigid bodies, and the penalty law with moving objects (see :mod:`.proxy`).

Written in the numba-compatible subset of :mod:`cablehaptics._jit`, on the packed scene of
:mod:`._layout` (its world block and the motion and body blocks are state the kernels advance).
:func:`world_contact` is what the control step calls in place of the static penalty sum; it
returns the same 11 values as :func:`._kernels.scene_contact`.
"""

from __future__ import annotations

import math

import numpy as np

from .._jit import maybe_jit
from ._kernels import (
    CAST,
    object_contact,
    object_query,
    scene_contact,
    shape_query,
    to_base,
    to_local,
)
from ._layout import (
    BODY,
    DAMPING,
    E_BODIES,
    E_BODY0,
    E_DYNAMIC,
    E_FORCE,
    E_GRAVITY,
    E_INIT,
    E_NORMALS,
    E_OBJ,
    E_PLANES,
    E_PROXY,
    E_RENDER,
    E_SIZE,
    E_STICK,
    E_SUBSTEPS,
    E_TIME,
    KIND,
    MOTION,
    MU_D,
    MU_S,
    PARAM,
    POSE,
    PREV,
    ROW,
    STIFFNESS,
)

#: The proxy is kept this far outside every surface [m] (against round-off; K_c SKIN is the
#: force it costs: 2 mN at 2e4 N/m).
SKIN = 1e-7
#: A surface within this distance of the proxy constrains it [m].
TOUCH = 1e-6
#: An object the proxy is deeper inside than this does not constrain it (released) [m].
RELEASE = 1e-5
#: Constraint iterations of one proxy step.
ITERATIONS = 8

# Motion script block (offsets from its start).
M_T0 = 0  # base translation [m] (3)
M_R0 = 3  # base rotation, rows (9)
M_V = 12  # velocity [m/s] (3)
M_A = 15  # oscillation amplitude [m] (3)
M_FREQ = 18  # oscillation frequency [Hz]
M_PHASE = 19  # oscillation phase [rad]
M_W = 20  # angular velocity (rotation vector rate) [rad/s] (3)
M_B = 23  # angular oscillation amplitude (rotation vector) [rad] (3)
M_SIZE = 26

# Rigid-body block (offsets from its start).
B_OBJ = 0  # index of its object
B_MASS = 1  # [kg]
B_INERTIA = 2  # principal inertia in the object's frame [kg m^2] (3)
B_QUAT = 5  # orientation quaternion (w, x, y, z) of the object's frame (4)
B_VEL = 9  # velocity of the origin (centre of mass) [m/s], base frame (3)
B_OMEGA = 12  # angular velocity [rad/s], base frame (3)
B_FORCE = 15  # the user's force on the body this step [N], base frame (3)
B_TORQUE = 18  # its torque about the centre of mass [N m] (3)
B_USER_IMPULSE = 21  # accumulated user impulse [N s] (3)
B_WORLD_IMPULSE = 24  # accumulated impulse of gravity and the static world [N s] (3)
B_MU_S = 27
B_MU_D = 28
B_NPTS = 29
B_PTS = 30  # contact points (x, y, z, radius) in the object's frame [m]
B_HEADER = 30


@maybe_jit
def rotation_rows(wx, wy, wz, out, o):
    """Write the rotation matrix (rows) of the rotation vector w [rad] to ``out[o:o + 9]``."""
    angle = math.sqrt(wx * wx + wy * wy + wz * wz)
    if angle == 0.0:
        for k in range(9):
            out[o + k] = 1.0 if k % 4 == 0 else 0.0
        return
    kx = wx / angle
    ky = wy / angle
    kz = wz / angle
    c = math.cos(angle)
    s = math.sin(angle)
    v = 1.0 - c
    out[o] = c + kx * kx * v
    out[o + 1] = kx * ky * v - kz * s
    out[o + 2] = kx * kz * v + ky * s
    out[o + 3] = ky * kx * v + kz * s
    out[o + 4] = c + ky * ky * v
    out[o + 5] = ky * kz * v - kx * s
    out[o + 6] = kz * kx * v - ky * s
    out[o + 7] = kz * ky * v + kx * s
    out[o + 8] = c + kz * kz * v


@maybe_jit
def quaternion_rows(data, q, out, o):
    """Write the rotation matrix (rows) of the unit quaternion ``data[q:q + 4]`` to ``out[o:]``."""
    w = data[q]
    x = data[q + 1]
    y = data[q + 2]
    z = data[q + 3]
    out[o] = 1.0 - 2.0 * (y * y + z * z)
    out[o + 1] = 2.0 * (x * y - w * z)
    out[o + 2] = 2.0 * (x * z + w * y)
    out[o + 3] = 2.0 * (x * y + w * z)
    out[o + 4] = 1.0 - 2.0 * (x * x + z * z)
    out[o + 5] = 2.0 * (y * z - w * x)
    out[o + 6] = 2.0 * (x * z - w * y)
    out[o + 7] = 2.0 * (y * z + w * x)
    out[o + 8] = 1.0 - 2.0 * (x * x + y * y)


@maybe_jit
def advance_motions(data, n, time):
    """Scripted objects: previous pose <- pose, pose <- the script's pose at ``time`` [s]."""
    scratch = np.empty(9)
    for i in range(n):
        o = i * ROW
        m = int(data[o + MOTION])
        if m < 0:
            continue
        for k in range(12):
            data[o + PREV + k] = data[o + POSE + k]
        phase = data[m + M_PHASE]
        s = math.sin(2.0 * math.pi * data[m + M_FREQ] * time + phase) - math.sin(phase)
        for k in range(3):
            data[o + POSE + k] = data[m + M_T0 + k] + data[m + M_V + k] * time + data[
                m + M_A + k
            ] * s
        rotation_rows(
            data[m + M_W] * time + data[m + M_B] * s,
            data[m + M_W + 1] * time + data[m + M_B + 1] * s,
            data[m + M_W + 2] * time + data[m + M_B + 2] * s,
            scratch,
            0,
        )
        r = o + POSE + 3
        for a in range(3):
            for b in range(3):
                acc = 0.0
                for k in range(3):
                    acc += scratch[3 * a + k] * data[m + M_R0 + 3 * k + b]
                data[r + 3 * a + b] = acc


@maybe_jit
def _add_plane(planes, count, nx, ny, nz, b, obj):
    """Add the half-space n . y >= b (object ``obj``) unless it duplicates one; new count."""
    for k in range(count):
        if (
            planes[5 * k + 4] == obj
            and planes[5 * k] * nx + planes[5 * k + 1] * ny + planes[5 * k + 2] * nz
            > 1.0 - 1e-9
        ):
            if b > planes[5 * k + 3]:
                planes[5 * k + 3] = b
            return count
    if count >= 3:
        return count
    planes[5 * count] = nx
    planes[5 * count + 1] = ny
    planes[5 * count + 2] = nz
    planes[5 * count + 3] = b
    planes[5 * count + 4] = obj
    return count + 1


@maybe_jit
def _gather(data, n, x, y, z, planes, hits, nhits):
    """The constraint planes at the proxy (x, y, z): each object it touches gives the tangent
    half-space of its closest point, pushed out by :data:`SKIN`; hit planes of this step whose
    object it still touches are kept (a concave corner of one mesh). Returns their number."""
    count = 0
    for i in range(n):
        g, nx, ny, nz = object_contact(data, i, x, y, z)
        if g < TOUCH and g > -RELEASE:
            count = _add_plane(planes, count, nx, ny, nz, nx * x + ny * y + nz * z - g + SKIN, i)
    for h in range(nhits):
        obj = int(hits[5 * h + 4])
        g = object_contact(data, obj, x, y, z)[0]
        if g < TOUCH and g > -RELEASE:
            count = _add_plane(
                planes, count, hits[5 * h], hits[5 * h + 1], hits[5 * h + 2], hits[5 * h + 3],
                obj,
            )
    return count


@maybe_jit
def _project(planes, count, gx, gy, gz):
    """The point closest to the goal g in the intersection of the half-spaces n_k . y >= b_k.

    Every subset of the (at most 3) planes is tried as the active set: y = g + sum l_k n_k with
    n_j . y = b_j on the subset, kept if every l_k >= 0 and y satisfies all planes (KKT).
    Returns ``(yx, yy, yz, ok)``.
    """
    feasible = True
    for k in range(count):
        if planes[5 * k] * gx + planes[5 * k + 1] * gy + planes[5 * k + 2] * gz < planes[
            5 * k + 3
        ] - 1e-15:
            feasible = False
    if feasible:
        return gx, gy, gz, True
    best = math.inf
    bx = gx
    by = gy
    bz = gz
    found = False
    for mask in range(1, 1 << count):
        idx0 = -1
        idx1 = -1
        idx2 = -1
        m = 0
        for k in range(count):
            if mask & (1 << k):
                if m == 0:
                    idx0 = k
                elif m == 1:
                    idx1 = k
                else:
                    idx2 = k
                m += 1
        # Gram system G l = r with G_jk = n_j . n_k, r_j = b_j - n_j . g
        r0 = planes[5 * idx0 + 3] - (
            planes[5 * idx0] * gx + planes[5 * idx0 + 1] * gy + planes[5 * idx0 + 2] * gz
        )
        l0 = l1 = l2 = 0.0
        if m == 1:
            l0 = r0
        else:
            r1 = planes[5 * idx1 + 3] - (
                planes[5 * idx1] * gx + planes[5 * idx1 + 1] * gy + planes[5 * idx1 + 2] * gz
            )
            c01 = _dot(planes, idx0, idx1)
            if m == 2:
                det = 1.0 - c01 * c01
                if det < 1e-10:
                    continue
                l0 = (r0 - c01 * r1) / det
                l1 = (r1 - c01 * r0) / det
            else:
                r2 = planes[5 * idx2 + 3] - (
                    planes[5 * idx2] * gx + planes[5 * idx2 + 1] * gy
                    + planes[5 * idx2 + 2] * gz
                )
                c02 = _dot(planes, idx0, idx2)
                c12 = _dot(planes, idx1, idx2)
                # G = [[1, a, b], [a, 1, c], [b, c, 1]] solved by its adjugate
                det = 1.0 + 2.0 * c01 * c02 * c12 - c01 * c01 - c02 * c02 - c12 * c12
                if det < 1e-10:
                    continue
                a11 = 1.0 - c12 * c12
                a12 = c02 * c12 - c01
                a13 = c01 * c12 - c02
                a22 = 1.0 - c02 * c02
                a23 = c01 * c02 - c12
                a33 = 1.0 - c01 * c01
                l0 = (a11 * r0 + a12 * r1 + a13 * r2) / det
                l1 = (a12 * r0 + a22 * r1 + a23 * r2) / det
                l2 = (a13 * r0 + a23 * r1 + a33 * r2) / det
        if l0 < 0.0 or l1 < 0.0 or l2 < 0.0:
            continue
        yx = gx + l0 * planes[5 * idx0]
        yy = gy + l0 * planes[5 * idx0 + 1]
        yz = gz + l0 * planes[5 * idx0 + 2]
        if m >= 2:
            yx += l1 * planes[5 * idx1]
            yy += l1 * planes[5 * idx1 + 1]
            yz += l1 * planes[5 * idx1 + 2]
        if m == 3:
            yx += l2 * planes[5 * idx2]
            yy += l2 * planes[5 * idx2 + 1]
            yz += l2 * planes[5 * idx2 + 2]
        ok = True
        for k in range(count):
            if planes[5 * k] * yx + planes[5 * k + 1] * yy + planes[5 * k + 2] * yz < planes[
                5 * k + 3
            ] - 1e-12:
                ok = False
        if not ok:
            continue
        d = (yx - gx) ** 2 + (yy - gy) ** 2 + (yz - gz) ** 2
        if d < best:
            best = d
            bx = yx
            by = yy
            bz = yz
            found = True
    return bx, by, bz, found


@maybe_jit
def _dot(planes, a, b):
    return (
        planes[5 * a] * planes[5 * b]
        + planes[5 * a + 1] * planes[5 * b + 1]
        + planes[5 * a + 2] * planes[5 * b + 2]
    )


@maybe_jit
def _cast(data, n, x, y, z, ex, ey, ez):
    """The first entry of the segment into any object: ``(t, object, nx, ny, nz)`` (t > 1: none)."""
    best = 2.0
    obj = -1
    bx = 0.0
    by = 0.0
    bz = 1.0
    for i in range(n):
        t, nx, ny, nz = object_query(data, i, CAST, x, y, z, ex, ey, ez)
        if t < best:
            best = t
            obj = i
            bx = nx
            by = ny
            bz = nz
    return best, obj, bx, by, bz


@maybe_jit
def remap_proxy(data, n):
    """Carry the proxy with the objects that moved since the last step (previous-pose remap).

    For each moving or movable object: if it constrained the proxy in the last step, the proxy
    keeps its place in the object's frame (it rides on the surface); otherwise the object's
    motion relative to the proxy (the proxy's path from its place in the previous pose's frame to
    its place in the new one) is cast against the object, and if the surface would pass the
    proxy, the proxy is pushed to just outside it. A moving surface never crosses the proxy.
    """
    e = n * ROW
    if data[e + E_INIT] == 0.0:
        return
    x = data[e + E_PROXY]
    y = data[e + E_PROXY + 1]
    z = data[e + E_PROXY + 2]
    for i in range(n):
        o = i * ROW
        if data[o + MOTION] < 0.0 and data[o + BODY] < 0.0:
            continue
        ax, ay, az = to_local(data, o + PREV, x, y, z)
        bx, by, bz = to_local(data, o + POSE, x, y, z)
        touching = False
        for k in range(int(data[e + E_PLANES])):
            if int(data[e + E_OBJ + k]) == i:
                touching = True
        if touching:
            x, y, z = to_base(data, o + POSE, ax, ay, az)
            continue
        dx = bx - ax
        dy = by - ay
        dz = bz - az
        length = math.sqrt(dx * dx + dy * dy + dz * dz)
        if length == 0.0:
            continue
        t, nx, ny, nz = shape_query(data[o + KIND], data, o + PARAM, CAST, ax, ay, az, bx, by, bz)
        if t > 1.0:
            continue
        cosine = -(dx * nx + dy * ny + dz * nz) / length
        back = SKIN / (length * max(cosine, 1e-3))
        s = max(t - back, 0.0)
        x, y, z = to_base(data, o + POSE, ax + s * dx, ay + s * dy, az + s * dz)
    data[e + E_PROXY] = x
    data[e + E_PROXY + 1] = y
    data[e + E_PROXY + 2] = z


@maybe_jit
def proxy_step(data, n, gx, gy, gz):
    """Move the proxy toward the goal g (base frame [m]) and return the contact on the user.

    The god-object step (Zilles and Salisbury 1995; Ruspini et al. 1997): the proxy x moves to the
    point nearest g allowed by the constraint planes of the surfaces it touches (at most three);
    the segment to it is cast against every object, and where it enters one, the proxy stops
    :data:`SKIN` short and that surface's plane joins the constraints; repeated (at most
    :data:`ITERATIONS` times) until the proxy reaches its target. It never enters an object, so
    thin plates cannot be pushed through.

    Friction (per object, of the first constraint plane): with the frictionless target T, the
    goal's depth d_n = |T - g| (the normal force is K_c d_n) and the slide s = |T - x| (the
    tangential force is K_c s): the proxy sticks (stays) while s <= mu_s d_n; once that is
    exceeded it slides, to mu_d d_n short of T along x -> T (the tangential force is then
    mu_d K_c d_n), until s <= mu_d d_n, when it sticks again. Out of contact it is sticking.

    The force on the user is a spring from the proxy, f_c = K_c (x - g), with K_c the largest
    stiffness of the constraining objects; each constraint plane whose object the goal
    penetrates adds c_w n n^T to the damping of eq. (26).

    Returns:
        The 11 values of :func:`._kernels.scene_contact` (force, damping matrix, depth, count).
    """
    e = n * ROW
    if data[e + E_INIT] == 0.0:
        data[e + E_PROXY] = gx
        data[e + E_PROXY + 1] = gy
        data[e + E_PROXY + 2] = gz
        data[e + E_INIT] = 1.0
        data[e + E_STICK] = 1.0
    x = data[e + E_PROXY]
    y = data[e + E_PROXY + 1]
    z = data[e + E_PROXY + 2]
    planes = np.empty(15)
    hits = np.empty(15)
    nhits = 0
    count = 0
    first = True  # friction not yet applied this step
    applied = False  # friction limited this step's target
    for _it in range(ITERATIONS):
        count = _gather(data, n, x, y, z, planes, hits, nhits)
        tx, ty, tz, ok = _project(planes, count, gx, gy, gz)
        if not ok:
            break
        if count == 0:
            data[e + E_STICK] = 1.0
        elif first:
            first = False
            dn = math.sqrt((tx - gx) ** 2 + (ty - gy) ** 2 + (tz - gz) ** 2)
            s = math.sqrt((tx - x) ** 2 + (ty - y) ** 2 + (tz - z) ** 2)
            o = int(planes[4]) * ROW
            mu_s = data[o + MU_S]
            mu_d = data[o + MU_D]
            if dn == 0.0:
                data[e + E_STICK] = 1.0
            elif mu_s > 0.0:
                if data[e + E_STICK] != 0.0 and s <= mu_s * dn:
                    break  # stick: the proxy stays
                if s <= mu_d * dn * (1.0 + 1e-9):
                    data[e + E_STICK] = 1.0
                    break  # slid to rest (the goal stopped): stick again
                data[e + E_STICK] = 0.0
                k = 1.0 - mu_d * dn / s
                tx = x + k * (tx - x)
                ty = y + k * (ty - y)
                tz = z + k * (tz - z)
                applied = True
        dx = tx - x
        dy = ty - y
        dz = tz - z
        length = math.sqrt(dx * dx + dy * dy + dz * dz)
        if length < 1e-13:
            break
        t, obj, nx, ny, nz = _cast(data, n, x, y, z, tx, ty, tz)
        if t > 1.0:
            # Reached its target. (On a curved surface the tangent-plane move leaves it a
            # little off the surface; the next step's cast brings it back: one move per step.)
            x = tx
            y = ty
            z = tz
            break
        cosine = -(dx * nx + dy * ny + dz * nz) / length
        s = max(t - SKIN / (length * max(cosine, 1e-3)), 0.0)
        x += s * dx
        y += s * dy
        z += s * dz
        if nhits < 3:
            hx = x + (t - s) * dx
            hy = y + (t - s) * dy
            hz = z + (t - s) * dz
            hits[5 * nhits] = nx
            hits[5 * nhits + 1] = ny
            hits[5 * nhits + 2] = nz
            hits[5 * nhits + 3] = nx * hx + ny * hy + nz * hz + SKIN
            hits[5 * nhits + 4] = obj
            nhits += 1
        if applied:
            break
    data[e + E_PROXY] = x
    data[e + E_PROXY + 1] = y
    data[e + E_PROXY + 2] = z
    # The contact: the planes of the last constraint gathering, and the surfaces hit since.
    for h in range(nhits):
        count = _add_plane(
            planes, count, hits[5 * h], hits[5 * h + 1], hits[5 * h + 2], hits[5 * h + 3],
            int(hits[5 * h + 4]),
        )
    fx = x - gx
    fy = y - gy
    fz = z - gz
    stiffness = 0.0
    sxx = sxy = sxz = syy = syz = szz = depth = 0.0
    active = 0
    for k in range(count):
        nx = planes[5 * k]
        ny = planes[5 * k + 1]
        nz = planes[5 * k + 2]
        obj = int(planes[5 * k + 4])
        o = obj * ROW
        pen = nx * fx + ny * fy + nz * fz  # how far the goal is behind the proxy along n
        data[e + E_NORMALS + 3 * k] = nx
        data[e + E_NORMALS + 3 * k + 1] = ny
        data[e + E_NORMALS + 3 * k + 2] = nz
        data[e + E_OBJ + k] = obj
        if data[o + STIFFNESS] > stiffness:
            stiffness = data[o + STIFFNESS]
        if pen > 0.0:
            active += 1
            if pen > depth:
                depth = pen
            if data[o + BODY] < 0.0:  # a movable body's contact is a pure spring (docs)
                cw = data[o + DAMPING]
                sxx += cw * nx * nx
                sxy += cw * nx * ny
                sxz += cw * nx * nz
                syy += cw * ny * ny
                syz += cw * ny * nz
                szz += cw * nz * nz
    data[e + E_PLANES] = count
    if count == 0:
        stiffness = 0.0
    fx *= stiffness
    fy *= stiffness
    fz *= stiffness
    data[e + E_FORCE] = fx
    data[e + E_FORCE + 1] = fy
    data[e + E_FORCE + 2] = fz
    if active == 0:
        # The goal is on the free side of every plane (it is at the proxy or leaving).
        sxx = sxy = sxz = syy = syz = szz = 0.0
    return fx, fy, fz, sxx, sxy, sxz, syy, syz, szz, depth, active


@maybe_jit
def push_bodies(data, n, fx, fy, fz, px, py, pz):
    """Apply minus the user's contact force f (base frame [N]) at the proxy p to the bodies.

    f is split over the final constraint planes: its components along their normals (least
    squares on at most three normals) go to each plane's object, the rest (friction) to the
    first plane's; shares of static objects are dropped. Each body's share is added once to its
    force and to its torque about its centre of mass.
    """
    e = n * ROW
    count = int(data[e + E_PLANES])
    if count == 0:
        return
    has_body = False
    for k in range(count):
        if data[int(data[e + E_OBJ + k]) * ROW + BODY] >= 0.0:
            has_body = True
    if not has_body:
        return
    nrm = np.empty(9)
    share = np.zeros(9)
    for k in range(count):
        for a in range(3):
            nrm[3 * k + a] = data[e + E_NORMALS + 3 * k + a]
    # Normal components: l = G^-1 N^T f, solved by Gram-Schmidt on the normals.
    rx = fx
    ry = fy
    rz = fz
    if count == 1:
        lam = nrm[0] * fx + nrm[1] * fy + nrm[2] * fz
        share[0] = lam * nrm[0]
        share[1] = lam * nrm[1]
        share[2] = lam * nrm[2]
    else:
        # Project f on each normal in turn (exact for orthogonal normals, a fair split otherwise).
        for k in range(count):
            lam = nrm[3 * k] * rx + nrm[3 * k + 1] * ry + nrm[3 * k + 2] * rz
            share[3 * k] = lam * nrm[3 * k]
            share[3 * k + 1] = lam * nrm[3 * k + 1]
            share[3 * k + 2] = lam * nrm[3 * k + 2]
            rx -= share[3 * k]
            ry -= share[3 * k + 1]
            rz -= share[3 * k + 2]
        rx = fx
        ry = fy
        rz = fz
    for k in range(count):
        rx -= share[3 * k]
        ry -= share[3 * k + 1]
        rz -= share[3 * k + 2]
    share[0] += rx
    share[1] += ry
    share[2] += rz
    for k in range(count):
        o = int(data[e + E_OBJ + k]) * ROW
        b = int(data[o + BODY])
        if b < 0:
            continue
        # Minus the force on the user, at the proxy.
        _push_body(data, o, b, -share[3 * k], -share[3 * k + 1], -share[3 * k + 2], px, py, pz)


@maybe_jit
def _push_body(data, o, b, sx, sy, sz, x, y, z):
    """Add the force (sx, sy, sz) [N, base frame] at (x, y, z) [m] to body b (object row o):
    to its force, and its moment about the object's origin to its torque [N m]."""
    data[b + B_FORCE] += sx
    data[b + B_FORCE + 1] += sy
    data[b + B_FORCE + 2] += sz
    cx = x - data[o + POSE]
    cy = y - data[o + POSE + 1]
    cz = z - data[o + POSE + 2]
    data[b + B_TORQUE] += cy * sz - cz * sy
    data[b + B_TORQUE + 1] += cz * sx - cx * sz
    data[b + B_TORQUE + 2] += cx * sy - cy * sx


@maybe_jit
def _world_inverse_inertia(data, o, b, out):
    """(R diag(1/I) R^T) of body b (object row o) into ``out[0:9]`` (rows)."""
    r = o + POSE + 3
    for i in range(3):
        for j in range(3):
            acc = 0.0
            for k in range(3):
                acc += data[r + 3 * i + k] * data[r + 3 * j + k] / data[b + B_INERTIA + k]
            out[3 * i + j] = acc


@maybe_jit
def _apply_impulse(data, b, inv, jx, jy, jz, rx, ry, rz):
    m = data[b + B_MASS]
    data[b + B_VEL] += jx / m
    data[b + B_VEL + 1] += jy / m
    data[b + B_VEL + 2] += jz / m
    tx = ry * jz - rz * jy
    ty = rz * jx - rx * jz
    tz = rx * jy - ry * jx
    data[b + B_OMEGA] += inv[0] * tx + inv[1] * ty + inv[2] * tz
    data[b + B_OMEGA + 1] += inv[3] * tx + inv[4] * ty + inv[5] * tz
    data[b + B_OMEGA + 2] += inv[6] * tx + inv[7] * ty + inv[8] * tz


@maybe_jit
def integrate_bodies(data, n, dt):
    """Advance every movable body over dt [s] under the user's force of this step, gravity and
    penalty contacts with friction against the static world (sub-stepped, semi-implicit Euler).

    A contact point (with its radius) of the body inside a static object j gives a normal force
    max(K_j depth - c_j v_n, 0) along j's normal, applied at the touching point; Coulomb friction
    at each contact is an impulse stopping its tangential velocity if that needs at most
    mu_s f_n h (sticking), else mu_d f_n h against it (sliding), h the sub-step; mu are the
    body's own coefficients. Moving (scripted) objects count as static world here; bodies do not
    touch each other. Then previous pose <- pose and the pose advances.
    """
    e = n * ROW
    nb = int(data[e + E_BODIES])
    if nb == 0:
        return
    steps = int(data[e + E_SUBSTEPS])
    h = dt / steps
    gxw = data[e + E_GRAVITY]
    gyw = data[e + E_GRAVITY + 1]
    gzw = data[e + E_GRAVITY + 2]
    inv = np.empty(9)
    b = int(data[e + E_BODY0])
    for _body in range(nb):
        obj = int(data[b + B_OBJ])
        o = obj * ROW
        m = data[b + B_MASS]
        npts = int(data[b + B_NPTS])
        contacts = np.empty(8 * npts)
        for k in range(12):
            data[o + PREV + k] = data[o + POSE + k]
        for _s in range(steps):
            _world_inverse_inertia(data, o, b, inv)
            fx = data[b + B_FORCE] + m * gxw
            fy = data[b + B_FORCE + 1] + m * gyw
            fz = data[b + B_FORCE + 2] + m * gzw
            tx = data[b + B_TORQUE]
            ty = data[b + B_TORQUE + 1]
            tz = data[b + B_TORQUE + 2]
            wix = m * gxw
            wiy = m * gyw
            wiz = m * gzw
            vx = data[b + B_VEL]
            vy = data[b + B_VEL + 1]
            vz = data[b + B_VEL + 2]
            wx = data[b + B_OMEGA]
            wy = data[b + B_OMEGA + 1]
            wz = data[b + B_OMEGA + 2]
            cx = data[o + POSE]
            cy = data[o + POSE + 1]
            cz = data[o + POSE + 2]
            # Normal forces of the contacts (kept for the friction impulses below).
            nc = 0
            for p in range(npts):
                q = b + B_PTS + 4 * p
                px, py, pz = to_base(data, o + POSE, data[q], data[q + 1], data[q + 2])
                radius = data[q + 3]
                for j in range(n):
                    if j == obj or data[j * ROW + BODY] >= 0.0:
                        continue
                    g, nx, ny, nz = object_contact(data, j, px, py, pz)
                    g -= radius
                    if not g < 0.0:
                        continue
                    rx = px - radius * nx - cx
                    ry = py - radius * ny - cy
                    rz = pz - radius * nz - cz
                    ux = vx + wy * rz - wz * ry
                    uy = vy + wz * rx - wx * rz
                    uz = vz + wx * ry - wy * rx
                    vn = ux * nx + uy * ny + uz * nz
                    fn = -data[j * ROW + STIFFNESS] * g - data[j * ROW + DAMPING] * vn
                    if fn <= 0.0:
                        continue
                    fx += fn * nx
                    fy += fn * ny
                    fz += fn * nz
                    wix += fn * nx
                    wiy += fn * ny
                    wiz += fn * nz
                    tx += ry * fn * nz - rz * fn * ny
                    ty += rz * fn * nx - rx * fn * nz
                    tz += rx * fn * ny - ry * fn * nx
                    if nc < npts:
                        c = 8 * nc
                        contacts[c] = rx
                        contacts[c + 1] = ry
                        contacts[c + 2] = rz
                        contacts[c + 3] = nx
                        contacts[c + 4] = ny
                        contacts[c + 5] = nz
                        contacts[c + 6] = fn
                        nc += 1
            # Velocities: forces, then the gyroscopic term, then friction impulses.
            data[b + B_VEL] = vx + h * fx / m
            data[b + B_VEL + 1] = vy + h * fy / m
            data[b + B_VEL + 2] = vz + h * fz / m
            # I_w w (I_w = R diag(I) R^T), for the gyroscopic torque -w x I_w w
            r = o + POSE + 3
            lx = 0.0
            ly = 0.0
            lz = 0.0
            for i in range(3):
                bw = data[r + i] * wx + data[r + 3 + i] * wy + data[r + 6 + i] * wz
                bw *= data[b + B_INERTIA + i]
                lx += data[r + 3 * 0 + i] * bw
                ly += data[r + 3 * 1 + i] * bw
                lz += data[r + 3 * 2 + i] * bw
            tx -= wy * lz - wz * ly
            ty -= wz * lx - wx * lz
            tz -= wx * ly - wy * lx
            data[b + B_OMEGA] = wx + h * (inv[0] * tx + inv[1] * ty + inv[2] * tz)
            data[b + B_OMEGA + 1] = wy + h * (inv[3] * tx + inv[4] * ty + inv[5] * tz)
            data[b + B_OMEGA + 2] = wz + h * (inv[6] * tx + inv[7] * ty + inv[8] * tz)
            for c8 in range(nc):
                c = 8 * c8
                rx = contacts[c]
                ry = contacts[c + 1]
                rz = contacts[c + 2]
                nx = contacts[c + 3]
                ny = contacts[c + 4]
                nz = contacts[c + 5]
                fn = contacts[c + 6]
                vx = data[b + B_VEL]
                vy = data[b + B_VEL + 1]
                vz = data[b + B_VEL + 2]
                wx = data[b + B_OMEGA]
                wy = data[b + B_OMEGA + 1]
                wz = data[b + B_OMEGA + 2]
                ux = vx + wy * rz - wz * ry
                uy = vy + wz * rx - wx * rz
                uz = vz + wx * ry - wy * rx
                vn = ux * nx + uy * ny + uz * nz
                ux -= vn * nx
                uy -= vn * ny
                uz -= vn * nz
                speed = math.sqrt(ux * ux + uy * uy + uz * uz)
                if speed == 0.0:
                    continue
                ex = ux / speed
                ey = uy / speed
                ez = uz / speed
                # effective mass along e: 1/m + (r x e) . I^-1 (r x e)
                ax = ry * ez - rz * ey
                ay = rz * ex - rx * ez
                az = rx * ey - ry * ex
                k = 1.0 / m + ax * (inv[0] * ax + inv[1] * ay + inv[2] * az) + ay * (
                    inv[3] * ax + inv[4] * ay + inv[5] * az
                ) + az * (inv[6] * ax + inv[7] * ay + inv[8] * az)
                stop = speed / k
                j = stop if stop <= data[b + B_MU_S] * fn * h else data[b + B_MU_D] * fn * h
                _apply_impulse(data, b, inv, -j * ex, -j * ey, -j * ez, rx, ry, rz)
                wix -= j * ex / h
                wiy -= j * ey / h
                wiz -= j * ez / h
            data[b + B_WORLD_IMPULSE] += h * wix
            data[b + B_WORLD_IMPULSE + 1] += h * wiy
            data[b + B_WORLD_IMPULSE + 2] += h * wiz
            data[b + B_USER_IMPULSE] += h * data[b + B_FORCE]
            data[b + B_USER_IMPULSE + 1] += h * data[b + B_FORCE + 1]
            data[b + B_USER_IMPULSE + 2] += h * data[b + B_FORCE + 2]
            # Pose: position, then the quaternion q += h/2 (0, w) q, normalised.
            data[o + POSE] += h * data[b + B_VEL]
            data[o + POSE + 1] += h * data[b + B_VEL + 1]
            data[o + POSE + 2] += h * data[b + B_VEL + 2]
            wx = data[b + B_OMEGA]
            wy = data[b + B_OMEGA + 1]
            wz = data[b + B_OMEGA + 2]
            qw = data[b + B_QUAT]
            qx = data[b + B_QUAT + 1]
            qy = data[b + B_QUAT + 2]
            qz = data[b + B_QUAT + 3]
            hw = 0.5 * h
            nw = qw + hw * (-wx * qx - wy * qy - wz * qz)
            nx = qx + hw * (wx * qw + wy * qz - wz * qy)
            ny = qy + hw * (wy * qw + wz * qx - wx * qz)
            nz = qz + hw * (wz * qw + wx * qy - wy * qx)
            norm = 1.0 / math.sqrt(nw * nw + nx * nx + ny * ny + nz * nz)
            data[b + B_QUAT] = nw * norm
            data[b + B_QUAT + 1] = nx * norm
            data[b + B_QUAT + 2] = ny * norm
            data[b + B_QUAT + 3] = nz * norm
            quaternion_rows(data, b + B_QUAT, data, o + POSE + 3)
        for k in range(6):
            data[b + B_FORCE + k] = 0.0
        b += B_HEADER + 4 * npts


@maybe_jit
def penalty_bodies(data, n, x, y, z):
    """The paper's penalty law at P with moving objects: each movable object in contact gets
    minus its own penalty force, eq. (25), at P."""
    e = n * ROW
    if data[e + E_BODIES] == 0.0:
        return
    for i in range(n):
        o = i * ROW
        b = int(data[o + BODY])
        if b < 0:
            continue
        g, nx, ny, nz = object_contact(data, i, x, y, z)
        if not g < 0.0:
            continue
        k = data[o + STIFFNESS] * g  # minus eq. (25)
        _push_body(data, o, b, k * nx, k * ny, k * nz, x, y, z)


@maybe_jit
def world_contact(data, n, x, y, z, dt):
    """The environment stage of the control step at the goal P = (x, y, z) [m, base frame].

    With the penalty law and nothing moving it is :func:`._kernels.scene_contact` exactly.
    Otherwise, in order: the scene time advances by dt [s] and the scripted objects take their
    new poses; the proxy is remapped by every object that moved (:func:`remap_proxy`); the
    contact is computed (the proxy step, or the penalty sum); minus the contact force goes to
    the movable bodies, which are integrated over dt. Returns :func:`scene_contact`'s 11 values.
    """
    e = n * ROW
    proxy = data[e + E_RENDER] != 0.0
    dynamic = data[e + E_DYNAMIC] != 0.0
    if not proxy and not dynamic:
        return scene_contact(data, n, x, y, z)
    if dynamic:
        data[e + E_TIME] += dt
        advance_motions(data, n, data[e + E_TIME])
    if proxy:
        if dynamic:
            remap_proxy(data, n)
        out = proxy_step(data, n, x, y, z)
        if dynamic:
            push_bodies(
                data, n, out[0], out[1], out[2], data[e + E_PROXY], data[e + E_PROXY + 1],
                data[e + E_PROXY + 2],
            )
    else:
        out = scene_contact(data, n, x, y, z)
        penalty_bodies(data, n, x, y, z)
    if dynamic:
        integrate_bodies(data, n, dt)
    return out


__all__ = [
    "E_SIZE",
    "ITERATIONS",
    "RELEASE",
    "SKIN",
    "TOUCH",
    "advance_motions",
    "integrate_bodies",
    "proxy_step",
    "push_bodies",
    "remap_proxy",
    "world_contact",
]
