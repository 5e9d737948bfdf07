"""The machine's CPU accounting used by the benchmarks (runtime.stalls.cpu_busy_ticks and
busy_fraction, bench.viewer's per-role CPU use), on fake /proc files and on the real one."""

from __future__ import annotations

import math
import os
import subprocess
import sys

from cablehaptics.bench.viewer import _cpu_use, _tree_cpu
from cablehaptics.runtime.stalls import busy_fraction, cpu_busy_ticks

STAT = """\
cpu  300 0 100 1000 50 0 10 0 0 0
cpu0 100 0 50 500 20 0 5 0 0 0
cpu1 200 0 50 500 30 0 5 0 0 0
intr 12345
"""


def test_busy_ticks_exclude_idle_and_iowait(tmp_path):
    path = tmp_path / "stat"
    path.write_text(STAT)
    got = cpu_busy_ticks(str(path))
    # busy = user + nice + system + irq + softirq + steal; total adds idle and iowait
    assert got == {0: (155, 675), 1: (255, 785)}
    assert cpu_busy_ticks(str(tmp_path / "missing")) == {}


def test_busy_fraction_between_two_readings():
    before = {0: (155, 675), 1: (255, 785)}
    after = {0: (255, 775), 1: (255, 885), 2: (5, 5)}
    got = busy_fraction(before, after)
    assert got[0] == 1.0 and got[1] == 0.0 and got[2] == 1.0
    assert math.isnan(busy_fraction({0: (1, 2)}, {0: (1, 2)})[0])


def test_a_spinning_child_shows_as_cpu_use_of_its_role():
    # the child burns 0.5 s of its own CPU time (not wall time: the machine may be loaded),
    # says so, and waits to be read
    child = subprocess.Popen([sys.executable, "-c",
                              "import time, sys\n"
                              "while time.process_time() < 0.5:\n    pass\n"
                              "print('done', flush=True)\ntime.sleep(30)\n"],
                             stdout=subprocess.PIPE, text=True)
    try:
        assert child.stdout is not None and child.stdout.readline().strip() == "done"
        got = _tree_cpu((os.getpid(), child.pid))
    finally:
        child.kill()
        child.wait()
    role, seconds = got[child.pid]
    assert role == "playwright" and got[os.getpid()][0] == "viewer"
    assert 0.45 <= seconds < 5.0  # clock ticks of 10 ms
    before = {child.pid: (role, seconds - 0.25)}
    use = _cpu_use(before, {**got, 99999999: ("gpu-process", 0.25)}, 0.5)
    assert abs(use["playwright"] - 0.5) < 1e-9 and abs(use["gpu-process"] - 0.5) < 1e-12


def test_the_pooled_rate_is_every_period_of_every_run_with_exact_intervals():
    from scipy.stats import chi2

    from cablehaptics.bench.runtime import pooled_rate

    runs = [{"steps": 60000, "overruns": 9, "overrun_incidents": 4, "overruns_machine": 7},
            {"steps": 10000, "overruns": 0, "overrun_incidents": 0, "overruns_machine": 0},
            {"steps": 10000, "overruns": 5, "overrun_incidents": 2, "overruns_machine": 1}]
    got = pooled_rate(runs)
    n = 80000
    assert got["steps"] == n and got["overruns"] == 14 and got["incidents"] == 6
    assert got["overrun_fraction"] == 14 / n and got["runs"] == 3
    assert got["overruns_machine"] == 8
    # Garwood's exact interval from the chi-square quantiles
    assert abs(got["overrun_fraction_low95"] - chi2.ppf(0.025, 28) / 2 / n) < 1e-12
    assert abs(got["overrun_fraction_high95"] - chi2.ppf(0.975, 30) / 2 / n) < 1e-12
    assert abs(got["incident_rate_high95"] - chi2.ppf(0.975, 14) / 2 / n) < 1e-12
    none = pooled_rate([{"steps": 1000, "overruns": 0, "overrun_incidents": 0,
                         "overruns_machine": 0}])
    assert none["overrun_fraction_low95"] == 0.0
    assert abs(none["overrun_fraction_high95"] - chi2.ppf(0.975, 2) / 2 / 1000) < 1e-12
    assert math.isnan(pooled_rate([])["overrun_fraction"])
