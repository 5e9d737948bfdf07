"""The viser scene and GUI of the live view and of replays (runs in the viewer's process).

:class:`ViewerApp` draws, on a :class:`viser.ViserServer`:

- the base frame, a floor grid, the anchors A_i (labelled ``A1 .. Am``; a slack cable's label
  says so), every scene object through :data:`SHAPE_DRAWERS` (one entry per shape kind; a kind
  without an entry is drawn as its bounding sphere, wireframe);
- the cables from each anchor to the platform, coloured by tension (green at the minimum
  tension, through yellow, to red at the maximum; **magenta: slack**, under the minimum
  tension), the platform and the handle at the encoder (FK) pose, and beside it the true pose
  of a simulated device (a translucent ghost);
- the contact point, the contact force (orange) and the sensor force (blue) as arrows
  (``ARROW_SCALE`` m per N), and a short trail of the handle;
- a side panel with live numbers, small live plots (tensions, forces, penetration, loop
  lateness), the supervisor's mode and its events;
- live only: a draggable gizmo, the target of the person's hand (keyboard nudges: arrow keys in
  x and y, page up and down in z, 1 cm each), and controls: pause and resume, reset to home,
  the scene's contact stiffness, damping and virtual mass, the feed-forward, fault injection on
  the simulated device, and stop.

Every frame renders one log record (a row of the run log's columns), from the shared snapshot
(live) or from a loaded log (replay), so the live view and a replay look the same.
"""

from __future__ import annotations

import json
import math
import threading
import time
from collections import deque
from collections.abc import Callable, Mapping
from pathlib import Path
from typing import Any

import numpy as np

from .snapshot import FEEDFORWARD_MODES, SnapshotChannel

__all__ = ["ARROW_SCALE", "SHAPE_DRAWERS", "ViewerApp", "make_server", "tension_colors"]

#: Arrow length per newton [m/N].
ARROW_SCALE = 0.01
#: Keyboard nudge of the hand's target [m].
NUDGE = 0.01
#: Frames per second the view aims at.
FRAME_RATE = 50.0
#: Plot history [s].
PLOT_SPAN = 5.0
#: Trail length [s].
TRAIL_SPAN = 2.0
_SLACK = (230, 0, 230)
#: uPlot's x axis is a plain number (seconds), not a calendar date.
_XSCALE = {"x": {"time": False}}
_OBJECT_COLOR = (120, 150, 200)


def make_server(host: str, port: int) -> Any:
    """A viser server on ``host:port`` with the share button (an off-machine tunnel) hidden and
    its share requests refused."""
    import viser

    server = viser.ViserServer(host=host, port=port, verbose=False)
    server.gui.configure_theme(show_share_button=False, dark_mode=False, show_logo=False,
                               control_width="large")

    def refuse_share(*_args: Any, **_kwargs: Any) -> None:
        return None

    server.request_share_url = refuse_share  # type: ignore[method-assign]
    return server


def tension_colors(tensions: np.ndarray, t_min: float, t_max: float) -> np.ndarray:
    """RGB colours (uint8, shape (m, 3)) of cables by tension [N]: green at ``t_min`` through
    yellow to red at ``t_max``; magenta under ``t_min`` (slack) or not finite."""
    t = np.asarray(tensions, dtype=float)
    span = max(t_max - t_min, 1e-9)
    u = np.clip((t - t_min) / span, 0.0, 1.0)
    r = np.where(u < 0.5, 2.0 * u, 1.0)
    g = np.where(u < 0.5, 1.0, 2.0 * (1.0 - u))
    rgb = np.column_stack([r, g * 0.85, np.full_like(u, 0.1)]) * 255.0
    slack = ~np.isfinite(t) | (t < t_min)
    rgb[slack] = _SLACK
    return rgb.astype(np.uint8)


# ---------------------------------------------------------------------- scene objects
def _draw_plane(scene: Any, name: str, obj: Mapping[str, Any], color: tuple) -> list[Any]:
    n = np.asarray(obj["normal"], dtype=float)
    n = n / np.linalg.norm(n)
    return [scene.add_box(name, dimensions=(1.2, 1.2, 0.004), color=color, opacity=0.35,
                          position=tuple(obj["point"]), wxyz=_quat_z_to(n))]


