"""Section V bandwidth: tracking of a sinusoidal velocity command of increasing frequency.

Method (stepped sine). The paper: "a sinusoidal velocity command of increasing frequency, without
any human intervention. The input command was well followed until 10 Hz". The command is the
velocity loop's input (Fig. 5): for each test frequency f the loop of
:class:`~.velocity_command.VelocityCommandLoop` (the controller's own gains, limits, feed-forward
and kinematics, its admittance model bypassed) tracks v(t) = V sin(2 pi f t) along base x,
V = 0.05 m/s. After 0.15 s of settling, a least-squares sine fit (with offset and drift) over a
whole number of periods gives the amplitude and phase of the command and of the true platform
position x; the platform velocity is the position's fit times j 2 pi f. The tracking gain is
|platform velocity| / |command| [dB] and the phase their difference [deg]. The -3 dB bandwidth is
the first downward crossing, interpolated in log frequency.

Cases: three controllers, the paper's law (``feedforward="none"``), the force feed-forward alone
(``"static"``: tensions balancing the measured force and the platform's weight) and the default,
the force feed-forward plus the inertial terms of the paper's future work (``"full"``: the
platform's share of the command's acceleration and the reels' inertia), each with no hand on the
handle and with the impedance hand model holding it (default arm impedance, its target fixed at the
start pose; the hand resists the motion as a spring, damper and mass that the sensor measures).
With the rigid-body plant the platform carries the paper-like force sensor and handle below P
(:func:`~cablehaptics.simulation.handle.handle_assembly`: mass centre 1.6 cm below P), and its
rotation is recorded: the tilt's peak-to-peak, the rotation about y forced at the drive frequency,
and the frequency at which it rings (``tilt_ring_hz``), against the rotation modes the geometry
predicts (``predicted_rotation_modes_hz``, :func:`predicted_rotation_modes`), to look for the
rotation-induced oscillation the paper sees near 10 Hz.

An earlier version drove the admittance model with a force added to the sensor reading. With a
force feed-forward the controller also pushes that force onto the real platform, as if a hand had
applied it, and with the hand holding, the admittance model turned the hand's resistance into a
smaller command: neither measured the velocity loop.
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
from .velocity_command import VelocityCommandLoop, sine_command

__all__ = ["run_bandwidth"]

_AMPLITUDE = 0.05
_SETTLE = 0.15


#: The controllers compared: the paper's law, the default, the default with inertial terms.
FEEDFORWARDS = ("none", "static", "full")


def _tone(task: dict[str, Any]) -> dict[str, Any]:
    """One stepped-sine run (module level, for executors)."""
    from ..environment import builtin_scene
    from ..simulation import HandModel
    from .recording import record_closed_loop

    f = task["frequency"]
    w = 2.0 * math.pi * f
    cycles = max(3, math.ceil(0.3 * f))
    duration = _SETTLE + cycles / f
    hand = HandModel.holding() if task["hand"] else None
    options = {**(task.get("controller_options") or {}), "feedforward": task["feedforward"]}
    device_options = None
    if task["plant"] == "rigid" and task.get("handle", True):
        from ..device.spec import paper_device
        from ..simulation.handle import handle_assembly

        device_options = handle_assembly(paper_device()).plant_options()
    rig = build_session(builtin_scene("free"), plant=task["plant"], hand=hand, seed=0,
                        controller_options=options, device_options=device_options)
    loop = VelocityCommandLoop(rig.controller, sine_command(_AMPLITUDE, f), rig.start_position)
    extra = ("platform_tilt", "platform_rotation") if task["plant"] == "rigid" else ()
    rec = record_closed_loop(rig.device, loop, duration, dt=rig.dt, extra=extra)
    keep = rec.time >= duration - cycles / f - 1e-9
    t = rec.time[keep]
    command = sine_fit(t, rec.model_velocity[keep, 0], f)
    position = sine_fit(t, rec.true_position[keep, 0], f)
    gain = w * position.amplitude / command.amplitude
    phase = math.degrees(position.phase + math.pi / 2 - command.phase)
    phase = (phase + 180.0) % 360.0 - 180.0
    off_axis = float(np.max(np.ptp(rec.true_position[keep][:, 1:], axis=0)))
    out = {**task, "gain_db": 20.0 * math.log10(gain), "phase_deg": phase,
           "off_axis_ptp_m": off_axis, "min_tension_n": float(np.nanmin(rec.tensions[keep]))}
    if "platform_tilt" in rec.extra:
        tilt = rec.extra["platform_tilt"][keep]
        out["tilt_ptp_rad"] = float(np.nanmax(tilt) - np.nanmin(tilt))
        # the rotation about base y (R[0, 2] = sin theta_y) forced at the drive frequency
        rot = rec.extra["platform_rotation"][keep]
        theta_y = np.arcsin(np.clip(rot[:, 2], -1.0, 1.0))
        out["tilt_response_rad"] = sine_fit(t, theta_y, f).amplitude
        out["tilt_rms_rad"], out["tilt_ring_hz"] = _ringing(theta_y, rec.dt)
    return out


def _ringing(theta: np.ndarray, dt: float) -> tuple[float, float]:
    """RMS [rad] and dominant frequency [Hz] (zero-padded FFT peak) of a rotation signal."""
    x = theta - theta.mean()
    n = 8 * x.size
    spectrum = np.abs(np.fft.rfft(x * np.hanning(x.size), n))
    return float(x.std()), float(np.fft.rfftfreq(n, dt)[int(np.argmax(spectrum[1:])) + 1])


def predicted_rotation_modes(hand: bool = False) -> list[float]:
    """Rotation modes [Hz] the geometry predicts at home (:func:`~cablehaptics.kinematics.modes.
    platform_modes`): the paper-like platform, sensor and handle
    (:func:`~cablehaptics.simulation.handle.handle_assembly`), the default controller's
    feed-forward tensions, reels held; ``hand`` adds the impedance hand's mass at P."""
    from ..control import AdmittanceController
    from ..environment import builtin_scene
    from ..kinematics.modes import platform_modes
    from ..simulation.hand import DEFAULT_HAND_MASS
    from ..simulation.handle import handle_assembly

    spec = _spec()
    p = spec.home_position()
    body = handle_assembly(spec)
    t = AdmittanceController(spec, builtin_scene("free")).feedforward_tensions(p, (0, 0, 0))
    mass = body.mass + (DEFAULT_HAND_MASS if hand else 0.0)
    centre = body.mass_centre * body.mass / mass
    modes = platform_modes(spec.mechanism, p, t, spec.cable_stiffness_ea, mass, body.inertia,
                           mass_centre=centre)
    return [float(v) for v in modes.rotation_modes()]


