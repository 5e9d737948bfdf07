"""DeviceSpec: the paper's device (Tables I, II), derived values, TOML round trip, rejections."""

import copy
import math

import numpy as np
import pytest

import cablehaptics as ch
from cablehaptics import ConfigurationError, DeviceSpec
from cablehaptics.device import ActuatorSpec, ReelSpec, SensorSpec
from reference import PAPER_ANCHORS, PAPER_INITIAL_LENGTHS


def test_paper_device_matches_tables_i_and_ii(paper):
    np.testing.assert_array_equal(paper.mechanism.anchors, PAPER_ANCHORS)
    np.testing.assert_array_equal(paper.initial_lengths, PAPER_INITIAL_LENGTHS)
    assert paper.n_cables == 4


def test_paper_platform_vertices_face_their_reels_at_home(paper):
    home = paper.home_position()
    # Table II's lengths are consistent with one pose to 0.3 mm (documented in the TOML).
    assert np.abs(paper.mechanism.cable_lengths(home) - PAPER_INITIAL_LENGTHS).max() < 3e-4
    r = paper.mechanism.attachments
    np.testing.assert_allclose(np.linalg.norm(r, axis=1), 0.169, atol=2e-4)
    towards = PAPER_ANCHORS - home
    towards /= np.linalg.norm(towards, axis=1, keepdims=True)
    np.testing.assert_allclose(r / np.linalg.norm(r, axis=1, keepdims=True), towards, atol=2e-3)
    assert paper.mechanism.contains(home)


def test_derived_values(paper):
    assert paper.max_tension == pytest.approx(paper.actuator.max_torque / paper.reel.radius)
    assert paper.min_torque == pytest.approx(paper.actuator.min_tension * paper.reel.radius)
    assert paper.reel.length_per_count == pytest.approx(
        2 * math.pi * paper.reel.radius / paper.reel.encoder_counts_per_turn
    )
    assert paper.cable_stiffness_ea == pytest.approx(paper.max_tension / paper.cable.max_stretch)


def test_toml_round_trip(paper, tmp_path):
    path = tmp_path / "device.toml"
    paper.to_toml(path)
    loaded = ch.load_device(path)
    assert loaded.to_dict() == paper.to_dict()
    np.testing.assert_array_equal(
        loaded.mechanism.effective_anchors, paper.mechanism.effective_anchors
    )


def test_toml_round_trip_of_a_modified_six_cable_device(tmp_path):
    rng = np.random.default_rng(6)
    a = 1.0 + rng.normal(size=(6, 3))
    r = 0.05 * rng.normal(size=(6, 3))
    spec = DeviceSpec(
        mechanism=ch.Mechanism(a, r),
        initial_lengths=None,
        reel=ReelSpec(radius=0.015, encoder_counts_per_turn=4096),
        sensor=SensorSpec(bias=(0.1, -0.2, 0.3)),
        name="six",
    )
    spec.to_toml(tmp_path / "six.toml")
    loaded = ch.load_device(tmp_path / "six.toml")
    assert loaded.to_dict() == spec.to_dict()
    assert loaded.initial_lengths is None and loaded.n_cables == 6


def test_with_geometry_replaces_anchors_and_lengths(paper):
    moved = paper.with_geometry(PAPER_ANCHORS + 0.01, PAPER_INITIAL_LENGTHS + 0.001)
    np.testing.assert_allclose(moved.mechanism.anchors, PAPER_ANCHORS + 0.01)
    np.testing.assert_allclose(moved.mechanism.attachments, paper.mechanism.attachments)
    np.testing.assert_allclose(moved.initial_lengths, PAPER_INITIAL_LENGTHS + 0.001)


def test_home_position_needs_initial_lengths(paper):
    spec = DeviceSpec(mechanism=paper.mechanism)
    with pytest.raises(ConfigurationError, match=r"geometry\.initial_lengths = None"):
        spec.home_position()


def base():
    return copy.deepcopy(ch.paper_device().to_dict())


def edit(path, value):
    data = base()
    node = data
    for key in path[:-1]:
        node = node[key]
    if value is DELETE:
        del node[path[-1]]
    else:
        node[path[-1]] = value
    return data


DELETE = object()
NAN = float("nan")


