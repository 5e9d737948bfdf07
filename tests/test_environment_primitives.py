"""Cylinder and capsule: exact distances, normals and segment casts against independent truth.

Truth: the distance to a dense sample of the surface (a k-d tree over ~10^5 points, error bounded
by the sample spacing), membership tests of the solid for the sign and the casts, and finite
differences of g for the normals.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy.spatial import cKDTree

from cablehaptics.environment import Capsule, Cylinder, Scene, load_scene
from cablehaptics.environment._kernels import CAST, object_query
from cablehaptics.errors import ConfigurationError

R = 0.05
LENGTH = 0.12
CENTER = (0.3, 0.8, 0.9)
AXIS = (0.3, -0.5, 0.8)


def _frame(axis):
    ez = np.asarray(axis, float) / np.linalg.norm(axis)
    ref = np.array([1.0, 0.0, 0.0]) if abs(ez[0]) < 0.9 else np.array([0.0, 1.0, 0.0])
    ex = np.cross(ref, ez)
    ex /= np.linalg.norm(ex)
    return np.column_stack([ex, np.cross(ez, ex), ez])


def _cylinder_surface(n=260):
    h = LENGTH / 2
    th = np.linspace(0, 2 * np.pi, 2 * n, endpoint=False)
    z = np.linspace(-h, h, n)
    T, Z = np.meshgrid(th, z)
    side = np.column_stack([R * np.cos(T).ravel(), R * np.sin(T).ravel(), Z.ravel()])
    rr = np.sqrt(np.linspace(0, 1, n // 2)) * R
    T2, RR = np.meshgrid(th, rr)
    caps = [np.column_stack([(RR * np.cos(T2)).ravel(), (RR * np.sin(T2)).ravel(),
                             np.full(RR.size, s * h)]) for s in (-1, 1)]
    return np.vstack([side, *caps])


def _capsule_surface(n=260):
    h = LENGTH / 2
    th = np.linspace(0, 2 * np.pi, 2 * n, endpoint=False)
    z = np.linspace(-h, h, n)
    T, Z = np.meshgrid(th, z)
    side = np.column_stack([R * np.cos(T).ravel(), R * np.sin(T).ravel(), Z.ravel()])
    ph = np.linspace(0, np.pi / 2, n // 2)
    T2, P2 = np.meshgrid(th, ph)
    caps = []
    for s in (-1, 1):
        caps.append(np.column_stack([
            (R * np.cos(P2) * np.cos(T2)).ravel(), (R * np.cos(P2) * np.sin(T2)).ravel(),
            s * (h + R * np.sin(P2)).ravel(),
        ]))
    return np.vstack([side, *caps])


def _inside_cylinder(p):
    return (p[:, 0] ** 2 + p[:, 1] ** 2 <= R * R) & (np.abs(p[:, 2]) <= LENGTH / 2)


def _inside_capsule(p):
    z = np.clip(p[:, 2], -LENGTH / 2, LENGTH / 2)
    return p[:, 0] ** 2 + p[:, 1] ** 2 + (p[:, 2] - z) ** 2 <= R * R


CASES = [
    (Cylinder, _cylinder_surface, _inside_cylinder),
    (Capsule, _capsule_surface, _inside_capsule),
]


def _shape(cls, **kw):
    return cls(CENTER, R, LENGTH, axis=AXIS, **kw)


def _points(rng, n):
    # Local points: around the whole object, many near the surface, rims and caps.
    local = rng.uniform(-1, 1, (n, 3)) * np.array([2.2 * R, 2.2 * R, LENGTH / 2 + 2.2 * R])
    return local


@pytest.mark.parametrize(("cls", "surface", "inside"), CASES, ids=["cylinder", "capsule"])
def test_signed_distance_against_a_dense_surface_sample(cls, surface, inside):
    rng = np.random.default_rng(3)
    shape = _shape(cls)
    rot = _frame(AXIS)
    samples = surface()
    tree = cKDTree(samples)
    spacing = 2 * np.pi * R / 520 + LENGTH / 260
    local = _points(rng, 400)
    d_true, _ = tree.query(local)
    sign = np.where(inside(local), -1.0, 1.0)
    world = local @ rot.T + np.asarray(CENTER)
    g = np.array([shape.signed_distance(p) for p in world])
    # The sign is exact away from the surface; the distance within the sample spacing.
    far = d_true > 2 * spacing
    assert np.all(np.sign(g[far]) == sign[far])
    assert np.max(np.abs(np.abs(g) - d_true)) < spacing
    # And through the packed scene (the kernels' path, posed object)
    scene = Scene([shape], rendering="penalty")
    for p, gi in zip(world[:50], g[:50], strict=True):
        assert scene.object(shape.name).contact_floats(*p)[0] == pytest.approx(gi, abs=1e-15)


@pytest.mark.parametrize(("cls", "surface", "inside"), CASES, ids=["cylinder", "capsule"])
def test_normal_is_the_gradient_of_g(cls, surface, inside):
    rng = np.random.default_rng(4)
    shape = _shape(cls)
    rot = _frame(AXIS)
    h = 1e-7
    checked = 0
    for local in _points(rng, 300):
        p = local @ rot.T + np.asarray(CENTER)
        n = shape.normal(p)
        grad = np.array([
            (shape.signed_distance(p + h * e) - shape.signed_distance(p - h * e)) / (2 * h)
            for e in np.eye(3)
        ])
        if abs(np.linalg.norm(grad) - 1.0) > 1e-4:
            continue  # on a ridge of g (equidistant from two faces inside): no gradient
        assert np.linalg.norm(n) == pytest.approx(1.0, abs=1e-12)
        assert np.allclose(n, grad, atol=1e-5)
        checked += 1
    assert checked > 250


@pytest.mark.parametrize(("cls", "surface", "inside"), CASES, ids=["cylinder", "capsule"])
def test_segment_cast_finds_the_first_entry(cls, surface, inside):
    rng = np.random.default_rng(5)
    shape = _shape(cls)
    rot = _frame(AXIS)
    scene = Scene([shape])
    data = scene.packed
    s = np.linspace(0.0, 1.0, 20001)
    hits = 0
    for _ in range(300):
        a, b = _points(rng, 2) * 1.3
        pts = a + s[:, None] * (b - a)
        inn = inside(pts)
        wa = a @ rot.T + np.asarray(CENTER)
        wb = b @ rot.T + np.asarray(CENTER)
        t, nx, ny, nz = object_query(data, 0, CAST, *wa, *wb)
        if inn[0]:
            assert t > 1.0  # starts inside: no entry
            continue
        if not inn.any():
            assert t > 1.0
            continue
        first = s[np.argmax(inn)]
        assert t == pytest.approx(first, abs=2e-4)
        hit = wa + t * (wb - wa)
        assert abs(shape.signed_distance(hit)) < 1e-12
        assert np.allclose((nx, ny, nz), shape.normal(hit + 1e-9 * np.array((nx, ny, nz))),
                           atol=1e-6)
        hits += 1
    assert hits > 60


def test_analytic_values():
    cyl = Cylinder((0, 0, 0), 1.0, 2.0)
    assert cyl.signed_distance((3.0, 0.0, 0.0)) == pytest.approx(2.0)
    assert cyl.signed_distance((0.0, 0.0, 4.0)) == pytest.approx(3.0)
    assert cyl.signed_distance((4.0, 0.0, 5.0)) == pytest.approx(5.0)  # rim: 3-4-5
    assert cyl.signed_distance((0.0, 0.0, 0.0)) == pytest.approx(-1.0)
    assert cyl.signed_distance((0.0, 0.0, 0.5)) == pytest.approx(-0.5)
    cap = Capsule((0, 0, 0), 1.0, 2.0, axis=(1, 0, 0))
    assert cap.signed_distance((5.0, 0.0, 0.0)) == pytest.approx(3.0)
    assert cap.signed_distance((0.0, 3.0, 0.0)) == pytest.approx(2.0)
    assert cap.signed_distance((0.0, 0.0, 0.0)) == pytest.approx(-1.0)
    assert np.allclose(cap.normal((2.0, 0.0, 1.0)), (math.sqrt(0.5), 0, math.sqrt(0.5)))


def test_scene_file_round_trip(tmp_path):
    text = """
