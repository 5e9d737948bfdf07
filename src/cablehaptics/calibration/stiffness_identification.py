"""Identify the cables' axial stiffness EA on the device, from its own encoders and motors.

The idea. With m > 3 cables the platform has fewer degrees of freedom than there are cables, so
the tensions have a null space: changing the internal tension (the pretension t_ref of the force
feed-forward) changes every cable's tension while the net force on the platform stays the weight.
Each cable then stretches by Delta(t_i) rho_i / EA and its drum turns to make up for it, but no
platform motion can explain that pattern of length changes. The encoders read the free lengths,
l_i = rho_i(p) - t_i rho_i / EA + const_i (to first order in t / EA), so between two holds

    Delta l = J Delta p - Delta(t o rho) / EA,

and projecting on a vector n of the null space of J^T (n^T J = 0; for m = 4 the feed-forward's
null-space direction d = 1 - J (J^T J)^-1 J^T 1) removes the platform's motion, whatever it was:

    1 / EA = -(n . Delta l) / sum_i n_i rho_i Delta t_i.

(That is the first-order form; the estimate is refined with the exact free length of Hooke's law,
L = rho EA / (EA + t), which removes a bias of about 2 t / EA, 0.4 % at 40 N.)

Nothing but the device is needed: no held handle, no reference, no force sensor beyond the one the
controller already uses; the calibrated geometry enters only through J and rho at the pose, and
an error in it is common to both holds and cancels in the difference.

The procedure (:func:`identify_cable_stiffness`). Nobody holds the handle. An admittance
controller in free space (static feed-forward, stretch compensation off) holds the platform at
rest while its pretension alternates between ``low`` and ``high``; after each change it waits
``settle`` seconds, then averages the encoder lengths and the feed-forward tensions t_ff over
``hold`` seconds. At rest the velocity law adds nothing, so the cables carry t_ff (to the reels'
Coulomb friction, tau_c / radius: 0.2 N on the paper device, whose sign flips with the direction
of the change, so alternating up and down steps cancels it). Every step gives one estimate.

The uncertainty, one standard deviation, three parts in quadrature: the standard error of the
mean of the per-step estimates (their scatter holds the sensor noise and the platform's drift);
the encoders' quantisation (one count q on each of the two averaged readings bounds n . Delta l
by q sum |n_i|, uniform: q sum |n_i| / sqrt(6), relative to the measured n . Delta l, averaged
over the steps); and the reels' Coulomb friction, which may leave each tension off t_ff by up to
tau_c / radius (uniform, not averaged down: sum |n_i rho_i| tau_c / (radius |sum n_i rho_i
Delta t_i| sqrt(3))). With 20 N -> 60 N on the paper device the null-space stretch is about
4.6 mm per step, some 600 counts.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np

from ..errors import CalibrationError, ConfigurationError

__all__ = ["StiffnessIdentification", "identify_cable_stiffness"]


@dataclass(frozen=True)
class StiffnessIdentification:
    """The identified axial stiffness.

    Attributes:
        ea: Identified EA [N].
        uncertainty: One standard deviation of ``ea`` [N].
        estimates: EA of each pretension step [N].
        pretensions: The two reference tensions (low, high) [N].
        position: Mean platform position during the test, base frame [m], (3,).
        null_space_stretch: Mean |n . Delta l| per step, n of unit length [m].
    """

    ea: float
    uncertainty: float
    estimates: tuple[float, ...]
    pretensions: tuple[float, float]
    position: tuple[float, float, float]
    null_space_stretch: float

    @property
    def relative_uncertainty(self) -> float:
        """uncertainty / ea."""
        return self.uncertainty / self.ea

    def max_stretch(self, max_tension: float) -> float:
        """The spec's ``cable.max_stretch`` this EA means, max_tension / EA (max_tension [N])."""
        return float(max_tension) / self.ea

    def to_dict(self) -> dict[str, Any]:
        return {
            "ea_n": self.ea,
            "uncertainty_n": self.uncertainty,
            "relative_uncertainty": self.relative_uncertainty,
            "estimates_n": list(self.estimates),
            "pretensions_n": list(self.pretensions),
            "position_m": list(self.position),
            "null_space_stretch_m": self.null_space_stretch,
        }


