"""The world kernels (proxy, friction, mesh, moving and movable objects) give the same numbers
jitted and as plain Python (``CABLEHAPTICS_NO_NUMBA=1`` in a child process)."""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

sys.path.insert(0, str(Path(__file__).parent))

from cablehaptics._jit import HAVE_NUMBA
from cablehaptics.environment import (
    Body,
    Box,
    Capsule,
    Cylinder,
    Mesh,
    Motion,
    Plane,
    Scene,
    World,
)
from meshes import l_prism


def _scene() -> Scene:
    v, f = l_prism(0.04, 0.03)
    return Scene([
        Plane((0, 0, 0), (0, 0, 1), static_friction=0.5, dynamic_friction=0.3, name="table"),
        Mesh(v, f, position=(0.05, 0.0, 0.0), static_friction=0.4, dynamic_friction=0.2,
             name="L"),
        Box((-0.05, 0.0, 0.02), (0.04, 0.04, 0.04), damping=30.0, static_friction=0.3,
            dynamic_friction=0.2, name="crate").with_body(Body(0.2)),
        Box((0.0, -0.06, 0.05), (0.1, 0.005, 0.1), name="paddle").with_motion(
            Motion(amplitude=(0.0, 0.03, 0.0), frequency=2.0)),
        Cylinder((0.0, 0.06, 0.03), 0.01, 0.05, axis=(1, 0, 0), name="post"),
        Capsule((0.0, 0.1, 0.03), 0.01, 0.04, name="bar"),
    ])


def _trace() -> dict:
    world = World(_scene())
    t = np.arange(400) * 1e-3
    goals = np.stack([0.08 * np.sin(6 * t) - 0.02, 0.05 * np.sin(9 * t),
                      0.03 - 0.02 * np.sin(4 * t)], 1)
    rows = []
    for g in goals:
        c = world.step(g, 1e-3)
        rows.append([*c.force, *c.damping_matrix.ravel(), c.penetration, c.count, *c.proxy])
    body = world.body("crate")
    rows.append([*body.position, *body.velocity, *body.user_impulse, *body.world_impulse])
    return {"numba": HAVE_NUMBA, "rows": rows}


@pytest.mark.skipif(not HAVE_NUMBA, reason="numba not installed: both paths are pure Python")
def test_jitted_and_pure_python_world_agree():
    env = dict(os.environ, CABLEHAPTICS_NO_NUMBA="1")
    done = subprocess.run([sys.executable, __file__], env=env, capture_output=True, text=True,
                          timeout=600, check=True)
    pure = json.loads(done.stdout)
    assert pure["numba"] is False
    jitted = _trace()
    counts = [r[13] for r in jitted["rows"][:-1]]
    assert max(counts) >= 1 and min(counts) == 0  # contacts and free space
    # The proxy rests 0.1 um off the surface, where a normal (p - c) / |p - c| carries the
    # round-off of p and c (1e-16 m) divided by 1e-7 m: components agree to ~1e-9, times c_w.
    for a, b in zip(jitted["rows"], pure["rows"], strict=True):
        np.testing.assert_allclose(a, b, rtol=1e-9, atol=1e-6)


if __name__ == "__main__":
    print(json.dumps(_trace()))
