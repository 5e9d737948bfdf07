"""Triangle meshes against brute force over all triangles (not trimesh), and the analytic sphere.

Truth: an independent numpy closest point (plane projection with a barycentric test, else the
nearest of the three edge segments) over every triangle; the generalized winding number (the sum
of the triangles' solid angles, van Oosterom and Strackee) for inside/outside; a brute-force
Moller-Trumbore over every triangle for the casts.
"""

from __future__ import annotations

import numpy as np
import pytest

from cablehaptics.environment import Mesh, Scene, Sphere, check_watertight, load_scene
from cablehaptics.environment.mesh import build_tree
from cablehaptics.errors import ConfigurationError
from meshes import box, icosphere, l_prism, torus


def _segment_closest(p, a, b):
    ab = b - a
    t = np.clip(np.einsum("ij,ij->i", p - a, ab) / np.einsum("ij,ij->i", ab, ab), 0.0, 1.0)
    return a + t[:, None] * ab


def brute_closest(v, f, p):
    """The squared distance from p to the closest point of every triangle, and the best one."""
    a, b, c = v[f[:, 0]], v[f[:, 1]], v[f[:, 2]]
    pp = np.broadcast_to(p, a.shape)
    n = np.cross(b - a, c - a)
    n /= np.linalg.norm(n, axis=1)[:, None]
    q = pp - np.einsum("ij,ij->i", pp - a, n)[:, None] * n
    # barycentric inside test of the projection
    inside = np.ones(len(f), bool)
    for u, w in ((a, b), (b, c), (c, a)):
        inside &= np.einsum("ij,ij->i", np.cross(w - u, q - u), n) >= 0.0
    cands = [np.where(inside[:, None], q, np.inf)]
    for u, w in ((a, b), (b, c), (c, a)):
        cands.append(_segment_closest(pp, u, w))
    d2 = np.stack([np.sum((pp - x) ** 2, axis=1) for x in cands])
    d2 = np.where(np.isnan(d2), np.inf, d2)
    k = np.argmin(d2.min(axis=0))
    return float(d2.min()), k


def winding(v, f, p):
    a, b, c = v[f[:, 0]] - p, v[f[:, 1]] - p, v[f[:, 2]] - p
    la, lb, lc = (np.linalg.norm(x, axis=1) for x in (a, b, c))
    num = np.einsum("ij,ij->i", a, np.cross(b, c))
    den = (la * lb * lc + np.einsum("ij,ij->i", a, b) * lc + np.einsum("ij,ij->i", b, c) * la
           + np.einsum("ij,ij->i", c, a) * lb)
    return float(np.sum(2.0 * np.arctan2(num, den)) / (4 * np.pi))


def _near_features(v, f, rng, n_each=60):
    """Points near vertices and shared edges (1e-6 .. 1e-2 away, both sides), plus random ones."""
    pts = []
    for i in rng.choice(len(v), n_each):
        for s in (1e-6, 1e-4, 1e-2):
            pts.append(v[i] + s * rng.normal(size=3))
    for k in rng.choice(len(f), n_each):
        a, b = v[f[k, 0]], v[f[k, 1]]
        m = a + rng.uniform(0.1, 0.9) * (b - a)
        for s in (1e-6, 1e-4, 1e-2):
            pts.append(m + s * rng.normal(size=3))
    lo, hi = v.min(axis=0), v.max(axis=0)
    pts += list(rng.uniform(lo - 0.3 * (hi - lo), hi + 0.3 * (hi - lo), (120, 3)))
    return np.array(pts)


MESHES = {
    "icosphere": icosphere(2, 0.1),
    "box": box((0.1, 0.05, 0.02)),
    "torus": torus(0.1, 0.04, 20, 10),
    "l_prism": l_prism(0.05, 0.03),
}


@pytest.mark.parametrize("name", list(MESHES))
def test_distance_and_sign_against_brute_force(name):
    v, f = MESHES[name]
    rng = np.random.default_rng(11)
    mesh = Mesh(v, f, name=name)
    vv, ff = mesh.vertices, mesh.faces
    for p in _near_features(vv, ff, rng):
        d2, _ = brute_closest(vv, ff, p)
        g = mesh.signed_distance(p)
        assert abs(g) == pytest.approx(np.sqrt(d2), rel=1e-9, abs=1e-13)
        w = winding(vv, ff, p)
        assert abs(w - round(w)) < 1e-6  # off the surface: 0 outside, 1 inside
        if np.sqrt(d2) > 1e-9:
            assert (g < 0) == (round(w) == 1), (p, g, w)


