"""Fig. 8: a virtual ball bouncing on a virtual floor, rendered through the whole closed loop.

The model. The virtual object is the admittance model's mass m_p under virtual gravity
f_g = (0, 0, -m_p g) (eq. 24), with free-space damping c, dropped from rest at a height h_0 above
a penalty floor (a :class:`~cablehaptics.environment.Plane`) of stiffness K_c and normal damping
c_w (eqs. 25-26). Nobody holds the handle (no hand model): the paper does not say whether a hand
held it, and a hand would be part of the ball (its mass and damping enter the admittance model
through the sensor), so the device alone renders the ball, and the platform's height is read back
from the encoders by forward kinematics, as in the paper.

The ball's parameters are those of the built-in ``floor`` scene, "adjusted to resemble those of a
bouncing ball" within what the device can render: m_p = 0.5 kg, K_c = 1e4 N/m, c_w = 16 N s/m
(contact 22 ms, zeta = 0.113, e = 0.70), dropped from 0.1 m. Two bounds rule the choice. The
sampled spring must satisfy c_w > K_c T / 2 (Colgate and Schenkel: 16 > 5 N s/m at 1 kHz; the
earlier default K_c = 1e5 N/m with c_w = 45 N s/m violated it, 45 < 50), and the platform must
follow the model's acceleration in contact, v omega = 200 m/s^2 here, within the motors' torque
(the earlier 1 kg ball on 1e5 N/m asked 540 m/s^2 and saturated them). The free-space damping is
c = 0 (the scene's 0.2 N s/m of "air drag" takes 20 % of the energy in each flight, which the
restitution reference has not).

The reference ("a real ball"). A free ball whose coefficient of restitution e is the one the
spring-damper contact implies: with zeta = (c + c_w) / (2 sqrt(K_c m_p)) < 1, a linear
spring-damper (Kelvin-Voigt) contact returns the ball after half a damped period with
e = exp(-zeta pi / sqrt(1 - zeta^2)), so the apex heights are h_k = h_0 e^(2k). That formula
neglects gravity during the contact; the experiment also integrates the ideal model (point
mass, gravity, c, the same piecewise contact law, step 10 us): its apexes are
``ideal_apex_heights``.

What the closed loop adds. The contact force is computed at the platform's measured position,
not at a position of the model's own. If the platform lags the model by a delay d, the floor is a
delayed spring, whose force K_c x(t - d) ~ K_c x - K_c d x_dot adds the damping -K_c d: each
0.1 ms of lag removes 1 N s/m of the 16, and e^2 (the apex ratio) rises by about 4 %, bounce after
bounce; a lead adds damping. So the apexes depend on how closely the platform follows the model
through the 200 m/s^2 of the contact: the experiment measures that delay in each contact
(``contact_delays_ms``, from the true velocity against the model's) for the paper's law
(``"none"``), the force feed-forward alone (``"static"``), and the default, the force feed-forward
with the inertial terms (``"full"``: the platform's share of the model's acceleration and the
reels' inertia), which is the rendering the apexes are reported for: only it makes the cables
accelerate the platform with the model. The handle's mass above the sensor (0.05 kg) is
inertia the sensor reads as a user force, so the rendered ball weighs m_p + m_h with the weight
m_p g: ``rendered_restitution`` is the e of that mass.

What the formula misses. At these renderable parameters the contact lasts 22 ms, in which
gravity takes g T = 0.22 m/s from a 1.4 m/s impact, more at each slower bounce: the ideal model's
apexes fall 6, 14 and 25 % below h_0 e^(2k) (``formula_errors_percent``). The closed loop is
therefore also compared with the ideal model (``errors_vs_ideal_percent``, the loop's own error)
and with a free ball whose e is matched on the first bounce (``matched_restitution``), the way a
real ball is compared in Fig. 8: close on the first bounce, diverging slowly after, because the
virtual ball's restitution falls as its impact speed does.
"""

from __future__ import annotations

import itertools
import json
import math
import time
from pathlib import Path
from typing import Any

import numpy as np

from .common import check_plant, figure, spec_parameters
from .metrics import (
    apex_heights,
    contact_restitution,
    reference_apex_heights,
    tracking_delay,
)
from .recording import record_closed_loop
from .scenarios import build_session

