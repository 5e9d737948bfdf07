"""Section V bandwidth: tracking of a sinusoidal velocity command of increasing frequency.

Method (stepped sine). For each test frequency f, the admittance model is driven by an injected
force f_inj(t) = m_p dv/dt + c v along base x (added to the sensor reading), which makes the
model's velocity x_dot (the command fed through J to the velocity loop) a sine
v(t) = V sin(2 pi f t) of amplitude V = 0.05 m/s. After 0.15 s of settling, a least-squares sine
fit (with offset and drift) over a whole number of periods gives the amplitude and phase of the
recorded model velocity (the command) and of the true platform position x; the platform velocity
is the position's fit times j 2 pi f. The tracking gain is |platform velocity| / |command| [dB]
and the phase their difference [deg]. The -3 dB bandwidth is interpolated in log frequency.

Cases: no hand on the handle, and the impedance hand model holding it (default arm impedance,
its target fixed at the start pose); each without and with the controller's inertial feed-forward
(``feedforward="both"``: reel inertia and platform mass, the paper's future work). With the
rigid-body plant the platform's tilt is recorded too and its oscillation amplitude reported at each
frequency, to look for the rotation-induced oscillation the paper sees near 10 Hz.
"""

from __future__ import annotations

import json
import math
import time
from pathlib import Path
from typing import Any

import numpy as np

from .common import check_plant, figure, spec_parameters
from .metrics import bandwidth_3db, sine_fit
from .scenarios import build_session

__all__ = ["run_bandwidth"]

_AMPLITUDE = 0.05
_SETTLE = 0.15


def _tone(task: dict[str, Any]) -> dict[str, Any]:
    """One stepped-sine run (module level, for executors)."""
    from ..environment import builtin_scene
    from ..simulation import HandModel
    from .recording import record_closed_loop

    f = task["frequency"]
    scene = builtin_scene("free")
    m, c = scene.mass, scene.damping
    w = 2.0 * math.pi * f
    amp = _AMPLITUDE
    cycles = max(3, math.ceil(0.3 * f))
    duration = _SETTLE + cycles / f

    def force(t: float) -> tuple[float, float, float]:
        return (m * amp * w * math.cos(w * t) + c * amp * math.sin(w * t), 0.0, 0.0)

    hand = HandModel.holding() if task["hand"] else None
    options = {"feedforward": "both" if task["feedforward"] else "none"}
    rig = build_session(scene, plant=task["plant"], hand=hand, seed=0, controller_options=options)
    extra = ("platform_tilt",) if task["plant"] == "rigid" else ()
    rec = record_closed_loop(rig.device, rig.controller, duration, dt=rig.dt,
                             injected_force=force, extra=extra)
    keep = rec.time >= duration - cycles / f - 1e-9
    t = rec.time[keep]
    command = sine_fit(t, rec.model_velocity[keep, 0], f)
    position = sine_fit(t, rec.true_position[keep, 0], f)
    gain = w * position.amplitude / command.amplitude
    phase = math.degrees(position.phase + math.pi / 2 - command.phase)
    phase = (phase + 180.0) % 360.0 - 180.0
    off_axis = float(np.max(np.ptp(rec.true_position[keep][:, 1:], axis=0)))
    out = {**task, "gain_db": 20.0 * math.log10(gain), "phase_deg": phase,
           "off_axis_ptp_m": off_axis}
    if "platform_tilt" in rec.extra:
        tilt = rec.extra["platform_tilt"][keep]
        out["tilt_ptp_rad"] = float(np.nanmax(tilt) - np.nanmin(tilt))
    return out


