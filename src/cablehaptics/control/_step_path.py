"""The control step's lean call: one kernel entry with five buffer arguments.

:meth:`~cablehaptics.control.AdmittanceController.step` packs its inputs into one preallocated
float64 buffer (one ``struct.pack_into``, which also converts ints, bools and numpy scalars to
floats as ``float()`` does) and calls :func:`packed_step` with the controller's own buffers. Five
array arguments cost numba's dispatcher less than the twelve of
:func:`._kernels.control_step` (two tuples and six floats among them), and the finiteness checks
the wrapper used to do in Python run here, before anything is changed.

Layout of ``inp`` (m cables), the named offsets of :func:`input_offsets`: the encoder lengths rho
[m] at ``[0:m]``, the measured rates rho_dot [m/s] at ``[m:2 m]``, the sensor force f_s (base
frame) [N] at ``[2 m:2 m + 3]``, the model velocity at the start of the step (base frame) [m/s]
at ``[2 m + 3:2 m + 6]``.
"""

from __future__ import annotations

import math

from .._jit import maybe_jit
from ._kernels import P_M, control_step

__all__ = ["FORCE_NOT_FINITE", "RATES_NOT_FINITE", "input_offsets", "input_size", "packed_step"]

#: :func:`packed_step`'s status when a cable velocity is not finite (nothing changed).
RATES_NOT_FINITE = 10
#: :func:`packed_step`'s status when a sensor-force component is not finite (nothing changed).
FORCE_NOT_FINITE = 11


def input_offsets(m: int) -> tuple[int, int, int, int]:
    """The offsets of the lengths, the rates, the sensor force and the model velocity in
    :func:`packed_step`'s ``inp`` for m cables."""
    return 0, m, 2 * m, 2 * m + 3


def input_size(m: int) -> int:
    """Floats in :func:`packed_step`'s ``inp`` for m cables."""
    return 2 * m + 6


@maybe_jit
def packed_step(inp, prm, scene, state, out):
    """:func:`._kernels.control_step` on the inputs packed in ``inp`` (module docstring).

    Returns:
        :data:`RATES_NOT_FINITE` or :data:`FORCE_NOT_FINITE` (checked first, in that order, with
        the wrapper's tests: ``abs(sum(rates)) < inf`` and ``|f_x| + |f_y| + |f_z| < inf``; no
        buffer changed), else what ``control_step`` returns.
    """
    m = int(prm[P_M])
    s = 0.0
    for i in range(m, 2 * m):
        s += inp[i]
    if not abs(s) < math.inf:
        return RATES_NOT_FINITE
    f = 2 * m
    fx = inp[f]
    fy = inp[f + 1]
    fz = inp[f + 2]
    if not abs(fx) + abs(fy) + abs(fz) < math.inf:
        return FORCE_NOT_FINITE
    return control_step(
        inp[0:m], inp[m:f], fx, fy, fz, inp[f + 3], inp[f + 4], inp[f + 5], prm, scene, state, out
    )
