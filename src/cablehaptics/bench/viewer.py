"""Live-view benchmarks: the real-time loop with and without a view attached, side by side.

Each run is the live session of ``cablehaptics view`` (box_sphere, the person's hand holding
still at home, supervisor with the overrun stop disabled so that every run lasts its whole
duration) at 1 kHz in real time, with the loop's defaults (SCHED_FIFO, mlockall, idle latency
held, not pinned) and a stall witness (:mod:`cablehaptics.runtime.stalls`) on the other CPU.
The viewed runs add the viewer process and a headless Chromium page (each in its own process,
as a person's would be, on every CPU but the last, which is left to the loop; at nice 10 only
if the loop could not have SCHED_FIFO). The runs alternate, baseline then viewed, ``rounds``
times in A/B, B/A order (a drift of the machine's load falls on both arms alike), 2 rounds of
3 s (quick) or 12 rounds of 10 s; the arms are pooled. More, shorter rounds than before (6 of
20 s): the same time per arm, twice the pairs, so one busy minute of a loaded machine weighs
less; the loop, the view (50 Hz aimed, >= 30 Hz required) and the browser are unchanged.

Keys (``run(quick)``):

- ``view_lateness_us_p99`` / ``_baseline``: p99 lateness over every period of each arm;
  ``view_lateness_p99_ratio`` their ratio (target <= 1.2);
- ``view_overrun_fraction`` / ``_baseline``: overruns per period of each arm;
  ``view_overrun_ratio`` = (viewed + 1e-4) / (baseline + 1e-4) (target <= 1.2): regularised by
  the runtime's own overrun target, so two arms below it give about 1;
  ``view_overrun_ratio_raw`` the plain ratio, with ``_low`` / ``_high`` its exact 95 % interval
  (conditional binomial) computed on **incidents** (runs of consecutive overruns, the
  independent events: one stall can cost several periods), ``view_overrun_incidents`` /
  ``_baseline`` their counts;
- ``view_overruns_machine`` / ``_baseline``: overruns coinciding with a gap of the witness (the
  machine stopped the other CPU too), and ``view_machine_share`` / ``_baseline`` their share;
  ``view_overrun_ratio_other`` the ratio of the rest (what a view could cause);
- ``view_late_incidents`` / ``_baseline``: runs of consecutive periods woken more than
  :data:`LATE` (100 us) after their deadline, and ``view_late_ratio`` (``_low`` / ``_high``, the
  exact 95 % interval): the same held-up loop at a threshold that it crosses ten times as
  often as it overruns, so the ratio has the power the overrun ratio lacks (beside the target,
  not instead of it);
- ``view_incidents_needed``: how many incidents each arm would need for a true ratio of 1 to
  be *shown* below 1.2 (the exact interval's upper end under 1.2): the overrun ratio's power;
- ``view_trace_*`` (root only, one more pair of rounds under a kernel trace, not pooled):
  ``view_trace_causes`` / ``_baseline`` (incidents by cause,
  :func:`~cablehaptics.runtime.stalls.explain_overruns`), ``_holders`` (the tasks that held the
  loop's CPU), ``_sources`` (what the loop's CPU ran before each period: idle, a companion,
  another process, or the loop stayed), ``_ipis`` (the IPIs by sender and kind, and those that
  reached the loop while it ran, :func:`~cablehaptics.runtime.stalls.ipi_census`),
  ``view_trace_error``;
- ``view_update_hz_server``: frames the viewer rendered per second of the viewed runs (median),
  ``view_update_hz_client``: websocket messages the page received per second (targets >= 30);
- ``view_snapshot_write_us_median`` / ``_p99``: the loop's cost of one snapshot write into the
  shared block, and ``view_link_us_median`` / ``_p99`` of the whole hook (control read,
  snapshot write) every ``every`` periods, timed in-process on the session's own record;
- ``view_lateness_us_p99_rounds`` (and ``_baseline``), ``view_overruns_rounds``,
  ``view_incidents_rounds``: each round's own numbers, in order;
- ``view_rounds``, ``view_duration_s``, ``view_cpu``, ``view_viewer_cpus``, ``view_nice``;
- the **busy arm** (``view_busy_*``): each round also runs the baseline with a plain busy loop
  where the viewer and the browser would be (same CPUs, same nice), rounds in A B C / C B A
  order. ``view_busy_ratio`` (busy / baseline incidents) and ``view_vs_busy_ratio`` (view /
  busy), each with its exact 95 % interval: if filling the other CPU with nothing but a loop
  raises the loop's incidents as much as the view does, the view's extra is the machine's
  response to load, not the view's; ``view_busy_overruns``, ``_overrun_fraction``,
  ``_overrun_incidents``, ``_overruns_machine``, ``_lateness_us_p99``, ``_late_incidents``;
- per arm (suffix ``""`` the view, ``_baseline``, ``_busy``): ``view_witness_gaps_per_min``
  (the machine's stalls seen on the other CPU), ``view_machine_incidents_per_min``,
  ``view_incidents_per_min``, ``view_cpu_busy`` (each CPU's busy fraction, ``/proc/stat``,
  median over rounds), ``view_interrupts_per_s`` (what each CPU took per second, by kind);
- ``view_companion_cpu_use``: CPU seconds per second of the viewer, the browser driver and
  each kind of Chromium process (``gpu-process`` is where SwiftShader renders each frame),
  median over the viewed rounds.
"""

