"""The device conformance suite (cablehaptics.device.conformance) on the simulated device, and
the suite's own power: devices that break a rule must fail the check that guards it."""

from __future__ import annotations

import math

import pytest

from cablehaptics.device import paper_device
from cablehaptics.device.conformance import CHECKS, ConformanceError, Harness, run_conformance
from cablehaptics.simulation import SimulatedDevice

SPEC = paper_device()


def _make(**options):
    return lambda: SimulatedDevice(SPEC, plant=options.pop("plant", "lumped"), hand=None,
                                   **options)


@pytest.mark.parametrize("plant", ["lumped", "rigid"])
def test_simulated_device_passes_every_check(plant):
    dev = SimulatedDevice(SPEC, plant=plant)
    spec = dev.spec
    assert run_conformance(_make(plant=plant), dt=1e-3, spec=spec) == list(CHECKS)


class _FlippedRates(SimulatedDevice):
    """Reports rates with the wrong sign (positive winding in)."""

    def read_cable_velocities(self):
        return [-v for v in super().read_cable_velocities()]


class _Millimetres(SimulatedDevice):
    def read_cable_lengths(self):
        return [1000.0 * v for v in super().read_cable_lengths()]


class _PushingTorques(SimulatedDevice):
    """Takes a positive torque as paying out."""

    def command_torques(self, torques):
        top = 2 * self.spec.min_torque
        super().command_torques([top - t for t in torques])


class _NoZeroOnClose(SimulatedDevice):
    def close(self):
        held = self._commanded
        super().close()
        self._commanded = held


class _AcceptsNaN(SimulatedDevice):
    def command_torques(self, torques):
        super().command_torques([0.0 if math.isnan(t) else t for t in torques])


class _NotIdempotent(SimulatedDevice):
    def close(self):
        if self._closed:
            raise RuntimeError("closed twice")
        super().close()


@pytest.mark.parametrize(
    ("cls", "check"),
    [
        (_FlippedRates, "units"),
        (_Millimetres, "units"),
        (_PushingTorques, "signs"),
        (_NoZeroOnClose, "close_zero"),
        (_AcceptsNaN, "bad_commands"),
    ],
)
def test_a_broken_device_fails_its_check(cls, check):
    spec = SimulatedDevice(SPEC).spec
    harness = Harness(lambda: cls(SPEC, hand=None), 1e-3, spec)
    with pytest.raises(ConformanceError) as info:
        CHECKS[check](harness)
    assert info.value.check == check


def test_non_idempotent_close_is_caught():
    harness = Harness(lambda: _NotIdempotent(SPEC, hand=None), 1e-3, None)
    with pytest.raises(RuntimeError):
        CHECKS["close_twice"](harness)


def test_the_probe_overrides_the_devices_own_report():
    spec = SimulatedDevice(SPEC).spec
    harness = Harness(_make(), 1e-3, spec, probe=lambda dev: [0.3] * dev.n_cables)
    with pytest.raises(ConformanceError, match="hold"):
        CHECKS["close_zero"](harness)
