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
"""

from __future__ import annotations

import math
from collections.abc import Sequence

__all__ = ["Encoders"]


class Encoders:
    """The m encoders of a device.

    Args:
        initial_lengths: Cable lengths at initialisation rho_i0 [m], the true lengths at the start
            pose.
        length_per_count: Cable length per encoder count [m].
        control_dt: Control period over which counts are differenced [s].
        velocity_filter_hz: Cut-off of an extra first-order low-pass on the velocity estimate
            [Hz], or ``None`` for the plain count difference.
    """

    def __init__(
        self,
        initial_lengths: Sequence[float],
        length_per_count: float,
        control_dt: float,
        velocity_filter_hz: float | None = None,
    ) -> None:
        self.initial_lengths = [float(v) for v in initial_lengths]
        self.length_per_count = float(length_per_count)
        self.control_dt = float(control_dt)
        m = len(self.initial_lengths)
        self.jumps = [0] * m
        self._counts = [0] * m
        self._previous = [0] * m
        self._velocities = [0.0] * m
        self._lengths = list(self.initial_lengths)
        if velocity_filter_hz is None:
            self._alpha = 1.0
        else:
            self._alpha = 1.0 - math.exp(-2.0 * math.pi * velocity_filter_hz * control_dt)

    def sample(self, paid_out: Sequence[float]) -> None:
        """Latch the counts for cable paid out since initialisation [m] (once per period)."""
        inv = 1.0 / self.length_per_count
        scale = self.length_per_count / self.control_dt
        alpha = self._alpha
        counts = self._counts
        previous = self._previous
        velocities = self._velocities
        jumps = self.jumps
        lengths = self._lengths
        initial = self.initial_lengths
        lpc = self.length_per_count
        floor = math.floor
        for i in range(len(counts)):
            c = floor(paid_out[i] * inv)
            seen = c + jumps[i]
            v = velocities[i]
            velocities[i] = v + alpha * ((seen - previous[i]) * scale - v)
            previous[i] = seen
            counts[i] = c
            lengths[i] = initial[i] + seen * lpc

    def _update_lengths(self) -> None:
        lpc = self.length_per_count
        self._lengths = [
            r + (c + j) * lpc
            for r, c, j in zip(self.initial_lengths, self._counts, self.jumps, strict=True)
        ]

    def jump(self, cable: int, size: float) -> None:
        """Offset cable ``cable``'s count by ``size`` [m], rounded to whole counts (a fault).

        The readings change at once; the velocity estimate sees the jump at the next sample.
        """
        self.jumps[cable] += round(size / self.length_per_count)
        self._update_lengths()

    @property
    def counts(self) -> list[int]:
        """Latched counts since initialisation, jumps included."""
        return [c + j for c, j in zip(self._counts, self.jumps, strict=True)]

    def lengths(self) -> list[float]:
        """Encoder cable lengths rho_i [m]."""
        return list(self._lengths)

    def velocities(self) -> list[float]:
        """Velocity estimates rho_dot_i [m/s]."""
        return list(self._velocities)
