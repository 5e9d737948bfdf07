"""A person's hand: the impedance hand following a target the viewer moves.

The raw target (the draggable gizmo, keyboard nudges, a reset) can jump. The hand must not: a
0.2 m jump of an impedance hand's target would be a 60 N step of force at 300 N/m. So the hand
follows a smoothed target x_s, a critically damped second-order filter of the raw target r with
a speed and an acceleration limit::

    a = clip(w^2 (r - x_s) - 2 w v_s,  |a| <= a_max),   v_s += a h,  |v_s| <= v_max,
    x_s += v_s h

integrated in steps h <= 1 ms of the simulated time it is called at. Critically damped: a step
of r is followed without overshoot; the limits bound how fast the hand's force can build up
(|d f / dt| <= K v_max for a hand of stiffness K). :class:`LiveTarget` is a callable script for
:meth:`~cablehaptics.simulation.HandModel.following` with an exact :meth:`LiveTarget.rate`
(the plant calls it once per control period, at increasing times).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import Any

from ..errors import ConfigurationError

__all__ = ["DEFAULT_BANDWIDTH", "DEFAULT_MAX_ACCELERATION", "DEFAULT_MAX_SPEED", "LiveTarget",
           "live_hand"]

#: Natural frequency w of the target filter [rad/s] (a 0.5 s settling time, like a reach).
DEFAULT_BANDWIDTH = 12.0
#: Speed limit of the smoothed target [m/s] (a brisk but ordinary hand motion).
DEFAULT_MAX_SPEED = 0.5
#: Acceleration limit of the smoothed target [m/s^2].
DEFAULT_MAX_ACCELERATION = 4.0
_H = 1e-3


class LiveTarget:
    """A smoothed, rate-limited target the hand follows; :meth:`set_target` moves its goal.

    Args:
        start: The start pose of the target (the handle's start), base frame [m].
        bandwidth: Natural frequency w of the critically damped filter [rad/s].
        max_speed: Speed limit of the smoothed target [m/s].
        max_acceleration: Acceleration limit [m/s^2].

    Raises:
        ConfigurationError: On a malformed start or a non-positive limit.
    """

    def __init__(
        self,
        start: Sequence[float],
        *,
        bandwidth: float = DEFAULT_BANDWIDTH,
        max_speed: float = DEFAULT_MAX_SPEED,
        max_acceleration: float = DEFAULT_MAX_ACCELERATION,
    ) -> None:
        p = _vec3("start", start)
        for name, value in (("bandwidth", bandwidth), ("max_speed", max_speed),
                            ("max_acceleration", max_acceleration)):
            if isinstance(value, bool) or not isinstance(value, int | float) or not (
                math.isfinite(value) and value > 0
            ):
                raise ConfigurationError(f"hand.{name}", value, "a positive number")
        self.home = p
        self.w = float(bandwidth)
        self.max_speed = float(max_speed)
        self.max_acceleration = float(max_acceleration)
        self._goal = list(p)
        self._x = list(p)
        self._v = [0.0, 0.0, 0.0]
        self._t = 0.0

    # ------------------------------------------------------------------ the goal
    def set_target(self, target: Sequence[float]) -> None:
        """Move the raw target to ``target`` [m], base frame (takes effect from the next call)."""
        self._goal[:] = _vec3("target", target)

    @property
    def goal(self) -> tuple[float, float, float]:
        """The raw target [m], base frame."""
        g = self._goal
        return (g[0], g[1], g[2])

    @property
    def position(self) -> tuple[float, float, float]:
        """The smoothed target at the last time it was evaluated [m], base frame."""
        x = self._x
        return (x[0], x[1], x[2])

    # ------------------------------------------------------------------ the script
    def __call__(self, t: float) -> tuple[float, float, float]:
        """The smoothed target at time t [s] (advanced from the last call; an earlier or equal
        t returns the current value)."""
        if t > self._t:
            self._advance(t)
        x = self._x
        return (x[0], x[1], x[2])

    def rate(self, t: float) -> tuple[float, float, float]:
        """The smoothed target's velocity at t [m/s], base frame."""
        if t > self._t:
            self._advance(t)
        v = self._v
        return (v[0], v[1], v[2])

    def _advance(self, t: float) -> None:
        span = t - self._t
        n = max(1, math.ceil(span / _H - 1e-9))
        h = span / n
        w = self.w
        w2 = w * w
        vmax = self.max_speed
        amax = self.max_acceleration
        x, v, g = self._x, self._v, self._goal
        for _ in range(n):
            ax = w2 * (g[0] - x[0]) - 2.0 * w * v[0]
            ay = w2 * (g[1] - x[1]) - 2.0 * w * v[1]
            az = w2 * (g[2] - x[2]) - 2.0 * w * v[2]
            na = math.sqrt(ax * ax + ay * ay + az * az)
            if na > amax:
                s = amax / na
                ax *= s
                ay *= s
                az *= s
            vx = v[0] + ax * h
            vy = v[1] + ay * h
            vz = v[2] + az * h
            nv = math.sqrt(vx * vx + vy * vy + vz * vz)
            if nv > vmax:
                s = vmax / nv
                vx *= s
                vy *= s
                vz *= s
            v[0], v[1], v[2] = vx, vy, vz
            x[0] += vx * h
            x[1] += vy * h
            x[2] += vz * h
        self._t = t


def live_hand(target: LiveTarget, **impedance: Any) -> Any:
    """An impedance :class:`~cablehaptics.simulation.HandModel` following ``target``
    (absolute positions; ``impedance``: ``stiffness``, ``damping``, ``mass``)."""
    from ..simulation import HandModel

    return HandModel.following(target, **impedance)


def _vec3(name: str, value: Any) -> tuple[float, float, float]:
    try:
        v = tuple(float(x) for x in value)
    except (TypeError, ValueError):
        v = ()
    if len(v) != 3 or not all(math.isfinite(x) for x in v):
        raise ConfigurationError(name, value, "3 finite numbers [m]")
    return v  # type: ignore[return-value]
