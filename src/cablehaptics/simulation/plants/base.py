"""The plant interface shared by the lumped and the rigid plants, and the start pretension."""

from __future__ import annotations

import itertools
import math
from abc import ABC, abstractmethod
from collections.abc import Sequence
from typing import Any

import numpy as np

from ...device.spec import DeviceSpec
from ...errors import ConfigurationError, DeviceError
from ...kinematics.mechanism import Mechanism
from .._jit import HAVE_NUMBA, direct_entry
from ..cable import cable_elastic_energy
from ..hand import HandModel
from ..kernels.layout import (
    STATE_A,
    STATE_P,
    STATE_SENSOR,
    STATE_V,
    STATE_WORK,
    out_hand_force,
    out_lengths,
    out_own,
    out_paid,
    out_scratch,
)

__all__ = [
    "GRAVITY",
    "KernelPlant",
    "Plant",
    "checked_velocity",
    "diagnostics_layout",
    "start_tensions",
]

#: Real gravity of the simulated plants, acting along -z of the base frame [m/s^2].
GRAVITY = 9.81


class Plant(ABC):
    """A simulated mechanism stepped one control period at a time.

    Attributes (all floats or lists/tuples of floats, refreshed after each :meth:`step`):
        time: Simulated time [s].
        position: Platform point P, base frame [m].
        velocity: Velocity of P, base frame [m/s].
        acceleration: Acceleration of P, base frame [m/s^2].
        sensor_state: The sensor's low-passed true force f_hand - m_h a, base frame [N].
        paid_out: Cable paid out by each drum since t = 0, radius * theta_i [m].
        reel_angles: theta_i [rad]; reel_rates: theta_dot_i [rad/s].
        start_lengths: True cable lengths at t = 0 [m].
        initial_torques: The torques [N m] that hold the start pose in static equilibrium.
    """

    def __init__(
        self,
        spec: DeviceSpec,
        start_position: Sequence[float],
        hand: HandModel | None,
        control_dt: float,
        substeps: int,
        gravity: bool,
    ) -> None:
        if not (isinstance(control_dt, int | float) and math.isfinite(control_dt)) or not (
            control_dt > 0
        ):
            raise ConfigurationError("control_dt", control_dt, "a positive period [s]")
        if isinstance(substeps, bool) or not isinstance(substeps, int) or substeps < 1:
            raise ConfigurationError("substeps", substeps, "an integer >= 1")
        p = np.asarray(start_position, dtype=float)
        if p.shape != (3,) or not np.all(np.isfinite(p)):
            raise ConfigurationError(
                "start_position", np.asarray(start_position).tolist(), "3 finite numbers [m]"
            )
        self.spec = spec
        self.n_cables = spec.n_cables
        self.start_position = p
        self.hand = hand
        self.control_dt = float(control_dt)
        self.substeps = substeps
        self.dt = self.control_dt / substeps
        self.gravity = bool(gravity)
        self.time = 0.0
        self._steps = 0

    @abstractmethod
    def step(self, torques: Sequence[float]) -> None:
        """Advance one control period with the applied torques [N m] (positive winds in)."""

    @abstractmethod
    def cut_cable(self, cable: int) -> None:
        """Detach cable ``cable`` (0-based) from the platform."""

    @property
    @abstractmethod
    def tensions(self) -> list[float]:
        """Cable tensions [N] (>= 0)."""

    @property
    @abstractmethod
    def applied_torques(self) -> list[float]:
        """Motor torques applied over the last period [N m]."""

    @property
    @abstractmethod
    def hand_force(self) -> tuple[float, float, float]:
        """The hand's force on the handle, base frame [N]."""

    @abstractmethod
    def cable_lengths(self) -> list[float]:
        """True geometric cable lengths [m]."""

    def diagnostics(self) -> dict[str, object]:
        """Ground-truth signals of the plant, by name (tuples of floats, or floats)."""
        return {
            "true_position": self.position,
            "true_velocity": self.velocity,
            "true_acceleration": self.acceleration,
            "true_cable_lengths": tuple(self.cable_lengths()),
            "tensions": tuple(self.tensions),
            "applied_torques": tuple(self.applied_torques),
            "hand_force": self.hand_force,
            "reel_rates": tuple(self.reel_rates),
        }

    def diagnostics_values(self) -> tuple[float, ...]:
        """The values of :meth:`diagnostics` flattened into one tuple, in its key order."""
        out: list[float] = []
        for value in self.diagnostics().values():
            if isinstance(value, tuple | list):
                out.extend(value)
            else:
                out.append(value)  # type: ignore[arg-type]
        return tuple(out)


