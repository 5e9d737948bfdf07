"""config: TOML loading and the validated Table view."""

import math

import pytest

from cablehaptics import ConfigurationError
from cablehaptics.config import Table, load_toml


def test_load_toml_reads_a_file(tmp_path):
    path = tmp_path / "a.toml"
    path.write_text('x = 1.5\n[t]\nname = "n"\n')
    assert load_toml(path) == {"x": 1.5, "t": {"name": "n"}}


@pytest.mark.parametrize(
    ("setup", "match"),
    [
        (lambda d: d / "missing.toml", r"file = '.*missing.toml': expected an existing TOML file"),
        (lambda d: d, r"file = .*: expected a readable TOML file \(Is a directory\)"),
        (
            lambda d: (d / "bad.toml").write_text("x = [1, 2") and d / "bad.toml",
            r"bad.toml: file = .*expected valid TOML",
        ),
    ],
)
def test_load_toml_failures_are_configuration_errors(tmp_path, setup, match):
    with pytest.raises(ConfigurationError, match=match) as info:
        load_toml(setup(tmp_path))
    assert info.value.field == "file"


def table(**data):
    return Table(data, "sec", "f.toml")


def test_typed_accessors_return_values():
    t = table(s="a", n=2, f=0.5, v=[1, 2, 3], mx=[[1, 2, 3], [4, 5, 6]], sub={"k": 1})
    assert t.string("s", choices=["a", "b"]) == "a"
    assert t.integer("n", minimum=1) == 2
    assert t.number("f", minimum=0.0, maximum=1.0) == 0.5
    assert t.vector("v") == (1.0, 2.0, 3.0)
    assert t.matrix("mx") == [(1.0, 2.0, 3.0), (4.0, 5.0, 6.0)]
    assert t.table("sub").integer("k") == 1
    assert t.number("absent", 7.0) == 7.0
    t.finish()


@pytest.mark.parametrize(
    ("call", "match"),
    [
        (lambda t: t.string("n"), r"f.toml: sec.n = 2: expected a string"),
        (lambda t: t.string("s", choices=["x", "y"]), r"sec.s = 'a': expected one of \['x', 'y'\]"),
        (lambda t: t.number("s"), r"sec.s = 'a': expected a finite number"),
        (lambda t: t.number("b"), r"sec.b = True: expected a finite number"),
        (lambda t: t.number("nan", unit="m"), r"sec.nan = nan: expected a finite number \[m\]"),
        (lambda t: t.number("f", minimum=1.0), r"sec.f = 0.5: expected a number >= 1"),
        (lambda t: t.number("z", minimum=0.0, exclusive_minimum=True), "expected a number > 0"),
        (lambda t: t.number("f", maximum=0.1), r"sec.f = 0.5: expected a number <= 0.1"),
        (lambda t: t.integer("f"), r"sec.f = 0.5: expected an integer"),
        (lambda t: t.integer("b"), r"sec.b = True: expected an integer"),
        (lambda t: t.integer("n", minimum=3), r"sec.n = 2: expected an integer >= 3"),
        (lambda t: t.vector("v2"), r"sec.v2 = \[1, 2\]: expected 3 numbers"),
        (lambda t: t.vector("vn"), r"sec.vn = .*3 finite numbers"),
        (lambda t: t.matrix("s"), r"sec.s = 'a': expected a list of \[x, y, z\] rows"),
        (lambda t: t.matrix("bad_row"), r"sec.bad_row\[1\] = \[1\]: expected 3 numbers"),
        (lambda t: t.matrix("str_row"), r"sec.str_row\[0\] = .*3 finite numbers"),
        (lambda t: t.table("s"), r"sec.s = 'a': expected a table"),
        (lambda t: t.table("nothere", required=True), r"sec.nothere = '<missing>'"),
        (lambda t: t.tables("s"), r"sec.s = 'a': expected an array of tables"),
        (lambda t: t.raw("nothere"), "expected this required field"),
    ],
)
def test_every_accessor_rejects_bad_values(call, match):
    t = table(
        s="a",
        n=2,
        f=0.5,
        b=True,
        z=0.0,
        nan=math.nan,
        v2=[1, 2],
        vn=[1, math.inf, 2],
        bad_row=[[1, 2, 3], [1]],
        str_row=[["a", 2, 3]],
    )
    with pytest.raises(ConfigurationError, match=match):
        call(t)


def test_finish_rejects_unknown_keys_and_lists_the_known_ones():
    t = table(radius=1.0, radiuss=2.0)
    t.number("radius")
    with pytest.raises(
        ConfigurationError,
        match=r"sec.radiuss = 2.0: expected no such field here; "
        r"known fields are \['radius'\]",
    ):
        t.finish()


def test_arrays_of_tables_are_named_by_index():
    t = table(obj=[{"a": 1}, {"a": "x"}])
    items = t.tables("obj")
    assert items[0].integer("a") == 1
    with pytest.raises(ConfigurationError, match=r"sec.obj\[1\].a = 'x': expected an integer"):
        items[1].integer("a")


def test_root_must_be_a_table():
    with pytest.raises(ConfigurationError, match=r"<root> = \[1\]: expected a table"):
        Table([1])