from __future__ import annotations

import math
import statistics
import time
from typing import Any

__all__ = ["run"]

_ARGS = ["--headless", "--no-sandbox", "--use-gl=angle", "--use-angle=swiftshader",
         "--enable-unsafe-swiftshader", "--disable-background-networking",
         "--disable-component-update", "--disable-sync", "--no-first-run"]
#: The browser side, in its own process (as a person's browser would be): open the page, say
#: "ready", then count the websocket messages the page receives for the given time.
_BROWSER = """
import json, sys, tempfile, time
from playwright.sync_api import sync_playwright
url, duration, args = sys.argv[1], float(sys.argv[2]), sys.argv[3:]
frames = []
with sync_playwright() as p:
    ctx = p.chromium.launch_persistent_context(
        tempfile.mkdtemp(prefix="cablehaptics-bench-"), executable_path="/usr/bin/chromium",
        headless=True, args=args, viewport={"width": 1024, "height": 700})
    page = ctx.new_page()
    page.on("websocket", lambda ws: ws.on("framereceived", lambda _f: frames.append(
        time.monotonic())))
    page.goto(url, timeout=120000)
    page.wait_for_selector("canvas", timeout=120000)
    page.wait_for_timeout(1000)
    print("ready", flush=True)
    t0 = time.monotonic()
    n0 = len(frames)
    while time.monotonic() - t0 < duration:
        page.wait_for_timeout(100)
    wall = time.monotonic() - t0
    print(json.dumps({"messages_hz": (len(frames) - n0) / wall}), flush=True)
    ctx.close()
"""


#: A period woken this much after its deadline was held up [s]: far above the wake-up noise of
#: a SCHED_FIFO loop (under 10 us at p99 on a quiet machine), far below an overrun (about 1 ms).
LATE = 100e-6


def _session() -> Any:
    from ..runtime import SafetySupervisor
    from ..viewer import live_session

    session, target = live_session("box_sphere")
    session.supervisor = SafetySupervisor(session.spec, dt=session.dt, overrun_limit=10**9)
    return session, target


