"""The kernel's account of overruns (runtime.stalls: SchedTrace, parse_sched_trace,
explain_overruns, switch_in_sources), checked on traces built event by event for each cause,
and once against the running kernel where tracefs is available."""

from __future__ import annotations

import os
import time

import numpy as np
import pytest

from cablehaptics.bench.viewer import incidents_needed
from cablehaptics.runtime.stalls import (
    SchedTrace,
    explain_overruns,
    overrun_windows,
    parse_sched_trace,
    rate_ratio_interval,
    switch_in_sources,
)

LOOP, WITNESS, HOG, VIEWER = 100, 200, 300, 400
DT = 1e-3


def _line(t: float, cpu: int, comm: str, pid: int, name: str, rest: str) -> str:
    return f"{comm:>16}-{pid:<7} [{cpu:03d}] d..2. {t:.6f}: {name}: {rest}"


def _switch(t, cpu, prev, prev_pid, state, nxt, next_pid, prio=120):
    return _line(t, cpu, prev, prev_pid, "sched_switch",
                 f"prev_comm={prev} prev_pid={prev_pid} prev_prio={prio} prev_state={state} "
                 f"==> next_comm={nxt} next_pid={next_pid} next_prio=49")


def _waking(t, cpu, comm, pid, target):
    return _line(t, cpu, comm, pid, "sched_waking",
                 f"comm=python pid={target} prio=49 target_cpu={cpu:03d}")


class _Machine:
    """A two-CPU trace: a witness ticking on CPU 0 every 100 us, the loop on CPU 1 woken 300 us
    before each deadline and done 30 us after it, unless a period is given a cause."""

    def __init__(self, periods: int = 40) -> None:
        self.lines: list[str] = ["# tracer: nop", "#"]
        self.periods = periods
        self.lateness = np.zeros(periods)
        self.compute = np.full(periods, 30e-6)
        self.quiet: list[tuple[float, float, tuple[int, ...]]] = []  # (from, to, cpus)
        self.end = 0.0

    def witness(self, t0: float, t1: float) -> None:
        for t in np.arange(t0, t1, 100e-6):
            self.lines.append(_waking(t, 0, "swapper/0", 0, WITNESS))

    def period(self, k: int, *, wake: float = -300e-6, switch_in: float | None = None,
               holder: tuple[str, int] = ("swapper/1", 0), compute: float = 30e-6,
               preempted_for: tuple[str, int] | None = None) -> None:
        d = k * DT
        w = d + wake
        if w < self.end:  # still busy from the last period: no sleep, no switch
            start = max(self.end, d)
            self.lateness[k] = start - d
            self.compute[k] = compute
            self._finish(k, start + compute)
            return
        s = w + 5e-6 if switch_in is None else d + switch_in
        self.lines.append(_waking(w, 1, holder[0], holder[1], LOOP))
        if holder[1] != 0:  # the holder keeps ticking until it lets the loop in
            for t in np.arange(w + 50e-6, s, 100e-6):
                self.lines.append(_line(t, 1, holder[0], holder[1], "local_timer_entry",
                                        "vector=236"))
        self.lines.append(_switch(s, 1, holder[0], holder[1], "R", "python", LOOP))
        start = max(s, d)
        self.lateness[k] = start - d
        if preempted_for is not None:
            self.lines.append(_switch(start + 5e-6, 1, "python", LOOP, "R", *preempted_for))
            self.lines.append(_switch(start + compute - 10e-6, 1, *preempted_for, "S",
                                      "python", LOOP))
        self.compute[k] = compute
        self._finish(k, start + compute)

    def _finish(self, k: int, end: float) -> None:
        self.end = end
        if (k + 1) * DT - 300e-6 > end:  # it sleeps until the next period
            self.lines.append(_switch(end + 2e-6, 1, "python", LOOP, "S", "swapper/1", 0,
                                      prio=49))

    def silence(self, t0: float, t1: float, cpus: tuple[int, ...]) -> None:
        self.quiet.append((t0, t1, cpus))

    def text(self) -> str:
        out = []
        for line in self.lines:
            if line.startswith("#"):
                out.append(line)
                continue
            ev = parse_sched_trace(line)[0]
            if any(a <= ev[0] < b and ev[1] in cpus for a, b, cpus in self.quiet):
                continue
            out.append(line)
        return "\n".join(out) + "\n"

    def windows(self) -> np.ndarray:
        wall = np.arange(self.periods) * DT + self.lateness
        return overrun_windows(wall, self.lateness, self.compute, DT, 0.0)


