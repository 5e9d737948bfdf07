"""Bad input through the CLI and the API: one line naming the field, exit code 2, nothing written.

Every case of issue 14 (and those rejected cleanly before it, so none regresses). A case is a set
of input files, a command line and the field its one-line error must name. The CLI runs in
process (``cablehaptics.cli.main.main``) in an empty directory; after it, that directory holds
exactly the input files. A few cases also run as real subprocesses.
"""

import math
import os
import subprocess
import sys
import tomllib
from pathlib import Path

import numpy as np
import pytest
import tomli_w
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

import cablehaptics as ch
from cablehaptics.calibration.data import read_measurements
from cablehaptics.cli.main import main
from cablehaptics.errors import CableHapticsError, ConfigurationError, DeviceError

SRC = Path(__file__).resolve().parents[1] / "src"


# ------------------------------------------------------------------ baseline files
def device_dict():
    return tomllib.loads(ch.paper_device().to_toml_text())


def scene_dict():
    return ch.builtin_scene("box_sphere").to_dict()


def hand_dict():
    return {
        "mode": "position", "relative": True,
        "waypoints": [{"t": 0.0, "position": [0.0, 0.0, 0.0]},
                      {"t": 1.0, "position": [0.05, 0.0, 0.0]}],
    }


def force_hand_dict():
    return {"mode": "force", "waypoints": [{"t": 0.0, "force": [0.0, 0.0, 0.0]},
                                          {"t": 1.0, "force": [5.0, 0.0, 0.0]}]}


def edit(base, path, value):
    """``base`` with the dotted ``path`` (list indices as ints) set to ``value``."""
    d = base() if callable(base) else base
    node = d
    for key in path[:-1]:
        node = node[key]
    node[path[-1]] = value
    return d


def drop(base, path):
    d = base()
    node = d
    for key in path[:-1]:
        node = node[key]
    del node[path[-1]]
    return d


def toml(d) -> bytes:
    return tomli_w.dumps(d).encode()


def latin1_toml(d) -> bytes:
    return b'# caf\xe9 (latin-1)\n' + toml(d)


def many_cables(m):
    d = device_dict()
    k = np.arange(m)
    anchors = np.column_stack([np.cos(k), np.sin(k), 0.1 * (k % 7)]) * 2.0
    d["geometry"]["anchors"] = anchors.tolist()
    d["geometry"]["attachments"] = (0.05 * anchors).tolist()
    del d["geometry"]["initial_lengths"]
    return d


CSV_HEADER = "d_rho_1,d_rho_2,d_rho_3,d_rho_4\n"


def csv_rows(n, seed=0):
    v = np.random.default_rng(seed).uniform(-0.3, 0.3, size=(n, 4))
    return CSV_HEADER + "".join(",".join(repr(float(x)) for x in r) + "\n" for r in v)


RUN = ["run", "--duration", "0.01", "--quiet", "--out", "out"]
CAL = ["calibrate", "m.csv", "--quiet", "--out", "result.json"]

