"""Fig. 6: sliding around a sharp edge with the nearest-face normal and the weighted normal.

The scene is ``builtin_scene("corner")``: a box whose top edge runs along y at x = 0.43 m,
z = 0.80 m. The platform starts just above the top face; the impedance hand (default arm
impedance) presses 2 cm into the top face, slides in +x past the edge, then presses 2 cm into the
side face (x = 0.43 m, outward normal +x) while going down: a path around the corner from left to
right. It is run with the nearest-face normal (Fig. 6(a), ``edge_exponent=None``) and with the
inverse-distance-weighted normal of eqs. (27)-(28) for several exponents p (Fig. 6(b)).

Metrics, per case:

- ``max_direction_jump_deg``: the largest change of direction of the contact force f_c between
  two consecutive control steps [deg per step]; the nearest-face normal flips by up to 90 degrees
  where the two faces are equally near.
- The push away from the vertical face that Fig. 6(a) shows, measured on the component of f_c
  along +x (the top face's tangent toward the outside of the vertical face, whose outward normal it
  is) while rounding the corner (in contact, within 1 cm of the edge along x and z):
  ``sideways_impulse_ns``, its time integral [N s]; ``sideways_push_onset_n_per_step``, its largest
  rise in one control step [N/step], the suddenness a user feels as a push; ``sideways_push_n``,
  its peak [N]; ``corner_time_s``, the time spent rounding the corner.

What they show. At the corner scene's rigid K_c = 2e4 N/m the platform sinks about 1 mm into the
top face, so the band where the vertical face is the nearer one is 1 mm wide: the nearest-face
normal turns f_c fully sideways, in one step, over that band only. The weighted normal tilts f_c
gradually over a band a few penetration depths wide, the wider the lower p, so its impulse is not
smaller (p = 1 gives the most); what sets the Fig. 6(a) artefact apart is the suddenness: the
largest one-step rise of the sideways force (4.5 N for the nearest face, 1.9 N for p = 2) and the
direction jump (90 against 49 degrees), which approach the nearest-face values as p grows (the
weighting tends to the nearest face as p goes to infinity). The impulse: 0.0045 N s for the
nearest face (one step of 4.5 N before the platform leaves the top face), 0.036, 0.008, 0.005 and
0.005 N s for p = 1, 2, 4 and 8.
"""

from __future__ import annotations

import json
import time
from pathlib import Path
from typing import Any

import numpy as np

from .common import check_plant, figure
from .metrics import force_direction_jumps
from .scenarios import build_session

__all__ = ["EDGE_EXPONENTS", "run_edges"]

#: The cases: None is the nearest-face normal, numbers are p of eq. (27).
EDGE_EXPONENTS: tuple[float | None, ...] = (None, 1.0, 2.0, 4.0, 8.0)

_EDGE_X = 0.43
_TOP_Z = 0.80
#: Half width of the corner region, along x and z [m].
_CORNER = 0.01
_Y = 0.88


def _path(scale: float) -> list[tuple[float, tuple[float, float, float]]]:
    """Hand target waypoints (t [s], position [m]) around the edge; ``scale`` stretches time."""
    pts = [
        (0.0, (0.30, _Y, 0.81)),
        (0.3, (0.30, _Y, 0.78)),
        (1.1, (0.45, _Y, 0.78)),
        (1.6, (0.41, _Y, 0.66)),
    ]
    return [(t * scale, p) for t, p in pts]


