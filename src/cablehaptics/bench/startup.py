"""Whole-command benchmarks: what a user waits for at the shell.

Each command runs in a fresh interpreter (``python -m cablehaptics.cli.main ...``), as the
``cablehaptics`` script runs it, and is timed from start to exit with ``time.perf_counter``
around ``subprocess.run``; the peak resident memory is the child's own (``VmHWM``; its
``ru_maxrss`` would include the forking benchmark process's image, which Linux keeps across
exec).

Keys:

- ``help_s`` (median over the repeats, and ``help_s_p99``): ``cablehaptics --help``.
  ``help_s_baseline``: a fresh interpreter importing every subpackage of cablehaptics, which is
  what ``--help`` did before the lazy imports (every command module imported the library at
  the top).
- ``device_s``: ``cablehaptics device`` on the paper device (geometry and the workspace summary).
  ``device_s_baseline``: the same numbers in a fresh interpreter by the routes the command used
  before it went numpy-only: the compiled forward kinematics for the home pose (numba), the
  workspace map over every grid cell with qhull's hull test, qhull's volume, HiGHS for the
  holding tensions. The benchmark checks that both print the same numbers
  (``device_same_output``).
- ``calibrate_command_s.N`` and ``calibrate_command_peak_mb.N``: ``cablehaptics calibrate`` of
  the synthetic N-pose measurements and visits (written once by ``synth-calibration`` into a
  temporary directory), with the result written to a JSON file, for N = 30 and 100,000
  (100,000 skipped with ``quick``).
"""

from __future__ import annotations

import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

import numpy as np

__all__ = ["run"]

#: Runs a command in-process and reports its own peak memory on stderr (KiB on Linux).
_WRAPPER = (
    "import sys\n"
    "def _peak_kib():\n"
    "    # VmHWM: this program's own peak resident memory. ru_maxrss would also count the\n"
    "    # image of the benchmark process that forked it (Linux keeps it across exec).\n"
    "    for line in open('/proc/self/status'):\n"
    "        if line.startswith('VmHWM:'):\n"
    "            return int(line.split()[1])\n"
    "    import resource\n"
    "    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss\n"
    "from cablehaptics.cli.main import main\n"
    "try:\n"
    "    rc = main(sys.argv[1:])\n"
    "except SystemExit as exc:\n"
    "    rc = exc.code or 0\n"
    "sys.stderr.write(f\"MAXRSS {_peak_kib()}\\n\")\n"
    "sys.exit(rc)\n"
)

_EAGER = (
    "import importlib, pkgutil, cablehaptics\n"
    "for info in pkgutil.iter_modules(cablehaptics.__path__):\n"
    "    if info.ispkg and info.name not in ('bench', 'cli'):\n"
    "        importlib.import_module('cablehaptics.' + info.name)\n"
)


#: The device summary by the earlier routes (numba, scipy); prints the numbers it shares with
#: ``cablehaptics device``, formatted as the command formats them.
_DEVICE_BASELINE = (
    "import numpy as np\n"
    "from scipy.spatial import ConvexHull\n"
    "from cablehaptics.device import paper_device\n"
    "from cablehaptics import kinematics as k\n"
    "spec = paper_device()\n"
    "mech = spec.mechanism\n"
    "home = spec.home_position()\n"
    "fs = k.ForceBall.holding(spec.platform.mass + spec.sensor.handle_mass, 10.0)\n"
    "lo, hi = spec.actuator.min_tension, spec.max_tension\n"
    "wmap = k.workspace_map(mech, fs, min_tension=lo, max_tension=hi, resolution=0.05)\n"
    "cond = wmap.condition_number[wmap.feasible & np.isfinite(wmap.condition_number)]\n"
    "weight = (spec.platform.mass + spec.sensor.handle_mass) * 9.81\n"
    "t = k.holding_tensions(mech, home, (0.0, 0.0, -weight), lo, method='highs')\n"
    "kk = k.structure_stiffness(mech, home, t, spec.cable_stiffness_ea)\n"
    "f = lambda v, d=4: '(' + ', '.join(f'{float(x):.{d}f}' for x in v) + ')'\n"
    "print(f(home))\n"
    "print(f'{ConvexHull(mech.effective_anchors).volume:.4f} m^3')\n"
    "print(f'{wmap.volume:.4f} m^3')\n"
    "print(f'{cond.min():.3f} .. {cond.max():.3f}')\n"
    "print(f'{mech.condition_number(mech.center):.3f} at the centre')\n"
    "print(f(t, 1))\n"
    "print(f(kk[2] / 1e3, 2))\n"
)


