"""The fused path's reference periods (the supervisor holds or ramps, a fault is scheduled) make
``run_loop``'s per-period calls and pack the same records: bit for bit against the per-period
loop (``fused=False``), in memory and on disk, whatever the flushes in between."""

import numpy as np
import pytest

from cablehaptics.experiments.scenarios import build_session
from cablehaptics.runtime import load_log, log_columns, run_loop
from cablehaptics.runtime.log import LogWriter
from cablehaptics.simulation import HAVE_NUMBA

pytestmark = pytest.mark.skipif(not HAVE_NUMBA, reason="the fused path needs numba")

_TIMING = ("wall_time", "compute_time", "lateness")
# a dropout (hold, then fused again after the recovery), a saturated sensor (hold to the end),
# a frozen encoder (the supervisor stops: a ramp, then the end)
_FAULTS = [("sensor_nan", 0.2, {"duration": 0.3}), ("sensor_saturated", 0.1, {}),
           ("encoder_freeze", 0.2, {"cable": 1})]


def _session(fault):
    s = build_session("box_sphere")
    s.device.schedule_fault(fault[0], fault[1], **fault[2])
    return s


def _run(fault, fused, log=None, flush_interval=None):
    s = _session(fault)
    if flush_interval is not None:  # 1e-9 s: a writer that flushes after every record
        cols, units, _ = log_columns(s.device.n_cables, s.device.diagnostics())
        log = LogWriter(log, cols, units=units, flush_interval=flush_interval)
    return run_loop(s.device, s.controller, duration=0.8, supervisor=s.supervisor,
                    fused=fused, log=log)


def _same(a, b):
    assert a.columns == b.columns and len(a) == len(b)
    for c in a.columns:
        if c not in _TIMING:
            np.testing.assert_array_equal(a[c], b[c], err_msg=c)  # NaN where NaN


@pytest.mark.parametrize("fault", _FAULTS, ids=[f[0] for f in _FAULTS])
def test_reference_periods_in_memory_are_the_per_period_records(fault):
    ref = _run(fault, False)
    fused = _run(fault, None)
    assert ref.path == "per-period" and fused.path == "fused"
    # the reference code ran many periods (everything from the event on, until a recovery)
    assert fused.n_steps - fused.fused_periods > 50
    assert fused.n_steps == ref.n_steps and fused.stopped_by == ref.stopped_by
    assert fused.events == ref.events
    _same(ref.log, fused.log)
    # the in-memory log is the run's one table: the fused rows and the reference rows in order
    assert np.all(np.diff(fused.log["t"]) > 0)


@pytest.mark.parametrize("flush_interval", [None, 1e-9])
@pytest.mark.parametrize("fault", _FAULTS, ids=[f[0] for f in _FAULTS])
def test_reference_periods_on_disk_are_the_per_period_records(tmp_path, fault, flush_interval):
    ref = _run(fault, False, tmp_path / "ref")
    fused = _run(fault, None, tmp_path / "fused", flush_interval)
    assert fused.n_steps - fused.fused_periods > 50
    assert fused.n_steps == ref.n_steps and fused.events == ref.events
    a, b = load_log(tmp_path / "ref"), load_log(tmp_path / "fused")
    assert len(b) == fused.n_steps
    _same(a, b)
    assert np.all(np.isnan(b["lateness"])) and np.all(b["compute_time"] > 0)
    assert np.all(np.diff(b["wall_time"]) >= 0)
