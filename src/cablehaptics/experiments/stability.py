"""Z-width map (beyond the paper): which wall stiffness and damping render stably at 1 kHz.

The sweep. For every wall stiffness K_c [N/m], wall damping c_w [N s/m] and virtual mass m_p
[kg] of the grid, an automated hand (the impedance hand model, following a scripted target) rests
on the handle at the home pose, then strikes a horizontal virtual wall (a penalty
:class:`~cablehaptics.environment.Plane` 2 cm below) at about 0.25 m/s and keeps pressing on it,
its target 3 cm inside the wall. Each run is independent, so the sweep goes through an
:class:`~cablehaptics.experiments.executor.Executor`: a local process pool (every core) or a Dask
cluster.

The classification. A run is **unstable** if any of these holds:

- it diverges: the simulation or the controller fails, the platform goes through the wall by more
  than 5 cm, or it leaves the region around the wall;
- the **passivity observer** finds the device generating energy: the energy that flowed into the
  device over its port, E(t) = int_0^t f_h . v dt (true hand force f_h on the handle, true handle
  velocity v; E = 0 at rest at the start), counted from the first contact t_c,
  E_w(t) = E(t) - E(t_c), goes below -(``energy_tolerance`` + m_p |x_dot(t_c)|^2 / 2) [J]. A
  passive wall can only give back the energy it received, plus the virtual kinetic energy the
  model held when it touched. (The free-space part before t_c is reported, not judged.);
- a **limit cycle** is found: while pressing on the wall, the penetration keeps oscillating (the
  part of it above 5 Hz has an RMS above ``oscillation_tolerance`` [m] in the last window, and has
  not decayed below 70 % of the window before).

The reference line. Colgate and Schenkel ("Passivity of a class of sampled-data systems:
application to haptic interfaces", J. Robot. Syst. 14(1), 1997) showed that a virtual wall
rendered by an *impedance* device sampled at period T is passive only if b > K T / 2 + |B|, where b
is the device's physical damping; with the few N s/m of physical damping a device has, that limits
a penalty wall at T = 1 ms to a few kN/m. The map draws K = 2 c_w / T, the same bound with the
wall damping c_w in place of b, for reference: an admittance device renders c_w in its model,
integrated exactly, so it is not bound by the device's physical damping.
"""

from __future__ import annotations

import json
import math
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from ..errors import CableHapticsError
from .common import check_plant, figure
from .metrics import limit_cycle_amplitude, port_energy
from .scenarios import build_session

__all__ = ["StabilityRun", "classify_run", "run_stability", "stability_grid"]

#: Wall offset below the start pose [m], hand target depth inside the wall [m].
_WALL_GAP = 0.02
_TARGET_DEPTH = 0.03
_DIVERGED_DEPTH = 0.05


@dataclass(frozen=True)
class StabilityRun:
    """One cell of the Z-width map.

    Attributes:
        stiffness: Wall stiffness K_c [N/m].
        damping: Wall damping c_w [N s/m].
        mass: Virtual mass m_p [kg].
        stable: Whether the run passed every test.
        reason: ``"stable"``, ``"diverged"``, ``"active"`` (passivity observer) or
            ``"limit cycle"``.
        min_energy: Least wall energy E_w(t) = E(t) - E(t_c) after the first contact t_c [J] (0
            if the device never gave energy back).
        min_energy_free: Least port energy E(t) before the contact [J] (free-space rendering).
        energy_allowance: Virtual kinetic energy held at contact, which may come back [J].
        oscillation_rms: RMS of the penetration above 5 Hz in the last window [m].
        oscillation_previous_rms: The same in the window before [m].
        max_penetration: Deepest penetration [m].
        final_penetration: Mean penetration over the last window [m].
        felt_stiffness: Stiffness felt on the true handle in the press test of
            :mod:`.transparency` with the same K_c, c_w and m_p [N/m] (NaN if it failed).
        felt_ratio: felt_stiffness / K_c.
        felt_stable: Whether the press test was stable (bounded, passive, still).
        transparent: ``stable`` and ``felt_stable`` and felt_ratio >= 0.9.
    """

    stiffness: float
    damping: float
    mass: float
    stable: bool
    reason: str
    min_energy: float
    min_energy_free: float
    energy_allowance: float
    oscillation_rms: float
    oscillation_previous_rms: float
    max_penetration: float
    final_penetration: float
    felt_stiffness: float = math.nan
    felt_ratio: float = math.nan
    felt_stable: bool = False
    transparent: bool = False