def _device_baseline(repeats: int) -> tuple[list[float], bool]:
    """Seconds of the baseline runs, and whether ``cablehaptics device`` prints its numbers."""
    times = []
    for _ in range(repeats + 1):
        t0 = time.perf_counter()
        done = subprocess.run([sys.executable, "-c", _DEVICE_BASELINE], check=True,
                              capture_output=True, text=True)
        times.append(time.perf_counter() - t0)
    command = subprocess.run([sys.executable, "-m", "cablehaptics.cli.main", "device"],
                             check=True, capture_output=True, text=True)
    same = all(line in command.stdout for line in done.stdout.splitlines())
    return times[1:], same


def _timed(argv: list[str]) -> tuple[float, float]:
    """Seconds and peak MB of one run of ``argv`` (a list of cablehaptics arguments)."""
    t0 = time.perf_counter()
    done = subprocess.run([sys.executable, "-c", _WRAPPER, *argv], capture_output=True,
                          text=True, check=False)
    seconds = time.perf_counter() - t0
    if done.returncode != 0:
        raise RuntimeError(f"cablehaptics {' '.join(argv)} failed: {done.stderr.strip()}")
    peak = [line for line in done.stderr.splitlines() if line.startswith("MAXRSS ")]
    return seconds, float(peak[-1].split()[1]) / 1024.0


def _repeat(argv: list[str], repeats: int) -> tuple[list[float], list[float]]:
    _timed(argv)  # warm-up: numba's and the OS's caches
    runs = [_timed(argv) for _ in range(repeats)]
    return [r[0] for r in runs], [r[1] for r in runs]


def _eager_import_s(repeats: int) -> list[float]:
    times = []
    for _ in range(repeats + 1):
        t0 = time.perf_counter()
        subprocess.run([sys.executable, "-c", _EAGER], check=True, capture_output=True)
        times.append(time.perf_counter() - t0)
    return times[1:]


def run(quick: bool) -> dict[str, Any]:
    """Time the whole commands (fewer repeats, and no n = 100,000 calibration, with ``quick``)."""
    repeats = 3 if quick else 9
    help_times, _ = _repeat(["--help"], repeats)
    device_times, device_peaks = _repeat(["device"], repeats)
    device_baseline, device_same = _device_baseline(repeats)
    out: dict[str, Any] = {
        "help_s": statistics.median(help_times),
        "help_s_p99": float(np.percentile(help_times, 99)),
        "help_s_baseline": statistics.median(_eager_import_s(repeats)),
        "device_s": statistics.median(device_times),
        "device_s_p99": float(np.percentile(device_times, 99)),
        "device_s_baseline": statistics.median(device_baseline),
        "device_same_output": device_same,
        "device_peak_mb": max(device_peaks),
        "calibrate_command_s": {},
        "calibrate_command_peak_mb": {},
    }
    sizes = (30,) if quick else (30, 100_000)
    with tempfile.TemporaryDirectory(prefix="cablehaptics-bench-") as tmp:
        for n in sizes:
            data = Path(tmp) / f"n{n}"
            _timed(["synth-calibration", "--poses", str(n), "--seed", "1", str(data)])
            times, peaks = [], []
            for k in range(repeats if n < 100_000 else max(3, repeats // 3)):
                result = data / f"result{k}.json"
                seconds, peak = _timed(["calibrate", str(data / "measurements.csv"), "--visits",
                                        str(data / "visits.csv"), "--quiet", "--out",
                                        str(result)])
                times.append(seconds)
                peaks.append(peak)
            out["calibrate_command_s"][str(n)] = statistics.median(times)
            out["calibrate_command_peak_mb"][str(n)] = max(peaks)
    if quick:
        out["startup_note"] = "quick: calibrate of n = 100,000 skipped; 3 repeats"
    return out