def _draw_sphere(scene: Any, name: str, obj: Mapping[str, Any], color: tuple) -> list[Any]:
    return [scene.add_icosphere(name, radius=float(obj["radius"]), color=color,
                                position=tuple(obj["center"]), subdivisions=3, opacity=0.85)]


def _draw_box(scene: Any, name: str, obj: Mapping[str, Any], color: tuple) -> list[Any]:
    return [scene.add_box(name, dimensions=tuple(obj["size"]), color=color, opacity=0.85,
                          position=tuple(obj["center"]))]


#: How each kind of scene object (its ``to_dict()["type"]``) is drawn:
#: ``draw(scene_api, name, object_dict, rgb) -> [handles]``. Add one entry per new shape.
SHAPE_DRAWERS: dict[str, Callable[[Any, str, Mapping[str, Any], tuple], list[Any]]] = {
    "plane": _draw_plane,
    "sphere": _draw_sphere,
    "box": _draw_box,
}


def _draw_bounding(scene: Any, name: str, shape: Any, color: tuple) -> list[Any]:
    bound = shape.bounding_sphere() if shape is not None else None
    if bound is None:
        return []
    center, radius = bound
    return [scene.add_icosphere(name, radius=float(radius), color=color, wireframe=True,
                                position=tuple(center))]


def _quat_z_to(n: np.ndarray) -> tuple[float, float, float, float]:
    """Quaternion (w, x, y, z) turning +z onto the unit vector n."""
    z = np.array([0.0, 0.0, 1.0])
    c = float(z @ n)
    if c < -0.999999:
        return (0.0, 1.0, 0.0, 0.0)
    axis = np.cross(z, n)
    q = np.array([1.0 + c, *axis])
    q /= np.linalg.norm(q)
    return (float(q[0]), float(q[1]), float(q[2]), float(q[3]))


