"""One control period of the simulated device in one kernel call: the device's period array.

:class:`~.device.SimulatedDevice` keeps everything a control period needs besides the plant's own
arrays in one float64 array, ``io``, so that a period is a single call of the plant's period
kernel (``lumped_period``, ``rigid_period``): clip the commanded torques, take the hand's target,
run the physics sub-steps, latch the encoders (:func:`.encoder.encoders_sample`), read the force
sensor (:func:`.sensor.sensor_read`) and lay out the ground truth for the log, all in numba. The
Python side then reads the whole report with one ``tolist``.

Layout of ``io`` for m cables (offsets stored as floats in its header):

=========================  ========================================================================
``io[0]``                  torque limit ``actuator.max_torque`` [N m]
``io[1]``, ``io[2]``       offsets E of the encoder buffer and S of the sensor buffer
``io[3]``, ``io[4]``       offset R of the report and the size D of the plant's diagnostics in it
``io[5]``                  offset W of the hand's waypoint table, 0 if none (then Python
                           evaluates the hand's script into ``io[7+m : 13+m]``)
``io[6]``                  the period's end time [s]
``io[7 : 7+m]``            commanded torques [N m] (clipped into the plant's torque inputs)
``io[7+m : 13+m]``         the hand's target and rate at the period's end, base frame (6)
E = 13 + m                 the encoder buffer (:mod:`.encoder`); its readings start the report:
R = E + 4 + 4 m            report: encoder lengths (m) [m], velocities (m) [m/s], force reading
                           (3) [N], the plant's diagnostics values (D, or 0 when the plant does not
                           write them), the sensor's low-passed true force (3) [N]
S = R + 2 m + 6 + D        the sensor buffer (:mod:`.sensor`)
W = S + 6 + 3 NOISE_BLOCK  the waypoint table (:func:`.hand.waypoint_table`), if any
=========================  ========================================================================
"""

from __future__ import annotations

import numpy as np

from .._jit import maybe_jit
from ..encoder import encoders_sample
from ..encoder import readings_offset as encoder_readings_offset
from ..hand import waypoint_target
from ..sensor import buffer_size as sensor_buffer_size
from ..sensor import sensor_read
from .layout import STATE_P, STATE_SENSOR, out_hand_force, out_lengths, out_paid, out_tensions

__all__ = [
    "IO_COMMAND",
    "IO_DIAGNOSTICS",
    "IO_ENCODERS",
    "IO_END_TIME",
    "IO_LIMIT",
    "IO_REPORT",
    "IO_SENSOR",
    "IO_WAYPOINTS",
    "IoLayout",
    "begin_period",
    "end_period",
    "readout",
    "unpack_buffer",
]

_LIMIT, _E, _S, _R, _D, _W, _TEND, _CMD = 0, 1, 2, 3, 4, 5, 6, 7
#: Header offsets of ``io`` (the table above), by name.
IO_LIMIT, IO_ENCODERS, IO_SENSOR, IO_REPORT = _LIMIT, _E, _S, _R
IO_DIAGNOSTICS, IO_WAYPOINTS, IO_END_TIME, IO_COMMAND = _D, _W, _TEND, _CMD


class IoLayout:
    """Offsets of the period array ``io`` of a device with m cables and D plant diagnostics.

    Attributes:
        size: Length of ``io``.
        end_time: Offset of the period's end time, followed by the commanded torques (m) at
            ``command`` and the hand's target (6).
        encoders, sensor: Offsets of the encoder and sensor buffers.
        report: Offset of the report; ``report_size`` its length.
        force: Offset of the force reading within the report; ``diagnostics`` of the plant's
            diagnostics in it; ``sensor_state`` of the sensor's true force in it.
    """

    def __init__(self, m: int, n_diagnostics: int, n_waypoint_table: int = 0) -> None:
        self.m = m
        self.end_time = _TEND
        self.command = _CMD
        self.encoders = _CMD + m + 6
        self.report = self.encoders + encoder_readings_offset(m)
        self.force = 2 * m
        self.diagnostics = 2 * m + 3
        self.sensor_state = self.diagnostics + n_diagnostics
        self.report_size = self.sensor_state + 3
        self.sensor = self.report + self.report_size
        self.waypoints = self.sensor + sensor_buffer_size() if n_waypoint_table else 0
        self.size = self.sensor + sensor_buffer_size() + n_waypoint_table
        self.n_diagnostics = n_diagnostics

    def allocate(self, max_torque: float) -> np.ndarray:
        """A zeroed ``io`` array with its header filled in."""
        io = np.zeros(self.size)
        io[_LIMIT] = max_torque
        io[_E] = self.encoders
        io[_S] = self.sensor
        io[_R] = self.report
        io[_D] = self.n_diagnostics
        io[_W] = self.waypoints
        return io


