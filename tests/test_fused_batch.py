"""The fused path's speed work keeps the floats: the lumped kernel's one-pass reels against the
tensions-then-reels order, the log table kept without a copy, the chunk spans around stops, the
memoised start tensions, and the Z-width map's cells batched or not, fused or not."""

import math

import numpy as np
import pytest

from cablehaptics.experiments.scenarios import build_session
from cablehaptics.runtime import run_loop
from cablehaptics.runtime.log import LogWriter, _rows_end_to_end
from cablehaptics.simulation import HAVE_NUMBA, start_tensions

pytestmark = pytest.mark.skipif(not HAVE_NUMBA, reason="the fused path needs numba")

_TIMING = ("wall_time", "compute_time", "lateness")


def _table(res):
    log = res.log
    return np.column_stack([log[c] for c in log.columns if c not in _TIMING])


def _two_pass_period():
    """The lumped period with the sub-steps in their first order (every cable's tension, then
    the platform, then every reel), compiled like the plant's own kernel."""
    import numba

    from cablehaptics.simulation.kernels.layout import out_lengths, out_paid
    from cablehaptics.simulation.kernels.period import IO_COMMAND, begin_period, end_period
    from cablehaptics.simulation.kernels.substep import (
        cable_pull,
        drum_drive,
        hand_spring_force,
        handle_readout,
        kernel_scalars,
        load_translation,
        reels_step,
        store_translation,
    )
    from cablehaptics.simulation.plants.lumped import _CB, _TH

    @numba.njit(cache=False, fastmath=False)
    def substeps(state, cables, params, inputs, outputs, m, nsub):
        (dt, radius, inertia, viscous, coulomb, ea, zeta, meff, inv_mass, fgz, mhandle, alpha,
         mode, hmass, kx, ky, kz, bx_, by_, bz_) = kernel_scalars(params)
        px, py, pz, vx, vy, vz, sx, sy, sz, work = load_translation(state)
        th0 = _TH
        om0 = _TH + m
        d0 = m + 3
        hfx = hfy = hfz = ax = ay = az = 0.0
        for k in range(nsub):
            s = (k + 0.5) / nsub
            fx = 0.0
            fy = 0.0
            fz = fgz
            for i in range(m):
                base = i * _CB
                tension = 0.0
                el = 0.0
                if cables[base + 4] > 0.5:
                    tension, el, ux, uy, uz = cable_pull(
                        px - cables[base], py - cables[base + 1], pz - cables[base + 2],
                        vx, vy, vz, cables[base + 3] + radius * state[th0 + i],
                        radius * state[om0 + i], ea, zeta, meff,
                    )
                    if el > 0.0:
                        fx -= tension * ux
                        fy -= tension * uy
                        fz -= tension * uz
                outputs[i] = tension
                outputs[d0 + i] = drum_drive(tension, el, radius, ea, inputs[i])
            gx, gy, gz = hand_spring_force(
                mode, s, inputs, m, kx, ky, kz, bx_, by_, bz_, px, py, pz, vx, vy, vz
            )
            ax = (fx + gx) * inv_mass
            ay = (fy + gy) * inv_mass
            az = (fz + gz) * inv_mass
            vx += dt * ax
            vy += dt * ay
            vz += dt * az
            px += dt * vx
            py += dt * vy
            pz += dt * vz
            work += reels_step(state, th0, om0, outputs, d0, inputs, inertia, viscous, coulomb,
                               dt, m)
            hfx, hfy, hfz, sx, sy, sz = handle_readout(
                gx, gy, gz, ax, ay, az, hmass, mhandle, sx, sy, sz, alpha
            )
        store_translation(state, outputs, m, px, py, pz, vx, vy, vz, ax, ay, az, sx, sy, sz,
                          work, hfx, hfy, hfz)
        paid = out_paid(m)
        lengths = out_lengths(m)
        for i in range(m):
            outputs[paid + i] = radius * state[th0 + i]
            base = i * _CB
            dx = px - cables[base]
            dy = py - cables[base + 1]
            dz = pz - cables[base + 2]
            outputs[lengths + i] = math.sqrt(dx * dx + dy * dy + dz * dz)

    @numba.njit(cache=False, fastmath=False)
    def periods(state, cables, params, inputs, outputs, io, m, nsub, n, next_at, torques):
        for k in range(n):
            io[next_at] = 0.0  # the same noise sample every period (no draws here)
            for i in range(m):
                io[IO_COMMAND + i] = torques[k, i]
            begin_period(io, inputs, m)
            substeps(state, cables, params, inputs, outputs, m, nsub)
            end_period(io, state, outputs, inputs, m, _TH)

    return periods