__all__ = ["BOUNCE_DEFAULTS", "BOUNCE_FEEDFORWARDS", "ideal_bounce", "run_bounce"]

#: Default parameters of the virtual ball: mass m_p [kg], floor stiffness K_c [N/m], floor
#: damping c_w [N s/m], free-space damping c [N s/m], drop height h_0 [m], gravity g [m/s^2].
BOUNCE_DEFAULTS: dict[str, float] = {
    "mass": 0.5,
    "stiffness": 1.0e4,
    "damping": 16.0,
    "model_damping": 0.0,
    "drop_height": 0.10,
    "gravity": 9.81,
}

#: The controllers compared; the first is the one whose apexes are reported.
BOUNCE_FEEDFORWARDS = ("full", "static", "none")


def ideal_bounce(
    mass: float,
    stiffness: float,
    damping: float,
    model_damping: float,
    drop_height: float,
    gravity: float,
    duration: float,
    *,
    step: float = 1e-5,
    sample: float = 1e-3,
) -> tuple[np.ndarray, np.ndarray]:
    """The ideal virtual ball: a point mass on the spring-damper floor, no device in the loop.

    Semi-implicit Euler with a 10 us step (the contact lasts about 20 ms, so it is resolved by
    thousands of steps), sampled every ``sample`` seconds.

    Args:
        mass: m_p [kg]. stiffness: K_c [N/m]. damping: c_w [N s/m] (only in contact).
        model_damping: c [N s/m] (always). drop_height: h_0 [m]. gravity: g [m/s^2].
        duration: Simulated time [s].

    Returns:
        ``(time, height)``: times [s] and the height above the floor [m].
    """
    z, v = float(drop_height), 0.0
    n = round(duration / step)
    every = max(1, round(sample / step))
    inv_m = 1.0 / mass
    times, heights = [], []
    for k in range(n):
        if k % every == 0:
            times.append(k * step)
            heights.append(z)
        force = -mass * gravity - model_damping * v
        if z < 0.0:
            force += -stiffness * z - damping * v  # eqs. (25)-(26) along the floor normal
        v += force * inv_m * step
        z += v * step
    return np.array(times), np.array(heights)


def _drop(params: dict[str, float], plant: str, feedforward: str, duration: float,
          controller_options: dict[str, Any] | None = None):
    """One drop through the closed loop; returns the recording and the floor height [m]."""
    from ..environment import Plane, Scene
    from .target import experiment_device

    m, g = params["mass"], params["gravity"]
    start = experiment_device().home_position()
    floor_z = float(start[2]) - params["drop_height"]
    floor = Plane((0.0, 0.0, floor_z), (0.0, 0.0, 1.0), stiffness=params["stiffness"],
                  damping=params["damping"], name="floor")
    scene = Scene([floor], gravity_force=(0.0, 0.0, -m * g), mass=m,
                  damping=params["model_damping"], name="bounce")
    session = build_session(scene, plant=plant, hand=None, start_position=start, seed=0,
                            controller_options={**(controller_options or {}),
                                                "feedforward": feedforward})
    rec = record_closed_loop(session.device, session.controller, duration, dt=session.dt)
    return rec, floor_z, scene, session


def _contact_delays(rec, count: int = 3) -> list[float]:
    """Delay [ms] of the platform's true vertical velocity behind the model's, per contact."""
    contact = np.append(rec.in_contact.astype(np.int8), 0)
    starts = np.nonzero(np.diff(np.append(0, contact)) == 1)[0]
    ends = np.nonzero(np.diff(np.append(0, contact)) == -1)[0]
    v_true = rec.true_velocity[:, 2]
    # model_velocity[k] is the velocity at the end of step k, at t_k + dt
    v_model = np.interp(rec.time, rec.time + rec.dt, rec.model_velocity[:, 2])
    out = []
    for a, b in list(zip(starts, ends, strict=False))[:count]:
        window = slice(max(int(a) - 5, 0), min(int(b) + 5, rec.time.size))
        if window.stop - window.start < 10:
            break
        d = tracking_delay(rec.time[window], v_model[window], v_true[window],
                           max_delay=5e-3, resolution=2.5e-5)
        out.append(1e3 * d)
    return out


