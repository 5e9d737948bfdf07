"""Fig. 8: a virtual ball bouncing on a virtual floor, rendered through the whole closed loop.

The model. The virtual object is the admittance model's mass m_p under virtual gravity
f_g = (0, 0, -m_p g) (eq. 24), with free-space damping c, dropped from rest at a height h_0 above
a penalty floor (a :class:`~cablehaptics.environment.Plane`) of stiffness K_c and normal damping
c_w (eqs. 25-26). Nobody holds the handle (no hand model): the device alone renders the ball, and
the platform's height is read back from the encoders by forward kinematics, as in the paper.

The reference ("a real ball"). A free ball whose coefficient of restitution e is the one the
spring-damper contact implies: with zeta = (c + c_w) / (2 sqrt(K_c m_p)) < 1, a linear
spring-damper (Kelvin-Voigt) contact returns the ball after half a damped period with
e = exp(-zeta pi / sqrt(1 - zeta^2)), so the apex heights are h_k = h_0 e^(2k). That formula
neglects gravity during the contact and drag in flight, so the default scene has c = 0 (no energy
lost in flight: model damping c would dissipate in flight too) and a stiff contact
(omega = sqrt(K_c / m_p) = 316 rad/s, zeta = 0.071, e = 0.80) that lasts about 10 ms, for which
the formula is within 5 % of the ideal model over three bounces. To separate what the formula
neglects from what the closed loop adds, the experiment also integrates the ideal model (point
mass, gravity, c, the same piecewise contact law, step 10 us): its apexes are
``ideal_apex_heights``.

What the closed loop adds. The velocity loop tracks the model's velocity with a small lag, the
handle's mass above the sensor (``sensor.handle_mass``) is real inertia that the sensor cannot
see, the sensor is noisy and low-passed, and the contact is evaluated at the encoders' position,
one control period late. Each bounce accumulates these, which is the slow divergence that Fig. 8
shows after a close first bounce.
"""

from __future__ import annotations

import json
import math
import time
from pathlib import Path
from typing import Any

import numpy as np

from .common import check_plant, figure, spec_parameters
from .metrics import apex_heights, contact_restitution, reference_apex_heights
from .recording import record_closed_loop
from .scenarios import build_session

__all__ = ["BOUNCE_DEFAULTS", "ideal_bounce", "run_bounce"]

#: Default parameters of the virtual ball: mass m_p [kg], floor stiffness K_c [N/m], floor
#: damping c_w [N s/m], free-space damping c [N s/m], drop height h_0 [m], gravity g [m/s^2].
BOUNCE_DEFAULTS: dict[str, float] = {
    "mass": 1.0,
    "stiffness": 1.0e5,
    "damping": 45.0,
    "model_damping": 0.0,
    "drop_height": 0.15,
    "gravity": 9.81,
}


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


