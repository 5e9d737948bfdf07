"""Scripted sessions on the simulated device: the exploring hand, the wiring, the demo.

:func:`exploration_script` turns a scene's objects into a hand waypoint script that a user
exploring the scene would follow (Section V, Fig. 7): free motion, then for each box a press on the
face turned toward the hand, a slide along it and over an edge onto the next face, and for each
sphere a press and a slide over its surface, then a plane press for each plane. An impedance hand
(:class:`~cablehaptics.simulation.HandModel`) pulls the handle toward these targets; targets placed
``press_depth`` inside a surface make the hand press with about K_hand * press_depth (300 N/m *
0.05 m = 15 N by default).

:func:`build_session`, the one wiring of every closed loop (the experiments', too), wires a
:class:`~cablehaptics.simulation.SimulatedDevice`, an
:class:`~cablehaptics.control.AdmittanceController`, a
:class:`~cablehaptics.runtime.SafetySupervisor` and the hand; :func:`run_session` runs it through
:func:`~cablehaptics.runtime.run_loop` into a log directory, and :func:`run_demo` is the README's
main job (``cablehaptics demo``): the paper's box-and-sphere scene, explored, with the log, the
figures and a summary written to one directory.
"""

from __future__ import annotations

import json
import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import ArrayLike

from ..device.spec import DeviceSpec, load_device
from ..environment import Scene, builtin_scene, load_scene
from ..errors import ConfigurationError
from ..runtime import RunResult, SafetySupervisor, run_loop
from .common import check_plant

__all__ = [
    "Session",
    "build_session",
    "exploration_hand",
    "exploration_script",
    "resolve_scene",
    "run_demo",
    "run_session",
    "scene_of_log",
]

Point = tuple[float, float, float]


def exploration_script(
    scene: Scene,
    start: ArrayLike,
    *,
    press_depth: float = 0.05,
    clearance: float = 0.04,
    speed: float = 0.2,
    dwell: float = 0.3,
    slide_angle: float = 60.0,
) -> tuple[list[float], list[Point]]:
    """Waypoints of a hand exploring every object of ``scene``, from ``start`` and back.

    Args:
        scene: The scene; boxes, spheres and planes are explored in the order of its objects.
        start: Start pose of the handle, base frame [m].
        press_depth: How far inside a surface the pressing targets lie [m].
        clearance: Distance from a surface of the approach and leave points [m].
        speed: Mean speed between waypoints [m/s] (a minimum-jerk segment peaks at 1.875x).
        dwell: Pause at the start, at each press, and at the end [s].
        slide_angle: Arc slid over a sphere's surface [degrees].

    Returns:
        ``(times, positions)``: waypoint times [s], strictly increasing from 0, and absolute target
        positions, base frame [m].

    Raises:
        ConfigurationError: If a parameter is not positive.
    """
    for name, value in (
        ("press_depth", press_depth),
        ("clearance", clearance),
        ("speed", speed),
        ("dwell", dwell),
        ("slide_angle", slide_angle),
    ):
        if isinstance(value, bool) or not isinstance(value, int | float) or not value > 0:
            raise ConfigurationError(name, value, "a positive number")
    p0 = _point(start)
    times = [0.0]
    points = [p0]

    def go(p: Sequence[float], pause: float = 0.0) -> None:
        q = (float(p[0]), float(p[1]), float(p[2]))
        dist = math.dist(points[-1], q)
        times.append(times[-1] + max(dist / speed, 0.2))
        points.append(q)
        if pause > 0:
            times.append(times[-1] + pause)
            points.append(q)

    go(p0, dwell)
    # Free motion: a small loop in free space around the start.
    for d in ((0.0, -0.08, 0.0), (0.0, -0.08, 0.08), (0.0, 0.0, 0.08)):
        go(np.add(p0, d))
    here = np.asarray(points[-1])
    for obj in scene.objects:
        # Each shape knows how to be explored (Shape.explore; a generic press by default).
        obj.explore(go, here, p0, press_depth, clearance, dwell, slide_angle)
        here = np.asarray(points[-1])
    go(p0, dwell)
    return times, points


