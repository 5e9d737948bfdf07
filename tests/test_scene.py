"""Tests of scenes: summed contacts (eqs. 24-26), culling, TOML round trips and rejections."""

import numpy as np
import pytest
import tomli_w
from hypothesis import given, settings
from hypothesis import strategies as st

from cablehaptics.environment import (
    Box,
    Plane,
    Scene,
    Sphere,
    builtin_scene,
    builtin_scene_names,
    load_scene,
)
from cablehaptics.errors import ConfigurationError


def _scene():
    return Scene(
        [
            Plane([0, 0, 0.1], [0, 0, 1], stiffness=1e4, damping=10.0, name="floor"),
            Plane([0.5, 0, 0], [-1, 0, 0], stiffness=2e4, damping=20.0, name="wall"),
            Sphere([0.2, 0.2, 0.2], 0.15, stiffness=3e4, damping=30.0, name="ball"),
            Box([0.3, -0.2, 0.2], [0.2, 0.3, 0.2], stiffness=4e4, damping=40.0,
                name="box", edge_exponent=2.0),
            Box([-0.2, 0.1, 0.3], [0.1, 0.1, 0.4], stiffness=5e4, damping=50.0, name="pillar"),
        ],
        gravity_force=[0, 0, -4.9],
        mass=0.5,
        damping=3.0,
    )


@settings(max_examples=300, deadline=None)
@given(st.floats(-0.4, 0.7), st.floats(-0.5, 0.5), st.floats(-0.1, 0.6))
def test_contacts_add_up_and_culling_changes_nothing(x, y, z):
    scene = _scene()
    p = np.array([x, y, z])
    force = np.zeros(3)
    damping = np.zeros((3, 3))
    depth = 0.0
    names = []
    for obj in scene.objects:
        g = obj.signed_distance(p)
        force += obj.contact_force(p)
        damping += obj.damping_matrix(p)
        if g < 0:
            depth = max(depth, -g)
            names.append(obj.name)
    contact = scene.contact(x, y, z)
    np.testing.assert_allclose(contact.force, force, atol=1e-9)
    np.testing.assert_allclose(contact.damping_matrix, damping, atol=1e-12)
    assert contact.penetration == pytest.approx(depth)
    assert contact.objects == tuple(names)
    assert contact.in_contact == bool(names)
    assert scene.contact_floats(x, y, z)[-1] == len(names)
    # eq. (24): f = f_s + f_g + f_c
    np.testing.assert_allclose(
        scene.total_force(p, [1.0, 2.0, 3.0]), force + np.array([1.0, 2.0, 3.0 - 4.9]), atol=1e-9
    )


def test_two_planes_in_a_corner_add_their_forces_and_dampings():
    scene = _scene()
    contact = scene.contact(0.51, -0.45, 0.09)  # 1 cm into the floor and the wall
    np.testing.assert_allclose(contact.force, [-200.0, 0.0, 100.0], atol=1e-9)
    np.testing.assert_allclose(contact.damping_matrix, np.diag([20.0, 0.0, 10.0]))
    assert contact.objects == ("floor", "wall")
    assert contact.penetration == pytest.approx(0.01)


@pytest.mark.parametrize("name", builtin_scene_names())
def test_builtin_scenes_round_trip_through_toml(name, tmp_path):
    scene = builtin_scene(name)
    path = tmp_path / f"{name}.toml"
    scene.to_toml(path)
    again = load_scene(path)
    assert again == scene
    assert again.to_dict() == scene.to_dict()
    for a, b in zip(scene.objects, again.objects, strict=True):
        assert type(a) is type(b)


@pytest.mark.parametrize("name", builtin_scene_names())
def test_builtin_scenes_fit_the_paper_device(name, paper):
    scene = builtin_scene(name)
    home = paper.home_position()
    assert not scene.contact(*home).in_contact  # the home pose is free
    for obj in scene.objects:
        if isinstance(obj, Plane):
            continue
        # The surface an operator touches lies in the controllable workspace.
        assert paper.mechanism.contains(obj.center) or isinstance(obj, Box)


def test_builtin_scene_parameters():
    floor = builtin_scene("floor")
    assert floor.gravity_force[2] == pytest.approx(-9.81 * floor.mass, rel=1e-3)
    corner = builtin_scene("corner")
    assert corner.objects[0].edge_exponent == 2.0
    assert corner.with_edge_exponent(None).objects[0].edge_exponent is None
    assert builtin_scene("free").objects == ()
    box_sphere = builtin_scene("box_sphere")
    assert {type(o) for o in box_sphere.objects} == {Box, Sphere}


def _write(tmp_path, data):
    path = tmp_path / "scene.toml"
    path.write_text(tomli_w.dumps(data))
    return path


