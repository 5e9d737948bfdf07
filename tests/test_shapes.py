"""Tests of the shapes: signed distances, normals, eq. (25) and the weighted normal (27)-(28)."""

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from cablehaptics.environment import Box, Plane, Sphere
from cablehaptics.errors import ConfigurationError

_coord = st.floats(-2.0, 2.0)


def _box_distance_brute(p, center, size, n=41):
    """Signed distance to a box by dense sampling of its surface (outside) / faces (inside)."""
    c = np.asarray(center)
    h = np.asarray(size) / 2
    d = np.asarray(p) - c
    inside = np.all(np.abs(d) < h)
    if inside:
        return -np.min(h - np.abs(d))
    # Outside: distance to the nearest point, by clamping (exact) and by sampling (check).
    u = np.linspace(-1, 1, n)
    pts = []
    for axis in range(3):
        for sign in (-1, 1):
            a, b = np.meshgrid(u, u)
            face = np.zeros((n * n, 3))
            others = [k for k in range(3) if k != axis]
            face[:, axis] = sign
            face[:, others[0]] = a.ravel()
            face[:, others[1]] = b.ravel()
            pts.append(face * h)
    pts = np.vstack(pts)
    return np.min(np.linalg.norm(pts - d, axis=1))


def test_plane_signed_distance_and_force():
    plane = Plane([0.0, 0.0, 0.5], [0.0, 0.0, 2.0], stiffness=1e4, damping=10.0)
    assert plane.signed_distance([0.3, -1.0, 0.7]) == pytest.approx(0.2)
    assert plane.signed_distance([0.3, -1.0, 0.49]) == pytest.approx(-0.01)
    np.testing.assert_allclose(plane.normal([0, 0, 0]), [0, 0, 1])
    # eq. (25): -K_c n g, pushing outward, only when g < 0.
    np.testing.assert_allclose(plane.contact_force([0, 0, 0.49]), [0, 0, 100.0])
    np.testing.assert_allclose(plane.contact_force([0, 0, 0.51]), [0, 0, 0])
    np.testing.assert_allclose(plane.damping_matrix([0, 0, 0.49]), np.diag([0, 0, 10.0]))
    np.testing.assert_allclose(plane.damping_matrix([0, 0, 0.51]), np.zeros((3, 3)))


@settings(max_examples=100, deadline=None)
@given(_coord, _coord, _coord)
def test_sphere_distance_and_normal(x, y, z):
    s = Sphere([0.1, -0.2, 0.3], 0.5, stiffness=2e4)
    p = np.array([x, y, z])
    d = np.linalg.norm(p - s.center)
    assert s.signed_distance(p) == pytest.approx(d - 0.5, abs=1e-12)
    if d > 1e-9:
        np.testing.assert_allclose(s.normal(p), (p - s.center) / d, atol=1e-12)
    f = s.contact_force(p)
    if d < 0.5:
        np.testing.assert_allclose(f, -2e4 * (d - 0.5) * s.normal(p), atol=1e-9)
    else:
        np.testing.assert_array_equal(f, 0.0)


def _fd_gradient(shape, p, h=1e-7):
    g = np.zeros(3)
    for k in range(3):
        e = np.zeros(3)
        e[k] = h
        g[k] = (shape.signed_distance(p + e) - shape.signed_distance(p - e)) / (2 * h)
    return g


@settings(max_examples=100, deadline=None)
@given(_coord, _coord, _coord)
def test_normals_are_the_gradient_of_the_signed_distance(x, y, z):
    p = np.array([x, y, z])
    box = Box([0.1, 0.0, -0.1], [0.4, 0.6, 0.8])
    sphere = Sphere([0.0, 0.1, 0.0], 0.3)
    for shape in (box, sphere):
        # Away from the medial surface / centre, where the gradient is defined.
        g = _fd_gradient(shape, p)
        if abs(np.linalg.norm(g) - 1.0) < 1e-6:
            np.testing.assert_allclose(shape.normal(p), g, atol=1e-5)