def _witnessed(session: Any, duration: float, observer: Any = None, trace: Any = None,
               companions: tuple[int, ...] = ()) -> dict[str, Any]:
    """One real-time run of ``session`` with a stall witness on another CPU: its latenesses,
    overrun count, incidents and their split by the witness; with ``trace`` (a
    :class:`~cablehaptics.runtime.stalls.SchedTrace`) also the kernel's account of each incident
    and of what the loop's CPU ran before each period (``companions``: the view's pids)."""
    import os

    import numpy as np

    from ..experiments.scenarios import run_session
    from ..runtime.pacing import companion_cpus
    from ..runtime.stalls import (
        StallWitness,
        attribute_overruns,
        busy_fraction,
        cpu_busy_ticks,
        overrun_windows,
    )

    others = companion_cpus("auto")
    witness = StallWitness(min(others) if others else None)
    busy0 = cpu_busy_ticks()
    if trace is not None:
        from ..runtime.stalls import companion_threads

        threads = companion_threads([*companions, witness.pid or 0])
        trace.start()
    try:
        res = run_session(session, None, duration=duration, realtime=True, observer=observer)
    finally:
        events = trace.stop() if trace is not None else []
        busy = busy_fraction(busy0, cpu_busy_ticks())
        seen = witness.stop()
    t = res.timing
    log = res.log
    windows = overrun_windows(log["wall_time"], log["lateness"], log["compute_time"],
                              session.dt, t.clock_start)
    split = attribute_overruns(windows, seen.gaps,
                               span=(t.clock_start, t.clock_start + t.wall_time))
    kernel: dict[str, Any] = {}
    if trace is not None and events:
        from collections import Counter

        from ..runtime.stalls import explain_overruns, ipi_census, switch_in_sources

        causes = explain_overruns(windows, log["lateness"], events, os.getpid())
        kernel = {"causes": dict(Counter(c.kind for c in causes)),
                  "holders": dict(Counter(c.holder.split(":")[0] for c in causes if c.holder)),
                  "sources": switch_in_sources(t.clock_start + np.asarray(log["wall_time"]),
                                               log["lateness"], log["compute_time"],
                                               session.dt, events, os.getpid(), threads),
                  "ipis": ipi_census(events, os.getpid(),
                                     (t.clock_start, t.clock_start + t.wall_time)),
                  "lost_events": trace.lost}
    lateness = np.asarray(log["lateness"][1:], dtype=float)
    held = lateness > LATE
    late_runs = int(held[0]) + int(np.sum(held[1:] & ~held[:-1])) if len(held) else 0
    return {"kernel": kernel, "late_incidents": late_runs,
            "lateness": lateness, "steps": res.n_steps,
            "overruns": t.overruns, "incidents": split.incidents, "machine": split.machine,
            "machine_incidents": split.machine_incidents, "cpu": t.cpu,
            "chance": split.machine_by_chance,
            "witness_gaps": split.witness_gaps, "wall": t.wall_time, "busy": busy,
            "interrupts": t.interrupts_by_cpu}


def _baseline(duration: float, trace: Any = None) -> dict[str, Any]:
    session, _target = _session()
    return _witnessed(session, duration, trace=trace)


#: The busy arm's companion: a plain busy loop, nothing else, for the given time [s].
_BUSY = "import sys, time\nend = time.monotonic() + float(sys.argv[1])\n" \
        "while time.monotonic() < end:\n    pass\n"


def _busy(duration: float) -> dict[str, Any]:
    """The baseline run with a plain busy loop where the viewer and the browser would be (the
    same CPUs and nice, :func:`~cablehaptics.viewer.process.viewer_placement`): what filling
    the other CPU does to the loop, without anything of the view."""
    import subprocess
    import sys

    from .._lifecycle import child_setup
    from ..viewer.process import viewer_placement

    session, _target = _session()
    placement = viewer_placement()
    spinner = subprocess.Popen([sys.executable, "-c", _BUSY, str(duration + 5.0)],
                               preexec_fn=child_setup(*placement))
    try:
        time.sleep(0.2)  # the interpreter started, the loop spinning
        row = _witnessed(session, duration, companions=(spinner.pid,))
    finally:
        spinner.kill()
        spinner.wait()
    return row


