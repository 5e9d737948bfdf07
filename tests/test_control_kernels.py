"""Tests of the control and contact kernels: jitted and pure-Python paths agree, FK as before."""

import json
import math
import os
import subprocess
import sys

import numpy as np
import pytest

from cablehaptics._jit import HAVE_NUMBA
from cablehaptics.control import AdmittanceController
from cablehaptics.control import _kernels as K
from cablehaptics.device import paper_device
from cablehaptics.environment import Box, Plane, Scene, Shape, Sphere, builtin_scene

_CONFIGS = (
    {"feedforward": "static"},
    {"feedforward": "none"},
    {"feedforward": "full"},
    {"feedforward": "both"},
    {"feedforward": "static", "method": "semi_implicit"},
)


def _scene(home) -> Scene:
    """Five objects around a 5 cm circle about the home pose: planes, a ball, two boxes."""
    hx, hy, hz = home
    return Scene(
        [
            Plane((hx, hy, hz - 0.03), (0.0, 0.0, 1.0), name="floor"),
            Plane((hx + 0.028, hy, hz), (-1.0, 0.0, 0.0), name="wall"),
            Sphere((hx - 0.05, hy, hz + 0.05), 0.03, name="ball"),
            Box((hx, hy, hz + 0.065), (0.04, 0.04, 0.04), name="box", edge_exponent=2.0),
            Box((hx - 0.06, hy, hz - 0.03), (0.04, 0.04, 0.04), name="cube"),
        ],
        gravity_force=(0.0, 0.0, -2.0),
    )


def _trace() -> dict:
    """Controller outputs along a path through several contacts, and some shape contacts."""
    spec = paper_device()
    mech = spec.mechanism
    rng = np.random.default_rng(3)
    home = spec.home_position()
    w = 2 * np.pi / 0.3
    t = np.arange(300) * 1e-3
    path = home + 0.05 * np.stack([np.sin(w * t), 0.2 * np.sin(2 * w * t), -np.cos(w * t)], 1)
    count = spec.reel.length_per_count
    out = {"steps": [], "contacts": []}
    scene = _scene(home)
    for config in _CONFIGS:
        ctrl = AdmittanceController(spec, scene, **config)
        ctrl.reset(path[0], velocity=(0.05, 0.0, 0.0))
        for p in path:
            lengths = (np.round(mech.cable_lengths(p) / count) * count).tolist()
            rates = rng.normal(scale=0.05, size=4).tolist()
            force = tuple(rng.normal(scale=5.0, size=3).tolist())
            o = ctrl.step(lengths, rates, force)
            out["steps"].append(
                [*o.position, *o.model_velocity, *o.contact_force, *o.total_force,
                 float(o.in_contact), o.penetration, *o.desired_cable_velocities,
                 *o.torques_unsaturated, *o.torques, o.fk_residual, float(o.fk_iterations),
                 *o.feedforward_tensions]
            )
        out["steps"].append([*ctrl.model.velocity, *ctrl.position])
    for p in home + rng.uniform(-0.08, 0.08, size=(200, 3)):
        out["contacts"].append(list(scene.contact_floats(*p)))
        for obj in scene.objects:
            out["contacts"].append(list(obj.contact_floats(*p)))
    out["counts"] = [scene.contact_floats(*p)[-1] for p in path]
    return out


def _assert_traces_equal(a: dict, b: dict) -> None:
    assert len(a["steps"]) == len(b["steps"]) == 5 * 301
    assert a["counts"] == b["counts"]
    for key in ("steps", "contacts"):
        for row_a, row_b in zip(a[key], b[key], strict=True):
            np.testing.assert_allclose(row_a, row_b, rtol=1e-12, atol=1e-13)


@pytest.mark.skipif(not HAVE_NUMBA, reason="numba not installed: both paths are pure Python")
def test_jitted_and_pure_python_paths_agree():
    env = dict(os.environ, CABLEHAPTICS_NO_NUMBA="1")
    done = subprocess.run(
        [sys.executable, __file__], env=env, capture_output=True, text=True, timeout=300,
        check=True,
    )
    pure = json.loads(done.stdout)
    assert pure["numba"] is False
    jitted = _trace()
    _assert_traces_equal(jitted, pure)


def test_the_trace_touches_every_branch():
    trace = _trace()
    counts = np.bincount(trace["counts"])
    # free space, one contact (closed-form rank 1) and two (the eigen-decomposition)
    assert len(counts) == 3 and counts.min() > 10
    ff = [len(s) for s in trace["steps"]]
    # 28 values a step, plus the 4 tensions for the configurations with force feed-forward
    assert ff.count(28 + 4) == 3 * 300 and ff.count(28) == 2 * 300
    tensions = np.array([s[-4:] for s in trace["steps"][:300]])
    spec = paper_device()
    # both the unconstrained and the bound-clipped tension distributions
    assert (tensions.min(1) <= spec.actuator.min_tension + 1e-9).any()
    assert (tensions.min(1) > spec.actuator.min_tension + 1e-6).any()