# (id, files {name: bytes}, argv, field named in the message)
CASES = [
    # --- device files, through `device --config` and `run --device`
    ("device non-UTF-8", {"d.toml": latin1_toml(device_dict())},
     ["device", "--config", "d.toml"], "UTF-8"),
    ("device non-UTF-8 run", {"d.toml": latin1_toml(device_dict())},
     [*RUN, "--device", "d.toml"], "UTF-8"),
    ("device anchors 1e300", {"d.toml": toml(edit(device_dict, ["geometry", "anchors", 2, 0],
                                                  1e300))},
     ["device", "--config", "d.toml"], "geometry.anchors[2]"),
    ("device attachments 1e300",
     {"d.toml": toml(edit(device_dict, ["geometry", "attachments", 1, 1], 1e300))},
     ["device", "--config", "d.toml"], "geometry.attachments[1]"),
    ("device 1000 cables", {"d.toml": toml(many_cables(1000))},
     ["device", "--config", "d.toml"], "geometry.anchors"),
    ("device 3 cables", {"d.toml": toml(many_cables(3))},
     ["device", "--config", "d.toml"], "anchors"),
    ("reel radius 1e-300", {"d.toml": toml(edit(device_dict, ["reel", "radius"], 1e-300))},
     ["device", "--config", "d.toml"], "reel.radius"),
    ("max_stretch 1e6", {"d.toml": toml(edit(device_dict, ["cable", "max_stretch"], 1e6))},
     ["device", "--config", "d.toml"], "cable.max_stretch"),
    ("sensor bandwidth 1e300",
     {"d.toml": toml(edit(device_dict, ["sensor", "bandwidth"], 1e300))},
     ["device", "--config", "d.toml"], "sensor.bandwidth"),
    ("encoder counts 2^63-1",
     {"d.toml": toml(edit(device_dict, ["reel", "encoder_counts_per_turn"], 2**63 - 1))},
     [*CAL[:2], "--device", "d.toml", *CAL[2:]], "reel.encoder_counts_per_turn"),
    ("encoder counts 0",
     {"d.toml": toml(edit(device_dict, ["reel", "encoder_counts_per_turn"], 0))},
     ["device", "--config", "d.toml"], "reel.encoder_counts_per_turn"),
    ("platform mass 1e300", {"d.toml": toml(edit(device_dict, ["platform", "mass"], 1e300))},
     ["device", "--config", "d.toml"], "platform.mass"),
    ("max torque 1e300", {"d.toml": toml(edit(device_dict, ["actuator", "max_torque"], 1e300))},
     ["device", "--config", "d.toml"], "actuator.max_torque"),
    ("sensor range string",
     {"d.toml": toml(edit(device_dict, ["sensor", "range"], "200 N"))},
     ["device", "--config", "d.toml"], "sensor.range"),
    ("reel radius negative", {"d.toml": toml(edit(device_dict, ["reel", "radius"], -0.02))},
     ["device", "--config", "d.toml"], "reel.radius"),
    ("min tension above max", {"d.toml": toml(edit(device_dict, ["actuator", "min_tension"],
                                                   500.0))},
     ["device", "--config", "d.toml"], "actuator.min_tension"),
    ("typo in reel", {"d.toml": toml(edit(device_dict, ["reel", "raduis"], 0.02))},
     ["device", "--config", "d.toml"], "reel.raduis"),
    ("typo in sensor lists the section's fields",
     {"d.toml": toml(edit(device_dict, ["sensor", "bandwith"], 500.0))},
     ["device", "--config", "d.toml"],
     "sensor.bandwith = 500.0: expected no such field here; known fields are ['bandwidth', "
     "'bias', 'handle_mass', 'noise_std', 'range']"),
    ("typo in geometry lists the section's fields",
     {"d.toml": toml(edit(device_dict, ["geometry", "initial_length"], [1.0] * 4))},
     ["device", "--config", "d.toml"],
     "known fields are ['anchors', 'attachments', 'initial_lengths']"),
    ("no initial lengths to run", {"d.toml": toml(drop(device_dict, ["geometry",
                                                                     "initial_lengths"]))},
     [*RUN, "--device", "d.toml"], "geometry.initial_lengths = None: expected the initial cable "
     "lengths"),
    ("unknown section", {"d.toml": toml(edit(device_dict, ["motor"], {"kv": 1.0}))},
     ["device", "--config", "d.toml"], "motor"),
    ("no geometry", {"d.toml": toml(drop(device_dict, ["geometry"]))},
     ["device", "--config", "d.toml"], "geometry"),
    ("anchor row of 2", {"d.toml": toml(edit(device_dict, ["geometry", "anchors", 0],
                                             [0.0, 1.0]))},
     ["device", "--config", "d.toml"], "geometry.anchors[0]"),
    ("anchor nan", {"d.toml": toml(edit(device_dict, ["geometry", "anchors", 0, 1],
                                        float("nan")))},
     ["device", "--config", "d.toml"], "geometry.anchors[0]"),
    ("initial lengths inconsistent",
     {"d.toml": toml(edit(device_dict, ["geometry", "initial_lengths"], [0.3, 2.5, 0.4, 2.9]))},
     ["device", "--config", "d.toml"], "geometry.initial_lengths"),
    ("initial lengths wrong count",
     {"d.toml": toml(edit(device_dict, ["geometry", "initial_lengths"], [1.0, 1.0]))},
     ["device", "--config", "d.toml"], "geometry.initial_lengths"),
    ("encoder signs bad", {"d.toml": toml(edit(device_dict, ["reel", "encoder_signs"],
                                               [1, 0, 1, 1]))},
     ["device", "--config", "d.toml"], "reel.encoder_signs"),
    ("toml syntax", {"d.toml": b"[geometry\nanchors = 1\n"},
     ["device", "--config", "d.toml"], "valid TOML"),
    ("device missing", {}, ["device", "--config", "nope.toml"], "nope.toml"),
    ("device is a directory", {"dir/x": b""}, ["device", "--config", "dir"], "dir"),
    # --- scene files, through `run --scene`
    ("scene non-UTF-8", {"s.toml": latin1_toml(scene_dict())},
     [*RUN, "--scene", "s.toml"], "UTF-8"),
    ("scene stiffness 1e12", {"s.toml": toml(edit(scene_dict, ["objects", 0, "stiffness"],
                                                  1e12))},
     [*RUN, "--scene", "s.toml"], "objects[0].stiffness"),
    ("scene virtual mass 1e-12", {"s.toml": toml(edit(scene_dict, ["mass"], 1e-12))},
     [*RUN, "--scene", "s.toml"], "mass"),
    ("scene damping 1e300", {"s.toml": toml(edit(scene_dict, ["damping"], 1e300))},
     [*RUN, "--scene", "s.toml"], "damping"),
    ("scene center 1e300", {"s.toml": toml(edit(scene_dict, ["objects", 0, "center"],
                                                [1e300, 0.0, 0.0]))},
     [*RUN, "--scene", "s.toml"], "objects[0].center"),
    ("scene gravity 1e300", {"s.toml": toml(edit(scene_dict, ["gravity_force"],
                                                 [0.0, 0.0, -1e300]))},
     [*RUN, "--scene", "s.toml"], "gravity_force"),
    ("scene negative mass", {"s.toml": toml(edit(scene_dict, ["mass"], -1.0))},
     [*RUN, "--scene", "s.toml"], "mass"),
    ("scene bad type", {"s.toml": toml(edit(scene_dict, ["objects", 0, "type"], "torus"))},
     [*RUN, "--scene", "s.toml"], "objects[0].type"),
    ("scene unknown name", {}, [*RUN, "--scene", "no_such_scene"], "scene"),
    # --- hand scripts, through `run --hand`
    ("hand non-UTF-8", {"h.toml": latin1_toml(hand_dict())},
     [*RUN, "--hand", "h.toml"], "UTF-8"),
    ("hand waypoint t 1e300", {"h.toml": toml(edit(hand_dict, ["waypoints", 1, "t"], 1e300))},
     [*RUN, "--hand", "h.toml"], "waypoints[1].t"),
    ("hand force 1e6 N", {"h.toml": toml(edit(force_hand_dict, ["waypoints", 1, "force"],
                                              [1e6, 0.0, 0.0]))},
     [*RUN, "--hand", "h.toml"], "waypoints[1].force"),
    ("hand position 1e300", {"h.toml": toml(edit(hand_dict, ["waypoints", 1, "position"],
                                                 [1e300, 0.0, 0.0]))},
     [*RUN, "--hand", "h.toml"], "waypoints[1].position"),
    ("hand stiffness 1e12", {"h.toml": toml(edit(hand_dict, ["stiffness"], 1e12))},
     [*RUN, "--hand", "h.toml"], "stiffness"),
    ("hand times decrease", {"h.toml": toml(edit(hand_dict, ["waypoints", 1, "t"], -1.0))},
     [*RUN, "--hand", "h.toml"], "waypoints[1].t"),
    ("hand bad mode", {"h.toml": toml(edit(hand_dict, ["mode"], "telekinesis"))},
     [*RUN, "--hand", "h.toml"], "mode"),
    # --- run options
    ("rate 0", {}, [*RUN, "--rate", "0"], "--rate"),
    ("rate negative", {}, [*RUN, "--rate", "-1000"], "--rate"),
    ("rate nan", {}, [*RUN, "--rate", "nan"], "--rate"),
    ("rate inf", {}, [*RUN, "--rate", "inf"], "--rate"),
    ("rate 1e9", {}, [*RUN, "--rate", "1e9"], "--rate"),
    ("rate 1 Hz", {}, [*RUN, "--rate", "1"], "--rate"),
    ("duration nan", {}, [*RUN, "--duration", "nan"], "duration"),
    ("duration negative", {}, [*RUN, "--duration", "-1"], "duration"),
    ("duration 1e300", {}, [*RUN, "--duration", "1e300"], "duration"),
    ("out is a file", {"out": b"precious"}, RUN, "out"),
    # --- calibration data
    ("csv cell 1e300", {"m.csv": (csv_rows(30) + "1,2,3,1e300\n").encode()}, CAL,
     "row 31, column d_rho_4"),
    ("csv nan", {"m.csv": (csv_rows(5) + "1,nan,3,4\n").encode()}, CAL, "row 6, column d_rho_2"),
    ("csv complex", {"m.csv": (csv_rows(5) + "1,2,1+2j,4\n").encode()}, CAL,
     "row 6, column d_rho_3"),
    ("csv non-UTF-8", {"m.csv": csv_rows(5).encode() + b"1,2,3,4 \xe9\n"}, CAL, "UTF-8"),
    ("csv too many rows", {"m.csv": csv_rows(300).encode()}, [*CAL, "--max-rows", "200"],
     "rows"),
    ("csv short row", {"m.csv": (csv_rows(5) + "1,2,3\n").encode()}, CAL, "row 6"),
    ("csv bad header", {"m.csv": b"a,b,c,d\n1,2,3,4\n"}, CAL, "header"),
    ("csv empty", {"m.csv": b""}, CAL, "header"),
    ("csv unknown column", {"m.csv": csv_rows(30).encode()},
     [*CAL, "--columns", "d_rho_1,d_rho_2,d_rho_3,enc_9"], "columns"),
    ("csv too few poses", {"m.csv": csv_rows(2).encode()}, CAL, "poses"),
    ("calibrate bad gauge", {"m.csv": csv_rows(30).encode()}, [*CAL, "--gauge", "1,2"],
     "--gauge"),
    ("calibrate f-scale nan", {"m.csv": csv_rows(30).encode()},
     [*CAL, "--loss", "huber", "--f-scale", "nan"], "f_scale"),
    ("calibrate f-scale inf", {"m.csv": csv_rows(30).encode()},
     [*CAL, "--loss", "huber", "--f-scale", "inf"], "f_scale"),
    ("visits wrong rows", {"m.csv": csv_rows(30).encode(), "v.csv": csv_rows(3).encode()},
     [*CAL, "--visits", "v.csv"], "rows"),
    ("calibrate max-residual 0", {"m.csv": csv_rows(30).encode()},
     [*CAL, "--max-residual", "0"], "max_rms_residual"),
    ("synth poses negative", {}, ["synth-calibration", "syn", "--poses", "-3"], "poses"),
    ("synth noise nan", {}, ["synth-calibration", "syn", "--noise-std", "nan"], "noise_std"),
]