def run_bandwidth(
    out_dir: str | Path, *, plant: str = "lumped", quick: bool = False, executor=None,
    controller_options: dict[str, Any] | None = None,
) -> dict[str, Any]:
    """Measure the Bode plot of velocity tracking; write ``bode.png`` and ``metrics.json``.

    Args:
        out_dir: Output directory.
        plant: ``"lumped"`` or ``"rigid"``.
        quick: 4 frequencies instead of 12.
        executor: Executor for the runs (``None``: a local process pool on every core).
        controller_options: Extra ``AdmittanceController`` keywords for every run (each
            case's ``feedforward`` wins).

    Returns:
        The metrics: ``frequencies_hz``, ``gain_db``, ``phase_deg``, ``bandwidth_hz`` (no hand,
        the paper's law; ``None`` if above the tested range), ``cases`` (the same per case,
        ``hand`` x ``feedforward``, with ``tracking_band_hz``: where the gain first leaves
        +-3 dB), ``tracking_band_widening_from_inertial_hz`` (``"full"`` against ``"static"``,
        also ``..._with_hand_hz``) and the summary.
    """
    from .executor import ProcessExecutor

    check_plant(plant)
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    started = time.perf_counter()
    freqs = [2.0, 8.0, 20.0, 50.0] if quick else np.geomspace(1.5, 80.0, 12).round(3).tolist()
    combos = [(h, ff) for ff in FEEDFORWARDS for h in (False, True)]
    tasks = [{"plant": plant, "hand": h, "feedforward": ff, "frequency": float(f),
              "controller_options": controller_options}
             for h, ff in combos for f in freqs]
    ex = executor if executor is not None else ProcessExecutor()
    try:
        runs = ex.map_batched(_tone, tasks)
    finally:
        if executor is None:
            ex.close()
    cases = []
    for h, ff in combos:
        rows = [r for r in runs if r["hand"] == h and r["feedforward"] == ff]
        f_list = [r["frequency"] for r in rows]
        gains = [r["gain_db"] for r in rows]
        case = {
            "hand": h, "feedforward": ff,
            "frequencies_hz": f_list,
            "gain_db": gains, "phase_deg": [r["phase_deg"] for r in rows],
            "bandwidth_hz": bandwidth_3db(f_list, gains),
            # where the gain first leaves +-3 dB, by a drop or by a resonance peak
            "tracking_band_hz": bandwidth_3db(f_list, [-abs(g) for g in gains]),
            "peak_gain_db": max(gains),
            "peak_frequency_hz": rows[int(np.argmax(gains))]["frequency"],
            "off_axis_ptp_m": [r["off_axis_ptp_m"] for r in rows],
            "min_tension_n": min(r["min_tension_n"] for r in rows),
        }
        if "tilt_ptp_rad" in rows[0]:
            case["tilt_ptp_rad"] = [r["tilt_ptp_rad"] for r in rows]
            case["tilt_response_rad"] = [r["tilt_response_rad"] for r in rows]
            case["tilt_rms_rad"] = float(np.median([r["tilt_rms_rad"] for r in rows]))
            case["tilt_ring_hz"] = float(np.median([r["tilt_ring_hz"] for r in rows]))
            k = int(np.argmax(case["tilt_ptp_rad"]))
            case["tilt_peak_frequency_hz"] = f_list[k]
            case["tilt_peak_rad"] = case["tilt_ptp_rad"][k]
        cases.append(case)

    def find(hand: bool, ff: str) -> dict[str, Any]:
        return next(c for c in cases if c["hand"] == hand and c["feedforward"] == ff)

    base = find(False, "none")

    from ..plotting import log_frequency_axis, unwrap_degrees

    fig = figure(7.5, 6.0)
    ax_g, ax_p = fig.subplots(2, 1, sharex=True)
    for k, case in enumerate(cases):
        label = f"{case['feedforward']}, {'hand holding' if case['hand'] else 'no hand'}"
        style = "s--" if case["hand"] else "o-"
        color = f"C{k // 2}"
        ax_g.semilogx(case["frequencies_hz"], case["gain_db"], style, ms=3, color=color,
                      label=label)
        ax_p.semilogx(case["frequencies_hz"], unwrap_degrees(case["phase_deg"]), style, ms=3,
                      color=color)
    for level in (-3.0, 3.0):
        ax_g.axhline(level, color="k", ls=":", lw=0.8)
    ax_g.axvline(10.0, color="0.6", ls="-.", lw=0.8)
    ax_g.set_ylabel("tracking gain [dB]")
    ax_g.set_title(f"Velocity command tracking, platform / command ({plant} plant)")
    ax_g.legend(fontsize=7, ncol=2)
    ax_p.set_ylabel("phase [deg] (unwrapped)")
    ax_p.set_xlabel("frequency [Hz]")
    for ax in (ax_g, ax_p):
        log_frequency_axis(ax)
        ax.grid(True, which="major", lw=0.4, alpha=0.5)
    fig.savefig(out / "bode.png", dpi=110)

    def widen(hand: bool, ff: str) -> float | None:
        a = find(hand, "static")["tracking_band_hz"]
        b = find(hand, ff)["tracking_band_hz"]
        return None if a is None or b is None else b - a

    bw = base["bandwidth_hz"]
    metrics: dict[str, Any] = {
        "experiment": "bandwidth",
        "title": "Bandwidth: tracking of a sinusoidal velocity command",
        "description": (
            "Stepped sines of velocity commanded to the velocity loop (along base x), without a "
            "hand then with the hand holding, for the paper's law, the default force "
            "feed-forward and the full (inertial) feed-forward; gain and phase from "
            "least-squares sine fits of the true platform motion against the command."
        ),
        "plant": plant,
        "quick": quick,
        "frequencies_hz": base["frequencies_hz"],
        "gain_db": base["gain_db"],
        "phase_deg": base["phase_deg"],
        "bandwidth_hz": bw,
        "bandwidth_above_range": bw is None,
        "cases": cases,
        "tracking_band_widening_from_inertial_hz": widen(False, "full"),
        "predicted_rotation_modes_hz": predicted_rotation_modes(False),
        "tracking_band_widening_from_inertial_with_hand_hz": widen(True, "full"),
        "figures": ["bode.png"],
        "elapsed_s": time.perf_counter() - started,
        "parameters": {"command_amplitude_m_s": _AMPLITUDE, "axis": "base x",
                       "settle_s": _SETTLE, "feedforwards": list(FEEDFORWARDS),
                       "device": spec_parameters(_spec())},
    }
    paper = {"none": "well followed until 10 Hz (the paper's law)",
             "static": "(force feed-forward alone)",
             "full": "(the default; future work: an inertial feed-forward widens it)"}
    summary = []
    for case in cases:
        label = f"{case['feedforward']}, {'hand' if case['hand'] else 'no hand'}"
        top = case["frequencies_hz"][-1]
        summary.append({
            "quantity": f"-3 dB bandwidth ({label})",
            "value": case["bandwidth_hz"] if case["bandwidth_hz"] is not None else f"> {top:g}",
            "unit": "Hz", "paper": paper[case["feedforward"]],
            "headline": not case["hand"],
        })
        summary.append({
            "quantity": f"gain within +-3 dB up to ({label})",
            "value": case["tracking_band_hz"] if case["tracking_band_hz"] is not None
            else f"> {top:g}",
            "unit": "Hz", "paper": "well followed until 10 Hz"})
        summary.append({"quantity": f"gain peak ({label})", "value": case["peak_gain_db"],
                        "unit": f"dB at {case['peak_frequency_hz']:g} Hz",
                        "paper": "rigid plant: rotation oscillation near 10 Hz"})
        if "tilt_ring_hz" in case:
            summary.append({"quantity": f"platform rotation ringing ({label})",
                            "value": case["tilt_ring_hz"],
                            "unit": f"Hz (median RMS {1e3 * case['tilt_rms_rad']:.2f} mrad); "
                                    "predicted from the geometry, reels held: "
                                    + ", ".join(f"{v:.1f}" for v in
                                                metrics["predicted_rotation_modes_hz"]) + " Hz",
                            "paper": "unconstrained end-effector rotations near 10 Hz, "
                                     "minimised by a holding hand"})
        if "tilt_peak_rad" in case:
            summary.append({"quantity": f"largest platform tilt ({label})",
                            "value": case["tilt_peak_rad"],
                            "unit": f"rad p-p at {case['tilt_peak_frequency_hz']:g} Hz",
                            "paper": "oscillations caused by unconstrained end-effector "
                                     "rotations near 10 Hz; smaller with a hand"})
    metrics["summary"] = summary
    (out / "metrics.json").write_text(json.dumps(metrics, indent=2))
    return metrics


def _spec():
    from .target import experiment_device

    return experiment_device()
