"""The force sensor under the handle: inertia it picks up, bandwidth, bias, noise, saturation.

The sensor sits between the handle and the platform. The handle (mass m_h) moves with the
platform, so the force the sensor transmits, and reads, is the hand's force on the handle minus
the handle's inertial force: f_true = f_hand - m_h a (base frame [N], a the platform's
acceleration). Its static weight is taken as tared away. The reading is, in order:

1. a first-order low-pass at ``bandwidth`` f_c [Hz], discretised exactly for the step dt:
   y += (1 - exp(-2 pi f_c dt)) (f_true - y) (run at the physics rate in the lumped plant);
2. plus the constant ``bias`` [N] (base frame);
3. plus white Gaussian noise of standard deviation ``noise_std`` [N] per axis, drawn at each
   read from a seeded generator;
4. clipped to [-range, range] on each axis (saturation).
"""

from __future__ import annotations

import math

import numpy as np

from ..device.spec import SensorSpec

__all__ = ["ForceSensor", "lowpass_coefficient"]

_NOISE_BLOCK = 4096


def lowpass_coefficient(bandwidth: float, dt: float) -> float:
    """Coefficient alpha = 1 - exp(-2 pi f_c dt) of the exact first-order low-pass step.

    Args:
        bandwidth: Cut-off frequency f_c [Hz].
        dt: Sampling step [s].
    """
    return 1.0 - math.exp(-2.0 * math.pi * bandwidth * dt)


class ForceSensor:
    """Bias, noise and saturation of the force sensor (the low-pass state lives in the plant).

    Args:
        spec: The sensor's parameters.
        seed: Seed of the noise generator.
    """

    def __init__(self, spec: SensorSpec, seed: int = 0) -> None:
        self.spec = spec
        self._rng = np.random.default_rng(seed)
        self._bias = tuple(spec.bias)
        self._std = float(spec.noise_std)
        self._range = float(spec.range)
        self._noise: list[tuple[float, float, float]] = []
        self._k = 0

    def read(self, filtered: tuple[float, float, float]) -> tuple[float, float, float]:
        """The sensor's reading, base frame [N], from its low-passed true force [N]."""
        k = self._k
        if k >= len(self._noise):
            bx, by, bz = self._bias
            block = self._rng.standard_normal((_NOISE_BLOCK, 3)) * self._std
            # bias folded into the noise block: one add per axis per read
            self._noise = [(x + bx, y + by, z + bz) for x, y, z in block.tolist()]
            k = 0
        n = self._noise[k]
        self._k = k + 1
        lim = self._range
        low = -lim
        x = filtered[0] + n[0]
        y = filtered[1] + n[1]
        z = filtered[2] + n[2]
        return (
            lim if x > lim else (low if x < low else x),
            lim if y > lim else (low if y < low else y),
            lim if z > lim else (low if z < low else z),
        )
