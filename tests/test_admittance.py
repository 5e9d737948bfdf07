"""Tests of the admittance model: exact integration of eq. (19) against analytic and expm truth."""

import math

import numpy as np
import pytest
import scipy.linalg
from hypothesis import given, settings
from hypothesis import strategies as st

from cablehaptics.control import AdmittanceModel, symmetric_eigen
from cablehaptics.errors import ConfigurationError


def _expm_truth(mass, cmat, force, v0, dt):
    """v(dt) of m v' = f - C v from the exponential of the augmented 4x4 system."""
    a = np.zeros((4, 4))
    a[:3, :3] = -cmat / mass
    a[:3, 3] = force / mass
    return (scipy.linalg.expm(a * dt) @ np.append(v0, 1.0))[:3]


@pytest.mark.parametrize("dt", [1e-4, 1e-3, 5e-3, 0.05])
def test_free_space_matches_the_mass_damper_solution(dt):
    m, c = 0.5, 4.0
    f = np.array([2.0, -1.0, 0.5])
    v0 = np.array([0.3, 0.1, -0.2])
    model = AdmittanceModel(m, c, velocity=v0)
    for k in range(1, 201):
        v = model.step(f, dt)
        t = k * dt
        truth = f / c + (v0 - f / c) * math.exp(-c * t / m)
        np.testing.assert_allclose(v, truth, rtol=1e-9, atol=1e-12)
    np.testing.assert_allclose(model.velocity, v)


def test_zero_damping_is_a_pure_mass():
    model = AdmittanceModel(2.0, 0.0)
    for _ in range(10):
        v = model.step([1.0, 0.0, -2.0], 0.01)
    np.testing.assert_allclose(v, [0.05, 0.0, -0.1], rtol=1e-12)


def test_rank_one_contact_damping_acts_only_along_the_normal():
    m, c, cw, dt = 0.5, 4.0, 100.0, 1e-3
    n = np.array([1.0, 2.0, 2.0]) / 3.0
    s = cw * np.outer(n, n)
    v0 = np.array([0.2, -0.4, 0.1])
    f = np.array([1.0, 3.0, -2.0])
    model = AdmittanceModel(m, c, velocity=v0)
    v = np.array(model.step_floats(*f, dt, s[0, 0], s[0, 1], s[0, 2], s[1, 1], s[1, 2],
                                   s[2, 2], rank=1))
    np.testing.assert_allclose(v, _expm_truth(m, c * np.eye(3) + s, f, v0, dt), rtol=1e-12)
    # Tangential components evolve as in free space; the normal one with c + c_w.
    free = AdmittanceModel(m, c, velocity=v0).step(f, dt)
    tangential = np.eye(3) - np.outer(n, n)
    np.testing.assert_allclose(tangential @ v, tangential @ free, rtol=1e-12, atol=1e-15)
    vn = n @ v0
    fn = n @ f
    exact_n = fn / (c + cw) + (vn - fn / (c + cw)) * math.exp(-(c + cw) * dt / m)
    assert n @ v == pytest.approx(exact_n, rel=1e-12)


@settings(max_examples=60, deadline=None)
@given(st.integers(0, 2**32 - 1), st.sampled_from([1, 2, 3]))
def test_exact_step_matches_expm_for_random_damping(seed, terms):
    rng = np.random.default_rng(seed)
    m = rng.uniform(0.1, 3.0)
    c = rng.uniform(0.0, 10.0)
    s = np.zeros((3, 3))
    for _ in range(terms):
        n = rng.normal(size=3)
        n /= np.linalg.norm(n)
        s += rng.uniform(0.0, 300.0) * np.outer(n, n)
    f = rng.normal(scale=10.0, size=3)
    v0 = rng.normal(size=3)
    dt = 10 ** rng.uniform(-4, -1.5)
    cmat = c * np.eye(3) + s
    truth = _expm_truth(m, cmat, f, v0, dt)
    v_full = AdmittanceModel(m, c, velocity=v0).step(f, dt, damping=cmat)
    v_floats = AdmittanceModel(m, c, velocity=v0).step_floats(
        *f, dt, s[0, 0], s[0, 1], s[0, 2], s[1, 1], s[1, 2], s[2, 2], rank=terms
    )
    scale = np.abs(truth).max() + np.abs(v0).max()
    np.testing.assert_allclose(v_full, truth, rtol=1e-10, atol=1e-12 * scale)
    np.testing.assert_allclose(v_floats, truth, rtol=1e-10, atol=1e-12 * scale)