def identify_cable_stiffness(
    device,
    spec,
    *,
    low: float = 20.0,
    high: float = 60.0,
    steps: int = 6,
    settle: float = 0.3,
    hold: float = 0.2,
    dt: float = 1e-3,
) -> StiffnessIdentification:
    """Run the pretension-step procedure on a device and identify EA (module docstring).

    Args:
        device: A :class:`~cablehaptics.device.Device` at rest at the pose of
            ``spec.initial_lengths`` (its encoders initialised there), nobody holding the
            handle. It is driven for steps x (settle + hold) seconds.
        spec: The device's spec (geometry, reels, actuator limits); its EA is not used.
        low, high: The two pretensions [N], within [t_min, t_max], high > low.
        steps: Number of pretension changes (each gives one estimate), >= 2.
        settle: Wait after each change [s].
        hold: Averaging window [s].
        dt: Control period [s].

    Raises:
        ConfigurationError: On bad parameters.
        CalibrationError: If the stretch is not visible (no null space, or no length change).
    """
    from ..control import AdmittanceController
    from ..environment import Scene

    m = spec.n_cables
    if m <= 3:
        raise CalibrationError(f"EA identification needs more than 3 cables, the device has {m}")
    if not (isinstance(steps, int) and steps >= 2):
        raise ConfigurationError("steps", steps, "an integer >= 2")
    if not (0.0 < low < high):
        raise ConfigurationError("high", high, f"a pretension above low = {low:g} N")
    for name, value in (("settle", settle), ("hold", hold), ("dt", dt)):
        if not (isinstance(value, int | float) and math.isfinite(value) and value > 0.0):
            raise ConfigurationError(name, value, "a positive duration [s]")
    ctrl = AdmittanceController(spec, Scene([], name="free"), dt=dt, pretension=low,
                                stretch_compensation=False)
    levels = [high if k % 2 else low for k in range(steps + 1)]  # low, high, low, ...
    n_settle = max(1, round(settle / dt))
    n_hold = max(1, round(hold / dt))
    mean_lengths, mean_tensions, positions = [], [], []
    for level in levels:
        ctrl.pretension = level
        acc_l = np.zeros(m)
        acc_t = np.zeros(m)
        acc_p = np.zeros(3)
        for k in range(n_settle + n_hold):
            lengths = device.read_cable_lengths()
            out = ctrl.step(lengths, device.read_cable_velocities(), device.read_force())
            device.command_torques(out.torques)
            if k >= n_settle:
                acc_l += lengths
                acc_t += out.feedforward_tensions
                acc_p += out.position
            device.advance(dt)
        mean_lengths.append(acc_l / n_hold)
        mean_tensions.append(acc_t / n_hold)
        positions.append(acc_p / n_hold)
    mech = spec.mechanism
    q = spec.reel.length_per_count
    tau_c = spec.reel.coulomb_friction / spec.reel.radius  # [N] of tension
    estimates, stretches, quant, friction = [], [], [], []
    for k in range(1, len(levels)):
        p = 0.5 * (positions[k] + positions[k - 1])
        jac = mech.jacobian(p)
        rho = mech.cable_lengths(p)
        n = _null_vector(jac)
        a, b = mean_tensions[k - 1], mean_tensions[k]
        dl = float(n @ (mean_lengths[k] - mean_lengths[k - 1]))
        dtr = float(n @ (rho * (b - a)))
        if dl == 0.0 or dtr == 0.0:
            raise CalibrationError(
                "EA identification: the pretension steps produced no null-space stretch "
                f"(n . dl = {dl:.3g} m, sum n rho dt = {dtr:.3g} N m)"
            )
        estimates.append(_exact_ea(-dtr / dl, n, rho, a, b, dl))
        stretches.append(abs(dl))
        quant.append(q * float(np.abs(n).sum()) / math.sqrt(6.0) / abs(dl))
        friction.append(tau_c * float(np.abs(n * rho).sum()) / abs(dtr))
    est = np.array(estimates)
    ea = float(est.mean())
    if not (ea > 0.0 and math.isfinite(ea)):
        raise CalibrationError(f"EA identification gave a non-physical EA = {ea:.4g} N")
    spread = float(est.std(ddof=1) / math.sqrt(est.size))
    quantisation = ea * float(np.mean(quant)) / math.sqrt(est.size)
    # friction: a bound, not averaged down (it need not cancel exactly between the steps)
    systematic = ea * float(np.mean(friction)) / math.sqrt(3.0)
    position = np.mean(positions, axis=0)
    return StiffnessIdentification(
        ea=ea,
        uncertainty=math.sqrt(spread**2 + quantisation**2 + systematic**2),
        estimates=tuple(float(v) for v in est),
        pretensions=(float(low), float(high)),
        position=(float(position[0]), float(position[1]), float(position[2])),
        null_space_stretch=float(np.mean(stretches)),
    )


def _exact_ea(ea: float, n, rho, a, b, dl: float) -> float:
    """Refine the linear estimate with the exact free length L = rho EA / (EA + t): solve
    n . Delta l = -sum_i n_i rho_i (b_i - a_i) EA / ((EA + a_i) (EA + b_i)) for EA by the
    fixed-point iteration (it contracts by about t / EA per pass)."""
    for _ in range(20):
        new = float(-(n * rho * (b - a) * ea * ea / ((ea + a) * (ea + b))).sum() / dl)
        if not math.isfinite(new) or abs(new - ea) <= 1e-12 * abs(ea):
            return new
        ea = new
    return ea


def _null_vector(jac: np.ndarray) -> np.ndarray:
    """A unit vector n with n^T J = 0 (the last left singular vector of J, m x 3)."""
    u, _, _ = np.linalg.svd(jac, full_matrices=True)
    n = u[:, -1]
    return n if n.sum() >= 0.0 else -n
