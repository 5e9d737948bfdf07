"""Named offsets of the arrays every kernel plant shares (the ``state`` and ``outputs`` of
:class:`~..plants.base.KernelPlant`); the kernels and the Python read-outs index them through
these names only.

``state`` (base frame): p (3) [m] at :data:`STATE_P`, p_dot (3) [m/s] at :data:`STATE_V`,
p_ddot (3) [m/s^2] at :data:`STATE_A`, the sensor's low-passed true force (3) [N] at
:data:`STATE_SENSOR`, the motor work [J] at :data:`STATE_WORK`; then the plant's own (the rigid
body's orientation and rate), and from the plant's ``_TH_AT``: theta (m) [rad], theta_dot (m)
[rad/s].

``outputs`` for m cables: tensions (m) [N] from :func:`out_tensions`, the hand's force on the
handle (3) [N] from :func:`out_hand_force`, a scratch row (m) from :func:`out_scratch`, the cable
paid out radius theta (m) [m] from :func:`out_paid`, the true span lengths (m) [m] from
:func:`out_lengths`, then the plant's own (the rigid body's R, 9).
"""

from __future__ import annotations

from .._jit import maybe_jit

__all__ = [
    "STATE_A",
    "STATE_P",
    "STATE_SENSOR",
    "STATE_TRANSLATION",
    "STATE_V",
    "STATE_WORK",
    "out_hand_force",
    "out_lengths",
    "out_own",
    "out_paid",
    "out_scratch",
    "out_tensions",
]

STATE_P = 0
STATE_V = 3
STATE_A = 6
STATE_SENSOR = 9
STATE_WORK = 12
#: Length of the shared translational head of ``state``.
STATE_TRANSLATION = 13


@maybe_jit
def out_tensions(m: int) -> int:
    """Offset of the tensions (m) in ``outputs``."""
    return 0


@maybe_jit
def out_hand_force(m: int) -> int:
    """Offset of the hand's force on the handle (3) in ``outputs``."""
    return m


@maybe_jit
def out_scratch(m: int) -> int:
    """Offset of the kernel's scratch row (m) in ``outputs``."""
    return m + 3


@maybe_jit
def out_paid(m: int) -> int:
    """Offset of the paid-out cable (m) in ``outputs``."""
    return 2 * m + 3


@maybe_jit
def out_lengths(m: int) -> int:
    """Offset of the true span lengths (m) in ``outputs``."""
    return 3 * m + 3


@maybe_jit
def out_own(m: int) -> int:
    """Offset of the plant's own outputs (after the shared ones) in ``outputs``."""
    return 4 * m + 3
