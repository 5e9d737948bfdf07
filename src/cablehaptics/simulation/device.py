"""The simulated device: a plant, encoders, a force sensor and motors behind the Device interface.

:class:`SimulatedDevice` is what the runtime drives when there is no hardware. One control period
is ``read_*`` -> ``command_torques`` -> ``advance(control_dt)``: ``advance`` integrates the plant
over the period (``substeps`` physics steps), then latches the encoders and samples the force
sensor, so every ``read_*`` within a period returns the same sample.

Fault injection (for the safety supervisor's tests): :meth:`SimulatedDevice.schedule_fault`
with the names of :mod:`cablehaptics.faults` (the supervisor's event names; the injectable ones
are :data:`FAULTS`, each with its ``injection`` and ``parameters`` there). A fault takes effect
at the first period boundary at or after its ``at_time``: reads made when ``time() >= at_time``
see it.

Sensor faults accept ``duration`` [s] (default: until the end of the run); cables are numbered
from 0, like ``read_cable_lengths()``.

Speed: with the numba plants (lumped, and rigid with the numba backend) a period is one kernel
call (:mod:`.kernels.period`): the torque clipping, the physics, the encoder counting, the sensor's
noise and saturation and the ground truth for the log all run in numba, and the Python side
packs the commands with one ``struct.pack_into`` and reads the report with one ``unpack_from``
(waypoint hands are evaluated in the kernel too). ``command_torques``
only checks the count and that the torques are finite; readings and diagnostics come from the
period's cached report.
"""

from __future__ import annotations

import functools
import math
import struct
from collections.abc import Sequence
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any

import numpy as np

from ..device.interface import Device
from ..device.spec import DeviceSpec
from ..errors import ConfigurationError, DeviceError
from ..faults import (
    CABLE_SLACK,
    ENCODER_FREEZE,
    ENCODER_JUMP,
    INJECTABLE_FAULTS,
    SENSOR_NAN,
    SENSOR_STALE,
    TORQUE_IGNORED,
)
from ..faults import FAULTS as FAULT_TABLE
from ..faults import SENSOR_FAULTS as _SENSOR_FAULTS
from .encoder import Encoders
from .encoder import buffer_size as encoder_buffer_size
from .hand import HandModel, load_hand_script, waypoint_table
from .kernels.period import IoLayout, readout
from .plants import PLANTS, RIGID_BACKENDS, RIGID_ONLY_OPTIONS, PlantOptions, plant_class
from .plants.base import KernelPlant, Plant, diagnostics_layout
from .reel import clip_torque
from .sensor import NOISE_BLOCK, ForceSensor

__all__ = ["FAULTS", "PLANTS", "RIGID_BACKENDS", "Fault", "ScheduledFault", "SimulatedDevice"]

#: The fault names a simulated device can inject (:data:`cablehaptics.faults.INJECTABLE_FAULTS`).
FAULTS = INJECTABLE_FAULTS
_NAN3 = (math.nan, math.nan, math.nan)
#: The reads :meth:`SimulatedDevice.read_sample` gives in one call.
_READS = ("time", "read_cable_lengths", "read_cable_velocities", "read_force")


@dataclass
class ScheduledFault:
    """One fault scheduled on a simulated device (its kinds: :mod:`cablehaptics.faults`).

    Attributes:
        name: One of :data:`FAULTS`.
        at_time: When it takes effect [s].
        params: Its parameters (``cable``, ``size`` [m], ``duration`` [s]).
        applied: Whether it has taken effect.
        held: The frozen reading of a ``sensor_stale`` fault [N].
    """

    name: str
    at_time: float
    params: dict[str, Any] = field(default_factory=dict)
    applied: bool = False
    held: tuple[float, float, float] | None = None

    @property
    def end_time(self) -> float:
        """When a sensor fault ends [s] (inf: never)."""
        duration = self.params.get("duration")
        return math.inf if duration is None else self.at_time + duration


