"""Fig. 7: free motion, then a box (planes and sharp edges), then a sphere, traced by the hand.

The scene is ``builtin_scene("box_sphere")`` at its default (rigid) contact gains. The impedance
hand (default arm impedance) moves freely from the home pose, up beside the box, presses 2 cm into
the box's top face, slides over it and past its +x edge, presses into the side face going down,
leaves, moves freely to the sphere, presses 2 cm into it at its top and slides a quarter circle
over its surface, then leaves. (An earlier path went straight from the free-motion point to above
the box and struck the box's lower +x edge at 0.9 s, at speed: that impact slackened a cable,
0.0 N.)

The tour is also run with the proxy (god-object) rendering (``proxy_rendering`` in the metrics),
beside the paper's penalty law.

The controller is the one a demanding user would choose (:data:`DEMANDING_CONTROLLER`): the full
feed-forward (the platform and reels follow the model's accelerations) with a 50 N pretension.
The controller's defaults are run too (``feedforward="full"``, 30 N, the tracking floor that sees
the cables' stretch). With the old defaults (static feed-forward, the floor without the
structure's compliance) the least tension was 1.6 N, when the hand lands on the box's top face
(t = 1.5 s): the sensor force jumps from -1.5 N to -48 N in 10 ms, the static feed-forward
gives cable 0 (anchor a_1, on the floor) its floor t_min = 5 N, its motor sits at tau_min,
where the P correction saturates, and the reel's own inertia (I / r^2 = 0.15 kg at the cable)
takes most of it. The defaults keep it at t_min (``docs/transparency.md``, "Defaults").

Metrics:

- ``max_penetration`` per object [m], from the true platform position and each object's signed
  distance;
- ``min_tension`` [N], the least true cable tension over the run (the start included, where the
  device holds t_min), and ``default_controller`` (the same for the controller's defaults);
- ``surface_oscillation`` per object: the RMS of the penetration signal above
  ``cutoff_hz`` (20 Hz) over the longest stretch of contact with that object [m], and
  ``sustained_oscillation`` (whether that RMS exceeds 20 um, about 2.6 encoder counts).
"""

from __future__ import annotations

import json
import math
import time
from pathlib import Path
from typing import Any

import numpy as np

from .common import check_plant, equal_aspect_3d, figure, spec_parameters
from .metrics import high_frequency_rms
from .scenarios import build_session

__all__ = ["DEFAULT_CONTROLLER", "DEMANDING_CONTROLLER", "OSCILLATION_TOLERANCE",
           "run_trajectory"]

#: The controller a demanding user would choose: the inertial feed-forward (the platform follows
#: the model's accelerations) and a pretension of 50 N (half of t_max), which keeps every cable
#: above t_min = 5 N through the presses (measured least tension 6.1 N, largest 84 N).
DEMANDING_CONTROLLER: dict[str, Any] = {"feedforward": "full", "pretension": 50.0}
#: The controller's defaults (full feed-forward, pretension 0.3 t_max = 30 N), for comparison.
DEFAULT_CONTROLLER: dict[str, Any] = {}

#: Surface oscillation RMS above which a contact counts as vibrating [m].
OSCILLATION_TOLERANCE = 2.0e-5
_CUTOFF_HZ = 20.0


def _path(scale: float) -> list[tuple[float, tuple[float, float, float]]]:
    """Hand target waypoints (t [s], position [m]) of the Fig. 7 tour."""
    sphere_c, r_in = (0.45, 1.08, 0.85), 0.06
    arc = [
        (sphere_c[0] + r_in * math.sin(a), sphere_c[1], sphere_c[2] + r_in * math.cos(a))
        for a in np.radians([0.0, 45.0, 90.0])
    ]
    pts = [
        (0.0, (0.542, 0.729, 0.699)),  # home
        (0.6, (0.50, 0.80, 0.80)),  # free motion
        (1.0, (0.56, 0.74, 1.00)),  # up beside the box, clear of its +x face (x = 0.47)
        (1.2, (0.40, 0.72, 1.06)),  # above the box
        (1.6, (0.40, 0.72, 1.00)),  # press 2 cm into the top face (z = 1.02)
        (2.4, (0.49, 0.72, 1.00)),  # slide past the +x edge (x = 0.47)
        (3.0, (0.45, 0.72, 0.92)),  # press into the side face going down
        (3.4, (0.53, 0.72, 0.92)),  # leave
        (4.1, (0.45, 1.08, 0.96)),  # free motion, above the sphere
        (4.5, arc[0]),  # press 2 cm into the sphere's top
        (5.1, arc[1]),  # slide over the sphere
        (5.7, arc[2]),
        (6.1, (0.58, 1.08, 0.85)),  # leave
    ]
    return [(t * scale, p) for t, p in pts]


