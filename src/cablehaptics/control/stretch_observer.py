"""A model-based estimate of the cables' tensions, and the linearised loop it would close.

Issue 13's stretch compensation estimates each cable's tension from the force sensor and the
weight, low-passed at 10 Hz; the lag of that filter makes a striking hand get energy back
(``docs/transparency.md``). This module holds the two tools of the round that asked whether a
lag-free, model-based estimate would do better:

- :class:`DrumTensionObserver`: one steady-state Kalman filter per reel on the drum equation
  I theta_ddot = r t - tau - b theta_dot - C sign(theta_dot), with the commanded torque tau
  known exactly (held over the period) and the encoder length as the measurement; the tension
  is a random walk. It predicts with the model instead of lagging behind a filter.
- :func:`linearised_loop`: the loop the compensation closes, reduced to the vertical axis and
  linearised (platform on the cable spring, drums with their velocity loop and feed-forward,
  the 1 kHz admittance step, the 500 Hz sensor, a force hand or the impedance hand of the
  Z-width strike), discretised exactly over a period; its spectral radius and the real part of
  the device's admittance predict stability and passivity. With ``estimate="truth"`` the
  compensation is fed the exact handle position (the best any observer can give).

What the analysis says, and the simulation confirms (``tests/test_stretch_observer.py``,
docs/transparency.md):

- fed the exact handle position (a perfect, lag-free observer), the loop is stable only for walls
  up to about the structure's stiffness K_z (24 kN/m along z at home). Above it the drums act on
  the handle through the cable spring (a non-collocated loop) and the correction arrives in
  anti-phase across the platform-on-cable mode: a better estimate brings the loop closer to
  that one, not away from it;
- what the wall needs instead is an estimate with little gain at the loop's modes (the hand on
  the wall at 10-20 Hz, the platform on the cables at 40-60 Hz) that still settles within the
  press test's hold: two first-order stages in cascade at 5 Hz (``stretch_filter_order=2``).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray

from ..device.spec import DeviceSpec
from ..errors import ConfigurationError

__all__ = ["DrumTensionObserver", "LoopPrediction", "linearised_loop", "stable_share"]

#: RMS rate of change of a cable's tension [N/s] the observer's random walk assumes by default
#: (measured in the press test: at 100 N/s the estimate is unbiased with an RMS error of
#: 0.7-0.8 N, at 1000 N/s 3.1-3.3 N: the tension is I / r^2 times the encoders' second
#: difference, so one count of 7.7 um is 1.2 N at 1 kHz).
DEFAULT_TENSION_RATE = 100.0


class DrumTensionObserver:
    """Cable tensions [N] from the reels' motion and the commanded torques (drum equation).

    Per reel i, in cable coordinates (l_i = encoder length [m], paying out positive), the state
    (l_i, l_dot_i, t_i) obeys m_r l_ddot = t - tau / r - (b / r^2) l_dot - (C / r) sign(l_dot),
    with m_r = I / r^2 the reel's reflected mass, b and C the viscous and Coulomb friction of
    ``spec.reel``; t is a random walk of RMS rate ``tension_rate`` [N/s]. The filter is the
    steady-state Kalman filter of that model discretised over ``dt`` (torque held, zero-order),
    with the encoder quantisation (variance q^2 / 12, q one count at the cable) as the
    measurement noise. The Coulomb term uses the sign of the estimated rate.

    Use: :meth:`reset` with the start lengths and tensions, then per period :meth:`update` with
    the encoder lengths of this period and the torques commanded over the last one; it returns
    the tension estimate at this period's sample.

    Args:
        spec: The device (reel, encoder, number of cables).
        dt: Control period [s].
        tension_rate: RMS rate of change of a tension [N/s] (the random walk's intensity): the
            larger, the faster and noisier the estimate.
    """

    def __init__(self, spec: DeviceSpec, dt: float = 1e-3, *,
                 tension_rate: float = DEFAULT_TENSION_RATE) -> None:
        from scipy.linalg import expm, solve_discrete_are

        if not (isinstance(dt, int | float) and math.isfinite(dt) and dt > 0):
            raise ConfigurationError("dt", dt, "a positive control period [s]")
        if not (isinstance(tension_rate, int | float) and math.isfinite(tension_rate)
                and tension_rate > 0):
            raise ConfigurationError("tension_rate", tension_rate, "a positive rate [N/s]")
        reel = spec.reel
        r = reel.radius
        self._m = spec.mechanism.n_cables
        self._r = r
        self._mr = reel.rotor_inertia / r**2
        self._coulomb = reel.coulomb_friction / r
        self._dt = float(dt)
        a = np.array([[0.0, 1.0, 0.0],
                      [0.0, -reel.viscous_friction / reel.rotor_inertia, 1.0 / self._mr],
                      [0.0, 0.0, 0.0]])
        b = np.array([[0.0], [-1.0 / (r * self._mr)], [0.0]])  # input: the torque [N m]
        big = np.zeros((4, 4))
        big[:3, :3] = a
        big[:3, 3:] = b
        e = expm(big * dt)
        self._a = e[:3, :3]
        self._b = e[:3, 3]
        # the Coulomb force enters like the torque, with -C / r per unit sign (force at the
        # cable): its input column is the torque's times C (torque units)
        self._bc = self._b * reel.coulomb_friction
        # process noise: the tension's increment over a period (RMS tension_rate sqrt(dt)),
        # taken at the period's start: its effect on (l, l_dot, t) at the period's end
        g = np.array([dt**2 / (2.0 * self._mr), dt / self._mr, 1.0])
        q = tension_rate**2 * dt * np.outer(g, g)
        count = 2.0 * math.pi * r / reel.encoder_counts_per_turn
        rn = np.array([[count**2 / 12.0]])
        c = np.array([[1.0, 0.0, 0.0]])
        p = solve_discrete_are(self._a.T, c.T, q, rn)
        s = c @ p @ c.T + rn
        self._gain = (p @ c.T / s).ravel()
        self._x = np.zeros((self._m, 3))

    @property
    def gain(self) -> NDArray[np.float64]:
        """The steady-state Kalman gain (on l [-], l_dot [1/s], t [N/m]), shape (3,)."""
        return self._gain.copy()

    def reset(self, lengths: ArrayLike, tensions: ArrayLike) -> None:
        """Start at rest at the encoder lengths [m] with the tensions [N] (m floats each)."""
        values = {}
        for name, v in (("lengths", lengths), ("tensions", tensions)):
            a = np.asarray(v, dtype=float)
            if a.shape != (self._m,) or not np.all(np.isfinite(a)):
                raise ConfigurationError(name, v, f"{self._m} finite floats")
            values[name] = a
        lengths, tensions = values["lengths"], values["tensions"]
        self._x[:, 0] = lengths
        self._x[:, 1] = 0.0
        self._x[:, 2] = tensions

    def update(self, lengths: Sequence[float], torques: Sequence[float]) -> NDArray[np.float64]:
        """One period: predict with the torques held over the last period [N m], correct with
        this period's encoder lengths [m]; the tension estimates [N], shape (m,)."""
        x = self._x
        tau = np.asarray(torques, dtype=float)
        sign = np.sign(x[:, 1])
        x[:] = x @ self._a.T + np.outer(tau, self._b) + np.outer(sign, self._bc)
        innovation = np.asarray(lengths, dtype=float) - x[:, 0]
        x += np.outer(innovation, self._gain)
        return x[:, 2].copy()

    @property
    def tensions(self) -> NDArray[np.float64]:
        """The present tension estimates [N], shape (m,)."""
        return self._x[:, 2].copy()


@dataclass(frozen=True)
class LoopPrediction:
    """What :func:`linearised_loop` predicts.

    Attributes:
        spectral_radius: Largest |eigenvalue| of the closed loop over one period (> 1:
            unstable).
        stable: spectral_radius <= 1 (to 1e-9).
        min_admittance_real: Least real part of the device's admittance seen by a force hand,
            (z - 1) p(z) / f(z) per period [m/N], over 0.3-499 Hz (< 0: not passive there).
        frequency: Where that least real part is [Hz].
        growth_frequency: Frequency of the least-damped closed-loop pole [Hz].
    """

    spectral_radius: float
    stable: bool
    min_admittance_real: float
    frequency: float
    growth_frequency: float


def _vertical_parameters(spec: DeviceSpec, dt: float, ea_factor: float) -> dict[str, float]:
    """The device reduced to the vertical axis at home (see :func:`linearised_loop`)."""
    from ..kinematics import holding_tensions, structure_stiffness
    from .controller import GRAVITY, default_velocity_gain

    mech = spec.mechanism
    p = spec.home_position()
    weight = (spec.platform.mass + spec.sensor.handle_mass) * GRAVITY
    t = holding_tensions(mech, p, (0.0, 0.0, -weight), spec.actuator.min_tension)
    ea = spec.cable_stiffness_ea
    k = structure_stiffness(mech, p, t, ea * ea_factor)
    k_z = 1.0 / np.linalg.inv(k)[2, 2]  # static condensation: x and y free
    jac = mech.jacobian(p)
    s2 = float(np.sum(jac[:, 2] ** 2)) * k_z / k[2, 2]
    reel = spec.reel
    r = reel.radius
    m_d = reel.rotor_inertia / r**2 * s2
    m_pl = spec.platform.mass
    m_red = m_pl * m_d / (m_pl + m_d)
    return {
        "k_z": k_z, "m_d": m_d, "b_d": reel.viscous_friction / r**2 * s2,
        "b_v": default_velocity_gain(spec, dt) / r * s2, "m_pl": m_pl,
        "m_h": spec.sensor.handle_mass, "c_s": 2.0 * spec.cable.damping_ratio
        * math.sqrt(k_z * m_red), "w_s": 2.0 * math.pi * spec.sensor.bandwidth,
    }


def linearised_loop(
    spec: DeviceSpec,
    stiffness: float,
    *,
    damping: float = 50.0,
    mass: float = 0.5,
    model_damping: float = 4.0,
    estimate: str = "filter",
    share: float = 1.0,
    filter_hz: float = 10.0,
    filter_order: int = 1,
    filter_damping: float = 1.0,
    ea_factor: float = 1.0,
    ea_margin: float = 1.02,
    hand: str = "force",
    drum_damping: float = 0.0,
    dt: float = 1e-3,
) -> LoopPrediction:
    """The stretch compensation's loop, linearised on the vertical axis at home.

    The plant: the platform (``platform.mass`` plus the handle, plus the hand's 1.5 kg with
    ``hand="impedance"``, which also adds its 300 N/m and 10 N s/m) on the structure's vertical
    stiffness K_z (static condensation of :func:`~cablehaptics.kinematics.structure_stiffness`,
    EA times ``ea_factor``: the true cables) with the cables' damping; the drums as one mass (the
    reels' reflected inertia times sum u_z^2, scaled to K_z), with their viscous friction; the
    sensor's first-order low-pass of the hand force less the handle's inertia. Coulomb friction
    and the cable's unilaterality are left out. The controller, per period dt: the wall
    -K_w x_hat on the model (mass m_p, damping c + c_w, integrated exactly), x_hat the drums'
    position plus the compensation's stretch estimate; the drums' force
    -f_s + share_in (m_pl + m_d) a + K_p / r (v - rate), the rate a count difference over the
    period (the default controller's ``full`` feed-forward, its inertial share above
    2e5 m_p / K_w).

    Args:
        spec: The device.
        stiffness: K_w [N/m]. damping: c_w [N s/m]. mass: m_p [kg]. model_damping: c [N s/m].
        estimate: The stretch estimate: ``"none"`` (no compensation), ``"filter"`` (the
            sensor's static distribution low-passed at ``filter_hz``, one period late, as the
            controller's kernel does), ``"sensor"`` (the same at this period, unfiltered),
            ``"truth"`` (the exact stretch: the handle's true position, what a perfect observer
            gives).
        share: The share of the estimated stretch applied (0: none, 1: all).
        filter_hz: The low-pass of ``"filter"`` [Hz].
        filter_order: 1, or 2 for two such first-order stages in cascade (critically damped).
        filter_damping: With two stages, the damping ratio zeta of the second-order low-pass
            of natural frequency ``filter_hz`` (1: the cascade; the controller's
            ``stretch_filter_damping``, :func:`._observer_kernels.cascade_update`).
        ea_factor: True EA / the spec's.
        ea_margin: The controller's EA_c / the spec's EA.
        hand: ``"force"`` (the press test's force source) or ``"impedance"`` (the strike's).
        drum_damping: c_a [N s/m]: the drums also get c_a (p_dot - x_r_dot), damping the
            stretch rate from the exact platform velocity (full-state feedback with a perfect
            observer; 0 in the controller).
        dt: Control period [s].
    """
    from scipy.linalg import expm

    if estimate not in ("none", "filter", "sensor", "truth"):
        raise ConfigurationError("estimate", estimate,
                                 "one of 'none', 'filter', 'sensor', 'truth'")
    if hand not in ("force", "impedance"):
        raise ConfigurationError("hand", hand, "'force' or 'impedance'")
    v = _vertical_parameters(spec, dt, ea_factor)
    k_zc = _vertical_parameters(spec, dt, ea_margin)["k_z"]
    m_hand, k_h, b_h = (1.5, 300.0, 10.0) if hand == "impedance" else (0.0, 0.0, 0.0)
    big_m = v["m_pl"] + v["m_h"] + m_hand
    m_r = v["m_h"] + m_hand
    k_z, c_s = v["k_z"], v["c_s"]
    # plant z = (p, p_dot, x_r, x_r_dot, f_s); inputs (u, f_a); spring force on the platform
    # F = K_z (x_r - p) + c_s (x_r_dot - p_dot)
    a = np.zeros((5, 5))
    b = np.zeros((5, 2))
    spring = np.array([-k_z, -c_s, k_z, c_s, 0.0])
    arm = np.array([-k_h, -b_h, 0.0, 0.0, 0.0])
    a[0, 1] = 1.0
    a[1] = (spring + arm) / big_m
    b[1, 1] = 1.0 / big_m
    a[2, 3] = 1.0
    a[3] = -spring / v["m_d"]
    a[3, 3] -= v["b_d"] / v["m_d"]
    b[3, 0] = 1.0 / v["m_d"]
    a[4] = v["w_s"] * (arm - m_r * a[1])
    a[4, 4] -= v["w_s"]
    b[4, 1] = v["w_s"] * (1.0 - m_r / big_m)
    aug = np.zeros((7, 7))
    aug[:5, :5] = a
    aug[:5, 5:] = b
    e = expm(aug * dt)
    ad, bd = e[:5, :5], e[:5, 5:]
    # closed loop X = (z, v, x_r of the last period, the filter's two stages)
    n = 9
    eye = np.eye(n)
    p, pd, xr, xrd, fs, vm, xrp, sh, sh2 = eye
    sh2_next = 0.0 * sh2
    rate_c = (model_damping + damping) / mass
    decay = math.exp(-rate_c * dt)
    gain = -math.expm1(-rate_c * dt) / (rate_c * mass)
    if estimate == "truth":
        stretch, sh_next = share * (p - xr), 0.0 * sh
    elif estimate == "sensor":
        stretch, sh_next = share * fs / k_zc, 0.0 * sh
    elif estimate == "filter":
        alpha = -math.expm1(-2.0 * math.pi * filter_hz * dt)
        sh_next = sh + alpha * (fs / k_zc - sh)
        stretch = share * sh
        if filter_order == 2:
            zeta = float(filter_damping)
            x = fs / k_zc
            if zeta < 1.0:  # the controller's exact discretisation (cascade_update)
                tau = 1.0 / (2.0 * math.pi * filter_hz * zeta)
                k = 1.0 / (zeta * zeta) - 1.0
                w = math.sqrt(k) / tau
                e, c = math.exp(-dt / tau), math.cos(w * dt)
                q = math.sin(w * dt) / (w * tau)
                a11, a12, a21, a22 = e * c, -e * k * q, e * q, e * c
                sh_next = a11 * sh + a12 * sh2 + (1.0 - a11 - a12) * x
                sh2_next = a21 * sh + a22 * sh2 + (1.0 - a21 - a22) * x
            else:
                sh2_next = sh2 + alpha * (sh - sh2)
            stretch = share * sh2
    else:
        stretch, sh_next = 0.0 * p, 0.0 * sh
    x_hat = xr + stretch
    v_next = decay * vm + gain * (fs - stiffness * x_hat)
    inertial = min(1.0, 2.0e5 * mass / stiffness) if stiffness > 0 else 1.0
    u = (-fs + inertial * (v["m_pl"] + v["m_d"]) * (v_next - vm) / dt
         + v["b_v"] * (v_next - (xr - xrp) / dt) + drum_damping * (pd - xrd))
    acl = np.zeros((n, n))
    bcl = np.zeros(n)
    acl[:5] = ad @ eye[:5] + np.outer(bd[:, 0], u)
    bcl[:5] = bd[:, 1]
    acl[5] = v_next
    acl[6] = xr
    acl[7] = sh_next
    acl[8] = sh2_next
    poles = np.linalg.eigvals(acl)
    worst = poles[np.argmax(np.abs(poles))]
    radius = float(abs(worst))
    growth_hz = float(abs(np.angle(worst)) / (2.0 * math.pi * dt))
    best = (math.inf, math.nan)
    out = np.zeros(n)
    out[0] = 1.0
    for f in np.geomspace(0.3, 0.499 / dt, 400):
        zz = np.exp(2j * math.pi * f * dt)
        h = out @ np.linalg.solve(zz * np.eye(n) - acl, bcl)
        best = min(best, (float(((zz - 1.0) * h).real), float(f)))
    return LoopPrediction(radius, radius <= 1.0 + 1e-9, best[0], best[1], growth_hz)


def stable_share(spec: DeviceSpec, stiffness: float, *, steps: int = 50, **options) -> float:
    """The largest share of the estimated stretch (0..1, on a grid of ``steps``) for which
    :func:`linearised_loop` (with ``options``) is stable; 0 if none is."""
    best = 0.0
    for k in range(steps + 1):
        s = k / steps
        if not linearised_loop(spec, stiffness, share=s, **options).stable:
            break
        best = s
    return best
