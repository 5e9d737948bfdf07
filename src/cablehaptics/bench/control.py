"""Control-step benchmark: one :meth:`AdmittanceController.step` on the paper device.

Keys (targets in :mod:`cablehaptics.bench.runner`):

- ``control_step_us_median``, ``control_step_us_p99``: median and 99th percentile [us] of one
  whole control step of the default controller (``feedforward="full"``, the tracking floor; keys
  ``..._paper_law``: the same with ``feedforward="none"``) (warm-started forward kinematics, a
  5-object scene, the exact admittance step, J, the velocity law, the saturation, the
  :class:`ControlOutput`), each step timed on its own with ``time.perf_counter_ns`` (the timer's
  own ~0.1 us included).
- ``control_step_us_median_baseline``, ``control_step_us_p99_baseline``: the same step written
  with small numpy calls (numpy Gauss-Newton, numpy shape distances, ``np.outer`` for the rank-1
  damping, ``J @ v``, ``np.clip``), the obvious way to write it.
- ``control_fk_iterations_mean``, ``control_contact_fraction``: Gauss-Newton iterations per step
  and the share of steps in contact, to show the path is realistic.
- ``control_baseline_max_torque_difference``: the largest difference [N m] between the baseline's
  torques and the ``feedforward="none"`` step's along the path (they compute the same thing, up
  to the step using J from forward kinematics' last iterate).
- ``control_torques_at_min_fraction`` (and ``..._paper_law``): the share of commanded torques at
  tau_min, to show that the cables pull along the path.
- ``control_step_blocks_per_step``: memory blocks left allocated per step by steps whose outputs
  are dropped (``sys.getallocatedblocks`` before and after a pass; 0 when nothing grows), and
  ``control_step_blocks_per_step_checked`` the same for the checked path (``_step_checked``,
  the step before the lean path, every input checked in Python);
  ``control_step_us_median_checked`` and ``control_step_us_p99_checked`` that path's times,
  measured beside the step's.
- ``control_first_step_s``: import, construction and the first step in a fresh interpreter [s]
  (with numba: loading the kernels from numba's disk cache, or compiling them the first time).

The path is recorded in closed loop on the simulated paper device: an impedance hand drags the
handle at 0.25 m/s around a circle through the Fig. 7 box and sphere plus a floor, a side wall
and a second ball (5 objects), pushing into them, under the paper's law, so that about a quarter
of the steps are in contact and the cables pull; encoder lengths are quantised to the paper
device's 7.7 um counts and the sensor force carries its noise. The steps are then replayed,
timed, on fresh controllers. Only the torques of each step are kept while timing, so that the
garbage collector's pauses are those of the step itself, not of 20000 stored outputs.
"""

from __future__ import annotations

import gc
import math
import subprocess
import sys
import time
from typing import Any

import numpy as np

from ..control import AdmittanceController
from ..device import DeviceSpec, paper_device
from ..environment import Plane, Scene, Sphere, builtin_scene
from ..simulation import HandModel, SimulatedDevice

__all__ = ["benchmark_scene", "run"]


def benchmark_scene() -> Scene:
    """The Fig. 7 scene plus a floor, a wall and a second ball: five objects."""
    base = builtin_scene("box_sphere")
    extra = [
        Plane((0.43, 0.88, 0.62), (0.0, 0.0, 1.0), stiffness=2e4, damping=100.0, name="floor"),
        Plane((0.25, 0.88, 0.9), (1.0, 0.0, 0.0), stiffness=2e4, damping=100.0, name="wall"),
        Sphere((0.60, 0.95, 1.08), 0.06, stiffness=2e4, damping=100.0, name="ball"),
    ]
    return base.with_objects([*base.objects, *extra])


def _path(spec: DeviceSpec, scene: Scene, n: int, dt: float, seed: int = 0):
    """Encoder lengths, cable velocities and sensor forces recorded in closed loop.

    An impedance hand (:meth:`HandModel.following`) drags the handle of the simulated paper
    device (lumped plant, quantised encoders, sensor noise) around a circle through the scene,
    under the paper's velocity law (``feedforward="none"``), so that it pushes into the objects
    and the cables hold the platform with their velocity errors.
    Returns the start position and the three per-step input lists.
    """
    center = (0.43, 0.90, 0.85)
    radius, speed = 0.2, 0.25
    w = speed / radius

    def target(t: float) -> tuple[float, float, float]:
        return (
            center[0] + radius * math.cos(w * t),
            center[1] + radius * math.sin(w * t),
            center[2] + 0.25 * radius * math.sin(2 * w * t),
        )

    start = target(0.0)
    device = SimulatedDevice(
        spec, hand=HandModel.following(target), start_position=start, control_dt=dt, seed=seed
    )
    ctrl = AdmittanceController(spec, scene, dt=dt, feedforward="none")
    ctrl.reset(start)
    lengths, rho_dot, forces = [], [], []
    for _ in range(n):
        rho = device.read_cable_lengths()
        rates = device.read_cable_velocities()
        force = device.read_force()
        device.command_torques(ctrl.step(rho, rates, force).torques)
        device.advance(dt)
        lengths.append(rho)
        rho_dot.append(rates)
        forces.append(force)
    device.close()
    return start, lengths, rho_dot, forces


