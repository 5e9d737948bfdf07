"""The benchmark runner behind ``cablehaptics bench``.

Each topic module of this package (``kinematics``, ``control``, ``calibration``, ``runtime``,
``environment``)
exposes ``run(quick: bool) -> dict``; the runner calls them in one process, one after the other,
adds the machine's description, checks every number against its target, and writes a JSON file and
a Markdown table. Timings are medians (and p99 where stated) measured after a warm-up, so that the
ratios to the baselines, measured in the same run, are what to trust on a shared, noisy machine.
"""

from __future__ import annotations

import importlib
import json
import math
import os
import platform
import sys
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from importlib import metadata
from pathlib import Path
from typing import Any

__all__ = ["TARGETS", "BenchReport", "Target", "machine_info", "run_benchmarks"]

#: Topic modules, in the order they run.
TOPICS: tuple[str, ...] = (
    "kinematics", "control", "runtime", "calibration", "simulation", "startup", "hardware",
    "environment", "transparency", "viewer",
)


@dataclass(frozen=True)
class Target:
    """A performance target.

    Attributes:
        key: The benchmark key the target applies to.
        limit: The bound, in the key's unit.
        upper: True if the value must be at most ``limit``, False if at least.
        label: What is measured, for the table.
        unit: Unit of the value, for the table.
    """

    key: str
    limit: float
    upper: bool
    label: str
    unit: str

    def met(self, value: float) -> bool:
        """Whether ``value`` meets the target."""
        return value <= self.limit if self.upper else value >= self.limit

    def describe(self) -> str:
        return f"{'<=' if self.upper else '>='} {self.limit:g} {self.unit}"


#: Every target of the issues, by key.
TARGETS: tuple[Target, ...] = (
    Target("fk_us_median", 10.0, True, "forward kinematics, warm-started, per call", "us"),
    Target("fk_public_us_median", 3.0, True,
           "forward_kinematics, one pose, public call, median", "us"),
    Target("lengths_one_us_median", 2.0, True, "cable_lengths, one pose, public call, median",
           "us"),
    Target("jacobian_one_us_median", 2.0, True, "jacobian, one pose, public call, median", "us"),
    Target("lengths_1e6_s", 0.2, True, "cable lengths, 1e6 points batched", "s"),
    Target("control_step_us_median", 10.0, True, "whole control step, median", "us"),
    Target("control_step_us_p99", 5.0, True, "whole control step, p99", "us"),
    Target("sim_lumped_realtime_factor", 100.0, False, "closed loop, lumped plant", "x real time"),
    Target("sim_rigid_realtime_factor", 20.0, False, "closed loop, rigid plant", "x real time"),
    Target("loop_lateness_us_p99", 20.0, True, "real-time loop at 1 kHz, p99 lateness", "us"),
    Target("loop_overrun_fraction", 1e-4, True, "real-time loop, overruns per period", ""),
    Target("calibration_s.30", 0.005, True, "calibration, n = 30 poses, in-process", "s"),
    Target("calibration_s.100000", 5.0, True, "calibration, n = 100,000 poses, in-process", "s"),
    Target("calibration_peak_mb_100000", 2048.0, True, "calibration memory, n = 100,000", "MB"),
    Target("sim_fused_lumped_realtime_factor", 500.0, False, "fused closed loop, lumped plant",
           "x real time"),
    Target("sim_fused_rigid_realtime_factor", 200.0, False, "fused closed loop, rigid plant",
           "x real time"),
    Target("stability_map_10000_s", 60.0, True, "Z-width map, 10,000 cells, 2 workers", "s"),
    Target("calibrate_command_s.100000", 1.0, True,
           "`cablehaptics calibrate`, n = 100,000, whole command", "s"),
    Target("calibrate_command_peak_mb.100000", 1024.0, True,
           "`cablehaptics calibrate`, n = 100,000, peak memory", "MB"),
    Target("help_s", 0.3, True, "`cablehaptics --help`, whole command", "s"),
    Target("device_s", 0.3, True, "`cablehaptics device`, whole command", "s"),
    Target("driver_cost_us_median", 30.0, True, "drivers' own cost per period, 4 drives + F/T",
           "us"),
    Target("hw_overruns_from_driver_code", 0.0, True,
           "overruns against the emulator caused by the drivers' own code", ""),
    Target("hw_overrun_episodes_from_driver_code", 0.0, True,
           "overrun episodes against the emulator caused by the drivers' own code", ""),
    Target("mesh_query_us_median.20480", 3.0, True, "mesh query in the step, 20k triangles", "us"),
    Target("mesh_query_us_median.100000", 3.0, True, "mesh query in the step, 100k tri.", "us"),
    Target("felt_ratio.100000", 0.9, False, "felt / virtual stiffness, 100 kN/m wall", ""),
    Target("felt_ratio.200000", 0.8, False, "felt / virtual stiffness, 200 kN/m wall", ""),
    Target("felt_ratio_compensated.100000", 0.9, False,
           "felt / virtual, 100 kN/m, opt-in stretch compensation", ""),
    Target("felt_ratio_compensated.200000", 0.8, False,
           "felt / virtual, 200 kN/m, opt-in stretch compensation", ""),
    Target("view_lateness_p99_ratio", 1.2, True, "real-time p99 lateness, view / no view", "x"),
    Target("view_overrun_ratio", 1.2, True, "real-time overruns, view / no view", "x"),
    Target("view_update_hz_server", 30.0, False, "live view frames rendered", "Hz"),
    Target("view_update_hz_client", 30.0, False, "live view updates received by the page", "Hz"),
    Target("env_control_step_us_median", 10.0, True, "step: 20k mesh, movable box, friction",
           "us"),
    Target("env_control_step_us_p99", 20.0, True, "step: 20k mesh, movable box, p99", "us"),
)