name = "prims"
mass = 0.5
damping = 4.0
[[objects]]
type = "cylinder"
name = "post"
center = [0.4, 0.8, 0.7]
radius = 0.03
length = 0.2
axis = [0.0, 1.0, 0.0]
stiffness = 2e4
damping = 100.0
static_friction = 0.6
dynamic_friction = 0.4
[[objects]]
type = "capsule"
name = "bar"
center = [0.5, 0.8, 0.7]
radius = 0.02
length = 0.1
stiffness = 2e4
damping = 100.0
"""
    path = tmp_path / "s.toml"
    path.write_text(text)
    scene = load_scene(path)
    post = scene.object("post")
    assert isinstance(post, Cylinder)
    assert post.static_friction == 0.6 and post.dynamic_friction == 0.4
    assert np.allclose(post.axis, (0, 1, 0))
    out = tmp_path / "o.toml"
    scene.to_toml(out)
    assert load_scene(out) == scene
    path.write_text(text.replace("radius = 0.02", "radius = -0.02"))
    with pytest.raises(ConfigurationError, match=r"objects\[1\]\.radius"):
        load_scene(path)
    path.write_text(text.replace("dynamic_friction = 0.4", "dynamic_friction = 0.9"))
    with pytest.raises(ConfigurationError, match=r"objects\[0\]\.dynamic_friction"):
        load_scene(path)