#: Least felt / virtual stiffness counted as "felt as stiff as asked".
FELT_RATIO = 0.9


def stability_grid(quick: bool) -> dict[str, list[float]]:
    """The default sweep: K_c [N/m], c_w [N s/m] and m_p [kg] values."""
    if quick:
        return {"stiffness": [1.0e4, 2.0e5], "damping": [0.0, 100.0], "mass": [0.5]}
    return {
        "stiffness": [5.0e3, 1.0e4, 2.0e4, 5.0e4, 1.0e5, 2.0e5, 5.0e5],
        "damping": [0.0, 20.0, 50.0, 100.0, 200.0],
        "mass": [0.5, 2.0],
    }


def classify_run(
    timepts: np.ndarray,
    penetration: np.ndarray,
    hand_force: np.ndarray,
    velocity: np.ndarray,
    dt: float,
    *,
    window: float,
    energy_tolerance: float,
    oscillation_tolerance: float,
    contact_index: int = 0,
    allowance: float = 0.0,
) -> dict[str, Any]:
    """Classify one recorded wall strike (see the module docstring for the tests).

    Args:
        timepts: Sample times [s], shape (n,).
        penetration: Penetration into the wall (>= 0) [m], shape (n,).
        hand_force: True force of the hand on the handle, base frame [N], shape (n, 3).
        velocity: True handle velocity, base frame [m/s], shape (n, 3).
        dt: Sample period [s].
        window: Length of the limit-cycle comparison windows at the end [s].
        energy_tolerance: Largest negative port energy still counted passive [J].
        oscillation_tolerance: Largest sustained oscillation RMS counted stable [m].
        contact_index: First sample in contact with the wall; the passivity observer of the
            wall counts the energy from there, E_w(t) = E(t) - E(t_c).
        allowance: Energy the device may give back after contact without being active [J]: the
            virtual kinetic energy m_p |x_dot|^2 / 2 it held when the contact began.

    Returns:
        ``stable``, ``reason``, ``min_energy``, ``oscillation_rms``, ``oscillation_previous_rms``,
        ``max_penetration`` and ``final_penetration``.
    """
    energy = port_energy(timepts, hand_force, velocity)
    wall_energy = energy[contact_index:] - energy[contact_index]
    last, previous = limit_cycle_amplitude(penetration, dt, window=window)
    k = max(1, round(window / dt))
    result = {
        "min_energy": float(min(0.0, wall_energy.min())),
        "min_energy_free": float(min(0.0, energy[: contact_index + 1].min())),
        "energy_allowance": float(allowance),
        "oscillation_rms": last,
        "oscillation_previous_rms": previous,
        "max_penetration": float(penetration.max()),
        "final_penetration": float(penetration[-k:].mean()),
    }
    if result["max_penetration"] > _DIVERGED_DEPTH:
        reason = "diverged"
    elif result["min_energy"] < -(energy_tolerance + allowance):
        reason = "active"
    elif last > oscillation_tolerance and last >= 0.7 * previous:
        reason = "limit cycle"
    else:
        reason = "stable"
    result["stable"] = reason == "stable"
    result["reason"] = reason
    return result