def _scenario(kind: str) -> tuple[_Machine, int]:
    m = _Machine()
    k = 20
    m.witness(0.0, m.periods * DT)
    for j in range(1, m.periods):
        d = j * DT
        if j != k:
            m.period(j, holder=("python", 900 + j) if j % 3 else ("swapper/1", 0))
            continue
        if kind == "vm_stall":
            m.silence(d - 290e-6, d + 1.2e-3, (0, 1))
            m.period(j, wake=1.2e-3)
        elif kind == "wake_latency":
            m.period(j, holder=("hog", HOG), switch_in=1.1e-3)
        elif kind == "preempted":
            m.period(j, compute=1.2e-3, preempted_for=("irq/24-virtio", VIEWER))
        elif kind == "cpu_stall":
            m.silence(d - 290e-6, d + 1.2e-3, (1,))
            m.period(j, wake=1.2e-3, holder=("python", 777))
        elif kind == "own":
            m.period(j, compute=1.2e-3)
    return m, k


@pytest.mark.parametrize("kind", ["vm_stall", "wake_latency", "preempted", "cpu_stall", "own"])
def test_each_injected_cause_is_named(kind):
    m, k = _scenario(kind)
    events = parse_sched_trace(m.text())
    windows = m.windows()
    causes = explain_overruns(windows, m.lateness, events, LOOP)
    assert [c.period for c in causes] == [k]
    c = causes[0]
    assert c.kind == kind
    assert c.periods == int(np.sum(windows[:, 0] >= k))
    if kind == "wake_latency":
        assert c.holder == f"hog:{HOG}"
        assert c.wake_to_run == pytest.approx(1.1e-3 + 300e-6, abs=2e-6)
    if kind == "preempted":
        assert c.holder == f"irq/24-virtio:{VIEWER}"
    if kind == "vm_stall":
        assert c.silence > 1.2e-3
    if kind in ("own", "preempted"):
        assert c.silence < 300e-6  # the witness kept ticking


def test_a_run_without_overruns_has_no_causes():
    m = _Machine()
    m.witness(0.0, m.periods * DT)
    for j in range(1, m.periods):
        m.period(j)
    assert explain_overruns(m.windows(), m.lateness, parse_sched_trace(m.text()), LOOP) == []


def test_the_switch_in_sources_match_a_count_by_hand():
    m, k = _scenario("wake_latency")
    events = parse_sched_trace(m.text())
    wake = np.arange(m.periods) * DT + m.lateness
    src = switch_in_sources(wake, m.lateness, m.compute, DT, events, LOOP, companions=[HOG])
    expect: dict[str, dict[str, int]] = {}
    for j in range(1, m.periods):
        # the period after the late one does not sleep (it starts late, at once)
        key = "companion" if j == k else "stayed" if j == k + 1 else (
            "other" if j % 3 else "idle")
        row = expect.setdefault(key, {"periods": 0, "late": 0, "incidents": 0})
        row["periods"] += 1
        row["late"] += int(m.lateness[j] > 50e-6)
        row["incidents"] += int(m.lateness[j] + m.compute[j] > DT)
    assert src == expect
    # without companions the hog is just another process
    src2 = switch_in_sources(wake, m.lateness, m.compute, DT, events, LOOP)
    assert src2["other"]["incidents"] == 1 and "companion" not in src2


def test_the_parser_reads_the_kernels_format():
    text = "\n".join([
        "# tracer: nop",
        "#           TASK-PID     CPU#  |||||  TIMESTAMP  FUNCTION",
        "          <idle>-0       [001] d.h2. 18530.100400: local_timer_entry: vector=236",
        " ThreadPoolForeg-7611    [000] d..2. 18530.100312: sched_switch: prev_comm="
        "ThreadPoolForeg prev_pid=7611 prev_prio=120 prev_state=R ==> next_comm=python "
        "next_pid=7657 next_prio=39",
        "   kworker/u8:1-27221   [001] d..3. 18530.100500: sched_waking: comm=python pid=5 "
        "prio=49 target_cpu=001",
        "not an event line",
    ])
    ev = parse_sched_trace(text)
    assert [(e[1], e[2], e[3], e[4]) for e in ev] == [
        (0, "ThreadPoolForeg", 7611, "sched_switch"), (1, "<idle>", 0, "local_timer_entry"),
        (1, "kworker/u8:1", 27221, "sched_waking")]
    assert ev[0][0] == pytest.approx(18530.100312)


