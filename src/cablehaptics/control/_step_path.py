"""The control step's lean call: one kernel entry with five buffer arguments.

:meth:`~cablehaptics.control.AdmittanceController.step` packs its inputs into one preallocated
float64 buffer (one ``struct.pack_into``, which also converts ints, bools and numpy scalars to
floats as ``float()`` does) and calls :func:`packed_step` with the controller's own buffers. Five
array arguments cost numba's dispatcher less than the twelve of
:func:`._kernels.control_step` (two tuples and six floats among them), and the finiteness checks
the wrapper used to do in Python run here, before anything is changed.

Layout of ``inp`` (m cables), the named offsets of :func:`input_offsets`: the sensor force f_s
(base frame) [N] at ``[0:3]`` (first, so that the wrapper reads it back as floats with the outputs
before it), the model velocity at the start of the step (base frame) [m/s] at ``[3:6]``, the
encoder lengths rho [m] at ``[6:6 + m]``, the measured rates rho_dot [m/s] at
``[6 + m:6 + 2 m]``.
"""

from __future__ import annotations

import math

from .._jit import maybe_jit
from ._kernels import P_M, control_step

__all__ = [
    "FORCE_NOT_FINITE", "IN_FORCE", "IN_LENGTHS", "IN_VELOCITY", "RATES_NOT_FINITE",
    "input_offsets", "input_size", "packed_step",
]

#: :func:`packed_step`'s status when a cable velocity is not finite (nothing changed).
RATES_NOT_FINITE = 10
#: :func:`packed_step`'s status when a sensor-force component is not finite (nothing changed).
FORCE_NOT_FINITE = 11

#: Offsets in ``inp``: the sensor force, the model velocity, the lengths (the rates follow them).
IN_FORCE = 0
IN_VELOCITY = 3
IN_LENGTHS = 6


def input_offsets(m: int) -> tuple[int, int, int, int]:
    """The offsets of the sensor force, the model velocity, the lengths and the rates in
    :func:`packed_step`'s ``inp`` for m cables."""
    return IN_FORCE, IN_VELOCITY, IN_LENGTHS, IN_LENGTHS + m


def input_size(m: int) -> int:
    """Floats in :func:`packed_step`'s ``inp`` for m cables."""
    return IN_LENGTHS + 2 * m


@maybe_jit
def packed_step(inp, prm, scene, state, out):
    """:func:`._kernels.control_step` on the inputs packed in ``inp`` (module docstring).

    Returns:
        :data:`RATES_NOT_FINITE` or :data:`FORCE_NOT_FINITE` (checked first, in that order, with
        the wrapper's tests: ``abs(sum(rates)) < inf`` and ``|f_x| + |f_y| + |f_z| < inf``; no
        buffer changed), else what ``control_step`` returns.
    """
    m = int(prm[P_M])
    r0 = IN_LENGTHS + m
    s = 0.0
    for i in range(r0, r0 + m):
        s += inp[i]
    if not abs(s) < math.inf:
        return RATES_NOT_FINITE
    fx = inp[IN_FORCE]
    fy = inp[IN_FORCE + 1]
    fz = inp[IN_FORCE + 2]
    if not abs(fx) + abs(fy) + abs(fz) < math.inf:
        return FORCE_NOT_FINITE
    v = IN_VELOCITY
    return control_step(
        inp[IN_LENGTHS:r0], inp[r0 : r0 + m], fx, fy, fz, inp[v], inp[v + 1], inp[v + 2], prm,
        scene, state, out,
    )
