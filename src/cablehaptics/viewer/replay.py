"""Replay a recorded run in the browser: the live view's scene, driven by the log, with a time
slider, play/pause and any speed.

Any run log written by :func:`~cablehaptics.runtime.run_loop` through
:func:`~cablehaptics.experiments.scenarios.run_session` (``cablehaptics run``, ``demo``,
``view``) holds the device, the scene and the start pose in its header, so it can be replayed,
including a run that was killed (:func:`~cablehaptics.runtime.load_log` reads every record up to
the last flush). Nothing here steps a loop, so the server runs in the calling process.
"""

from __future__ import annotations

import threading
import time
from pathlib import Path
from typing import Any

import numpy as np

from ..errors import ConfigurationError
from .process import LOOPBACK, check_viewer_installed, host_warning

__all__ = ["SPEEDS", "ReplayViewer"]

#: Playback speeds offered (x real time).
SPEEDS = ("0.1", "0.25", "0.5", "1", "2", "5", "10")


class ReplayViewer:
    """A viser server playing one run log.

    Args:
        run_dir: The log directory (or a demo directory holding ``log/``).
        host: Address to listen on (loopback by default).
        port: TCP port (0: a free one).
        speed: Initial playback speed (x real time, > 0).
        autoplay: Start playing at once.

    Raises:
        ConfigurationError: If the directory holds no log, the log lacks the device or scene
            in its header, or it has no records.
        DriverNotAvailableError: If viser is missing.
    """

    def __init__(self, run_dir: str | Path, *, host: str = LOOPBACK, port: int = 0,
                 speed: float = 1.0, autoplay: bool = True) -> None:
        from ..runtime import load_log

        check_viewer_installed()
        root = Path(run_dir)
        if not (root / "header.json").is_file() and (root / "log" / "header.json").is_file():
            root = root / "log"
        log = load_log(root)
        meta = log.metadata or {}
        for key in ("device", "scene"):
            if not isinstance(meta.get(key), dict):
                raise ConfigurationError(f"{root}/header.json: metadata.{key}", None,
                                         "the device and scene of the run (a log written by "
                                         "run_session: cablehaptics run, demo or view)")
        if len(log) == 0:
            raise ConfigurationError(f"{root}/signals.f64", "0 records", "at least one record")
        if isinstance(speed, bool) or not isinstance(speed, int | float) or not speed > 0:
            raise ConfigurationError("speed", speed, "a positive playback speed")
        from .app import ViewerApp, make_server

        warning = host_warning(host)
        if warning:
            import sys

            print(warning, file=sys.stderr)
        self.log = log
        self.time = np.asarray(log.time, dtype=float)
        self.complete = log.timing is not None
        self.server = make_server(host, port)
        self._host = host
        title = f"replay: {root}" + ("" if self.complete else " (cut short)")
        view_meta = {
            "columns": log.columns,
            "device": meta["device"],
            "scene": meta["scene"],
            "start_position": meta.get("start_position"),
            "simulated": bool(meta.get("simulated", "true_p_x" in log)),
            "title": title,
        }
        self.app = ViewerApp(self.server, view_meta, channel=None)
        self.app.show_events(log.events)
        self.speed = float(speed)
        self.playing = autoplay
        self.t = float(self.time[0])
        self._build_controls()
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, daemon=True)
        self._show(self.t)
        self._thread.start()

    @property
    def port(self) -> int:
        return int(self.server.get_port())

    @property
    def url(self) -> str:
        """The page's address."""
        host = "localhost" if self._host == "0.0.0.0" else self._host
        return f"http://{host}:{self.port}"

    def _build_controls(self) -> None:
        gui = self.server.gui
        t0, t1 = float(self.time[0]), float(self.time[-1])
        with gui.add_folder("replay", order=-1):
            self.slider = gui.add_slider("time [s]", min=t0, max=max(t1, t0 + 1e-3),
                                         step=0.001, initial_value=t0)
            self.play = gui.add_button("pause" if self.playing else "play")
            speeds = list(SPEEDS)
            label = f"{self.speed:g}"
            if label not in speeds:
                speeds.append(label)
            self.speed_in = gui.add_dropdown("speed (x real time)", speeds, initial_value=label)

        @self.slider.on_update
        def _(event: Any) -> None:
            if event.client is not None:  # the person moved it
                self.seek(float(self.slider.value))

        @self.play.on_click
        def _(_e: Any) -> None:
            self.set_playing(not self.playing)

        @self.speed_in.on_update
        def _(_e: Any) -> None:
            self.speed = float(self.speed_in.value)

    def set_playing(self, playing: bool) -> None:
        """Play or pause."""
        if playing and self.t >= self.time[-1]:
            self.t = float(self.time[0])
        self.playing = playing
        self.play.label = "pause" if playing else "play"

    def seek(self, t: float) -> None:
        """Show the record at time t [s] (clipped to the run)."""
        self.t = float(np.clip(t, self.time[0], self.time[-1]))
        self._show(self.t)

    def index(self, t: float) -> int:
        """Index of the last record at or before t [s]."""
        return int(np.clip(np.searchsorted(self.time, t, side="right") - 1, 0,
                           len(self.time) - 1))

    def _show(self, t: float) -> None:
        from .app import PLOT_SPAN

        k = self.index(t)
        lo = self.index(t - PLOT_SPAN)
        self.app.set_plot_window(self.log.data[lo : k + 1])
        self.app.render(self.log.data[k], panel=True)

    def _run(self) -> None:
        last = time.monotonic()
        period = 1.0 / 30.0
        while not self._stop.wait(period):
            now = time.monotonic()
            if self.playing:
                self.t = min(self.t + (now - last) * self.speed, float(self.time[-1]))
                self._show(self.t)
                self.slider.value = self.t
                if self.t >= self.time[-1]:
                    self.set_playing(False)
            last = now

    def wait(self) -> None:
        """Block until :meth:`close` (or Ctrl-C in the caller)."""
        while not self._stop.wait(0.5):
            pass

    def close(self) -> None:
        """Stop playing and stop the server."""
        self._stop.set()
        self._thread.join(5)
        self.server.stop()

    def __enter__(self) -> ReplayViewer:
        return self

    def __exit__(self, *exc: Any) -> None:
        self.close()