def diagnostics_layout(diagnostics: dict[str, object]) -> tuple[tuple[str, int], ...]:
    """``(key, size)`` of each diagnostics signal in order, size 0 for a scalar: the layout of
    the flat ``diagnostics_values()`` tuple."""
    return tuple(
        (key, len(value) if isinstance(value, tuple | list) else 0)  # type: ignore[arg-type]
        for key, value in diagnostics.items()
    )


class KernelPlant(Plant):
    """Shared Python side of the plants stepped by a numba-compatible kernel.

    A subclass keeps its state in ``self._state``, its torque and hand inputs in ``self._inputs``
    (the torques first) and the kernel's outputs in ``self._outputs`` (numpy arrays with numba,
    lists without), sets ``_period_kernel`` (its ``*_period`` kernel, see :mod:`..kernels.period`),
    ``_substep_kernel`` (its ``*_substeps`` kernel) and the layout constants ``_TH_AT``,
    ``_CABLE_STRIDE``, ``_FREE_AT`` and ``_ACTIVE_AT``, and calls :meth:`_read_state` after any
    change to its arrays. The state, truth, diagnostics and energy read-outs common to both
    kernels' layouts live here; a plant with more state extends :meth:`_diagnostics_list`,
    :meth:`diagnostics` and :meth:`_rotation_energy`. The Python lists ``_s``, ``_o`` and
    ``_applied`` are made from the arrays only when read, and the flat diagnostics tuple at most
    once per period.
    """

    _m: int
    _cables: Any
    _params: Any
    _state: Any
    _inputs: Any
    _outputs: Any
    _stale = True
    _s_list: list[float]
    _o_list: list[float]
    _a_list: list[float]
    _values: tuple[float, ...] | None = None
    _hand_mode = 0
    _hand_end: tuple[float, tuple[float, ...]] | None = None
    _period_kernel: Any

    _buffer: np.ndarray | None = None
    _packed_kernel: Any
    _entry: Any = None
    _entry_io: np.ndarray | None = None

    # where the subclass's kernel keeps things: state[_TH_AT:] holds theta (m) then theta_dot (m);
    # a cable's record is _CABLE_STRIDE floats, with L_i0 at _FREE_AT and the active flag at
    # _ACTIVE_AT. Both kernels start the state with p, p_dot, p_ddot, sensor low-pass, work.
    _TH_AT: int
    _CABLE_STRIDE: int
    _FREE_AT: int
    _ACTIVE_AT: int
    _ea: float
    total_mass: float
    gravity_force_z: float

    def _set_masses(self, hand: HandModel | None, gravity: bool) -> float:
        """Set ``physical_mass`` (platform + handle), ``total_mass`` (+ the hand) [kg] and
        ``gravity_force_z`` (real gravity on the platform and handle, base frame z) [N]; returns
        the physical (moving) mass [kg]."""
        moving = self.spec.platform.mass + self.spec.sensor.handle_mass
        self.physical_mass = moving
        self.total_mass = moving + (hand.mass if hand is not None else 0.0)
        self.gravity_force_z = -moving * GRAVITY if gravity else 0.0
        return moving

    def _pretension(
        self, mechanism: Mechanism, rho0: np.ndarray, initial_tension: float | None
    ) -> tuple[np.ndarray, np.ndarray]:
        """The start tensions [N] (least-total, >= ``initial_tension`` or the actuator's
        ``min_tension``, holding gravity at the start pose of ``mechanism``) and the free lengths
        L_i0 = rho_i EA / (EA + t_i) [m] that stretch the start lengths ``rho0`` [m] to them;
        sets ``start_lengths``."""
        spec = self.spec
        ea = spec.cable_stiffness_ea
        tmin = spec.actuator.min_tension if initial_tension is None else float(initial_tension)
        tensions = start_tensions(
            mechanism, self.start_position, (0.0, 0.0, self.gravity_force_z), tmin
        )
        free0 = rho0 * ea / (ea + tensions)
        self.start_lengths = [float(v) for v in rho0]
        return tensions, free0

    def _start_holding(self, m: int, tensions: Sequence[float], hand: HandModel | None) -> None:
        """Set the torques that hold the start ``tensions`` [N] (``initial_torques``, the drum
        torque radius (t + t^2 / (2 EA)) [N m]) as the first inputs, once the arrays are packed."""
        ea = self._ea
        radius = self.spec.reel.radius
        self._m = m
        self._hand_mode = 0 if hand is None else (1 if hand.mode == "position" else 2)
        hold = [radius * (t + (t * t) / (2.0 * ea)) for t in tensions]
        self.initial_torques = [float(v) for v in hold]
        self._start_inputs(self.initial_torques)

    def _pack_arrays(
        self,
        m: int,
        state: list[float],
        cables: list[float],
        params: list[float],
        inputs: list[float],
        outputs: list[float],
    ) -> None:
        """Set ``_state``, ``_cables``, ``_params``, ``_inputs`` and ``_outputs``. With numba they
        are views of one buffer, which starts with 8 floats: the offsets of the five arrays and
        of the buffer's end, m and the sub-step count, so the device's period is one call of
        ``_packed_kernel(buffer, io)`` (two array arguments instead of six and two integers:
        numba's dispatch costs grow with every argument). Without numba they are the lists."""
        arrays = (state, cables, params, inputs, outputs)
        if not HAVE_NUMBA:
            self._state, self._cables, self._params, self._inputs, self._outputs = arrays
            return
        bounds = [8]
        for a in arrays:
            bounds.append(bounds[-1] + len(a))
        buf = np.zeros(bounds[-1])
        buf[:8] = [*bounds, m, self.substeps]
        views = [buf[lo:hi] for lo, hi in itertools.pairwise(bounds)]
        for view, a in zip(views, arrays, strict=True):
            view[:] = a
        self._buffer = buf
        self._state, self._cables, self._params, self._inputs, self._outputs = views

    def _hand_inputs(self) -> tuple[float, ...]:
        """The hand's targets at the period's start and end, x0 v0 x1 v1 (12 floats)."""
        hand = self.hand
        t0 = self.time
        t1 = (self._steps + 1) * self.control_dt
        cached = self._hand_end
        if cached is not None and cached[0] == t0:
            start = cached[1]
        else:
            start = hand.target_and_rate(t0)  # type: ignore[union-attr]
        end = hand.target_and_rate(t1)  # type: ignore[union-attr]
        self._hand_end = (t1, end)
        return start + end

    def _start_inputs(self, torques: Sequence[float]) -> None:
        """Fill the inputs before the first period: the holding torques, and the hand's target
        at t = 0 as the end of the period before (the start of the first)."""
        m = self._m
        self._inputs[:m] = [float(t) for t in torques]
        if self.hand is not None:
            self._inputs[m + 6 : m + 12] = list(self.hand.target_and_rate(0.0))

    def _read_state(self) -> None:
        self._stale = True
        self._values = None

    def _sync(self) -> None:
        m = self._m
        if HAVE_NUMBA:
            self._s_list = self._state.tolist()
            self._o_list = self._outputs.tolist()
            self._a_list = self._inputs[:m].tolist()
        else:
            self._s_list = list(self._state)
            self._o_list = list(self._outputs)
            self._a_list = self._inputs[:m]
        self._stale = False

    @property
    def _s(self) -> list[float]:
        if self._stale:
            self._sync()
        return self._s_list

    @property
    def _o(self) -> list[float]:
        if self._stale:
            self._sync()
        return self._o_list

    @property
    def _applied(self) -> list[float]:
        if self._stale:
            self._sync()
        return self._a_list

    def step(self, torques: Sequence[float]) -> None:
        """Advance one control period with the applied (already limited) torques [N m]."""
        m = self._m
        if len(torques) != m:
            raise DeviceError(f"step: got {len(torques)} torques: expected {m} [N m]")
        applied = [float(t) for t in torques]
        if self.hand is not None:
            self._inputs[:] = applied + list(self._hand_inputs())
        else:
            self._inputs[:m] = applied
        self._substeps(self.substeps)
        self._steps += 1
        self.time = self._steps * self.control_dt
        self._read_state()

    _substep_kernel: Any

    def _substeps(self, nsub: int) -> None:
        """Run the plant's sub-step kernel on its arrays."""
        self._substep_kernel(
            self._state, self._cables, self._params, self._inputs, self._outputs, self._m, nsub
        )

    def run_period(self, io: np.ndarray) -> None:
        """Advance one control period as the simulated device does, in one kernel call: the
        torques and the hand's target come from, and the read-out and ground truth go to, the
        device's period array ``io`` (:mod:`..kernels.period`)."""
        buf = self._buffer
        if buf is not None:
            if io is not self._entry_io:  # the kernel's compiled entry for these two arrays
                self._entry = direct_entry(self._packed_kernel, buf, io)
                self._entry_io = io
            self._entry(buf, io)
        else:
            self._period_kernel(
                self._state, self._cables, self._params, self._inputs, self._outputs, io,
                self._m, self.substeps,
            )
        self._steps += 1
        self.time = self._steps * self.control_dt
        self._stale = True
        self._values = None

    def sample_into(self, io: np.ndarray) -> None:
        """The read-out and ground truth of the current state into ``io`` without stepping."""
        self._period_kernel(
            self._state, self._cables, self._params, self._inputs, self._outputs, io, self._m, 0
        )

    def _diagnostics_list(self) -> list[float]:
        """The flat diagnostics of the current state in :meth:`diagnostics`' order."""
        s = self._s
        o = self._o
        m = self._m
        th = self._TH_AT
        return (
            s[STATE_P : STATE_P + 9] + o[out_lengths(m) : out_own(m)] + o[: out_hand_force(m)]
            + self._applied + o[out_hand_force(m) : out_scratch(m)]
            + s[th + m : th + 2 * m]
        )

    def _diagnostics_tuple(self) -> tuple[float, ...]:
        """Build the flat diagnostics tuple of the current state."""
        return tuple(self._diagnostics_list())

    def diagnostics(self) -> dict[str, object]:
        """Ground-truth signals of the plant, by name (see :class:`Plant`)."""
        v = self.diagnostics_values()
        m = self._m
        return {
            "true_position": v[0:3],
            "true_velocity": v[3:6],
            "true_acceleration": v[6:9],
            "true_cable_lengths": v[9 : 9 + m],
            "tensions": v[9 + m : 9 + 2 * m],
            "applied_torques": v[9 + 2 * m : 9 + 3 * m],
            "hand_force": v[9 + 3 * m : 12 + 3 * m],
            "reel_rates": v[12 + 3 * m : 12 + 4 * m],
        }

    # ------------------------------------------------------------------ state
    @property
    def position(self) -> tuple[float, float, float]:
        """Platform point P, base frame [m]."""
        s = self._s
        return (s[STATE_P], s[STATE_P + 1], s[STATE_P + 2])

    @property
    def velocity(self) -> tuple[float, float, float]:
        """Velocity of P, base frame [m/s]."""
        s = self._s
        return (s[STATE_V], s[STATE_V + 1], s[STATE_V + 2])

    @property
    def acceleration(self) -> tuple[float, float, float]:
        """Acceleration of P over the last physics step, base frame [m/s^2]."""
        s = self._s
        return (s[STATE_A], s[STATE_A + 1], s[STATE_A + 2])

    @property
    def sensor_state(self) -> tuple[float, float, float]:
        """The sensor's low-passed true force f_hand - m_h a, base frame [N]."""
        s = self._s
        return (s[STATE_SENSOR], s[STATE_SENSOR + 1], s[STATE_SENSOR + 2])

    @property
    def motor_work(self) -> float:
        """Work done by the motors on the reels since t = 0 [J]."""
        return self._s[STATE_WORK]

    @property
    def reel_angles(self) -> list[float]:
        """Reel angles theta_i since t = 0 [rad] (positive pays out)."""
        return self._s[self._TH_AT : self._TH_AT + self._m]

    @property
    def reel_rates(self) -> list[float]:
        """Reel rates theta_dot_i [rad/s]."""
        return self._s[self._TH_AT + self._m : self._TH_AT + 2 * self._m]

    @property
    def paid_out(self) -> list[float]:
        """Cable paid out by each drum since t = 0, radius * theta_i [m]."""
        m = self._m
        return self._o[out_paid(m) : out_lengths(m)]

    # ------------------------------------------------------------------ faults and truth
    def cut_cable(self, cable: int) -> None:
        """Detach cable ``cable`` (0-based) from the platform: it never pulls again."""
        self._cables[cable * self._CABLE_STRIDE + self._ACTIVE_AT] = 0.0

    @property
    def tensions(self) -> list[float]:
        """Cable tensions t_i at the end of the last physics step [N]."""
        return self._o[: self._m]

    @property
    def applied_torques(self) -> list[float]:
        """Motor torques applied over the last period [N m] (positive winds in)."""
        return list(self._applied)

    @property
    def hand_force(self) -> tuple[float, float, float]:
        """The hand's force on the handle at the last physics step, base frame [N]."""
        o = self._o
        m = self._m
        h = out_hand_force(m)
        return (o[h], o[h + 1], o[h + 2])

    def cable_lengths(self) -> list[float]:
        """True geometric cable lengths |p + R r_i - a_i| [m] (R = 1 on the lumped plant)."""
        m = self._m
        return self._o[out_lengths(m) : out_own(m)]

    def free_lengths(self) -> list[float]:
        """Unstretched span lengths L_i = L_i0 + radius theta_i [m]."""
        r = self.spec.reel.radius
        stride = self._CABLE_STRIDE
        at = self._FREE_AT
        return [self._cables[i * stride + at] + r * th for i, th in enumerate(self.reel_angles)]

    def _rotation_energy(self) -> float | None:
        """Rotational kinetic energy of the platform [J], ``None`` for a point mass."""
        return None

    def energy(self) -> dict[str, float]:
        """Mechanical energy terms [J]: kinetic (translation, rotation 1/2 omega . I omega on a
        rigid platform, reels), gravity, cables, and the motors' work; ``total`` = kinetic +
        rotation + reels + gravity + elastic - motor work is conserved with friction and damping
        off and constant torques."""
        kinetic = 0.5 * self.total_mass * sum(v * v for v in self.velocity)
        rotation = self._rotation_energy()
        reels = 0.5 * self.spec.reel.rotor_inertia * sum(v * v for v in self.reel_rates)
        gravity = -self.gravity_force_z * self.position[2]
        elastic = 0.0
        stride = self._CABLE_STRIDE
        active = self._ACTIVE_AT
        for i, (rho, free) in enumerate(
            zip(self.cable_lengths(), self.free_lengths(), strict=True)
        ):
            if self._cables[i * stride + active] > 0.5:
                elastic += cable_elastic_energy(rho, free, self._ea)
        spin = 0.0 if rotation is None else rotation
        total = kinetic + spin + reels + gravity + elastic - self.motor_work
        terms = {"kinetic": kinetic}
        if rotation is not None:
            terms["rotation"] = rotation
        terms.update(
            reels=reels, gravity=gravity, elastic=elastic, motor_work=self.motor_work, total=total
        )
        return terms

    def diagnostics_values(self) -> tuple[float, ...]:
        """The values of :meth:`diagnostics` flattened into one tuple (cached per period)."""
        values = self._values
        if values is None:
            values = self._values = self._diagnostics_tuple()
        return values


