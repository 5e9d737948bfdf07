"""The low-level velocity loop G_c (eq. 21), its feed-forward, and the torque saturation (eq. 23).

Sign convention (stated once; it is that of :mod:`cablehaptics.device.spec`):

- rho_dot_i > 0 when cable i **pays out** (gets longer); the reel angle grows as cable pays out.
- A **positive motor torque winds cable in**, i.e. pulls; a tension t_i > 0 pulls too, and in
  steady state tau_i = radius * t_i. The reel obeys
  I theta_ddot = radius * t - tau - b theta_dot - tau_c sign(theta_dot).

Velocity law, eq. (21) in that convention:

    tau_i = K_p (rho_dot_i - rho_dot_d,i) [+ tau_ff,i]

A cable that pays out faster than desired is pulled harder, which slows it; one that reels in
faster than desired is pulled less, and the cable's tension pays it out. (The paper writes
tau = K_p (rho_dot_d - rho_dot) with the opposite torque sign.) With the reel alone, the loop is
I/radius rho_ddot = radius t - K_p (rho_dot - rho_dot_d): a first-order lag of time constant
I / (radius K_p) toward rho_dot_d; the opposite sign makes it diverge.

Saturation, eq. (23) plus the actuator limit:

    tau_s,i = min(max(tau_i, tau_min), tau_max),  tau_min = min_tension * radius

so that no cable is ever commanded below the minimum tension (a cable cannot push) or beyond the
motor's maximum torque. A torque that is not a number saturates to tau_min, the safe value.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
from numpy.typing import ArrayLike, NDArray

from ..config import finite_number as _scalar
from ..errors import ConfigurationError

__all__ = ["VelocityLoop", "saturate", "velocity_law"]


class VelocityLoop:
    """The per-cable P velocity law of eq. (21) followed by the saturation of eq. (23).

    Args:
        gain: K_p [N m s/m] (torque per cable-velocity error), > 0.
        min_torque: tau_min [N m], >= 0.
        max_torque: tau_max [N m], > tau_min.

    Raises:
        ConfigurationError: If a parameter is out of range.
    """

    def __init__(self, gain: float, min_torque: float, max_torque: float) -> None:
        self._gain = _scalar("velocity_gain", gain, "N m s/m", positive=True)
        self._min = _scalar("min_torque", min_torque, "N m", positive=False)
        self._max = _scalar("max_torque", max_torque, "N m", positive=True)
        if not self._max > self._min:
            raise ConfigurationError(
                "max_torque", max_torque, f"more than min_torque = {self._min:g} N m"
            )

    @property
    def gain(self) -> float:
        """K_p [N m s/m]."""
        return self._gain

    @property
    def min_torque(self) -> float:
        """tau_min [N m]."""
        return self._min

    @property
    def max_torque(self) -> float:
        """tau_max [N m]."""
        return self._max

    def torques(
        self,
        cable_velocities: ArrayLike,
        desired_cable_velocities: ArrayLike,
        feedforward: ArrayLike | None = None,
    ) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        """Unsaturated and saturated torques [N m], each shape (m,).

        Args:
            cable_velocities: Measured rho_dot [m/s], shape (m,), positive paying out.
            desired_cable_velocities: rho_dot_d [m/s], shape (m,).
            feedforward: tau_ff [N m], shape (m,), or ``None``.
        """
        tau = velocity_law(cable_velocities, desired_cable_velocities, self._gain, feedforward)
        return tau, saturate(tau, self._min, self._max)

    def torques_floats(
        self,
        cable_velocities: Sequence[float],
        desired_cable_velocities: Sequence[float],
    ) -> tuple[tuple[float, ...], tuple[float, ...]]:
        """Unsaturated and saturated torques on floats: the per-step code path (no checks)."""
        kp = self._gain
        lo = self._min
        hi = self._max
        raw = tuple(
            kp * (r - d) for r, d in zip(cable_velocities, desired_cable_velocities, strict=False)
        )
        return raw, tuple(
            (hi if t > hi else t) if t > lo else lo for t in raw  # eq. (23); NaN -> lo
        )


def velocity_law(
    cable_velocities: ArrayLike,
    desired_cable_velocities: ArrayLike,
    gain: float,
    feedforward: ArrayLike | None = None,
) -> NDArray[np.float64]:
    """Eq. (21) in our sign convention: tau = K_p (rho_dot - rho_dot_d) + tau_ff [N m].

    Args:
        cable_velocities: Measured rho_dot [m/s], shape (m,), positive when paying out.
        desired_cable_velocities: rho_dot_d [m/s], shape (m,).
        gain: K_p [N m s/m], > 0.
        feedforward: tau_ff [N m], shape (m,), or ``None``.

    Returns:
        Winding torques tau [N m] (positive pulls), shape (m,), before saturation.

    Raises:
        ConfigurationError: If the shapes differ, a value is not finite, or the gain is not
            positive.
    """
    rho_dot = _array("cable_velocities", cable_velocities, "m/s")
    desired = _array("desired_cable_velocities", desired_cable_velocities, "m/s")
    if desired.shape != rho_dot.shape:
        raise ConfigurationError(
            "desired_cable_velocities", desired.tolist(), f"{rho_dot.size} numbers [m/s]"
        )
    kp = _scalar("gain", gain, "N m s/m", positive=True)
    tau = kp * (rho_dot - desired)
    if feedforward is not None:
        ff = _array("feedforward", feedforward, "N m")
        if ff.shape != rho_dot.shape:
            raise ConfigurationError("feedforward", ff.tolist(), f"{rho_dot.size} numbers [N m]")
        tau = tau + ff
    return tau


def saturate(torques: ArrayLike, min_torque: float, max_torque: float) -> NDArray[np.float64]:
    """Eq. (23) with the actuator limit: min(max(tau, tau_min), tau_max) [N m], shape (m,).

    A NaN torque becomes tau_min (the safe value), +inf becomes tau_max.

    Raises:
        ConfigurationError: If the limits are not finite with min_torque < max_torque, or the
            torques are not a 1-D sequence of numbers.
    """
    lo = _scalar("min_torque", min_torque, "N m", positive=False)
    hi = _scalar("max_torque", max_torque, "N m", positive=True)
    if not hi > lo:
        raise ConfigurationError("max_torque", max_torque, f"more than min_torque = {lo:g} N m")
    try:
        tau = np.asarray(torques, dtype=float)
    except (TypeError, ValueError):
        raise ConfigurationError("torques", torques, "a sequence of numbers [N m]") from None
    if tau.ndim != 1:
        raise ConfigurationError("torques", torques, "a 1-D sequence of numbers [N m]")
    out = np.clip(tau, lo, hi)
    out[np.isnan(tau)] = lo
    return out



def _array(field: str, value, unit: str) -> NDArray[np.float64]:
    try:
        arr = np.asarray(value, dtype=float)
    except (TypeError, ValueError):
        raise ConfigurationError(field, value, f"a sequence of finite numbers [{unit}]") from None
    if arr.ndim != 1 or arr.size == 0 or not np.all(np.isfinite(arr)):
        raise ConfigurationError(field, value, f"a sequence of finite numbers [{unit}]")
    return arr
