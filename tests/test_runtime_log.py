"""The run log: format, round trips, crash tolerance and CSV export."""

import csv
import json

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from cablehaptics.errors import ConfigurationError
from cablehaptics.runtime import LogWriter, RunLog, export_csv, load_log
from cablehaptics.runtime.log import EVENTS_FILE, HEADER_FILE, SIGNALS_FILE

COLUMNS = ["t", "p_x", "p_y", "p_z", "tension_1", "tension_2"]


def _write(path, rows, **kw):
    w = LogWriter(path, COLUMNS, units={"t": "s", "p_x": "m"}, metadata={"run": "test"}, **kw)
    for r in rows:
        w.push(w.pack(*r))
    w.event({"t": 0.5, "step": 5, "name": "sensor_nan", "action": "hold", "detail": {}})
    w.close({"wall_time": 1.0})
    return w


def test_round_trip_every_value_and_metadata(tmp_path):
    rng = np.random.default_rng(1)
    rows = rng.normal(size=(257, len(COLUMNS)))
    rows[3, 2] = np.nan
    rows[4, 1] = np.inf
    _write(tmp_path / "log", rows.tolist())
    log = load_log(tmp_path / "log")
    assert log.columns == COLUMNS
    np.testing.assert_array_equal(log.to_numpy(), rows)  # bit-exact, NaN and inf included
    assert log.units["t"] == "s" and log.units["tension_1"] == ""
    assert log.metadata == {"run": "test"}
    assert log.events[0]["name"] == "sensor_nan"
    assert log.timing == {"wall_time": 1.0}
    np.testing.assert_array_equal(log["p_y"], rows[:, 2])
    np.testing.assert_array_equal(log.vector("p"), rows[:, 1:4])
    np.testing.assert_array_equal(log.per_cable("tension"), rows[:, 4:6])
    assert log.n_cables == 0  # no length_i columns in this log


def test_header_documents_the_binary_layout(tmp_path):
    _write(tmp_path / "log", [[float(i)] * 6 for i in range(10)])
    header = json.loads((tmp_path / "log" / HEADER_FILE).read_text())
    assert header["format"] == "cablehaptics-log" and header["version"] == 1
    assert header["dtype"] == "<f8" and header["record_size"] == 8 * len(COLUMNS)
    raw = (tmp_path / "log" / SIGNALS_FILE).read_bytes()
    assert len(raw) == 10 * 8 * len(COLUMNS)
    # Independent reader: the raw file is little-endian float64 records in column order.
    arr = np.frombuffer(raw, dtype="<f8").reshape(10, len(COLUMNS))
    np.testing.assert_array_equal(arr[:, 0], np.arange(10.0))


@settings(max_examples=25, deadline=None)
@given(n=st.integers(0, 40), cut=st.integers(1, 8 * len(COLUMNS) - 1))
def test_truncated_last_record_and_event_line_are_ignored(tmp_path_factory, n, cut):
    path = tmp_path_factory.mktemp("log")
    rows = [[float(i + j) for j in range(len(COLUMNS))] for i in range(n + 1)]
    _write(path, rows)
    signals = path / SIGNALS_FILE
    signals.write_bytes(signals.read_bytes()[: n * 8 * len(COLUMNS) + cut])
    with (path / EVENTS_FILE).open("a") as fh:
        fh.write('{"t": 1.0, "na')  # a crash in the middle of a line
    log = load_log(path)
    assert len(log) == n
    np.testing.assert_array_equal(log.to_numpy(), np.array(rows[:n]).reshape(n, len(COLUMNS)))
    assert [e["name"] for e in log.events] == ["sensor_nan"]


def test_structured_and_dataframe_views(tmp_path):
    rows = np.arange(30.0).reshape(5, 6)
    _write(tmp_path / "log", rows.tolist())
    log = load_log(tmp_path / "log")
    rec = log.to_structured()
    assert rec.dtype.names == tuple(COLUMNS)
    np.testing.assert_array_equal(rec["tension_2"], rows[:, 5])
    df = log.to_dataframe()
    assert list(df.columns) == COLUMNS
    np.testing.assert_array_equal(df["p_x"].to_numpy(), rows[:, 1])


def test_in_memory_log_matches_disk_log(tmp_path):
    rows = np.random.default_rng(2).normal(size=(50, 6)).tolist()
    mem = LogWriter(None, COLUMNS)
    for r in rows:
        mem.append(r)
    mem.close()
    _write(tmp_path / "log", rows)
    np.testing.assert_array_equal(mem.to_runlog().data, load_log(tmp_path / "log").data)


def test_flush_interval_bounds_what_is_pending(tmp_path):
    w = LogWriter(tmp_path / "log", COLUMNS, flush_interval=0.05)
    size = tmp_path / "log" / SIGNALS_FILE
    w.push(w.pack(*range(6)))
    assert not w.maybe_flush(w._last_flush + 0.01)
    assert size.stat().st_size == 0
    assert w.maybe_flush(w._last_flush + 0.06)
    assert size.stat().st_size == 48
    w.close()


def test_csv_has_named_columns_and_exact_values(tmp_path):
    rows = np.random.default_rng(3).normal(size=(20, 6))
    rows[2, 3] = np.nan
    _write(tmp_path / "log", rows.tolist())
    out = export_csv(tmp_path / "log", tmp_path / "out" / "run.csv")
    with out.open() as fh:
        table = list(csv.reader(fh))
    assert table[0] == COLUMNS
    back = np.array([[float(v) for v in row] for row in table[1:]])
    np.testing.assert_array_equal(back, rows)  # %.17g round-trips float64 exactly
    sub = export_csv(load_log(tmp_path / "log"), tmp_path / "sub.csv", columns=["t", "p_z"])
    assert sub.read_text().splitlines()[0] == "t,p_z"


def test_bad_input_errors_name_the_field(tmp_path):
    with pytest.raises(ConfigurationError, match=r"log.columns = \['t'\]: expected unique"):
        LogWriter(None, ["t", "t"])
    with pytest.raises(ConfigurationError, match=r"log.columns"):
        LogWriter(None, [])
    with pytest.raises(ConfigurationError, match=r"log.flush_interval = 5"):
        LogWriter(None, COLUMNS, flush_interval=5)
    w = LogWriter(None, COLUMNS)
    with pytest.raises(ConfigurationError, match=r"log.record = '2 values': expected 6 values"):
        w.append([1.0, 2.0])
    with pytest.raises(ConfigurationError, match=r"expected a log directory holding header.json"):
        load_log(tmp_path / "missing")
    _write(tmp_path / "log", [[0.0] * 6])
    with pytest.raises(ConfigurationError, match=r"already holds a log"):
        LogWriter(tmp_path / "log", COLUMNS)
    log = load_log(tmp_path / "log")
    with pytest.raises(ConfigurationError, match=r"column = 'nope': expected one of the log's"):
        log["nope"]
    with pytest.raises(ConfigurationError, match=r"columns = 'nope'"):
        export_csv(log, tmp_path / "x.csv", columns=["nope"])
    (tmp_path / "bad").mkdir()
    (tmp_path / "bad" / HEADER_FILE).write_text('{"format": "other"}')
    with pytest.raises(ConfigurationError, match=r"log.header.format = 'other'"):
        load_log(tmp_path / "bad")


def test_runlog_is_a_plain_dataclass():
    log = RunLog(columns=["t", "x"], data=np.zeros((3, 2)))
    assert len(log) == 3 and "x" in log and "y" not in log
