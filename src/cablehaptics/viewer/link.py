"""The loop's side of the view: publish snapshots, apply the viewer's requests.

:class:`LoopLink` is the ``observer`` of :func:`~cablehaptics.runtime.run_loop`: the loop calls
it every ``every`` periods with the period's packed log record, after the period's work and
timing. It copies the record into the shared snapshot (one memoryview copy and a few float
stores, a few microseconds) and reads the viewer's control block; only when a request changed
(a new target, pause, reset, parameters, a fault, a stop) does it do more. It never waits for
the viewer: a control block being written is simply read again next time.

:class:`TunableController` wraps the admittance controller so the scene's contact stiffness,
the free-space damping, the virtual mass and the feed-forward can change during a run: a new
:class:`~cablehaptics.control.AdmittanceController` is built on the changed scene and started
from the old one's position and model velocity (a parameter change costs one controller
construction, a millisecond or so, in the period it is applied).
"""

from __future__ import annotations

import math
import time
from typing import Any

from ..errors import CableHapticsError, ConfigurationError
from .live_hand import LiveTarget
from .snapshot import FEEDFORWARD_MODES, SnapshotChannel, control_index

__all__ = ["DEFAULT_EVERY", "LoopLink", "TunableController", "retuned_scene"]

#: Periods between snapshots (10: 100 snapshots a second at 1 kHz, above the view's 30 Hz).
DEFAULT_EVERY = 10

_TX, _TY, _TZ = control_index("target_x"), control_index("target_y"), control_index("target_z")
_TSET = control_index("target_set")
_PAUSED = control_index("paused")
_REQ = control_index("requests")
_RESET = control_index("reset")
_PARAMS = control_index("params")
_STIFF, _DAMP, _MASS, _FF = (control_index(n) for n in ("stiffness", "damping", "mass",
                                                         "feedforward"))
_FAULT = control_index("fault")
_FKIND, _FCABLE, _FSIZE, _FDUR = (control_index(n) for n in ("fault_kind", "fault_cable",
                                                             "fault_size", "fault_duration"))
_STOP = control_index("stop")


def retuned_scene(scene: Any, *, stiffness: float | None = None, damping: float | None = None,
                  mass: float | None = None) -> Any:
    """The scene with every object's contact stiffness K_c [N/m], the free-space damping c
    [N s/m] and the virtual mass m_p [kg] replaced (``None`` keeps a value)."""
    from ..environment import Scene

    data = scene.to_dict()
    if mass is not None:
        data["mass"] = float(mass)
    if damping is not None:
        data["damping"] = float(damping)
    if stiffness is not None:
        for obj in data["objects"]:
            obj["stiffness"] = float(stiffness)
    return Scene.from_dict(data, source="viewer")


def scene_stiffness(scene: Any) -> float:
    """The contact stiffness of the scene's objects [N/m] (their largest; 2e4 without any)."""
    values = [float(o.stiffness) for o in scene.objects]
    return max(values) if values else 2.0e4


class TunableController:
    """An admittance controller whose scene and feed-forward can be changed between periods.

    Args:
        controller: The :class:`~cablehaptics.control.AdmittanceController` to start with.
        options: The keyword arguments it was built with (kept for the rebuilt ones).
    """

    def __init__(self, controller: Any, **options: Any) -> None:
        self._ctl = controller
        self._options = dict(options)
        self._options.pop("feedforward", None)
        self._step = controller.step

    def step(self, lengths: Any, cable_velocities: Any, sensor_force: Any) -> Any:
        """The controller's step (the loop binds this method once; a retune swaps what it
        calls)."""
        return self._step(lengths, cable_velocities, sensor_force)

    @property
    def controller(self) -> Any:
        """The controller in use."""
        return self._ctl

    @property
    def scene(self) -> Any:
        return self._ctl.scene

    @property
    def feedforward(self) -> str:
        return self._ctl.feedforward

    def retune(self, *, stiffness: float | None = None, damping: float | None = None,
               mass: float | None = None, feedforward: str | None = None) -> None:
        """Switch to a controller on the retuned scene (see :func:`retuned_scene`) and the given
        feed-forward, started where the current one is.

        Raises:
            ConfigurationError: If a value is out of range (the controller in use is kept).
        """
        from ..control import AdmittanceController

        old = self._ctl
        scene = retuned_scene(old.scene, stiffness=stiffness, damping=damping, mass=mass)
        new = AdmittanceController(old.spec, scene, dt=old.dt,
                                   feedforward=feedforward or old.feedforward, **self._options)
        position = old.position
        if position is not None:
            new.reset(position, old.model.velocity)
        self._ctl = new
        self._step = new.step