def checked_velocity(start_velocity: Sequence[float]) -> list[float]:
    """``start_velocity`` (base frame) [m/s] as 3 floats, or a ConfigurationError."""
    v0 = [float(v) for v in start_velocity]
    if len(v0) != 3 or not all(math.isfinite(v) for v in v0):
        raise ConfigurationError("start_velocity", list(start_velocity), "3 finite numbers")
    return v0


def start_tensions(
    mechanism: Mechanism,
    position: Sequence[float],
    external_force: Sequence[float],
    min_tension: float,
) -> np.ndarray:
    """Least-total cable tensions [N] >= min_tension that hold ``external_force`` at a pose.

    Solves the small linear programme min sum(t) subject to W t + f_ext = 0, t >= min_tension,
    with W = -J^T the structure matrix at ``position``.

    Args:
        mechanism: The mechanism.
        position: Platform point P, base frame [m].
        external_force: Force on the platform besides the cables, base frame [N] (gravity).
        min_tension: Least tension in any cable [N].

    Raises:
        ConfigurationError: If no such tensions exist, that is, the pose is outside the wrench-
            feasible workspace.
    """
    w = np.ascontiguousarray(mechanism.structure_matrix(position), dtype=float)
    f_ext = np.asarray(external_force, dtype=float)
    key = (w.shape, w.tobytes(), f_ext.tobytes(), float(min_tension))
    known = _START_TENSIONS.get(key)
    if known is not None:  # the same programme solved before (a sweep's every run)
        return known.copy()
    from scipy.optimize import linprog

    m = w.shape[1]
    res = linprog(
        np.ones(m),
        A_eq=w,
        b_eq=-np.asarray(external_force, dtype=float),
        bounds=[(min_tension, None)] * m,
        method="highs",
    )
    if not res.success:
        raise ConfigurationError(
            "start_position",
            [round(float(v), 4) for v in position],
            f"a pose where cables pulling at least {min_tension:g} N can hold the platform "
            "(inside the workspace)",
        )
    tensions = np.array(res.x, dtype=float)
    if len(_START_TENSIONS) >= 64:
        _START_TENSIONS.clear()
    _START_TENSIONS[key] = tensions.copy()
    return tensions


#: Solutions of :func:`start_tensions` by their exact inputs (the structure matrix's, the
#: external force's and the least tension's bits): the programme is deterministic, so a run
#: that starts where another did (the cells of a sweep) reuses its tensions, the same floats.
_START_TENSIONS: dict[tuple[Any, ...], np.ndarray] = {}