@pytest.mark.parametrize("name", list(MESHES))
def test_normal_points_from_the_closest_point(name):
    v, f = MESHES[name]
    rng = np.random.default_rng(12)
    mesh = Mesh(v, f, name=name)
    for p in _near_features(mesh.vertices, mesh.faces, rng, 20):
        g, nx, ny, nz = mesh.contact_floats(*p)
        c = p - g * np.array([nx, ny, nz])  # the closest point, by the normal
        d2, _ = brute_closest(mesh.vertices, mesh.faces, c)
        assert np.sqrt(d2) < 1e-9  # on the surface
        assert np.linalg.norm((nx, ny, nz)) == pytest.approx(1.0, abs=1e-9)


def test_posed_scaled_mesh_matches_the_transformed_brute_force():
    v, f = l_prism(1.0, 0.5)
    rng = np.random.default_rng(13)
    rot = (0.3, -0.2, 0.9)
    mesh = Mesh(v, f, position=(0.4, 0.8, 0.7), rotation=rot, scale=(0.05, 0.04, 0.06))
    from cablehaptics.environment.shape import rotation_matrix

    r = np.array(rotation_matrix(rot))
    world = (v * (0.05, 0.04, 0.06)) @ r.T + (0.4, 0.8, 0.7)
    scene = Scene([mesh])
    for p in _near_features(world, f, rng, 20):
        d2, _ = brute_closest(world, f, p)
        g = scene.object("mesh").contact_floats(*p)[0]
        assert abs(g) == pytest.approx(np.sqrt(d2), rel=1e-9, abs=1e-13)
        if np.sqrt(d2) > 1e-9:
            assert (g < 0) == (round(winding(world, f, p)) == 1)
        # the scene's kernels give the same contact as the shape
        c = scene.contact_floats(*p)
        assert (c[-1] == 1) == (g < 0)


def test_mesh_sphere_against_the_analytic_sphere():
    r = 0.1
    v, f = icosphere(4, r)
    mesh = Mesh(v, f)
    ball = Sphere((0.0, 0.0, 0.0), r)
    # The faces lie inside the ball, at least at the inscribed radius of the coarsest face.
    a, b, c = v[f[:, 0]], v[f[:, 1]], v[f[:, 2]]
    n = np.cross(b - a, c - a)
    inscribed = np.min(np.abs(np.einsum("ij,ij->i", a, n)) / np.linalg.norm(n, axis=1))
    band = r - inscribed
    rng = np.random.default_rng(14)
    dirs = rng.normal(size=(500, 3))
    dirs /= np.linalg.norm(dirs, axis=1)[:, None]
    for u, s in zip(dirs, rng.uniform(0.2, 2.0, 500), strict=True):
        p = u * r * s
        g_mesh = mesh.signed_distance(p)
        g_ball = ball.signed_distance(p)
        assert g_ball - 1e-15 <= g_mesh + band + 1e-15
        assert abs(g_mesh - g_ball) <= band + 1e-15
        if abs(g_ball) > band:
            assert np.sign(g_mesh) == np.sign(g_ball)
        if g_ball > band:
            assert np.dot(mesh.normal(p), u) > np.cos(np.radians(8))


def _brute_cast(v, f, a, b):
    d = b - a
    best = np.inf
    for tri in v[f]:
        e1, e2 = tri[1] - tri[0], tri[2] - tri[0]
        n = np.cross(e1, e2)
        if np.dot(n, d) >= 0:
            continue
        m = np.column_stack([-d, e1, e2])
        t, u, w = np.linalg.solve(m, a - tri[0])
        if 0 <= t <= 1 and u >= 0 and w >= 0 and u + w <= 1:
            best = min(best, t)
    return best


