"""The conformance suite every :class:`~cablehaptics.device.Device` backend must pass.

Runs on the simulated device (``tests/test_device_conformance.py``), on the hardware device
against the emulator in another process (``tests/test_hardware_end_to_end.py``), and on any
third-party backend::

    from cablehaptics.device.conformance import CHECKS, run_conformance

    run_conformance(lambda: MyDevice(...), dt=1e-3)          # raises ConformanceError

    @pytest.mark.parametrize("name", list(CHECKS))           # or one test per check
    def test_conformance(name):
        CHECKS[name](Harness(lambda: MyDevice(...), dt=1e-3))

Each check builds fresh devices with the harness's factory (a check may close its device), and
closes every device it built. The device must be at rest at its start pose with nobody holding
the handle (no hand), in a pose where every cable is taut under the least tension.

What is checked (units and signs are those of :mod:`cablehaptics.device.interface`):

================== ==============================================================================
``shapes``         ``n_cables`` >= 1; lengths and rates are m finite floats, the force 3 finite
                   floats [N] within the sensor's range, time a finite float [s]
``period``         reads within a period return the same sample; ``time()`` advances by dt per
                   ``advance(dt)``
``units``          lengths are metres (within 1 % of the spec's initial lengths at the start pose,
                   when a spec is given); rates are m/s: their mean over a motion equals the
                   length change over the elapsed time (within 20 % + 2 counts per period)
``signs``          a positive torque pulls: with the least tension on every cable but zero on
                   cable i, cable i pays out (its length grows, its rate is mostly positive)
``bad_commands``   a wrong number of torques, or a NaN torque, raises DeviceError and changes
                   nothing
``diagnostics``    a dict of floats and tuples of floats; ``diagnostics_values`` is its flat form
``close_zero``     after ``close()`` the actuators hold zero torque (``probe`` when given, else
                   the device's ``commanded_torques`` diagnostic)
``close_twice``    ``close()`` is idempotent; ``advance`` after close raises DeviceError
``context``        ``with make() as d`` gives the device and closes it on leaving, also on error
================== ==============================================================================
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import Any

from ..errors import CableHapticsError, DeviceError
from .interface import Device

__all__ = ["CHECKS", "ConformanceError", "Harness", "run_conformance"]


class ConformanceError(CableHapticsError, AssertionError):
    """A device failed a conformance check.

    Attributes:
        check: The check's name.
    """

    def __init__(self, check: str, message: str) -> None:
        self.check = check
        super().__init__(f"conformance check {check!r}: {message}")


@dataclass
class Harness:
    """What the checks need.

    Attributes:
        make: Builds a fresh device, ready for the loop (at rest at its start pose, no hand).
        dt: The device's control period [s].
        spec: The DeviceSpec the device was built from (its initial lengths, torque limits and
            sensor range are used), or ``None``.
        probe: ``probe(device)`` -> the torques its actuators hold [N m], observed from outside
            the device (e.g. the emulator's rig), or ``None`` to use the device's own
            ``commanded_torques`` diagnostic.
        min_torque: The least torque that keeps the cables taut [N m] (default: from ``spec``,
            else 0.1 N m).
    """

    make: Callable[[], Device]
    dt: float = 1e-3
    spec: Any = None
    probe: Callable[[Device], Sequence[float]] | None = None
    min_torque: float | None = None

    def tau_min(self) -> float:
        if self.min_torque is not None:
            return float(self.min_torque)
        if self.spec is not None:
            return float(self.spec.min_torque)
        return 0.1


def _fail(check: str, message: str) -> None:
    raise ConformanceError(check, message)


def _floats(check: str, what: str, values: Any, n: int) -> list[float]:
    try:
        out = [v for v in values]
    except TypeError:
        _fail(check, f"{what} = {values!r}: expected a sequence of {n} floats")
    if len(out) != n:
        _fail(check, f"{what} has {len(out)} values: expected {n}")
    for v in out:
        if isinstance(v, bool) or not isinstance(v, int | float):
            _fail(check, f"{what} = {out!r}: expected floats, got {type(v).__name__}")
        if not math.isfinite(v):
            _fail(check, f"{what} = {out!r}: expected finite values")
    return [float(v) for v in out]


def _sample(dev: Device) -> tuple[list[float], list[float], list[float]]:
    return (list(dev.read_cable_lengths()), list(dev.read_cable_velocities()),
            list(dev.read_force()))


def check_shapes(h: Harness) -> None:
    """Sizes, types and finiteness of every reading."""
    with h.make() as dev:
        m = dev.n_cables
        if isinstance(m, bool) or not isinstance(m, int) or m < 1:
            _fail("shapes", f"n_cables = {m!r}: expected an integer >= 1")
        for _ in range(3):
            _floats("shapes", "read_cable_lengths()", dev.read_cable_lengths(), m)
            _floats("shapes", "read_cable_velocities()", dev.read_cable_velocities(), m)
            f = _floats("shapes", "read_force()", dev.read_force(), 3)
            if h.spec is not None and max(map(abs, f)) > h.spec.sensor.range:
                _fail("shapes", f"read_force() = {f}: beyond the sensor range "
                      f"{h.spec.sensor.range} N")
            t = dev.time()
            if isinstance(t, bool) or not isinstance(t, int | float) or not math.isfinite(t):
                _fail("shapes", f"time() = {t!r}: expected a finite float [s]")
            dev.command_torques([h.tau_min()] * m)
            dev.advance(h.dt)


def check_period(h: Harness) -> None:
    """One sample per period; the clock advances by dt per period."""
    with h.make() as dev:
        m = dev.n_cables
        t0 = dev.time()
        for k in range(1, 6):
            a = _sample(dev)
            b = _sample(dev)
            if a != b:
                _fail("period", f"two reads in one period differ: {a} then {b}")
            dev.command_torques([h.tau_min()] * m)
            dev.advance(h.dt)
            t = dev.time()
            if abs((t - t0) - k * h.dt) > 1e-6 * h.dt + 1e-12 * abs(t):
                _fail("period", f"time() = {t!r} after {k} periods from {t0!r}: expected "
                      f"{t0 + k * h.dt!r} (dt = {h.dt})")


def _release_one(h: Harness, dev: Device, i: int, periods: int) -> tuple[list, list, float]:
    """Least tension on every cable but zero on cable i for ``periods`` periods."""
    m = dev.n_cables
    tau = [h.tau_min()] * m
    tau[i] = 0.0
    l0 = list(dev.read_cable_lengths())
    t0 = dev.time()
    rates = []
    for _ in range(periods):
        dev.command_torques(tau)
        dev.advance(h.dt)
        rates.append(list(dev.read_cable_velocities()))
    return l0, rates, dev.time() - t0


def check_units(h: Harness) -> None:
    """Lengths in metres, rates in metres per second, consistent with each other."""
    with h.make() as dev:
        m = dev.n_cables
        lengths = _floats("units", "read_cable_lengths()", dev.read_cable_lengths(), m)
        if h.spec is not None and h.spec.initial_lengths is not None:
            for i, (a, b) in enumerate(zip(lengths, h.spec.initial_lengths, strict=True)):
                if abs(a - b) > 0.01 * b:
                    _fail("units", f"cable {i}: length {a!r} m at the start pose: expected the "
                          f"initial length {float(b)!r} m within 1 % (metres?)")
        l0, rates, elapsed = _release_one(h, dev, 0, 60)
        l1 = list(dev.read_cable_lengths())
        lpc = h.spec.reel.length_per_count if h.spec is not None else 1e-5
        for i in range(m):
            change = l1[i] - l0[i]
            mean_rate = sum(r[i] for r in rates) / len(rates)
            integral = mean_rate * elapsed
            tol = 0.2 * abs(change) + 2 * lpc * len(rates) ** 0.5 + 2 * lpc
            if abs(integral - change) > tol:
                _fail("units", f"cable {i}: the rates integrate to {integral:.6g} m over "
                      f"{elapsed:.4g} s but the length changed by {change:.6g} m (rates in m/s, "
                      f"same sign as lengths?)")


def check_signs(h: Harness) -> None:
    """A positive torque pulls (winds cable in); a released cable pays out."""
    with h.make() as dev:
        lpc = h.spec.reel.length_per_count if h.spec is not None else 1e-5
        for i in range(min(dev.n_cables, 2)):
            l0, rates, _ = _release_one(h, dev, i, 40)
            l1 = list(dev.read_cable_lengths())
            if not l1[i] - l0[i] > 5 * lpc:
                _fail("signs", f"cable {i} released (0 N m, the others at the least torque "
                      f"{h.tau_min():g} N m) changed by {l1[i] - l0[i]:.6g} m: expected it to "
                      f"pay out (a positive torque pulls)")
            if sum(r[i] for r in rates) <= 0.0:
                _fail("signs", f"cable {i} paid out but its rates sum to "
                      f"{sum(r[i] for r in rates):.6g}: expected positive (pays out)")
            # back to the least tension everywhere: the released cable winds in again
            for _ in range(60):
                dev.command_torques([h.tau_min()] * dev.n_cables)
                dev.advance(h.dt)


def check_bad_commands(h: Harness) -> None:
    """Malformed commands raise DeviceError."""
    with h.make() as dev:
        m = dev.n_cables
        for bad, what in (([h.tau_min()] * (m + 1), "m + 1 torques"),
                          ([h.tau_min()] * (m - 1) + [math.nan], "a NaN torque")):
            try:
                dev.command_torques(bad)
            except DeviceError:
                continue
            _fail("bad_commands", f"command_torques with {what} did not raise DeviceError")
        dev.command_torques([h.tau_min()] * m)
        dev.advance(h.dt)


def check_diagnostics(h: Harness) -> None:
    """``diagnostics()`` holds floats and tuples; ``diagnostics_values()`` is its flat form."""
    with h.make() as dev:
        dev.command_torques([h.tau_min()] * dev.n_cables)
        dev.advance(h.dt)
        d = dev.diagnostics()
        if not isinstance(d, dict):
            _fail("diagnostics", f"diagnostics() = {type(d).__name__}: expected a dict")
        flat: list[float] = []
        for key, value in d.items():
            if isinstance(value, int | float) and not isinstance(value, bool):
                flat.append(float(value))
            elif isinstance(value, tuple | list):
                flat.extend(_floats("diagnostics", f"diagnostics()[{key!r}]", value, len(value)))
            else:
                _fail("diagnostics", f"diagnostics()[{key!r}] = {value!r}: expected a float or "
                      "a tuple of floats")
        values = list(dev.diagnostics_values())
        if values != flat:
            _fail("diagnostics", "diagnostics_values() differs from the flattened dict")


def _held_torques(h: Harness, dev: Device) -> list[float]:
    if h.probe is not None:
        return [float(v) for v in h.probe(dev)]
    d = dev.diagnostics()
    if "commanded_torques" not in d:
        _fail("close_zero", "the device reports no 'commanded_torques' diagnostic and the "
              "harness has no probe of the actuators' torques")
    return [float(v) for v in d["commanded_torques"]]  # type: ignore[union-attr]


def check_close_zero(h: Harness) -> None:
    """``close()`` commands zero torque."""
    dev = h.make()
    try:
        m = dev.n_cables
        for _ in range(5):
            dev.command_torques([2.0 * h.tau_min()] * m)
            dev.advance(h.dt)
    finally:
        dev.close()
    held = _held_torques(h, dev)
    if any(t != 0.0 for t in held):
        _fail("close_zero", f"after close() the actuators hold {held} N m: expected zero")


def check_close_twice(h: Harness) -> None:
    """``close()`` is idempotent; a closed device refuses to advance."""
    dev = h.make()
    dev.close()
    dev.close()
    try:
        dev.advance(h.dt)
    except DeviceError:
        return
    _fail("close_twice", "advance() after close() did not raise DeviceError")


def check_context(h: Harness) -> None:
    """The device is a context manager that closes it, also when the body raises."""
    with h.make() as dev:
        if not isinstance(dev, Device):
            _fail("context", f"__enter__ gave {type(dev).__name__}: expected the Device")
        dev.command_torques([h.tau_min()] * dev.n_cables)
        dev.advance(h.dt)
    try:
        dev.advance(h.dt)
    except DeviceError:
        pass
    else:
        _fail("context", "the device was not closed on leaving the with block")

    class _Boom(Exception):
        pass

    try:
        with h.make() as dev2:
            raise _Boom
    except _Boom:
        pass
    try:
        dev2.advance(h.dt)
    except DeviceError:
        return
    _fail("context", "the device was not closed when the with block raised")


#: The checks by name, in order.
CHECKS: dict[str, Callable[[Harness], None]] = {
    "shapes": check_shapes,
    "period": check_period,
    "units": check_units,
    "signs": check_signs,
    "bad_commands": check_bad_commands,
    "diagnostics": check_diagnostics,
    "close_zero": check_close_zero,
    "close_twice": check_close_twice,
    "context": check_context,
}


def run_conformance(
    make: Callable[[], Device],
    *,
    dt: float = 1e-3,
    spec: Any = None,
    probe: Callable[[Device], Sequence[float]] | None = None,
    only: Sequence[str] | None = None,
) -> list[str]:
    """Run the checks (all, or ``only`` those named) on devices built by ``make``.

    Returns:
        The names of the checks passed, in order.

    Raises:
        ConformanceError: At the first failed check, naming it and what was expected.
        KeyError: An unknown check name in ``only``.
    """
    harness = Harness(make, dt, spec, probe)
    names = list(CHECKS) if only is None else list(only)
    for name in names:
        CHECKS[name](harness)
    return names
