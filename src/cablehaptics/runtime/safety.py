"""The safety supervisor: it sits between the controller and the device and owns the torques.

Every control step the loop asks the supervisor twice: :meth:`SafetySupervisor.check_inputs`
with the raw readings (before the controller), and :meth:`SafetySupervisor.command` with the
controller's output (after it); the second returns the torques actually sent to the device. The
loop also reports overruns (:meth:`~SafetySupervisor.on_overrun`) and operator stops
(:meth:`~SafetySupervisor.request_stop`, wired to SIGINT).

Only what a real device can observe is used: encoder lengths and rates, the force sensor, the
controller's forward kinematics (its position and RMS length residual) and its torques. Ground
truth from a simulator's diagnostics is never looked at.

Behaviours (mode numbers are logged in the ``supervisor_mode`` column):

====== ===== ==================================================================================
mode   value what the motors do
====== ===== ==================================================================================
normal 0     the controller's torques, clipped defensively to [tau_min, tau_max]
ramp   1     ramp linearly from the last torques to tau_min over ``ramp_time``, then hold there
hold   2     tau_min on every cable at once: cables stay taut, the handle renders no force
stop   3     ramp linearly from the last torques to zero over ``ramp_time``, then end the loop
====== ===== ==================================================================================

Faults (:data:`cablehaptics.faults.FAULTS`, the one vocabulary), each logged as an event with
the behaviour it triggered:

===================== ============================================================ ==========
event                 detected when                                                behaviour
===================== ============================================================ ==========
``sensor_nan``        a force component, cable length or rate is NaN or infinite    hold
``sensor_stale``      the force reading is bit-identical for ``stale_steps`` steps   hold
                      (a live sensor's noise always flickers its last bits)
``sensor_saturated``  a force component is at ``saturation_fraction`` of the range   hold
``encoder_jump``      a length changes by more than ``max_cable_speed * dt +``       stop
                      ``jump_margin`` in one step (position is lost: re-home)
``workspace_exit``    the FK position leaves the hull of the effective anchors       ramp
                      shrunk by ``workspace_margin`` (or the optional box)
``cable_slack``       the FK RMS residual exceeds ``slack_residual`` for             stop
                      ``slack_steps`` steps (a slack or detached cable stops
                      following the platform and its reel winds in), or a cable
                      winds in faster than ``max_cable_speed``
``torque_saturation`` the unsaturated torque exceeds tau_max (logged at onset);       log, ramp
                      sustained for ``saturation_timeout`` it ramps down
``loop_overrun``      a real-time period's work ended after its deadline (logged);   log, stop
                      ``overrun_limit`` consecutive overruns stop the loop
``controller_error``  the controller raised, or returned a non-finite torque         stop
``sensor_fault``      a reading is not finite and the device's ``fault()`` names     hold
                      its force sensor (status word, stale stream, saturation)
``drive_fault``       a reading is not finite and the device's ``fault()`` names     stop
                      a drive (EMCY, lost feedback, bus error)
``encoder_frozen``    a cable's length reading stays bit-identical for               stop
                      ``follow_steps`` periods in which the controller asked it to
                      wind in faster than ``follow_speed`` (a live encoder changes by
                      several counts a period at that speed; a frozen one makes the
                      velocity loop pull ever harder). Pay-out demands do not count:
                      a reel held by its friction does not follow them at once (the
                      paper's law at start-up), and a frozen encoder there only
                      lowers the torque
``torque_not_followed`` a reading is not finite and the device's ``fault()`` says a    stop
                      drive does not follow its torque command (its own torque report
                      differs from the command; the device has quick-stopped every
                      drive, which cuts the stuck power stage)
``force_imbalance``   (``momentum_check`` on; hardware sessions) the platform's and   stop
                      reels' momentum disagrees with the commanded torques, the
                      sensor force and the weight by more than ``momentum_limit``
                      averaged over ``momentum_window`` (:class:`MomentumObserver`): a
                      motor that does not produce its command (stuck at its last
                      torque). The device's ``quick_stop`` (when wired) cuts every
                      drive at once
``operator_stop``     Ctrl-C (SIGINT) or :meth:`request_stop`                        stop
===================== ============================================================ ==========

Faults latch: once a behaviour other than normal is active the supervisor never returns to normal
by itself (call :meth:`SafetySupervisor.reset` after the cause is cleared); a later fault can only
escalate (ramp < hold < stop). The one exception is a **sensor dropout**: a hold caused by
``sensor_nan`` alone (a burst of NaN readings, a lost packet) ends, with a ``sensor_recovered``
event, once every reading has been finite for ``dropout_recovery`` seconds (0.1 s by default;
``None`` latches it like the others), provided no other fault except logged ones occurred since the
hold began. The torques then return to the controller's at once. Each kind of event is logged at
each onset, at most ``max_events_per_kind`` times a run.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from operator import sub as _sub
from typing import Any

import numpy as np
from numpy.typing import ArrayLike

from ..device.spec import DeviceSpec
from ..errors import ConfigurationError
from ..faults import FAULTS, Fault

__all__ = ["FAULTS", "MODE_NAMES", "Fault", "MomentumObserver", "SafetySupervisor"]

#: Marker in the active set while a dropout hold waits for good readings (keeps the fast paths,
#: which skip the checks when nothing is active, off meanwhile).
_RECOVERING = "(recovering from a sensor dropout)"
#: What a device's drive fault text says when a drive does not follow its torque commands
#: (:class:`cablehaptics.drivers.hardware_device.HardwareDevice`).
_NOT_FOLLOWED = "does not follow its torque command"

NORMAL = 0
RAMP = 1
HOLD = 2
STOP = 3
#: Supervisor mode names by value (the ``supervisor_mode`` log column).
MODE_NAMES = {NORMAL: "normal", RAMP: "ramp", HOLD: "hold", STOP: "stop"}
_ACTION_MODE = {"log": NORMAL, "ramp": RAMP, "hold": HOLD, "stop": STOP}


class SafetySupervisor:
    """Checks every reading and every command, and applies the defined safe behaviours.

    Args:
        spec: The device: tau_min, tau_max, the sensor's range, the encoder resolution and the
            workspace (hull of the effective anchors) come from it.
        dt: Control period [s].
        workspace_margin: Distance inside the anchors' hull below which the platform counts as
            having left the workspace [m].
        workspace_box: Optional ``(lower, upper)`` corners of an axis-aligned box the platform
            must stay in, base frame [m]; checked in addition to the hull.
        saturation_fraction: Fraction of ``sensor.range`` at which a reading counts as saturated.
        stale_steps: Steps with a bit-identical force reading that make it stale; ``None``
            disables the check (for a noiseless simulated sensor).
        max_cable_speed: Fastest plausible cable speed [m/s] (a hand rarely exceeds 2 m/s).
        jump_margin: Extra length change allowed per step [m]; default 10 encoder counts.

    Cables in event details are numbered from 0, like ``Device.read_cable_lengths()``.
        slack_residual: FK RMS residual above which a cable counts as slack [m]. ``None``: 1 mm
            plus half the stretch of the longest start cable at the maximum tension
            (``0.5 * max_stretch * max(initial_lengths)``, 4.8 mm on the paper device), because
            elastic stretch under load alone gives the rigid-cable FK a residual of up to a few
            mm (1.9 mm measured at 60 N in the demo); a detached cable, winding in at about
            33 m/s^2 under tau_min, exceeds it within about 35 ms.
        slack_steps: Consecutive steps of excess residual that make a slack cable.
        saturation_timeout: Time a torque may stay saturated before ramping down [s].
        overrun_limit: Consecutive overruns that stop the loop.
        ramp_time: Duration of the ramps of the ``ramp`` and ``stop`` behaviours [s].
        max_events_per_kind: Most events logged per kind in a run (later ones are counted).
        follow_speed: Desired wind-in speed above which an unchanged length reading counts
            toward ``encoder_frozen`` [m/s] (2.6 counts a period at 1 kHz on the paper device).
        follow_steps: Such periods (not necessarily consecutive, reset by any change of the
            reading) that make the encoder frozen. In the box-and-sphere demo a live encoder
            reaches at most 3.
        follow_distance: Or: the desired motion summed over those periods that makes it
            frozen [m] (fast motions are caught in a period or two); default 100 encoder
            counts (a live encoder reaches at most 34 counts in the demo, lumped or rigid).
            The stop ramp of an ``encoder_frozen`` starts from the torques sent before the
            reading froze (later ones were computed from the frozen length).
        momentum_check: Run the ``force_imbalance`` check (:class:`MomentumObserver`) in the
            normal and ramp modes. It needs every period's readings, so the fused
            simulation path is off while it is on; ``run_session`` turns it on for a device
            that is not simulated (:meth:`enable_momentum_check`).
        momentum_limit: Unexplained force, averaged over the window, that makes a
            ``force_imbalance`` [N] (a motor off its command by this much tension).
        momentum_window: The observer's averaging window [s].
        momentum_smoothing: The moving average of the observer's momentum [s] (the cable
            modes and slack moments, where the encoders' momentum differs from the
            platform's, average out).

    Attributes:
        mode: Current behaviour (0 normal, 1 ramp, 2 hold, 3 stop).
        finished: True once a stop ramp has reached zero torque: the loop must end.
        events: Every event logged, in order.
        counts: Number of onsets of each kind of event, logged or not.
        stop_reason: Name of the event that triggered the stop, or ``None``.
        event_sink: Called with each event dict as it is logged (the loop sets it to the log).
    """

    def __init__(
        self,
        spec: DeviceSpec,
        *,
        dt: float = 1e-3,
        workspace_margin: float = 0.02,
        workspace_box: tuple[ArrayLike, ArrayLike] | None = None,
        saturation_fraction: float = 0.98,
        stale_steps: int | None = 50,
        max_cable_speed: float = 3.0,
        jump_margin: float | None = None,
        slack_residual: float | None = None,
        slack_steps: int = 3,
        saturation_timeout: float = 0.5,
        overrun_limit: int = 10,
        ramp_time: float = 0.2,
        max_events_per_kind: int = 100,
        dropout_recovery: float | None = 0.1,
        follow_speed: float = 0.02,
        follow_steps: int = 8,
        follow_distance: float | None = None,
        momentum_check: bool = False,
        momentum_limit: float = 3.0,
        momentum_window: float = 0.1,
        momentum_smoothing: float = 0.04,
    ) -> None:
        _check_positive("dt", dt)
        _check_non_negative("workspace_margin", workspace_margin)
        if not (isinstance(saturation_fraction, int | float) and 0 < saturation_fraction <= 1):
            raise ConfigurationError(
                "saturation_fraction", saturation_fraction, "a number in (0, 1]"
            )
        if stale_steps is not None:
            _check_count("stale_steps", stale_steps)
        _check_positive("max_cable_speed", max_cable_speed)
        if jump_margin is None:
            jump_margin = 10.0 * spec.reel.length_per_count
        _check_non_negative("jump_margin", jump_margin)
        if slack_residual is None:
            longest = (
                float(np.max(spec.initial_lengths)) if spec.initial_lengths is not None
                else float(np.max(np.linalg.norm(spec.mechanism.effective_anchors
                                                 - spec.mechanism.center, axis=1)))
            )
            slack_residual = 1e-3 + 0.5 * spec.cable.max_stretch * longest
        _check_positive("slack_residual", slack_residual)
        _check_count("slack_steps", slack_steps)
        _check_positive("saturation_timeout", saturation_timeout)
        _check_count("overrun_limit", overrun_limit)
        _check_positive("ramp_time", ramp_time)
        _check_count("max_events_per_kind", max_events_per_kind)
        if dropout_recovery is not None:
            _check_positive("dropout_recovery", dropout_recovery)
        #: Steps of good readings that end a hold caused by a sensor dropout, or ``None``.
        self.recovery_steps = (
            None if dropout_recovery is None else max(1, round(dropout_recovery / dt))
        )
        _check_positive("follow_speed", follow_speed)
        _check_count("follow_steps", follow_steps)
        self.follow_speed = float(follow_speed)
        self.follow_steps = int(follow_steps)
        if follow_distance is None:
            follow_distance = 100.0 * spec.reel.length_per_count
        _check_positive("follow_distance", follow_distance)
        self.follow_distance = float(follow_distance) / float(dt)  # in (m/s) x periods
        self._follow = _follow_function(spec.n_cables)

        self.spec = spec
        self.n_cables = spec.n_cables
        self.dt = float(dt)
        self.tau_min = float(spec.min_torque)
        self.tau_max = float(spec.actuator.max_torque)
        self.force_limit = float(saturation_fraction * spec.sensor.range)
        self.stale_steps = stale_steps
        self.max_cable_speed = float(max_cable_speed)
        self.jump = float(max_cable_speed * dt + jump_margin)
        self.slack_residual = float(slack_residual)
        self.slack_steps = int(slack_steps)
        self.saturation_steps = max(1, round(saturation_timeout / dt))
        self.overrun_limit = int(overrun_limit)
        self.ramp_steps = max(1, round(ramp_time / dt))
        self.max_events_per_kind = int(max_events_per_kind)
        self.workspace_margin = float(workspace_margin)
        # Inside the hull shrunk by the margin iff n.p + d + margin <= 0 on every facet.
        self._facets = [
            (a, b, c, d + self.workspace_margin)
            for a, b, c, d in _hull_facets(spec.mechanism.effective_anchors)
        ]
        self._box = None if workspace_box is None else _box(workspace_box)
        self._outside = _outside_function(self._facets, self._box)
        self._inputs_ok, self._command_ok = _fast_path_functions(
            self.n_cables, self._facets, self._box
        )
        self.event_sink: Callable[[dict[str, Any]], None] | None = None
        _check_positive("momentum_limit", momentum_limit)
        _check_positive("momentum_window", momentum_window)
        _check_positive("momentum_smoothing", momentum_smoothing)
        self.momentum_limit = float(momentum_limit)
        self.momentum_window = float(momentum_window)
        self.momentum_smoothing = float(momentum_smoothing)
        #: The force_imbalance check's observer, or ``None`` while the check is off.
        self.observer: MomentumObserver | None = None
        #: Called once when ``force_imbalance`` stops the loop: the device's quick stop of
        #: every drive (a stuck motor would keep pulling through a ramp), or ``None``.
        self.device_quick_stop: Callable[[], None] | None = None
        if not isinstance(momentum_check, bool):
            raise ConfigurationError("momentum_check", momentum_check, "true or false")
        if momentum_check:
            self.observer = MomentumObserver(spec, dt=dt, window=momentum_window,
                                             smoothing=momentum_smoothing)
        #: The device's ``fault()`` (a hardware device's latched sensor or drive fault text),
        #: asked whenever a reading is not finite; ``None``: not asked.
        self.device_fault: Callable[[], str | None] | None = None
        self.reset()

    # ------------------------------------------------------------------ state
    def reset(self) -> None:
        """Re-arm: back to normal, counters and the event list cleared."""
        self.mode = NORMAL
        self.finished = False
        self.stop_reason: str | None = None
        self.events: list[dict[str, Any]] = []
        self.counts: dict[str, int] = {}
        self._hold = (self.tau_min,) * self.n_cables
        self._zero = (0.0,) * self.n_cables
        self._last_torques: tuple[float, ...] = self._hold
        self._ramp_from: tuple[float, ...] = self._hold
        self._ramp_to: tuple[float, ...] = self._hold
        self._ramp_k = 0
        self._last_lengths: Sequence[float] | None = None
        self._last_force: tuple[float, float, float] | None = None
        self._same_force = 0
        self._slack_count = 0
        self._saturated = 0
        self._overruns = 0
        self._active: set[str] = set()
        self._since_hold: set[str] = set()  # non-logged faults since the mode was last normal
        self._good_steps = 0
        self._t = 0.0
        self._step = 0
        self._desired: Sequence[float] | None = None
        self._follow_counts = [0] * self.n_cables
        self._follow_sums = [0.0] * self.n_cables
        self._follow_from: dict[int, tuple[float, ...]] = {}
        self._follow_started: list[int] = []
        self._obs_rates: Sequence[float] | None = None
        self._obs_force: Sequence[float] | None = None
        self._quick_stopped = False
        if getattr(self, "observer", None) is not None:
            self.observer.reset()  # type: ignore[union-attr]

    def enable_momentum_check(self, quick_stop: Callable[[], None] | None = None) -> None:
        """Turn the ``force_imbalance`` check on (see ``momentum_check``); ``quick_stop`` is
        what cuts every drive when it fires (the device's :meth:`quick_stop`)."""
        if self.observer is None:
            self.observer = MomentumObserver(self.spec, dt=self.dt, window=self.momentum_window,
                                             smoothing=self.momentum_smoothing)
        self.device_quick_stop = quick_stop

    @property
    def mode_name(self) -> str:
        """The current behaviour's name."""
        return MODE_NAMES[self.mode]

    # ------------------------------------------------------------------ per-step checks
    def check_inputs(
        self,
        t: float,
        lengths: Sequence[float],
        velocities: Sequence[float],
        force: Sequence[float],
    ) -> bool:
        """Check one step's readings; returns whether they may be given to the controller.

        Args:
            t: Device time [s].
            lengths: Encoder cable lengths [m], m floats.
            velocities: Cable rates [m/s], m floats.
            force: Sensor force on the handle, base frame [N], 3 floats.

        Returns:
            False if a reading is not finite (the controller must not see it), else True.
        """
        last = self._last_lengths
        desired = self._desired
        if self.observer is not None:
            self._obs_rates = velocities
            self._obs_force = force
        if desired is not None and last is not None and self.mode == NORMAL:
            # encoder_frozen: a length that does not change while the cable was driven; the
            # same call runs the fast path's input tests (-1: they pass, -2: they do not)
            started = self._follow_started
            i = self._follow(lengths, last, desired, self._follow_counts, self._follow_sums,
                             self.follow_speed, self.follow_steps, self.follow_distance, started,
                             velocities, force, self._last_force, self.force_limit, self.jump,
                             self.max_cable_speed)
            if started:
                for j in started:
                    self._follow_from[j] = self._last_torques
                started.clear()
            if i >= 0:
                self._t = t
                self._onset("encoder_frozen", {
                    "cable": i, "length": lengths[i], "desired_velocity": desired[i],
                    "periods": self._follow_counts[i]})
                if self.stop_reason == "encoder_frozen" and self._ramp_k == 0:
                    # ramp from the torques sent before the reading froze
                    self._ramp_from = self._follow_from.get(i, self._ramp_from)
            passed = i == -1
        else:
            passed = last is not None and self._inputs_ok(
                lengths, velocities, force, last, self._last_force, self.force_limit,
                self.jump, self.max_cable_speed,
            )
        # Fast path: no fault active and every reading well inside its limits. It does exactly
        # what the full checks below would do in that case (they are the reference).
        if passed and not self._active:
            self._t = t
            self._step += 1
            self._last_lengths = lengths
            if self.stale_steps is not None:
                self._same_force = 0
                self._last_force = force
            return True
        return self._check_inputs_full(t, lengths, velocities, force)

    def _check_inputs_full(
        self,
        t: float,
        lengths: Sequence[float],
        velocities: Sequence[float],
        force: Sequence[float],
    ) -> bool:
        self._t = t
        self._step += 1
        active = self._active
        fx, fy, fz = force
        lim = self.force_limit
        ok = True
        # A NaN fails every comparison, so one chained test covers NaN, inf and saturation.
        if not (-lim < fx < lim and -lim < fy < lim and -lim < fz < lim):
            if math.isfinite(fx) and math.isfinite(fy) and math.isfinite(fz):
                self._onset("sensor_saturated", {"force": [fx, fy, fz], "limit": lim})
            else:
                if not self._device_fault():
                    self._onset("sensor_nan", {"force": [fx, fy, fz]})
                ok = False
        else:
            if active:
                active.discard("sensor_saturated")
            if self.stale_steps is not None:
                self._check_stale(force)
        s = sum(lengths) + sum(velocities)
        if not (s - s == 0.0):  # NaN or inf in some length or rate
            if not self._device_fault():
                self._onset("sensor_nan",
                            {"lengths": list(lengths), "velocities": list(velocities)})
            return False
        if ok and active:
            active.discard("sensor_nan")
            if _RECOVERING in active:
                self._recover_step()
        last = self._last_lengths
        self._last_lengths = lengths
        if last is not None:
            # Largest per-step change, in C (map/sub/abs): the readings are finite here.
            if max(map(abs, map(_sub, lengths, last))) > self.jump:
                for i in range(self.n_cables):
                    d = lengths[i] - last[i]
                    if abs(d) > self.jump:
                        self._onset(
                            "encoder_jump", {"cable": i, "change": d, "threshold": self.jump}
                        )
                        break
        if min(velocities) < -self.max_cable_speed:
            i = min(range(self.n_cables), key=velocities.__getitem__)
            self._onset(
                "cable_slack",
                {"cable": i, "velocity": velocities[i], "reason": "reel runs away"},
            )
        return ok

    def _check_stale(self, force: Sequence[float]) -> None:
        # Only in-range, finite readings are checked: NaN and saturated ones are faults already.
        if force == self._last_force:
            self._same_force += 1
            if self._same_force >= self.stale_steps:  # type: ignore[operator]
                self._onset("sensor_stale", {"force": list(force), "steps": self._same_force})
        else:
            self._same_force = 0
            self._last_force = force
            if self._active:
                self._active.discard("sensor_stale")

    def command(self, t: float, output: Any | None) -> tuple[float, ...]:
        """The torques to send this step, given the controller's output.

        Args:
            t: Device time [s].
            output: The controller's ``ControlOutput`` for this step, or ``None`` if it was not
                stepped (non-finite readings, or it raised).

        Returns:
            Winding torques [N m], m floats, positive pulls.
        """
        # Fast path: normal mode, no fault active or counting, the platform inside the
        # workspace, no demand above tau_max and the torques in [tau_min, tau_max]: the full
        # checks below would change nothing but the last torques.
        if (
            output is not None
            and self.mode == NORMAL
            and not self._active
            and not self._slack_count
            and not self._saturated
            and self._command_ok(
                output.torques, output.torques_unsaturated, output.position,
                output.fk_residual, self.slack_residual, self.tau_min, self.tau_max,
            )
        ):
            torques = output.torques
            self._last_torques = torques
            # _tracked(output), inline (a call less per period)
            self._desired = (output.desired_cable_velocities
                             if getattr(output, "feedforward_tensions", None) else None)
            if self.observer is not None:
                self._observe(t, output, torques)
            return torques  # type: ignore[no-any-return]
        torques = self._command_full(t, output)
        if self.observer is not None:
            self._observe(t, output, torques)
        return torques

    def _observe(self, t: float, output: Any | None, torques: Sequence[float]) -> None:
        """One period of the force_imbalance check (normal and ramp modes: a hold is a
        sensor fault, whose force the check would take for a motor's)."""
        obs = self.observer
        rates, force = self._obs_rates, self._obs_force
        if output is None or rates is None or force is None or self.mode >= HOLD:
            obs.reset()  # type: ignore[union-attr]
            return
        residual = obs.update(output.position, rates, force, torques)  # type: ignore[union-attr]
        if residual > self.momentum_limit:
            self._t = t
            vec = obs.residual  # type: ignore[union-attr]
            self._onset("force_imbalance", {
                "residual": list(vec), "magnitude": residual, "limit": self.momentum_limit,
                "cable": obs.likely_cable(), "window": self.momentum_window})  # type: ignore[union-attr]
            if (self.stop_reason == "force_imbalance" and self.device_quick_stop is not None
                    and not self._quick_stopped):
                self._quick_stopped = True
                self.device_quick_stop()

    def _command_full(self, t: float, output: Any | None) -> tuple[float, ...]:
        active = self._active
        self._desired = (_tracked(output)
                         if output is not None and self.mode == NORMAL else None)
        if output is not None:
            torques = output.torques
            x, y, z = output.position
            if self._outside(x, y, z):
                self._onset("workspace_exit", {"position": [x, y, z]})
            elif active:
                active.discard("workspace_exit")
            if output.fk_residual > self.slack_residual:
                self._slack_count += 1
                if self._slack_count >= self.slack_steps:
                    self._onset(
                        "cable_slack",
                        {"fk_residual": output.fk_residual, "threshold": self.slack_residual},
                    )
            elif self._slack_count:
                self._slack_count = 0
            if max(output.torques_unsaturated) > self.tau_max:
                self._saturated += 1
                if self._saturated == 1:
                    self._onset("torque_saturation", {"torques": list(output.torques_unsaturated)})
                elif self._saturated == self.saturation_steps:
                    self._onset(
                        "torque_saturation_sustained",
                        {"seconds": self._saturated * self.dt},
                    )
            elif self._saturated:
                self._saturated = 0
                active.discard("torque_saturation")
                active.discard("torque_saturation_sustained")
            s = sum(torques)
            if not (s - s == 0.0):
                self._onset("controller_error", {"torques": list(torques)})
        mode = self.mode
        if mode == NORMAL:
            lo, hi = self.tau_min, self.tau_max
            if min(torques) < lo or max(torques) > hi:
                torques = tuple(min(max(u, lo), hi) for u in torques)
            self._last_torques = torques
            return torques
        if mode == HOLD:
            return self._hold
        # ramp or stop: linear from the torques at onset to the target.
        k = self._ramp_k = self._ramp_k + 1
        n = self.ramp_steps
        if k >= n:
            if mode == STOP:
                self.finished = True
            return self._ramp_to
        f = k / n
        return tuple(a + (b - a) * f for a, b in zip(self._ramp_from, self._ramp_to, strict=True))

    def controller_failed(self, t: float, error: BaseException) -> None:
        """Report that the controller raised this step (triggers ``controller_error``)."""
        self._t = t
        self._onset("controller_error", {"error": f"{type(error).__name__}: {error}"})

    def on_overrun(self, t: float, lateness: float) -> None:
        """Report a real-time overrun: the period's work ended ``lateness`` after its deadline."""
        self._t = t
        self._overruns += 1
        self._active.discard("loop_overrun")
        self._onset("loop_overrun", {"late_by": lateness})
        if self._overruns >= self.overrun_limit:
            self._onset("loop_overrun_sustained", {"consecutive": self._overruns})

    def on_period_ok(self) -> None:
        """Report a real-time period that met its deadline (resets the overrun streak)."""
        self._overruns = 0

    def request_stop(self, t: float, reason: str = "operator_stop") -> None:
        """Ask for a stop: ramp the torques to zero, then end the loop."""
        self._t = t
        self._onset(reason if reason in FAULTS else "operator_stop", {"reason": reason})

    # ------------------------------------------------------------------ fast path in bulk
    @property
    def fast_path_ready(self) -> bool:
        """Whether the next step's checks may take the fast path of :meth:`check_inputs` and
        :meth:`command` (normal mode, nothing active or counting, a previous step seen)."""
        return (
            self.mode == NORMAL and not self._active and not self._slack_count
            and not self._saturated and self._last_lengths is not None and not self.finished
            and self.observer is None
        )

    def fast_path_parameters(self) -> dict[str, Any]:
        """The constants of the fast-path tests, for a compiled loop that applies them itself
        (the fused simulation): ``force_limit`` [N], ``jump`` [m], ``max_cable_speed`` [m/s],
        ``slack_residual`` [m], ``tau_min``, ``tau_max`` [N m], ``stale`` (whether the force
        must differ from the last), ``follow_speed`` [m/s] and ``last_desired`` (the last
        period's desired cable velocities [m/s], or ``None``) of the ``encoder_frozen`` check,
        with its count's state and limits: ``follow_counts`` (periods counted per cable),
        ``follow_sums`` (their summed wind-in demand per cable [m/s]), ``follow_steps`` and
        ``follow_distance`` [m/s x periods] (a compiled loop keeps the count itself, exactly as
        :meth:`check_inputs` does, and leaves to it a period in which the count would fire),
        ``last_torques`` [N m] (the torques a count starting now ramps the stop from),
        ``facets`` (rows a, b, c, d: inside iff
        a x + b y + c z + d <= 0, evaluated in that order), ``box`` (lower and upper corners
        [m], or ``None``), ``last_lengths`` [m] and ``last_force`` [N] (``None`` if unset)."""
        return {
            "force_limit": self.force_limit, "jump": self.jump,
            "max_cable_speed": self.max_cable_speed, "slack_residual": self.slack_residual,
            "tau_min": self.tau_min, "tau_max": self.tau_max,
            "stale": self.stale_steps is not None, "facets": [tuple(f) for f in self._facets],
            "box": self._box, "last_lengths": self._last_lengths, "last_force": self._last_force,
            "follow_speed": self.follow_speed, "last_desired": self._desired,
            "follow_counts": list(self._follow_counts), "follow_sums": list(self._follow_sums),
            "follow_steps": self.follow_steps, "follow_distance": self.follow_distance,
            "last_torques": self._last_torques,
        }

    def record_fast_steps(
        self,
        n: int,
        t: float,
        lengths: Sequence[float],
        force: tuple[float, float, float],
        torques: tuple[float, ...],
        desired: Sequence[float] | None = None,
        follow: tuple[Sequence[int], Sequence[float], dict[int, tuple[float, ...]]]
        | None = None,
    ) -> None:
        """Account for ``n`` steps that another loop checked with exactly the fast-path tests
        and that all passed, the last at time ``t`` [s] with these readings and torques: the
        state is what ``n`` calls of :meth:`check_inputs` and :meth:`command` would leave.

        ``follow``: the ``encoder_frozen`` count after those steps, as that loop kept it
        (counts per cable, sums per cable [m/s], and for each cable whose count started in
        them the torques sent the step before [N m]); ``None``: unchanged."""
        if n <= 0:
            return
        if follow is not None:
            counts, sums, started = follow
            self._follow_counts[:] = [int(c) for c in counts]
            self._follow_sums[:] = [float(v) for v in sums]
            self._follow_from.update(started)
        self._t = t
        self._step += n
        self._last_lengths = lengths
        if self.stale_steps is not None:
            self._same_force = 0
            self._last_force = force
        self._last_torques = torques
        self._desired = desired  # the last step's, which the encoder_frozen check compares with

    # ------------------------------------------------------------------ internals
    def _recover_step(self) -> None:
        """One more step of good readings after a dropout; back to normal after enough."""
        if self.mode != HOLD or self._since_hold != {"sensor_nan"}:
            self._active.discard(_RECOVERING)  # another fault: the hold latches
            return
        self._good_steps += 1
        if self._good_steps >= (self.recovery_steps or 0):
            self._active.discard(_RECOVERING)
            self.mode = NORMAL
            self._since_hold = set()
            event = {"t": self._t, "step": self._step - 1, "name": "sensor_recovered",
                     "action": "normal", "escalated": False, "mode": MODE_NAMES[NORMAL],
                     "detail": {"good_seconds": self._good_steps * self.dt}}
            self.events.append(event)
            if self.event_sink is not None:
                self.event_sink(event)

    def _device_fault(self) -> bool:
        """Ask the device for its fault (non-finite readings only); log it as ``drive_fault``
        or ``sensor_fault`` by the part it names. Returns whether the device named one."""
        ask = self.device_fault
        text = ask() if ask is not None else None
        if not text:
            return False
        if text.startswith("sensor"):
            name = "sensor_fault"
        elif _NOT_FOLLOWED in text:
            name = "torque_not_followed"
        else:
            name = "drive_fault"
        self._onset(name, {"fault": text})
        return True

    def _onset(self, name: str, detail: dict[str, Any]) -> None:
        if name == "sensor_nan" and self.recovery_steps is not None:
            self._good_steps = 0  # a new bad reading restarts the recovery time
            if self.mode <= HOLD:
                self._active.add(_RECOVERING)
        if name in self._active:
            return
        self._active.add(name)
        if FAULTS[name].action != "log":
            self._since_hold.add(name)  # every fault that changed the mode since normal
        count = self.counts.get(name, 0) + 1
        self.counts[name] = count
        action = FAULTS[name].action
        mode = _ACTION_MODE[action]
        escalated = mode > self.mode
        if escalated:
            self._enter(mode, name)
        if count <= self.max_events_per_kind:
            event = {
                "t": self._t,
                "step": self._step - 1,
                "name": name,
                "action": action,
                "escalated": escalated,
                "mode": MODE_NAMES[self.mode],
                "detail": detail,
            }
            self.events.append(event)
            if self.event_sink is not None:
                self.event_sink(event)

    def _enter(self, mode: int, reason: str) -> None:
        self.mode = mode
        self._ramp_k = 0
        self._ramp_from = self._last_torques
        if mode == STOP:
            self._ramp_to = self._zero
            self.stop_reason = reason
        else:
            self._ramp_to = self._hold


class MomentumObserver:
    """The translational momentum of the platform and the reels against the forces the
    commands, the sensor and the weight explain: what a motor that does not produce its
    commanded torque shows, whatever the cable tensions are.

    The platform P (mass m_p, without the handle above the sensor) obeys
    ``m_p p_ddot = -sum_i t_i u_i + (m_p + m_h) g + f_s`` (``u_i`` the unit vector from the
    effective anchor i to P, ``f_s`` the sensor force, which already excludes the handle's
    inertia, ``m_h`` the handle mass, ``g`` = (0, 0, -9.81) m/s^2) and each reel
    ``(I / r^2) rho_ddot_i = t_i - (tau_i + b rho_dot_i / r + tau_c sign(rho_dot_i)) / r``
    (``rho_dot`` positive pays out, ``tau`` positive winds in). The tensions cancel in the sum
    ``P = m_p p_dot + sum_i u_i (I / r^2) rho_dot_i`` (elastic cables included), so

        dP/dt = -sum_i u_i (tau_i + b rho_dot_i / r + tau_c sign(rho_dot_i)) / r
                + (m_p + m_h) g + f_s.

    The residual is the change of P over the window minus the integral of the right-hand
    side, over the window length [N]: zero for motors that produce their torques (up to the
    slow turning of the u_i and the sensor's lag), and ``-u_j (tau_j - tau_cmd_j) / r`` for a
    motor j off its command. Integrating (no acceleration is formed) averages the encoders'
    quantisation out. Coulomb friction counts when a cable moves faster than one encoder count
    a period. Frames: base frame; p from the controller's forward kinematics.

    Args:
        spec: The device (anchors, platform and handle masses, reel radius, inertia, friction).
        dt: Control period [s].
        window: Averaging window [s].
        smoothing: Moving average of the momentum before the difference over the window [s].
    """

    def __init__(self, spec: DeviceSpec, *, dt: float, window: float = 0.1,
                 smoothing: float = 0.04) -> None:
        self.m = spec.n_cables
        self.dt = float(dt)
        self.anchors = [tuple(float(v) for v in a) for a in spec.mechanism.effective_anchors]
        r = float(spec.reel.radius)
        self._mp = float(spec.platform.mass)
        self._ci = float(spec.reel.rotor_inertia) / (r * r)  # reflected mass [kg]
        self._inv_r = 1.0 / r
        self._b = float(spec.reel.viscous_friction) / r  # [N m s / m]
        self._tc = float(spec.reel.coulomb_friction)
        self._gz = -9.81 * (self._mp + float(spec.sensor.handle_mass))
        self._still = float(spec.reel.length_per_count) / self.dt  # [m/s]
        self._kernel = _momentum_function(self.anchors, self._ci, self._inv_r, self._b,
                                          self._tc, self._still, self._gz)
        self.n = max(1, round(window / self.dt))
        self.smooth = max(1, round(smoothing / self.dt))
        self.reset()

    def reset(self) -> None:
        """Forget the history (a new window fills from the next update)."""
        self._ring: list[tuple[float, float, float]] = []
        self._k = 0
        self._p: Sequence[float] | None = None
        self._c = [0.0, 0.0, 0.0]  # integral of the explained force [N s]
        self._f: tuple[float, float, float] | None = None  # last period's explained force
        self._recent: list[tuple[float, float, float]] = []  # the last `smooth` q
        self._j = 0
        self._sum = [0.0, 0.0, 0.0]
        self.residual = (0.0, 0.0, 0.0)
        self.magnitude = 0.0

    def update(self, position: Sequence[float], rates: Sequence[float],
               force: Sequence[float], torques: Sequence[float]) -> float:
        """Take one period: FK position [m], cable rates [m/s], sensor force [N] (base frame)
        and the torques sent this period [N m]; returns the residual's magnitude [N] (0 until
        the window is full)."""
        px, py, pz = position
        rx, ry, rz, fx, fy, fz = self._kernel(px, py, pz, rates, force, torques)
        last_p = self._p
        self._p = position
        if last_p is not None and self._f is not None:
            f = self._f
            c = self._c
            dt = self.dt
            c[0] += f[0] * dt
            c[1] += f[1] * dt
            c[2] += f[2] * dt
            s = self._mp / dt
            self._push(((px - last_p[0]) * s + rx - c[0], (py - last_p[1]) * s + ry - c[1],
                        (pz - last_p[2]) * s + rz - c[2]))
        self._f = (fx, fy, fz)  # the force explained over the coming period
        return self.magnitude

    def _push(self, q: tuple[float, float, float]) -> None:
        """Smooth q, append it to the window, update the residual once the window is full."""
        # moving average of q over `smooth` periods: the cable modes (the encoders see the
        # reels, not the platform, so the FK momentum oscillates against the reels') cancel
        recent, sm = self._recent, self._sum
        if len(recent) < self.smooth:
            recent.append(q)
            sm[0] += q[0]
            sm[1] += q[1]
            sm[2] += q[2]
            if len(recent) < self.smooth:
                return
        else:
            old_q = recent[self._j]
            recent[self._j] = q
            self._j = (self._j + 1) % self.smooth
            sm[0] += q[0] - old_q[0]
            sm[1] += q[1] - old_q[1]
            sm[2] += q[2] - old_q[2]
        inv_s = 1.0 / self.smooth
        q = (sm[0] * inv_s, sm[1] * inv_s, sm[2] * inv_s)
        ring = self._ring
        n = self.n
        if len(ring) <= n:
            ring.append(q)
        else:
            ring[self._k] = q
        self._k = (self._k + 1) % (n + 1)
        if len(ring) == n + 1:
            old = ring[self._k]  # the entry n periods back
            s = 1.0 / (n * self.dt)
            rx, ry, rz = (q[0] - old[0]) * s, (q[1] - old[1]) * s, (q[2] - old[2]) * s
            self.residual = (rx, ry, rz)
            self.magnitude = math.sqrt(rx * rx + ry * ry + rz * rz)

    def likely_cable(self) -> int:
        """The cable whose direction the residual is most along (a motor j off its command
        leaves ``u_j`` times its tension error), or -1 before any residual."""
        rx, ry, rz = self.residual
        if self._p is None or not (rx or ry or rz):
            return -1
        px, py, pz = self._p
        dots = []
        for ax, ay, az in self.anchors:
            dx, dy, dz = px - ax, py - ay, pz - az
            dots.append(abs(dx * rx + dy * ry + dz * rz) / math.sqrt(dx * dx + dy * dy + dz * dz))
        return max(range(len(dots)), key=dots.__getitem__)


def _momentum_function(anchors: Sequence[tuple[float, float, float]], ci: float, inv_r: float,
                       b: float, tc: float, still: float, gz: float) -> Callable[..., tuple]:
    """Compile ``kernel(px, py, pz, V, F, T)`` for the anchors: with ``u_i`` the unit vector
    from anchor i to p, the reels' momentum ``sum_i u_i ci V_i`` [N s] and the explained force
    ``F + (0, 0, gz) - sum_i u_i (T_i + b V_i +- tc) inv_r`` [N] (Coulomb friction when
    ``|V_i| > still``), as six floats. Unrolled with literal constants (generated code: a few
    times cheaper than the loop)."""
    m = len(anchors)
    lines = ["def kernel(px, py, pz, V, F, T):", "    try:",
             f"        {', '.join(f'v{i}' for i in range(m))}, = V",
             f"        {', '.join(f't{i}' for i in range(m))}, = T",
             "        fx, fy, fz = F",
             "    except (TypeError, ValueError):",
             "        nan = float('nan')",
             "        return nan, nan, nan, nan, nan, nan",
             "    rx = ry = rz = 0.0", f"    fz += {gz!r}"]
    for i, (ax, ay, az) in enumerate(anchors):
        lines += [
            f"    dx, dy, dz = px - {ax!r}, py - {ay!r}, pz - {az!r}",
            "    inv = 1.0 / sqrt(dx * dx + dy * dy + dz * dz)",
            "    ux, uy, uz = dx * inv, dy * inv, dz * inv",
            f"    w = {ci!r} * v{i}",
            "    rx += ux * w", "    ry += uy * w", "    rz += uz * w",
            f"    k = t{i} + {b!r} * v{i}",
            f"    if v{i} > {still!r}:", f"        k += {tc!r}",
            f"    elif v{i} < {-still!r}:", f"        k -= {tc!r}",
            f"    k *= {inv_r!r}",
            "    fx -= ux * k", "    fy -= uy * k", "    fz -= uz * k"]
    lines.append("    return rx, ry, rz, fx, fy, fz")
    namespace: dict[str, Any] = {"sqrt": math.sqrt}
    exec(compile("\n".join(lines) + "\n", "<cablehaptics.runtime.safety.momentum>", "exec"),
         namespace)
    return namespace["kernel"]  # type: ignore[no-any-return]


def _fast_path_functions(
    m: int,
    facets: Sequence[tuple[float, float, float, float]],
    box: tuple[float, ...] | None,
) -> tuple[Callable[..., bool], Callable[..., bool]]:
    """Compile the supervisor's fast-path tests for m cables: plain float compares, unrolled.

    ``inputs_ok(L, V, F, last_L, last_F, f_lim, jump, v_max)`` is True iff every force
    component is in (-f_lim, f_lim), the force differs from ``last_F``, every length changed by
    at most ``jump`` since ``last_L`` and every rate is in [-v_max, inf). ``command_ok(T, U, p,
    residual, residual_max, tau_min, tau_max)`` is True iff ``residual <= residual_max``, every
    demand U is <= tau_max, every torque T is in [tau_min, tau_max] and p is inside every
    shrunk facet (and the box). A NaN fails every compare, so NaN and inf readings, like a
    reading of the wrong size, make them False and send the step to the full checks. Generated
    code, a few times cheaper than the full checks (``cablehaptics bench``'s loop overhead).
    """
    idx = range(m)
    ls = ", ".join(f"l{i}" for i in idx)
    ps = ", ".join(f"q{i}" for i in idx)
    vs = ", ".join(f"v{i}" for i in idx)
    jumps = " and ".join(f"-jump <= l{i} - q{i} <= jump" for i in idx)
    rates = " and ".join(f"-v_max <= v{i} < _INF" for i in idx)
    src_in = (
        "def inputs_ok(L, V, F, last_L, last_F, f_lim, jump, v_max):\n"
        "    try:\n"
        f"        {ls}, = L\n        {ps}, = last_L\n        {vs}, = V\n"
        "        fx, fy, fz = F\n"
        "    except (TypeError, ValueError):\n"
        "        return False\n"
        "    return (-f_lim < fx < f_lim and -f_lim < fy < f_lim and -f_lim < fz < f_lim\n"
        f"            and F != last_F and {jumps}\n            and {rates})\n"
    )
    ts = ", ".join(f"t{i}" for i in idx)
    us = ", ".join(f"u{i}" for i in idx)
    demands = " and ".join(f"u{i} <= tau_max" for i in idx)
    torques = " and ".join(f"tau_min <= t{i} <= tau_max" for i in idx)
    inside = [f"{a!r} * x + {b!r} * y + {c!r} * z + {d!r} <= 0.0" for a, b, c, d in facets]
    if box is not None:
        lo, hi = box[:3], box[3:]
        inside.append(
            f"{lo[0]!r} <= x <= {hi[0]!r} and {lo[1]!r} <= y <= {hi[1]!r} "
            f"and {lo[2]!r} <= z <= {hi[2]!r}"
        )
    src_cmd = (
        "def command_ok(T, U, p, residual, residual_max, tau_min, tau_max):\n"
        "    try:\n"
        f"        {ts}, = T\n        {us}, = U\n        x, y, z = p\n"
        "    except (TypeError, ValueError):\n"
        "        return False\n"
        f"    return (residual <= residual_max and {demands}\n            and {torques}\n"
        f"            and {' and '.join(inside)})\n"
    )
    namespace: dict[str, Any] = {"_INF": math.inf}
    exec(compile(src_in, "<cablehaptics.runtime.safety.inputs_ok>", "exec"), namespace)
    exec(compile(src_cmd, "<cablehaptics.runtime.safety.command_ok>", "exec"), namespace)
    return namespace["inputs_ok"], namespace["command_ok"]


def _tracked(output: Any) -> Sequence[float] | None:
    """The desired cable velocities the ``encoder_frozen`` check compares the encoders with, or
    ``None``: only a controller with the force feed-forward (``feedforward_tensions`` filled)
    tracks them closely. The paper's law lets a reel stand still under its friction for
    seconds while it asks for motion (2 s in the box-and-sphere demo), so without the
    feed-forward the check is off and a frozen encoder is left to the slack check."""
    if getattr(output, "feedforward_tensions", None):
        return output.desired_cable_velocities  # type: ignore[no-any-return]
    return None


def _follow_function(m: int) -> Callable[..., int]:
    """Compile ``follow(L, P, D, counts, sums, v_min, n, dist, started, V, F, last_F, f_lim,
    jump, v_max)`` for m cables: the ``encoder_frozen`` count, then the input tests of
    ``inputs_ok`` (:func:`_fast_path_functions`) in the same call (the lengths unpacked once).

    The count, per cable: a length ``L[i]`` equal to the previous ``P[i]`` while
    ``D[i] < -v_min`` (winding in) adds one to ``counts[i]`` and ``|D[i]|`` to ``sums[i]`` (and
    appends i to ``started`` on the first), a changed length resets both. Returns the first
    cable whose count reached n or sum reached dist; else -1 if ``inputs_ok(L, V, F, P, last_F,
    f_lim, jump, v_max)`` holds, else -2 (also for readings that do not unpack: lengths or
    demands that do not, and nothing is counted). Unrolled, as generated code."""
    lines = ["def follow(L, P, D, c, s, v_min, n, dist, started, V, F, last_F, f_lim, jump, "
             "v_max):", "    try:",
             f"        {', '.join(f'l{i}' for i in range(m))}, = L",
             f"        {', '.join(f'p{i}' for i in range(m))}, = P",
             f"        {', '.join(f'd{i}' for i in range(m))}, = D",
             "    except (TypeError, ValueError):", "        return -2", "    hit = -1"]
    for i in range(m):
        lines += [f"    if l{i} != p{i}:", f"        if c[{i}]:",
                  f"            c[{i}] = 0", f"            s[{i}] = 0.0",
                  f"    elif d{i} < -v_min:",
                  f"        if not c[{i}]:", f"            started.append({i})",
                  f"        c[{i}] += 1", f"        s[{i}] -= d{i}",
                  f"        if (c[{i}] >= n or s[{i}] >= dist) and hit < 0:",
                  f"            hit = {i}"]
    jumps = " and ".join(f"-jump <= l{i} - p{i} <= jump" for i in range(m))
    rates = " and ".join(f"-v_max <= v{i} < _INF" for i in range(m))
    lines += ["    if hit >= 0:", "        return hit", "    try:",
              f"        {', '.join(f'v{i}' for i in range(m))}, = V",
              "        fx, fy, fz = F",
              "    except (TypeError, ValueError):", "        return -2",
              "    if (-f_lim < fx < f_lim and -f_lim < fy < f_lim and -f_lim < fz < f_lim",
              f"            and F != last_F and {jumps}", f"            and {rates}):",
              "        return -1", "    return -2"]
    namespace: dict[str, Any] = {"_INF": math.inf}
    exec(compile("\n".join(lines) + "\n", "<cablehaptics.runtime.safety.follow>", "exec"),
         namespace)
    return namespace["follow"]  # type: ignore[no-any-return]


def _outside_function(
    facets: Sequence[tuple[float, float, float, float]], box: tuple[float, ...] | None
) -> Callable[[float, float, float], bool]:
    """Compile ``outside(x, y, z)``: the facet (and box) tests unrolled with literal constants.

    Generated code, so that the per-step workspace test is one expression (cheaper than a loop
    over the facets).
    """
    terms = [f"{a!r} * x + {b!r} * y + {c!r} * z + {d!r} > 0.0" for a, b, c, d in facets]
    if box is not None:
        lo, hi = box[:3], box[3:]
        terms.append(
            f"not ({lo[0]!r} <= x <= {hi[0]!r} and {lo[1]!r} <= y <= {hi[1]!r} "
            f"and {lo[2]!r} <= z <= {hi[2]!r})"
        )
    src = "def outside(x, y, z):\n    return " + " or ".join(terms) + "\n"
    namespace: dict[str, Any] = {}
    exec(compile(src, "<cablehaptics.runtime.safety.outside>", "exec"), namespace)
    return namespace["outside"]


def _hull_facets(points: ArrayLike) -> list[tuple[float, float, float, float]]:
    """Facets (nx, ny, nz, d) of the convex hull, outward unit normals: inside iff n.p + d < 0."""
    from scipy.spatial import ConvexHull

    hull = ConvexHull(np.asarray(points, dtype=float))
    eq = np.unique(np.round(hull.equations, 12), axis=0)
    return [tuple(float(v) for v in row) for row in eq]  # type: ignore[misc]


def _box(box: tuple[ArrayLike, ArrayLike]) -> tuple[float, ...]:
    try:
        lo = np.asarray(box[0], dtype=float)
        hi = np.asarray(box[1], dtype=float)
    except (TypeError, ValueError, IndexError) as exc:
        raise ConfigurationError("workspace_box", box, "(lower, upper) corners [m]") from exc
    if lo.shape != (3,) or hi.shape != (3,) or not np.all(np.isfinite(lo) & np.isfinite(hi)):
        raise ConfigurationError("workspace_box", box, "two corners of 3 finite numbers [m]")
    if not np.all(lo < hi):
        raise ConfigurationError("workspace_box", box, "lower < upper on every axis")
    return (*lo.tolist(), *hi.tolist())


def _check_positive(name: str, value: Any) -> None:
    if isinstance(value, bool) or not isinstance(value, int | float) or not value > 0:
        raise ConfigurationError(name, value, "a positive number")
    if not math.isfinite(value):
        raise ConfigurationError(name, value, "a finite positive number")


def _check_non_negative(name: str, value: Any) -> None:
    if isinstance(value, bool) or not isinstance(value, int | float) or not value >= 0:
        raise ConfigurationError(name, value, "a non-negative number")
    if not math.isfinite(value):
        raise ConfigurationError(name, value, "a finite non-negative number")


def _check_count(name: str, value: Any) -> None:
    if isinstance(value, bool) or not isinstance(value, int) or value < 1:
        raise ConfigurationError(name, value, "an integer >= 1")
