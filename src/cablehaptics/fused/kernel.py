"""Many closed-loop periods in one kernel call: the fused simulation path's kernel.

:func:`closed_loop_periods` runs, per control period, exactly what the period-by-period loop
(:func:`cablehaptics.runtime.run_loop`) does with a simulated device, an
:class:`~cablehaptics.control.AdmittanceController` and a
:class:`~cablehaptics.runtime.SafetySupervisor` whose every check takes its fast path:

1. the readings (encoder lengths and rates, force) from the device's report in ``io``;
2. the supervisor's input fast-path test (``SafetySupervisor.check_inputs``);
3. the controller's step: the control step's own kernel :func:`~cablehaptics.control._kernels.
   control_step` on the controller's own buffers (so whatever the control step computes is
   fused as it is);
4. the supervisor's command fast-path test (``SafetySupervisor.command``);
5. the log record (the loop's columns, timing columns left to the caller);
6. the device's period: the commanded torques and end time into ``io``, the sensor's next noise
   block when one is used up, and the plant's own period kernel (``lumped_period`` or
   ``rigid_period``, what ``lumped_run``/``rigid_run`` call: clipping, sub-steps, hand,
   encoders, sensor, ground truth).

It stops *before* a period whose supervisor test fails or whose control step fails, leaving
that period untouched (the controller's state and the world's are restored after a failed
command test)
so that the caller runs it period by period with the reference code; it reports how far it got.
"""

from __future__ import annotations

import math

import numpy as np

from .._jit import maybe_jit
from ..control._kernels import (
    O_CABLES,
    O_CONTACT,
    O_COUNT,
    O_DEPTH,
    O_FORCE,
    O_ITER,
    O_POS,
    O_RMS,
    O_VEL,
    OK,
    P_GRAVITY,
    control_step,
)
from ..simulation.kernels.period import (
    IO_COMMAND,
    IO_DIAGNOSTICS,
    IO_END_TIME,
    IO_REPORT,
    IO_SENSOR,
    unpack_buffer,
)
from ..simulation.plants.lumped import lumped_period
from ..simulation.plants.rigid_body import rigid_period
from ..simulation.sensor import NOISE_BLOCK, SENSOR_NEXT, SENSOR_NOISE
from ._borrow import borrowed

__all__ = [
    "DONE",
    "STOPPED_COMMAND",
    "STOPPED_CONTROLLER",
    "STOPPED_INPUTS",
    "SUP_SIZE",
    "closed_loop_periods",
    "record_width",
]

#: How a call ended: all periods run, or stopped before a period (inputs test, control step,
#: command test).
DONE, STOPPED_INPUTS, STOPPED_CONTROLLER, STOPPED_COMMAND = 0, 1, 2, 3

# the supervisor's constants in ``sup``
(SUP_ON, SUP_STALE, SUP_FLIM, SUP_JUMP, SUP_VMAX, SUP_RES, SUP_TMIN, SUP_TMAX, SUP_BOX,
 SUP_FOLLOW, SUP_TRACK, SUP_FSTEPS, SUP_FDIST) = range(13)
SUP_SIZE = 13

# columns of a record (the loop's log columns, m cables, D plant diagnostics)
C_T, C_WALL, C_LATE, C_COMP, C_POS, C_VEL, C_FS, C_FG, C_FC, C_FT = 0, 1, 2, 3, 4, 7, 10, 13, 16, 19
C_CONTACT, C_DEPTH, C_RES, C_ITER, C_CABLES = 22, 23, 24, 25, 26


@maybe_jit
def record_width(m, n_plant):
    """Columns of a record for m cables and ``n_plant`` plant diagnostics."""
    return C_CABLES + 6 * m + 1 + n_plant + m + 3