def test_a_trace_that_cannot_be_had_says_why(tmp_path):
    trace = SchedTrace(root=str(tmp_path))  # no instances/ there: not a tracefs
    assert trace.error
    trace.start()
    assert trace.stop() == []
    trace.close()
    assert list(tmp_path.iterdir()) == []


def _tracefs() -> str | None:
    for root in ("/sys/kernel/tracing", "/sys/kernel/debug/tracing"):
        if os.path.isdir(os.path.join(root, "instances")) and os.access(root, os.W_OK):
            return root
    return None


@pytest.mark.skipif(_tracefs() is None, reason="needs root and a mounted tracefs")
def test_the_kernel_records_this_process_sleeping():
    with SchedTrace(buffer_kb=2048) as trace:
        if trace.error:
            pytest.skip(trace.error)
        trace.start()
        t0 = time.perf_counter()
        for _ in range(20):
            time.sleep(0.002)
        t1 = time.perf_counter()
        events = trace.stop()
    me = str(os.getpid())
    outs = [e for e in events if e[4] == "sched_switch" and f"prev_pid={me} " in e[5]
            and t0 <= e[0] <= t1]
    assert len(outs) >= 15  # every sleep switches this thread out (mono clock = perf_counter)
    assert not os.path.exists(trace.dir or "/nonexistent")


def test_the_power_of_the_view_benchmark_is_the_least_count_that_shows_1_2():
    n = incidents_needed(1.2)
    assert rate_ratio_interval(n, 1.0, n, 1.0)[2] < 1.2
    assert rate_ratio_interval(n - 1, 1.0, n - 1, 1.0)[2] >= 1.2


def test_entering_real_time_starts_no_child(monkeypatch):
    """The C library is found without running ``ldconfig`` (a fork of the locked process at
    the loop's priority)."""
    import subprocess

    from cablehaptics.runtime.pacing import RealtimeOptions, enter_realtime

    def no_child(*_a, **_k):
        raise AssertionError("enter_realtime started a child process")

    monkeypatch.setattr(subprocess, "Popen", no_child)
    _fifo, _mlock, restore = enter_realtime(RealtimeOptions(priority=None, idle_latency_us=None))
    try:
        assert not [n for n in restore.notes if n.startswith("libc")]
    finally:
        restore()


def test_an_incident_before_the_trace_begins_is_untraced_not_a_stall():
    m, k = _scenario("vm_stall")
    events = parse_sched_trace(m.text())
    kept = [e for e in events if e[0] > k * DT + 0.5e-3]  # the buffer lost its oldest events
    causes = explain_overruns(m.windows(), m.lateness, kept, LOOP)
    assert [c.kind for c in causes] == ["untraced"]


def test_companion_threads_are_every_thread_of_the_tree():
    import subprocess
    import sys
    import threading

    from cablehaptics.runtime.stalls import companion_threads

    # a child that starts a grandchild, so the tree has two levels below the parent
    child = subprocess.Popen([sys.executable, "-c",
                              "import subprocess, sys, time; "
                              "g = subprocess.Popen([sys.executable, '-c', "
                              "'import time; time.sleep(30)']); "
                              "print(g.pid, flush=True); time.sleep(30)"],
                             stdout=subprocess.PIPE, text=True)
    stop = threading.Event()
    extra = threading.Thread(target=stop.wait)
    extra.start()
    try:
        grandchild = int(child.stdout.readline())
        threads = set(companion_threads([os.getpid()]))
        mine = {int(t) for t in os.listdir(f"/proc/{os.getpid()}/task")}
        assert mine <= threads and extra.native_id in threads
        assert {child.pid, grandchild} <= threads
        assert set(companion_threads([child.pid])) == {child.pid, grandchild}
    finally:
        stop.set()
        extra.join()
        child.kill()
        child.wait()
        try:
            os.kill(grandchild, 9)
        except (OSError, UnboundLocalError):
            pass


def _ipi(t, cpu, comm, pid, target, callsite, callback):
    if isinstance(target, int):
        return _line(t, cpu, comm, pid, "ipi_send_cpu",
                     f"cpu={target} callsite={callsite} callback={callback}")
    return _line(t, cpu, comm, pid, "ipi_send_cpumask",
                 f"cpumask={target} callsite={callsite} callback={callback}")


TLB_SITE = "on_each_cpu_cond_mask+0x20/0x60"
CALL_CB = "generic_smp_call_function_single_interrupt+0x0/0x10"