def _viewed(duration: float, trace: Any = None) -> dict[str, Any]:
    import json
    import os
    import subprocess
    import sys

    from .._lifecycle import child_setup
    from ..viewer import attach_view

    session, target = _session()
    viewer, link = attach_view(session, target=target)
    # the browser where the viewer is: off the loop's CPU, at a lower priority
    browser = subprocess.Popen([sys.executable, "-c", _BROWSER, viewer.url, str(duration),
                                *_ARGS], stdout=subprocess.PIPE, text=True,
                               env=dict(os.environ), preexec_fn=child_setup(*viewer.placement))
    try:
        line = browser.stdout.readline() if browser.stdout else ""
        if line.strip() != "ready":
            raise RuntimeError(f"the benchmark's browser did not start: {line!r}")
        f0 = viewer.channel.frames()
        w0 = time.monotonic()
        cpu0 = _tree_cpu((viewer.proc.pid, browser.pid))
        row = _witnessed(session, duration, observer=link, trace=trace,
                         companions=(viewer.proc.pid, browser.pid))
        cpu1 = _tree_cpu((viewer.proc.pid, browser.pid))
        wall = time.monotonic() - w0
        f1 = viewer.channel.frames()
        out, _ = browser.communicate(timeout=120)
        client = json.loads(out.strip().splitlines()[-1])
    finally:
        if browser.poll() is None:
            browser.kill()
            browser.wait()
        placement = viewer.placement
        viewer.close()
    row.update(server_hz=(f1 - f0) / wall, client_hz=client["messages_hz"],
               cpu_use=_cpu_use(cpu0, cpu1, wall),
               viewer_cpus=sorted(placement[0]) if placement[0] else [], nice=placement[1])
    return row


def _tree_cpu(roots: tuple[int, ...]) -> dict[int, tuple[str, float]]:
    """CPU time so far [s] (user + system) of the processes ``roots`` and all their
    descendants: pid -> (role, seconds). Roles: ``viewer`` (the first root), ``playwright``
    (the second, the browser driver), Chromium's processes by ``--type=`` (``gpu-process`` is
    where SwiftShader renders WebGL, ``renderer``, ``utility``, ``zygote``, ...), and the rest
    by program name (``chromium`` for the browser's main process, ``node`` for playwright's
    driver)."""
    import os

    tick = float(os.sysconf("SC_CLK_TCK"))
    procs: dict[int, tuple[int, float]] = {}
    for entry in os.listdir("/proc"):
        if not entry.isdigit():
            continue
        try:
            with open(f"/proc/{entry}/stat") as f:
                fields = f.read().rsplit(")", 1)[1].split()
            procs[int(entry)] = (int(fields[1]), (int(fields[11]) + int(fields[12])) / tick)
        except (OSError, IndexError, ValueError):
            continue
    children: dict[int, list[int]] = {}
    for pid, (ppid, _cpu) in procs.items():
        children.setdefault(ppid, []).append(pid)
    out: dict[int, tuple[str, float]] = {}
    for n, root in enumerate(roots):
        stack = [root]
        while stack:
            pid = stack.pop()
            stack.extend(children.get(pid, []))
            if pid not in procs:
                continue
            if pid == root:
                role = "viewer" if n == 0 else "playwright"
            else:
                try:
                    with open(f"/proc/{pid}/cmdline", "rb") as f:
                        # Chromium rewrites its children's command lines into one
                        # string: split on spaces too
                        argv = f.read().replace(b"\0", b" ").split()
                except OSError:
                    continue
                kinds = [a[7:].decode(errors="replace") for a in argv if a.startswith(b"--type=")]
                role = kinds[0] if kinds else (
                    os.path.basename(argv[0]).decode(errors="replace") if argv else "?")
            out[pid] = (role, procs[pid][1])
    return out


def _cpu_use(before: dict[int, tuple[str, float]], after: dict[int, tuple[str, float]],
             wall: float) -> dict[str, float]:
    """CPU seconds per second of wall time [1] by role between two :func:`_tree_cpu`
    readings (a process that started between them counts from 0; one that ended is lost)."""
    out: dict[str, float] = {}
    for pid, (role, t1) in after.items():
        t0 = before.get(pid, (role, 0.0))[1]
        out[role] = out.get(role, 0.0) + (t1 - t0) / wall
    return out


def _p99(row: dict[str, Any]) -> float:
    import numpy as np

    return float(np.percentile(row["lateness"], 99)) * 1e6