@maybe_jit
def closed_loop_periods(
    kind, buf, io, m, n_max, steps0, control_dt, remaining, noise,
    prm, scene, cstate, cout, vel,
    sup, facets, box, last_l, last_f, last_d, commanded, rec,
    follow_c, follow_s, follow_from, follow_new,
):
    """Run up to ``n_max`` closed-loop periods (module docstring).

    Args:
        kind: 0 the lumped plant's period kernel, 1 the rigid body's.
        buf, io: The plant's packed buffer and the device's period array.
        m: Number of cables.
        n_max: Most periods to run.
        steps0: Periods the plant has run so far (its time is steps * control_dt).
        control_dt: Control period [s].
        remaining: Readings left in the sensor's current noise block.
        noise: Pre-drawn noise blocks, one per row (3 NOISE_BLOCK floats), used in order.
        prm, scene, cstate, cout: The controller's kernel buffers (``kernel_buffers()``).
        vel: The model velocity, base frame [m/s] (3), updated.
        sup: The supervisor's constants at the ``SUP_*`` offsets (``SUP_ON`` 0: unsupervised).
        facets: Rows (a, b, c, d) of the shrunk workspace hull.
        box: The optional box's lower and upper corners (6), read if ``sup[SUP_BOX]``.
        last_l, last_f: The supervisor's last lengths (m) [m] and force (3) [N], updated.
        last_d: The desired cable velocities of the last period (m + 1) [m/s], updated; its
            last float is 1.0 if the supervisor has them (``SafetySupervisor._desired`` is not
            ``None``), else 0.0.
        commanded: The torques commanded in the last period (m) [N m], updated; on entry the
            supervisor's last torques.
        rec: Records out, one row per period (``record_width`` columns).
        follow_c, follow_s: The supervisor's ``encoder_frozen`` count per cable (m) and its
            summed wind-in demand (m) [m/s], updated as ``SafetySupervisor.check_inputs``
            does: a length unchanged while the last period wound its cable in faster than
            ``sup[SUP_FOLLOW]`` adds one and the demand's size, a changed length resets both;
            a period in which a count would reach ``sup[SUP_FSTEPS]`` or a sum
            ``sup[SUP_FDIST]`` (the check fires) is left to the reference path.
        follow_from, follow_new: (m, m) and (m): for each cable whose count started in this
            call, ``follow_new`` 1.0 and the torques sent the period before [N m] (the stop
            ramp's start) in its row of ``follow_from``; set, never cleared.

    Returns:
        ``(periods run, noise readings left, noise blocks used, how it ended)``.
    """
    # every array as a borrowed view (no reference counting in the calls below; _borrow)
    buf = borrowed(buf)
    io = borrowed(io)
    noise = borrowed(noise)
    prm = borrowed(prm)
    scene = borrowed(scene)
    cstate = borrowed(cstate)
    cout = borrowed(cout)
    vel = borrowed(vel)
    sup = borrowed(sup)
    facets = borrowed(facets)
    box = borrowed(box)
    last_l = borrowed(last_l)
    last_f = borrowed(last_f)
    last_d = borrowed(last_d)
    commanded = borrowed(commanded)
    rec = borrowed(rec)
    follow_c = borrowed(follow_c)
    follow_s = borrowed(follow_s)
    follow_from = borrowed(follow_from)
    follow_new = borrowed(follow_new)
    r0 = int(io[IO_REPORT])
    s0 = int(io[IO_SENSOR])
    n_plant = int(io[IO_DIAGNOSTICS])
    f0 = r0 + 2 * m
    d0 = f0 + 3
    supervised = sup[SUP_ON] != 0.0
    stale = sup[SUP_STALE] != 0.0
    flim = sup[SUP_FLIM]
    jump = sup[SUP_JUMP]
    vmax = sup[SUP_VMAX]
    res_max = sup[SUP_RES]
    tmin = sup[SUP_TMIN]
    tmax = sup[SUP_TMAX]
    has_box = sup[SUP_BOX] != 0.0
    vfollow = sup[SUP_FOLLOW]
    tracking = sup[SUP_TRACK]
    fsteps = sup[SUP_FSTEPS]
    fdist = sup[SUP_FDIST]
    new_c = np.empty(m)
    new_s = np.empty(m)
    n_facets = facets.shape[0]
    inf = math.inf
    desired = O_CABLES
    raw = O_CABLES + m
    tau = O_CABLES + 2 * m
    lengths = np.empty(m)
    rates = np.empty(m)
    c_save = np.empty(cstate.shape[0])
    s_save = np.empty(scene.shape[0])
    blocks = 0
    c_len = C_CABLES
    c_rate = c_len + m
    c_des = c_rate + m
    c_raw = c_des + m
    c_tau = c_raw + m
    c_sent = c_tau + m
    c_mode = c_sent + m
    c_diag = c_mode + 1
    # the plant's arrays, unpacked once (``lumped_run``/``rigid_run`` do it every call)
    p_state, p_cables, p_params, p_inputs, p_outputs, p_m, p_nsub = unpack_buffer(buf)
    for k in range(n_max):
        steps = steps0 + k
        for i in range(m):
            lengths[i] = io[r0 + i]
            rates[i] = io[r0 + m + i]
        fx = io[f0]
        fy = io[f0 + 1]
        fz = io[f0 + 2]
        # readings the controller refuses or the loops stop on go to the reference path
        total = abs(fx) + abs(fy) + abs(fz)
        for i in range(m):
            total += abs(lengths[i]) + abs(rates[i])
        if not total < inf:
            return k, remaining, blocks, STOPPED_INPUTS
        # 2. the supervisor's inputs fast path (SafetySupervisor.check_inputs)
        if supervised:
            ok = -flim < fx < flim and -flim < fy < flim and -flim < fz < flim
            if ok and stale:
                ok = fx != last_f[0] or fy != last_f[1] or fz != last_f[2]
            for i in range(m):
                if not (-jump <= lengths[i] - last_l[i] <= jump and -vmax <= rates[i] < inf):
                    ok = False
            # the encoder_frozen count (SafetySupervisor.check_inputs' ``follow``), kept
            # aside until the period passes every test
            has_d = last_d[m] != 0.0
            for i in range(m):
                c = follow_c[i]
                s_i = follow_s[i]
                if has_d:
                    if lengths[i] != last_l[i]:
                        if c != 0.0:
                            c = 0.0
                            s_i = 0.0
                    elif last_d[i] < -vfollow:
                        c += 1.0
                        s_i -= last_d[i]
                        if c >= fsteps or s_i >= fdist:
                            ok = False  # the check fires: the reference path runs it
                new_c[i] = c
                new_s[i] = s_i
            if not ok:
                return k, remaining, blocks, STOPPED_INPUTS
        # 3. the control step (its whole state and the world's kept, for a failed command test)
        if supervised:
            c_save[:] = cstate
            s_save[:] = scene
        status = control_step(
            lengths, rates, fx, fy, fz, vel[0], vel[1], vel[2], prm, scene, cstate, cout
        )
        if status != OK:
            return k, remaining, blocks, STOPPED_CONTROLLER
        # 4. the supervisor's command fast path (SafetySupervisor.command)
        if supervised:
            ok = cout[O_RMS] <= res_max
            for i in range(m):
                if not (cout[raw + i] <= tmax and tmin <= cout[tau + i] <= tmax):
                    ok = False
            x = cout[O_POS]
            y = cout[O_POS + 1]
            z = cout[O_POS + 2]
            for j in range(n_facets):
                if not (facets[j, 0] * x + facets[j, 1] * y + facets[j, 2] * z + facets[j, 3]
                        <= 0.0):
                    ok = False
            if has_box and not (box[0] <= x <= box[3] and box[1] <= y <= box[4]
                                and box[2] <= z <= box[5]):
                ok = False
            if not ok:
                # the reference code runs this period again from the same state: the
                # controller's (position, filters) and the world's (proxy, moving bodies)
                cstate[:] = c_save
                scene[:] = s_save
                return k, remaining, blocks, STOPPED_COMMAND
            for i in range(m):
                if new_c[i] == 1.0 and follow_c[i] == 0.0:
                    follow_new[i] = 1.0  # started: the stop would ramp from the last torques
                    for j in range(m):
                        follow_from[i, j] = commanded[j]
                follow_c[i] = new_c[i]
                follow_s[i] = new_s[i]
                last_l[i] = lengths[i]
                last_d[i] = cout[desired + i]
            last_d[m] = tracking
            if stale:
                last_f[0] = fx
                last_f[1] = fy
                last_f[2] = fz
        # 5. the record (timing columns are the caller's)
        row = rec[k]
        row[C_T] = steps * control_dt
        for j in range(3):
            row[C_POS + j] = cout[O_POS + j]
            row[C_VEL + j] = cout[O_VEL + j]
            row[C_FG + j] = prm[P_GRAVITY + j]
            row[C_FC + j] = cout[O_CONTACT + j]
            row[C_FT + j] = cout[O_FORCE + j]
        row[C_FS] = fx
        row[C_FS + 1] = fy
        row[C_FS + 2] = fz
        row[C_CONTACT] = 1.0 if cout[O_COUNT] > 0.0 else 0.0
        row[C_DEPTH] = cout[O_DEPTH]
        row[C_RES] = cout[O_RMS]
        row[C_ITER] = float(int(cout[O_ITER]))
        for i in range(m):
            t_i = cout[tau + i]
            row[c_len + i] = lengths[i]
            row[c_rate + i] = rates[i]
            row[c_des + i] = cout[desired + i]
            row[c_raw + i] = cout[raw + i]
            row[c_tau + i] = t_i
            row[c_sent + i] = t_i
            commanded[i] = t_i
            io[IO_COMMAND + i] = t_i
        row[c_mode] = 0.0
        # the device's diagnostics before the period: the plant's, the commanded torques, then
        # the sensor's true force
        for j in range(n_plant):
            row[c_diag + j] = io[d0 + j]
        for i in range(m):
            row[c_diag + n_plant + i] = commanded[i]
        for j in range(3):
            row[c_diag + n_plant + m + j] = io[d0 + n_plant + j]
        # 6. the device's period
        io[IO_END_TIME] = (steps + 1) * control_dt
        if remaining == 0:
            z0s = s0 + SENSOR_NOISE
            for j in range(3 * NOISE_BLOCK):
                io[z0s + j] = noise[blocks, j]
            io[s0 + SENSOR_NEXT] = 0.0
            remaining = NOISE_BLOCK
            blocks += 1
        remaining -= 1
        if kind == 0:
            lumped_period(p_state, p_cables, p_params, p_inputs, p_outputs, io, p_m, p_nsub)
        else:
            rigid_period(p_state, p_cables, p_params, p_inputs, p_outputs, io, p_m, p_nsub)
        vel[0] = cout[O_VEL]
        vel[1] = cout[O_VEL + 1]
        vel[2] = cout[O_VEL + 2]
    return n_max, remaining, blocks, DONE