def exploration_hand(scene: Scene, start: ArrayLike, **options: Any) -> Any:
    """An impedance hand (published arm impedance) following :func:`exploration_script`.

    Args:
        scene: The scene to explore.
        start: Start pose of the handle, base frame [m].
        **options: Passed to :func:`exploration_script`.

    Returns:
        A :class:`~cablehaptics.simulation.HandModel` with absolute targets.
    """
    from ..simulation import HandModel, WaypointScript

    times, points = exploration_script(scene, start, **options)
    return HandModel.following(WaypointScript(times, points, "smooth"))


@dataclass
class Session:
    """A wired simulated session, ready for :func:`~cablehaptics.runtime.run_loop`.

    Attributes:
        spec: The simulated device's spec (its initial lengths are the true lengths at the start
            pose, where the encoders were initialised), which the controller uses.
        scene: The virtual environment.
        device: The :class:`~cablehaptics.simulation.SimulatedDevice`.
        controller: The :class:`~cablehaptics.control.AdmittanceController`, reset at the start.
        supervisor: The :class:`~cablehaptics.runtime.SafetySupervisor` (``None`` if built
            with ``supervised=False``).
        hand: The hand model, or ``None``.
        start_position: Start pose of P, base frame [m], shape (3,).
        duration: Suggested run length [s]: the hand script's length plus 0.5 s, or ``None``.
        dt: Control period [s].
    """

    spec: DeviceSpec
    scene: Scene
    device: Any
    controller: Any
    supervisor: SafetySupervisor | None
    hand: Any
    start_position: np.ndarray
    duration: float | None
    dt: float


def resolve_scene(scene: Scene | str | Path | None) -> Scene:
    """A scene from a Scene, a built-in name, a TOML path, or ``None`` (``box_sphere``)."""
    if scene is None:
        return builtin_scene("box_sphere")
    if isinstance(scene, Scene):
        return scene
    text = str(scene)
    if text.endswith(".toml") or Path(text).is_file():
        return load_scene(text)
    return builtin_scene(text)


def build_session(
    scene: Scene | str | Path | None = None,
    *,
    device: DeviceSpec | str | Path | None = None,
    hand: Any = "explore",
    plant: str = "lumped",
    start_position: ArrayLike | None = None,
    dt: float = 1e-3,
    seed: int = 0,
    supervisor_options: dict[str, Any] | None = None,
    controller_options: dict[str, Any] | None = None,
    device_options: dict[str, Any] | None = None,
    hardware: Any = None,
    supervised: bool = True,
) -> Session:
    """Wire a simulated device, a controller, a supervisor and a hand on a scene.

    The one wiring of every closed loop: ``cablehaptics run``, the demo, the benchmarks and every
    experiment (which drive ``device`` and ``controller`` directly, without the supervisor).

    Args:
        scene: A Scene, a built-in scene name, a scene TOML file, or ``None`` (``box_sphere``).
        device: A DeviceSpec, a device TOML file, or ``None`` (the paper's device).
        hand: ``"explore"`` (:func:`exploration_hand` of the scene), a ``HandModel``, a hand
            script TOML file, or ``None`` (nobody holds the handle).
        plant: ``"lumped"`` or ``"rigid"``.
        start_position: Start pose of P, base frame [m]; default: the device's home pose.
        dt: Control period [s].
        seed: Seed of the sensor noise.
        supervisor_options: Extra keyword arguments of :class:`SafetySupervisor`.
        controller_options: Extra keyword arguments of ``AdmittanceController``.
        device_options: Extra keyword arguments of ``SimulatedDevice``.
        hardware: A hardware configuration (a TOML file with a ``[hardware]`` section, a dict,
            or ``None``): the device is then :func:`~cablehaptics.device.backends.open_device`'s
            (any backend; ``plant``, ``hand`` and ``seed`` only matter to a simulated one).
        supervised: Build the supervisor; ``False``: ``Session.supervisor`` is ``None`` (for
            an experiment that drives the device and controller without one).

    Raises:
        ConfigurationError: On a bad scene, device file, hand script, plant name or hardware
            file.
        DriverError: The hardware backend is not available or did not come up.
    """
    from ..control import AdmittanceController
    from ..simulation import HandModel, SimulatedDevice, load_hand_script

    the_scene = resolve_scene(scene)
    if device is None:
        from .target import experiment_device

        base = experiment_device()  # the paper's, unless an experiment targets another
    elif isinstance(device, DeviceSpec):
        base = device
    else:
        base = load_device(device)
    if start_position is None:
        start = base.home_position()
    else:
        start = np.asarray(start_position, dtype=float)
        if start.shape != (3,) or not np.all(np.isfinite(start)):
            raise ConfigurationError("start_position", start_position, "3 finite numbers [m]")
    duration = None
    if isinstance(hand, str) and hand == "explore":
        times, points = exploration_script(the_scene, start)
        from ..simulation import WaypointScript

        hand_model = HandModel.following(WaypointScript(times, points, "smooth"))
        duration = times[-1] + 0.5
    elif isinstance(hand, str | Path):
        hand_model = load_hand_script(hand)
        script = hand_model.script
        if hasattr(script, "times"):
            duration = float(script.times[-1]) + 0.5
    elif hand is None or isinstance(hand, HandModel):
        hand_model = hand
    else:
        raise ConfigurationError("hand", hand, "'explore', a HandModel, a hand TOML file, or None")
    check_plant(plant)
    if hardware is not None:
        from ..device.backends import open_device

        dev = open_device(hardware, spec=base, dt=dt, plant=plant, hand=hand_model, seed=seed,
                          start_position=start, device_options=device_options,
                          defer_connect=True)
        if not getattr(dev, "simulated", False):
            hand_model = None  # a real (or emulated) hand holds the handle
            start = np.asarray(dev.spec.home_position(), dtype=float)
    else:
        dev = SimulatedDevice(
            base,
            plant=plant,
            hand=hand_model,
            start_position=start,
            control_dt=dt,
            seed=seed,
            **(device_options or {}),
        )
    # The encoders are initialised at the start pose: the device's spec has initial_lengths =
    # the true cable lengths there, and the controller must use the same.
    spec = dev.spec
    controller = AdmittanceController(spec, the_scene, dt=dt, **(controller_options or {}))
    if hardware is not None and not getattr(dev, "simulated", False):
        # one step at home before the drives are enabled loads the compiled kernels: the
        # loop's first period must not outlast the drives' heartbeat time
        m = spec.n_cables
        controller.reset(start)
        controller.step([float(v) for v in spec.initial_lengths], [0.0] * m, (0.0, 0.0, 0.0))
    controller.reset(start)
    supervisor = (SafetySupervisor(spec, dt=dt, **(supervisor_options or {}))
                  if supervised else None)
    connect = getattr(dev, "connect", None)
    if connect is not None:  # a hardware device connects once everything else is built
        connect()
    return Session(spec, the_scene, dev, controller, supervisor, hand_model, start, duration, dt)


