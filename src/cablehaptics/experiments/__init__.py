"""The experiments of Section V (and beyond), their metrics, executors and the HTML report.

Each experiment writes PNG figures and a ``metrics.json`` into its output directory and returns
the same metrics as a dict. Run one with :func:`run_experiment` (or ``cablehaptics experiment
NAME --out DIR``), all of them and the report with
:func:`~cablehaptics.experiments.report.build_report` (``cablehaptics report --out DIR``).
"""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path
from typing import Any

from ..errors import ConfigurationError
from .bandwidth import run_bandwidth
from .bounce import run_bounce
from .calibration import run_calibration
from .common import PLANTS
from .edges import run_edges
from .executor import DaskExecutor, Executor, ProcessExecutor, SerialExecutor, make_executor
from .recording import Recording, record_closed_loop
from .report import build_report
from .stability import run_stability
from .trajectory import run_trajectory
from .velocity_command import VelocityCommandLoop

__all__ = [
    "EXPERIMENTS",
    "DaskExecutor",
    "Executor",
    "ProcessExecutor",
    "Recording",
    "SerialExecutor",
    "VelocityCommandLoop",
    "build_report",
    "make_executor",
    "record_closed_loop",
    "run_experiment",
]

#: The experiments by name, in report order; each is ``run(out_dir, *, plant, quick, executor)``.
EXPERIMENTS: dict[str, Callable[..., dict[str, Any]]] = {
    "bandwidth": run_bandwidth,
    "trajectory": run_trajectory,
    "edges": run_edges,
    "bounce": run_bounce,
    "calibration": run_calibration,
    "stability": run_stability,
}


def run_experiment(
    name: str,
    out_dir: str | Path,
    *,
    plant: str = "lumped",
    quick: bool = False,
    executor: Executor | None = None,
    controller_options: dict[str, Any] | None = None,
) -> dict[str, Any]:
    """Run the experiment ``name`` into ``out_dir``; returns its metrics (also in metrics.json).

    Args:
        name: One of :data:`EXPERIMENTS`.
        out_dir: Output directory (created).
        plant: ``"lumped"`` or ``"rigid"``.
        quick: Short runs and small grids.
        executor: Executor for sweeps (``None``: a local process pool on every core).
        controller_options: Extra ``AdmittanceController`` keywords (for example
            ``{"stretch_compensation": False}``), for the experiments that take them.

    Raises:
        ConfigurationError: On an unknown experiment or plant, or controller options for an
            experiment that does not take them.
    """
    if name not in EXPERIMENTS:
        raise ConfigurationError("experiment", name, f"one of {list(EXPERIMENTS)}")
    if plant not in PLANTS:
        raise ConfigurationError("plant", plant, f"one of {list(PLANTS)}")
    extra: dict[str, Any] = {}
    if controller_options:
        import inspect

        if "controller_options" not in inspect.signature(EXPERIMENTS[name]).parameters:
            raise ConfigurationError(
                "controller_options", controller_options,
                f"none for the {name!r} experiment (it takes no controller options)",
            )
        extra["controller_options"] = dict(controller_options)
    return EXPERIMENTS[name](Path(out_dir), plant=plant, quick=quick, executor=executor, **extra)