@pytest.mark.parametrize(
    ("path", "value", "match"),
    [
        (("geometry",), DELETE, "geometry = '<missing>': expected this required field"),
        (("geometry", "anchors"), DELETE, "geometry.anchors = '<missing>'"),
        (("geometry", "attachments"), DELETE, "geometry.attachments = '<missing>'"),
        (("geometry", "colour"), "red", r"geometry.colour = 'red': expected no such field"),
        (("reel", "radius_mm"), 20, r"reel.radius_mm = 20: expected no such field"),
        (("speed",), 3, "speed = 3: expected no such field here"),
        (("geometry", "anchors"), "0,0,0", r"geometry.anchors = '0,0,0': expected a list of"),
        (("geometry", "anchors"), [[0, 0, 0]] * 3 + [[1, 2]], r"geometry.anchors\[3\]"),
        (("geometry", "anchors"), [[0, 0, NAN], *PAPER_ANCHORS[1:].tolist()], "finite numbers"),
        (
            ("geometry",),
            {"anchors": PAPER_ANCHORS[:3].tolist(), "attachments": np.eye(3).tolist()},
            "geometry.anchors = .*at least 4 points",
        ),
        (
            ("geometry", "anchors"),
            [[0, 0, 0], [1, 0, 0], [0, 1, 0], [1, 1, 0]],
            "geometry.anchors = .*coplanar",
        ),
        (
            ("geometry", "anchors"),
            PAPER_ANCHORS[[0, 0, 2, 3]].tolist(),
            r"geometry.anchors\[0\], anchors\[1\].*coincide",
        ),
        (
            ("geometry", "attachments"),
            [[0.01, 0, 0], [0, 0.01, 0], [0, 0, 0.01], [0.01, 0.01, 0], [0, 0.01, 0.01]],
            "geometry.attachments = '5 points': expected one attachment per anchor",
        ),
        (("geometry", "initial_lengths"), [1.0, 1.0, 1.0], "geometry.initial_lengths"),
        (
            ("geometry", "initial_lengths"),
            [1.0, -1.0, 1.0, 1.0],
            r"geometry.initial_lengths = .*4 positive lengths",
        ),
        (("reel", "radius"), "2 cm", r"reel.radius = '2 cm': expected a finite number \[m\]"),
        (("reel", "radius"), -0.02, "reel.radius = -0.02: expected a positive number"),
        (("reel", "encoder_counts_per_turn"), 4096.5, "reel.encoder_counts_per_turn = 4096.5"),
        (("reel", "encoder_counts_per_turn"), True, "expected an integer"),
        (("platform", "mass"), NAN, r"platform.mass = nan: expected a finite number \[kg\]"),
        (("sensor", "bias"), [0.0, 0.0], r"sensor.bias = \[0.0, 0.0\]: expected 3 numbers"),
        (("actuator", "min_tension"), 150.0, "actuator.min_tension = 150.0: expected less than"),
        (("name",), 7, "name = 7: expected a string"),
        (("reel",), 5, "reel = 5: expected a table"),
    ],
)
def test_every_rejection_path_names_the_field(path, value, match):
    with pytest.raises(ConfigurationError, match=match):
        DeviceSpec.from_dict(edit(path, value), source="test.toml")


def test_errors_name_the_source_file(tmp_path):
    path = tmp_path / "dev.toml"
    path.write_text('[geometry]\nanchors = [[0, 0, 0]]\nattachments = "x"\n')
    with pytest.raises(ConfigurationError, match=r"dev.toml: geometry.attachments = 'x'") as info:
        ch.load_device(path)
    assert info.value.source == str(path)


@pytest.mark.parametrize(
    ("make", "match"),
    [
        (lambda: ReelSpec(radius=0.0), "reel.radius = 0.0: expected a positive number"),
        (lambda: ReelSpec(encoder_counts_per_turn=0), "encoder_counts_per_turn = 0"),
        (lambda: ActuatorSpec(max_torque=math.inf), "actuator.max_torque = inf"),
        (lambda: ActuatorSpec(min_tension=-1.0), "actuator.min_tension = -1.0"),
        (lambda: SensorSpec(bias=(0.0, math.nan, 0.0)), "sensor.bias"),
    ],
)
def test_component_specs_validate_in_code_too(make, match):
    with pytest.raises(ConfigurationError, match=match):
        make()