def test_one_pass_reels_give_the_floats_of_the_two_pass_order():
    from cablehaptics.simulation.kernels.period import IO_COMMAND, IO_SENSOR, unpack_buffer
    from cablehaptics.simulation.plants.lumped import lumped_run
    from cablehaptics.simulation.sensor import SENSOR_NEXT

    s = build_session("box_sphere", plant="lumped")
    run_loop(s.device, s.controller, duration=0.3)  # a moving, held, pressing handle
    _kind, buf, io, m = s.device.fused_arrays()
    rng = np.random.default_rng(7)
    n = 400
    # torques from zero (slack cables, the reels' stiction) to beyond the limit (clipped)
    torques = rng.uniform(-0.05, 0.6, size=(n, m))
    torques[100:140] = 0.0
    next_at = int(io[IO_SENSOR]) + SENSOR_NEXT
    b_ref, io_ref = buf.copy(), io.copy()
    state, cables, params, inputs, outputs, mm, nsub = unpack_buffer(b_ref)
    _two_pass_period()(state, cables, params, inputs, outputs, io_ref, mm, nsub, n, next_at,
                       torques)
    b_new, io_new = buf.copy(), io.copy()
    for k in range(n):
        io_new[next_at] = 0.0
        io_new[IO_COMMAND : IO_COMMAND + m] = torques[k]
        lumped_run(b_new, io_new)
    assert np.array_equal(b_ref.view(np.int64), b_new.view(np.int64))  # every bit
    assert np.array_equal(io_ref.view(np.int64), io_new.view(np.int64))
    assert not np.array_equal(b_new, buf)  # it moved


def test_a_run_with_many_stops_is_the_same_floats_and_its_log_is_the_kernels_table():
    """The box-and-sphere demo stops the fast path often (an encoder standing still while its
    cable is wound in: the supervisor's encoder_frozen count is the reference path's), so the
    run goes through short chunks, reference periods written into the table, and the spans
    that grow again after a stop."""
    runs = {}
    for fused in (False, None):
        s = build_session("box_sphere", plant="lumped")
        runs[fused] = run_loop(s.device, s.controller, duration=3.0, supervisor=s.supervisor,
                               fused=fused)
    ref, fused = runs[False], runs[None]
    assert 0 < fused.fused_periods < fused.n_steps  # fused, with reference periods between
    np.testing.assert_array_equal(_table(ref), _table(fused))
    assert ref.events == fused.events and ref.n_steps == fused.n_steps
    data = fused.log.data
    assert data.flags.writeable and data.shape == (fused.n_steps, len(fused.log.columns))
    # a view of the table the kernel wrote (a joined copy of the chunks would be flat)
    assert data.base is not None and data.base.shape == data.shape


def test_rows_laid_end_to_end_are_kept_without_a_copy():
    table = np.arange(40.0).reshape(10, 4)
    view = _rows_end_to_end([table[0:3], table[3:4], table[4:9]])
    assert view is not None and np.shares_memory(view, table)
    np.testing.assert_array_equal(view, table[:9].ravel())
    assert _rows_end_to_end([table[0:3], table[4:9]]) is None  # a gap
    assert _rows_end_to_end([table[3:4], table[0:3]]) is None  # out of order
    assert _rows_end_to_end([table[0:3], np.zeros((2, 4))]) is None  # another array
    assert _rows_end_to_end([table[0:3], table[3:4].tobytes()]) is None  # packed bytes
    assert _rows_end_to_end([]) is None
    # the in-memory log gives the same records either way
    columns = ["t", "a", "b", "c"]
    logs = []
    for copy in (True, False):
        w = LogWriter(None, columns)
        w.push_records(table[0:6], copy=copy)
        w.flush()
        w.push_records(table[6:10], copy=copy)
        logs.append(w.to_runlog())
        w.close()
    for log in logs:
        np.testing.assert_array_equal(log.data, table)
    assert np.shares_memory(logs[1].data, table) and not np.shares_memory(logs[0].data, table)


