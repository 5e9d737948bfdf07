"""The control step's lean call: one kernel entry with one buffer argument.

:meth:`~cablehaptics.control.AdmittanceController.step` keeps every buffer of its kernel in one
preallocated float64 array (:func:`buffer_bounds`): the kernel's ``out`` block, the packed
inputs, the parameters ``prm``, the state and the world (the packed scene), each a view the
controller uses as it used the separate buffers. It packs its inputs into the input block with
one ``struct.pack_into`` (which also converts ints, bools and numpy scalars to floats as
``float()`` does) and calls :func:`packed_step` on the whole array: one array argument costs
numba's dispatcher less than five (every argument is typed and unboxed at every call), and the
finiteness checks the wrapper used to do in Python run here, before anything is changed.

The whole array starts with :data:`HEADER` floats: the offsets of ``out``, the inputs, ``prm``,
the state, the world and the array's end.

Layout of the input block (m cables), the named offsets of :func:`input_offsets`: the sensor
force f_s (base frame) [N] at ``[0:3]`` (first, right after ``out``, so that the wrapper reads it
back as floats with the outputs before it), the encoder lengths rho [m] at ``[3:3 + m]``, the
measured rates rho_dot [m/s] at ``[3 + m:3 + 2 m]`` (the packed part), then the admittance
model's velocity (base frame) [m/s] at ``[3 + 2 m:6 + 2 m]``: the model's own state
(:attr:`~.admittance.AdmittanceModel.velocity_buffer` is this slot), read by the step and
advanced in place when it succeeds.
"""

from __future__ import annotations

import math

from .._jit import maybe_jit
from ._kernels import O_VEL, OK, P_M, control_step

__all__ = [
    "FORCE_NOT_FINITE", "HEADER", "IN_FORCE", "IN_LENGTHS", "RATES_NOT_FINITE",
    "buffer_bounds", "input_offsets", "input_size", "packed_size", "packed_step",
]

#: :func:`packed_step`'s status when a cable velocity is not finite (nothing changed).
RATES_NOT_FINITE = 10
#: :func:`packed_step`'s status when a sensor-force component is not finite (nothing changed).
FORCE_NOT_FINITE = 11

#: Offsets in the input block: the sensor force, the lengths (the rates and the velocity
#: follow them).
IN_FORCE = 0
IN_LENGTHS = 3
#: Floats before the first block of the whole array: the blocks' offsets and the end.
HEADER = 6


def input_offsets(m: int) -> tuple[int, int, int, int]:
    """The offsets of the sensor force, the lengths, the rates and the model velocity in the
    input block for m cables."""
    return IN_FORCE, IN_LENGTHS, IN_LENGTHS + m, IN_LENGTHS + 2 * m


def input_size(m: int) -> int:
    """Floats in the input block for m cables (the model velocity included)."""
    return IN_LENGTHS + 2 * m + 3


def packed_size(m: int) -> int:
    """Floats of the input block that the step packs (the force, the lengths, the rates)."""
    return IN_LENGTHS + 2 * m


def buffer_bounds(n_out: int, m: int, n_prm: int, n_state: int, n_world: int) -> list[int]:
    """The offsets of the blocks ``out``, inputs, ``prm``, state, world and of the end in the
    whole array (its :data:`HEADER`), for blocks of these sizes."""
    bounds = [HEADER]
    for size in (n_out, input_size(m), n_prm, n_state, n_world):
        bounds.append(bounds[-1] + size)
    return bounds


@maybe_jit
def packed_step(buf):
    """:func:`._kernels.control_step` on the blocks of the whole array ``buf`` (module
    docstring); on success the model velocity slot is advanced to the step's.

    Returns:
        :data:`RATES_NOT_FINITE` or :data:`FORCE_NOT_FINITE` (checked first, in that order, with
        the wrapper's tests: ``abs(sum(rates)) < inf`` and ``|f_x| + |f_y| + |f_z| < inf``; no
        buffer changed), else what ``control_step`` returns.
    """
    out = buf[int(buf[0]) : int(buf[1])]
    inp = buf[int(buf[1]) : int(buf[2])]
    prm = buf[int(buf[2]) : int(buf[3])]
    state = buf[int(buf[3]) : int(buf[4])]
    world = buf[int(buf[4]) : int(buf[5])]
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
    v = r0 + m
    status = control_step(
        inp[IN_LENGTHS:r0], inp[r0:v], fx, fy, fz, inp[v], inp[v + 1], inp[v + 2], prm,
        world, state, out,
    )
    if status == OK:
        inp[v] = out[O_VEL]
        inp[v + 1] = out[O_VEL + 1]
        inp[v + 2] = out[O_VEL + 2]
    return status
