"""Incremental encoders: cable length quantised in counts, and the drive's velocity estimate.

Each reel carries an incremental encoder with ``encoder_counts_per_turn`` counts per drum turn,
that is ``length_per_count`` = 2 pi radius / counts of cable per count (7.7 um on the paper's
device). It is initialised (count 0) at the start pose, where the device's initial lengths are the
true geometric cable lengths; it then counts the cable paid out by the drum:

    count = floor(paid_out / length_per_count) + jump,  reading = rho_0 + count * length_per_count,

so the reading is within one count below the initial length plus the paid-out length (cable
stretch under tension is not seen by the encoder, as on the real device). ``jump`` is an offset
in counts, zero unless an ``encoder_jump`` fault was injected.

Velocity estimate: like a drive that differentiates counts once per control period (the
M-method), rho_dot = (count_k - count_{k-1}) length_per_count / control_dt, optionally smoothed by
a first-order low-pass of cut-off ``velocity_filter_hz`` at the control rate. Its resolution is
one count per period (7.7 mm/s at 1 kHz on the paper's device).

The counting is :func:`sample_encoders`, a numba-compatible kernel on a flat float array (layout
below), so the simulated device runs it inside the plant's period kernel; :class:`Encoders` is
the same kernel on an array of its own.

Buffer layout for m encoders, from offset e (``buffer_size(m)`` = 4 + 6 m floats):
``e``: length per count [m], ``e+1``: its inverse [1/m], ``e+2``: length per count / control_dt
[m/s], ``e+3``: velocity low-pass coefficient (1 without a filter), then per encoder the initial
lengths (m) [m], the jump offsets (m) [counts], the latched counts without jumps (m), the counts
seen at the previous sample (m), and the readings: lengths (m) [m], velocity estimates (m) [m/s].
Counts are stored as floats (exact below 2^53).
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np

from ._jit import maybe_jit

__all__ = ["Encoders", "encoders_jump", "encoders_sample"]

# buffer layout (offsets from e; per-encoder arrays of m each follow from _INITIAL)
_LPC, _INV, _SCALE, _ALPHA, _INITIAL = 0, 1, 2, 3, 4


def buffer_size(m: int) -> int:
    """Floats in the buffer of m encoders (see the module docstring)."""
    return _INITIAL + 6 * m


def readings_offset(m: int) -> int:
    """Offset of the readings, lengths (m) then velocities (m), within an encoder buffer."""
    return _INITIAL + 4 * m


@maybe_jit
def encoders_sample(buf, e, paid, p0, m):
    """Latch the m encoders (buffer at ``e``) for the cable paid out ``paid[p0 + i]`` [m] since
    initialisation: counts, lengths and count-difference velocities, in place (once a period)."""
    lpc = buf[e + _LPC]
    inv = buf[e + _INV]
    scale = buf[e + _SCALE]
    alpha = buf[e + _ALPHA]
    ini = e + _INITIAL
    jmp = ini + m
    cnt = jmp + m
    prv = cnt + m
    lng = prv + m
    vel = lng + m
    for i in range(m):
        c = math.floor(paid[p0 + i] * inv)
        seen = c + buf[jmp + i]
        v = buf[vel + i]
        buf[vel + i] = v + alpha * ((seen - buf[prv + i]) * scale - v)
        buf[prv + i] = seen
        buf[cnt + i] = c
        buf[lng + i] = buf[ini + i] + seen * lpc


@maybe_jit
def encoders_jump(buf, e, m, cable, counts):
    """Offset encoder ``cable``'s count by ``counts`` (a fault): its length reading changes at
    once, its velocity estimate at the next sample."""
    ini = e + _INITIAL
    jmp = ini + m
    cnt = jmp + m
    lng = cnt + 2 * m
    buf[jmp + cable] += counts
    buf[lng + cable] = buf[ini + cable] + (buf[cnt + cable] + buf[jmp + cable]) * buf[e + _LPC]


def encoders_init(
    buf: np.ndarray,
    e: int,
    initial_lengths: Sequence[float],
    length_per_count: float,
    control_dt: float,
    velocity_filter_hz: float | None,
) -> None:
    """Initialise an encoder buffer at offset ``e``: counts 0, readings the initial lengths."""
    m = len(initial_lengths)
    buf[e : e + buffer_size(m)] = 0.0
    buf[e + _LPC] = length_per_count
    buf[e + _INV] = 1.0 / length_per_count
    buf[e + _SCALE] = length_per_count / control_dt
    if velocity_filter_hz is None:
        buf[e + _ALPHA] = 1.0
    else:
        buf[e + _ALPHA] = 1.0 - math.exp(-2.0 * math.pi * velocity_filter_hz * control_dt)
    ini = e + _INITIAL
    buf[ini : ini + m] = initial_lengths
    lng = e + readings_offset(m)
    buf[lng : lng + m] = initial_lengths


class Encoders:
    """The m encoders of a device.

    Args:
        initial_lengths: Cable lengths at initialisation rho_i0 [m], the true lengths at the start
            pose.
        length_per_count: Cable length per encoder count [m].
        control_dt: Control period over which counts are differenced [s].
        velocity_filter_hz: Cut-off of an extra first-order low-pass on the velocity estimate
            [Hz], or ``None`` for the plain count difference.
        buffer: A float64 array of ``buffer_size(m)`` to keep the state in (the simulated device
            passes a view of its period array), or ``None`` for one of its own.
    """

    def __init__(
        self,
        initial_lengths: Sequence[float],
        length_per_count: float,
        control_dt: float,
        velocity_filter_hz: float | None = None,
        buffer: np.ndarray | None = None,
    ) -> None:
        self.initial_lengths = [float(v) for v in initial_lengths]
        self.length_per_count = float(length_per_count)
        self.control_dt = float(control_dt)
        m = self.m = len(self.initial_lengths)
        self.buffer = np.zeros(buffer_size(m)) if buffer is None else buffer
        encoders_init(
            self.buffer, 0, self.initial_lengths, self.length_per_count, self.control_dt,
            velocity_filter_hz,
        )

    def sample(self, paid_out: Sequence[float]) -> None:
        """Latch the counts for cable paid out since initialisation [m] (once per period)."""
        encoders_sample(self.buffer, 0, np.asarray(paid_out, dtype=float), 0, self.m)

    def jump(self, cable: int, size: float) -> None:
        """Offset cable ``cable``'s count by ``size`` [m], rounded to whole counts (a fault).

        The readings change at once; the velocity estimate sees the jump at the next sample.
        """
        encoders_jump(self.buffer, 0, self.m, cable, float(round(size / self.length_per_count)))

    def _ints(self, k: int) -> list[int]:
        o = _INITIAL + k * self.m
        return [int(v) for v in self.buffer[o : o + self.m].tolist()]

    @property
    def jumps(self) -> list[int]:
        """Count offsets of injected ``encoder_jump`` faults, per encoder."""
        return self._ints(1)

    @property
    def counts(self) -> list[int]:
        """Latched counts since initialisation, jumps included."""
        return [c + j for c, j in zip(self._ints(2), self._ints(1), strict=True)]

    def lengths(self) -> list[float]:
        """Encoder cable lengths rho_i [m]."""
        o = readings_offset(self.m)
        return self.buffer[o : o + self.m].tolist()

    def velocities(self) -> list[float]:
        """Velocity estimates rho_dot_i [m/s]."""
        o = readings_offset(self.m) + self.m
        return self.buffer[o : o + self.m].tolist()
