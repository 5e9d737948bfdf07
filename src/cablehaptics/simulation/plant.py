"""The plant interface shared by the lumped and the rigid plants, and the start pretension."""

from __future__ import annotations

import math
from abc import ABC, abstractmethod
from collections.abc import Sequence
from typing import Any

import numpy as np

from ..device.spec import DeviceSpec
from ..errors import ConfigurationError
from ..kinematics.mechanism import Mechanism
from ._jit import HAVE_NUMBA
from .hand import HandModel

__all__ = ["KernelPlant", "Plant", "diagnostics_layout", "start_tensions"]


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

    A subclass keeps its state in ``self._state`` and the kernel's outputs in
    ``self._outputs`` (numpy arrays with numba, lists without), calls :meth:`_read_state`
    after each kernel call (one ``tolist`` each), and defines :meth:`_diagnostics_tuple` and
    :meth:`diagnostics`. The flat diagnostics tuple is built at most once per period.
    """

    _m: int
    _state: Any
    _outputs: Any
    _s: list[float]
    _o: list[float]
    _values: tuple[float, ...] | None = None
    _hand_mode = 0
    _hand_end: tuple[float, tuple[float, ...]] | None = None

    def _hand_inputs(self) -> tuple[float, ...]:
        """The hand's targets at the period's start and end, x0 v0 x1 v1 (12 floats)."""
        hand = self.hand
        t0 = self.time
        t1 = (self._steps + 1) * self.control_dt
        cached = self._hand_end
        if cached is not None and cached[0] == t0:
            start = cached[1]
        else:
            start = self._hand_target(hand, t0)
        end = self._hand_target(hand, t1)
        self._hand_end = (t1, end)
        return start + end

    def _hand_target(self, hand: HandModel, t: float) -> tuple[float, ...]:
        if self._hand_mode == 1:
            return hand.target(t) + hand.target_rate(t)
        return (*hand.target(t), 0.0, 0.0, 0.0)

    def _read_state(self) -> None:
        if HAVE_NUMBA:
            self._s = self._state.tolist()
            self._o = self._outputs.tolist()
        else:
            self._s = list(self._state)
            self._o = list(self._outputs)
        self._values = None

    @abstractmethod
    def _diagnostics_tuple(self) -> tuple[float, ...]:
        """Build the flat diagnostics tuple of the current state."""

    def diagnostics_values(self) -> tuple[float, ...]:
        """The values of :meth:`diagnostics` flattened into one tuple (cached per period)."""
        values = self._values
        if values is None:
            values = self._values = self._diagnostics_tuple()
        return values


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
    from scipy.optimize import linprog

    w = mechanism.structure_matrix(position)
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
    return np.asarray(res.x, dtype=float)