def _edge_case(task: dict[str, Any]) -> dict[str, Any]:
    """One run around the edge (module level, for executors)."""
    from ..environment import builtin_scene
    from ..simulation import HandModel
    from .recording import record_closed_loop

    scene = builtin_scene("corner").with_edge_exponent(task["edge_exponent"])
    rendering = task.get("rendering", "penalty")
    scene = scene.with_rendering(rendering)  # the proxy ignores the normal rule
    path = _path(task["scale"])
    hand = HandModel.following(path)
    start = path[0][1]
    rig = build_session(scene, plant=task["plant"], hand=hand, start_position=start, seed=0,
                        controller_options=task.get("controller_options"))
    duration = path[-1][0] + 0.2 * task["scale"]
    rec = record_closed_loop(rig.device, rig.controller, duration, dt=rig.dt)
    jumps = force_direction_jumps(rec.contact_force)
    # Rounding the corner: in contact within _CORNER of the edge along both x and z.
    x, z = rec.position[:, 0], rec.position[:, 2]
    corner = rec.in_contact & (x > _EDGE_X - _CORNER) & (z > _TOP_Z - _CORNER)
    # The push away from the vertical face: f_c along +x, the top face's tangent toward the
    # outside of the vertical face (its outward normal).
    push = np.where(corner, np.maximum(rec.contact_force[:, 0], 0.0), 0.0)
    onset = np.diff(push)[corner[1:] & corner[:-1]]
    # The older measure: over the top face's layer (x < edge, within 1 cm below its plane).
    over_top = (x < _EDGE_X) & (z > _TOP_Z - 0.01) & rec.in_contact
    layer = np.where(over_top, rec.contact_force[:, 0], 0.0)
    return {
        "edge_exponent": task["edge_exponent"],
        "rendering": rendering,
        "max_direction_jump_deg": float(jumps.max()) if jumps.size else 0.0,
        "sideways_impulse_ns": float(np.sum(push) * rec.dt),
        "sideways_push_onset_n_per_step": float(max(0.0, onset.max())) if onset.size else 0.0,
        "sideways_push_n": float(push.max()),
        "corner_time_s": float(np.sum(corner) * rec.dt),
        "top_layer_sideways_push_n": float(max(0.0, layer.max())),
        "max_penetration_m": float(rec.penetration.max()),
        "path_xz": np.round(rec.position[::5][:, [0, 2]], 5).tolist(),
        "force_xz": np.round(rec.contact_force[::5][:, [0, 2]], 4).tolist(),
        "time": np.round(rec.time[::5], 4).tolist(),
        "jumps": np.round(jumps[::5], 3).tolist(),
    }