def _strike(task: dict[str, Any], spec: Any = None) -> dict[str, Any]:
    """One wall strike; a module-level function so that executors can ship it to workers.
    ``spec``: the paper's device, when the caller has it already (a batch)."""
    from ..environment import Plane, Scene
    from ..simulation import HandModel

    plant, k, cw, m = task["plant"], task["stiffness"], task["damping"], task["mass"]
    duration, window = task["duration"], task["window"]
    if spec is None:
        from .target import experiment_device

        spec = experiment_device()
    start = spec.home_position()
    wall_z = float(start[2]) - _WALL_GAP
    wall = Plane((0.0, 0.0, wall_z), (0.0, 0.0, 1.0), stiffness=k, damping=cw, name="wall")
    scene = Scene([wall], mass=m, damping=task["model_damping"], name="wall")
    depth = _WALL_GAP + _TARGET_DEPTH
    hand = HandModel.following(
        [(0.0, (0.0, 0.0, 0.0)), (0.1, (0.0, 0.0, 0.0)), (0.4, (0.0, 0.0, -depth))],
        relative=True,
    )
    base = {"stiffness": k, "damping": cw, "mass": m}
    diverged = {
        **base, "stable": False, "reason": "diverged", "min_energy": math.nan,
        "felt_stiffness": math.nan, "felt_ratio": math.nan, "felt_stable": False,
        "transparent": False,
        "min_energy_free": math.nan, "energy_allowance": math.nan,
        "oscillation_rms": math.nan, "oscillation_previous_rms": math.nan,
        "max_penetration": math.nan, "final_penetration": math.nan,
    }
    try:
        rig = build_session(scene, device=spec, plant=plant, hand=hand, start_position=start,
                            seed=task["seed"], controller_options=task.get("controller_options"),
                            supervised=False)  # a strike records without one
        from .recording import record_closed_loop

        def stop(t: np.ndarray, position: np.ndarray, penetration: np.ndarray) -> np.ndarray:
            far = np.abs(position[:, 2] - wall_z) > 0.3
            return (penetration > 2 * _DIVERGED_DEPTH) | far  # type: ignore[no-any-return]

        rec = record_closed_loop(rig.device, rig.controller, duration, dt=rig.dt,
                                 stop_rows=stop, fused=task.get("fused"))
    except (CableHapticsError, FloatingPointError, OverflowError, ValueError):
        return diverged
    if len(rec) < round(duration / rec.dt) or not np.all(np.isfinite(rec.true_position)):
        return diverged
    pen = np.maximum(0.0, wall_z - rec.true_position[:, 2])
    touching = np.nonzero(rec.in_contact)[0]
    contact = int(touching[0]) if touching.size else len(rec) - 1
    v_c = rec.model_velocity[contact]
    verdict = classify_run(
        rec.time, pen, rec.hand_force, rec.true_velocity, rec.dt, window=window,
        energy_tolerance=task["energy_tolerance"],
        oscillation_tolerance=task["oscillation_tolerance"],
        contact_index=contact, allowance=0.5 * m * float(v_c @ v_c),
    )
    from .transparency import measure_felt_stiffness

    press = measure_felt_stiffness(
        k, damping=cw, mass=m, plant=plant, controller_options=task.get("controller_options"),
        seed=task["seed"],
    )
    felt = {
        "felt_stiffness": press.felt, "felt_ratio": press.ratio, "felt_stable": press.stable,
        "transparent": bool(verdict["stable"] and press.stable and press.ratio >= FELT_RATIO),
    }
    # its fields are scalars: a shallow copy of its dict is asdict's (without the deep copy)
    return dict(vars(StabilityRun(**base, **verdict, **felt)))


def _strike_batch(tasks: list[dict[str, Any]]) -> list[dict[str, Any]]:
    """Many wall strikes in one worker (benchmarks)."""
    return [_strike(task) for task in tasks]


