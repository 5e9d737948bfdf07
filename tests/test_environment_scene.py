"""Scene files: the new keys (rendering, world gravity, friction, motion, mass), the shipped
scenes, and their errors."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from cablehaptics.environment import (
    Body,
    Box,
    Motion,
    Scene,
    World,
    builtin_scene,
    builtin_scene_names,
    load_scene,
)
from cablehaptics.errors import ConfigurationError

BASE = """
mass = 0.5
damping = 4.0
rendering = "proxy"
[[objects]]
type = "box"
name = "crate"
center = [0.5, 0.7, 0.66]
size = [0.08, 0.08, 0.08]
stiffness = 2e4
damping = 50.0
"""


def _write(tmp_path, text):
    path = tmp_path / "scene.toml"
    path.write_text(text)
    return path


def test_new_shipped_scenes_load_and_run():
    for name in ("mesh_table", "push_box", "paddle"):
        assert name in builtin_scene_names()
        scene = builtin_scene(name)
        assert scene.rendering == "proxy"
        world = World(scene)
        for _ in range(5):
            world.step((0.542, 0.729, 0.699), 1e-3)  # the home pose is outside every object
        assert world.proxy is not None
    assert builtin_scene("push_box").object("crate").body == Body(0.3)
    assert builtin_scene("paddle").object("paddle").motion.frequency == 0.5
    for name in ("box_sphere", "floor", "corner"):
        assert builtin_scene(name).rendering == "penalty"  # the paper's law for its figures


def test_motion_mass_and_rendering_round_trip(tmp_path):
    text = BASE + "static_friction = 0.4\ndynamic_friction = 0.3\nmass = 0.3\n" + """
[[objects]]
type = "box"
name = "paddle"
center = [0.5, 0.8, 0.7]
size = [0.1, 0.01, 0.1]
rotation = [0.0, 0.0, 0.3]
stiffness = 2e4
damping = 100.0
[objects.motion]
amplitude = [0.0, 0.05, 0.0]
frequency = 0.5
angular_velocity = [0.0, 0.0, 0.1]
"""
    scene = load_scene(_write(tmp_path, text))
    crate = scene.object("crate")
    assert crate.body == Body(0.3) and crate.static_friction == 0.4
    assert scene.object("paddle").motion == Motion(amplitude=(0, 0.05, 0), frequency=0.5,
                                                   angular_velocity=(0, 0, 0.1))
    out = tmp_path / "again.toml"
    scene.to_toml(out)
    again = load_scene(out)
    assert again == scene and again.rendering == "proxy"
    # The kernel's pose of the paddle follows the script.
    world = World(scene)
    for _ in range(250):
        world.step((0.0, 0.0, 0.0), 1e-3)
    t, r = world.pose("paddle")
    t_true, r_true = scene.object("paddle").motion.pose(
        0.25, (0.5, 0.8, 0.7), Box((0, 0, 0), (1, 1, 1), rotation=(0, 0, 0.3))._rot)
    np.testing.assert_allclose(t, t_true, atol=1e-12)
    np.testing.assert_allclose(r, r_true, atol=1e-12)


@pytest.mark.parametrize(
    ("edit", "field"),
    [
        (('rendering = "proxy"', 'rendering = "god"'), "rendering"),
        (("damping = 50.0", "damping = 50.0\nmass = -1.0"), r"objects\[0\]\.mass"),
        (("damping = 50.0", "damping = 50.0\ndynamic_friction = 0.5\nstatic_friction = 0.1"),
         r"objects\[0\]\.dynamic_friction"),
        (("damping = 50.0", "damping = 50.0\nmass = 1.0\n[objects.motion]\nfrequency = 1.0"),
         r"objects\[0\]\.mass"),
        (("damping = 50.0", "damping = 50.0\n[objects.motion]\nfrequency = -1.0"),
         r"objects\[0\]\.motion\.frequency"),
        (("damping = 50.0", "damping = 50.0\n[objects.motion]\nspeed = 1.0"),
         r"objects\[0\]\.motion\.speed"),
        (("damping = 50.0", "damping = 50.0\nmass = 1.0\ninertia = [1.0, 0.0, 1.0]"),
         r"objects\[0\]\.inertia"),
    ],
)
def test_bad_keys_name_the_file_and_field(tmp_path, edit, field):
    path = _write(tmp_path, BASE.replace(*edit))
    with pytest.raises(ConfigurationError, match=field) as info:
        load_scene(path)
    assert str(path) in str(info.value)


def test_a_plane_cannot_be_movable(tmp_path):
    text = """
mass = 0.5
damping = 4.0
[[objects]]
type = "plane"
point = [0.0, 0.0, 0.0]
normal = [0.0, 0.0, 1.0]
stiffness = 2e4
damping = 50.0
mass = 1.0
"""
    with pytest.raises(ConfigurationError, match=r"objects\[0\]\.mass"):
        load_scene(_write(tmp_path, text))


vec = st.lists(st.floats(-1.0, 1.0, allow_nan=False), min_size=3, max_size=3)


@settings(max_examples=30, deadline=None)
@given(v=vec, a=vec, f=st.floats(0.0, 10.0), ph=st.floats(-3.0, 3.0), w=vec)
def test_motion_tables_round_trip(v, a, f, ph, w):
    m = Motion(velocity=v, amplitude=a, frequency=f, phase=ph, angular_velocity=w)
    scene = Scene([Box((0, 0, 0), (0.1, 0.1, 0.1)).with_motion(m)])
    assert Scene.from_dict(scene.to_dict()) == scene