def _errors(measured: list[float], reference: list[float]) -> list[float]:
    return [100.0 * (a - r) / r for a, r in zip(measured, reference, strict=False)]


def run_bounce(
    out_dir: str | Path,
    *,
    plant: str = "lumped",
    quick: bool = False,
    executor=None,
    controller_options: dict[str, Any] | None = None,
    **overrides: float,
) -> dict[str, Any]:
    """Drop the virtual ball, measure its apexes, compare with the free ball; write Fig. 8.

    Args:
        out_dir: Directory for ``bounce.png`` and ``metrics.json``.
        plant: ``"lumped"`` or ``"rigid"``.
        quick: Record 1.0 s (three bounces) instead of 1.5 s.
        executor: Unused (three short runs); accepted for a uniform interface.
        controller_options: Extra ``AdmittanceController`` keywords (each case's
            ``feedforward`` wins).
        **overrides: Any key of :data:`BOUNCE_DEFAULTS`.

    Returns:
        The metrics: ``apex_heights``, ``reference_apex_heights``, ``ideal_apex_heights`` [m],
        ``apex_errors_percent``, ``effective_restitutions`` (sqrt(h_k / h_(k-1)) per bounce),
        ``divergence_percent_per_bounce`` (slope of the apex error over the bounce number),
        ``contact_delays_ms``, ``mass`` [kg], ``stiffness`` [N/m], ``damping`` [N s/m],
        ``model_damping`` [N s/m], ``restitution``, ``rendered_restitution``, ``drop_height``
        [m], ``feedforward_cases`` (the same for each controller of
        :data:`BOUNCE_FEEDFORWARDS`) and the report summary.
    """
    check_plant(plant)
    params = dict(BOUNCE_DEFAULTS)
    for key, value in overrides.items():
        if key not in params:
            from ..errors import ConfigurationError

            raise ConfigurationError(key, value, f"one of {sorted(params)}")
        params[key] = float(value)
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    started = time.perf_counter()
    m, k, cw, c = params["mass"], params["stiffness"], params["damping"], params["model_damping"]
    h0, g = params["drop_height"], params["gravity"]
    restitution = contact_restitution(m, k, c + cw)
    duration = 1.0 if quick else 1.5
    t_ideal, h_ideal = ideal_bounce(m, k, cw, c, h0, g, duration)
    ideal = apex_heights(h_ideal)
    reference = reference_apex_heights(h0, restitution, max(len(ideal), 3))

    cases: dict[str, dict[str, Any]] = {}
    records = {}
    handle_mass = 0.0
    for ff in BOUNCE_FEEDFORWARDS:
        rec, floor_z, scene, session = _drop(params, plant, ff, duration, controller_options)
        handle_mass = session.spec.sensor.handle_mass
        height = rec.position[:, 2] - floor_z
        measured = apex_heights(height)
        ref = reference_apex_heights(h0, restitution, max(len(measured), 3))
        errors = _errors(measured, ref)
        chain = [h0, *measured]
        cases[ff] = {
            "apex_heights": measured,
            "true_apex_heights": apex_heights(rec.true_position[:, 2] - floor_z),
            "apex_errors_percent": errors,
            "effective_restitutions": [math.sqrt(b / a) for a, b in itertools.pairwise(chain)],
            "divergence_percent_per_bounce": (
                float(np.polyfit(np.arange(1, len(errors) + 1), errors, 1)[0])
                if len(errors) >= 2 else None
            ),
            "contact_delays_ms": _contact_delays(rec),
            "max_penetration": float(max(0.0, -float(np.min(height)))),
            "min_tension_n": float(np.nanmin(rec.tensions[5:])),
            "slack_fraction": float(np.mean(np.nanmin(rec.tensions, axis=1) < 0.5)),
            "peak_torque_nm": float(np.max(rec.torques)),
        }
        records[ff] = (rec, height)
    for case in cases.values():
        case["errors_vs_ideal_percent"] = _errors(case["apex_heights"], ideal)
    # A free ball "set to match": its e is the ideal model's over the first bounce.
    matched_e = math.sqrt(ideal[0] / h0) if ideal else restitution
    matched = reference_apex_heights(h0, matched_e, max(len(ideal), 3))
    main_ff = BOUNCE_FEEDFORWARDS[0]
    main = cases[main_ff]
    measured = main["apex_heights"]
    errors = main["apex_errors_percent"]
    first3 = errors[:3]
    within = len(first3) == 3 and all(abs(e) <= 10.0 for e in first3)
    rendered = contact_restitution(m + handle_mass, k, c + cw)

    fig = figure()
    ax = fig.add_subplot()
    for n, ff in enumerate(BOUNCE_FEEDFORWARDS):
        rec, height = records[ff]
        ax.plot(rec.time, height, lw=1.4 if n == 0 else 0.8, color=f"C{n}",
                label=f"virtual ball, closed loop, feedforward={ff!r} (encoders)")
        if n == 0:
            idx = apex_heights(height, return_indices=True)
            ax.plot(rec.time[idx], height[idx], "o", ms=4, color="C0")
    ax.plot(t_ideal, h_ideal, "--", lw=1, color="0.3", label="ideal model (no device in the loop)")
    ref_t, ref_h = _reference_curve(h0, restitution, g, duration)
    ax.plot(ref_t, ref_h, ":", lw=1.4, color="k", label=f"free ball, e = {restitution:.3f}")
    ref_t, ref_h = _reference_curve(h0, matched_e, g, duration)
    ax.plot(ref_t, ref_h, "-.", lw=1.0, color="C3",
            label=f"free ball matched on bounce 1, e = {matched_e:.3f}")
    ax.axhline(0.0, color="k", lw=0.8)
    ax.set_xlabel("time [s]")
    ax.set_ylabel("height above the floor [m]")
    ax.set_title(f"Fig. 8: bounce, m_p = {m:g} kg, K_c = {k:g} N/m, c_w = {cw:g} N s/m ({plant})")
    ax.legend(loc="upper right", fontsize=7)
    fig.savefig(out / "bounce.png", dpi=110)

    first = errors[0] if errors else math.nan
    delays = main["contact_delays_ms"]
    metrics: dict[str, Any] = {
        "experiment": "bounce",
        "title": "Bounce (Fig. 8): virtual ball against a free ball",
        "description": (
            "A virtual mass under virtual gravity dropped on a spring-damper floor, rendered "
            "through the closed loop with nobody holding the handle, against a free ball with "
            "the restitution e = exp(-zeta pi / sqrt(1 - zeta^2)) that the contact implies, "
            "zeta = (c + c_w) / (2 sqrt(K_c m_p)); apex heights h_k = h_0 e^(2k). Reported for "
            f"feedforward={main_ff!r}, with the other controllers for comparison."
        ),
        "plant": plant,
        "quick": quick,
        "feedforward": main_ff,
        "mass": m,
        "stiffness": k,
        "damping": cw,
        "model_damping": c,
        "gravity": g,
        "drop_height": h0,
        "restitution": restitution,
        "rendered_restitution": rendered,
        "handle_mass": handle_mass,
        "damping_ratio": (c + cw) / (2.0 * math.sqrt(k * m)),
        "sampled_spring_bound_n_s_m": k * 1e-3 / 2.0,
        "peak_model_acceleration_m_s2": math.sqrt(2.0 * g * h0) * math.sqrt(k / m),
        "apex_heights": measured,
        "true_apex_heights": main["true_apex_heights"],
        "reference_apex_heights": reference[: max(len(measured), 3)],
        "ideal_apex_heights": ideal[: max(len(measured), 3)],
        "apex_errors_percent": errors,
        "formula_errors_percent": _errors(ideal, reference)[: max(len(measured), 3)],
        "errors_vs_ideal_percent": main["errors_vs_ideal_percent"],
        "matched_restitution": matched_e,
        "matched_reference_apex_heights": matched[: max(len(measured), 3)],
        "errors_vs_matched_percent": _errors(measured, matched),
        "ideal_errors_vs_matched_percent": _errors(ideal, matched)[: max(len(measured), 3)],
        "effective_restitutions": main["effective_restitutions"],
        "divergence_percent_per_bounce": main["divergence_percent_per_bounce"],
        "contact_delays_ms": delays,
        "first_three_within_10_percent": within,
        "max_penetration": main["max_penetration"],
        "feedforward_cases": cases,
        "figures": ["bounce.png"],
        "elapsed_s": time.perf_counter() - started,
        "parameters": {
            "scene": scene.to_dict(),
            "duration_s": duration,
            "control_dt_s": session.dt,
            "hand": "none (handle free)",
            "device": spec_parameters(session.spec),
        },
        "notes": [
            "Reference: a free ball with the contact's restitution. The ideal-model curve "
            "integrates the same contact law with gravity acting during contact, which the "
            "restitution formula neglects; the difference between the two is the formula's "
            "error, the rest is the closed loop's.",
            "A platform delay d behind the model acts as the damping -K_c d in the contact "
            f"(-{k * 1e-4:g} N s/m per 0.1 ms against c_w = {cw:g} N s/m).",
        ],
    }
    summary = [
        {"quantity": "restitution e implied by the contact", "value": restitution, "unit": "",
         "paper": "ball parameters adjusted to resemble a real ball"},
        {"quantity": "first apex error vs free ball", "value": first, "unit": "%",
         "paper": "closely follows the real ball for the first bounce", "headline": True,
         "met": bool(errors) and abs(first) <= 10.0},
        {"quantity": "apex errors, bounces 1-3", "value": first3, "unit": "%",
         "paper": "target: all within 10 %", "met": within, "headline": True},
        {"quantity": "the formula's own error (ideal model vs free ball), bounces 1-3",
         "value": metrics["formula_errors_percent"][:3], "unit": "%",
         "paper": "(gravity during the 22 ms contact, which e neglects)"},
        {"quantity": "apex errors vs the ideal virtual ball, bounces 1-3",
         "value": main["errors_vs_ideal_percent"][:3], "unit": "%",
         "paper": "the closed loop's own error", "headline": True,
         "met": all(abs(e) <= 10.0 for e in main["errors_vs_ideal_percent"][:3])},
        {"quantity": f"apex errors vs a free ball matched on bounce 1 (e = {matched_e:.3f})",
         "value": metrics["errors_vs_matched_percent"][:4], "unit": "%",
         "paper": "close on the first bounce, slow divergence after"},
        {"quantity": "apex error drift per bounce", "value":
         main["divergence_percent_per_bounce"], "unit": "% / bounce",
         "paper": "diverges slowly in subsequent bounces"},
        {"quantity": "platform delay behind the model, per contact", "value": delays,
         "unit": "ms", "paper": "(each 0.1 ms of lag: -1 N s/m of contact damping)"},
    ]
    for ff in BOUNCE_FEEDFORWARDS[1:]:
        summary.append({"quantity": f"apex errors, bounces 1-3, feedforward={ff!r}",
                        "value": cases[ff]["apex_errors_percent"][:3], "unit": "%",
                        "paper": "(comparison: delays "
                                 f"{', '.join(f'{d:.2f}' for d in cases[ff]['contact_delays_ms'])}"
                                 " ms)"})
    metrics["summary"] = summary
    (out / "metrics.json").write_text(json.dumps(metrics, indent=2))
    return metrics


def _reference_curve(h0: float, e: float, g: float, duration: float):
    """Height of the free ball (instant bounces with restitution e) over time."""
    t_all, h_all = [], []
    t, v0, z0 = 0.0, 0.0, h0
    while t < duration and (v0 > 1e-3 or z0 > 0):
        # Flight from height z0 with upward speed v0 until it lands.
        t_land = (v0 + math.sqrt(v0 * v0 + 2.0 * g * z0)) / g
        ts = np.linspace(0.0, t_land, 60)
        t_all.append(t + ts)
        h_all.append(z0 + v0 * ts - 0.5 * g * ts * ts)
        v_impact = abs(v0 - g * t_land)  # speed at landing
        t += t_land
        v0, z0 = e * v_impact, 0.0
        if v0 < 0.02:
            break
    tt = np.concatenate(t_all)
    hh = np.concatenate(h_all)
    keep = tt <= duration
    return tt[keep], hh[keep]
