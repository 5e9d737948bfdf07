"""Test doubles for the runtime tests: a kinematic fake device, a fake controller, a fake clock.

The fake device moves its platform along a prescribed path p(t) (no dynamics), so its encoder
lengths are exact and known; faults can be injected per step. The fake controller does forward
kinematics on the lengths and returns torques from a simple rule, in a ControlOutput-like
slotted dataclass.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass

import cablehaptics as ch
from cablehaptics.device import Device


class FakeClock:
    """A wall clock that moves only when read (by ``tick``), slept on, or charged work."""

    def __init__(self, tick: float = 1e-6, oversleep: float = 0.0) -> None:
        self.now = 100.0
        self.tick = tick
        self.oversleep = oversleep
        self.sleeps: list[float] = []

    def __call__(self) -> float:
        self.now += self.tick
        return self.now

    def sleep(self, seconds: float) -> None:
        self.sleeps.append(seconds)
        self.now += seconds + self.oversleep

    def work(self, seconds: float) -> None:
        self.now += seconds


class FakeDevice(Device):
    """Platform on a prescribed path; exact lengths; scripted faults and work times."""

    simulated = True

    def __init__(
        self,
        spec: ch.DeviceSpec,
        path: Callable[[float], Sequence[float]] | None = None,
        *,
        force: Sequence[float] = (1.0, -2.0, 0.5),
        clock: FakeClock | None = None,
        work: Callable[[int], float] | None = None,
        noise: bool = True,
    ) -> None:
        self.spec = spec
        self.mech = spec.mechanism
        home = spec.home_position()
        self.path = path or (lambda t: (home[0], home[1], home[2]))
        self.base_force = tuple(float(v) for v in force)
        self.clock = clock
        self.work = work
        self.noise = noise
        self.t = 0.0
        self.step = 0
        self.commands: list[tuple[float, ...]] = []
        self.faults: dict[str, tuple[float, dict]] = {}
        self.length_offset = [0.0] * spec.n_cables

    @property
    def n_cables(self) -> int:
        return self.spec.n_cables

    def inject(self, name: str, at_time: float, **params) -> None:
        self.faults[name] = (at_time, params)

    def _active(self, name: str) -> dict | None:
        f = self.faults.get(name)
        return f[1] if f is not None and self.t >= f[0] - 1e-12 else None

    def position(self) -> tuple[float, float, float]:
        x, y, z = self.path(self.t)
        return float(x), float(y), float(z)

    def read_cable_lengths(self) -> list[float]:
        p = self.position()
        lengths = [float(v) for v in self.mech.cable_lengths(p)]
        jump = self._active("encoder_jump")
        if jump is not None:
            lengths[jump["cable"]] += jump["size"]
        slack = self._active("cable_slack")
        if slack is not None:
            # A detached cable's reel winds in at constant acceleration from the fault time.
            t0 = self.faults["cable_slack"][0]
            lengths[slack["cable"]] -= 0.5 * slack.get("accel", 30.0) * (self.t - t0) ** 2
        if self._active("lengths_nan") is not None:
            lengths[0] = math.nan
        return lengths

    def read_cable_velocities(self) -> list[float]:
        h = 1e-6
        a = self.mech.cable_lengths(self.path(self.t))
        b = self.mech.cable_lengths(self.path(self.t + h))
        return [float(v) for v in (b - a) / h]

    def read_force(self) -> tuple[float, float, float]:
        if self._active("sensor_nan") is not None:
            return (math.nan, 0.0, 0.0)
        if self._active("sensor_saturated") is not None:
            r = self.spec.sensor.range
            return (r, 0.0, 0.0)
        if self._active("sensor_stale") is not None:
            return (0.25, 0.25, 0.25)
        fx, fy, fz = self.base_force
        if self.noise:  # deterministic flicker, as a live sensor's last bits
            e = 1e-3 * math.sin(12.345 * self.step)
            return (fx + e, fy - e, fz + 0.5 * e)
        return (fx, fy, fz)

    def command_torques(self, torques: Sequence[float]) -> None:
        self.commands.append(tuple(torques))

    def advance(self, dt: float) -> None:
        if self.clock is not None and self.work is not None:
            self.clock.work(self.work(self.step))
        self.t = (self.step + 1) * dt
        self.step += 1

    def time(self) -> float:
        return self.t

    def diagnostics(self) -> dict[str, object]:
        p = self.position()
        last = self.commands[-1] if self.commands else (0.0,) * self.n_cables
        r = self.spec.reel.radius
        return {
            "true_position": p,
            "tensions": tuple(v / r for v in last),
            "applied_torques": last,
            "hand_force": self.base_force,
            "energy": 0.5 * p[2],
        }


@dataclass(slots=True)
class FakeOutput:
    position: tuple
    model_velocity: tuple
    sensor_force: tuple
    gravity_force: tuple
    contact_force: tuple
    total_force: tuple
    in_contact: bool
    penetration: float
    desired_cable_velocities: tuple
    torques_unsaturated: tuple
    torques: tuple
    fk_residual: float
    fk_iterations: int


class FakeController:
    """FK on the lengths; torques = tau_min + gain * |force| (unsaturated), clipped at tau_max."""

    def __init__(self, spec: ch.DeviceSpec, gain: float = 0.01, raise_at: int | None = None):
        self.spec = spec
        self.mech = spec.mechanism
        self.gain = gain
        self.tau_min = spec.min_torque
        self.tau_max = spec.actuator.max_torque
        self.p = tuple(float(v) for v in spec.home_position())
        self.calls = 0
        self.raise_at = raise_at

    def step(self, lengths, cable_velocities, sensor_force) -> FakeOutput:
        self.calls += 1
        if self.raise_at is not None and self.calls == self.raise_at:
            raise ch.KinematicsError("forward kinematics did not converge (fake)")
        x, y, z, rms, it, _ok = self.mech.fk_floats(lengths, *self.p)
        self.p = (x, y, z)
        fx, fy, fz = sensor_force
        mag = math.sqrt(fx * fx + fy * fy + fz * fz)
        unsat = tuple(self.tau_min + self.gain * mag * (i + 1) for i in range(len(lengths)))
        sat = tuple(min(max(t, self.tau_min), self.tau_max) for t in unsat)
        zero = (0.0, 0.0, 0.0)
        return FakeOutput(
            position=(x, y, z),
            model_velocity=(0.1, 0.2, 0.3),
            sensor_force=(fx, fy, fz),
            gravity_force=zero,
            contact_force=zero,
            total_force=(fx, fy, fz),
            in_contact=False,
            penetration=0.0,
            desired_cable_velocities=tuple(cable_velocities),
            torques_unsaturated=unsat,
            torques=sat,
            fk_residual=rms,
            fk_iterations=it,
        )