#: Cases about a command-line option (the message names the option, not a file).
OPTION_CASES = {"out is a file", "csv too few poses", "calibrate bad gauge",
                "calibrate f-scale nan", "calibrate f-scale inf", "calibrate max-residual 0"}


def listing(root: Path) -> set[str]:
    return {str(p.relative_to(root)) for p in root.rglob("*")}


def write_files(root: Path, files: dict) -> None:
    for name, data in files.items():
        path = root / name
        path.parent.mkdir(parents=True, exist_ok=True)
        if name.endswith("/x"):
            continue
        path.write_bytes(data)


@pytest.mark.parametrize("case_id, files, argv, field", CASES, ids=[c[0] for c in CASES])
def test_cli_bad_input(tmp_path, monkeypatch, capsys, case_id, files, argv, field):
    write_files(tmp_path, files)
    before = listing(tmp_path)
    monkeypatch.chdir(tmp_path)
    code = main(list(argv))
    _, err = capsys.readouterr()
    lines = err.strip().splitlines()
    assert code == 2, (case_id, err)
    assert len(lines) == 1, lines
    assert field in lines[0], lines[0]
    assert "Traceback" not in err
    assert listing(tmp_path) == before, "a file was written"
    if files and case_id not in OPTION_CASES:
        assert any(name.split("/")[0] in lines[0] for name in files), "the file is not named"