@pytest.mark.parametrize(
    "p",
    [
        [0.0, 0.0, 0.0],
        [0.15, 0.05, -0.3],  # inside, near a face
        [0.5, 0.0, 0.0],  # outside over a face
        [0.33, 0.42, 0.0],  # outside near an edge
        [0.32, 0.31, 0.41],  # outside near a corner
        [0.8, -0.9, 1.1],  # far outside a corner
        [0.3, 0.305, 0.0],  # just outside, beside an edge
        [0.29, 0.29, 0.39],  # inside, near a corner
    ],
)
def test_box_signed_distance_against_brute_force(p):
    center, size = [0.0, 0.0, 0.0], [0.6, 0.6, 0.8]
    box = Box(center, size)
    truth = _box_distance_brute(p, center, size, n=201)
    exact = box.signed_distance(p)
    # Sampling overestimates the outside distance by at most the grid spacing.
    assert exact == pytest.approx(truth, abs=3e-3) if truth > 0 else exact == pytest.approx(truth)
    assert exact <= truth + 1e-12


@settings(max_examples=200, deadline=None)
@given(_coord, _coord, _coord)
def test_box_signed_distance_is_the_euclidean_one(x, y, z):
    box = Box([0.2, -0.1, 0.05], [0.5, 0.3, 0.7])
    d = np.array([x, y, z]) - box.center
    h = np.array(box.size) / 2
    clamped = np.clip(d, -h, h)
    if np.all(np.abs(d) <= h):
        truth = -np.min(h - np.abs(d))
    else:
        truth = np.linalg.norm(d - clamped)
    assert box.signed_distance([x, y, z]) == pytest.approx(truth, abs=1e-12)


def test_box_nearest_face_normal_jumps_by_90_degrees_under_an_edge():
    box = Box([0.0, 0.0, 0.0], [0.4, 0.4, 0.4])
    # 1 cm deep under the edge x = 0.2, z = 0.2, moving from under the top to under the side.
    before = box.normal([0.19 - 1e-4, 0.0, 0.19])
    after = box.normal([0.19 + 1e-4, 0.0, 0.19])
    np.testing.assert_allclose(before, [0, 0, 1])
    np.testing.assert_allclose(after, [1, 0, 0])
    assert math.degrees(math.acos(before @ after)) == pytest.approx(90.0)


def _weighted_direct(p, center, size, exponent):
    """Eqs. (27)-(28) written out over the six faces."""
    c = np.asarray(center)
    h = np.asarray(size) / 2
    eta = np.zeros(3)
    for axis in range(3):
        for sign in (1.0, -1.0):
            n = np.zeros(3)
            n[axis] = sign
            d_k = sign * (p[axis] - c[axis]) - h[axis]
            eta += n / abs(d_k) ** exponent
    return eta / np.linalg.norm(eta)


@settings(max_examples=100, deadline=None)
@given(_coord, _coord, _coord, st.sampled_from([1.0, 2.0, 3.5]))
def test_weighted_normal_matches_eqs_27_28(x, y, z, exponent):
    center, size = [0.1, 0.2, -0.1], [0.5, 0.7, 0.3]
    box = Box(center, size, edge_exponent=exponent)
    p = np.array([x, y, z])
    d = np.abs(np.array(box.face_distances(x, y, z)))
    if d.min() < 1e-6:
        return
    np.testing.assert_allclose(box.normal(p), _weighted_direct(p, center, size, exponent),
                               atol=1e-10)


def _max_turn(shape, points):
    n = np.array([shape.normal(p) for p in points])
    return np.degrees(np.arccos(np.clip(np.sum(n[1:] * n[:-1], axis=1), -1, 1))).max()