class LoopLink:
    """The observer that connects :func:`~cablehaptics.runtime.run_loop` to a viewer.

    Args:
        channel: The shared :class:`SnapshotChannel` (created by the loop's process).
        target: The :class:`LiveTarget` the hand follows, or ``None`` (a scripted hand).
        controller: A :class:`TunableController` for parameter changes, or ``None``.
        device: The device (for fault injection when it is simulated), or ``None``.
        supervisor: The supervisor (for stop and re-arm requests), or ``None``.
        every: Periods between snapshots.
        home: The home pose [m] a reset returns the target to (default: the target's start).
        allow_pause: Whether a pause request may hold the loop (only a simulated device: a
            paused loop sends no commands).
    """

    def __init__(
        self,
        channel: SnapshotChannel,
        *,
        target: LiveTarget | None = None,
        controller: TunableController | None = None,
        device: Any = None,
        supervisor: Any = None,
        every: int = DEFAULT_EVERY,
        home: Any = None,
        allow_pause: bool | None = None,
    ) -> None:
        if isinstance(every, bool) or not isinstance(every, int) or every < 1:
            raise ConfigurationError("view.every", every, "a whole number of periods >= 1")
        self.channel = channel
        self.target = target
        self.controller = controller
        self.device = device
        self.supervisor = supervisor
        self.every = every
        if home is None and target is not None:
            home = target.home
        self.home = None if home is None else tuple(float(v) for v in home)
        if allow_pause is None:
            allow_pause = bool(getattr(device, "simulated", False))
        self.allow_pause = allow_pause
        self._last_goal = (math.nan, math.nan, math.nan)
        self._requests = 0.0
        self._seen = {"reset": 0.0, "params": 0.0, "fault": 0.0, "stop": 0.0}
        self._paused = False
        self.errors: list[str] = []
        self._extras = [0.0] * 12
        self._write_params()
        self._t = 0.0
        if target is not None:
            g = target.goal
            self._extras[0:3] = g
            self._extras[3:6] = g

    # ------------------------------------------------------------------ the hook
    def __call__(self, t: float, record: bytes) -> float:
        """Publish the period's record and apply new requests; returns the wall time the loop
        was held by a pause [s] (0 without one), for the loop to shift its deadlines."""
        self._t = t
        ctl = self.channel.read_control()
        held = 0.0
        if ctl is not None:
            self._apply(t, ctl)
            if self._paused:
                held = self._hold(t, record)
        self._publish(record)
        return held

    def _publish(self, record: bytes) -> None:
        e = self._extras
        tgt = self.target
        if tgt is not None:
            x = tgt._x
            e[3], e[4], e[5] = x[0], x[1], x[2]
        e[6] = 1.0 if self._paused else 0.0
        e[11] = self._requests
        self.channel.write_record(record, e)

    def _apply(self, t: float, ctl: Any) -> None:
        tgt = self.target
        if tgt is not None and ctl[_TSET] > 0.5:
            goal = (ctl[_TX], ctl[_TY], ctl[_TZ])
            if goal != self._last_goal:
                self._last_goal = goal
                g = tgt._goal
                g[0], g[1], g[2] = float(goal[0]), float(goal[1]), float(goal[2])
                self._extras[0:3] = g
        self._paused = self.allow_pause and ctl[_PAUSED] > 0.5
        if ctl[_REQ] == self._requests:
            return
        self._requests = float(ctl[_REQ])
        if ctl[_RESET] != self._seen["reset"]:
            self._seen["reset"] = float(ctl[_RESET])
            self._reset(t)
            # the viewer's target at the reset is not re-applied until it moves again
            self._last_goal = (ctl[_TX], ctl[_TY], ctl[_TZ])
        if ctl[_PARAMS] != self._seen["params"]:
            self._seen["params"] = float(ctl[_PARAMS])
            self._retune(ctl)
        if ctl[_FAULT] != self._seen["fault"]:
            self._seen["fault"] = float(ctl[_FAULT])
            self._fault(t, ctl)
        if ctl[_STOP] != self._seen["stop"] and self.supervisor is not None:
            self._seen["stop"] = float(ctl[_STOP])
            self.supervisor.request_stop(t, "operator_stop")

    def _hold(self, t: float, record: bytes) -> float:
        """Hold the loop while the viewer asks for a pause (still publishing, still obeying)."""
        start = time.perf_counter()
        while self._paused:
            self._publish(record)
            time.sleep(0.01)
            _pid, _port, ready = self.channel.viewer()
            if ready < 0:
                break
            ctl = self.channel.read_control()
            if ctl is not None:
                self._apply(t, ctl)
        self._paused = False
        return time.perf_counter() - start

    # ------------------------------------------------------------------ requests
    def _reset(self, t: float) -> None:
        """Back to home: the target returns home; a supervisor in ramp or hold is re-armed (its
        events so far are kept)."""
        if self.target is not None and self.home is not None:
            self.target.set_target(self.home)
            self._extras[0:3] = self.home
        sup = self.supervisor
        if sup is not None and 0 < sup.mode < 3:
            events = list(sup.events)
            counts = dict(sup.counts)
            sup.reset()
            sup.events.extend(events)
            sup.counts.update(counts)

    def _retune(self, ctl: Any) -> None:
        if self.controller is None:
            return
        ff_index = int(ctl[_FF])
        feedforward = FEEDFORWARD_MODES[ff_index] if 0 <= ff_index < len(FEEDFORWARD_MODES) \
            else None
        try:
            self.controller.retune(
                stiffness=float(ctl[_STIFF]) if ctl[_STIFF] > 0 else None,
                damping=float(ctl[_DAMP]) if ctl[_DAMP] >= 0 else None,
                mass=float(ctl[_MASS]) if ctl[_MASS] > 0 else None,
                feedforward=feedforward,
            )
        except CableHapticsError as exc:
            self.errors.append(str(exc))
        self._write_params()

    def _write_params(self) -> None:
        ctl = self.controller
        e = self._extras
        if ctl is None:
            e[7:11] = [math.nan] * 4
            return
        scene = ctl.scene
        e[7] = scene_stiffness(scene)
        e[8] = float(scene.damping)
        e[9] = float(scene.mass)
        ff = ctl.feedforward
        e[10] = float(FEEDFORWARD_MODES.index(ff)) if ff in FEEDFORWARD_MODES else -1.0

    def _fault(self, t: float, ctl: Any) -> None:
        device = self.device
        schedule = getattr(device, "schedule_fault", None)
        if schedule is None:
            self.errors.append("fault injection needs the simulated device")
            return
        from ..simulation import FAULTS

        kind = int(ctl[_FKIND])
        if not 0 <= kind < len(FAULTS):
            self.errors.append(f"unknown fault index {kind}")
            return
        name = FAULTS[kind]
        params: dict[str, Any] = {}
        if name in ("encoder_jump", "cable_slack"):
            params["cable"] = int(ctl[_FCABLE])
        if name == "encoder_jump":
            params["size"] = float(ctl[_FSIZE]) or 0.01
        if name.startswith("sensor_") and ctl[_FDUR] > 0:
            params["duration"] = float(ctl[_FDUR])
        try:
            schedule(name, device.time(), **params)
        except CableHapticsError as exc:
            self.errors.append(str(exc))