def test_the_runner_writes_into_the_callers_rows():
    from cablehaptics.fused import fused_runner
    from cablehaptics.runtime.loop import log_columns

    rows = []
    for into in (False, True):
        s = build_session("box_sphere", plant="lumped")
        columns, _units, _layout = log_columns(s.device.n_cables, s.device.diagnostics())
        runner, why = fused_runner(s.device, s.controller, None, len(columns))
        assert runner is not None, why
        out = np.full((600, runner.width), np.nan) if into else None
        rec = runner.run(500, out)
        assert len(rec) == 500 and not runner.stopped
        if into:
            assert np.shares_memory(rec, out) and np.isnan(out[500:]).all()
        rows.append(np.delete(rec, [1, 2, 3], axis=1))  # the timing columns are the caller's
    np.testing.assert_array_equal(rows[0], rows[1])


def test_start_tensions_are_remembered_by_their_exact_inputs():
    from cablehaptics.device.spec import paper_device

    spec = paper_device()
    p0 = spec.home_position()
    first = start_tensions(spec.mechanism, p0, (0.0, 0.0, -5.0), 5.0)
    first[:] = -1.0  # the caller's copy: the memo is not touched
    again = start_tensions(spec.mechanism, p0, (0.0, 0.0, -5.0), 5.0)
    other = start_tensions(spec.mechanism, p0, (0.0, 0.0, -9.0), 5.0)
    for f, t in (((0.0, 0.0, -5.0), again), ((0.0, 0.0, -9.0), other)):
        # the linear programme's answer: holds the force, every cable at least 5 N
        w = spec.mechanism.structure_matrix(p0)
        np.testing.assert_allclose(w @ t, -np.asarray(f), atol=1e-9)
        assert (t >= 5.0 - 1e-9).all()
    from scipy.optimize import linprog

    w = spec.mechanism.structure_matrix(p0)
    direct = linprog(np.ones(w.shape[1]), A_eq=w, b_eq=-np.asarray((0.0, 0.0, -5.0)),
                     bounds=[(5.0, None)] * w.shape[1], method="highs").x
    assert np.array_equal(again, direct)  # the same floats as solving it now
    assert not np.array_equal(again, other)


def _cells():
    base = {"plant": "lumped", "duration": 0.8, "window": 0.15, "seed": 0,
            "model_damping": 4.0, "energy_tolerance": 0.01, "oscillation_tolerance": 2.0e-5}
    # soft and stiff walls, light and heavy virtual masses
    return [{**base, "stiffness": k, "damping": c, "mass": m}
            for k, c, m in ((1.0e4, 20.0, 0.5), (5.0e5, 0.0, 0.5), (1.0e5, 100.0, 2.0))]


def _same_cell(a, b):
    assert a.keys() == b.keys()
    for key in a:
        x, y = a[key], b[key]
        if isinstance(x, float) and math.isnan(x):
            assert isinstance(y, float) and math.isnan(y), key
        else:
            assert x == y, key


def test_zwidth_cells_batched_or_not_fused_or_not_are_the_same():
    from cablehaptics.experiments.executor import SerialExecutor
    from cablehaptics.experiments.stability import _strike

    tasks = _cells()
    alone = [_strike(t) for t in tasks]
    batched = SerialExecutor().map_batched(_strike, tasks, per_worker=1)
    per_period = [_strike({**t, "fused": False}) for t in tasks]
    assert {r["reason"] for r in alone} >= {"stable"}
    for a, b, c in zip(alone, batched, per_period, strict=True):
        _same_cell(a, b)
        _same_cell(a, c)


def test_a_recording_with_a_scheduled_fault_gives_way_and_resumes():
    """A recording whose device has a fault scheduled: the fused runner is not ready for the
    periods the fault touches (they run by the reference code), then takes over again."""
    from cablehaptics.experiments.recording import record_closed_loop

    recs = []
    for fused in (False, None):
        s = build_session("box_sphere", plant="lumped")
        s.device.schedule_fault("sensor_saturated", 0.2, duration=0.05)
        s.device.schedule_fault("encoder_jump", 0.3, cable=1, size=0.002)
        recs.append(record_closed_loop(s.device, s.controller, 0.5, dt=s.dt, fused=fused))
    ref, fused = recs
    assert len(ref) == len(fused) == 500
    for name in ("time", "position", "true_position", "sensor_force", "torques", "tensions",
                 "hand_force"):
        np.testing.assert_array_equal(getattr(ref, name), getattr(fused, name), err_msg=name)
    # the saturated readings were recorded, and the reading's jump at 0.3 s
    assert np.abs(ref.sensor_force[201:249]).max() > np.abs(ref.sensor_force[:200]).max()