def run_session(
    session: Session,
    out: str | Path | None,
    *,
    duration: float | None = None,
    realtime: bool = False,
    progress: Callable[[float, float], None] | None = None,
    metadata: dict[str, Any] | None = None,
    observer: Callable[[float, bytes], float] | None = None,
) -> RunResult:
    """Run a session through the runtime loop, logging into ``out`` (or in memory if ``None``).

    Args:
        session: From :func:`build_session`.
        out: Log directory (created; must not already hold a log), or ``None``.
        duration: Run length [s]; default: ``session.duration``, else 10 s.
        realtime: Pace to the wall clock.
        progress: Called as ``progress(t, duration)`` about ten times a second.
        metadata: Extra description for the log header.
        observer: The loop's observer (the live view's :class:`~cablehaptics.viewer.LoopLink`).
    """
    if duration is None:
        duration = session.duration if session.duration is not None else 10.0
    meta = {
        "scene": session.scene.to_dict(),
        "device": session.spec.to_dict(),
        "plant": getattr(session.device, "plant_name", "lumped"),
        "start_position": session.start_position.tolist(),
    }
    describe = getattr(session.controller, "describe", None)
    if describe is not None:
        meta["controller"] = describe()
    meta.update(metadata or {})
    device = session.device
    if not getattr(device, "simulated", False):
        meta["plant"] = "hardware"
        meta["hardware"] = getattr(device, "describe", dict)()
        if session.supervisor.device_fault is None:
            session.supervisor.device_fault = device.fault
        # a motor off its command (stuck): the momentum check, cutting every drive when it fires
        if hasattr(session.supervisor, "enable_momentum_check"):
            session.supervisor.enable_momentum_check(getattr(device, "quick_stop", None))
    try:
        return run_loop(
            device,
            session.controller,
            duration=duration,
            rate=1.0 / session.dt,
            realtime=realtime or bool(getattr(device, "requires_realtime", False)),
            supervisor=session.supervisor,
            log=out,
            progress=progress,
            metadata=meta,
            observer=observer,
        )
    finally:
        if not getattr(device, "simulated", False):
            device.close()  # hardware: ramp to the least tension, disable, disconnect