def test_the_ipi_census_counts_senders_kinds_and_hits_on_the_running_loop():
    from cablehaptics.runtime.stalls import ipi_census

    lines = [
        _switch(0.0010, 1, "hog", HOG, "S", "python", LOOP),          # the loop runs on CPU 1
        _ipi(0.0011, 0, "hog", HOG, 1, TLB_SITE, CALL_CB),             # other -> loop: tlb
        _ipi(0.0012, 1, "python", LOOP, 0, TLB_SITE, CALL_CB),         # own, to CPU 0
        _switch(0.0013, 1, "python", LOOP, "S", "hog", HOG),           # the loop sleeps
        _ipi(0.0014, 0, "hog", HOG, 1, "wakeup_preempt+0x90/0xa0", "0x0"),  # CPU 1 runs hog
        _switch(0.0020, 1, "hog", HOG, "R", "python", LOOP),
        _ipi(0.0021, 0, "viewer", VIEWER, "0-1", "smp_call_function_many_cond+0x1/0x2",
             CALL_CB),                                                 # a call to both CPUs
        _ipi(0.0030, 0, "hog", HOG, 1, TLB_SITE, CALL_CB),             # outside the span
    ]
    events = parse_sched_trace("\n".join(lines))
    got = ipi_census(events, LOOP, span=(0.0, 0.0025))
    assert got["own"] == {"tlb": 1}
    assert got["others"] == {"tlb": 1, "reschedule": 1, "call": 1}
    # hits while the loop ran on the target CPU: the hog's tlb at 1.1 ms and the viewer's call
    # (its CPU 1 half) at 2.1 ms; the reschedule at 1.4 ms found the hog there
    assert got["at_loop"] == {"tlb": 1, "call": 1}
    assert got["at_loop_own"] == {}
    assert ipi_census(events, LOOP, span=(0.0, 0.0025))["others"]["tlb"] == 1
    assert ipi_census(events, LOOP)["others"]["tlb"] == 2
    assert ipi_census(parse_sched_trace(_switch(0.1, 0, "a", 1, "S", "b", 2)), LOOP) == {}


@pytest.mark.skipif(_tracefs() is None or len(os.sched_getaffinity(0)) < 2,
                    reason="needs root, a mounted tracefs and two CPUs")
def test_the_kernel_shows_an_unmap_as_this_process_s_tlb_shootdown():
    """A thread of this process runs on another CPU while the main thread maps, touches and
    unmaps memory: the kernel must shoot down the other CPU's TLB, an IPI this process sent.

    The other thread must be on its CPU at each unmap (a CPU waiting for the GIL is idle and
    needs no shootdown), so it runs one long call that releases the GIL (zlib's compress of
    incompressible bytes, some 0.2-1 s) across the whole unmap loop. Another process on that
    CPU may still displace it for a while, so the experiment is tried up to three times."""
    import mmap
    import threading
    import zlib

    from cablehaptics.runtime.stalls import ipi_census

    cpus = sorted(os.sched_getaffinity(0))
    if len(cpus) < 2:
        pytest.skip("needs two CPUs")
    payload = os.urandom(16 << 20)
    started = threading.Event()

    def busy() -> None:
        os.sched_setaffinity(0, {cpus[1]})
        try:  # this thread only; the machine's other work would otherwise take the CPU
            os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(5))
        except OSError:
            pass
        started.set()
        zlib.compress(payload, 9)  # in C, without the GIL, in this process's address space

    old = os.sched_getaffinity(0)
    seen = []
    for _attempt in range(3):
        with SchedTrace(buffer_kb=4096) as trace:
            if trace.error:
                pytest.skip(trace.error)
            worker = threading.Thread(target=busy, daemon=True)
            os.sched_setaffinity(0, {cpus[0]})
            try:
                worker.start()
                started.wait(5.0)
                time.sleep(0.02)  # the worker is inside compress (the GIL is free)
                trace.start()
                for _ in range(200):
                    m = mmap.mmap(-1, 1 << 16)
                    m.write(b"x" * (1 << 16))
                    m.close()
                events = trace.stop()
            finally:
                worker.join()
                started.clear()
                os.sched_setaffinity(0, old)
        if not any(e[4].startswith("ipi_send") for e in events):
            pytest.skip("this kernel has no IPI events")
        got = ipi_census(events, os.getpid())
        seen.append(got["own"].get("tlb", 0))
        if seen[-1] >= 10:
            break
    assert max(seen) >= 10, seen
