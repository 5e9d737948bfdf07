"""Take the README's screenshots of the live view and of a replay with headless Chromium.

    PYTHONPATH=src python docs/images/screenshots.py

Live: the person's hand (the gizmo, here moved through the shared snapshot as the gizmo does)
pushes the handle into the box's face; replay: the scripted exploration of box_sphere, paused
while it presses on the sphere.
"""

from __future__ import annotations

import tempfile
import threading
import time
from pathlib import Path

import numpy as np
from playwright.sync_api import sync_playwright

from cablehaptics.experiments.scenarios import build_session, run_session
from cablehaptics.runtime import SafetySupervisor
from cablehaptics.viewer import attach_view, live_session
from cablehaptics.viewer.replay import ReplayViewer

HERE = Path(__file__).resolve().parent
ARGS = ["--headless", "--no-sandbox", "--use-gl=angle", "--use-angle=swiftshader",
        "--enable-unsafe-swiftshader", "--disable-background-networking",
        "--disable-component-update", "--disable-sync", "--no-first-run"]
HIDE_NOTICE = ".mantine-Notification-root, .mantine-Notifications-root {display: none !important}"


def shoot(url: str, path: Path, settle: float = 6.0) -> None:
    with sync_playwright() as p:
        ctx = p.chromium.launch_persistent_context(
            tempfile.mkdtemp(), executable_path="/usr/bin/chromium", headless=True, args=ARGS,
            viewport={"width": 1280, "height": 900})
        page = ctx.new_page()
        page.goto(url)
        page.wait_for_selector("canvas", timeout=60000)
        page.add_style_tag(content=HIDE_NOTICE)
        page.wait_for_function("document.body.innerText.includes('supervisor')", timeout=60000)
        time.sleep(settle)
        page.screenshot(path=str(path), timeout=120000)
        ctx.close()


def live() -> None:
    session, target = live_session("box_sphere")
    session.supervisor = SafetySupervisor(session.spec, dt=session.dt, overrun_limit=10**9)
    out = Path(tempfile.mkdtemp()) / "log"
    viewer, link = attach_view(session, target=target, log_dir=out, title="live: box_sphere")
    runner = threading.Thread(target=lambda: run_session(
        session, out, duration=600, realtime=True, observer=link), daemon=True)
    runner.start()
    # the hand pushes 4 cm into the box's -x face (box centre 0.40, 0.72, 0.95, size 0.14)
    goal = np.array([0.40 + 0.07 + 0.005, 0.72, 0.93])
    viewer.channel.write_control(target_x=goal[0], target_y=goal[1], target_z=goal[2],
                                 target_set=1.0)
    time.sleep(4.0)
    viewer.channel.write_control(target_x=goal[0] - 0.045, target_y=goal[1],
                                 target_z=goal[2], target_set=1.0)
    time.sleep(3.0)
    shoot(viewer.url, HERE / "view_live.png")
    viewer.channel.write_control(stop=1.0)
    runner.join(30)
    viewer.close()


def replay() -> None:
    session = build_session("box_sphere")
    out = Path(tempfile.mkdtemp()) / "log"
    run_session(session, out, duration=14.0)
    with ReplayViewer(out, autoplay=False) as rv:
        pen = rv.log["penetration"]
        k = int(np.argmax(np.where((rv.time > 7.3) & (rv.time < 8.3), pen, -1)))  # on the sphere
        rv.seek(float(rv.time[k]))
        rv.slider.value = float(rv.time[k])
        shoot(rv.url, HERE / "view_replay.png")


if __name__ == "__main__":
    live()
    replay()
