"""The force sensor under the handle: inertia it picks up, bandwidth, bias, noise, saturation.

The sensor sits between the handle and the platform. The handle (mass m_h) moves with the
platform, so the force the sensor transmits, and reads, is the hand's force on the handle minus
the handle's inertial force: f_true = f_hand - m_h a (base frame [N], a the platform's
acceleration). Its static weight is taken as tared away. The reading is, in order:

1. a first-order low-pass at ``bandwidth`` f_c [Hz], discretised exactly for the step dt:
   y += (1 - exp(-2 pi f_c dt)) (f_true - y) (run at the physics rate in the lumped plant);
2. plus the constant ``bias`` [N] (base frame);
3. plus white Gaussian noise of standard deviation ``noise_std`` [N] per axis, one draw per
   read from a seeded generator;
4. clipped to [-range, range] on each axis (saturation).

Steps 2-4 are :func:`sensor_read`, a numba-compatible kernel on a flat float array (layout below),
so the simulated device runs it inside the plant's period kernel. The standard normals come from
``numpy.random.default_rng(seed)`` in blocks of :data:`NOISE_BLOCK` readings (3 floats each),
drawn in place into the array, so no control period pays for a large block. The stream is the
generator's, whatever the block size: reading k uses normals 3k, 3k + 1, 3k + 2 (the fused
simulation path draws many blocks in one call and gets the same numbers).

Buffer layout from offset s (``buffer_size()`` = 6 + 3 NOISE_BLOCK floats): ``s``: noise_std [N],
``s+1``: range [N], ``s+2..s+4``: bias (x, y, z) [N], ``s+5``: index of the next reading in the
block, then the block of standard normals (3 per reading).
"""

from __future__ import annotations

import math

import numpy as np

from ..device.spec import SensorSpec
from ._jit import maybe_jit

__all__ = [
    "NOISE_BLOCK",
    "SENSOR_NEXT",
    "SENSOR_NOISE",
    "ForceSensor",
    "lowpass_coefficient",
    "sensor_read",
]

#: Readings per block of noise drawn at once.
NOISE_BLOCK = 64

_STD, _RANGE, _BIAS, _NEXT, _NOISE = 0, 1, 2, 5, 6
#: Offsets in a sensor buffer of the index of the next noise sample, and of the noise block.
SENSOR_NEXT, SENSOR_NOISE = _NEXT, _NOISE


def buffer_size() -> int:
    """Floats in a sensor buffer (see the module docstring)."""
    return _NOISE + 3 * NOISE_BLOCK


@maybe_jit
def sensor_read(buf, s, fx, fy, fz):
    """The reading of the low-passed true force (fx, fy, fz) [N], base frame: bias, the next
    noise sample of the buffer at ``s`` (consumed) and saturation (numba-compatible)."""
    k = int(buf[s + _NEXT])
    z = s + _NOISE + 3 * k
    buf[s + _NEXT] = k + 1
    std = buf[s + _STD]
    lim = buf[s + _RANGE]
    low = -lim
    # bias folded into the noise first, then added to the force (as the readings always were)
    x = fx + (buf[z] * std + buf[s + _BIAS])
    y = fy + (buf[z + 1] * std + buf[s + _BIAS + 1])
    w = fz + (buf[z + 2] * std + buf[s + _BIAS + 2])
    return (
        lim if x > lim else (low if x < low else x),
        lim if y > lim else (low if y < low else y),
        lim if w > lim else (low if w < low else w),
    )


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
        buffer: A float64 array of ``buffer_size()`` to keep the parameters and the noise block
            in (the simulated device passes a view of its period array), or ``None``.
    """

    def __init__(
        self, spec: SensorSpec, seed: int = 0, buffer: np.ndarray | None = None
    ) -> None:
        self.spec = spec
        self._rng = np.random.default_rng(seed)
        buf = self.buffer = np.zeros(buffer_size()) if buffer is None else buffer
        buf[_STD] = float(spec.noise_std)
        buf[_RANGE] = float(spec.range)
        buf[_BIAS : _BIAS + 3] = [float(v) for v in spec.bias]
        self._block = buf[_NOISE : _NOISE + 3 * NOISE_BLOCK]
        #: Readings left in the current noise block.
        self.remaining = 0

    def draw(self) -> None:
        """Reserve the noise of the next reading, drawing a new block when the current one is
        used up: call once before each :func:`sensor_read` on :attr:`buffer`."""
        if self.remaining == 0:
            self._rng.standard_normal(out=self._block)
            self.buffer[_NEXT] = 0.0
            self.remaining = NOISE_BLOCK
        self.remaining -= 1

    def read(self, filtered: tuple[float, float, float]) -> tuple[float, float, float]:
        """The sensor's reading, base frame [N], from its low-passed true force [N]."""
        self.draw()
        x, y, z = sensor_read(self.buffer, 0, filtered[0], filtered[1], filtered[2])
        return (float(x), float(y), float(z))