@settings(max_examples=60, deadline=None)
@given(st.integers(0, 2**32 - 1))
def test_symmetric_eigen_reconstructs_the_matrix(seed):
    rng = np.random.default_rng(seed)
    a = rng.normal(size=(3, 3))
    a = a + a.T
    if seed % 3 == 0:  # repeated eigenvalues: c 1 plus one rank-1 term
        n = rng.normal(size=3)
        a = 2.0 * np.eye(3) + np.outer(n, n)
    lam, vec = symmetric_eigen(a[0, 0], a[0, 1], a[0, 2], a[1, 1], a[1, 2], a[2, 2])
    e = np.array(vec).T
    np.testing.assert_allclose(e.T @ e, np.eye(3), atol=1e-12)
    np.testing.assert_allclose(e @ np.diag(lam) @ e.T, a, atol=1e-12 * np.abs(a).max())
    np.testing.assert_allclose(np.sort(lam), np.linalg.eigvalsh(a), atol=1e-12 * np.abs(a).max())


def test_semi_implicit_converges_to_exact_at_first_order():
    m, c, f, v0 = 0.5, 104.0, np.array([5.0, 0.0, -3.0]), np.array([0.1, 0.2, 0.3])
    errors = []
    for dt in (1e-3, 5e-4, 2.5e-4):
        model = AdmittanceModel(m, c, method="semi_implicit", velocity=v0)
        for _ in range(round(0.01 / dt)):
            v = model.step(f, dt)
        truth = f / c + (v0 - f / c) * math.exp(-c * 0.01 / m)
        errors.append(np.abs(v - truth).max())
    assert errors[0] > 1e-5
    assert errors[0] / errors[1] == pytest.approx(2.0, rel=0.1)
    assert errors[1] / errors[2] == pytest.approx(2.0, rel=0.1)


def test_semi_implicit_solves_its_linear_system():
    m, dt = 0.7, 2e-3
    cmat = np.array([[50.0, 10.0, 0.0], [10.0, 30.0, 5.0], [0.0, 5.0, 4.0]])
    f, v0 = np.array([1.0, 2.0, 3.0]), np.array([-0.1, 0.0, 0.2])
    v = AdmittanceModel(m, 4.0, method="semi_implicit", velocity=v0).step(f, dt, damping=cmat)
    np.testing.assert_allclose((m * np.eye(3) + dt * cmat) @ v, m * v0 + dt * f, rtol=1e-12)


@pytest.mark.parametrize(
    ("kwargs", "match"),
    [
        ({"mass": 0.0, "damping": 1.0}, r"mass = 0\.0: expected a positive"),
        ({"mass": 1.0, "damping": -1.0}, r"damping = -1\.0: expected a non-negative"),
        ({"mass": float("nan"), "damping": 1.0}, r"mass = nan"),
        ({"mass": 1.0, "damping": 1.0, "method": "rk4"}, r"method = 'rk4': expected one of"),
        ({"mass": 1.0, "damping": 1.0, "velocity": [1, 2]}, r"velocity = \[1, 2\]: expected 3"),
    ],
)
def test_bad_parameters_are_rejected(kwargs, match):
    with pytest.raises(ConfigurationError, match=match):
        AdmittanceModel(**kwargs)


def test_bad_step_inputs_are_rejected():
    model = AdmittanceModel(1.0, 1.0)
    with pytest.raises(ConfigurationError, match=r"force = .*expected 3 finite numbers \[N\]"):
        model.step([1.0, np.nan, 0.0], 1e-3)
    with pytest.raises(ConfigurationError, match=r"dt = 0\.0: expected a positive"):
        model.step([0.0, 0.0, 0.0], 0.0)
    with pytest.raises(ConfigurationError, match=r"damping = .*not symmetric"):
        model.step([0.0, 0.0, 0.0], 1e-3, damping=[[1, 2, 0], [0, 1, 0], [0, 0, 1]])
    with pytest.raises(ConfigurationError, match=r"damping = .*eigenvalue -"):
        model.step([0.0, 0.0, 0.0], 1e-3, damping=-np.eye(3))
    with pytest.raises(ConfigurationError, match=r"damping = .*3x3"):
        model.step([0.0, 0.0, 0.0], 1e-3, damping=np.eye(2))
