"""Moving objects: a scripted pose over time (a paddle, a moving wall, a turntable).

A :class:`Motion` moves an object from its pose at time 0 (its scene-file pose, the base pose
t_0, R_0) as

    t(tau) = t_0 + v tau + A (sin(2 pi f tau + phi) - sin(phi)),
    R(tau) = Rot(w tau + B (sin(2 pi f tau + phi) - sin(phi))) R_0,

with Rot the rotation of a rotation vector (axis times angle [rad], base frame), tau the scene
time (it advances by dt each control step from 0 at the controller's start). The kernels advance
it in the world step (:func:`._world.advance_motions`) and remap the proxy with it
(:func:`._world.remap_proxy`), so the moving surface cannot pass through the proxy.

In a scene file::

    [objects.motion]
    velocity = [0.0, 0.0, 0.0]            # v [m/s]
    amplitude = [0.0, 0.05, 0.0]          # A [m]
    frequency = 0.5                       # f [Hz]
    phase = 0.0                           # phi [rad]
    angular_velocity = [0.0, 0.0, 0.0]    # w [rad/s]
    angular_amplitude = [0.0, 0.0, 0.0]   # B [rad]
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import NDArray

from ..config import vector3
from ..errors import ConfigurationError
from ._layout import POSE
from ._world import M_SIZE
from .shape import rotation_matrix

__all__ = ["Motion"]

_ZERO = (0.0, 0.0, 0.0)


@dataclass(frozen=True)
class Motion:
    """A scripted motion (module docstring).

    Attributes:
        velocity: v [m/s], base frame.
        amplitude: A [m], base frame.
        frequency: f [Hz], >= 0.
        phase: phi [rad].
        angular_velocity: w [rad/s] (rotation-vector rate), base frame.
        angular_amplitude: B [rad] (rotation vector), base frame.
    """

    velocity: tuple[float, float, float] = _ZERO
    amplitude: tuple[float, float, float] = _ZERO
    frequency: float = 0.0
    phase: float = 0.0
    angular_velocity: tuple[float, float, float] = _ZERO
    angular_amplitude: tuple[float, float, float] = _ZERO

    def __post_init__(self) -> None:
        for name, unit in (
            ("velocity", "m/s"), ("amplitude", "m"), ("angular_velocity", "rad/s"),
            ("angular_amplitude", "rad"),
        ):
            object.__setattr__(self, name, vector3(name, getattr(self, name), unit))
        for name in ("frequency", "phase"):
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, int | float) or not math.isfinite(
                value
            ):
                raise ConfigurationError(name, value, "a finite number")
            object.__setattr__(self, name, float(value))
        if self.frequency < 0.0:
            raise ConfigurationError("frequency", self.frequency, "a frequency >= 0 [Hz]")

    @classmethod
    def from_table(cls, t: Any) -> Motion:
        """A motion from a scene file's ``[objects.motion]`` table."""
        out = cls(
            velocity=t.vector("velocity", _ZERO, unit="m/s", limit=1e3),
            amplitude=t.vector("amplitude", _ZERO, unit="m", limit=1e3),
            frequency=t.number("frequency", 0.0, unit="Hz", minimum=0.0),
            phase=t.number("phase", 0.0, unit="rad"),
            angular_velocity=t.vector("angular_velocity", _ZERO, unit="rad/s", limit=1e3),
            angular_amplitude=t.vector("angular_amplitude", _ZERO, unit="rad", limit=1e3),
        )
        t.finish()
        return out

    def to_dict(self) -> dict[str, Any]:
        return {
            "velocity": list(self.velocity),
            "amplitude": list(self.amplitude),
            "frequency": self.frequency,
            "phase": self.phase,
            "angular_velocity": list(self.angular_velocity),
            "angular_amplitude": list(self.angular_amplitude),
        }

    def pose(
        self, time: float, translation: Any, rotation: Any
    ) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        """The pose ``(t, R)`` at ``time`` [s] from the base pose (translation [m], R rows)."""
        s = math.sin(2.0 * math.pi * self.frequency * time + self.phase) - math.sin(self.phase)
        t = np.asarray(translation, float) + np.asarray(self.velocity) * time + np.asarray(
            self.amplitude
        ) * s
        w = np.asarray(self.angular_velocity) * time + np.asarray(self.angular_amplitude) * s
        return t, np.asarray(rotation_matrix(w)) @ np.asarray(rotation, float)

    def _block(self, row: list[float]) -> list[float]:
        """The motion's block of the packed scene (:mod:`._world`), from the object's row."""
        block = [0.0] * M_SIZE
        block[0:12] = row[POSE : POSE + 12]
        block[12:15] = self.velocity
        block[15:18] = self.amplitude
        block[18] = self.frequency
        block[19] = self.phase
        block[20:23] = self.angular_velocity
        block[23:26] = self.angular_amplitude
        return block