def _valid():
    return {
        "name": "test",
        "mass": 0.5,
        "damping": 2.0,
        "gravity_force": [0.0, 0.0, -1.0],
        "objects": [
            {"type": "plane", "name": "floor", "point": [0, 0, 0], "normal": [0, 0, 1],
             "stiffness": 1e4, "damping": 10.0},
            {"type": "box", "name": "box", "center": [0, 0, 0], "size": [1, 1, 1],
             "stiffness": 1e4, "damping": 10.0},
            {"type": "sphere", "name": "ball", "center": [0, 0, 0], "radius": 0.1,
             "stiffness": 1e4, "damping": 10.0},
        ],
    }


def test_valid_file_loads(tmp_path):
    scene = load_scene(_write(tmp_path, _valid()))
    assert [o.name for o in scene.objects] == ["floor", "box", "ball"]
    assert scene.gravity_force == (0.0, 0.0, -1.0)


def _set(path, value):
    def edit(data):
        target = data
        for key in path[:-1]:
            target = target[key]
        if value is _DELETE:
            del target[path[-1]]
        else:
            target[path[-1]] = value
        return data

    return edit


_DELETE = object()


@pytest.mark.parametrize(
    ("edit", "match"),
    [
        (_set(["mass"], _DELETE), r"mass = '<missing>': expected this required field"),
        (_set(["mass"], 0.0), r"mass = 0\.0: expected a number > 0"),
        (_set(["damping"], -1.0), r"damping = -1\.0: expected a number >= 0"),
        (_set(["gravity_force"], [0, 0]), r"gravity_force = \[0, 0\]: expected 3 numbers"),
        (_set(["colour"], "red"), r"colour = 'red': expected no such field"),
        (_set(["objects"], {"a": 1}), r"objects = \{'a': 1\}: expected an array of tables"),
        (_set(["objects", 2, "radius"], -0.1), r"objects\[2\]\.radius = -0\.1: expected"),
        (_set(["objects", 2, "radius"], _DELETE), r"objects\[2\]\.radius = '<missing>'"),
        (_set(["objects", 1, "type"], "cone"), r"objects\[1\]\.type = 'cone': expected one of"),
        (_set(["objects", 1, "size"], [1, 0, 1]), r"objects\[1\]\.size = \[1\.0, 0\.0, 1\.0\]"),
        (_set(["objects", 1, "edge_exponent"], -2.0), r"objects\[1\]\.edge_exponent = -2\.0"),
        (_set(["objects", 0, "normal"], [0, 0, 0]), r"objects\[0\]\.normal = \[0\.0, 0\.0"),
        (_set(["objects", 0, "radius"], 1.0), r"objects\[0\]\.radius = 1\.0: expected no such"),
        (_set(["objects", 0, "stiffness"], "hard"), r"objects\[0\]\.stiffness = 'hard'"),
        (_set(["objects", 0, "point"], [0, "a", 0]), r"objects\[0\]\.point = \[0, 'a', 0\]"),
        (_set(["objects", 2, "name"], "floor"), r"objects\[2\]\.name = 'floor': expected a name"),
        (_set(["name"], 3), r"name = 3: expected a string"),
    ],
)
def test_every_rejection_names_the_object_and_field(tmp_path, edit, match):
    path = _write(tmp_path, edit(_valid()))
    with pytest.raises(ConfigurationError, match=match) as info:
        load_scene(path)
    assert str(path) in str(info.value)


def test_file_level_rejections(tmp_path):
    with pytest.raises(ConfigurationError, match=r"file = .*expected an existing TOML file"):
        load_scene(tmp_path / "missing.toml")
    bad = tmp_path / "bad.toml"
    bad.write_text("mass = = 1")
    with pytest.raises(ConfigurationError, match=r"expected valid TOML"):
        load_scene(bad)
    with pytest.raises(ConfigurationError, match=r"scene = 'moon': expected one of \['free'"):
        builtin_scene("moon")


def test_scene_constructor_rejections():
    with pytest.raises(ConfigurationError, match=r"objects\[0\] = 3: expected a Shape"):
        Scene([3])
    with pytest.raises(ConfigurationError, match=r"mass = -1: expected a positive"):
        Scene([], mass=-1)
    ball = Sphere([0, 0, 0], 1.0)
    with pytest.raises(ConfigurationError, match=r"objects\[1\]\.name = 'sphere'"):
        Scene([ball, Sphere([1, 0, 0], 1.0)])
    with pytest.raises(ConfigurationError, match=r"position = .*expected 3 finite"):
        Scene([ball]).contact(0.0, float("nan"), 0.0)