class SimulatedDevice(Device):
    """A simulated cable haptic device implementing :class:`~cablehaptics.device.Device`.

    Args:
        spec: The device to simulate.
        plant: ``"lumped"`` (point mass, fast, the default) or ``"rigid"`` (6-DOF platform that
            can rotate, its attachments moving with it).
        rigid_backend: For ``plant="rigid"``: ``"numba"`` (the default, :mod:`.rigidbody`'s
            kernel, jitted when numba is installed) or ``"mujoco"`` (:mod:`.rigid`, needs the
            ``rigid`` extra).
        hand: A :class:`HandModel`, the path of a hand script TOML file, or ``None`` (no hand).
        start_position: Platform point P at t = 0, base frame [m]; ``None`` is
            ``spec.home_position()``.
        control_dt: Control period [s]; ``advance`` must be called with it.
        substeps: Physics steps per control period (10: 10 kHz physics in a 1 kHz loop).
        seed: Seed of the sensor noise.
        gravity: Whether real gravity (-z, 9.81 m/s^2) acts on the platform and handle.
        velocity_filter_hz: Extra low-pass on the encoder velocity estimate [Hz], or ``None``.
        initial_tension: Least cable tension of the start pretension [N]; ``None`` uses
            ``spec.actuator.min_tension``. Until the first command, the motors hold it.
        friction: Whether the reels' viscous and Coulomb friction act.
        cable_damping: Whether the cables' axial damping acts.
        start_velocity: Platform velocity at t = 0, base frame [m/s].
        options: A :class:`~.plants.PlantOptions` with all of these at once; the keyword
            arguments given beside it override its fields (``hand`` is always taken from the
            ``hand`` argument, bound to the start pose).
        **plant_options: The rigid plant's ``platform_inertia`` and ``start_rotation``.

    Raises:
        ConfigurationError: On an unknown plant, a bad option, or a start pose the cables cannot
            hold.
    """

    simulated = True

    def __init__(
        self,
        spec: DeviceSpec,
        *,
        plant: str = "lumped",
        rigid_backend: str = "numba",
        hand: HandModel | str | Path | None = None,
        start_position: Sequence[float] | None = None,
        control_dt: float = 1e-3,
        substeps: int = 10,
        seed: int = 0,
        gravity: bool = True,
        velocity_filter_hz: float | None = None,
        initial_tension: float | None = None,
        friction: bool = True,
        cable_damping: bool = True,
        start_velocity: Sequence[float] = (0.0, 0.0, 0.0),
        options: PlantOptions | None = None,
        **plant_options: Any,
    ) -> None:
        if plant not in PLANTS:
            raise ConfigurationError("plant", plant, f"one of {list(PLANTS)}")
        if rigid_backend not in RIGID_BACKENDS:
            raise ConfigurationError(
                "rigid_backend", rigid_backend, f"one of {list(RIGID_BACKENDS)}"
            )
        if start_position is None:
            start_position = spec.home_position()
        p0 = [float(v) for v in np.asarray(start_position, dtype=float).ravel()]
        if hand is None and options is not None:
            hand = options.hand
        if isinstance(hand, str | Path):
            hand = load_hand_script(hand)
        if hand is not None and not isinstance(hand, HandModel):
            raise ConfigurationError("hand", hand, "a HandModel, a hand script path, or None")
        bound = hand.bound(p0) if hand is not None else None
        for name in plant_options:
            if name not in RIGID_ONLY_OPTIONS or not PLANTS[plant].rigid:
                raise ConfigurationError(
                    name, plant_options[name], f"no such option for the {plant} plant"
                )
        given = {
            "control_dt": control_dt, "substeps": substeps, "gravity": gravity,
            "start_velocity": start_velocity, "initial_tension": initial_tension,
            "friction": friction, "cable_damping": cable_damping, **plant_options,
        }
        if options is not None:  # only the keywords that differ from the defaults override it
            defaults = PlantOptions()
            given = {k: v for k, v in given.items() if k in plant_options
                     or not _same(v, getattr(defaults, k))}
            opts = replace(options, hand=bound, **given)
        else:
            opts = PlantOptions(hand=bound, **given)
        if not PLANTS[plant].rigid:
            for name in RIGID_ONLY_OPTIONS:
                if getattr(opts, name) is not None:
                    raise ConfigurationError(
                        name, getattr(opts, name), "no such option for the lumped plant"
                    )
        self.options = opts
        self._plant: Plant = plant_class(plant, rigid_backend if PLANTS[plant].rigid else None)(
            spec, p0, opts
        )
        control_dt = opts.control_dt
        self.plant_name = plant
        self.rigid_backend = rigid_backend if plant == "rigid" else None
        self.hand = bound
        self.control_dt = float(control_dt)
        self._dt_tolerance = 1e-9 * self.control_dt
        plant_obj = self._plant
        m = self._m = plant_obj.n_cables
        self._spec = replace(spec, initial_lengths=np.array(plant_obj.start_lengths))
        self._kernel = isinstance(plant_obj, KernelPlant)
        plant_layout = diagnostics_layout(plant_obj.diagnostics())
        n_plant = sum(max(size, 1) for _, size in plant_layout)
        table = waypoint_table(bound) if (bound is not None and self._kernel) else None
        lay = self._layout = IoLayout(m, n_plant if self._kernel else 0, len(table or ()))
        self._io = io = lay.allocate(spec.actuator.max_torque)
        if table is not None:
            io[lay.waypoints :] = table
        self._encoders = Encoders(
            plant_obj.start_lengths,
            spec.reel.length_per_count,
            self.control_dt,
            velocity_filter_hz,
            buffer=io[lay.encoders : lay.encoders + encoder_buffer_size(m)],
        )
        self._sensor = ForceSensor(spec.sensor, seed, buffer=io[lay.sensor :])
        self._unpack_report = struct.Struct(f"{lay.report_size}d").unpack_from
        self._report_at = 8 * lay.report
        # struct.pack_into on the array's buffer: cheaper than a numpy slice assignment
        self._pack_command = struct.Struct(f"{m + 1}d").pack_into
        self._pack_command_hand = struct.Struct(f"{m + 7}d").pack_into
        self._command_at = 8 * lay.end_time
        # the hand's script in Python, when the kernel cannot evaluate it from a waypoint table
        self._hand_at = (
            bound.target_and_rate
            if (bound is not None and self._kernel and table is None)
            else None
        )
        self._max_torque = spec.actuator.max_torque
        self._commanded: tuple[float, ...] = tuple(float(t) for t in plant_obj.initial_torques)
        self._faults: list[ScheduledFault] = []
        self._pending: list[ScheduledFault] = []
        self._sensor_faults: list[ScheduledFault] = []
        self._held_lengths: dict[int, float] = {}  # encoder_freeze: cable -> frozen length
        self._held_torques: dict[int, float] = {}  # torque_ignored: cable -> stuck torque
        self._closed = False
        cls = type(self)
        self._reads_overridden = any(
            getattr(cls, name) is not getattr(SimulatedDevice, name) for name in _READS
        )
        # report slices: lengths, velocities, force reading, plant diagnostics, sensor state
        self._f = lay.force
        # the report tuple always holds the plant's values (spliced in without a kernel)
        self._d0 = lay.diagnostics
        self._d1 = lay.diagnostics + n_plant
        self._values: tuple[float, ...] | None = None
        full = (*plant_layout, ("commanded_torques", m), ("sensor_true_force", 3))
        self._diag_layout = full
        self._build_diagnostics = _dict_builder(tuple(plant_layout), self._d0)
        # diagnostics_into: the plant's values in the period array (a kernel plant's report),
        # as bytes, then the commanded torques and the rest of the report packed
        at = lay.report + self._d0
        self._plant_view = memoryview(io).cast("B")[8 * at : 8 * (at + n_plant)]
        self._plant_bytes = 8 * n_plant
        self._pack_tail = struct.Struct(f"{m + 3}d").pack_into
        self._into: memoryview | None = None
        self._into_of: Any = None
        self._pack_values = struct.Struct(
            f"{sum(max(size, 1) for _, size in full)}d").pack_into
        self._diagnostics_packed = not self._kernel or any(
            getattr(cls, name) is not getattr(SimulatedDevice, name)
            for name in ("diagnostics_values", "diagnostics")
        )
        self._sample_now()

    # ------------------------------------------------------------------ Device interface
    @property
    def n_cables(self) -> int:
        """Number of cables m."""
        return self._plant.n_cables

    @property
    def spec(self) -> DeviceSpec:
        """The simulated spec, with ``initial_lengths`` = the true lengths at the start pose."""
        return self._spec

    @property
    def plant(self) -> Plant:
        """The plant (ground truth; the control loop must not use it)."""
        return self._plant

    def read_cable_lengths(self) -> list[float]:
        """Encoder cable lengths rho_i [m]: initial lengths + paid-out length, quantised."""
        return list(self._rep[: self._m])

    def read_cable_velocities(self) -> list[float]:
        """Count-difference cable velocities rho_dot_i over the last period [m/s]."""
        return list(self._rep[self._m : self._f])

    def read_force(self) -> tuple[float, float, float]:
        """The sensor's reading of the user's force on the handle, base frame [N]."""
        reading = self._rep[self._f : self._d0]
        if self._sensor_faults:
            now = self._plant.time
            for fault in self._sensor_faults:
                if fault.at_time <= now + _EPS and now < fault.end_time - _EPS:
                    if fault.name == SENSOR_NAN:
                        return _NAN3
                    if fault.name == SENSOR_STALE:
                        return fault.held  # type: ignore[return-value]
                    lim = self._sensor.spec.range
                    return tuple(math.copysign(lim, v) for v in reading)  # type: ignore[return-value]
        return reading

    def read_sample(
        self,
    ) -> tuple[float, tuple[float, ...], tuple[float, ...], tuple[float, float, float]]:
        """This period's ``(time, lengths, velocities, force)`` in one call (what the control
        loop reads): the values of :meth:`time`, :meth:`read_cable_lengths`,
        :meth:`read_cable_velocities` and :meth:`read_force`, the lengths and rates as tuples
        (slices of the period's report); a subclass that overrides one of those four gets
        the interface's :meth:`Device.read_sample`, which calls them."""
        if self._reads_overridden:
            return Device.read_sample(self)
        r = self._rep
        m = self._m
        f = self._f
        force = self.read_force() if self._sensor_faults else r[f : self._d0]
        return self._plant.time, r[:m], r[m:f], force

    def command_torques(self, torques: Sequence[float]) -> None:
        """Command winding torques tau_i [N m] (positive pulls), held over the next period.

        The drives deliver them clipped to +-``actuator.max_torque``. A tuple (what the
        supervisor and the controller give) is kept as it is, any other sequence becomes a
        tuple of floats; either way ``diagnostics()["commanded_torques"]`` is the same numbers.

        Raises:
            DeviceError: If the number of torques is wrong or one is not a finite number.
        """
        if len(torques) != self._m:
            raise DeviceError(
                f"command_torques: got {len(torques)} torques: expected {self._m} [N m]"
            )
        try:
            commanded = torques if type(torques) is tuple else tuple(map(float, torques))
            s = float(sum(commanded))  # a TypeError for a non-number (or a complex) in a tuple
        except (TypeError, ValueError):
            raise DeviceError(
                f"command_torques: torques {list(torques)!r}: expected {self._m} numbers [N m]"
            ) from None
        if s - s != 0.0:  # a nan or inf (or an overflowing sum)
            for i, t in enumerate(commanded):
                if not math.isfinite(t):
                    raise DeviceError(
                        f"command_torques: torques[{i}] = {t!r}: expected a finite torque [N m]"
                    )
        if self._held_torques:
            commanded = tuple(self._held_torques.get(i, t) for i, t in enumerate(commanded))
        self._commanded = commanded
        self._values = None

    def advance(self, dt: float) -> None:
        """Integrate the plant over one control period dt [s] (must equal ``control_dt``).

        Raises:
            DeviceError: If dt differs from ``control_dt`` or the device is closed.
        """
        control_dt = self.control_dt
        if self._closed or type(dt) is not float or dt != control_dt:  # the exact period
            self._check_advance(dt)
        plant = self._plant
        end = (plant._steps + 1) * control_dt
        pending = self._pending
        if pending:
            self._apply_due_faults(end, cuts=False)
        sensor = self._sensor
        if sensor.remaining:  # ForceSensor.draw inline: the next reading's noise is reserved
            sensor.remaining -= 1
        else:
            sensor.draw()
        io = self._io
        if self._kernel:
            hand_at = self._hand_at
            if hand_at is not None:
                self._pack_command_hand(io, self._command_at, end, *self._commanded,
                                        *hand_at(end))
            else:
                self._pack_command(io, self._command_at, end, *self._commanded)
            plant.run_period(io)  # type: ignore[attr-defined]
            self._rep = self._unpack_report(io, self._report_at)
        else:
            limit = self._max_torque
            plant.step([clip_torque(t, limit) for t in self._commanded])
            self._readout()
            self._rep = self._unpack_report(io, self._report_at)
            self._splice_plant_values()
        if self._held_lengths:
            self._freeze_encoders()
        self._values = None
        if pending:
            self._apply_due_faults(end, cuts=True)

    def _check_advance(self, dt: Any) -> None:
        """The checks of :meth:`advance` beyond ``dt == control_dt`` (raise, or return)."""
        if self._closed:
            raise DeviceError("advance: the simulated device is closed")
        if not (isinstance(dt, int | float) and abs(dt - self.control_dt) <= self._dt_tolerance):
            raise DeviceError(
                f"advance: dt = {dt!r} s: expected the control period {self.control_dt!r} s"
            )

    def time(self) -> float:
        """Simulated time [s]."""
        return self._plant.time

    def diagnostics(self) -> dict[str, object]:
        """Ground truth for the log: ``true_position`` (3) [m], ``true_velocity`` (3) [m/s],
        ``true_acceleration`` (3) [m/s^2], ``true_cable_lengths`` (m) [m], ``tensions`` (m) [N],
        ``applied_torques`` (m) [N m], ``commanded_torques`` (m) [N m], ``hand_force`` (3) [N],
        ``reel_rates`` (m) [rad/s], ``sensor_true_force`` (3) [N] (the low-passed force before
        bias, noise and saturation), and for the rigid plant ``platform_rotation`` (9, row-major
        R), ``platform_tilt`` [rad] and ``angular_velocity`` (3, platform frame) [rad/s]. All
        vectors in the base frame unless said. Values are tuples of floats or floats; the dict
        is new at every call. :meth:`diagnostics_values` is the same data as one flat tuple."""
        return self._build_diagnostics(self._rep, self._commanded)  # type: ignore[no-any-return]

    def diagnostics_values(self) -> tuple[float, ...]:
        """The values of :meth:`diagnostics` as one flat tuple of floats, in its key order (each
        vector's components in order), laid out by :meth:`diagnostics_layout`. The cheap
        per-period form for a logger (cached until the next command or period)."""
        values = self._values
        if values is None:
            r = self._rep
            values = self._values = r[self._d0 : self._d1] + self._commanded + r[self._d1 :]
        return values

    def diagnostics_into(self, buffer: Any, offset: int) -> None:
        """Write :meth:`diagnostics_values` as native float64 into ``buffer`` at byte
        ``offset`` (the loop's log record): with a period kernel the plant's values are one
        copy of their bytes in the period array (the report holds them as the kernel wrote
        them), then the commanded torques and the sensor's true force are packed; the same
        bytes as packing :meth:`diagnostics_values` (which it does without a period kernel,
        or when a subclass overrides it).

        Raises:
            struct.error: If the buffer is too small, or an overriding ``diagnostics_values``
                does not give the values of :meth:`diagnostics_layout`.
        """
        if self._diagnostics_packed:  # no period kernel, or a subclass's own diagnostics
            self._pack_values(buffer, offset, *self.diagnostics_values())
            return
        if buffer is not self._into_of:  # a byte view of the caller's block, once per block
            self._into = memoryview(buffer).cast("B")
            self._into_of = buffer
        end = offset + self._plant_bytes
        self._into[offset:end] = self._plant_view
        self._pack_tail(buffer, end, *self._commanded, *self._rep[self._d1 :])  # sensor state

    def diagnostics_layout(self) -> tuple[tuple[str, int], ...]:
        """``(key, size)`` of each :meth:`diagnostics` signal in order (size 0: a scalar), the
        layout of :meth:`diagnostics_values`; constant over a run."""
        return self._diag_layout

    def close(self) -> None:
        """Stop the simulation with zero torque commanded; further ``advance`` calls raise."""
        self._closed = True
        self._commanded = (0.0,) * self._m

    # ------------------------------------------------------------------ the fused path
    def fused_arrays(self) -> tuple[int, np.ndarray, np.ndarray, int] | None:
        """What a compiled loop needs to run this device's periods itself
        (:mod:`cablehaptics.fused`): ``(kind, buffer, io, m)`` with kind 0 for the lumped and 1
        for the rigid body's period kernel, or ``None`` if a period is not one kernel call
        (no numba, the MuJoCo plant, a hand whose script is evaluated in Python)."""
        plant = self._plant
        if not self._kernel or self._hand_at is not None or self._closed:
            return None
        buf = getattr(plant, "_buffer", None)
        if buf is None:
            return None
        kind = 0 if self.plant_name == "lumped" else 1
        return kind, buf, self._io, self._m

    @property
    def steps(self) -> int:
        """Control periods run so far (the device time is ``steps * control_dt``)."""
        return self._plant._steps

    def fusable_periods(self, limit: int) -> int:
        """How many of the next periods (at most ``limit``) no scheduled fault touches: none
        is applied in them, no sensor fault is active in their readings, and no frozen encoder
        or ignored torque (applied in Python each period) is in force."""
        if self._held_lengths or self._held_torques:
            return 0
        n = limit
        steps = self._plant._steps
        dt = self.control_dt
        for fault in self._pending:  # applied in the period whose end reaches at_time
            j = _first_period(steps, dt, fault.at_time, end=True)
            n = min(n, j)
        for fault in self._sensor_faults:  # read from the period whose start reaches at_time
            j = _first_period(steps, dt, fault.at_time, end=False)
            if (steps + j) * dt < fault.end_time - _EPS:  # not over by then
                n = min(n, j)
        return max(n, 0)

    def noise_blocks(self, periods: int) -> tuple[np.ndarray, Any, int]:
        """The sensor noise blocks the next ``periods`` periods use, drawn now in one call (the
        same numbers the period-by-period draws give), the generator's state before (for
        :meth:`after_fused` to give back the blocks that were not used) and the readings left
        in the current block."""
        sensor = self._sensor
        need = max(0, -(-(periods - sensor.remaining) // NOISE_BLOCK))
        state = sensor._rng.bit_generator.state
        noise = sensor._rng.standard_normal(size=(need, 3 * NOISE_BLOCK))
        return noise, state, sensor.remaining

    def after_fused(
        self,
        n: int,
        commanded: Sequence[float],
        remaining: int,
        drawn: int,
        used: int,
        rng_state: Any,
    ) -> None:
        """Bring the Python side up to date after a compiled loop ran ``n`` periods on the
        arrays of :meth:`fused_arrays`: the plant's step count and time, the last commanded
        torques, the report, and the sensor's noise (``used`` of ``drawn`` blocks consumed;
        the generator is rewound to just after the used ones)."""
        sensor = self._sensor
        if used < drawn:
            sensor._rng.bit_generator.state = rng_state
            if used:
                sensor._rng.standard_normal(size=(used, 3 * NOISE_BLOCK))
        sensor.remaining = remaining
        if n <= 0:
            return
        plant = self._plant
        plant._steps += n
        plant.time = plant._steps * self.control_dt
        plant._stale = True  # type: ignore[attr-defined]
        plant._values = None  # type: ignore[attr-defined]
        self._commanded = tuple(commanded)
        self._values = None
        self._rep = self._unpack_report(self._io, self._report_at)

    # ------------------------------------------------------------------ faults
    def schedule_fault(self, name: str, at_time: float, **params: Any) -> ScheduledFault:
        """Schedule a fault (see the module docstring for names and parameters).

        Args:
            name: One of :data:`FAULTS`.
            at_time: Simulated time at which it takes effect [s].
            **params: ``cable`` (0-based index) and ``size`` [m] for ``encoder_jump``;
                ``cable`` for ``cable_slack``; optional ``duration`` [s] for sensor faults.

        Raises:
            ConfigurationError: Naming the bad name or parameter.
        """
        if name not in FAULTS:
            raise ConfigurationError("fault", name, f"one of {list(FAULTS)}")
        allowed = set(FAULT_TABLE[name].parameters)
        if not isinstance(at_time, int | float) or not math.isfinite(at_time) or at_time < 0:
            raise ConfigurationError("at_time", at_time, "a time >= 0 [s]")
        for key in params:
            if key not in allowed:
                raise ConfigurationError(
                    f"{name}.{key}", params[key], f"one of the parameters {sorted(allowed)}"
                )
        if name in (ENCODER_JUMP, CABLE_SLACK, ENCODER_FREEZE, TORQUE_IGNORED):
            cable = params.get("cable")
            m = self.n_cables
            if isinstance(cable, bool) or not isinstance(cable, int) or not 0 <= cable < m:
                raise ConfigurationError(
                    f"{name}.cable", cable, f"a cable index 0..{m - 1} (0-based)"
                )
        if name == ENCODER_JUMP:
            size = params.get("size")
            if isinstance(size, bool) or not isinstance(size, int | float) or not (
                math.isfinite(size) and size != 0.0
            ):
                raise ConfigurationError(f"{name}.size", size, "a finite, non-zero jump [m]")
        duration = params.get("duration")
        if duration is not None and (
            isinstance(duration, bool)
            or not isinstance(duration, int | float)
            or not duration > 0
        ):
            raise ConfigurationError(f"{name}.duration", duration, "a positive duration [s]")
        fault = ScheduledFault(name, float(at_time), dict(params))
        self._faults.append(fault)
        self._pending.append(fault)
        if name in _SENSOR_FAULTS:
            self._sensor_faults.append(fault)
        self._apply_due_faults(self._plant.time, cuts=True)
        self._rep = self._unpack_report(self._io, self._report_at)
        if not self._kernel:
            self._splice_plant_values()
        if self._held_lengths:
            self._freeze_encoders()
        self._values = None
        return fault

    @property
    def faults(self) -> list[ScheduledFault]:
        """Every scheduled fault, applied or pending."""
        return list(self._faults)

    def _apply_due_faults(self, now: float, *, cuts: bool) -> None:
        """Apply the pending faults due at ``now`` [s]. Within a period, all but the cable cuts
        go before the read-out (an encoder jump is seen by the period's velocity, a stale
        reading freezes the previous one), the cuts after the physics (the period's physics
        still has the cable)."""
        left = []
        for fault in self._pending:
            if fault.at_time > now + _EPS or (fault.name == CABLE_SLACK and not cuts):
                left.append(fault)
                continue
            fault.applied = True
            if fault.name == SENSOR_STALE:
                fault.held = self._rep[self._f : self._d0]
            elif fault.name == ENCODER_JUMP:
                self._encoders.jump(fault.params["cable"], fault.params["size"])
            elif fault.name == CABLE_SLACK:
                self._plant.cut_cable(fault.params["cable"])
            elif fault.name == ENCODER_FREEZE:
                self._held_lengths[fault.params["cable"]] = self._rep[fault.params["cable"]]
            elif fault.name == TORQUE_IGNORED:
                i = fault.params["cable"]
                self._held_torques[i] = self._commanded[i]
        self._pending = left

    def _freeze_encoders(self) -> None:
        """Replace the frozen encoders' readings: the held length, rate 0."""
        r = list(self._rep)
        for i, length in self._held_lengths.items():
            r[i] = length
            r[self._m + i] = 0.0
        self._rep = tuple(r)

    # ------------------------------------------------------------------ read-out
    def _readout(self) -> None:
        """Latch the encoders and read the sensor of a plant without a period kernel."""
        plant = self._plant
        sx, sy, sz = plant.sensor_state
        paid = np.array(plant.paid_out, dtype=float)
        readout(self._io, paid, 0, sx, sy, sz, self._m)

    def _sample_now(self) -> None:
        """The read-out at t = 0 (consumes the first noise sample, as every sample does)."""
        self._sensor.draw()
        if self._kernel:
            self._plant.sample_into(self._io)  # type: ignore[attr-defined]
        else:
            self._readout()
        self._rep = self._unpack_report(self._io, self._report_at)
        if not self._kernel:
            self._splice_plant_values()

    def _splice_plant_values(self) -> None:
        r = self._rep
        self._rep = r[: self._d0] + self._plant.diagnostics_values() + r[self._d0 :]


@functools.lru_cache(maxsize=64)
def _dict_builder(plant_layout: tuple[tuple[str, int], ...], start: int) -> Any:
    """A function ``build(r, c)`` of the :meth:`SimulatedDevice.diagnostics` dict from the report
    tuple ``r`` (the plant's values from ``start``, then the sensor's true force) and the
    commanded torques ``c``: one dict display of constant slices, generated once per layout
    (a pure function: the devices of a sweep share it)."""
    items = []
    i = start
    for key, size in plant_layout:
        if size == 0:
            items.append(f"{key!r}: r[{i}]")
            i += 1
        else:
            items.append(f"{key!r}: r[{i}:{i + size}]")
            i += size
    items.append("'commanded_torques': c")
    items.append(f"'sensor_true_force': r[{i}:{i + 3}]")
    src = "def build(r, c):\n    return {" + ", ".join(items) + "}\n"
    namespace: dict[str, Any] = {}
    exec(compile(src, "<cablehaptics.simulation.device.diagnostics>", "exec"), namespace)
    return namespace["build"]


def _first_period(steps: int, dt: float, at_time: float, *, end: bool) -> int:
    """The first period j >= 0 after ``steps`` whose end (``end``) or start time reaches
    ``at_time`` within the tolerance, as the device tests it."""
    shift = 1 if end else 0
    j = max(0, int((at_time - _EPS) / dt) - steps - shift - 2)
    while (steps + j + shift) * dt + _EPS < at_time:
        j += 1
    return j


#: The older name of :class:`ScheduledFault`.
Fault = ScheduledFault


def _same(a: Any, b: Any) -> bool:
    """Whether an option value equals a default (arrays compared by value)."""
    if a is None or b is None:
        return a is b
    try:
        return bool(np.array_equal(np.asarray(a, dtype=float), np.asarray(b, dtype=float)))
    except (TypeError, ValueError):
        return False


#: Time tolerance for "at or after at_time" [s].
_EPS = 1e-9