def _hook_cost(samples: int = 20000) -> dict[str, float]:
    """The loop's cost of the view: one snapshot write, and one call of the whole hook, on the
    session's own record size [us] (median, p99), without a viewer process (the write never
    waits for the reader)."""
    import numpy as np

    from ..runtime import log_columns
    from ..viewer import LoopLink
    from ..viewer.snapshot import SnapshotChannel

    session, target = _session()
    columns, _units, _layout = log_columns(session.device.n_cables,
                                           session.device.diagnostics())
    record = bytes(8 * len(columns))
    extras = [0.0] * 12
    clock = time.perf_counter
    with SnapshotChannel(len(columns)) as channel:
        link = LoopLink(channel, target=target, device=session.device,
                        supervisor=session.supervisor)
        write = np.empty(samples)
        hook = np.empty(samples)
        for i in range(samples):
            t0 = clock()
            channel.write_record(record, extras)
            t1 = clock()
            link(0.0, record)
            t2 = clock()
            write[i] = t1 - t0
            hook[i] = t2 - t1
    return {"view_snapshot_write_us_median": float(np.median(write)) * 1e6,
            "view_snapshot_write_us_p99": float(np.percentile(write, 99)) * 1e6,
            "view_link_us_median": float(np.median(hook)) * 1e6,
            "view_link_us_p99": float(np.percentile(hook, 99)) * 1e6}


def run(quick: bool = False, *, rounds: int | None = None, duration: float | None = None,
        traced: bool = True) -> dict[str, Any]:
    """The live view's effect on the real-time loop, and its update rate (see the module);
    ``rounds`` and ``duration`` [s] override the defaults of ``quick`` (for a shorter look by
    hand), ``traced=False`` skips the traced pair."""
    import numpy as np

    from ..runtime.stalls import rate_ratio_interval

    duration = duration or (3.0 if quick else 10.0)
    rounds = rounds or (2 if quick else 12)
    base: list[dict[str, Any]] = []
    viewed: list[dict[str, Any]] = []
    busy: list[dict[str, Any]] = []
    _baseline(0.2)  # warm-up: kernels loaded, first-period costs paid
    for i in range(rounds):
        # A B C, then C B A: a drift of the machine's load within a round falls on every arm
        # alike (the baseline and the view stay neighbours, as before the busy arm)
        if i % 2 == 0:
            base.append(_baseline(duration))
            viewed.append(_viewed(duration))
            busy.append(_busy(duration))
        else:
            busy.append(_busy(duration))
            viewed.append(_viewed(duration))
            base.append(_baseline(duration))

    def total(rows: list[dict[str, Any]], key: str) -> int:
        return int(sum(r[key] for r in rows))

    def p99(rows: list[dict[str, Any]]) -> float:
        return float(np.percentile(np.concatenate([r["lateness"] for r in rows]), 99)) * 1e6

    lat_b, lat_v = p99(base), p99(viewed)
    steps_b, steps_v = total(base, "steps"), total(viewed, "steps")
    over_b, over_v = total(base, "overruns") / steps_b, total(viewed, "overruns") / steps_v
    inc_b, inc_v = total(base, "incidents"), total(viewed, "incidents")
    raw, low, high = rate_ratio_interval(inc_v, steps_v, inc_b, steps_b)
    mach_b, mach_v = total(base, "machine"), total(viewed, "machine")
    other_b = total(base, "overruns") - mach_b
    other_v = total(viewed, "overruns") - mach_v
    other_ratio, _lo, _hi = rate_ratio_interval(other_v, steps_v, other_b, steps_b)
    late_b, late_v = total(base, "late_incidents"), total(viewed, "late_incidents")
    late_ratio, late_lo, late_hi = rate_ratio_interval(late_v, steps_v, late_b, steps_b)

    def share(machine: int, rows: list[dict[str, Any]]) -> float:
        n = total(rows, "overruns")
        return machine / n if n else math.nan

    out: dict[str, Any] = {
        "view_lateness_us_p99": lat_v,
        "view_lateness_us_p99_baseline": lat_b,
        "view_lateness_p99_ratio": lat_v / lat_b if lat_b > 0 else math.inf,
        "view_overrun_fraction": over_v,
        "view_overrun_fraction_baseline": over_b,
        "view_overrun_ratio": (over_v + 1e-4) / (over_b + 1e-4),
        "view_overrun_ratio_raw": raw,
        "view_overrun_ratio_low": low,
        "view_overrun_ratio_high": high,
        "view_overrun_incidents": inc_v,
        "view_overrun_incidents_baseline": inc_b,
        "view_overruns": total(viewed, "overruns"),
        "view_overruns_baseline": total(base, "overruns"),
        "view_overruns_machine": mach_v,
        "view_overruns_machine_baseline": mach_b,
        "view_overruns_machine_by_chance": float(sum(r["chance"] for r in viewed)),
        "view_overruns_machine_by_chance_baseline": float(sum(r["chance"] for r in base)),
        "view_machine_share": share(mach_v, viewed),
        "view_machine_share_baseline": share(mach_b, base),
        "view_overrun_ratio_other": other_ratio,
        "view_late_incidents": late_v,
        "view_late_incidents_baseline": late_b,
        "view_late_ratio": late_ratio,
        "view_late_ratio_low": late_lo,
        "view_late_ratio_high": late_hi,
        "view_late_incidents_rounds": [r["late_incidents"] for r in viewed],
        "view_late_incidents_rounds_baseline": [r["late_incidents"] for r in base],
        "view_witness_gaps": total(viewed, "witness_gaps"),
        "view_witness_gaps_baseline": total(base, "witness_gaps"),
        "view_update_hz_server": float(statistics.median(r["server_hz"] for r in viewed)),
        "view_update_hz_client": float(statistics.median(r["client_hz"] for r in viewed)),
        "view_duration_s": duration,
        "view_rounds": rounds,
        "view_steps": steps_v,
        "view_steps_baseline": steps_b,
        "view_lateness_us_p99_rounds": [_p99(r) for r in viewed],
        "view_lateness_us_p99_rounds_baseline": [_p99(r) for r in base],
        "view_overruns_rounds": [r["overruns"] for r in viewed],
        "view_overruns_rounds_baseline": [r["overruns"] for r in base],
        "view_incidents_rounds": [r["incidents"] for r in viewed],
        "view_incidents_rounds_baseline": [r["incidents"] for r in base],
        "view_cpu": viewed[0]["cpu"],
        "view_viewer_cpus": viewed[0]["viewer_cpus"],
        "view_nice": viewed[0]["nice"],
    }
    out.update(_busy_keys(base, viewed, busy))
    out["view_incidents_needed"] = incidents_needed(1.2)
    out.update(_hook_cost())
    if traced:
        out.update(_traced_pair(duration))
    return out


