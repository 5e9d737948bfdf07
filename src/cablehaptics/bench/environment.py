"""Environment benchmark: mesh queries and the control step with a mesh, a movable box and friction.

Keys (targets in :mod:`cablehaptics.bench.runner`):

- ``mesh_query_us_median.<k>`` for k = 20480 (an icosphere) and 100000 (a torus) triangles: one
  exact closest-point/signed-distance query of the mesh kernel (:func:`._kernels.object_contact`,
  what the control step calls), along a path that moves 1 mm per query
  (1 m/s at 1 kHz: warm-started from the last closest triangle), 0.5-2.5 mm inside the
  surface, timed in batches of 50 queries
  inside one jitted loop (no Python call per query), median per query [us].
- ``mesh_query_public_us_median.<k>``: the same query through the public ``Mesh.contact_floats``,
  each call timed with ``time.perf_counter_ns`` (the call's overhead and the timer's included).
- ``mesh_query_public_us_median.<k>_baseline``: the obvious numpy query, the closest point of
  every triangle at once (vectorised plane projection and edge clamps) [us per query]. (trimesh's
  ``closest_point`` needs rtree, not a dependency here.)
- ``mesh_build_s.<k>``: loading check, pseudonormals and tree for the mesh [s].
- ``env_control_step_us_median``, ``env_control_step_us_p99``: one whole
  :meth:`AdmittanceController.step` (paper device, default feed-forward) in a proxy-rendered scene
  with a 20480-triangle mesh (an icosphere, 5 cm) resting on a table with friction and a movable
  0.2 kg box with friction, along a path that slides 2 mm inside the mesh over its top and then
  pushes the box 4 cm along the table, each step timed with ``time.perf_counter_ns``;
  ``..._baseline``: the same path and controller on the paper's box-and-sphere scene with the
  penalty law (what the step cost before). ``env_control_contact_fraction``: the share of steps
  with a contact.
"""

from __future__ import annotations

import gc
import math
import time
from typing import Any

import numpy as np

from .._jit import HAVE_NUMBA, maybe_jit
from ..environment import Mesh, Scene
from ..environment._kernels import object_contact

__all__ = ["icosphere", "run", "torus"]

_BATCH = 50


def icosphere(subdivisions: int = 3, radius: float = 1.0) -> tuple[np.ndarray, np.ndarray]:
    """Vertices and triangles of a subdivided icosahedron on a sphere (20 * 4^s triangles)."""
    t = (1.0 + 5.0**0.5) / 2.0
    verts = [np.array(p, float) / np.linalg.norm(p) for p in (
        (-1, t, 0), (1, t, 0), (-1, -t, 0), (1, -t, 0), (0, -1, t), (0, 1, t), (0, -1, -t),
        (0, 1, -t), (t, 0, -1), (t, 0, 1), (-t, 0, -1), (-t, 0, 1))]
    faces = [(0, 11, 5), (0, 5, 1), (0, 1, 7), (0, 7, 10), (0, 10, 11), (1, 5, 9), (5, 11, 4),
             (11, 10, 2), (10, 7, 6), (7, 1, 8), (3, 9, 4), (3, 4, 2), (3, 2, 6), (3, 6, 8),
             (3, 8, 9), (4, 9, 5), (2, 4, 11), (6, 2, 10), (8, 6, 7), (9, 8, 1)]
    for _ in range(subdivisions):
        cache: dict[tuple[int, int], int] = {}
        new = []
        for a, b, c in faces:
            ab, bc, ca = (_midpoint(verts, cache, i, j) for i, j in ((a, b), (b, c), (c, a)))
            new += [(a, ab, ca), (b, bc, ab), (c, ca, bc), (ab, bc, ca)]
        faces = new
    return np.array(verts) * radius, np.array(faces, dtype=np.int64)


def _midpoint(verts: list, cache: dict, i: int, j: int) -> int:
    key = (min(i, j), max(i, j))
    if key not in cache:
        m = verts[i] + verts[j]
        verts.append(m / np.linalg.norm(m))
        cache[key] = len(verts) - 1
    return cache[key]