def test_the_baselines_are_valid(tmp_path):
    """The mutations above are of files that load: so each case tests only its one change."""
    for name, d in (("d.toml", device_dict()), ("s.toml", scene_dict()), ("h.toml", hand_dict()),
                    ("f.toml", force_hand_dict())):
        (tmp_path / name).write_bytes(toml(d))
    ch.load_device(tmp_path / "d.toml")
    ch.load_scene(tmp_path / "s.toml")
    ch.load_hand_script(tmp_path / "h.toml")
    ch.load_hand_script(tmp_path / "f.toml")
    (tmp_path / "m.csv").write_text(csv_rows(30))
    read_measurements(tmp_path / "m.csv", 4)
    # a device with 64 cables (the documented limit) loads.
    (tmp_path / "64.toml").write_bytes(toml(many_cables(64)))
    assert ch.load_device(tmp_path / "64.toml").n_cables == 64


def test_utf8_bom_in_toml_is_accepted(tmp_path):
    for name, d, load in (("d.toml", device_dict(), ch.load_device),
                          ("s.toml", scene_dict(), ch.load_scene)):
        (tmp_path / name).write_bytes(b"\xef\xbb\xbf" + toml(d))
        (tmp_path / ("plain_" + name)).write_bytes(toml(d))
        assert load(tmp_path / name).to_dict() == load(tmp_path / ("plain_" + name)).to_dict()


