"""The fused simulation path's Python side: :class:`FusedRunner` and :func:`fused_runner`.

A runner runs chunks of closed-loop periods in one call of :func:`.kernel.closed_loop_periods`
on the arrays of a :class:`~cablehaptics.simulation.SimulatedDevice`, an
:class:`~cablehaptics.control.AdmittanceController` and (optionally) a
:class:`~cablehaptics.runtime.SafetySupervisor`, then brings the three objects' Python state up
to date, exactly as if they had run those periods one by one. A chunk ends early before a period
the fast path cannot take (a supervisor check that would do something, a failed control step, a
scheduled fault): the caller runs that period with the reference, period-by-period code.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from .._jit import HAVE_NUMBA
from ..simulation.sensor import NOISE_BLOCK
from .kernel import DONE, SUP_SIZE, closed_loop_periods, record_width

__all__ = ["FusedRunner", "fused_runner"]


class FusedRunner:
    """Runs chunks of periods of one device, controller and supervisor in compiled code.

    Build it with :func:`fused_runner`. Attributes: ``periods`` (periods run fused so far),
    ``chunks`` (kernel calls), ``stopped`` (whether the last call stopped before a period the
    fast path cannot take).
    """

    def __init__(
        self,
        device: Any,
        controller: Any,
        supervisor: Any,
        arrays: tuple[int, np.ndarray, np.ndarray, int],
        buffers: tuple[Any, Any, Any, Any],
        width: int,
        chunk: int,
    ) -> None:
        self.device = device
        self.controller = controller
        self.supervisor = supervisor
        self._kind, self._buf, self._io, self._m = arrays
        self._prm, self._scene, self._cstate, self._cout = buffers
        self.width = width
        self.chunk = chunk
        m = self._m
        self._vel = np.zeros(3)
        self._last_l = np.full(m, math.nan)
        self._last_f = np.full(3, math.nan)
        self._last_d = np.zeros(m + 1)  # and whether the supervisor has them
        # the encoder_frozen count: per cable, periods and summed demand, and the torques a
        # count that started in a call would ramp its stop from
        self._follow_c = np.zeros(m)
        self._follow_s = np.zeros(m)
        self._follow_from = np.zeros((m, m))
        self._follow_new = np.zeros(m)
        # the supervisor compares the encoders with the commands only under the force
        # feed-forward (SafetySupervisor's encoder_frozen check)
        self._tracking = bool(getattr(controller, "force_feedforward", False))
        self._commanded = np.zeros(m)
        self._sup = np.zeros(SUP_SIZE)
        self._facets = np.zeros((0, 4))
        self._box = np.zeros(6)
        if supervisor is not None:
            p = supervisor.fast_path_parameters()
            self._sup[:] = [
                1.0, 1.0 if p["stale"] else 0.0, p["force_limit"], p["jump"],
                p["max_cable_speed"], p["slack_residual"], p["tau_min"], p["tau_max"],
                0.0 if p["box"] is None else 1.0,
                p["follow_speed"] if self._tracking else math.inf,
                1.0 if self._tracking else 0.0, float(p["follow_steps"]),
                p["follow_distance"],
            ]
            self._facets = np.array(p["facets"], dtype=float).reshape(-1, 4)
            if p["box"] is not None:
                self._box[:] = p["box"]
        self.periods = 0
        self.chunks = 0
        # periods the next call may run: the whole chunk while the fast path holds, a sensor
        # noise block's worth after a stop (a run of stops, each followed by a reference
        # period, then draws and rewinds little noise), doubling again on every full call
        self._span = chunk
        #: Whether the last :meth:`run` stopped before a period the fast path cannot take (it
        #: is the next one: the reference code runs it).
        self.stopped = False

    def ready(self) -> bool:
        """Whether the next period may run fused (the supervisor's fast path is armed and no
        scheduled fault touches it)."""
        sup = self.supervisor
        if sup is not None and not sup.fast_path_ready:
            return False
        return self.device.fusable_periods(1) > 0

    def run(self, n_max: int, out: np.ndarray | None = None) -> np.ndarray:
        """Run up to ``n_max`` periods (at most ``chunk``); returns their log records, one row
        per period in the loop's columns, with the timing columns (wall time, lateness,
        compute time) left for the caller. Fewer (or none) if the fast path ends first.

        Args:
            n_max: Most periods to run.
            out: Where the records go: a C-contiguous float array of at least ``n_max`` rows
                of ``width`` columns (the records are its first rows, returned as a view);
                ``None``: a new array the caller may keep.
        """
        dev = self.device
        m = self._m
        n_max = dev.fusable_periods(min(n_max, self.chunk, self._span))
        sup = self.supervisor
        if n_max <= 0 or (sup is not None and not sup.fast_path_ready):
            return np.empty((0, self.width))
        if sup is not None:
            p = sup.fast_path_parameters()
            self._last_l[:] = p["last_lengths"]
            last_f = p["last_force"]
            self._last_f[:] = (math.nan,) * 3 if last_f is None else last_f
            last_d = p["last_desired"]
            if last_d is None:
                self._last_d[:] = 0.0
            else:
                self._last_d[:m] = last_d
                self._last_d[m] = 1.0
            self._follow_c[:] = p["follow_counts"]
            self._follow_s[:] = p["follow_sums"]
            self._follow_new[:] = 0.0
            self._commanded[:] = p["last_torques"]
        model = self.controller.model
        self._vel[:] = model.velocity_floats
        noise, rng_state, left = dev.noise_blocks(n_max)
        steps0 = dev.steps
        if out is None:
            rec = np.empty((n_max, self.width))  # new each call: the caller may keep it
        else:
            rec = out[:n_max]
        n, remaining, used, status = closed_loop_periods(
            self._kind, self._buf, self._io, self._m, n_max, steps0, dev.control_dt,
            left, noise, self._prm, self._scene, self._cstate, self._cout,
            self._vel, self._sup, self._facets, self._box, self._last_l, self._last_f,
            self._last_d, self._commanded, rec,
            self._follow_c, self._follow_s, self._follow_from, self._follow_new,
        )
        commanded = tuple(self._commanded.tolist())
        dev.after_fused(n, commanded, remaining, len(noise), used, rng_state)
        if n > 0:
            vx, vy, vz = self._vel.tolist()
            model.reset((vx, vy, vz))
            if sup is not None:
                sup.record_fast_steps(
                    n, (steps0 + n - 1) * dev.control_dt, tuple(self._last_l.tolist()),
                    tuple(self._last_f.tolist()), commanded,
                    tuple(self._last_d[:m].tolist()) if self._tracking else None,
                    (self._follow_c.tolist(), self._follow_s.tolist(),
                     {i: tuple(self._follow_from[i].tolist())
                      for i in np.flatnonzero(self._follow_new).tolist()}),
                )
            self.periods += n
        self.chunks += 1
        self.stopped = status != DONE
        self._span = NOISE_BLOCK if self.stopped else min(self.chunk, 2 * n_max)
        return rec[:n]


def fused_runner(
    device: Any, controller: Any, supervisor: Any, n_columns: int, *, chunk: int = 1024
) -> tuple[FusedRunner | None, str]:
    """A :class:`FusedRunner` for this device, controller and supervisor, or ``None`` and the
    reason it cannot fuse them (hardware, a MuJoCo plant, a hand script evaluated in Python, a
    scene with shapes of its own, no numba, another controller or supervisor class, or a log
    whose columns differ from the fused record).

    Args:
        device, controller, supervisor: As given to :func:`~cablehaptics.runtime.run_loop`.
        n_columns: Number of columns of the loop's log.
        chunk: Most periods per kernel call.
    """
    if not HAVE_NUMBA:
        return None, "numba is not installed"
    fused_arrays = getattr(device, "fused_arrays", None)
    if fused_arrays is None:
        return None, "the device is not simulated"
    arrays = fused_arrays()
    if arrays is None:
        return None, "the device's period is not one kernel call (MuJoCo plant or Python hand)"
    kernel_buffers = getattr(controller, "kernel_buffers", None)
    if kernel_buffers is None or getattr(type(controller), "step", None) is None:
        return None, "the controller is not an AdmittanceController"
    from ..control.controller import AdmittanceController

    if type(controller).step is not AdmittanceController.step:
        return None, "the controller's step is not AdmittanceController's"
    buffers = kernel_buffers()
    if buffers is None:
        return None, "the control step is not one kernel call (scene shapes of its own)"
    if supervisor is not None:
        from ..runtime.safety import SafetySupervisor

        if type(supervisor).check_inputs is not SafetySupervisor.check_inputs or (
            type(supervisor).command is not SafetySupervisor.command
        ):
            return None, "the supervisor's checks are not SafetySupervisor's"
    plant_values = device.plant.diagnostics_values()
    width = int(record_width(arrays[3], len(plant_values)))
    if width != n_columns:
        return None, f"the log has {n_columns} columns, the fused record {width}"
    return FusedRunner(device, controller, supervisor, arrays, buffers, width, chunk), ""