def run_stability(
    out_dir: str | Path,
    *,
    plant: str = "lumped",
    quick: bool = False,
    executor=None,
    grid: dict[str, list[float]] | None = None,
    energy_tolerance: float = 0.01,
    oscillation_tolerance: float = 2.0e-5,
    model_damping: float = 4.0,
    fused: bool | None = None,
    controller_options: dict[str, Any] | None = None,
) -> dict[str, Any]:
    """Sweep the Z-width map, classify every run, draw the map; write ``metrics.json``.

    Args:
        out_dir: Directory for ``zwidth.png`` and ``metrics.json``.
        plant: ``"lumped"`` or ``"rigid"``.
        quick: A 2 x 2 grid of 0.8 s runs instead of 7 x 5 x 2 runs of 1.5 s.
        executor: An :class:`~cablehaptics.experiments.executor.Executor` (``None``: a local
            process pool on every core).
        grid: ``{"stiffness": [...], "damping": [...], "mass": [...]}`` to override the sweep.
        energy_tolerance: Passivity observer tolerance [J].
        oscillation_tolerance: Limit-cycle RMS threshold [m] (about 2.6 encoder counts).
        model_damping: Free-space damping c of the admittance model [N s/m].
        fused: The runs' simulation path (``record_closed_loop``'s ``fused``): ``None`` the
            fused path (the default), ``False`` period by period (the reference, benchmarks).
        controller_options: Extra ``AdmittanceController`` keywords for every run.

    Every cell also runs the press test of :mod:`.transparency` (the felt stiffness on the true
    handle); the headline is the largest wall both stable and felt within 10 % of K_c.

    Returns:
        The metrics: ``runs`` (every cell), ``max_stable_stiffness`` per mass and damping
        (``{mass: {damping: K}}``, the largest K_c stable together with every smaller one on the
        grid, 0 if none), ``max_stable_stiffness_overall`` [N/m], the same for the walls also
        felt as asked (``max_transparent_stiffness``, ``max_transparent_stiffness_overall``), and
        the report summary.
    """
    from .executor import ProcessExecutor

    check_plant(plant)
    g = stability_grid(quick) if grid is None else grid
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    started = time.perf_counter()
    duration, window = (0.8, 0.15) if quick else (1.5, 0.25)
    tasks = [
        {
            "plant": plant, "stiffness": float(k), "damping": float(c), "mass": float(m),
            "duration": duration, "window": window, "seed": 0, "model_damping": model_damping,
            "energy_tolerance": energy_tolerance, "oscillation_tolerance": oscillation_tolerance,
            "fused": fused,
            "controller_options": controller_options,
        }
        for m in g["mass"] for c in g["damping"] for k in g["stiffness"]
    ]
    ex = executor if executor is not None else ProcessExecutor()
    try:
        runs = ex.map_batched(_strike, tasks)
    finally:
        if executor is None:
            ex.close()
    table = _largest(runs, g, "stable")
    felt_table = _largest(runs, g, "transparent")
    overall = max((v for row in table.values() for v in row.values()), default=0.0)
    felt_overall = max((v for row in felt_table.values() for v in row.values()), default=0.0)
    dt = 1e-3
    _draw_map(out / "zwidth.png", runs, g, dt, plant)
    metrics: dict[str, Any] = {
        "experiment": "stability",
        "title": "Z-width map (beyond the paper): stable wall stiffness and damping at 1 kHz",
        "description": (
            "An automated hand strikes a virtual wall and presses on it, for every wall "
            "stiffness K_c, wall damping c_w and virtual mass m_p of the grid. A run is stable if "
            "it does not diverge, the passivity observer (energy into the device over its port) "
            "never goes negative beyond the tolerance, and no limit cycle persists."
        ),
        "plant": plant,
        "quick": quick,
        "control_rate_hz": 1.0 / dt,
        "grid": g,
        "runs": runs,
        "max_stable_stiffness": table,
        "max_stable_stiffness_overall": overall,
        "max_transparent_stiffness": felt_table,
        "max_transparent_stiffness_overall": felt_overall,
        "executor": getattr(ex, "name", type(ex).__name__),
        "figures": ["zwidth.png"],
        "elapsed_s": time.perf_counter() - started,
        "parameters": {
            "wall": f"horizontal plane {_WALL_GAP} m below the home pose, normal +z",
            "hand": f"impedance hand (defaults), target {_WALL_GAP + _TARGET_DEPTH} m down "
                    "from t = 0.1 s to 0.4 s, then held",
            "duration_s": duration,
            "limit_cycle_window_s": window,
            "energy_tolerance_j": energy_tolerance,
            "oscillation_tolerance_m": oscillation_tolerance,
            "model_damping": model_damping,
        },
        "notes": [
            "Colgate-Schenkel line: K = 2 c_w / T with T = 1 ms, the passivity bound b > K T / 2 "
            "of a sampled impedance wall with c_w in place of the physical damping b.",
        ],
    }
    metrics["summary"] = [
        {"quantity": "largest wall stable and felt as stiff as asked (within 10 %) at 1 kHz",
         "value": felt_overall, "unit": "N/m",
         "paper": "target >= 50 kN/m (best admittance devices), felt on the true handle",
         "met": felt_overall >= 5.0e4, "headline": True},
        {"quantity": "largest stable wall stiffness at 1 kHz (virtual, not felt)", "value": overall,
         "unit": "N/m", "paper": "impedance penalty wall at 1 kHz: a few kN/m"},
    ] + [
        {"quantity": f"felt / virtual stiffness at K_c = {k:g} N/m (best stable cell)",
         "value": v, "unit": "", "paper": "issue 13: >= 0.9 up to 100 kN/m, >= 0.8 at 200 kN/m"}
        for k, v in _best_ratio(runs).items()
    ] + [
        {"quantity": f"largest stable K_c, m_p = {m} kg, c_w = {c} N s/m", "value": v,
         "unit": "N/m", "paper": ""}
        for m, row in table.items() for c, v in row.items()
    ]
    (out / "metrics.json").write_text(json.dumps(metrics, indent=2))
    return metrics