def torus(
    major: float = 1.0, minor: float = 0.35, nu: int = 24, nv: int = 12
) -> tuple[np.ndarray, np.ndarray]:
    """Vertices and triangles (2 nu nv) of a torus around z."""
    u, w = np.meshgrid(np.linspace(0, 2 * np.pi, nu, endpoint=False),
                       np.linspace(0, 2 * np.pi, nv, endpoint=False), indexing="ij")
    verts = np.column_stack([((major + minor * np.cos(w)) * np.cos(u)).ravel(),
                             ((major + minor * np.cos(w)) * np.sin(u)).ravel(),
                             (minor * np.sin(w)).ravel()])
    i, j = np.meshgrid(np.arange(nu), np.arange(nv), indexing="ij")
    a = (i * nv + j).ravel()
    b = (((i + 1) % nu) * nv + j).ravel()
    c = (((i + 1) % nu) * nv + (j + 1) % nv).ravel()
    d = (i * nv + (j + 1) % nv).ravel()
    faces = np.vstack([np.column_stack([a, b, c]), np.column_stack([a, c, d])])
    return verts, faces.astype(np.int64)


@maybe_jit
def _query_batch(data, xs, ys, zs, lo, hi):
    """Run the scene's first object's contact query at points lo..hi-1 (a checksum back)."""
    total = 0.0
    for k in range(lo, hi):
        total += object_contact(data, 0, xs[k], ys[k], zs[k])[0]
    return total


def _path(radius: float, n: int, offset: float, seed: int) -> np.ndarray:
    """n points 1 mm apart around a circle of ``radius`` near the surface, wobbling by 1 mm."""
    rng = np.random.default_rng(seed)
    th = np.arange(n) * 1e-3 / radius
    wobble = offset + 1e-3 * np.sin(np.arange(n) * 0.05 + rng.uniform(0, 6))
    r = radius + wobble
    return np.column_stack([r * np.cos(th), r * np.sin(th), 2e-3 * np.sin(3 * th)])


def _mesh_case(name: str, mesh: Mesh, ring: float, n: int) -> dict[str, Any]:
    out: dict[str, Any] = {}
    scene = Scene([mesh], rendering="penalty")
    data = scene.packed
    # 0.5-2.5 mm under the surface (in contact: inside the bounding sphere, never culled)
    pts = _path(ring, n, -1.5e-3, 0)
    xs = np.ascontiguousarray(pts[:, 0])
    ys = np.ascontiguousarray(pts[:, 1])
    zs = np.ascontiguousarray(pts[:, 2])
    clock = time.perf_counter_ns
    checksum = _query_batch(data, xs, ys, zs, 0, n)  # compile / warm up; all finite, < 0
    if not -math.inf < checksum < 0.0:
        raise RuntimeError(f"mesh benchmark path left the mesh (sum of g = {checksum})")
    per_query = []
    for lo in range(0, n - _BATCH, _BATCH):
        t0 = clock()
        _query_batch(data, xs, ys, zs, lo, lo + _BATCH)
        per_query.append((clock() - t0) / _BATCH / 1e3)
    out[f"mesh_query_us_median.{name}"] = float(np.median(per_query))
    public = []
    contact = mesh.contact_floats
    for k in range(n):
        x, y, z = float(xs[k]), float(ys[k]), float(zs[k])
        t0 = clock()
        contact(x, y, z)
        public.append((clock() - t0) / 1e3)
    out[f"mesh_query_public_us_median.{name}"] = float(np.median(public[20:]))
    out[f"mesh_query_public_us_p99.{name}"] = float(np.percentile(public[20:], 99))
    tri = mesh.vertices[mesh.faces]
    times = []
    for p in pts[:20]:
        t0 = clock()
        _numpy_distance(tri, p)
        times.append((clock() - t0) / 1e3)
    out[f"mesh_query_public_us_median.{name}_baseline"] = float(np.median(times))
    return out


def _numpy_distance(tri: np.ndarray, p: np.ndarray) -> float:
    """The distance from p to the closest of all triangles (k, 3, 3), numpy, brute force [m]."""
    a, b, c = tri[:, 0], tri[:, 1], tri[:, 2]
    n = np.cross(b - a, c - a)
    n /= np.linalg.norm(n, axis=1)[:, None]
    q = p - np.einsum("ij,ij->i", p - a, n)[:, None] * n
    inside = np.ones(len(tri), bool)
    for u, w in ((a, b), (b, c), (c, a)):
        inside &= np.einsum("ij,ij->i", np.cross(w - u, q - u), n) >= 0.0
    best = np.where(inside, np.sum((p - q) ** 2, axis=1), np.inf)
    for u, w in ((a, b), (b, c), (c, a)):
        e = w - u
        t = np.clip(np.einsum("ij,ij->i", p - u, e) / np.einsum("ij,ij->i", e, e), 0.0, 1.0)
        best = np.minimum(best, np.sum((p - u - t[:, None] * e) ** 2, axis=1))
    return float(np.sqrt(best.min()))