@pytest.mark.parametrize("case_id", ["device anchors 1e300", "hand waypoint t 1e300",
                                     "out is a file", "csv cell 1e300"])
def test_cli_bad_input_in_a_real_process(tmp_path, case_id):
    _, files, argv, field = next(c for c in CASES if c[0] == case_id)
    write_files(tmp_path, files)
    before = listing(tmp_path)
    env = {**os.environ, "PYTHONPATH": str(SRC)}
    proc = subprocess.run([sys.executable, "-m", "cablehaptics.cli.main", *argv], cwd=tmp_path,
                          env=env, capture_output=True, text=True, timeout=120)
    assert proc.returncode == 2, proc.stderr
    lines = proc.stderr.strip().splitlines()
    assert len(lines) == 1 and field in lines[0], lines
    assert listing(tmp_path) == before


# ------------------------------------------------------------------ the API
@pytest.fixture(scope="module")
def controller():
    spec = ch.paper_device()
    ctl = ch.AdmittanceController(spec, ch.builtin_scene("free"))
    return ctl, spec


def good_step(controller):
    _, spec = controller
    return [list(spec.initial_lengths), [0.0] * spec.n_cables, [0.0, 0.0, 0.0]]


@pytest.mark.parametrize("which, value", [
    (0, [1.0, 1.0]), (1, [0.0]), (2, [0.0, 0.0]), (0, None), (1, None), (2, None),
    (0, "abcd"), (1, "0000"), (2, "xyz"), (1, [0.0, float("nan"), 0.0, 0.0]),
    (1, [0.0, 0.0, float("inf"), 0.0]), (1, [float("-inf"), float("inf"), 0.0, 0.0]),
    (2, [0.0, float("nan"), 0.0]), (0, [1.0, float("nan"), 1.0, 1.0]), (1, [0, 0, "a", 0]),
])
def test_controller_step_rejects_bad_input_with_package_errors(controller, which, value):
    args = good_step(controller)
    args[which] = value
    ctl, _ = controller
    with pytest.raises(CableHapticsError) as info:
        ctl.step(*args)
    assert "\n" not in str(info.value)
    # The state is unchanged: a good step still works afterwards.
    out = ctl.step(*good_step(controller))
    assert np.all(np.isfinite(out.torques))