class _NumpyStep:
    """The control step written with small numpy calls: the baseline."""

    def __init__(self, spec: DeviceSpec, scene: Scene, dt: float, gain: float) -> None:
        self.b = np.array(spec.mechanism.effective_anchors)
        self.dt = dt
        self.gain = gain
        self.lo = spec.min_torque
        self.hi = spec.actuator.max_torque
        self.m = scene.mass
        self.c = scene.damping
        self.gravity = np.array(scene.gravity_force)
        self.objects = []
        for o in scene.objects:
            if isinstance(o, Plane):
                self.objects.append(("plane", np.array(o.unit_normal), o.offset, o))
            elif isinstance(o, Sphere):
                self.objects.append(("sphere", np.array(o.center), o.radius, o))
            else:
                self.objects.append(("box", np.array(o.center), np.array(o.size) / 2, o))
        self.p = self.p_prev = None
        self.v = np.zeros(3)

    def reset(self, position) -> None:
        self.p = np.array(position, dtype=float)
        self.p_prev = self.p.copy()
        self.v = np.zeros(3)

    def _contact(self, p):
        force = np.zeros(3)
        damping = np.zeros((3, 3))
        terms = 0
        for kind, a, b, obj in self.objects:
            if kind == "plane":
                g = a @ p - b
                n = a
            elif kind == "sphere":
                d = p - a
                r = np.linalg.norm(d)
                g = r - b
                n = d / r
            else:
                d = p - a
                q = np.abs(d) - b
                g = np.linalg.norm(np.maximum(q, 0.0)) + min(q.max(), 0.0)
                if g >= 0.0:
                    continue
                k = obj.edge_exponent
                faces = np.concatenate([d - b, -d - b])
                if k is None:
                    i = int(np.argmax(q))
                    n = np.zeros(3)
                    n[i] = np.sign(d[i]) or 1.0
                else:
                    w = np.abs(faces) ** -k
                    n = w[:3] - w[3:]
                    n = n / np.linalg.norm(n)
            if g < 0.0:
                force += -obj.stiffness * g * n
                damping += obj.damping * np.outer(n, n)
                terms += 1
        return force, damping, terms

    def step(self, lengths, rho_dot, sensor_force):
        rho_meas = np.asarray(lengths)
        p = 2.0 * self.p - self.p_prev
        for _ in range(20):
            d = p - self.b
            rho = np.linalg.norm(d, axis=1)
            jac = d / rho[:, None]
            s = -np.linalg.solve(jac.T @ jac, jac.T @ (rho - rho_meas))
            p = p + s
            if s @ s < 1e-8:
                break
        force_c, damping, _terms = self._contact(p)
        f = np.asarray(sensor_force) + self.gravity + force_c
        cmat = self.c * np.eye(3) + damping
        lam, vec = np.linalg.eigh(cmat)
        a = lam / self.m
        phi = np.where(a > 0, -np.expm1(-a * self.dt) / np.where(a > 0, a, 1.0), self.dt)
        self.v = self.v + vec @ (phi * (vec.T @ (f - cmat @ self.v))) / self.m
        d = p - self.b
        jac = d / np.linalg.norm(d, axis=1)[:, None]
        desired = jac @ self.v
        tau = self.gain * (np.asarray(rho_dot) - desired)
        self.p_prev, self.p = self.p, p
        return np.clip(tau, self.lo, self.hi)


