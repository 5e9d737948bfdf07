"""Wiring a session to a view: the live hand, the tunable controller, the viewer process.

:func:`live_session` builds a simulated session whose hand follows a :class:`LiveTarget` (the
gizmo); :func:`attach_view` starts a :class:`ViewerProcess` for any session and returns the
:class:`LoopLink` to pass to the loop; :func:`run_live` does both and runs the loop, by default
in real time, until the duration ends, the operator stops it (the view's stop button, Ctrl-C)
or the supervisor does.
"""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np

from ..errors import ConfigurationError
from .link import DEFAULT_EVERY, LoopLink, TunableController
from .live_hand import LiveTarget, live_hand
from .process import LOOPBACK, ViewerProcess

__all__ = ["attach_view", "live_session", "run_live", "run_viewed", "view_meta"]


def live_session(
    scene: Any = "box_sphere",
    *,
    device: Any = None,
    plant: str = "lumped",
    dt: float = 1e-3,
    seed: int = 0,
    **target_options: Any,
) -> tuple[Any, LiveTarget]:
    """A simulated session whose hand (published arm impedance) follows a live target.

    Args:
        scene: A Scene, a built-in scene name or a scene TOML file.
        device: A DeviceSpec, a device TOML file, or ``None`` (the paper's device).
        plant: ``"lumped"`` or ``"rigid"``.
        dt: Control period [s].
        seed: Sensor noise seed.
        **target_options: Passed to :class:`LiveTarget` (``bandwidth``, ``max_speed``,
            ``max_acceleration``).

    Returns:
        ``(session, target)``: the session (its controller a :class:`TunableController`) and the
        target its hand follows, starting at the home pose.
    """
    from ..device.spec import DeviceSpec, load_device, paper_device
    from ..experiments.scenarios import build_session

    if device is None:
        spec = paper_device()
    elif isinstance(device, DeviceSpec):
        spec = device
    else:
        spec = load_device(device)
    start = spec.home_position()
    target = LiveTarget(start, **target_options)
    session = build_session(scene, device=spec, hand=live_hand(target), plant=plant, dt=dt,
                            seed=seed, start_position=start)
    session.controller = TunableController(session.controller)
    return session, target


def view_meta(session: Any, *, log_dir: str | Path | None = None, live_hand: bool = False,
              title: str | None = None) -> dict[str, Any]:
    """What the viewer needs to draw ``session``: the log columns, device, scene, start pose."""
    from ..runtime import log_columns

    device = session.device
    columns, _units, _layout = log_columns(device.n_cables, device.diagnostics())
    simulated = bool(getattr(device, "simulated", False))
    return {
        "columns": columns,
        "device": session.spec.to_dict(),
        "scene": session.scene.to_dict(),
        "start_position": np.asarray(session.start_position, dtype=float).tolist(),
        "log_dir": str(log_dir) if log_dir is not None else None,
        "simulated": simulated,
        "allow_pause": simulated,
        "live_hand": live_hand,
        "title": title,
    }


def attach_view(
    session: Any,
    *,
    target: LiveTarget | None = None,
    log_dir: str | Path | None = None,
    host: str = LOOPBACK,
    port: int = 0,
    every: int = DEFAULT_EVERY,
    title: str | None = None,
    frame_rate: float | None = None,
) -> tuple[ViewerProcess, LoopLink]:
    """Start a viewer for ``session`` and the loop's link to it.

    Args:
        session: From :func:`~cablehaptics.experiments.scenarios.build_session` or
            :func:`live_session`.
        target: The live hand's target (the gizmo moves it), or ``None`` (no gizmo).
        log_dir: The run's log directory (its events are shown), or ``None``.
        host: Address to listen on (loopback by default).
        port: TCP port (0: a free one).
        every: Periods between snapshots.
        title: The panel's title.
        frame_rate: Frames the viewer renders per second at most [Hz] (``None``:
            :data:`~cablehaptics.viewer.app.FRAME_RATE`).

    Returns:
        ``(viewer, link)``: close ``viewer`` after the run; pass ``link`` as the loop's
        ``observer``.
    """
    meta = view_meta(session, log_dir=log_dir, live_hand=target is not None, title=title)
    if frame_rate is not None:
        if isinstance(frame_rate, bool) or not isinstance(frame_rate, int | float) or \
                not 1.0 <= frame_rate <= 240.0:
            raise ConfigurationError("view.frame_rate", frame_rate, "a rate in [1, 240] [Hz]")
        meta["frame_rate"] = float(frame_rate)
    viewer = ViewerProcess(meta, host=host, port=port)
    controller = session.controller if isinstance(session.controller, TunableController) \
        else None
    link = LoopLink(viewer.channel, target=target, controller=controller, device=session.device,
                    supervisor=session.supervisor, every=every,
                    home=np.asarray(session.start_position, dtype=float))
    return viewer, link