@pytest.mark.parametrize("dt", [float("nan"), float("inf"), -1e-3, 0.0, "0.001", None])
def test_advance_rejects_bad_dt(dt):
    dev = ch.SimulatedDevice(ch.paper_device())
    with pytest.raises(DeviceError, match="dt"):
        dev.advance(dt)
    dev.advance(dev.control_dt)


@pytest.mark.parametrize("build", [
    lambda: ch.Mechanism(np.array(ch.paper_device().mechanism.anchors, dtype=complex) * 1j,
                         ch.paper_device().mechanism.attachments),
    lambda: ch.Mechanism(ch.paper_device().mechanism.anchors,
                         np.array(ch.paper_device().mechanism.attachments) + 0.5j),
    lambda: ch.Mechanism(np.array(ch.paper_device().mechanism.anchors) * [1.0, 1.0, 1e300],
                         ch.paper_device().mechanism.attachments),
    lambda: ch.ReelSpec(radius=1e-300),
    lambda: ch.ReelSpec(encoder_counts_per_turn=2**63 - 1),
    lambda: ch.CableSpec(max_stretch=1e6),
    lambda: ch.SensorSpec(bandwidth=1e300),
    lambda: ch.SensorSpec(bias=(1j, 0.0, 0.0)),
    lambda: ch.calibrate(np.ones((30, 4)) * (1 + 1j), ch.paper_device().mechanism.attachments,
                         visits=np.zeros((4, 4))),
    lambda: ch.Scene([], mass=1e-12),
])
def test_api_refuses_absurd_and_complex_values(build):
    with pytest.raises(ConfigurationError) as info:
        build()
    assert "\n" not in str(info.value)


def test_plausible_ranges_are_stated(tmp_path):
    (tmp_path / "d.toml").write_bytes(toml(edit(device_dict, ["reel", "radius"], 1e-300)))
    with pytest.raises(ConfigurationError, match=r"reel.radius.*between \S+ and \S+ \[m\]") as info:
        ch.load_device(tmp_path / "d.toml")
    assert math.isfinite(float(str(info.value).split("between ")[1].split(" and")[0]))


def test_scene_outside_the_workspace_warns(tmp_path, capsys):
    from cablehaptics.device.scene_fit import scene_fit_warnings

    spec = ch.paper_device()
    far = edit(scene_dict, ["objects", 1, "center"], [30.0, 30.0, 30.0])
    scene = ch.Scene.from_dict(far)
    warnings = scene_fit_warnings(scene, spec)
    assert len(warnings) == 1 and "'sphere' lies outside the workspace" in warnings[0]
    for name in ("free", "box_sphere", "floor", "corner"):  # the paper's scenes fit its device
        assert scene_fit_warnings(ch.builtin_scene(name), spec) == []
    everywhere = ch.Scene([ch.Sphere(center=spec.home_position(), radius=50.0, stiffness=1e3,
                                     damping=0.0)])
    assert "contains the whole workspace" in scene_fit_warnings(everywhere, spec)[0]
    (tmp_path / "s.toml").write_bytes(toml(far))
    code = main(["run", "--duration", "0.01", "--quiet", "--hand", "none", "--scene",
                 str(tmp_path / "s.toml"), "--out", str(tmp_path / "out")])
    err = capsys.readouterr().err
    assert code == 0 and "warning: scene object 'sphere' lies outside" in err


def test_docs_list_every_device_field_with_its_default_and_range():
    """docs/device-file.md against the code: every field, its default and its range."""
    import re

    from cablehaptics.device.spec import _SECTIONS, RANGES

    doc = (Path(__file__).resolve().parents[1] / "docs" / "device-file.md").read_text()
    rows = {}
    section = None
    for line in doc.splitlines():
        head = re.match(r"### `\[(\w+)\]`", line)
        if head:
            section = head.group(1)
        cells = [c.strip() for c in line.strip().strip("|").split("|")]
        if section and len(cells) >= 4 and cells[0].startswith("`"):
            rows[f"{section}.{cells[0].strip('`')}"] = cells
    for key, kind, fields in _SECTIONS:
        default = kind()
        for name, _unit in fields:
            full = f"{key}.{name}"
            assert full in rows, f"{full} is not documented"
            cells = rows[full]
            value = getattr(default, name)
            if isinstance(value, tuple):
                assert cells[2].replace(" ", "") == "`[0,0,0]`"
                continue
            assert float(cells[2]) == pytest.approx(float(value)), full
            low, high, _ = RANGES[full]
            if name == "encoder_counts_per_turn":
                assert cells[3] == "integer 1 .. 2^32" and high == 2**32
                continue
            lo_doc, hi_doc = (float(v) for v in cells[3].split(",")[0].split(".."))
            assert (lo_doc, hi_doc) == (pytest.approx(low), pytest.approx(high)), full
    assert "geometry.initial_lengths" in rows and "reel.encoder_signs" in rows


