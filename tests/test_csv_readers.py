"""Calibration CSV files as loggers write them: columns by name, time, units, BOM, CRLF, size."""

import math
import tracemalloc

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

import cablehaptics as ch
from cablehaptics.calibration.data import read_readings, read_visits, write_readings
from cablehaptics.errors import ConfigurationError

M = 4


def spec(signs=(1, -1, 1, -1), radius=0.02, cpt=16384):
    base = ch.paper_device()
    return ch.DeviceSpec(mechanism=base.mechanism, initial_lengths=base.initial_lengths,
                         reel=ch.ReelSpec(radius=radius, encoder_counts_per_turn=cpt),
                         encoder_signs=signs)


def values(n=7, seed=0):
    return np.random.default_rng(seed).uniform(-0.5, 0.5, size=(n, M))


def write(path, text: str, *, bom=False, crlf=False):
    if crlf:
        text = text.replace("\n", "\r\n")
    path.write_bytes((b"\xef\xbb\xbf" if bom else b"") + text.encode())
    return path


def _cell(x):
    return x if isinstance(x, str) else repr(float(x)) if isinstance(x, float | np.floating) \
        else str(int(x))


def table(names, rows):
    return "\n".join([",".join(names)] + [",".join(map(_cell, r)) for r in rows]) + "\n"


@pytest.mark.parametrize("bom", [False, True])
@pytest.mark.parametrize("crlf", [False, True])
def test_canonical_file_with_bom_and_crlf(tmp_path, bom, crlf):
    v = values()
    p = write(tmp_path / "m.csv", table([f"d_rho_{i + 1}" for i in range(M)],
                                        v), bom=bom, crlf=crlf)
    np.testing.assert_array_equal(read_readings(p, M), v)


@pytest.mark.parametrize("tname", ["t", "time", "Time [s]", "timestamp", "t_s", "time(ms)"])
def test_time_column_is_recognised_and_its_cells_ignored(tmp_path, tname):
    v = values()
    rows = [[f"2026-12-15T13:00:{j:02d}Z", *list(r)] for j, r in enumerate(v)]
    p = write(tmp_path / "m.csv", table([tname] + [f"d_rho_{i + 1}" for i in range(M)], rows))
    np.testing.assert_array_equal(read_readings(p, M), v)


def test_columns_by_name_in_any_order_and_extra_columns_ignored(tmp_path):
    v = values()
    names = ["stamp", "enc_c", "temp", "enc_a", "enc_d", "enc_b"]
    rows = [[j, r[2], 21.5, r[0], r[3], r[1]] for j, r in enumerate(v)]
    p = write(tmp_path / "m.csv", table(names, rows))
    got = read_readings(p, M, columns=["enc_a", "enc_b", "enc_c", "enc_d"])
    np.testing.assert_array_equal(got, v)
    with pytest.raises(ConfigurationError, match=r"columns = 'enc_x'.*enc_a"):
        read_readings(p, M, columns=["enc_a", "enc_b", "enc_c", "enc_x"])
    with pytest.raises(ConfigurationError, match="4 column names"):
        read_readings(p, M, columns=["enc_a"])


def test_named_time_column_and_header_less_files(tmp_path):
    v = values()
    p = write(tmp_path / "m.csv", table(["clk"] + [f"d_rho_{i + 1}" for i in range(M)],
                                        [[j, *list(r)] for j, r in enumerate(v)]))
    with pytest.raises(ConfigurationError, match=r"got also \[.clk.\].*--time-column"):
        read_readings(p, M)  # "clk" is not recognised ...
    np.testing.assert_allclose(read_readings(p, M, time_column="clk"), v, rtol=1e-15)
    bare = write(tmp_path / "bare.csv", "\n".join(",".join(map(_cell, r)) for r in v) + "\n")
    np.testing.assert_array_equal(read_readings(bare, M), v)
    timed = write(tmp_path / "timed.csv",
                  "\n".join(",".join([str(j), *list(map(_cell, r))]) for j, r in enumerate(v)))
    with pytest.raises(ConfigurationError, match=r"columns.*got 5.*--time-column"):
        read_readings(timed, M)
    np.testing.assert_array_equal(read_readings(timed, M, time_column="1"), v)
    np.testing.assert_array_equal(read_readings(timed, M, columns=["2", "3", "4", "5"]), v)


