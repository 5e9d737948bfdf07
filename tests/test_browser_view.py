"""The live view in a real browser: Debian's Chromium (software WebGL) through playwright.

It loads the page served by the viewer process, checks that the cables and the scene's objects
are drawn (coloured pixels against a blank viser scene, not pixel equality), drags the gizmo with
the mouse, checks through the shared snapshot that the simulated handle followed, and checks
that the page contacted no host but 127.0.0.1.

Chromium missing: the test FAILS when it could have been installed (``make test`` installs it
as root), and is skipped with the reason on a machine without it where we are not root.
"""

from __future__ import annotations

import os
import shutil
import tempfile
import threading
import time
from urllib.parse import urlsplit

import numpy as np
import pytest

CHROMIUM = shutil.which("chromium") or ("/usr/bin/chromium" if os.path.exists(
    "/usr/bin/chromium") else None)
ARGS = ["--headless", "--no-sandbox", "--use-gl=angle", "--use-angle=swiftshader",
        "--enable-unsafe-swiftshader", "--disable-background-networking",
        "--disable-component-update", "--disable-sync", "--no-first-run"]
VIEWPORT = {"width": 900, "height": 640}


def _require_browser():
    pytest.importorskip("viser")
    try:
        import playwright.sync_api  # noqa: F401
    except ImportError:
        pytest.fail("playwright is missing: pip install -e '.[test]'")
    if CHROMIUM is None:
        if hasattr(os, "geteuid") and os.geteuid() != 0:
            pytest.skip("Debian's chromium is not installed and we are not root to install it "
                        "(apt-get install chromium)")
        pytest.fail("chromium is missing: `make test` installs it (apt-get install chromium)")


def _pixels(png: bytes) -> np.ndarray:
    from io import BytesIO

    from matplotlib.image import imread

    img = imread(BytesIO(png), format="png")
    return (img[..., :3] * 255).astype(int)


def _masks(img: np.ndarray, panel_x: int) -> dict[str, int]:
    """Coloured pixel counts left of the panel: scene objects (light blue-grey, shaded) and
    cables (green to red by tension, magenta when slack)."""
    view = img[170:, :panel_x]  # below viser's "software WebGL" notice, left of the panel
    r, g, b = view[..., 0], view[..., 1], view[..., 2]
    objects = (b - r > 25) & (b > 120) & (np.abs(g - (r + b) / 2) < 40)
    cables = ((g - b > 60) & (g > 120)) | ((r - b > 80) & (r > 150)) | (
        (r > 180) & (b > 180) & (g < 80))
    return {"objects": int(objects.sum()), "cables": int(cables.sum())}


def _launch(p, requests):
    ctx = p.chromium.launch_persistent_context(
        tempfile.mkdtemp(prefix="cablehaptics-chromium-"), executable_path=CHROMIUM,
        headless=True, args=ARGS, viewport=VIEWPORT)
    ctx.on("request", lambda r: requests.append(r.url))
    return ctx


def _open(ctx, url, requests):
    page = ctx.new_page()
    page.on("websocket", lambda ws: requests.append(ws.url))
    page.goto(url, timeout=60000)
    page.wait_for_selector("canvas", timeout=60000)
    return page


def test_browser_draws_the_scene_follows_the_drag_and_stays_on_loopback():
    _require_browser()
    from playwright.sync_api import sync_playwright

    from cablehaptics.experiments.scenarios import run_session
    from cablehaptics.runtime import SafetySupervisor
    from cablehaptics.viewer import attach_view, live_session
    from cablehaptics.viewer.app import make_server

    session, target = live_session("box_sphere")
    # the loop shares 2 cores with a software-rendering browser here: overruns are expected
    # and measured by bench/viewer.py, so they must not stop this run
    session.supervisor = SafetySupervisor(session.spec, dt=session.dt, overrun_limit=10**9)
    log_dir = tempfile.mkdtemp(prefix="cablehaptics-view-")
    viewer, link = attach_view(session, target=target, log_dir=log_dir + "/log")
    out: dict = {}

    def loop() -> None:
        out["result"] = run_session(session, log_dir + "/log", duration=300.0, realtime=True,
                                    observer=link)

    runner = threading.Thread(target=loop, daemon=True)
    runner.start()
    blank = make_server("127.0.0.1", 0)  # an empty viser scene, for comparison
    requests: list[str] = []
    ch = viewer.channel
    try:
        with sync_playwright() as p:
            ctx = _launch(p, requests)
            page = _open(ctx, viewer.url, requests)
            panel_x = VIEWPORT["width"] - 400
            # wait until the view has rendered snapshots and the page shows the panel
            page.wait_for_function("document.body.innerText.includes('supervisor')",
                                   timeout=60000)
            time.sleep(2.0)
            shot = page.screenshot(timeout=60000)
            live = _masks(_pixels(shot), panel_x)
            empty_page = _open(ctx, f"http://127.0.0.1:{blank.get_port()}", requests)
            time.sleep(2.0)
            blank_shot = empty_page.screenshot(timeout=60000)
            empty = _masks(_pixels(blank_shot), panel_x)
            if os.environ.get("CABLEHAPTICS_SHOTS"):
                for name, png in (("live", shot), ("blank", blank_shot)):
                    with open(os.path.join(os.environ["CABLEHAPTICS_SHOTS"], name + ".png"),
                              "wb") as f:
                        f.write(png)
            empty_page.close()
            assert live["objects"] > 200 + 5 * empty["objects"], (live, empty)
            assert live["cables"] > 50 + 5 * empty["cables"], (live, empty)

            # drag the gizmo: its centre is at the home pose, which the camera looks at
            # (the canvas centre); its z arrow points up the screen
            home = np.asarray(session.start_position, dtype=float)
            cx, cy = VIEWPORT["width"] / 2, VIEWPORT["height"] / 2
            moved = None
            for d in (40, 55, 30, 70, 20, 85):
                page.mouse.move(cx, cy - d)
                page.mouse.down()
                for k in range(1, 11):
                    page.mouse.move(cx, cy - d - 8 * k)
                    time.sleep(0.03)
                page.mouse.up()
                time.sleep(0.5)
                c = ch.control()
                goal = np.array([c["target_x"], c["target_y"], c["target_z"]])
                if c["target_set"] and np.linalg.norm(goal - home) > 0.01:
                    moved = goal
                    break
            assert moved is not None, "the drag did not move the hand's target"
            # the simulated handle follows the target (read back through the snapshot)
            col = {n: i for i, n in enumerate(viewer_columns(session))}
            deadline = time.monotonic() + 30
            err = np.inf
            while time.monotonic() < deadline:
                rec, _extras = ch.read_snapshot()
                true_p = rec[[col["true_p_x"], col["true_p_y"], col["true_p_z"]]]
                err = float(np.linalg.norm(true_p - moved))
                if err < 0.005:
                    break
                time.sleep(0.1)
            assert err < 0.005, f"handle {err * 1e3:.1f} mm from the dragged target"
            ctx.close()
    finally:
        ch.write_control(stop=1.0)
        runner.join(30)
        viewer.close()
        blank.stop()
    hosts = {urlsplit(u).hostname for u in requests if not u.startswith(("blob:", "data:"))}
    assert hosts == {"127.0.0.1"}, requests
    assert out["result"].stopped_by == "operator_stop"


def viewer_columns(session):
    from cablehaptics.viewer.live import view_meta

    return view_meta(session)["columns"]