def _tour(scene, path, plant: str, duration: float, controller_options: dict[str, Any]):
    """One run of the tour: the recording, the session and the per-object contact metrics
    (penetration, oscillation, sustained, depth signal, felt stiffness)."""
    from ..simulation import HandModel
    from .recording import record_closed_loop

    hand = HandModel.following(path)
    rig = build_session(scene, plant=plant, hand=hand, start_position=path[0][1], seed=0,
                        controller_options=dict(controller_options))
    rec = record_closed_loop(rig.device, rig.controller, duration, dt=rig.dt)
    penetration: dict[str, float] = {}
    felt: dict[str, float] = {}
    oscillation: dict[str, float] = {}
    sustained: dict[str, bool] = {}
    depth_signals = {}
    for obj in scene.objects:
        g = np.array([obj.contact_floats(*p)[0] for p in rec.true_position])
        depth = np.maximum(0.0, -g)
        depth_signals[obj.name] = depth
        penetration[obj.name] = float(depth.max())
        felt[obj.name] = _felt_secant(obj, rec, depth, rec.true_position)
        fk_depth = np.maximum(0.0, -np.array([obj.contact_floats(*p)[0] for p in rec.position]))
        felt[obj.name + " (virtual, FK depth)"] = _felt_secant(obj, rec, fk_depth, rec.position)
        run = _longest_run(depth > 0.0)
        samples = depth[run]
        if samples.size >= 64:
            oscillation[obj.name] = high_frequency_rms(samples, rec.dt, _CUTOFF_HZ)
        else:
            oscillation[obj.name] = 0.0
        sustained[obj.name] = oscillation[obj.name] > OSCILLATION_TOLERANCE
    return rec, rig, penetration, oscillation, sustained, depth_signals, felt


def _felt_secant(obj, rec, depth: np.ndarray, positions: np.ndarray) -> float:
    """Felt stiffness of one object [N/m]: the median, over the samples more than 1 mm deep, of
    the hand's force along the outward normal over the depth (a secant stiffness; with the TRUE
    depth what the hand feels, with forward kinematics' depth what the controller renders,
    which includes the wall's and the hand's damping while sliding); NaN if never that deep."""
    deep = depth > 1.0e-3
    if not deep.any():
        return math.nan
    pts = positions[deep]
    normals = np.array([obj.contact_floats(*p)[1:4] for p in pts])
    push = -np.einsum("ij,ij->i", rec.hand_force[deep], normals)
    return float(np.median(push / depth[deep]))


def _longest_run(mask: np.ndarray) -> slice:
    best, start, best_slice = 0, None, slice(0, 0)
    for i, v in enumerate(np.append(mask, False)):
        if v and start is None:
            start = i
        elif not v and start is not None:
            if i - start > best:
                best, best_slice = i - start, slice(start, i)
            start = None
    return best_slice