def _edge_path(samples):
    """1 cm inside the box [-0.2, 0.2]^3, under the top face, then down under the side face."""
    t = np.linspace(0, 1, samples)
    top = [[0.09 + 0.1 * v, 0.0, 0.19] for v in t]
    side = [[0.19, 0.0, 0.19 - 0.1 * v] for v in t[1:]]
    return top + side


def test_weighted_normal_turns_continuously_around_an_edge():
    box = Box([0.0, 0.0, 0.0], [0.4, 0.4, 0.4], edge_exponent=2.0)
    nearest = Box([0.0, 0.0, 0.0], [0.4, 0.4, 0.4])
    coarse = _max_turn(box, _edge_path(101))
    fine = _max_turn(box, _edge_path(801))
    # Continuous: the largest turn between samples shrinks with the spacing (8x finer here) ...
    assert fine < coarse / 6.0 and fine < 1.0
    # ... while the nearest-face normal jumps by 90 degrees however fine the path.
    assert _max_turn(nearest, _edge_path(801)) == pytest.approx(90.0)
    # From the top face's normal to the side face's normal, symmetric at the edge's bisector.
    np.testing.assert_allclose(box.normal([0.0, 0.0, 0.19]), [0, 0, 1], atol=1e-3)
    np.testing.assert_allclose(box.normal([0.19, 0.0, 0.0]), [1, 0, 0], atol=1e-3)
    np.testing.assert_allclose(box.normal([0.19, 0.0, 0.19]), [2**-0.5, 0, 2**-0.5])


def test_weighted_normal_on_a_face_plane_is_the_face_normal():
    box = Box([0.0, 0.0, 0.0], [0.4, 0.4, 0.4], edge_exponent=2.0)
    np.testing.assert_allclose(box.normal([0.05, 0.02, 0.2]), [0, 0, 1])
    np.testing.assert_allclose(box.normal([0.2, 0.05, 0.2]), [2**-0.5, 0, 2**-0.5])


def test_box_contact_force_is_eq_25_with_the_chosen_normal():
    for exponent in (None, 2.0):
        box = Box([0, 0, 0], [0.4, 0.4, 0.4], stiffness=3e4, edge_exponent=exponent)
        p = np.array([0.185, 0.0, 0.19])
        g = box.signed_distance(p)
        assert g == pytest.approx(-0.01)
        np.testing.assert_allclose(box.contact_force(p), -3e4 * g * box.normal(p))


@pytest.mark.parametrize(
    ("call", "match"),
    [
        (lambda: Plane([0, 0, 0], [0, 0, 0]), r"normal = \[0\.0, 0\.0, 0\.0\]: expected a non"),
        (lambda: Plane([0, 0], [0, 0, 1]), r"point = \[0, 0\]: expected 3 finite numbers \[m\]"),
        (lambda: Sphere([0, 0, 0], -1.0), r"radius = -1\.0: expected a positive"),
        (lambda: Sphere([0, 0, 0], 1.0, stiffness=0.0), r"stiffness = 0\.0: expected a positive"),
        (lambda: Sphere([0, 0, 0], 1.0, damping=-1.0), r"damping = -1\.0: expected a non-neg"),
        (lambda: Sphere([0, 0, 0], 1.0, name=""), r"name = '': expected a non-empty string"),
        (lambda: Box([0, 0, 0], [1, 0, 1]), r"size = \[1\.0, 0\.0, 1\.0\]: expected 3 positive"),
        (lambda: Box([0, 0, 0], [1, 1, 1], edge_exponent=0), r"edge_exponent = 0: expected a po"),
        (lambda: Box([0, 0, np.inf], [1, 1, 1]), r"center = .*expected 3 finite"),
        (lambda: Sphere([0, 0, 0], 1.0).signed_distance([1, 2]), r"position = \[1, 2\]"),
    ],
)
def test_bad_shapes_are_rejected(call, match):
    with pytest.raises(ConfigurationError, match=match):
        call()