# ------------------------------------------------------------------ properties (hypothesis)

_LEAF = st.one_of(
    st.floats(allow_nan=True, allow_infinity=True),
    st.integers(min_value=-(2**63), max_value=2**63 - 1),
    st.booleans(),
    st.text(max_size=5),
    st.lists(st.floats(allow_nan=False, width=32), max_size=4),
    st.dictionaries(st.text(min_size=1, max_size=4), st.integers(), max_size=2),
)


def _paths(d, prefix=()):
    for k, v in d.items():
        yield (*prefix, k)
        if isinstance(v, dict):
            yield from _paths(v, (*prefix, k))
        elif isinstance(v, list):
            for i, item in enumerate(v):
                yield (*prefix, k, i)
                if isinstance(item, list):
                    for j in range(len(item)):
                        yield (*prefix, k, i, j)


_DEVICE_PATHS = sorted(_paths(device_dict()), key=str)
_SCENE_PATHS = sorted(_paths(scene_dict()), key=str)
_FIXTURES_OK = [HealthCheck.function_scoped_fixture, HealthCheck.too_slow]


def _check_loader(tmp_path, base, path, value, load):
    d = edit(base, list(path), value)
    try:
        text = toml(d)
    except (TypeError, ValueError):  # not representable in TOML (e.g. a NaN key): nothing to test
        return
    f = tmp_path / "fuzz.toml"
    f.write_bytes(text)
    try:
        load(f)
    except ConfigurationError as exc:
        msg = str(exc)
        assert "\n" not in msg and str(f) in msg
        assert len(msg) < 600


@settings(max_examples=120, deadline=None, suppress_health_check=_FIXTURES_OK)
@given(path=st.sampled_from(_DEVICE_PATHS), value=_LEAF)
def test_property_device_file_any_value_loads_or_one_configuration_error(tmp_path, path, value):
    _check_loader(tmp_path, device_dict, path, value, ch.load_device)


def test_a_key_with_a_newline_is_named_on_one_line(tmp_path):
    """Found by the property above in CI: an unknown key holding a newline printed it raw."""
    f = tmp_path / "newline.toml"
    f.write_bytes(toml(edit(device_dict, ["platform"], {"bad\nkey": 0})))
    with pytest.raises(ConfigurationError) as info:
        ch.load_device(f)
    msg = str(info.value)
    assert "\n" not in msg and str(f) in msg and "platform.bad\\nkey = 0" in msg


@settings(max_examples=80, deadline=None, suppress_health_check=_FIXTURES_OK)
@given(path=st.sampled_from(_SCENE_PATHS), value=_LEAF)
def test_property_scene_file_any_value_loads_or_one_configuration_error(tmp_path, path, value):
    _check_loader(tmp_path, scene_dict, path, value, ch.load_scene)


@settings(max_examples=80, deadline=None, suppress_health_check=_FIXTURES_OK)
@given(data=st.binary(max_size=200), prefix=st.sampled_from([b"", b"\xef\xbb\xbf",
                                                             b"[geometry]\n"]))
def test_property_toml_bytes_never_escape_as_foreign_errors(tmp_path, data, prefix):
    f = tmp_path / "bytes.toml"
    f.write_bytes(prefix + data)
    for load in (ch.load_device, ch.load_scene, ch.load_hand_script):
        try:
            load(f)
        except ConfigurationError as exc:
            assert "\n" not in str(exc)
