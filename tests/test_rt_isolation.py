"""The real-time loop's isolation and its diagnosis: the CPU pinning, the idle latency hold, the
companions' placement (affinity and nice of a child), the stall witness (injected gaps, a
SIGSTOPped witness), the overrun windows against the loop's own count, the attribution against
brute force, and the Poisson intervals against scipy.stats. No timing is asserted."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

import cablehaptics as ch
from cablehaptics._lifecycle import apply_placement, child_setup
from cablehaptics.errors import ConfigurationError
from cablehaptics.runtime import run_loop
from cablehaptics.runtime.pacing import (
    RealtimeOptions,
    RealtimeSession,
    _claim_cpu,
    _hold_idle_latency,
    companion_cpus,
    enter_realtime,
    loop_cpu,
)
from cablehaptics.runtime.stalls import (
    StallWitness,
    attribute_overruns,
    cpu_steal_ticks,
    overrun_windows,
    poisson_interval,
    rate_ratio_interval,
    thread_usage,
    watch,
)

sys.path.insert(0, str(Path(__file__).parent))
from _runtime_fakes import FakeClock, FakeController, FakeDevice

LINUX = sys.platform.startswith("linux")
ALLOWED = set(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else {0}


# ------------------------------------------------------------------------------ placement
def test_auto_pins_the_last_allowed_cpu_only_with_two_or_more():
    if len(ALLOWED) >= 2:
        assert loop_cpu("auto") == max(ALLOWED)
        assert companion_cpus("auto") == ALLOWED - {max(ALLOWED)}
    else:
        assert loop_cpu("auto") is None and companion_cpus("auto") is None
    assert loop_cpu(None) is None and companion_cpus(None) is None
    assert loop_cpu(3) == 3


@pytest.mark.parametrize(("options", "field"), [
    (RealtimeOptions(cpu=-1), "cpu"), (RealtimeOptions(cpu="any"), "cpu"),
    (RealtimeOptions(cpu=True), "cpu"), (RealtimeOptions(idle_latency_us=-5), "idle_latency_us"),
    (RealtimeOptions(idle_latency_us=1.5), "idle_latency_us"),
])
def test_bad_isolation_options_name_their_field(options, field):
    with pytest.raises(ConfigurationError, match=field):
        options.check(1e-3)


@pytest.mark.skipif(not LINUX, reason="affinity and /proc are Linux")
def test_enter_realtime_pins_the_thread_and_restores_its_cpus():
    before = os.sched_getaffinity(0)
    cpu = max(ALLOWED)
    fifo, _mlock, rt = enter_realtime(RealtimeOptions(priority=None, cpu=cpu,
                                                      idle_latency_us=None))
    try:
        assert os.sched_getaffinity(0) == {cpu}
        assert rt.cpu == cpu and not fifo
    finally:
        rt()
    assert os.sched_getaffinity(0) == before
    report = rt.report()
    assert report["cpu"] == cpu
    for key in ("voluntary_switches", "involuntary_switches", "minor_faults", "major_faults"):
        assert isinstance(report[key], int) and report[key] >= 0


@pytest.mark.skipif(not LINUX, reason="affinity is Linux")
def test_what_cannot_be_had_is_reported_not_raised(tmp_path):
    # a CPU that does not exist, and an idle-latency device that cannot be opened
    _fifo, _mlock, rt = enter_realtime(RealtimeOptions(priority=None, cpu=4096,
                                                       idle_latency_us=None))
    rt()
    assert rt.cpu == -1 and any("CPU 4096" in n for n in rt.notes)
    held = RealtimeSession()
    _hold_idle_latency(held, 0, path=str(tmp_path / "no" / "cpu_dma_latency"))
    assert held.idle_latency_us == -1 and "cpu_dma_latency" in held.notes[0]


def test_the_idle_latency_request_is_held_while_the_run_lasts(tmp_path):
    # a plain file stands in for /dev/cpu_dma_latency: the native int is written, and the file
    # is closed when the session is undone
    path = tmp_path / "qos"
    path.write_bytes(b"")
    rt = RealtimeSession()
    _hold_idle_latency(rt, 7, path=str(path))
    assert rt.idle_latency_us == 7
    assert int.from_bytes(path.read_bytes()[:4], sys.byteorder, signed=True) == 7
    fd_count = len(os.listdir("/proc/self/fd")) if LINUX else 0
    rt()
    if LINUX:
        assert len(os.listdir("/proc/self/fd")) == fd_count - 1


def test_two_loops_never_claim_the_same_cpu(tmp_path):
    first, second, third = RealtimeSession(), RealtimeSession(), RealtimeSession()
    assert _claim_cpu(first, [3, 2], str(tmp_path)) == 3
    assert _claim_cpu(second, [3, 2], str(tmp_path)) == 2
    assert _claim_cpu(third, [3, 2], str(tmp_path)) is None  # all held: not pinned
    assert any("held by another" in n for n in third.notes)
    first()  # the first run ends: its CPU is free again
    assert _claim_cpu(third, [3, 2], str(tmp_path)) == 3
    second()
    third()


_CHILD = ("import os; print(sorted(os.sched_getaffinity(0)), "
          "os.getpriority(os.PRIO_PROCESS, 0), flush=True)")


@pytest.mark.skipif(not LINUX, reason="affinity is Linux")
def test_a_companion_child_starts_on_its_cpus_at_a_lower_priority():
    cpus = {min(ALLOWED)}
    mine = os.getpriority(os.PRIO_PROCESS, 0)
    out = subprocess.run([sys.executable, "-c", _CHILD], capture_output=True, text=True,
                         check=True, preexec_fn=child_setup(cpus, 5)).stdout.split("]")
    assert out[0] + "]" == str(sorted(cpus))
    assert int(out[1]) == min(mine + 5, 19)
    # no placement: the child keeps the parent's CPUs and priority
    out = subprocess.run([sys.executable, "-c", _CHILD], capture_output=True, text=True,
                         check=True, preexec_fn=child_setup(None, None)).stdout.split("]")
    assert set(eval(out[0] + "]")) == ALLOWED and int(out[1]) == mine


def test_an_impossible_placement_is_described():
    problems = apply_placement({99999}, None)
    assert problems and "99999" in problems[0]


def test_the_viewer_goes_where_the_loop_is_not():
    from cablehaptics.viewer.process import may_use_fifo, viewer_placement

    cpus, nice = viewer_placement()
    # lowered only when the loop cannot be SCHED_FIFO (root here and in CI: not lowered)
    assert nice == (None if may_use_fifo() else 10)
    assert may_use_fifo() == (os.geteuid() == 0 or __import__("resource").getrlimit(
        __import__("resource").RLIMIT_RTPRIO)[0] != 0)
    if len(ALLOWED) >= 2:
        assert cpus == frozenset(ALLOWED - {loop_cpu("auto")})
    else:
        assert cpus is None
    assert viewer_placement(None, None) == (None, None)
    assert viewer_placement({0}, 3) == (frozenset({0}), 3)
    with pytest.raises(ConfigurationError, match=r"viewer\.cpus"):
        viewer_placement("loop")
    with pytest.raises(ConfigurationError, match=r"viewer\.nice"):
        viewer_placement("auto", 40)


# ------------------------------------------------------------------------------ the witness
class _JumpClock:
    """A clock that advances by ``step`` a read, plus a scripted jump at given reads."""

    def __init__(self, step: float, jumps: dict[int, float]) -> None:
        self.t = 0.0
        self.n = 0
        self.step = step
        self.jumps = jumps

    def __call__(self) -> float:
        self.n += 1
        self.t += self.step + self.jumps.get(self.n, 0.0)
        return self.t


def test_the_witness_records_exactly_the_injected_gaps():
    jumps = {50: 2e-3, 51: 400e-6, 300: 0.25, 777: 301e-6 - 100e-6}
    clock = _JumpClock(100e-6, jumps)
    gaps, reads = watch(lambda: clock.n >= 1000, threshold=300e-6, clock=clock,
                        sleep=lambda s: None)
    assert reads == 1000
    # each gap is (the read before, the read after): its length is the step plus the jump
    lengths = [round(b - a, 9) for a, b in gaps]
    assert lengths == [round(100e-6 + j, 9) for _n, j in sorted(jumps.items())]
    assert [round(a, 9) for a, _b in gaps] == [round((n - 1) * 100e-6 + sum(
        j for m, j in jumps.items() if m < n), 9) for n in sorted(jumps)]
    # a step just under the threshold is not a gap
    clock = _JumpClock(299e-6, {})
    assert watch(lambda: clock.n >= 100, threshold=300e-6, clock=clock,
                 sleep=lambda s: None)[0] == []


@pytest.mark.skipif(not LINUX, reason="a child with /proc and SIGSTOP")
def test_a_stopped_witness_reports_a_gap_spanning_the_stop():
    witness = StallWitness(cpu=None, priority=None)
    try:
        assert witness.pid is not None
        time.sleep(0.1)
        os.kill(witness.pid, signal.SIGSTOP)
        t_stop = time.perf_counter()
        time.sleep(0.08)
        t_cont = time.perf_counter()
        os.kill(witness.pid, signal.SIGCONT)
        time.sleep(0.05)
    finally:
        report = witness.stop()
    assert report.error == ""
    assert report.reads > 10
    # while stopped it cannot read the clock: one gap holds the whole stop
    assert any(a <= t_stop and b >= t_cont for a, b in report.gaps), report.gaps[:5]
    assert report.to_dict()["n_gaps"] == len(report.gaps) >= 1


def test_a_witness_that_cannot_start_says_so(monkeypatch):
    monkeypatch.setattr(sys, "executable", "/nonexistent/python")
    report = StallWitness().stop()
    assert report.gaps == [] and "did not start" in report.error


# ------------------------------------------------------------------------------ attribution
def _stalled_run(stalls: dict[int, float]):
    spec = ch.paper_device()
    clock = FakeClock(tick=1e-6)
    dev = FakeDevice(spec, clock=clock, work=lambda k: stalls.get(k, 0.2e-3))
    res = run_loop(dev, FakeController(spec), duration=0.06, realtime=True, clock=clock,
                   sleep=clock.sleep, priority=None, cpu=None, idle_latency_us=None)
    return res


def test_the_overrun_windows_are_the_loops_own_overruns():
    stalls = {5: 3.5e-3, 20: 1.05e-3, 40: 0.95e-3}
    res = _stalled_run(stalls)
    log = res.log
    win = overrun_windows(log["wall_time"], log["lateness"], log["compute_time"], 1e-3,
                          t_start=10.0)
    assert len(win) == res.timing.overruns
    ks = win[:, 0].astype(int).tolist()
    # 3.5 ms at period 5: it and the three after it, caught up back to back; 1.05 ms at 20:
    # one; 0.95 ms at 40: none (it ends before the next deadline)
    assert ks == [5, 6, 7, 8, 20]
    assert np.all(win[:, 2] > win[:, 1])
    assert np.all(win[:, 1] >= 10.0)


def _brute_force(windows, gaps, margin):
    return sum(any(g0 < end + margin and g1 > dl - margin for g0, g1 in gaps)
               for _k, dl, end in windows)


@settings(max_examples=60, deadline=None)
@given(st.lists(st.tuples(st.integers(0, 500), st.floats(0.0, 3.0)), max_size=30,
                unique_by=lambda x: x[0]),
       st.lists(st.tuples(st.floats(0.0, 0.6), st.floats(1e-4, 0.01)), max_size=30))
def test_attribution_matches_brute_force(over, gaps):
    over = sorted(over)
    windows = np.array([(k, k * 1e-3, k * 1e-3 + 1e-3 + extra * 1e-3) for k, extra in over],
                       dtype=float).reshape(-1, 3)
    gaps = [(a, a + d) for a, d in gaps]
    split = attribute_overruns(windows, gaps, margin=50e-6)
    assert split.machine == _brute_force(windows, gaps, 50e-6)
    assert split.machine + split.other == split.overruns == len(over)
    ks = [k for k, _ in over]
    assert split.incidents == sum(1 for i, k in enumerate(ks) if i == 0 or k - ks[i - 1] > 1)


def test_attribution_of_a_stalled_run_to_its_injected_machine_gaps():
    res = _stalled_run({5: 3.5e-3, 20: 1.05e-3})
    log = res.log
    t0 = 10.0
    win = overrun_windows(log["wall_time"], log["lateness"], log["compute_time"], 1e-3, t0)
    # a witness gap over the first stall only: its four overruns are the machine's, one
    # incident; the 1.05 ms period is the loop's own
    first = win[win[:, 0] == 5][0]
    split = attribute_overruns(win, [(first[1] + 1e-4, first[1] + 3e-3), (t0 + 5.0, t0 + 5.1)],
                               span=(t0, t0 + res.timing.wall_time))
    assert (split.machine, split.other, split.incidents, split.machine_incidents) == (4, 1, 2, 1)
    assert split.witness_gaps == 1 and split.machine_share == pytest.approx(0.8)
    # by chance: one gap of 2.9 ms in the run's 60 ms, against five windows
    span = res.timing.wall_time
    reach = win[:, 2] - win[:, 1] + 2 * 50e-6 + 2.9e-3
    assert split.machine_by_chance == pytest.approx(np.sum(1 - np.exp(-reach / span)))


def test_poisson_intervals_agree_with_the_chi_square_form():
    from scipy import stats

    for k in (0, 1, 3, 84):
        lo, hi = poisson_interval(k)
        assert hi == pytest.approx(stats.chi2.ppf(0.975, 2 * (k + 1)) / 2, rel=1e-9)
        assert lo == (0.0 if k == 0 else pytest.approx(stats.chi2.ppf(0.025, 2 * k) / 2,
                                                       rel=1e-9))
    ratio, lo, hi = rate_ratio_interval(84, 20000, 53, 40000)
    assert ratio == pytest.approx((84 / 20000) / (53 / 40000))
    p_lo = stats.beta.ppf(0.025, 84, 53 + 1)
    p_hi = stats.beta.ppf(0.975, 84 + 1, 53)
    assert lo == pytest.approx(p_lo / (1 - p_lo) * 2, rel=1e-9)
    assert hi == pytest.approx(p_hi / (1 - p_hi) * 2, rel=1e-9)
    assert rate_ratio_interval(0, 1.0, 0, 1.0)[1:] == (0.0, float("inf"))


# ------------------------------------------------------------------------------ the report
def test_timing_stats_carry_the_isolation_report_in_real_time_only():
    res = _stalled_run({})
    t = res.timing
    assert t.cpu == -1 and t.idle_latency_us == -1  # not asked for
    assert t.minor_faults >= 0 and t.involuntary_switches >= 0 and t.voluntary_switches >= 0
    assert np.isfinite(t.clock_start)
    spec = ch.paper_device()
    sim = run_loop(FakeDevice(spec), FakeController(spec), duration=0.01)
    assert sim.timing.cpu == -1 and sim.timing.minor_faults == -1
    assert np.isnan(sim.timing.clock_start)


@pytest.mark.skipif(not LINUX, reason="/proc/stat and RUSAGE_THREAD")
def test_the_machine_counters_read_this_machine():
    steal = cpu_steal_ticks()
    assert set(steal) == set(range(len(steal))) and len(steal) >= len(ALLOWED)
    assert all(v >= 0 for v in steal.values())
    before = thread_usage()
    import mmap

    # 2048 fresh anonymous pages, touched: minor faults of this thread (a fresh mapping, not
    # heap that an earlier test may have left faulted in)
    blob = mmap.mmap(-1, 8 * 1024 * 1024)
    for offset in range(0, len(blob), 4096):
        blob[offset] = 1
    after = thread_usage()
    blob.close()
    assert after["minor_faults"] > before["minor_faults"]
    assert cpu_steal_ticks("/nonexistent") == {}


# ------------------------------------------------------------------------------ the spin window
class _LateSleeper:
    """A clock whose sleeps oversleep by a scripted amount per sleep; reads cost ``tick``."""

    def __init__(self, oversleeps, tick=1e-6):
        self.now = 0.0
        self.tick = tick
        self.over = list(oversleeps)
        self.sleeps = []

    def __call__(self):
        self.now += self.tick
        return self.now

    def sleep(self, s):
        self.sleeps.append(s)
        self.now += s + (self.over.pop(0) if self.over else 0.0)


def test_the_adaptive_spin_window_widens_after_a_late_wake_and_shrinks_back():
    from cablehaptics.runtime.pacing import Pacer

    # the 2nd sleep wakes 350 us late: that period is late (past the 200 us window), the next
    # ones sleep to 350 + 20 us before their deadline, so the same oversleep is absorbed
    c = _LateSleeper([0.0, 350e-6, 350e-6] + [0.0] * 4000)
    pace = Pacer(200e-6, c, c.sleep, max_spin=500e-6, margin=20e-6, half_life=100)
    lates = [pace.wait(k * 1e-3) - k * 1e-3 for k in range(1, 4)]
    assert lates[0] < 5e-6 and lates[1] == pytest.approx(150e-6, abs=5e-6)
    assert lates[2] < 5e-6  # absorbed by the widened window
    # woken at 2.15 ms, it sleeps to 370 us before the deadline of 3 ms
    assert c.sleeps[2] == pytest.approx(3e-3 - 2.15e-3 - 370e-6, abs=5e-6)
    # the window decays back to the floor, by half every 100 waits
    for k in range(4, 2000):
        pace.wait(k * 1e-3)
    assert pace.guard == 200e-6
    # it never exceeds max_spin, and without max_spin it never adapts
    c = _LateSleeper([900e-6] * 10)
    pace = Pacer(200e-6, c, c.sleep, max_spin=500e-6)
    for k in range(1, 5):
        pace.wait(k * 2e-3)
    assert pace.guard == 500e-6
    c = _LateSleeper([900e-6] * 10)
    fixed = Pacer(200e-6, c, c.sleep)
    fixed.wait(2e-3)
    assert fixed.guard == 200e-6


def test_the_loop_paces_with_the_adaptive_window_of_its_options():
    opts = RealtimeOptions()
    pacer = opts.pacer(1e-3)
    assert pacer.spin_time == 200e-6 and pacer.max_spin == 500e-6
    assert opts.pacer(2.5e-4).max_spin == pytest.approx(125e-6)
    # a thread that is not SCHED_FIFO (this test's) keeps the fixed window
    if hasattr(os, "sched_getscheduler") and os.sched_getscheduler(0) != os.SCHED_FIFO:
        c = _LateSleeper([900e-6] * 10)
        normal = opts.pacer(1e-3, c, c.sleep)
        normal.wait(2e-3)
        normal.wait(4e-3)
        assert normal.max_spin == normal.guard == 200e-6
    assert RealtimeOptions(max_spin_time=200e-6).pacer(1e-3).max_spin == 200e-6
    # a spin window given alone stays fixed (the sleep-only baseline: spin_time=0)
    assert RealtimeOptions(spin_time=0.0).pacer(1e-3).max_spin == 0.0
    assert RealtimeOptions(spin_time=1e-4, max_spin_time=3e-4).pacer(1e-3).max_spin == 3e-4
    with pytest.raises(ConfigurationError, match="max_spin_time"):
        RealtimeOptions(max_spin_time=2e-3).check(1e-3)
