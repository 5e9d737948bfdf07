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

from .._jit import HAVE_NUMBA
from .runner import FusedRunner, fused_runner

__all__ = ["EXPERIMENT_PATH", "FusedRunner", "fused_runner"]

#: The one line the experiment commands print about the path their closed loops take.
EXPERIMENT_PATH = (
    "simulation path: fused (compiled chunks of periods) for every closed-loop recording on a "
    "numba plant; per period for velocity-command runs (bandwidth) and scenes with shapes the "
    "kernels do not know"
    if HAVE_NUMBA
    else "simulation path: per-period (numba is not installed)"
)
