"""A recorded closed-loop run: the signals the experiments measure, sampled every control step.

:func:`record_closed_loop` drives a :class:`~cablehaptics.device.Device` with an
``AdmittanceController`` in the same order as the runtime's loop (sample the encoders and the
sensor, compute one control step, command the torques, let the device advance one period), as
fast as the computer allows, and keeps every signal an experiment needs: the controller's outputs
and the simulated device's ground truth from ``diagnostics()``. It can also add a scripted force
to the sensor reading, which is how the bandwidth experiment commands a velocity to the admittance
model.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from numpy.typing import NDArray

from ..device.interface import Device
from ..errors import ConfigurationError, DeviceError

__all__ = ["Recording", "record_closed_loop"]


@dataclass(frozen=True)
class Recording:
    """Signals of one closed-loop run, one row per control step (before the device advances).

    Attributes:
        time: Device time at each sample [s], shape (n,).
        position: Platform position from forward kinematics of the encoders, base frame [m],
            shape (n, 3).
        true_position: True position of the handle point P (simulated device), base frame [m],
            shape (n, 3); equal to ``position`` if the device reports no ground truth.
        model_velocity: Admittance model velocity x_dot commanded this step, base frame [m/s],
            shape (n, 3).
        sensor_force: Force the controller used as f_s (sensor plus any injected force), base
            frame [N], shape (n, 3).
        contact_force: Summed contact force f_c, base frame [N], shape (n, 3).
        in_contact: Whether any object was in contact, shape (n,).
        penetration: Deepest penetration (>= 0) [m], shape (n,).
        torques: Commanded (saturated) winding torques [N m], shape (n, m).
        tensions: True cable tensions [N], shape (n, m), or NaN if the device does not report them.
        hand_force: True force of the hand on the handle, base frame [N], shape (n, 3), or the
            sensor force if the device does not report it.
        dt: Control period [s].
        extra: Further ``diagnostics()`` signals asked for by name, each an array with one row
            per step (NaN where the device did not report it).
    """

    time: NDArray[np.float64]
    position: NDArray[np.float64]
    true_position: NDArray[np.float64]
    model_velocity: NDArray[np.float64]
    sensor_force: NDArray[np.float64]
    contact_force: NDArray[np.float64]
    in_contact: NDArray[np.bool_]
    penetration: NDArray[np.float64]
    torques: NDArray[np.float64]
    tensions: NDArray[np.float64]
    hand_force: NDArray[np.float64]
    dt: float
    extra: dict[str, NDArray[np.float64]] = field(default_factory=dict)

    @property
    def true_velocity(self) -> NDArray[np.float64]:
        """Velocity of P from central differences of ``true_position``, base frame [m/s], (n, 3)."""
        return np.gradient(self.true_position, self.dt, axis=0)

    def __len__(self) -> int:
        return int(self.time.size)


def record_closed_loop(
    device: Device,
    controller,
    duration: float,
    *,
    dt: float,
    injected_force: Callable[[float], tuple[float, float, float]] | None = None,
    stop: Callable[[float, object], bool] | None = None,
    extra: Sequence[str] = (),
    fused: bool | None = None,
    stop_rows: Callable[[NDArray[np.float64], NDArray[np.float64], NDArray[np.float64]],
                        NDArray[np.bool_]] | None = None,
) -> Recording:
    """Run the closed loop for ``duration`` seconds and record it.

    Args:
        device: The device (usually a ``SimulatedDevice``), at its start pose.
        controller: An ``AdmittanceController`` already reset to the device's start pose; its
            ``step(lengths, cable_velocities, sensor_force)`` returns a ``ControlOutput``.
        duration: Simulated time to run [s].
        dt: Control period [s]; the device advances by dt each step.
        injected_force: Optional function of time [s] returning a force [N, base frame] added to
            the sensor reading before the controller sees it.
        stop: Optional predicate ``stop(t, output)`` ending the run early (for example when the
            platform leaves the workspace).
        extra: Names of further ``diagnostics()`` signals to record (for example
            ``"platform_tilt"`` of the rigid plant).
        stop_rows: The vectorised form of ``stop``: ``stop_rows(time, position, penetration)``
            of a block of steps (shapes (n,), (n, 3), (n,)) returns which of them stop the run;
            the first that does ends it (recorded, as with ``stop``). The fused path evaluates
            it once per chunk instead of calling ``stop`` every step.
        fused: The fused simulation path (:mod:`cablehaptics.fused`) when the device and the
            controller allow it and no force is injected (``None``, the default), or never
            (``False``). The recording is the same floats either way; with ``stop``, the fused
            path may have advanced the device up to one chunk of periods past the stop.

    Returns:
        The recording (possibly shorter than ``duration`` if ``stop`` fired).

    Raises:
        ConfigurationError: If duration or dt is not positive.
        DeviceError: If the device returns non-finite lengths (a diverged simulation).
    """
    if not (isinstance(duration, int | float) and duration > 0 and math.isfinite(duration)):
        raise ConfigurationError("duration", duration, "a positive number of seconds")
    if not (isinstance(dt, int | float) and dt > 0 and math.isfinite(dt)):
        raise ConfigurationError("dt", dt, "a positive control period [s]")
    steps = max(1, round(duration / dt))
    m = device.n_cables
    if injected_force is None and fused is not False:
        fast = _fused_recording(device, controller, steps, dt, stop, extra, stop_rows)
        if fast is not None:
            return fast
    time, pos, true_pos, vel, fs, fc, contact, pen, tau, ten, hand = ([] for _ in range(11))
    nan_m = (math.nan,) * m
    extras: dict[str, list] = {name: [] for name in extra}
    for _ in range(steps):
        t = device.time()
        lengths = device.read_cable_lengths()
        if not all(math.isfinite(v) for v in lengths):
            raise DeviceError(f"the device returned non-finite cable lengths at t = {t:.4f} s")
        rates = device.read_cable_velocities()
        force = device.read_force()
        if injected_force is not None:
            fx, fy, fz = injected_force(t)
            force = (force[0] + fx, force[1] + fy, force[2] + fz)
        out = controller.step(lengths, rates, force)
        device.command_torques(out.torques)
        diag = device.diagnostics()
        time.append(t)
        pos.append(out.position)
        true_pos.append(tuple(diag.get("true_position", out.position)))
        vel.append(out.model_velocity)
        fs.append(force)
        fc.append(out.contact_force)
        contact.append(out.in_contact)
        pen.append(out.penetration)
        tau.append(tuple(out.torques))
        ten.append(tuple(diag.get("tensions", nan_m)))
        hand.append(tuple(diag.get("hand_force", force)))
        for name, values in extras.items():
            values.append(diag.get(name, math.nan))
        if stop is not None and stop(t, out):
            break
        if stop_rows is not None and stop_rows(
            np.array([t]), np.array([out.position]), np.array([out.penetration])
        )[0]:
            break
        device.advance(dt)
    return Recording(
        time=np.array(time),
        position=np.array(pos, dtype=float),
        true_position=np.array(true_pos, dtype=float),
        model_velocity=np.array(vel, dtype=float),
        sensor_force=np.array(fs, dtype=float),
        contact_force=np.array(fc, dtype=float),
        in_contact=np.array(contact, dtype=bool),
        penetration=np.array(pen, dtype=float),
        torques=np.array(tau, dtype=float),
        tensions=np.array(ten, dtype=float),
        hand_force=np.array(hand, dtype=float),
        dt=float(dt),
        extra={name: np.array(values, dtype=float) for name, values in extras.items()},
    )


def _row_class(_K: Any) -> type:
    """The row view class over the record layout of the fused kernel module ``_K``."""

    class _Row:
        """A fused record row seen as the ``ControlOutput`` a ``stop`` predicate expects."""

        __slots__ = ("_m", "_r")

        def __init__(self, row: NDArray[np.float64], m: int) -> None:
            self._r = row
            self._m = m

        def _vec(self, at: int, n: int = 3) -> tuple[float, ...]:
            return tuple(self._r[at : at + n].tolist())

        @property
        def position(self) -> tuple[float, ...]:
            return self._vec(_K.C_POS)

        @property
        def model_velocity(self) -> tuple[float, ...]:
            return self._vec(_K.C_VEL)

        @property
        def sensor_force(self) -> tuple[float, ...]:
            return self._vec(_K.C_FS)

        @property
        def contact_force(self) -> tuple[float, ...]:
            return self._vec(_K.C_FC)

        @property
        def total_force(self) -> tuple[float, ...]:
            return self._vec(_K.C_FT)

        @property
        def in_contact(self) -> bool:
            return bool(self._r[_K.C_CONTACT] > 0.0)

        @property
        def penetration(self) -> float:
            return float(self._r[_K.C_DEPTH])

        @property
        def fk_residual(self) -> float:
            return float(self._r[_K.C_RES])

        @property
        def torques(self) -> tuple[float, ...]:
            return self._vec(_K.C_CABLES + 4 * self._m, self._m)

    return _Row


def _fused_recording(
    device: Device,
    controller: object,
    steps: int,
    dt: float,
    stop: Callable[[float, object], bool] | None,
    extra: Sequence[str],
    stop_rows: Any = None,
) -> Recording | None:
    """The recording through the fused path, or ``None`` if it cannot run (then the caller
    records period by period). Periods the fused path hands back run here by the reference
    code (same order as :func:`record_closed_loop`)."""
    from ..fused import fused_runner
    from ..fused import kernel as _K
    from ..runtime.loop import log_columns

    _Row = _row_class(_K)

    m = device.n_cables
    diagnostics = device.diagnostics()
    columns, _units, layout = log_columns(m, diagnostics)
    runner, _why = fused_runner(device, controller, None, len(columns))
    if runner is None or abs(dt - getattr(device, "control_dt", math.nan)) > 1e-12 * dt:
        return None
    width = len(columns)
    chunks: list[NDArray[np.float64]] = []
    k = 0
    stopped = False
    diag_values = device.diagnostics_values  # type: ignore[attr-defined]
    while k < steps and not stopped:
        rows = runner.run(steps - k) if runner.ready() else runner.run(0)
        n = len(rows)
        if n:
            if stop_rows is not None:
                hits = np.flatnonzero(stop_rows(
                    rows[:, _K.C_T], rows[:, _K.C_POS : _K.C_POS + 3], rows[:, _K.C_DEPTH]
                ))
                if hits.size:
                    rows = rows[: hits[0] + 1]
                    stopped = True
            if stop is not None:
                for i in range(len(rows)):
                    if stop(float(rows[i, 0]), _Row(rows[i], m)):
                        rows = rows[: i + 1]
                        stopped = True
                        break
            chunks.append(rows)
            k += len(rows)
            continue
        # one period by the reference code
        t = device.time()
        lengths = device.read_cable_lengths()
        if not all(math.isfinite(v) for v in lengths):
            raise DeviceError(f"the device returned non-finite cable lengths at t = {t:.4f} s")
        rates = device.read_cable_velocities()
        force = device.read_force()
        out = controller.step(lengths, rates, force)  # type: ignore[attr-defined]
        device.command_torques(out.torques)
        d = diag_values()
        row = np.array([
            t, math.nan, math.nan, math.nan, *out.position, *out.model_velocity, *force,
            *out.gravity_force, *out.contact_force, *out.total_force, out.in_contact,
            out.penetration, out.fk_residual, out.fk_iterations, *lengths, *rates,
            *out.desired_cable_velocities, *out.torques_unsaturated, *out.torques, *out.torques,
            0.0, *d,
        ], dtype=float).reshape(1, width)
        chunks.append(row)
        k += 1
        if stop is not None and stop(t, out):
            break
        if stop_rows is not None and stop_rows(row[:, _K.C_T], row[:, _K.C_POS : _K.C_POS + 3],
                                               row[:, _K.C_DEPTH])[0]:
            break
        device.advance(dt)
    table = np.concatenate(chunks) if chunks else np.zeros((0, width))
    index = {name: i for i, name in enumerate(columns)}
    start = {}
    at = index["supervisor_mode"] + 1
    for key, size in layout:
        start[key] = (at, max(size, 1))
        at += max(size, 1)

    def diag(key: str, fallback: NDArray[np.float64]) -> NDArray[np.float64]:
        if key not in start:
            return fallback
        i, n = start[key]
        return table[:, i : i + n] if n > 1 or key in ("true_position", "hand_force") else (
            table[:, i]
        )

    tau = _K.C_CABLES + 4 * m
    position = table[:, _K.C_POS : _K.C_POS + 3]
    fs = table[:, _K.C_FS : _K.C_FS + 3]
    return Recording(
        time=table[:, _K.C_T].copy(),
        position=position.copy(),
        true_position=np.array(diag("true_position", position), dtype=float),
        model_velocity=table[:, _K.C_VEL : _K.C_VEL + 3].copy(),
        sensor_force=fs.copy(),
        contact_force=table[:, _K.C_FC : _K.C_FC + 3].copy(),
        in_contact=table[:, _K.C_CONTACT] > 0.0,
        penetration=table[:, _K.C_DEPTH].copy(),
        torques=table[:, tau : tau + m].copy(),
        tensions=np.array(diag("tensions", np.full((len(table), m), math.nan)), dtype=float),
        hand_force=np.array(diag("hand_force", fs), dtype=float),
        dt=float(dt),
        extra={name: np.array(diag(name, np.full(len(table), math.nan)), dtype=float)
               for name in extra},
    )