def test_counts_and_radians_convert_through_the_reels_with_signs(tmp_path):
    s = spec()
    counts = np.random.default_rng(2).integers(-200000, 200000, size=(9, M))
    p = write(tmp_path / "c.csv", table(["t", "a", "b", "c", "d"],
                                        [[j, *list(r)] for j, r in enumerate(counts)]))
    got = read_readings(p, M, columns=list("abcd"), units="counts", device=s)
    expected = counts * (2 * math.pi * 0.02 / 16384) * np.array([1, -1, 1, -1])
    np.testing.assert_allclose(got, expected, rtol=1e-14)
    angles = counts * 1e-3
    q = write(tmp_path / "r.csv", table(["a", "b", "c", "d"], angles))
    got = read_readings(q, M, columns=list("abcd"), units="rad", device=s)
    np.testing.assert_allclose(got, angles * 0.02 * np.array([1, -1, 1, -1]), rtol=1e-14)
    with pytest.raises(ConfigurationError, match=r"units = 'counts'.*device file"):
        read_readings(p, M, columns=list("abcd"), units="counts")
    with pytest.raises(ConfigurationError, match="units = 'feet'"):
        read_readings(p, M, units="feet")


@pytest.mark.parametrize(
    "body, match",
    [
        ("1,2,3,4\n1,2,3\n", r"row 2 = '1,2,3'.*4 cells"),
        ("1,2,3,4\n1,2,3,4,5\n", r"row 2 .*4 cells.*got 5"),
        ("1,2,3,4\n\n1,nan,3,4\n", r"row 2, column d_rho_2 = 'nan'"),
        ("1,2,3,4\n1,2,3,1e300\n", r"row 2, column d_rho_4 = '1e\+300 m'.*1000 m.*counts"),
        ("1,2,3,4\n1,2,(1+2j),4\n", r"row 2, column d_rho_3 = '\(1\+2j\)'"),
        ("1,2,3,4\n1,2,1_0,4\n", r"row 2, column d_rho_3 = '1_0'"),
        ("1,,3,4\n", r"row 1, column d_rho_2 = ''"),
    ],
)
def test_bad_cells_are_named(tmp_path, body, match):
    p = write(tmp_path / "bad.csv", "d_rho_1,d_rho_2,d_rho_3,d_rho_4\n" + body)
    with pytest.raises(ConfigurationError, match=match) as info:
        read_readings(p, M)
    assert str(p) in str(info.value) and "\n" not in str(info.value)


def test_non_utf8_and_not_a_file(tmp_path):
    p = tmp_path / "latin.csv"
    p.write_bytes("d_rho_1,d_rho_2,d_rho_3,d_rho_4\n1,2,3,4 # caf\xe9\n".encode("latin-1"))
    with pytest.raises(ConfigurationError, match=r"line 2.*UTF-8"):
        read_readings(p, M)
    with pytest.raises(ConfigurationError, match="readable CSV"):
        read_readings(tmp_path, M)


@pytest.mark.parametrize("first", ["", "d_rho_1,d_rho_2,d_rho_3,d_rho_4", "0.1,0.2,0.3,0.4"])
def test_a_bare_carriage_return_or_nul_is_named(tmp_path, first):
    # found by the property below: the csv module's own error escaped as a traceback
    p = tmp_path / "cr.csv"
    p.write_bytes((first + "\n").encode() + b"0.1,\r0.2,0.3,0.4\x00\n")
    with pytest.raises(ConfigurationError, match=r"cr.csv: (row|line) \d+ = .*bare carriage"):
        read_readings(p, M, block_bytes=64)


def test_block_boundaries_do_not_change_the_result(tmp_path):
    v = values(n=500, seed=4)
    p = tmp_path / "m.csv"
    write_readings(p, v)
    for block in (64, 100, 257, 4096, 1 << 22):
        np.testing.assert_array_equal(read_readings(p, M, block_bytes=block), v)