# ---------------------------------------------------------------------- the app
class ViewerApp:
    """The scene and panel of one view.

    Args:
        server: The :class:`viser.ViserServer` (see :func:`make_server`).
        meta: ``columns``, ``device`` (DeviceSpec dict), ``scene`` (Scene dict),
            ``start_position``, and optionally ``log_dir``, ``title``, ``simulated``,
            ``live_hand``, ``allow_pause``.
        channel: The shared snapshot channel (live), or ``None`` (replay).
    """

    def __init__(self, server: Any, meta: Mapping[str, Any],
                 channel: SnapshotChannel | None = None) -> None:
        from ..device.spec import DeviceSpec
        from ..environment import Scene

        self.server = server
        self.meta = dict(meta)
        self.channel = channel
        self.columns = list(meta["columns"])
        self.col = {c: i for i, c in enumerate(self.columns)}
        self.spec = DeviceSpec.from_dict(meta["device"], source="viewer")
        self.scene_model = Scene.from_dict(meta["scene"], source="viewer")
        self.m = self.spec.n_cables
        self.t_min = float(self.spec.actuator.min_tension)
        self.t_max = float(self.spec.max_tension)
        self.anchors = np.asarray(self.spec.mechanism.anchors, dtype=float)
        self.attachments = np.asarray(self.spec.mechanism.attachments, dtype=float)
        self.home = np.asarray(meta.get("start_position") or self.spec.home_position(), float)
        self.simulated = bool(meta.get("simulated", "true_p_x" in self.col))
        self.live_hand = bool(meta.get("live_hand", False)) and channel is not None
        self.frames = 0
        self._lock = threading.Lock()
        self._trail: deque = deque(maxlen=int(TRAIL_SPAN * 20))
        self._trail_t = -math.inf
        n_plot = int(PLOT_SPAN * 20)
        self._plot = {k: deque(maxlen=n_plot) for k in
                      ("t", "fs", "fc", "pen", "late", *[f"T{i}" for i in range(self.m)])}
        self._plot_t = -math.inf
        self._panel_t = -math.inf
        self._events_seen = 0
        self._events: list[str] = []
        self._slack_labels = [False] * self.m
        self._target = self.home.copy()
        self._dragging = False
        self._build_scene()
        self._build_panel()

    # ------------------------------------------------------------------ static scene
    def _build_scene(self) -> None:
        sc = self.server.scene
        sc.set_up_direction("+z")
        lo = np.minimum(self.anchors.min(axis=0), 0.0)
        hi = self.anchors.max(axis=0)
        centre = 0.5 * (lo + hi)
        size = float(np.max(hi - lo))
        sc.add_frame("/base", axes_length=0.15, axes_radius=0.006)
        sc.add_grid("/floor", width=size * 1.4, height=size * 1.4,
                    position=(float(centre[0]), float(centre[1]), 0.0), cell_size=0.1)
        for i, a in enumerate(self.anchors):
            sc.add_icosphere(f"/anchors/A{i + 1}", radius=0.015, color=(40, 40, 40),
                             position=tuple(a))
        self._anchor_labels = [
            sc.add_label(f"/anchors/A{i + 1}/label", f"A{i + 1}", position=(0.0, 0.0, 0.04))
            for i in range(self.m)
        ]
        for obj, data in zip(self.scene_model.objects, self.meta["scene"]["objects"],
                             strict=True):
            draw = SHAPE_DRAWERS.get(data.get("type", ""))
            name = f"/scene/{data.get('name', obj.name)}"
            if draw is not None:
                draw(sc, name, data, _OBJECT_COLOR)
            else:
                _draw_bounding(sc, name, obj, _OBJECT_COLOR)
        p = self.home
        pts = self._cable_points(p)
        self.cables = sc.add_line_segments("/cables", points=pts,
                                           colors=np.full((self.m, 2, 3), 120, np.uint8),
                                           thickness=0.006)
        self.platform = sc.add_box("/platform", dimensions=(0.05, 0.05, 0.02),
                                   color=(90, 90, 90), position=tuple(p))
        self.handle = sc.add_icosphere("/platform/handle", radius=0.022, color=(30, 110, 230),
                                       position=(0.0, 0.0, -0.035))
        self.ghost = sc.add_icosphere("/true_pose", radius=0.026, color=(20, 200, 120),
                                      opacity=0.35, position=tuple(p),
                                      visible=self.simulated)
        self.contact = sc.add_icosphere("/contact", radius=0.01, color=(255, 120, 0),
                                        position=tuple(p), visible=False)
        self.arrows = sc.add_arrows("/forces", points=np.zeros((2, 2, 3), np.float32),
                                    colors=np.array([(255, 120, 0), (30, 110, 230)], np.uint8),
                                    shaft_radius=0.004, head_radius=0.012, head_length=0.025)
        self.trail = sc.add_line_segments("/trail", points=np.zeros((1, 2, 3), np.float32),
                                          colors=(30, 110, 230), thickness=0.003)
        self.gizmo = None
        if self.live_hand:
            self.gizmo = sc.add_transform_controls(
                "/hand_target", scale=0.3, disable_rotations=True, position=tuple(p),
                depth_test=False)
            sc.add_icosphere("/hand_target/marker", radius=0.012, color=(240, 60, 60),
                             opacity=0.8)

            @self.gizmo.on_update
            def _(event: Any) -> None:
                self._dragging = getattr(event, "phase", "update") != "end"
                self.move_target(np.asarray(event.target.position, dtype=float), gizmo=False)

        server_cam = self.server.initial_camera
        server_cam.position = (float(p[0]) + size * 0.5, float(p[1]) - size * 0.6,
                               float(p[2]) + size * 0.22)
        server_cam.look_at = tuple(float(v) for v in p)

    def _cable_points(self, p: np.ndarray) -> np.ndarray:
        ends = p[None, :] + self.attachments
        return np.stack([self.anchors, ends], axis=1).astype(np.float32)

    # ------------------------------------------------------------------ panel
    def _build_panel(self) -> None:
        import viser.uplot as up

        gui = self.server.gui
        title = self.meta.get("title") or ("live: " + self.scene_model.name if self.channel
                                           is not None else "replay")
        gui.set_panel_label(f"cablehaptics {title}")
        self.status = gui.add_markdown("waiting for the loop...")
        colors = _cable_palette(self.m)
        zeros = np.zeros(2)
        self.plot_tension = gui.add_uplot(
            (zeros, *(zeros for _ in range(self.m))),
            (up.Series(label="t [s]"),
             *(up.Series(label=f"{i + 1}", stroke=colors[i], width=1.5) for i in range(self.m))),
            title="tensions [N]", aspect=2.2, scales=_XSCALE, legend=up.Legend(show=False))
        self.plot_force = gui.add_uplot(
            (zeros, zeros, zeros),
            (up.Series(label="t [s]"), up.Series(label="|f_sensor|", stroke="#1e6ee6", width=1.5),
             up.Series(label="|f_contact|", stroke="#ff7800", width=1.5)),
            title="forces [N]", aspect=2.2, scales=_XSCALE)
        self.plot_pen = gui.add_uplot(
            (zeros, zeros), (up.Series(label="t [s]"),
                             up.Series(label="penetration", stroke="#c02020", width=1.5)),
            title="penetration [mm]", aspect=2.6, scales=_XSCALE, legend=up.Legend(show=False))
        self.plot_late = gui.add_uplot(
            (zeros, zeros), (up.Series(label="t [s]"),
                             up.Series(label="lateness", stroke="#606060", width=1.5)),
            title="loop lateness [us]", aspect=2.6, scales=_XSCALE, legend=up.Legend(show=False))
        self.events_md = gui.add_markdown("**events:** none")
        if self.channel is not None:
            self._build_controls()

    def _build_controls(self) -> None:
        gui = self.server.gui
        ch = self.channel
        assert ch is not None
        stiff = max([float(o.stiffness) for o in self.scene_model.objects] or [2.0e4])
        with gui.add_folder("controls"):
            if self.meta.get("allow_pause", self.simulated):
                self.pause = gui.add_button("pause")

                @self.pause.on_click
                def _(_e: Any) -> None:
                    paused = self.pause.label == "pause"
                    self.pause.label = "resume" if paused else "pause"
                    self._control(paused=1.0 if paused else 0.0)

            reset = gui.add_button("reset to home")

            @reset.on_click
            def _(_e: Any) -> None:
                self.reset_home()

            self.k_in = gui.add_number("stiffness [N/m]", stiff, min=1.0, step=100.0)
            self.c_in = gui.add_number("damping [N s/m]", float(self.scene_model.damping),
                                       min=0.0, step=0.5)
            self.m_in = gui.add_number("virtual mass [kg]", float(self.scene_model.mass),
                                       min=0.01, step=0.05)
            self.ff_in = gui.add_dropdown("feed-forward", FEEDFORWARD_MODES,
                                          initial_value=FEEDFORWARD_MODES[0])
            apply = gui.add_button("apply parameters")

            @apply.on_click
            def _(_e: Any) -> None:
                self.apply_parameters(self.k_in.value, self.c_in.value, self.m_in.value,
                                      self.ff_in.value)

            stop = gui.add_button("stop the run", color="red")

            @stop.on_click
            def _(_e: Any) -> None:
                self._control(stop=1.0)

        if self.simulated:
            from ..simulation import FAULTS

            with gui.add_folder("fault injection (simulated device)", expand_by_default=False):
                cable = gui.add_number("cable (1..m)", 1, min=1, max=self.m, step=1)
                for index, name in enumerate(FAULTS):
                    button = gui.add_button(name.replace("_", " "))

                    def inject(_e: Any, index: int = index) -> None:
                        self.inject_fault(index, int(cable.value) - 1)

                    button.on_click(inject)
        if self.live_hand:
            nudges = {"arrowright": (NUDGE, 0, 0), "arrowleft": (-NUDGE, 0, 0),
                      "arrowup": (0, NUDGE, 0), "arrowdown": (0, -NUDGE, 0),
                      "pageup": (0, 0, NUDGE), "pagedown": (0, 0, -NUDGE)}
            for key, step in nudges.items():
                command = gui.add_command(f"nudge hand {key}", hotkey=key,
                                          description=f"move the hand's target by {step} m")

                def nudge(_e: Any, step: tuple = step) -> None:
                    self.move_target(self._target + np.asarray(step, dtype=float))

                command.on_trigger(nudge)

    # ------------------------------------------------------------------ requests (live)
    def _control(self, **values: float) -> None:
        if self.channel is not None:
            with self._lock:
                self.channel.write_control(**values)

    def move_target(self, position: np.ndarray, *, gizmo: bool = True) -> None:
        """Move the hand's target to ``position`` [m], base frame (what the gizmo does)."""
        p = np.asarray(position, dtype=float)
        self._target = p.copy()
        if gizmo and self.gizmo is not None:
            self.gizmo.position = tuple(p)
        self._control(target_x=p[0], target_y=p[1], target_z=p[2], target_set=1.0)

    def reset_home(self) -> None:
        """Back to home: the target returns to the start pose (and a supervisor in ramp or hold
        is re-armed by the loop); the trail is cleared."""
        self._target = self.home.copy()
        if self.gizmo is not None:
            self.gizmo.position = tuple(self.home)
        self._trail.clear()
        h = self.home
        self._control(target_x=h[0], target_y=h[1], target_z=h[2], target_set=1.0, reset=1.0)

    def apply_parameters(self, stiffness: float, damping: float, mass: float,
                         feedforward: str) -> None:
        """Ask the loop for the scene's contact stiffness [N/m], free-space damping [N s/m],
        virtual mass [kg] and the feed-forward mode."""
        self._control(stiffness=float(stiffness), damping=float(damping), mass=float(mass),
                      feedforward=float(FEEDFORWARD_MODES.index(feedforward)), params=1.0)

    def inject_fault(self, kind: int, cable: int = 0, size: float = 0.01,
                     duration: float = 0.5) -> None:
        """Ask the simulated device for fault ``FAULTS[kind]`` now."""
        self._control(fault_kind=float(kind), fault_cable=float(cable), fault_size=size,
                      fault_duration=duration, fault=1.0)

    # ------------------------------------------------------------------ rendering
    def render(self, row: np.ndarray, extras: Mapping[str, float] | None = None, *,
               panel: bool = False) -> None:
        """Draw one log record (and, live, the snapshot's extras); ``panel``: refresh the
        panel now (else at most 10 times a second)."""
        c = self.col
        v = row
        p = np.array([v[c["p_x"]], v[c["p_y"]], v[c["p_z"]]])
        if not np.all(np.isfinite(p)):
            p = self.home
        tensions = (np.array([v[c[f"tension_{i}"]] for i in range(1, self.m + 1)])
                    if "tension_1" in c else np.full(self.m, np.nan))
        t = float(v[c["t"]])
        fs = np.array([v[c[f"f_sensor_{a}"]] for a in "xyz"])
        fc = np.array([v[c[f"f_contact_{a}"]] for a in "xyz"])
        pen = float(v[c["penetration"]])
        in_contact = bool(v[c["in_contact"]] > 0.5)
        with self.server.atomic():
            self.cables.points = self._cable_points(p)
            colors = tension_colors(tensions, self.t_min, self.t_max) if "tension_1" in c \
                else np.full((self.m, 3), 120, np.uint8)
            self.cables.colors = np.repeat(colors[:, None, :], 2, axis=1)
            self.platform.position = tuple(p)
            if self.simulated and "true_p_x" in c:
                self.ghost.position = (v[c["true_p_x"]], v[c["true_p_y"]], v[c["true_p_z"]])
            handle = p + np.array([0.0, 0.0, -0.035])
            arrows = np.zeros((2, 2, 3), np.float32)
            arrows[:, 0] = handle
            arrows[0, 1] = handle + np.nan_to_num(fc) * ARROW_SCALE
            arrows[1, 1] = handle + np.nan_to_num(fs) * ARROW_SCALE
            self.arrows.points = arrows
            nf = float(np.linalg.norm(fc))
            if in_contact and nf > 0 and math.isfinite(pen):
                self.contact.position = tuple(p + fc / nf * pen)
                self.contact.visible = True
            else:
                self.contact.visible = False
            if t < self._trail_t:
                self._trail.clear()
            if t - self._trail_t >= 0.05 or t < self._trail_t:
                self._trail.append(p.copy())
                self._trail_t = t
                if len(self._trail) > 1:
                    pts = np.asarray(self._trail, dtype=np.float32)
                    self.trail.points = np.stack([pts[:-1], pts[1:]], axis=1)
            for i in range(self.m):
                slack = not (tensions[i] >= self.t_min)
                if slack != self._slack_labels[i]:
                    self._slack_labels[i] = slack
                    self._anchor_labels[i].text = f"A{i + 1} SLACK" if slack else f"A{i + 1}"
        self.frames += 1
        self._record_plots(t, v, tensions, fs, fc, pen)
        if self.gizmo is not None and not self._dragging and self.frames % 10 == 0:
            ctl = self.channel.control() if self.channel is not None else None
            if ctl is not None and ctl["target_set"]:
                goal = np.array([ctl["target_x"], ctl["target_y"], ctl["target_z"]])
                if np.linalg.norm(goal - self._target) > 1e-6:
                    self._target = goal  # the control block was written by someone else
                    self.gizmo.position = tuple(goal)
        if panel or time.monotonic() - self._panel_t >= 0.1:
            self._panel_t = time.monotonic()
            self._update_panel(t, v, p, tensions, fs, fc, pen, extras)

    def _record_plots(self, t: float, v: np.ndarray, tensions: np.ndarray, fs: np.ndarray,
                      fc: np.ndarray, pen: float) -> None:
        if t < self._plot_t:
            for d in self._plot.values():
                d.clear()
        elif t - self._plot_t < 0.05:
            return
        self._plot_t = t
        c = self.col
        d = self._plot
        d["t"].append(t)
        d["fs"].append(float(np.linalg.norm(fs)))
        d["fc"].append(float(np.linalg.norm(fc)))
        d["pen"].append(1e3 * pen if math.isfinite(pen) else 0.0)
        late = float(v[c["lateness"]])
        d["late"].append(1e6 * late if math.isfinite(late) else 0.0)
        for i in range(self.m):
            d[f"T{i}"].append(float(tensions[i]))

    def _update_panel(self, t: float, v: np.ndarray, p: np.ndarray, tensions: np.ndarray,
                      fs: np.ndarray, fc: np.ndarray, pen: float,
                      extras: Mapping[str, float] | None) -> None:
        from ..runtime.safety import MODE_NAMES

        c = self.col
        mode = MODE_NAMES.get(int(v[c["supervisor_mode"]]), "?")
        slack = [str(i + 1) for i in range(self.m) if not tensions[i] >= self.t_min]
        lines = [
            f"**t** = {t:.2f} s &nbsp; **supervisor:** `{mode}`",
            f"**handle (FK)** = ({p[0]:.3f}, {p[1]:.3f}, {p[2]:.3f}) m",
        ]
        if self.simulated and "true_p_x" in c:
            err = 1e3 * np.linalg.norm(p - np.array([v[c["true_p_x"]], v[c["true_p_y"]],
                                                     v[c["true_p_z"]]]))
            lines.append(f"**FK - true** = {err:.2f} mm")
        lines.append(f"**|f sensor|** = {np.linalg.norm(fs):.2f} N &nbsp; **|f contact|** = "
                     f"{np.linalg.norm(fc):.2f} N")
        lines.append(f"**penetration** = {1e3 * pen:.2f} mm" if math.isfinite(pen)
                     else "**penetration** = -")
        lines.append(f"**tension** min {np.nanmin(tensions):.1f} / max {np.nanmax(tensions):.1f} "
                     f"N" + (f" &nbsp; **slack: {', '.join(slack)}**" if slack else ""))
        late = float(v[c["lateness"]])
        if math.isfinite(late):
            lines.append(f"**lateness** = {1e6 * late:.0f} us")
        if extras is not None:
            lines.append(f"**hand target** = ({extras['target_x']:.3f}, {extras['target_y']:.3f}"
                         f", {extras['target_z']:.3f}) m" + (" &nbsp; **PAUSED**"
                                                             if extras["paused"] else ""))
            if math.isfinite(extras["stiffness"]):
                ff = int(extras["feedforward"])
                mode_ff = FEEDFORWARD_MODES[ff] if 0 <= ff < len(FEEDFORWARD_MODES) else "?"
                lines.append(f"K_c {extras['stiffness']:.0f} N/m, c {extras['damping']:.2f} "
                             f"N s/m, m_p {extras['mass']:.2f} kg, feed-forward {mode_ff}")
        self.status.content = "  \n".join(lines)
        d = self._plot
        if len(d["t"]) >= 2:
            ts = np.asarray(d["t"])
            self.plot_tension.data = (ts, *(np.asarray(d[f"T{i}"]) for i in range(self.m)))
            self.plot_force.data = (ts, np.asarray(d["fs"]), np.asarray(d["fc"]))
            self.plot_pen.data = (ts, np.asarray(d["pen"]))
            self.plot_late.data = (ts, np.asarray(d["late"]))
        self._read_events()

    def set_plot_window(self, rows: np.ndarray) -> None:
        """Replay: plot these records (the last seconds before the shown time)."""
        c = self.col
        d = self._plot
        for q in d.values():
            q.clear()
        step = max(1, len(rows) // 200)
        for v in rows[::step]:
            tensions = (np.array([v[c[f"tension_{i}"]] for i in range(1, self.m + 1)])
                        if "tension_1" in c else np.full(self.m, np.nan))
            fs = np.array([v[c[f"f_sensor_{a}"]] for a in "xyz"])
            fc = np.array([v[c[f"f_contact_{a}"]] for a in "xyz"])
            self._plot_t = -math.inf
            self._record_plots(float(v[c["t"]]), v, tensions, fs, fc, float(v[c["penetration"]]))

    def show_events(self, events: list[dict[str, Any]]) -> None:
        """Show the last events (dicts of the run log's events file)."""
        self._events = [f"- {e.get('t', 0.0):.3f} s **{e.get('name')}** -> {e.get('action')}"
                        for e in events]
        self.events_md.content = ("**events:**  \n" + "  \n".join(self._events[-8:])
                                  if self._events else "**events:** none")

    def _read_events(self) -> None:
        log_dir = self.meta.get("log_dir")
        if not log_dir or self.channel is None:
            return
        path = Path(log_dir) / "events.jsonl"
        try:
            lines = path.read_text().splitlines()
        except OSError:
            return
        if len(lines) == self._events_seen:
            return
        self._events_seen = len(lines)
        events = []
        for line in lines:
            try:
                events.append(json.loads(line))
            except json.JSONDecodeError:
                continue
        self.show_events(events)

    # ------------------------------------------------------------------ live loop
    def run_live(self, stop: threading.Event) -> None:
        """Render the snapshots until ``stop`` is set (about ``meta["frame_rate"]`` frames/s,
        default :data:`FRAME_RATE`)."""
        assert self.channel is not None
        last = -1.0
        period = 1.0 / float(self.meta.get("frame_rate") or FRAME_RATE)
        next_t = time.monotonic()
        while not stop.is_set():
            snap = self.channel.read_snapshot()
            if snap is not None:
                row, extras = snap
                if extras["writes"] != last:
                    last = extras["writes"]
                    self.render(row, extras)
                    self.channel.set_frames(self.frames)
            next_t += period
            delay = next_t - time.monotonic()
            if delay > 0:
                stop.wait(delay)
            else:
                next_t = time.monotonic()


def _cable_palette(m: int) -> list[str]:
    """m distinct colours (hex) for per-cable plots."""
    from ..plotting import cable_colors

    return [
        "#" + "".join(f"{int(255 * x):02x}" for x in rgb[:3]) for rgb in cable_colors(m)
    ]