def _step_path(n: int) -> np.ndarray:
    """The control-step path (module docstring): over the mesh's top, then into the box."""
    c = np.array([0.50, 0.73, 0.67])
    m = n // 2
    th = np.linspace(np.radians(160), np.radians(20), m)
    # from 1 cm outside the mesh to 2 mm inside it, then round its top
    r = np.maximum(0.048, 0.06 - 0.012 * np.arange(m) / (0.1 * m))
    arc = c + r[:, None] * np.column_stack([np.cos(th), np.zeros(m), np.sin(th)])
    start = arc[-1]
    touch = np.array([0.57 - 0.002, 0.73, 0.65])
    k = n - m
    s = np.linspace(0.0, 1.0, k)[:, None]
    via = np.where(s < 0.4, start + (s / 0.4) * (touch - start), touch + (s - 0.4) / 0.6 * (
        np.array([0.04, 0.0, 0.0])))
    return np.vstack([arc, via])


def _time_steps(scene: Scene, path: np.ndarray) -> tuple[list[float], float]:
    from ..control import AdmittanceController
    from ..device import paper_device

    spec = paper_device()
    ctrl = AdmittanceController(spec, scene)
    lengths = [spec.mechanism.cable_lengths(p).tolist() for p in path]
    rates = [0.0] * spec.mechanism.n_cables
    force = (0.0, 0.0, -2.0)
    ctrl.reset(path[0])
    for rho in lengths[:50]:  # warm up (compiles on first use)
        ctrl.step(rho, rates, force)
    ctrl.reset(path[0])
    clock = time.perf_counter_ns
    times = []
    contacts = 0
    step = ctrl.step
    for rho in lengths:
        t0 = clock()
        out = step(rho, rates, force)
        times.append((clock() - t0) / 1e3)
        contacts += out.in_contact
    return times, contacts / len(lengths)


def control_scene() -> Scene:
    """The control-step benchmark's scene: a 20k-triangle mesh, a table, a movable box."""
    from ..environment import Body, Box, Plane

    v, f = icosphere(5, 0.05)
    mesh = Mesh(v, f, position=(0.50, 0.73, 0.67), static_friction=0.4, dynamic_friction=0.3,
                name="mesh")
    table = Plane((0.5, 0.73, 0.62), (0, 0, 1), static_friction=0.3, dynamic_friction=0.2,
                  name="table")
    crate = Box((0.60, 0.73, 0.65), (0.06, 0.06, 0.06), damping=50.0, static_friction=0.4,
                dynamic_friction=0.3, name="crate").with_body(Body(0.2))
    return Scene([table, mesh, crate], rendering="proxy")


def run(quick: bool) -> dict[str, Any]:
    """Measure the environment's keys (module docstring); ``quick`` shortens the paths."""
    out: dict[str, Any] = {"numba": HAVE_NUMBA}
    n = 2000 if quick else 20000
    cases = (
        ("20480", icosphere(5, 0.1), 0.1),
        ("100000", torus(0.1, 0.04, 250, 200), 0.14),
    )
    for name, (v, f), ring in cases:
        t0 = time.perf_counter()
        mesh = Mesh(v, f, name=f"mesh{name}")
        out[f"mesh_build_s.{name}"] = time.perf_counter() - t0
        out.update(_mesh_case(name, mesh, ring, n))
    from ..environment import builtin_scene

    path = _step_path(2000 if quick else 10000)
    gc.collect()
    times, fraction = _time_steps(control_scene(), path)
    base, _ = _time_steps(builtin_scene("box_sphere"), path)
    out["env_control_step_us_median"] = float(np.median(times))
    out["env_control_step_us_p99"] = float(np.percentile(times, 99))
    out["env_control_step_us_median_baseline"] = float(np.median(base))
    out["env_control_step_us_p99_baseline"] = float(np.percentile(base, 99))
    out["env_control_contact_fraction"] = fraction
    return out