@pytest.mark.parametrize("name", ["torus", "l_prism"])
def test_segment_cast_against_brute_force(name):
    v, f = MESHES[name]
    mesh = Mesh(v, f)
    rng = np.random.default_rng(15)
    lo, hi = v.min(axis=0), v.max(axis=0)
    hits = 0
    for _ in range(150):
        a, b = rng.uniform(lo - 0.2 * (hi - lo), hi + 0.2 * (hi - lo), (2, 3))
        t, n = mesh.segment_cast(a, b)
        truth = _brute_cast(mesh.vertices, mesh.faces, a, b)
        if np.isinf(truth):
            assert np.isinf(t)
            continue
        hits += 1
        assert t == pytest.approx(truth, abs=1e-12)
        assert np.dot(n, b - a) < 0
    assert hits > 20


def test_watertightness_is_checked_and_explained():
    v, f = icosphere(1)
    check_watertight(v, f)
    with pytest.raises(ConfigurationError, match=r"3 open edges"):
        Mesh(v, f[1:])
    flipped = f.copy()
    flipped[0] = flipped[0, [0, 2, 1]]
    with pytest.raises(ConfigurationError, match=r"3 edges of inconsistent winding"):
        Mesh(v, flipped)
    with pytest.raises(ConfigurationError, match=r"non-manifold edges"):
        Mesh(v, np.vstack([f, f[:1], f[:1, [0, 2, 1]]]))
    # An inward-wound mesh is turned outward.
    inward = Mesh(v, f[:, [0, 2, 1]])
    assert inward.signed_distance((0.0, 0.0, 0.0)) < 0.0


def test_tree_leaves_hold_every_triangle_once():
    v, f = torus(1.0, 0.3, 40, 20)
    tree = build_tree(v, f)
    leaves = tree.nodes[tree.nodes[:, 7] < 0]
    covered = np.concatenate([np.arange(int(a), int(a) - int(b)) for a, b in leaves[:, 6:8]])
    assert np.array_equal(np.sort(covered), np.arange(len(f)))
    assert np.array_equal(np.sort(tree.order), np.arange(len(f)))


@pytest.mark.parametrize("ext", ["stl", "obj", "ply"])
def test_files_load_through_trimesh_with_scale_and_pose(tmp_path, ext):
    trimesh = pytest.importorskip("trimesh")
    v, f = torus(1.0, 0.4, 16, 8)
    path = tmp_path / f"torus.{ext}"
    trimesh.Trimesh(v, f, process=False).export(path)
    scene_file = tmp_path / "scene.toml"
    scene_file.write_text(f"""
mass = 0.5
damping = 4.0
rendering = "proxy"
[[objects]]
type = "mesh"
name = "ring"
file = "torus.{ext}"
scale = 0.05
position = [0.4, 0.8, 0.7]
rotation = [0.0, 0.0, 0.5]
stiffness = 2e4
damping = 100.0
static_friction = 0.5
dynamic_friction = 0.3
""")
    scene = load_scene(scene_file)
    ring = scene.object("ring")
    reference = Mesh(v, f, position=(0.4, 0.8, 0.7), rotation=(0.0, 0.0, 0.5), scale=0.05)
    rng = np.random.default_rng(16)
    for p in rng.uniform((0.3, 0.7, 0.65), (0.5, 0.9, 0.75), (50, 3)):
        # STL stores float32 coordinates: 1e-7 relative of the unit torus, times the scale
        assert ring.signed_distance(p) == pytest.approx(reference.signed_distance(p), abs=1e-8)
    assert ring.static_friction == 0.5
    out = tmp_path / "again.toml"
    scene.to_toml(out)
    assert load_scene(out) == scene
    scene_file.write_text(scene_file.read_text().replace(f"torus.{ext}", "missing.stl"))
    with pytest.raises(ConfigurationError, match=r"objects\[0\]\.file"):
        load_scene(scene_file)


def test_open_mesh_file_is_rejected_with_the_reason(tmp_path):
    trimesh = pytest.importorskip("trimesh")
    v, f = icosphere(1)
    path = tmp_path / "open.stl"
    trimesh.Trimesh(v, f[2:], process=False).export(path)
    with pytest.raises(ConfigurationError, match=r"open edges"):
        Mesh.from_file(path)