@maybe_jit
def begin_period(io, inputs, m):
    """Start a period: the plant's torques tau_i = the commanded ones clipped to the limit, and
    the hand's target moves on (last period's end is this one's start; the new end from the
    waypoint table if there is one)."""
    h = _CMD + m
    w = int(io[_W])
    if w > 0:
        waypoint_target(io, w, io[_TEND], h)
    lim = io[_LIMIT]
    low = -lim
    for i in range(m):
        t = io[_CMD + i]
        inputs[i] = lim if t > lim else (low if t < low else t)
    for j in range(6):
        inputs[m + j] = inputs[m + 6 + j]
        inputs[m + 6 + j] = io[h + j]


@maybe_jit
def readout(io, paid, p0, sx, sy, sz, m):
    """Latch the encoders on the paid-out cable ``paid[p0 + i]`` [m] and read the force sensor
    on its low-passed true force (sx, sy, sz) [N] into the report (the sensor's noise reserved
    by :meth:`.ForceSensor.draw`)."""
    encoders_sample(io, int(io[_E]), paid, p0, m)
    r = int(io[_R]) + 2 * m
    fx, fy, fz = sensor_read(io, int(io[_S]), sx, sy, sz)
    io[r] = fx
    io[r + 1] = fy
    io[r + 2] = fz
    t = r + 3 + int(io[_D])
    io[t] = sx
    io[t + 1] = sy
    io[t + 2] = sz


@maybe_jit
def end_period(io, state, outputs, inputs, m, th):
    """End a period of a kernel plant (the shared layout of :mod:`.layout`; reel rates at
    ``th + m``): the read-out, then the plant's common diagnostics in
    :class:`~..plants.base.Plant` order. Returns the offset for the plant's own."""
    readout(io, outputs, out_paid(m), state[STATE_SENSOR], state[STATE_SENSOR + 1],
            state[STATE_SENSOR + 2], m)
    d = int(io[_R]) + 2 * m + 3
    for k in range(9):  # p, p_dot, p_ddot
        io[d + k] = state[STATE_P + k]
    d += 9
    lengths = out_lengths(m)
    tensions = out_tensions(m)
    for i in range(m):
        io[d + i] = outputs[lengths + i]
        io[d + m + i] = outputs[tensions + i]
        io[d + 2 * m + i] = inputs[i]
    d += 3 * m
    h = out_hand_force(m)
    io[d] = outputs[h]
    io[d + 1] = outputs[h + 1]
    io[d + 2] = outputs[h + 2]
    d += 3
    for i in range(m):
        io[d + i] = state[th + m + i]
    return d + m


@maybe_jit
def unpack_buffer(buf):
    """A kernel plant's packed buffer (:meth:`~..plants.base.KernelPlant._pack_arrays`) as its views
    (state, cables, params, inputs, outputs) and the integers m and the sub-step count."""
    return (
        buf[int(buf[0]) : int(buf[1])], buf[int(buf[1]) : int(buf[2])],
        buf[int(buf[2]) : int(buf[3])], buf[int(buf[3]) : int(buf[4])],
        buf[int(buf[4]) : int(buf[5])], int(buf[6]), int(buf[7]),
    )