def _busy_keys(base: list[dict[str, Any]], viewed: list[dict[str, Any]],
               busy: list[dict[str, Any]]) -> dict[str, Any]:
    """The busy arm beside the other two: its overruns, incidents, p99 lateness and witness
    gaps; the ratios busy / baseline and view / busy (incidents, exact 95 % intervals); the
    witness's gaps and the machine incidents per minute of each arm; the busy fraction of each
    CPU and the interrupts each CPU took per second, per arm (medians over the rounds)."""
    import numpy as np

    from ..runtime.stalls import rate_ratio_interval

    def total(rows: list[dict[str, Any]], key: str) -> float:
        return float(sum(r[key] for r in rows))

    def per_min(rows: list[dict[str, Any]], key: str) -> float:
        wall = total(rows, "wall")
        return 60.0 * total(rows, key) / wall if wall > 0 else math.nan

    def cpu_busy(rows: list[dict[str, Any]]) -> dict[str, float]:
        cpus = sorted({c for r in rows for c in r["busy"]})
        return {str(c): float(statistics.median(r["busy"].get(c, math.nan) for r in rows))
                for c in cpus}

    def irq_rates(rows: list[dict[str, Any]]) -> dict[str, dict[str, float]]:
        out: dict[str, dict[str, float]] = {}
        for cpu in sorted({c for r in rows for c in r["interrupts"]}):
            kinds = sorted({k for r in rows for k in r["interrupts"].get(cpu, {})})
            out[cpu] = {k: float(statistics.median(r["interrupts"].get(cpu, {}).get(k, 0)
                                                   / r["wall"] for r in rows)) for k in kinds}
        return out

    steps = {n: int(total(rows, "steps")) for n, rows in
             (("base", base), ("view", viewed), ("busy", busy))}
    inc = {n: int(total(rows, "incidents")) for n, rows in
           (("base", base), ("view", viewed), ("busy", busy))}
    b_ratio, b_lo, b_hi = rate_ratio_interval(inc["busy"], steps["busy"], inc["base"],
                                              steps["base"])
    vb_ratio, vb_lo, vb_hi = rate_ratio_interval(inc["view"], steps["view"], inc["busy"],
                                                 steps["busy"])
    lat = np.concatenate([r["lateness"] for r in busy]) if busy else np.array([math.nan])
    out: dict[str, Any] = {
        "view_busy_overruns": int(total(busy, "overruns")),
        "view_busy_overrun_fraction": total(busy, "overruns") / max(steps["busy"], 1),
        "view_busy_overrun_incidents": inc["busy"],
        "view_busy_overruns_machine": int(total(busy, "machine")),
        "view_busy_lateness_us_p99": float(np.percentile(lat, 99)) * 1e6,
        "view_busy_late_incidents": int(total(busy, "late_incidents")),
        "view_busy_steps": steps["busy"],
        "view_busy_ratio": b_ratio, "view_busy_ratio_low": b_lo, "view_busy_ratio_high": b_hi,
        "view_vs_busy_ratio": vb_ratio, "view_vs_busy_ratio_low": vb_lo,
        "view_vs_busy_ratio_high": vb_hi,
        "view_busy_incidents_rounds": [r["incidents"] for r in busy],
    }
    roles = sorted({k for r in viewed for k in r.get("cpu_use", {})})
    out["view_companion_cpu_use"] = {
        k: float(statistics.median(r.get("cpu_use", {}).get(k, 0.0) for r in viewed))
        for k in roles}
    for suffix, rows in (("", viewed), ("_baseline", base), ("_busy", busy)):
        out[f"view_witness_gaps_per_min{suffix}"] = per_min(rows, "witness_gaps")
        out[f"view_machine_incidents_per_min{suffix}"] = per_min(rows, "machine_incidents")
        out[f"view_incidents_per_min{suffix}"] = per_min(rows, "incidents")
        out[f"view_cpu_busy{suffix}"] = cpu_busy(rows)
        out[f"view_interrupts_per_s{suffix}"] = irq_rates(rows)
    return out


