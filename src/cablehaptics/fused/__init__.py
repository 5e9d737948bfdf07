"""The fused simulation path: many closed-loop periods per compiled kernel call.

When the device and the controller are both simulated (a :class:`~cablehaptics.simulation.
SimulatedDevice` on a numba plant and an :class:`~cablehaptics.control.AdmittanceController`),
:func:`~cablehaptics.runtime.run_loop` runs the periods in chunks of one kernel call each
(:mod:`.kernel`: the control step, the supervisor's fast-path checks, the log record and the
device's period, every piece the same compiled function the period-by-period path calls), and
runs a period by the reference, period-by-period code whenever the fast path cannot take it. The
records are the same floats as the period-by-period loop's (the timing columns aside). See
``docs/fused.md``.
"""

from .runner import FusedRunner, fused_runner

__all__ = ["FusedRunner", "fused_runner"]