def run_bandwidth(
    out_dir: str | Path, *, plant: str = "lumped", quick: bool = False, executor=None
) -> dict[str, Any]:
    """Measure the Bode plot of velocity tracking; write ``bode.png`` and ``metrics.json``.

    Args:
        out_dir: Output directory.
        plant: ``"lumped"`` or ``"rigid"``.
        quick: 4 frequencies instead of 12.
        executor: Executor for the runs (``None``: a local process pool on every core).

    Returns:
        The metrics: ``frequencies_hz``, ``gain_db``, ``phase_deg``, ``bandwidth_hz`` (no hand,
        no feed-forward; ``None`` if above the tested range), ``cases`` (the same per case:
        ``hand`` x ``feedforward``), ``bandwidth_gain_from_feedforward_hz`` and the summary.
    """
    from .executor import ProcessExecutor

    check_plant(plant)
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    started = time.perf_counter()
    freqs = [2.0, 8.0, 20.0, 50.0] if quick else np.geomspace(1.5, 80.0, 12).round(3).tolist()
    combos = [(False, False), (True, False), (False, True), (True, True)]
    tasks = [{"plant": plant, "hand": h, "feedforward": ff, "frequency": float(f)}
             for h, ff in combos for f in freqs]
    ex = executor if executor is not None else ProcessExecutor()
    try:
        runs = ex.map(_tone, tasks)
    finally:
        if executor is None:
            ex.close()
    cases = []
    for h, ff in combos:
        rows = [r for r in runs if r["hand"] == h and r["feedforward"] == ff]
        gains = [r["gain_db"] for r in rows]
        case = {
            "hand": h, "feedforward": ff,
            "frequencies_hz": [r["frequency"] for r in rows],
            "gain_db": gains, "phase_deg": [r["phase_deg"] for r in rows],
            "bandwidth_hz": bandwidth_3db([r["frequency"] for r in rows], gains),
            "peak_gain_db": max(gains),
            "peak_frequency_hz": rows[int(np.argmax(gains))]["frequency"],
            "off_axis_ptp_m": [r["off_axis_ptp_m"] for r in rows],
        }
        if "tilt_ptp_rad" in rows[0]:
            case["tilt_ptp_rad"] = [r["tilt_ptp_rad"] for r in rows]
        cases.append(case)
    base = cases[0]

    fig = figure(7.5, 6.0)
    ax_g, ax_p = fig.subplots(2, 1, sharex=True)
    for case in cases:
        label = (f"{'hand holding' if case['hand'] else 'no hand'}, "
                 f"{'feed-forward' if case['feedforward'] else 'no feed-forward'}")
        ax_g.semilogx(case["frequencies_hz"], case["gain_db"], "o-", ms=3, label=label)
        ax_p.semilogx(case["frequencies_hz"], case["phase_deg"], "o-", ms=3)
    ax_g.axhline(-3.0, color="k", ls=":", lw=0.8)
    ax_g.set_ylabel("tracking gain [dB]")
    ax_g.set_title(f"Velocity tracking, platform / command ({plant} plant)")
    ax_g.legend(fontsize=7)
    ax_p.set_ylabel("phase [deg]")
    ax_p.set_xlabel("frequency [Hz]")
    fig.savefig(out / "bode.png", dpi=110)

    def widen(hand: bool) -> float | None:
        a = next(c for c in cases if c["hand"] == hand and not c["feedforward"])["bandwidth_hz"]
        b = next(c for c in cases if c["hand"] == hand and c["feedforward"])["bandwidth_hz"]
        return None if a is None or b is None else b - a

    bw = base["bandwidth_hz"]
    metrics: dict[str, Any] = {
        "experiment": "bandwidth",
        "title": "Bandwidth: tracking of a sinusoidal velocity command",
        "description": (
            "Stepped sines of velocity commanded to the admittance model (along base x), no hand "
            "then the hand holding, without and with the inertial feed-forward; gain and phase "
            "from least-squares sine fits of the true platform motion against the command."
        ),
        "plant": plant,
        "quick": quick,
        "frequencies_hz": base["frequencies_hz"],
        "gain_db": base["gain_db"],
        "phase_deg": base["phase_deg"],
        "bandwidth_hz": bw,
        "bandwidth_above_range": bw is None,
        "cases": cases,
        "bandwidth_gain_from_feedforward_hz": widen(False),
        "bandwidth_gain_from_feedforward_with_hand_hz": widen(True),
        "figures": ["bode.png"],
        "elapsed_s": time.perf_counter() - started,
        "parameters": {"command_amplitude_m_s": _AMPLITUDE, "axis": "base x",
                       "settle_s": _SETTLE, "device": spec_parameters(_spec())},
    }
    summary = []
    for case in cases:
        label = (f"{'hand' if case['hand'] else 'no hand'}"
                 f"{', feed-forward' if case['feedforward'] else ''}")
        summary.append({
            "quantity": f"-3 dB bandwidth ({label})",
            "value": case["bandwidth_hz"] if case["bandwidth_hz"] is not None
            else f"> {case['frequencies_hz'][-1]:g}",
            "unit": "Hz", "paper": "well followed until 10 Hz" if not case["feedforward"]
            else "future work: feed-forward widens it",
            "headline": not case["hand"],
        })
        summary.append({"quantity": f"gain peak ({label})", "value": case["peak_gain_db"],
                        "unit": f"dB at {case['peak_frequency_hz']:g} Hz",
                        "paper": "rigid plant: rotation oscillation near 10 Hz"})
    metrics["summary"] = summary
    (out / "metrics.json").write_text(json.dumps(metrics, indent=2))
    return metrics


def _spec():
    from ..device.spec import paper_device

    return paper_device()