def run_live(
    scene: Any = "box_sphere",
    *,
    device: Any = None,
    out: str | Path,
    duration: float = 3600.0,
    realtime: bool = True,
    host: str = LOOPBACK,
    port: int = 0,
    plant: str = "lumped",
    on_ready: Callable[[str], None] | None = None,
    progress: Callable[[float, float], None] | None = None,
) -> Any:
    """Run the simulated device with a person's hand in the browser.

    Args:
        scene: The scene (name, file or Scene).
        device: The device (spec, file or ``None`` for the paper's).
        out: Log directory (must not hold a log yet); replay it with ``cablehaptics view``.
        duration: Longest run [s] (stop earlier from the view or with Ctrl-C).
        realtime: Pace to the wall clock (a person is in the loop: keep it on).
        host: Address of the view (loopback by default).
        port: Port of the view (0: a free one).
        plant: ``"lumped"`` or ``"rigid"``.
        on_ready: Called with the page's URL once the viewer listens.
        progress: Called as ``progress(t, duration)``.

    Returns:
        The loop's :class:`~cablehaptics.runtime.RunResult`.
    """
    from ..experiments.scenarios import run_session

    session, target = live_session(scene, device=device, plant=plant)
    viewer, link = attach_view(session, target=target, log_dir=out, host=host, port=port,
                               title=f"live: {session.scene.name}")
    try:
        if on_ready is not None:
            on_ready(viewer.url)
        return run_session(session, out, duration=duration, realtime=realtime,
                           progress=progress, observer=link,
                           metadata={"job": "view", "hand": "live"})
    finally:
        viewer.close()


def run_viewed(args: Any, stream: Any) -> Any:
    """``cablehaptics run --view``: the run of the parsed ``args`` (scene, device, hand, plant,
    rate, seed, duration, realtime, out, quiet) with a live view; ``--hand live`` gives the
    person's hand (then the run is real time and lasts ``--duration``, default 600 s)."""
    from ..experiments.scenarios import build_session, run_session
    from ..runtime import ProgressBar

    dt = 1.0 / args.rate if args.rate > 0 else args.rate
    target = None
    duration = args.duration
    realtime = args.realtime
    if args.hand == "live":
        session, target = live_session(args.scene, device=args.device, plant=args.plant, dt=dt,
                                       seed=args.seed)
        duration = 600.0 if duration is None else duration
        realtime = True
    else:
        hand = None if args.hand == "none" else args.hand
        session = build_session(args.scene, device=args.device, hand=hand, plant=args.plant,
                                dt=dt, seed=args.seed)
        session.controller = TunableController(session.controller)
    viewer, link = attach_view(session, target=target, log_dir=args.out,
                               title=f"run: {session.scene.name}")
    print(f"live view: {viewer.url}", file=stream, flush=True)
    if not realtime:
        print("note: without --realtime the simulation runs faster than real time",
              file=stream, flush=True)
    bar = None if args.quiet else ProgressBar(stream)
    try:
        return run_session(session, args.out, duration=duration, realtime=realtime,
                           progress=bar, observer=link)
    finally:
        if bar is not None:
            bar.close()
        viewer.close()