@dataclass
class BenchReport:
    """Results of one benchmark run.

    Attributes:
        results: Every measured key and value, flattened (nested maps joined with ``.``).
        machine: The machine's description (CPU, cores, Python and library versions).
        errors: Topic name -> error message, for topics that failed to run.
        seconds: Wall time of the whole run [s].
    """

    results: dict[str, Any]
    machine: dict[str, Any]
    errors: dict[str, str]
    seconds: float

    def to_json(self) -> dict[str, Any]:
        return {
            "machine": self.machine,
            "results": self.results,
            "errors": self.errors,
            "seconds": self.seconds,
            "targets": {
                t.key: {
                    "limit": t.limit,
                    "upper": t.upper,
                    "value": self.results.get(t.key),
                    "met": _met(t, self.results.get(t.key)),
                }
                for t in TARGETS
            },
        }

    def markdown(self) -> str:
        """A Markdown table: benchmark, target, value, baseline, ratio, met."""
        lines = [
            "| benchmark | target | measured | baseline (same run) | met |",
            "|---|---|---|---|---|",
        ]
        for t in TARGETS:
            value = self.results.get(t.key)
            base_key = _baseline_key(t.key)
            base = self.results.get(base_key)
            met = _met(t, value)
            lines.append(
                f"| {t.label} | {t.describe()} | {_fmt(value, t.unit)} | "
                f"{_fmt(base, t.unit) if base is not None else '-'}"
                f"{_ratio(value, base, t.upper)} | "
                f"{'yes' if met else ('no' if met is False else 'not run')} |"
            )
        m = self.machine
        lines.append("")
        lines.append(
            f"Machine: {m.get('cpu')}, {m.get('cores')} cores, Python {m.get('python')}, "
            + ", ".join(f"{k} {v}" for k, v in m.get("packages", {}).items())
            + f". Run took {self.seconds:.1f} s."
        )
        if self.errors:
            lines.append("")
            for topic, message in self.errors.items():
                lines.append(f"- {topic}: failed: {message}")
        return "\n".join(lines) + "\n"


def run_benchmarks(
    quick: bool = False,
    topics: Sequence[str] = TOPICS,
    progress: Callable[[str], None] | None = None,
) -> BenchReport:
    """Run the benchmark topics and collect their results.

    Args:
        quick: Shorter runs (the whole set in under about 60 s).
        topics: Which topic modules to run.
        progress: Called with a line of text before each topic.

    Returns:
        The :class:`BenchReport`. A topic that raises is recorded in ``errors`` and the others
        still run.
    """
    start = time.perf_counter()
    results: dict[str, Any] = {}
    errors: dict[str, str] = {}
    for topic in topics:
        if progress is not None:
            progress(f"bench: {topic} ...")
        try:
            module = importlib.import_module(f"{__package__}.{topic}")
            out = module.run(quick)
        except Exception as exc:  # a failing topic must not lose the others' numbers
            errors[topic] = f"{type(exc).__name__}: {exc}"
            continue
        results.update(_flatten(out))
    return BenchReport(results, machine_info(), errors, time.perf_counter() - start)


def machine_info() -> dict[str, Any]:
    """CPU model, core count, OS, Python and library versions."""
    cpu = platform.processor() or platform.machine()
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.lower().startswith("model name"):
                cpu = line.split(":", 1)[1].strip()
                break
    except OSError:
        pass
    packages = {}
    for name in ("cablehaptics", "numpy", "scipy", "mujoco", "numba"):
        try:
            packages[name] = metadata.version(name)
        except metadata.PackageNotFoundError:
            continue
    return {
        "cpu": cpu,
        "cores": os.cpu_count(),
        "platform": platform.platform(),
        "python": sys.version.split()[0],
        "packages": packages,
    }


def write_report(report: BenchReport, json_path: str | Path, markdown_path: str | Path) -> None:
    """Write the JSON file and the Markdown table."""
    Path(json_path).write_text(json.dumps(report.to_json(), indent=2, default=_jsonable))
    Path(markdown_path).write_text(report.markdown())


def _flatten(d: dict[str, Any], prefix: str = "") -> dict[str, Any]:
    out: dict[str, Any] = {}
    for k, v in d.items():
        key = f"{prefix}{k}"
        if isinstance(v, dict) and all(isinstance(x, int | float | bool) for x in v.values()):
            out[key] = v  # keep the map as the issue names it ...
            out.update(_flatten(v, key + "."))  # ... and its entries addressable for targets
        else:
            out[key] = v
    return out


def _baseline_key(key: str) -> str:
    head, _, tail = key.partition(".")
    return f"{head}_baseline.{tail}" if tail else f"{key}_baseline"


def _met(t: Target, value: Any) -> bool | None:
    if not isinstance(value, int | float) or isinstance(value, bool) or not math.isfinite(value):
        return None
    return t.met(float(value))


def _fmt(value: Any, unit: str) -> str:
    if isinstance(value, dict):
        return "see JSON"
    if not isinstance(value, int | float) or isinstance(value, bool):
        return "-" if value is None else str(value)
    return f"{value:.3g} {unit}".strip()


def _ratio(value: Any, base: Any, upper: bool) -> str:
    if not all(isinstance(v, int | float) and not isinstance(v, bool) for v in (value, base)):
        return ""
    if value == 0 or base == 0:
        return ""
    r = base / value if upper else value / base
    return f" ({r:.3g}x better)" if r >= 1 else f" ({1 / r:.3g}x worse)"


def _jsonable(value: Any) -> Any:
    try:
        return float(value)
    except (TypeError, ValueError):
        return str(value)