def run_trajectory(
    out_dir: str | Path, *, plant: str = "lumped", quick: bool = False, executor=None,
    controller_options: dict[str, Any] | None = None,
) -> dict[str, Any]:
    """Trace the Fig. 7 tour; draw the 3D path and write ``metrics.json``.

    Args:
        out_dir: Directory for ``trajectory.png``, ``trajectory_signals.png``, ``metrics.json``.
        plant: ``"lumped"`` or ``"rigid"``.
        quick: Accepted for a uniform interface; the tour is the same (about 4 s of compute).
        executor: Unused (one run); accepted for a uniform interface.
        controller_options: Extra ``AdmittanceController`` keywords for both runs.

    Returns:
        The metrics: ``max_penetration`` ({object: m}), ``min_tension`` [N],
        ``surface_oscillation`` ({object: m}), ``sustained_oscillation`` ({object: bool}),
        ``duration`` [s], and the report summary.
    """
    from ..environment import builtin_scene

    check_plant(plant)
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    started = time.perf_counter()
    # The tour at its own pace even when quick: at twice the speed, presses land hard enough to
    # slacken a cable with either controller (measured: least tension 0.0 N both ways).
    scale = 1.0
    path = _path(scale)
    scene = builtin_scene("box_sphere")
    from .target import custom_target, experiment_device, experiment_scene

    if custom_target():  # a lab's device or scene: explore its objects from its home pose
        from .scenarios import exploration_script

        scene = experiment_scene() or scene
        times, points = exploration_script(scene, experiment_device().home_position())
        path = [(float(t), tuple(float(v) for v in p)) for t, p in zip(times, points, strict=True)]
    duration = path[-1][0] + 0.3 * scale
    extra = dict(controller_options or {})
    runs = {name: _tour(scene, path, plant, duration, {**options, **extra})
            for name, options in (("demanding", DEMANDING_CONTROLLER),
                                  ("default", DEFAULT_CONTROLLER))}
    # The proxy (god-object) rendering beside the paper's law, with the demanding controller.
    runs["proxy"] = _tour(scene.with_rendering("proxy"), path, plant, duration,
                          DEMANDING_CONTROLLER)
    rec, rig, penetration, oscillation, sustained, depth_signals, felt = runs["demanding"]
    proxy_run = runs["proxy"]
    min_tension = float(np.nanmin(rec.tensions))
    default = runs["default"]
    stiffness = {obj.name: float(obj.stiffness) for obj in scene.objects}
    stiffness.update({f"{k} (virtual, FK depth)": v for k, v in list(stiffness.items())})
    default_min_tension = float(np.nanmin(default[0].tensions))

    fig = figure(7.0, 6.0)
    ax = fig.add_subplot(projection="3d")
    _draw_scene(ax, scene)
    ax.plot(*rec.position.T, lw=1.2, color="C3", label="platform (encoders)")
    ax.plot(*proxy_run[0].position.T, lw=0.8, color="C0", label="platform, proxy rendering")
    targets = np.array([p for _, p in path])
    ax.plot(*targets.T, "k.", ms=4, label="hand waypoints")
    ax.set_xlabel("x [m]")
    ax.set_ylabel("y [m]")
    ax.set_zlabel("z [m]")
    ax.set_title("Fig. 7: trajectory in the box-and-sphere scene")
    equal_aspect_3d(ax, np.vstack([rec.position, targets, *_scene_extent(scene)]))
    ax.legend(fontsize=8)
    fig.savefig(out / "trajectory.png", dpi=110)

    fig2 = figure(8.0, 5.0)
    a1, a2 = fig2.subplots(2, 1, sharex=True)
    for name, depth in depth_signals.items():
        a1.plot(rec.time, 1e3 * depth, label=name)
    a1.set_ylabel("penetration [mm]")
    a1.legend(fontsize=8)
    a2.plot(rec.time, rec.tensions, lw=1.0)
    a2.plot(default[0].time, np.min(default[0].tensions, axis=1), "k--", lw=0.7,
            label="least tension, default controller")
    a2.axhline(rig.spec.actuator.min_tension, color="k", ls=":", lw=0.8)
    a2.set_ylabel("cable tensions [N]")
    a2.legend(fontsize=7)
    a2.set_xlabel("time [s]")
    fig2.savefig(out / "trajectory_signals.png", dpi=110)

    stable = not any(sustained.values())
    metrics: dict[str, Any] = {
        "experiment": "trajectory",
        "title": "Trajectory (Fig. 7): free motion, a box and a sphere",
        "description": (
            "The scripted hand moves freely, presses on and slides over the box (planes and a "
            "sharp edge), then over the sphere, at the scene's default rigid contact gains. "
            "Controller: the full (inertial) feed-forward with a 50 N pretension, a demanding "
            "user's choice; the controller's defaults are run too, for comparison."
        ),
        "controller": dict(DEMANDING_CONTROLLER),
        "plant": plant,
        "quick": quick,
        "duration": duration,
        "max_penetration": penetration,
        "virtual_stiffness": stiffness,
        "felt_stiffness": felt,
        "min_tension": min_tension,
        "surface_oscillation": oscillation,
        "sustained_oscillation": sustained,
        "oscillation_cutoff_hz": _CUTOFF_HZ,
        "max_tension": float(np.nanmax(rec.tensions)),
        "default_controller": {
            "options": "feedforward='full', pretension 30 N (the defaults)",
            "min_tension": default_min_tension,
            "max_tension": float(np.nanmax(default[0].tensions)),
            "max_penetration": default[2],
            "felt_stiffness": default[6],
            "surface_oscillation": default[3],
        },
        "proxy_rendering": {
            "options": "the same controller, rendering = 'proxy' (god-object)",
            "min_tension": float(np.nanmin(proxy_run[0].tensions)),
            "max_penetration": proxy_run[2],
            "surface_oscillation": proxy_run[3],
            "sustained_oscillation": proxy_run[4],
        },
        "figures": ["trajectory.png", "trajectory_signals.png"],
        "elapsed_s": time.perf_counter() - started,
        "parameters": {
            "scene": scene.to_dict(),
            "hand_path": [[t, list(p)] for t, p in path],
            "device": spec_parameters(rig.spec),
        },
    }
    metrics["summary"] = [
        {"quantity": f"largest penetration, {name}", "value": v, "unit": "m",
         "paper": "penetration only when the actuators saturate"}
        for name, v in penetration.items()
    ] + [
        {"quantity": f"felt / virtual stiffness, {name}, {label}",
         "value": value / stiffness[name], "unit": "",
         "paper": "felt on the true handle: hand force over true depth (secant), > 1 mm deep"}
        for label, values in (("demanding", felt), ("default", default[6]))
        for name, value in values.items()
    ] + [
        {"quantity": "least cable tension", "value": min_tension, "unit": "N",
         "paper": f"kept >= tau_min / radius = {rig.spec.actuator.min_tension:g} N (eq. 23)",
         "headline": True, "met": min_tension >= 0.9 * rig.spec.actuator.min_tension},
        {"quantity": "least cable tension, default controller (full, 30 N)",
         "value": default_min_tension, "unit": "N",
         "paper": "target (issue 13): >= 0.5 t_min at all times, contact onsets included",
         "met": default_min_tension >= 0.5 * rig.spec.actuator.min_tension},
    ] + [
        {"quantity": f"surface oscillation above {_CUTOFF_HZ:g} Hz, {name}", "value": v,
         "unit": "m", "paper": "contacts sharp and convincing, without vibration"}
        for name, v in oscillation.items()
    ] + [
        {"quantity": "rigid contacts without sustained oscillation", "value": stable, "unit": "",
         "paper": "target: stable, no sustained oscillation", "met": stable, "headline": True},
        {"quantity": "rigid contacts without sustained oscillation, proxy rendering",
         "value": not any(proxy_run[4].values()), "unit": "",
         "paper": "beyond the paper: the god-object proxy",
         "met": not any(proxy_run[4].values())},
    ]
    (out / "metrics.json").write_text(json.dumps(metrics, indent=2))
    return metrics