def _percentiles(times_ns: list[int]) -> tuple[float, float]:
    times = sorted(times_ns)
    return times[len(times) // 2] / 1e3, times[min(len(times) - 1, int(0.99 * len(times)))] / 1e3


def _blocks_per_step(ctrl, step, start, lengths, rho_dot, forces) -> float:
    """Memory blocks left allocated per step over the path, outputs dropped."""
    ctrl.reset(start)
    n = len(lengths)
    for k in range(min(50, n)):
        step(lengths[k], rho_dot[k], forces[k])
    gc.collect()
    before = sys.getallocatedblocks()
    for k in range(50, n):
        step(lengths[k], rho_dot[k], forces[k])
    return (sys.getallocatedblocks() - before) / max(1, n - 50)


def _first_step_seconds() -> float:
    """Import, build and take the first step in a fresh interpreter [s] (jit cache included)."""
    code = (
        "import time; t = time.perf_counter(); import cablehaptics as ch; "
        "from cablehaptics.bench.control import benchmark_scene; "
        "spec = ch.paper_device(); p = spec.home_position(); "
        "c = ch.AdmittanceController(spec, benchmark_scene()); c.reset(p); "
        "c.step(spec.mechanism.cable_lengths(p).tolist(), [0.0] * spec.n_cables, (0.0, 0.0, 1.0)); "
        "print(time.perf_counter() - t)"
    )
    done = subprocess.run(
        [sys.executable, "-c", code], capture_output=True, text=True, check=True, timeout=600
    )
    return float(done.stdout.split()[-1])


def run(quick: bool) -> dict[str, Any]:
    """Time the control step and its numpy baseline; returns the keys of the module docstring."""
    spec = paper_device()
    scene = benchmark_scene()
    dt = 1e-3
    n = 3000 if quick else 20000
    start, lengths, rho_dot, forces = _path(spec, scene, n, dt)
    clock = time.perf_counter_ns
    results = {}
    for feedforward in ("default", "none", "checked"):
        # The default controller (what a new user gets), the paper's law beside it, and the
        # default's checked path.
        options = {} if feedforward in ("default", "checked") else {"feedforward": feedforward}
        ctrl = AdmittanceController(spec, scene, dt=dt, **options)
        step = ctrl._step_checked if feedforward == "checked" else ctrl.step
        # Warm-up pass (caches, branch history), then the timed pass. Only the torques are
        # kept (one small tuple a step), so that the collector's pauses are those of the step
        # and not of a growing store of 20000 outputs.
        for _repeat in range(2):
            ctrl.reset(start)
            times = [0] * n
            torques = [()] * n
            iterations = [0] * n
            contact = [False] * n
            gc.collect()
            for k in range(n):
                t0 = clock()
                out = step(lengths[k], rho_dot[k], forces[k])
                times[k] = clock() - t0
                torques[k] = out.torques
                iterations[k] = out.fk_iterations
                contact[k] = out.in_contact
        results[feedforward] = (times, torques, iterations, contact, _blocks_per_step(
            ctrl, step, start, lengths, rho_dot, forces))
    times, paper_torques, iterations, contact = results["none"][:4]
    paper_median, paper_p99 = _percentiles(times)
    times, torques = results["default"][:2]
    median, p99 = _percentiles(times)
    checked_median, checked_p99 = _percentiles(results["checked"][0])
    tau = np.array(torques)
    baseline = _NumpyStep(spec, scene, dt, ctrl.velocity_gain)
    n_base = n // 3
    baseline.reset(start)
    base_times = [0] * n_base
    diff = 0.0
    for k in range(n_base):
        t0 = clock()
        tau_base = baseline.step(lengths[k], rho_dot[k], forces[k])
        base_times[k] = clock() - t0
        diff = max(diff, float(np.abs(tau_base - paper_torques[k]).max()))
    base_median, base_p99 = _percentiles(base_times)
    paper_tau = np.array(paper_torques)
    return {
        "control_step_us_median": median,
        "control_step_us_p99": p99,
        "control_step_us_median_paper_law": paper_median,
        "control_step_us_p99_paper_law": paper_p99,
        "control_step_us_median_baseline": base_median,
        "control_step_us_p99_baseline": base_p99,
        "control_fk_iterations_mean": sum(iterations) / n,
        "control_contact_fraction": sum(contact) / n,
        "control_baseline_max_torque_difference": diff,
        "control_torques_at_min_fraction": float(np.mean(tau <= spec.min_torque)),
        "control_torques_at_min_fraction_paper_law": float(np.mean(paper_tau <= spec.min_torque)),
        "control_step_us_median_checked": checked_median,
        "control_step_us_p99_checked": checked_p99,
        "control_step_blocks_per_step": results["default"][4],
        "control_step_blocks_per_step_checked": results["checked"][4],
        "control_first_step_s": _first_step_seconds(),
        "control_steps_timed": n,
    }


if __name__ == "__main__":  # pragma: no cover
    for key, value in run(quick=False).items():
        print(f"{key}: {value}")