def incidents_needed(limit: float, confidence: float = 0.95) -> int:
    """How many incidents each arm (of equal length) needs for the exact interval of a true
    ratio of 1 (equal counts) to lie below ``limit``: the benchmark's power. Below it, a
    ratio within ``limit`` cannot be *shown*, only estimated."""
    from ..runtime.stalls import rate_ratio_interval

    n = 1
    while rate_ratio_interval(n, 1.0, n, 1.0, confidence)[2] >= limit:
        n = n * 2 if n < 64 else n + 16
    lo = max(1, n // 2)
    while lo < n:  # the least n that passes (the upper bound falls with n)
        mid = (lo + n) // 2
        if rate_ratio_interval(mid, 1.0, mid, 1.0, confidence)[2] < limit:
            n = mid
        else:
            lo = mid + 1
    return n


def _traced_pair(duration: float) -> dict[str, Any]:
    """One more pair of rounds, each under a kernel trace
    (:class:`~cablehaptics.runtime.stalls.SchedTrace`, root only), not pooled with the
    rounds above (tracing costs about a microsecond per event): the cause of each incident
    (:func:`~cablehaptics.runtime.stalls.explain_overruns`) and what the loop's CPU ran
    before each period (:func:`~cablehaptics.runtime.stalls.switch_in_sources`), per arm."""
    from ..runtime.stalls import SchedTrace, trace_buffer_kb

    with SchedTrace(buffer_kb=trace_buffer_kb(duration)) as trace:
        if trace.error:
            return {"view_trace_error": trace.error}
        base = _baseline(duration, trace)
        viewed = _viewed(duration, trace)
    out: dict[str, Any] = {"view_trace_error": trace.error}
    for suffix, row in (("", viewed), ("_baseline", base)):
        k = row["kernel"]
        out[f"view_trace_overruns{suffix}"] = row["overruns"]
        out[f"view_trace_causes{suffix}"] = k.get("causes", {})
        out[f"view_trace_holders{suffix}"] = k.get("holders", {})
        out[f"view_trace_sources{suffix}"] = k.get("sources", {})
        out[f"view_trace_lost_events{suffix}"] = k.get("lost_events", 0)
        out[f"view_trace_ipis{suffix}"] = k.get("ipis", {})
    return out