def run_bounce(
    out_dir: str | Path,
    *,
    plant: str = "lumped",
    quick: bool = False,
    executor=None,
    **overrides: float,
) -> dict[str, Any]:
    """Drop the virtual ball, measure its apexes, compare with the free ball; write Fig. 8.

    Args:
        out_dir: Directory for ``bounce.png`` and ``metrics.json``.
        plant: ``"lumped"`` or ``"rigid"``.
        quick: Record 1.0 s (three bounces) instead of 2.0 s.
        executor: Unused (one run); accepted for a uniform interface.
        **overrides: Any key of :data:`BOUNCE_DEFAULTS`.

    Returns:
        The metrics: ``apex_heights``, ``reference_apex_heights``, ``ideal_apex_heights`` [m],
        ``apex_errors_percent``, ``mass`` [kg], ``stiffness`` [N/m], ``damping`` [N s/m],
        ``model_damping`` [N s/m], ``restitution``, ``drop_height`` [m], and the report summary.
    """
    from ..environment import Plane, Scene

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
    duration = 1.0 if quick else 2.0

    from ..device.spec import paper_device

    start = paper_device().home_position()
    floor_z = float(start[2]) - h0
    floor = Plane((0.0, 0.0, floor_z), (0.0, 0.0, 1.0), stiffness=k, damping=cw, name="floor")
    scene = Scene([floor], gravity_force=(0.0, 0.0, -m * g), mass=m, damping=c, name="bounce")
    rig = build_session(scene, plant=plant, hand=None, start_position=start, seed=0)
    rec = record_closed_loop(rig.device, rig.controller, duration, dt=rig.dt)
    height = rec.position[:, 2] - floor_z
    true_height = rec.true_position[:, 2] - floor_z
    measured = apex_heights(height)
    t_ideal, h_ideal = ideal_bounce(m, k, cw, c, h0, g, duration)
    ideal = apex_heights(h_ideal)
    count = len(measured)
    reference = reference_apex_heights(h0, restitution, max(count, 3))
    errors = [100.0 * (a - r) / r for a, r in zip(measured, reference, strict=False)]
    first3 = errors[:3]
    within = len(first3) == 3 and all(abs(e) <= 10.0 for e in first3)

    fig = figure()
    ax = fig.add_subplot()
    ax.plot(rec.time, height, label="virtual ball through the closed loop (encoders)")
    ax.plot(t_ideal, h_ideal, "--", lw=1, label="ideal model (no device in the loop)")
    ref_t, ref_h = _reference_curve(h0, restitution, g, duration)
    ax.plot(ref_t, ref_h, ":", lw=1.2, label=f"free ball, e = {restitution:.3f}")
    apex_index = apex_heights(height, return_indices=True)
    ax.plot(rec.time[apex_index], height[apex_index], "o", ms=4, color="C0")
    ax.axhline(0.0, color="k", lw=0.8)
    ax.set_xlabel("time [s]")
    ax.set_ylabel("height above the floor [m]")
    ax.set_title(f"Fig. 8: bounce, m_p = {m:g} kg, K_c = {k:g} N/m, c_w = {cw:g} N s/m ({plant})")
    ax.legend(loc="upper right", fontsize=8)
    fig.savefig(out / "bounce.png", dpi=110)

    first = errors[0] if errors else math.nan
    metrics: dict[str, Any] = {
        "experiment": "bounce",
        "title": "Bounce (Fig. 8): virtual ball against a free ball",
        "description": (
            "A virtual mass under virtual gravity dropped on a spring-damper floor, rendered "
            "through the closed loop with nobody holding the handle, against a free ball with "
            "the restitution e = exp(-zeta pi / sqrt(1 - zeta^2)) that the contact implies, "
            "zeta = (c + c_w) / (2 sqrt(K_c m_p)); apex heights h_k = h_0 e^(2k)."
        ),
        "plant": plant,
        "quick": quick,
        "mass": m,
        "stiffness": k,
        "damping": cw,
        "model_damping": c,
        "gravity": g,
        "drop_height": h0,
        "restitution": restitution,
        "damping_ratio": (c + cw) / (2.0 * math.sqrt(k * m)),
        "apex_heights": measured,
        "true_apex_heights": apex_heights(true_height),
        "reference_apex_heights": reference[: max(count, 3)],
        "ideal_apex_heights": ideal[: max(count, 3)],
        "apex_errors_percent": errors,
        "first_three_within_10_percent": within,
        "max_penetration": float(max(0.0, -float(np.min(height)))),
        "figures": ["bounce.png"],
        "elapsed_s": time.perf_counter() - started,
        "parameters": {
            "scene": scene.to_dict(),
            "duration_s": duration,
            "control_dt_s": rig.dt,
            "hand": "none (handle free)",
            "device": spec_parameters(rig.spec),
        },
        "notes": [
            "Reference: a free ball with the contact's restitution. The ideal-model curve "
            "integrates the same contact law with gravity acting during contact, which the "
            "restitution formula neglects; the difference between the two is the formula's "
            "error, the rest is the closed loop's.",
        ],
    }
    metrics["summary"] = [
        {"quantity": "restitution e implied by the contact", "value": restitution, "unit": "",
         "paper": "ball parameters adjusted to resemble a real ball"},
        {"quantity": "first apex error vs free ball", "value": first, "unit": "%",
         "paper": "closely follows the real ball for the first bounce", "headline": True,
         "met": bool(errors) and abs(first) <= 10.0},
        {"quantity": "apex errors, bounces 1-3", "value": first3, "unit": "%",
         "paper": "target: all within 10 %", "met": within, "headline": True},
        {"quantity": "apex errors, all bounces", "value": errors, "unit": "%",
         "paper": "diverges slowly in subsequent bounces"},
    ]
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
