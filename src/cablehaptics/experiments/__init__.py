"""The experiments of Section V (and beyond), their metrics, executors and the HTML report.

Each experiment writes PNG figures and a ``metrics.json`` into its output directory and returns
the same metrics as a dict. Run one with :func:`run_experiment` (or ``cablehaptics experiment
NAME --out DIR``), all of them and the report with
:func:`~cablehaptics.experiments.report.build_report` (``cablehaptics report --out DIR``).
"""

from __future__ import annotations

import importlib
from collections.abc import Callable, Iterator, Mapping
from pathlib import Path
from typing import TYPE_CHECKING, Any

from ..errors import ConfigurationError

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

#: Public name -> the module of this package that defines it (imported on first use, so that the
#: command line's start-up does not import every experiment, scipy and matplotlib).
_LAZY = {
    "DaskExecutor": "executor",
    "Executor": "executor",
    "ProcessExecutor": "executor",
    "SerialExecutor": "executor",
    "make_executor": "executor",
    "Recording": "recording",
    "record_closed_loop": "recording",
    "build_report": "report",
    "VelocityCommandLoop": "velocity_command",
}


class _Experiments(Mapping[str, Callable[..., dict[str, Any]]]):
    """Experiment name -> its ``run`` function; a module is imported when its entry is read."""

    def __init__(self, entries: dict[str, tuple[str, str]]) -> None:
        self._entries = entries

    def __getitem__(self, name: str) -> Callable[..., dict[str, Any]]:
        module, function = self._entries[name]
        return getattr(importlib.import_module(f".{module}", __name__), function)

    def __iter__(self) -> Iterator[str]:
        return iter(self._entries)

    def __len__(self) -> int:
        return len(self._entries)


#: The experiments by name, in report order; each is ``run(out_dir, *, plant, quick, executor)``.
EXPERIMENTS: Mapping[str, Callable[..., dict[str, Any]]] = _Experiments({
    "bandwidth": ("bandwidth", "run_bandwidth"),
    "trajectory": ("trajectory", "run_trajectory"),
    "edges": ("edges", "run_edges"),
    "bounce": ("bounce", "run_bounce"),
    "calibration": ("calibration", "run_calibration"),
    "stability": ("stability", "run_stability"),
})


def __getattr__(name: str) -> Any:
    module = _LAZY.get(name)
    if module is None:
        raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
    value = getattr(importlib.import_module(f".{module}", __name__), name)
    globals()[name] = value
    return value


if TYPE_CHECKING:
    from .executor import DaskExecutor, Executor, ProcessExecutor, SerialExecutor, make_executor
    from .recording import Recording, record_closed_loop
    from .report import build_report
    from .velocity_command import VelocityCommandLoop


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
    from .common import PLANTS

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
    metrics = EXPERIMENTS[name](Path(out_dir), plant=plant, quick=quick, executor=executor,
                                **extra)
    from .target import describe

    if isinstance(metrics, dict) and "device" not in metrics:  # which device it ran on
        import json

        from ..files import atomic_write_text

        metrics["device"] = describe()
        if (Path(out_dir) / "metrics.json").exists():
            atomic_write_text(Path(out_dir) / "metrics.json", json.dumps(metrics, indent=2))
    return metrics
