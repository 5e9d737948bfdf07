"""Live-view benchmarks: the real-time loop with and without a view attached, side by side.

Keys (``run(quick)``), each run the live session of ``cablehaptics view`` (box_sphere, the
person's hand holding still at home, supervisor with the overrun stop disabled so that both runs
last their whole duration) at 1 kHz in real time for 4 s (quick) or 20 s:

- ``view_lateness_us_p99`` / ``view_lateness_us_p99_baseline``: p99 lateness with the viewer
  process and a headless Chromium page attached, and without any view; ``view_lateness_p99_ratio``
  their ratio (target <= 1.2);
- ``view_overrun_fraction`` / ``_baseline``, and ``view_overrun_ratio`` = (viewed + 1e-4) /
  (baseline + 1e-4): regularised by the overrun target of the runtime (1e-4 per period), so two
  runs without overruns give 1 (target <= 1.2);
- ``view_update_hz_server``: frames the viewer rendered per second of the viewed run (each a
  new snapshot drawn and sent), ``view_update_hz_client``: websocket messages the page received
  per second (playwright's websocket events), both over the viewed run (targets >= 30 Hz). The
  browser runs in its own process, as a person's would; so does the viewer.

The runs alternate (baseline, viewed; in full mode twice) and the medians are reported.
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


def _session() -> Any:
    from ..runtime import SafetySupervisor
    from ..viewer import live_session

    session, target = live_session("box_sphere")
    session.supervisor = SafetySupervisor(session.spec, dt=session.dt, overrun_limit=10**9)
    return session, target


def _baseline(duration: float) -> dict[str, float]:
    from ..experiments.scenarios import run_session

    session, _target = _session()
    t = run_session(session, None, duration=duration, realtime=True).timing
    return {"lat": t.lateness_us_p99, "over": t.overrun_fraction}


def _viewed(duration: float) -> dict[str, float]:
    import json
    import os
    import subprocess
    import sys

    from ..experiments.scenarios import run_session
    from ..viewer import attach_view

    session, target = _session()
    viewer, link = attach_view(session, target=target)
    browser = subprocess.Popen([sys.executable, "-c", _BROWSER, viewer.url, str(duration),
                                *_ARGS], stdout=subprocess.PIPE, text=True,
                               env=dict(os.environ))
    try:
        line = browser.stdout.readline() if browser.stdout else ""
        if line.strip() != "ready":
            raise RuntimeError(f"the benchmark's browser did not start: {line!r}")
        f0 = viewer.channel.frames()
        w0 = time.monotonic()
        t = run_session(session, None, duration=duration, realtime=True, observer=link).timing
        wall = time.monotonic() - w0
        f1 = viewer.channel.frames()
        out, _ = browser.communicate(timeout=120)
        client = json.loads(out.strip().splitlines()[-1])
    finally:
        if browser.poll() is None:
            browser.kill()
            browser.wait()
        viewer.close()
    return {"lat": t.lateness_us_p99, "over": t.overrun_fraction,
            "server_hz": (f1 - f0) / wall, "client_hz": client["messages_hz"]}


def run(quick: bool = False) -> dict[str, Any]:
    """The live view's effect on the real-time loop, and its update rate (see the module)."""
    duration = 4.0 if quick else 20.0
    rounds = 1 if quick else 2
    base: list[dict[str, float]] = []
    viewed: list[dict[str, float]] = []
    _baseline(0.2)  # warm-up: kernels loaded, first-period costs paid
    for _ in range(rounds):
        base.append(_baseline(duration))
        viewed.append(_viewed(duration))

    def med(rows: list[dict[str, float]], key: str) -> float:
        return float(statistics.median(r[key] for r in rows))

    lat_b, lat_v = med(base, "lat"), med(viewed, "lat")
    over_b, over_v = med(base, "over"), med(viewed, "over")
    return {
        "view_lateness_us_p99": lat_v,
        "view_lateness_us_p99_baseline": lat_b,
        "view_lateness_p99_ratio": lat_v / lat_b if lat_b > 0 else math.inf,
        "view_overrun_fraction": over_v,
        "view_overrun_fraction_baseline": over_b,
        "view_overrun_ratio": (over_v + 1e-4) / (over_b + 1e-4),
        "view_update_hz_server": med(viewed, "server_hz"),
        "view_update_hz_client": med(viewed, "client_hz"),
        "view_duration_s": duration,
    }