def _largest(runs: list[dict[str, Any]], g: dict[str, list[float]],
             key: str) -> dict[str, dict[str, float]]:
    """Per mass and damping, the largest K_c for which ``key`` holds together with every smaller
    K_c of the grid (0 if none) [N/m]."""
    table: dict[str, dict[str, float]] = {}
    for m in g["mass"]:
        row: dict[str, float] = {}
        for c in g["damping"]:
            cells = sorted(
                (r for r in runs if r["mass"] == m and r["damping"] == c),
                key=lambda r: r["stiffness"],
            )
            best = 0.0
            for r in cells:
                if not r[key]:
                    break
                best = r["stiffness"]
            row[f"{c:g}"] = best
        table[f"{m:g}"] = row
    return table


def _best_ratio(runs: list[dict[str, Any]]) -> dict[float, float]:
    """Per K_c, the best felt / virtual ratio over the cells stable in both tests (NaN if none)."""
    best: dict[float, float] = {}
    for r in sorted(runs, key=lambda r: r["stiffness"]):
        ok = r["stable"] and r["felt_stable"] and math.isfinite(r["felt_ratio"])
        prev = best.get(r["stiffness"], math.nan)
        if ok and not prev >= r["felt_ratio"]:
            best[r["stiffness"]] = float(r["felt_ratio"])
        else:
            best.setdefault(r["stiffness"], prev)
    return best


def _draw_map(path: Path, runs: list[dict[str, Any]], g: dict[str, list[float]], dt: float,
              plant: str) -> None:
    masses = list(g["mass"])
    fig = figure(5.0 * len(masses), 4.2)
    axes = fig.subplots(1, len(masses), squeeze=False)[0]
    markers = {"stable": ("o", "tab:green"), "limit cycle": ("s", "tab:orange"),
               "active": ("^", "tab:red"), "diverged": ("x", "k")}
    c_values = np.array(sorted(g["damping"]), dtype=float)
    c_line = np.linspace(0.0, max(c_values.max(), 1.0), 50)
    for ax, m in zip(axes, masses, strict=True):
        for reason, (marker, color) in markers.items():
            pts = [(r["damping"], r["stiffness"]) for r in runs
                   if r["mass"] == m and r["reason"] == reason]
            if pts:
                cs, ks = zip(*pts, strict=True)
                ax.scatter(cs, ks, marker=marker, color=color, label=reason, s=40)
        ax.plot(c_line, np.maximum(2.0 * c_line / dt, 1.0), "--", color="0.4",
                label="Colgate-Schenkel K = 2 c_w / T")
        ax.axhline(5.0e4, color="tab:blue", lw=0.8, ls=":", label="50 kN/m target")
        ax.set_yscale("log")
        ks = [r["stiffness"] for r in runs]
        ax.set_ylim(min(ks) / 2, max(ks) * 2)
        ax.set_xlabel("wall damping c_w [N s/m]")
        ax.set_ylabel("wall stiffness K_c [N/m]")
        ax.set_title(f"m_p = {m:g} kg ({plant}, 1 kHz)")
        ax.legend(fontsize=7, loc="lower right")
    fig.savefig(path, dpi=110)