def run_demo(
    out: str | Path = "runs/demo",
    *,
    duration: float | None = None,
    plant: str = "lumped",
    figures: bool = True,
    progress: Callable[[float, float], None] | None = None,
    hardware: Any = None,
    controller_options: dict[str, Any] | None = None,
) -> dict[str, Any]:
    """The main job: the paper's box-and-sphere scene explored by a scripted hand.

    Writes into ``out``: ``log/`` (the run log), ``figures/*.png`` (trajectory in the scene,
    forces, tensions, timing), ``summary.json`` and ``summary.txt``.

    Args:
        out: Output directory; an earlier demo's log in it is replaced.
        duration: Run length [s]; default: the whole exploration script.
        plant: ``"lumped"`` or ``"rigid"``.
        figures: Whether to draw the figures.
        progress: Called as ``progress(t, duration)``.
        hardware: A hardware configuration for :func:`build_session`, or ``None``.
        controller_options: Extra ``AdmittanceController`` keywords.

    Returns:
        The summary (also in ``summary.json``), with the paths written under ``"files"``.
    """
    import shutil

    session = build_session("box_sphere", plant=plant, hardware=hardware,
                            controller_options=controller_options)
    root = Path(out)
    log_dir = root / "log"
    if log_dir.exists():
        shutil.rmtree(log_dir)
    root.mkdir(parents=True, exist_ok=True)
    result = run_session(session, log_dir, duration=duration, progress=progress,
                         metadata={"job": "demo"})
    summary = result.summary()
    files = {"log": str(log_dir)}
    if figures:
        from ..plotting import save_standard_figures

        for name, path in save_standard_figures(result.log, root / "figures",
                                                scene=session.scene).items():
            files[name] = str(path)
    summary["files"] = files
    (root / "summary.json").write_text(json.dumps(summary, indent=1, default=str))
    (root / "summary.txt").write_text(format_summary(summary) + "\n")
    files["summary"] = str(root / "summary.txt")
    return summary


def format_summary(summary: dict[str, Any]) -> str:
    """A short human-readable summary of :meth:`RunResult.summary` (timing, contact, events)."""
    lines = [
        f"steps: {summary['steps']}  device time: {summary['device_time_s']:.3f} s  "
        f"wall time: {summary['wall_time_s']:.3f} s  "
        f"({summary['realtime_factor']:.1f}x real time)",
        f"compute per period: median {summary['compute_us_median']:.1f} us, "
        f"p99 {summary['compute_us_p99']:.1f} us",
    ]
    if "lateness_us_p99" in summary:
        lines.append(
            f"real time: lateness p99 {summary['lateness_us_p99']:.1f} us, max "
            f"{summary['lateness_us_max']:.1f} us, overruns {summary['overruns']}, "
            f"SCHED_FIFO {summary['sched_fifo']}, mlockall {summary['mlockall']}"
        )
    pen = summary.get("max_penetration_m")
    if pen is not None:
        lines.append(f"largest penetration: {pen * 1e3:.2f} mm")
    ten = summary.get("min_tension_n")
    if ten is not None:
        lines.append(f"minimum cable tension: {ten:.2f} N")
    events = summary.get("events") or {}
    lines.append(
        "events: " + (", ".join(f"{k} x{v}" for k, v in events.items()) if events else "none")
    )
    if summary.get("stopped_by"):
        lines.append(f"stopped by: {summary['stopped_by']}")
    lines.append(f"supervisor: {summary.get('supervisor_mode', 'normal')}")
    if summary.get("controller"):
        lines.append(summary["controller"])
    if summary.get("simulation_path"):
        lines.append(summary["simulation_path"])
    return "\n".join(lines)


def scene_of_log(log: Any) -> Scene | None:
    """The scene a run was made in, from its log header (``None`` if it did not record one)."""
    data = (getattr(log, "metadata", None) or {}).get("scene")
    if not isinstance(data, dict):
        return None
    return Scene.from_dict(data, source="log header")


def _point(p: ArrayLike) -> Point:
    a = np.asarray(p, dtype=float)
    if a.shape != (3,) or not np.all(np.isfinite(a)):
        raise ConfigurationError("start", p, "3 finite numbers [m]")
    return (float(a[0]), float(a[1]), float(a[2]))