def run_edges(
    out_dir: str | Path, *, plant: str = "lumped", quick: bool = False, executor=None,
    controller_options: dict[str, Any] | None = None,
) -> dict[str, Any]:
    """Slide around the edge for each normal; draw Fig. 6 and write ``metrics.json``.

    Args:
        out_dir: Directory for ``edges.png`` and ``metrics.json``.
        plant: ``"lumped"`` or ``"rigid"``.
        quick: Nearest-face and p = 2 only, at 0.6 times the duration.
        executor: Executor for the cases (``None``: a local process pool).
        controller_options: Extra ``AdmittanceController`` keywords for every case.

    Returns:
        The metrics: ``cases`` (one dict per normal: ``edge_exponent`` (None = nearest face),
        ``max_direction_jump_deg``, ``sideways_impulse_ns``, ``sideways_push_onset_n_per_step``,
        ``sideways_push_n``, ``corner_time_s``, ``top_layer_sideways_push_n`` (the earlier
        measure), ``max_penetration_m``) and the report summary.
    """
    from .executor import ProcessExecutor

    check_plant(plant)
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    started = time.perf_counter()
    exponents = (None, 2.0) if quick else EDGE_EXPONENTS
    scale = 0.6 if quick else 1.0
    tasks = [{"plant": plant, "edge_exponent": p, "scale": scale,
              "controller_options": controller_options} for p in exponents]
    # The proxy (god-object) beside the paper's law, on the same path.
    tasks.append({"plant": plant, "edge_exponent": None, "scale": scale, "rendering": "proxy",
                  "controller_options": controller_options})
    ex = executor if executor is not None else ProcessExecutor()
    try:
        results = ex.map(_edge_case, tasks)
    finally:
        if executor is None:
            ex.close()

    fig = figure(11.0, 4.5)
    ax_path, ax_jump = fig.subplots(1, 2)
    ax_path.add_patch(_box_patch())
    for r in results:
        xz = np.array(r["path_xz"])
        label = _label(r["edge_exponent"], r["rendering"])
        ax_path.plot(xz[:, 0], xz[:, 1], lw=1.2, label=label)
        ax_jump.plot(r["time"], r["jumps"], lw=1, label=label)
    ax_path.set_xlim(0.28, 0.48)
    ax_path.set_ylim(0.64, 0.83)
    ax_path.set_aspect("equal")
    ax_path.set_xlabel("x [m]")
    ax_path.set_ylabel("z [m]")
    ax_path.set_title("Fig. 6: paths around the edge (encoders)")
    ax_path.legend(fontsize=7)
    ax_jump.set_xlabel("time [s]")
    ax_jump.set_ylabel("contact force direction change [deg / step]")
    ax_jump.set_title("direction jumps of f_c")
    ax_jump.legend(fontsize=7)
    fig.savefig(out / "edges.png", dpi=110)

    cases = [{k: v for k, v in r.items() if k not in ("path_xz", "force_xz", "time", "jumps")}
             for r in results]
    nearest = next(
        c for c in cases if c["edge_exponent"] is None and c["rendering"] == "penalty"
    )
    weighted = [c for c in cases if c["edge_exponent"] is not None]
    proxy = next(c for c in cases if c["rendering"] == "proxy")
    best = min(weighted, key=lambda c: c["max_direction_jump_deg"])
    metrics: dict[str, Any] = {
        "experiment": "edges",
        "title": "Sharp edges (Fig. 6): nearest-face normal against the weighted normal",
        "description": (
            "The hand slides over the top face of a box, past its edge and down its side face. "
            "With the nearest-face normal the contact force turns by up to 90 degrees at once "
            "under the edge; the weighted normal of eqs. (27)-(28) turns it smoothly."
        ),
        "plant": plant,
        "quick": quick,
        "cases": cases,
        "figures": ["edges.png"],
        "elapsed_s": time.perf_counter() - started,
        "parameters": {
            "scene": _scene_dict(),
            "hand_path": [[t, list(p)] for t, p in _path(scale)],
            "hand": "impedance hand, default arm impedance",
        },
    }
    metrics["summary"] = [
        {"quantity": "largest force-direction jump, nearest-face normal",
         "value": nearest["max_direction_jump_deg"], "unit": "deg/step",
         "paper": "Fig. 6(a): f_c rotates instantaneously by 90 deg", "headline": True},
        {"quantity": f"largest force-direction jump, weighted normal p = {best['edge_exponent']:g}",
         "value": best["max_direction_jump_deg"], "unit": "deg/step",
         "paper": "Fig. 6(b): smooth, matches what a user expects", "headline": True,
         "met": best["max_direction_jump_deg"] < nearest["max_direction_jump_deg"]},
        {"quantity": "largest force-direction jump, proxy (god-object) rendering",
         "value": proxy["max_direction_jump_deg"], "unit": "deg/step",
         "paper": "beyond the paper: target <= 2 deg/step", "headline": True,
         "met": proxy["max_direction_jump_deg"] <= 2.0},
    ] + [
        {"quantity": "sideways impulse rounding the corner, "
                     f"{_label(c['edge_exponent'], c['rendering'])}",
         "value": c["sideways_impulse_ns"], "unit": "N s",
         "paper": "artificial push away from the vertical face"
         if c["edge_exponent"] is None and c["rendering"] == "penalty" else ""}
        for c in cases
    ] + [
        {"quantity": f"sideways push onset, {_label(c['edge_exponent'], c['rendering'])}",
         "value": c["sideways_push_onset_n_per_step"], "unit": "N/step",
         "paper": "f_c suddenly changes direction"
         if c["edge_exponent"] is None and c["rendering"] == "penalty" else ""}
        for c in cases
    ]
    (out / "metrics.json").write_text(json.dumps(metrics, indent=2))
    return metrics


def _label(p: float | None, rendering: str = "penalty") -> str:
    if rendering == "proxy":
        return "proxy (god-object)"
    return "nearest-face normal" if p is None else f"weighted normal, p = {p:g}"


def _scene_dict() -> dict[str, Any]:
    from ..environment import builtin_scene

    return builtin_scene("corner").to_dict()


def _box_patch():
    from matplotlib.patches import Rectangle

    box = _scene_dict()["objects"][0]
    cx, _, cz = box["center"]
    sx, _, sz = box["size"]
    return Rectangle((cx - sx / 2, cz - sz / 2), sx, sz, color="0.85", zorder=0)