def _scene_extent(scene) -> list[np.ndarray]:
    """Corner points of each object's bounding box [m], base frame."""
    out = []
    for obj in scene.objects:
        data = obj.to_dict()
        c = np.asarray(data["center"], dtype=float)
        if data["type"] == "sphere":
            h = np.full(3, float(data["radius"]))
        elif data["type"] == "box":
            h = 0.5 * np.asarray(data["size"], dtype=float)
        else:
            continue
        out.append(np.array([c - h, c + h]))
    return out


def _draw_scene(ax, scene) -> None:
    for obj in scene.objects:
        data = obj.to_dict()
        if data["type"] == "sphere":
            u, v = np.mgrid[0 : 2 * np.pi : 24j, 0 : np.pi : 12j]
            cx, cy, cz = data["center"]
            r = data["radius"]
            ax.plot_wireframe(cx + r * np.cos(u) * np.sin(v), cy + r * np.sin(u) * np.sin(v),
                              cz + r * np.cos(v), color="0.6", lw=0.4)
        elif data["type"] == "box":
            c = np.array(data["center"])
            h = np.array(data["size"]) / 2
            corners = np.array([[sx, sy, sz] for sx in (-1, 1) for sy in (-1, 1)
                                for sz in (-1, 1)]) * h + c
            for i in range(8):
                for j in range(i + 1, 8):
                    if np.sum(np.abs(corners[i] - corners[j]) > 1e-12) == 1:
                        ax.plot(*corners[[i, j]].T, color="0.4", lw=0.8)