def test_kernel_forward_kinematics_is_the_mechanisms():
    """fk_stage against Mechanism.fk_floats_jacobian: position, residual, J and (J^T J)^-1."""
    spec = paper_device()
    mech = spec.mechanism
    ctrl = AdmittanceController(spec, builtin_scene("free"))
    prm, state, out = ctrl._prm, ctrl._state, ctrl._out
    rng = np.random.default_rng(5)
    home = spec.home_position()
    for k in range(60):
        p = home + rng.normal(scale=0.05, size=3)
        lengths = mech.cable_lengths(p)
        if k % 3 == 1:
            lengths = lengths + rng.normal(scale=2e-3, size=4)  # inconsistent lengths
        start = p + rng.normal(scale=1e-3 if k % 2 else 3e-2, size=3)
        state[0:6] = (*start, *start)
        rho = tuple(lengths.tolist())
        status = K.fk_stage(rho, prm, state, out)
        ref = mech.fk_floats_jacobian(rho, *start, 1e-4, 20)
        assert (status == K.OK) == ref[5]
        np.testing.assert_allclose(list(out[0:3]), ref[:3], rtol=0, atol=1e-13)
        assert out[K.O_RMS] == pytest.approx(ref[3], rel=1e-9, abs=1e-15)
        assert int(out[K.O_ITER]) == ref[4]
        np.testing.assert_allclose(list(state[K.S_UNITS:K.S_UNITS + 12]),
                                   np.ravel(ref[6]), rtol=0, atol=1e-14)
        np.testing.assert_allclose(list(state[K.S_INV:K.S_INV + 6]), ref[7], rtol=1e-12)


def test_a_failing_forward_kinematics_reports_like_the_mechanism():
    spec = paper_device()
    ctrl = AdmittanceController(spec, builtin_scene("free"))
    b = spec.mechanism.effective_anchors
    state = ctrl._state
    state[0:6] = (*b[0], *b[0])  # on an anchor: rho = 0
    status = K.fk_stage((1.0, 1.0, 1.0, 1.0), ctrl._prm, state, ctrl._out)
    ref = spec.mechanism.fk_floats_jacobian((1.0, 1.0, 1.0, 1.0), *b[0], 1e-4, 20)
    assert status == K.FK_FAILED and not ref[5]
    assert ctrl._out[K.O_RMS] == math.inf == ref[3]


class _Ball(Shape):
    """A user's own shape (not packed for the kernels): a sphere written out."""

    kind = "ball"

    def __init__(self, center, radius, **kwargs):
        super().__init__(kwargs.get("stiffness", 2e4), kwargs.get("damping", 100.0), "ball")
        self._c = tuple(center)
        self._r = radius

    def contact_floats(self, x, y, z):
        d = math.dist((x, y, z), self._c)
        return d - self._r, (x - self._c[0]) / d, (y - self._c[1]) / d, (z - self._c[2]) / d

    def to_dict(self):
        return {"type": self.kind, **self._common_dict(), "center": list(self._c)}


def test_a_scene_with_a_shape_of_its_own_gives_the_same_step():
    spec = paper_device()
    home = spec.home_position()
    center, radius = home + np.array([0.0, 0.0, 0.05]), 0.052  # 2 mm of contact at home
    floor = Plane(home - np.array([0.0, 0.0, 0.001]), [0, 0, 1], name="floor")
    # Shapes of one's own are rendered with the penalty law (the proxy cannot cast them).
    own = Scene([floor, _Ball(center, radius)], rendering="penalty")
    built_in = Scene([floor, Sphere(center, radius, name="ball")], rendering="penalty")
    assert own.has_other_shapes and not built_in.has_other_shapes
    np.testing.assert_allclose(own.contact_floats(*home), built_in.contact_floats(*home),
                               rtol=1e-12, atol=1e-15)
    assert own.contact_floats(*home)[-1] == 1  # the ball, not the floor 1 mm below
    outputs = []
    for scene in (own, built_in):
        ctrl = AdmittanceController(spec, scene)
        ctrl.reset(home)
        lengths = spec.mechanism.cable_lengths(home).tolist()
        outputs.append([ctrl.step(lengths, [0.0] * 4, (0.0, 0.0, 1.0)) for _ in range(3)])
    for a, b in zip(*outputs, strict=True):
        assert a.in_contact and b.in_contact
        np.testing.assert_allclose(a.contact_force, b.contact_force, rtol=1e-12)
        np.testing.assert_allclose(a.torques, b.torques, rtol=1e-12)


def test_integer_and_numpy_inputs_are_accepted():
    spec = paper_device()
    home = spec.home_position()
    lengths = spec.mechanism.cable_lengths(home)
    results = []
    for rho, rates in (
        (lengths.tolist(), [0.0] * 4),
        (lengths, np.zeros(4)),
        ([*lengths.tolist()[:3], float(lengths[3])], [0, 0.0, 0, 0.0]),  # ints and floats
    ):
        ctrl = AdmittanceController(spec, builtin_scene("free"))
        ctrl.reset(home)
        results.append(ctrl.step(rho, rates, (1, 0, 0.0)).torques)
    np.testing.assert_allclose(results[1], results[0], rtol=1e-15)
    np.testing.assert_allclose(results[2], results[0], rtol=1e-15)


if __name__ == "__main__":
    print(json.dumps({**_trace(), "numba": HAVE_NUMBA}))