def test_row_limit_is_enforced_and_named(tmp_path):
    v = values(n=50, seed=5)
    p = tmp_path / "m.csv"
    write_readings(p, v)
    assert read_readings(p, M, max_rows=50).shape == (50, M)
    with pytest.raises(ConfigurationError, match=r"more than 49.*at most 49 data rows"):
        read_readings(p, M, max_rows=49, block_bytes=64)


def test_streaming_large_file_has_bounded_memory(tmp_path):
    """200 000 rows: the reader's peak is the output plus a block, not a Python list per row."""
    n = 200_000
    rng = np.random.default_rng(6)
    v = np.round(rng.uniform(-1, 1, size=(n, M)), 6)
    p = tmp_path / "big.csv"
    with p.open("w") as fh:
        fh.write("time,d_rho_1,d_rho_2,d_rho_3,d_rho_4\n")
        np.savetxt(fh, np.column_stack([np.arange(n) * 1e-3, v]), delimiter=",", fmt="%.6f")
    block = 1 << 20
    tracemalloc.start()
    got = read_readings(p, M, block_bytes=block)
    _, peak = tracemalloc.get_traced_memory()
    tracemalloc.stop()
    np.testing.assert_array_equal(got, v)
    out_bytes = got.nbytes  # 6.4 MB
    assert peak < 2 * out_bytes + 12 * block, (peak, out_bytes)
    # The limit is checked while streaming: refusing costs no more than reading max_rows rows.
    tracemalloc.start()
    with pytest.raises(ConfigurationError, match="more than 1000"):
        read_readings(p, M, max_rows=1000, block_bytes=1 << 16)
    _, peak = tracemalloc.get_traced_memory()
    tracemalloc.stop()
    assert peak < 4 << 20


def test_visits_needs_m_rows(tmp_path):
    write_readings(tmp_path / "v.csv", np.zeros((3, M)))
    with pytest.raises(ConfigurationError, match="exactly m = 4 rows"):
        read_visits(tmp_path / "v.csv", M)


# ------------------------------------------------------------------ properties (hypothesis)
finite = st.floats(min_value=-999.0, max_value=999.0, allow_nan=False, allow_infinity=False)


FIXTURE_OK = [HealthCheck.function_scoped_fixture]


@settings(max_examples=60, deadline=None, suppress_health_check=FIXTURE_OK)
@given(rows=st.lists(st.lists(finite, min_size=M, max_size=M), min_size=1, max_size=30),
       bom=st.booleans(), crlf=st.booleans(), block=st.integers(64, 600))
def test_property_round_trip(tmp_path, rows, bom, crlf, block):
    v = np.array(rows)
    p = tmp_path / "rt.csv"
    write(p, table([f"d_rho_{i + 1}" for i in range(M)], v),
          bom=bom, crlf=crlf)
    np.testing.assert_array_equal(read_readings(p, M, block_bytes=block), v)


cell = st.one_of(
    finite.map(repr),
    st.sampled_from(["", " ", "nan", "inf", "-inf", "1e300", "x", "1+2j", '"3"', "1_0", "\t2"]),
    st.text(alphabet=st.characters(codec="utf-8", exclude_characters="\n\r"), max_size=6),
)


@settings(max_examples=150, deadline=None, suppress_health_check=FIXTURE_OK)
@given(rows=st.lists(st.lists(cell, min_size=1, max_size=6), min_size=0, max_size=8),
       first=st.sampled_from(["d_rho_1,d_rho_2,d_rho_3,d_rho_4",
                              "t,d_rho_1,d_rho_2,d_rho_3,d_rho_4", "", "a,b,c,d"]),
       junk=st.binary(max_size=8))
def test_property_any_text_gives_values_or_one_configuration_error(tmp_path, rows, first, junk):
    p = tmp_path / "fuzz.csv"
    text = first + "\n" + "\n".join(",".join(r) for r in rows)
    p.write_bytes(text.encode() + junk)
    try:
        got = read_readings(p, M, block_bytes=64)
    except ConfigurationError as exc:
        assert "\n" not in str(exc) and str(p) in str(exc)
    else:
        assert got.ndim == 2 and got.shape[1] == M and np.all(np.isfinite(got))
        assert np.all(np.abs(got) <= 1000.0)
