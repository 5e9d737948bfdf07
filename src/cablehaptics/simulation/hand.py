"""The human hand holding the handle: an arm impedance following a script, or a force script.

An impedance hand (``mode="position"``) is a mass-spring-damper in the base frame,

    f_hand = K (x_t(t) - p) + B (v_t(t) - p_dot) - m_hand p_ddot,

that pulls the handle toward a scripted target x_t(t) with velocity v_t(t). The hand's mass
moves with the handle (it grips it), so the plant adds m_hand to the moving mass and the sensor
reads f_hand minus the handle's own inertia. The arm's weight is carried by the person and does
not load the device. Defaults are mid-range published values for a relaxed-to-moderately
co-contracted human arm at the hand:

- stiffness K = 300 N/m: Mussa-Ivaldi, Hogan and Bizzi, "Neural, mechanical, and geometric factors
  subserving arm posture in humans", J. Neurosci. 5(10), 1985 (about 200-700 N/m); Tsuji,
  Morasso, Goto and Ito, "Human hand impedance characteristics during maintained posture",
  Biol. Cybern. 72, 1995 (about 100-600 N/m);
- damping B = 10 N s/m: Tsuji et al. 1995 (about 5-20 N s/m);
- mass m_hand = 1.5 kg: Tsuji et al. 1995 (about 1-2 kg of apparent hand mass).

A force hand (``mode="force"``) applies a scripted force f(t) [N] regardless of the motion: a
pure force source, without mass or impedance.

Scripts are any Python callable of time t [s] returning 3 floats (a target position [m] or a
force [N], base frame), a :class:`WaypointScript`, or a TOML file read by
:func:`load_hand_script`::

    # hand.toml
    mode = "position"          # "position" (impedance hand) or "force"
    relative = true            # positions are offsets from the device's start pose
    interpolation = "smooth"   # "linear", or "smooth" (minimum-jerk between waypoints)
    stiffness = 300.0          # [N/m], optional
    damping = 10.0             # [N s/m], optional
    mass = 1.5                 # [kg], optional
    [[waypoints]]
    t = 0.0                    # [s], strictly increasing
    position = [0.0, 0.0, 0.0] # [m] ("force = [...]" [N] in force mode)
    [[waypoints]]
    t = 1.0
    position = [0.1, 0.0, 0.0]

Before the first waypoint and after the last one the script holds the end value.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from ..config import Table, load_toml
from ..errors import ConfigurationError
from ._jit import maybe_jit

__all__ = [
    "DEFAULT_HAND_DAMPING",
    "DEFAULT_HAND_MASS",
    "DEFAULT_HAND_STIFFNESS",
    "HandModel",
    "WaypointScript",
    "load_hand_script",
    "waypoint_table",
    "waypoint_target",
]

#: Default arm stiffness at the hand [N/m] (Mussa-Ivaldi et al. 1985; Tsuji et al. 1995).
DEFAULT_HAND_STIFFNESS = 300.0
#: Default arm damping at the hand [N s/m] (Tsuji et al. 1995).
DEFAULT_HAND_DAMPING = 10.0
#: Default apparent hand mass [kg] (Tsuji et al. 1995).
DEFAULT_HAND_MASS = 1.5

Vector = tuple[float, float, float]
Script = Callable[[float], Sequence[float]]

_INTERPOLATIONS = ("linear", "smooth")
_MODES = ("position", "force")
_FD_STEP = 1e-5


class WaypointScript:
    """A piecewise trajectory through waypoints (positions [m] or forces [N], base frame).

    Args:
        times: Waypoint times [s], strictly increasing, at least one.
        values: One 3-vector per waypoint.
        interpolation: ``"linear"`` or ``"smooth"``: the minimum-jerk profile
            s = 10 u^3 - 15 u^4 + 6 u^5 between waypoints, at rest at every waypoint (Flash and
            Hogan, J. Neurosci. 5(7), 1985).

    Calling it at t gives the value; :meth:`rate` gives its exact time derivative.
    """

    def __init__(
        self,
        times: Sequence[float],
        values: Sequence[Sequence[float]],
        interpolation: str = "smooth",
    ) -> None:
        ts = [float(t) for t in times]
        if not ts or any(not math.isfinite(t) for t in ts):
            raise ConfigurationError("waypoints.t", list(times), "at least one finite time [s]")
        for i in range(1, len(ts)):
            if not ts[i] > ts[i - 1]:
                raise ConfigurationError(
                    f"waypoints[{i}].t", ts[i], f"a time > {ts[i - 1]:g} s (strictly increasing)"
                )
        if len(values) != len(ts):
            raise ConfigurationError(
                "waypoints", f"{len(values)} values", f"one 3-vector per time ({len(ts)})"
            )
        vals: list[Vector] = []
        for i, v in enumerate(values):
            if len(v) != 3 or any(not math.isfinite(float(x)) for x in v):
                raise ConfigurationError(f"waypoints[{i}]", list(v), "3 finite numbers")
            vals.append((float(v[0]), float(v[1]), float(v[2])))
        if interpolation not in _INTERPOLATIONS:
            raise ConfigurationError("interpolation", interpolation, f"one of {_INTERPOLATIONS}")
        self.times = ts
        self.values = vals
        self.interpolation = interpolation
        self._linear = interpolation == "linear"
        # per waypoint: its value a and the step d = b - a to the next one (zero for the last)
        self._steps = [
            (*a, b[0] - a[0], b[1] - a[1], b[2] - a[2])
            for a, b in zip(vals, vals[1:] + vals[-1:], strict=True)
        ]
        # the cached segment: waypoint index and the interval [lo, hi) of t it covers
        self._i = 0
        self._lo = math.inf
        self._hi = -math.inf

    def _segment(self, t: float) -> tuple[int, float, float]:
        """(i, s, ds/dt) at t: waypoint i, the profile s in [0, 1] towards waypoint i + 1, and its
        rate [1/s]. The last interior segment found is cached, so a monotone sweep in t (the
        plant's) costs one comparison per call instead of a search."""
        if self._lo <= t < self._hi:
            lo = self._i
        else:
            ts = self.times
            if t <= ts[0] or len(ts) == 1:
                return 0, 0.0, 0.0
            if t >= ts[-1]:
                return len(ts) - 2, 1.0, 0.0
            lo = self._i if t >= ts[self._i] else 0
            hi = len(ts) - 1
            while hi - lo > 1:
                mid = (lo + hi) // 2
                if ts[mid] <= t:
                    lo = mid
                else:
                    hi = mid
            self._i = lo
            # segment 0 excludes its start time (held, with zero rate, like t < ts[0])
            self._lo = ts[lo] if lo > 0 else math.nextafter(ts[0], math.inf)
            self._hi = ts[lo + 1]
        ts = self.times
        span = ts[lo + 1] - ts[lo]
        u = (t - ts[lo]) / span
        if self._linear:
            return lo, u, 1.0 / span
        s = u * u * u * (10.0 + u * (-15.0 + 6.0 * u))
        ds = 30.0 * u * u * (1.0 - u) * (1.0 - u) / span
        return lo, s, ds

    def __call__(self, t: float) -> Vector:
        """The value at time t [s]."""
        i, s, _ = self._segment(t)
        ax, ay, az, dx, dy, dz = self._steps[i]
        return (ax + s * dx, ay + s * dy, az + s * dz)

    def rate(self, t: float) -> Vector:
        """The time derivative at t [unit/s]."""
        i, _, ds = self._segment(t)
        _, _, _, dx, dy, dz = self._steps[i]
        return (ds * dx, ds * dy, ds * dz)

    def evaluate(self, t: float) -> tuple[float, float, float, float, float, float]:
        """The value and its time derivative at t [s] in one call: ``(*self(t), *self.rate(t))``."""
        i, s, ds = self._segment(t)
        ax, ay, az, dx, dy, dz = self._steps[i]
        return (ax + s * dx, ay + s * dy, az + s * dz, ds * dx, ds * dy, ds * dz)

    def shifted(self, origin: Sequence[float]) -> WaypointScript:
        """The same script with every value offset by ``origin``."""
        ox, oy, oz = (float(v) for v in origin)
        vals = [(x + ox, y + oy, z + oz) for x, y, z in self.values]
        return WaypointScript(self.times, vals, self.interpolation)


def _axes(name: str, value: float | Sequence[float], unit: str) -> Vector:
    if isinstance(value, int | float) and not isinstance(value, bool):
        vals = (float(value),) * 3
    else:
        try:
            vals = tuple(float(v) for v in value)  # type: ignore[union-attr]
        except (TypeError, ValueError):
            vals = ()
    if len(vals) != 3 or any(not math.isfinite(v) or v < 0.0 for v in vals):
        raise ConfigurationError(
            name, value, f"a non-negative number or 3 non-negative numbers (x, y, z) [{unit}]"
        )
    return vals  # type: ignore[return-value]


@dataclass(frozen=True)
class HandModel:
    """A scripted human hand on the handle.

    Attributes:
        script: Callable of time t [s] giving the target position x_t [m] (position mode) or the
            applied force [N] (force mode), base frame.
        mode: ``"position"`` (impedance hand) or ``"force"`` (force source).
        stiffness: Arm stiffness K per base axis (x, y, z) [N/m]; a number means isotropic.
        damping: Arm damping B per base axis [N s/m].
        mass: Apparent hand mass that moves with the handle [kg] (position mode only).
        relative: Whether script positions are offsets from the device's start pose.
    """

    script: Script
    mode: str = "position"
    stiffness: Any = DEFAULT_HAND_STIFFNESS
    damping: Any = DEFAULT_HAND_DAMPING
    mass: float = DEFAULT_HAND_MASS
    relative: bool = False
    _origin: Vector = field(default=(0.0, 0.0, 0.0), repr=False)

    def __post_init__(self) -> None:
        if self.mode not in _MODES:
            raise ConfigurationError("hand.mode", self.mode, f"one of {list(_MODES)}")
        if not callable(self.script):
            raise ConfigurationError(
                "hand.script", self.script, "a callable of time t [s] returning 3 floats"
            )
        object.__setattr__(self, "stiffness", _axes("hand.stiffness", self.stiffness, "N/m"))
        object.__setattr__(self, "damping", _axes("hand.damping", self.damping, "N s/m"))
        if (
            not isinstance(self.mass, int | float)
            or isinstance(self.mass, bool)
            or not math.isfinite(self.mass)
            or self.mass < 0.0
        ):
            raise ConfigurationError("hand.mass", self.mass, "a non-negative number [kg]")
        object.__setattr__(self, "mass", float(self.mass) if self.mode == "position" else 0.0)
        value = self.script(0.0)
        if len(value) != 3 or not all(math.isfinite(float(v)) for v in value):
            raise ConfigurationError(
                "hand.script", list(value), "a callable returning 3 finite floats at t = 0"
            )
        object.__setattr__(self, "_sampler", self._make_sampler())

    # ------------------------------------------------------------------ constructors
    @classmethod
    def following(
        cls,
        target: Script | Sequence[tuple[float, Sequence[float]]],
        *,
        stiffness: Any = DEFAULT_HAND_STIFFNESS,
        damping: Any = DEFAULT_HAND_DAMPING,
        mass: float = DEFAULT_HAND_MASS,
        relative: bool = False,
        interpolation: str = "smooth",
    ) -> HandModel:
        """An impedance hand tracking ``target``: a callable, or ``[(t, (x, y, z)), ...]``."""
        return cls(_script(target, interpolation), "position", stiffness, damping, mass, relative)

    @classmethod
    def pushing(
        cls,
        force: Script | Sequence[tuple[float, Sequence[float]]],
        *,
        interpolation: str = "linear",
    ) -> HandModel:
        """A force hand applying ``force`` [N]: a callable, or ``[(t, (fx, fy, fz)), ...]``."""
        return cls(_script(force, interpolation), "force", 0.0, 0.0, 0.0)

    @classmethod
    def holding(cls, position: Sequence[float] | None = None, **impedance: Any) -> HandModel:
        """An impedance hand holding still at ``position`` [m] (default: the start pose)."""
        if position is None:
            return cls.following(lambda t: (0.0, 0.0, 0.0), relative=True, **impedance)
        p = tuple(float(v) for v in position)
        return cls.following(lambda t: p, **impedance)

    def bound(self, start_position: Sequence[float]) -> HandModel:
        """This hand placed at a device whose start pose is ``start_position`` [m]."""
        origin = tuple(float(v) for v in start_position) if self.relative else (0.0, 0.0, 0.0)
        return HandModel(
            self.script, self.mode, self.stiffness, self.damping, self.mass, self.relative,
            origin,  # type: ignore[arg-type]
        )

    # ------------------------------------------------------------------ evaluation
    def target(self, t: float) -> Vector:
        """Target position [m] (position mode) or force [N] (force mode) at t [s], base frame."""
        v = self.script(t)
        o = self._origin
        return (float(v[0]) + o[0], float(v[1]) + o[1], float(v[2]) + o[2])

    def target_rate(self, t: float) -> Vector:
        """Time derivative of :meth:`target` [m/s or N/s]: exact for waypoints, else by finite
        differences."""
        rate = getattr(self.script, "rate", None)
        if rate is not None:
            return rate(t)
        a = self.script(t + _FD_STEP)
        b = self.script(t - _FD_STEP)
        h = 0.5 / _FD_STEP
        return ((a[0] - b[0]) * h, (a[1] - b[1]) * h, (a[2] - b[2]) * h)

    def target_and_rate(self, t: float) -> tuple[float, float, float, float, float, float]:
        """:meth:`target` and :meth:`target_rate` at t [s] in one call, base frame (6 floats);
        in force mode the force [N] and three zeros (a force hand has no rate input). This is
        what the plant evaluates once per control period."""
        return self._sampler(t)  # type: ignore[attr-defined, no-any-return]

    def _make_sampler(self) -> Callable[[float], tuple[float, ...]]:
        ox, oy, oz = self._origin
        script = self.script
        if self.mode == "force":

            def force_only(t: float) -> tuple[float, ...]:
                v = script(t)
                return (float(v[0]) + ox, float(v[1]) + oy, float(v[2]) + oz, 0.0, 0.0, 0.0)

            return force_only
        if isinstance(script, WaypointScript):
            evaluate = script.evaluate

            def waypoints(t: float) -> tuple[float, ...]:
                x, y, z, vx, vy, vz = evaluate(t)
                return (x + ox, y + oy, z + oz, vx, vy, vz)

            return waypoints

        def generic(t: float) -> tuple[float, ...]:
            return self.target(t) + self.target_rate(t)

        return generic

    def force(
        self,
        t: float,
        position: Sequence[float],
        velocity: Sequence[float],
        acceleration: Sequence[float] = (0.0, 0.0, 0.0),
    ) -> Vector:
        """Force of the hand on the handle, base frame [N].

        Args:
            t: Time [s].
            position: Handle position p, base frame [m].
            velocity: Handle velocity, base frame [m/s].
            acceleration: Handle acceleration, base frame [m/s^2] (for the hand's inertia).
        """
        if self.mode == "force":
            return self.target(t)
        x = self.target(t)
        v = self.target_rate(t)
        k, b, m = self.stiffness, self.damping, self.mass
        return tuple(
            k[i] * (x[i] - position[i]) + b[i] * (v[i] - velocity[i]) - m * acceleration[i]
            for i in range(3)
        )  # type: ignore[return-value]


# waypoint table layout (from offset w): n, linear flag, force flag, origin (3), cached segment
# i and the end time of its interval, then the times (n) and per waypoint a (3), b - a (3)
_WN, _WLIN, _WFORCE, _WORIGIN, _WSEG, _WHI, _WTIMES = 0, 1, 2, 3, 6, 7, 8


def waypoint_table(hand: HandModel) -> list[float] | None:
    """The hand's script as a flat table for :func:`waypoint_target`, or ``None`` if its script
    is not a :class:`WaypointScript` (``8 + 7 n`` floats for n waypoints)."""
    script = hand.script
    if not isinstance(script, WaypointScript):
        return None
    table = [float(len(script.times)), float(script._linear), float(hand.mode == "force")]
    table += [*hand._origin, 0.0, -math.inf, *script.times]
    for step in script._steps:
        table += step
    return table


@maybe_jit
def waypoint_target(buf, w, t, out):
    """The hand's target and rate at t [s] from the table at ``buf[w]`` into ``buf[out : out +
    6]``: :meth:`HandModel.target_and_rate` in numba, the same operations in the same order
    (so the same floats), caching the segment in the table."""
    n = int(buf[w + _WN])
    tt = w + _WTIMES
    i = int(buf[w + _WSEG])
    interior = True
    s = 0.0
    ds = 0.0
    if not (t < buf[w + _WHI] and (t >= buf[tt + i] if i > 0 else t > buf[tt])):
        if t <= buf[tt] or n == 1:
            i = 0
            interior = False
        elif t >= buf[tt + n - 1]:
            i = n - 2
            interior = False
            s = 1.0
        else:
            lo = i if t >= buf[tt + i] else 0
            hi = n - 1
            while hi - lo > 1:
                mid = (lo + hi) // 2
                if buf[tt + mid] <= t:
                    lo = mid
                else:
                    hi = mid
            i = lo
            buf[w + _WSEG] = i
            buf[w + _WHI] = buf[tt + i + 1]
    if interior:
        span = buf[tt + i + 1] - buf[tt + i]
        u = (t - buf[tt + i]) / span
        if buf[w + _WLIN] > 0.5:
            s = u
            ds = 1.0 / span
        else:
            s = u * u * u * (10.0 + u * (-15.0 + 6.0 * u))
            ds = 30.0 * u * u * (1.0 - u) * (1.0 - u) / span
    a = tt + n + 6 * i
    o = w + _WORIGIN
    buf[out] = (buf[a] + s * buf[a + 3]) + buf[o]
    buf[out + 1] = (buf[a + 1] + s * buf[a + 4]) + buf[o + 1]
    buf[out + 2] = (buf[a + 2] + s * buf[a + 5]) + buf[o + 2]
    if buf[w + _WFORCE] > 0.5:
        buf[out + 3] = 0.0
        buf[out + 4] = 0.0
        buf[out + 5] = 0.0
    else:
        buf[out + 3] = ds * buf[a + 3]
        buf[out + 4] = ds * buf[a + 4]
        buf[out + 5] = ds * buf[a + 5]


def _script(target: Any, interpolation: str) -> Script:
    if callable(target):
        return target
    try:
        times = [float(t) for t, _ in target]
        values = [tuple(v) for _, v in target]
    except (TypeError, ValueError) as exc:
        raise ConfigurationError(
            "hand.script", target, "a callable of t, or a list of (t, (x, y, z)) waypoints"
        ) from exc
    return WaypointScript(times, values, interpolation)


#: Largest |waypoint time| of a hand script [s] (a day).
MAX_SCRIPT_TIME = 86400.0
#: Largest |force| component of a force script [N]: beyond what a hand can push.
MAX_HAND_FORCE = 2000.0


def load_hand_script(path: str | Path) -> HandModel:
    """Read a hand script TOML file (format in the module docstring).

    Raises:
        ConfigurationError: Naming the file and the first bad field.
    """
    source = str(path)
    root = Table(load_toml(path), "", source)
    mode = root.string("mode", "position", choices=_MODES)
    relative = root.raw("relative", False)
    if not isinstance(relative, bool):
        raise root.error("relative", relative, "true or false")
    interpolation = root.string(
        "interpolation", "smooth" if mode == "position" else "linear", choices=_INTERPOLATIONS
    )
    stiffness = _number_or_vector(root, "stiffness", DEFAULT_HAND_STIFFNESS, "N/m")
    damping = _number_or_vector(root, "damping", DEFAULT_HAND_DAMPING, "N s/m")
    mass = root.number("mass", DEFAULT_HAND_MASS, unit="kg", minimum=0.0, maximum=100.0)
    key = "position" if mode == "position" else "force"
    unit = "m" if mode == "position" else "N"
    tables = root.tables("waypoints")
    if not tables:
        raise root.error("waypoints", "<missing>", "at least one [[waypoints]] table")
    times: list[float] = []
    values: list[Vector] = []
    for i, wp in enumerate(tables):
        t = wp.number("t", unit="s", minimum=-MAX_SCRIPT_TIME, maximum=MAX_SCRIPT_TIME)
        if times and not t > times[-1]:
            raise wp.error("t", t, f"a time > {times[-1]:g} s (waypoint times strictly increase)")
        times.append(t)
        values.append(wp.vector(key, unit=unit, limit=MAX_HAND_FORCE if key == "force" else 1e3))
        wp.finish()
        del i
    root.finish()
    script = WaypointScript(times, values, interpolation)
    try:
        return HandModel(script, mode, stiffness, damping, mass, relative)
    except ConfigurationError as exc:
        raise ConfigurationError(exc.field, exc.value, exc.expected, source=source) from None


def _number_or_vector(root: Table, key: str, default: float, unit: str) -> Any:
    value = root.raw(key, default)
    top = 1e5 if unit == "N/m" else 1e4  # plausible arm stiffness [N/m] and damping [N s/m]
    if isinstance(value, list):
        return root.vector(key, length=3, unit=unit, limit=top)
    return root.number(key, default, unit=unit, minimum=0.0, maximum=top)
