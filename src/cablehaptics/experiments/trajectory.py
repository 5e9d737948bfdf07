"""Fig. 7: free motion, then a box (planes and sharp edges), then a sphere, traced by the hand.

The scene is ``builtin_scene("box_sphere")`` at its default (rigid) contact gains. The impedance
hand (default arm impedance) moves freely from the home pose, presses 2 cm into the box's top
face, slides over it and past its +x edge, presses into the side face going down, leaves, moves
freely to the sphere, presses 2 cm into it at its top and slides a quarter circle over its
surface, then leaves.

Metrics:

- ``max_penetration`` per object [m], from the true platform position and each object's signed
  distance;
- ``min_tension`` [N], the least true cable tension over the run;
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

from .common import check_plant, figure, spec_parameters
from .metrics import high_frequency_rms
from .scenarios import build_session

__all__ = ["OSCILLATION_TOLERANCE", "run_trajectory"]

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
    out_dir: str | Path, *, plant: str = "lumped", quick: bool = False, executor=None
) -> dict[str, Any]:
    """Trace the Fig. 7 tour; draw the 3D path and write ``metrics.json``.

    Args:
        out_dir: Directory for ``trajectory.png``, ``trajectory_signals.png``, ``metrics.json``.
        plant: ``"lumped"`` or ``"rigid"``.
        quick: The same tour at 0.5 times the duration (faster hand).
        executor: Unused (one run); accepted for a uniform interface.

    Returns:
        The metrics: ``max_penetration`` ({object: m}), ``min_tension`` [N],
        ``surface_oscillation`` ({object: m}), ``sustained_oscillation`` ({object: bool}),
        ``duration`` [s], and the report summary.
    """
    from ..environment import builtin_scene
    from ..simulation import HandModel
    from .recording import record_closed_loop

    check_plant(plant)
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    started = time.perf_counter()
    scale = 0.5 if quick else 1.0
    path = _path(scale)
    scene = builtin_scene("box_sphere")
    hand = HandModel.following(path)
    rig = build_session(scene, plant=plant, hand=hand, start_position=path[0][1], seed=0)
    duration = path[-1][0] + 0.3 * scale
    rec = record_closed_loop(rig.device, rig.controller, duration, dt=rig.dt)
    truth = rec.true_position
    penetration: dict[str, float] = {}
    oscillation: dict[str, float] = {}
    sustained: dict[str, bool] = {}
    depth_signals = {}
    for obj in scene.objects:
        g = np.array([obj.contact_floats(*p)[0] for p in truth])
        depth = np.maximum(0.0, -g)
        depth_signals[obj.name] = depth
        penetration[obj.name] = float(depth.max())
        run = _longest_run(depth > 0.0)
        samples = depth[run]
        if samples.size >= 64:
            oscillation[obj.name] = high_frequency_rms(samples, rec.dt, _CUTOFF_HZ)
        else:
            oscillation[obj.name] = 0.0
        sustained[obj.name] = oscillation[obj.name] > OSCILLATION_TOLERANCE
    min_tension = float(np.nanmin(rec.tensions))

    fig = figure(7.0, 6.0)
    ax = fig.add_subplot(projection="3d")
    _draw_scene(ax, scene)
    ax.plot(*rec.position.T, lw=1.2, color="C3", label="platform (encoders)")
    targets = np.array([p for _, p in path])
    ax.plot(*targets.T, "k.", ms=4, label="hand waypoints")
    ax.set_xlabel("x [m]")
    ax.set_ylabel("y [m]")
    ax.set_zlabel("z [m]")
    ax.set_title("Fig. 7: trajectory in the box-and-sphere scene")
    ax.legend(fontsize=8)
    fig.savefig(out / "trajectory.png", dpi=110)

    fig2 = figure(8.0, 5.0)
    a1, a2 = fig2.subplots(2, 1, sharex=True)
    for name, depth in depth_signals.items():
        a1.plot(rec.time, 1e3 * depth, label=name)
    a1.set_ylabel("penetration [mm]")
    a1.legend(fontsize=8)
    a2.plot(rec.time, rec.tensions)
    a2.axhline(rig.spec.actuator.min_tension, color="k", ls=":", lw=0.8)
    a2.set_ylabel("cable tensions [N]")
    a2.set_xlabel("time [s]")
    fig2.savefig(out / "trajectory_signals.png", dpi=110)

    stable = not any(sustained.values())
    metrics: dict[str, Any] = {
        "experiment": "trajectory",
        "title": "Trajectory (Fig. 7): free motion, a box and a sphere",
        "description": (
            "The scripted hand moves freely, presses on and slides over the box (planes and a "
            "sharp edge), then over the sphere, at the scene's default rigid contact gains."
        ),
        "plant": plant,
        "quick": quick,
        "duration": duration,
        "max_penetration": penetration,
        "min_tension": min_tension,
        "surface_oscillation": oscillation,
        "sustained_oscillation": sustained,
        "oscillation_cutoff_hz": _CUTOFF_HZ,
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
        {"quantity": "least cable tension", "value": min_tension, "unit": "N",
         "paper": f"kept >= tau_min / radius = {rig.spec.actuator.min_tension:g} N (eq. 23)"},
    ] + [
        {"quantity": f"surface oscillation above {_CUTOFF_HZ:g} Hz, {name}", "value": v,
         "unit": "m", "paper": "contacts sharp and convincing, without vibration"}
        for name, v in oscillation.items()
    ] + [
        {"quantity": "rigid contacts without sustained oscillation", "value": stable, "unit": "",
         "paper": "target: stable, no sustained oscillation", "met": stable, "headline": True},
    ]
    (out / "metrics.json").write_text(json.dumps(metrics, indent=2))
    return metrics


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
