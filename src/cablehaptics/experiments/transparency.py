"""Felt stiffness: how stiff a virtual wall is on the TRUE handle, not in the controller's belief.

The press test. A force hand (a pure force source, :meth:`HandModel.pushing`) rests on the handle
at the home pose, 2 mm above a horizontal virtual floor (a penalty
:class:`~cablehaptics.environment.Plane` of stiffness K_w and damping c_w), and presses straight
down: the force ramps to 10 N, is held, ramps to 30 N, is held. The felt stiffness is the change of
the hand force over the change of the true handle height between the two holds (the last 40 % of
each, :func:`~cablehaptics.experiments.metrics.felt_stiffness`); the virtual stiffness is the same
ratio with the height that forward kinematics of the encoders reports, which is what the
controller renders (K_w by construction). The passivity observer (energy into the device over
its port, :func:`~cablehaptics.experiments.metrics.port_energy`, from the true hand force and
handle velocity) is recorded from the first contact on, and so are the least true cable tension and
the largest error of forward kinematics.

Without stretch compensation the encoders cannot see the cables stretch: the felt wall is K_w in
series with the structure stiffness along z (:func:`~cablehaptics.kinematics.structure_stiffness`,
about 24 kN/m at home on the paper device), which this test reproduces.
"""

from __future__ import annotations

import functools
import math
from dataclasses import asdict, dataclass, replace
from typing import Any

import numpy as np

from ..errors import CableHapticsError, ConfigurationError
from .metrics import felt_stiffness, port_energy

__all__ = [
    "FeltStiffness",
    "ForceReversal",
    "felt_stiffness_table",
    "measure_felt_stiffness",
    "measure_force_reversal",
    "scaled_ea_spec",
]

#: Floor gap below the home pose [m]; the two force levels [N]; ramp and hold lengths [s].
_GAP = 0.002
_FORCES = (10.0, 30.0)
_RAMP = 0.15
_HOLD = 0.35
#: Where the compensation's tension estimate may come from (``tension_source``).
_TENSION_SOURCES = ("filter", "observer", "truth")


@dataclass(frozen=True)
class FeltStiffness:
    """One press test.

    Attributes:
        virtual: The wall stiffness asked, K_w [N/m].
        felt: Force change over true displacement change between the two holds [N/m].
        rendered: The same over the displacement forward kinematics reported [N/m].
        ratio: felt / virtual.
        stable: Whether the run stayed bounded, passive (energy >= -tolerance, felt > 0) and
            still.
        min_energy: Least port energy counted from the first contact [J] (0 if never negative).
        min_tension: Least true cable tension over the whole run [N].
        max_fk_error: Largest |FK position - true position| over the run [m].
        ripple: RMS of the true height around its mean in the last hold [m].
    """

    virtual: float
    felt: float
    rendered: float
    ratio: float
    stable: bool
    min_energy: float
    min_tension: float
    max_fk_error: float
    ripple: float


@functools.cache
def _paper_device():
    """The paper's device, read once (a Z-width map runs the press test in every cell; the
    spec is frozen and nothing here changes it)."""
    from ..device.spec import paper_device

    return paper_device()


def scaled_ea_spec(spec, factor: float):
    """The spec with the cables' EA multiplied by ``factor`` (max_stretch divided by it)."""
    return replace(spec, cable=replace(spec.cable, max_stretch=spec.cable.max_stretch / factor))


def _true_spec(nominal, factor: float):
    """The simulated cables' spec: :func:`scaled_ea_spec`, or ``nominal`` itself at factor 1
    (the same floats, without building a copy in every cell of a sweep)."""
    return nominal if factor == 1.0 else scaled_ea_spec(nominal, factor)


def measure_felt_stiffness(
    stiffness: float,
    *,
    damping: float = 50.0,
    mass: float = 0.5,
    plant: str = "lumped",
    controller_options: dict[str, Any] | None = None,
    true_ea_factor: float = 1.0,
    energy_tolerance: float = 0.01,
    ripple_tolerance: float = 2.0e-5,
    seed: int = 0,
    tension_source: str = "filter",
) -> FeltStiffness:
    """Press 10 N then 30 N into a floor of stiffness K_w; the felt and rendered stiffness.

    Args:
        stiffness: Wall stiffness K_w [N/m].
        damping: Wall damping c_w [N s/m].
        mass: Virtual mass m_p of the admittance model [kg].
        plant: ``"lumped"`` or ``"rigid"``.
        controller_options: Extra ``AdmittanceController`` keywords (``stretch_compensation``,
            ``feedforward``, ...).
        true_ea_factor: The simulated cables' EA is the spec's times this: the controller keeps
            the spec's value, so 1.3 means the controller under-estimates EA by 1 - 1/1.3.
        energy_tolerance: Passivity observer tolerance [J].
        ripple_tolerance: Largest RMS height ripple in the last hold counted as still [m].
        seed: Sensor noise seed.
        tension_source: Where the stretch compensation's tension estimate comes from:
            ``"filter"`` (the controller's own, the sensor's static distribution low-passed),
            ``"observer"`` (the drum-equation Kalman filter of
            :class:`~cablehaptics.control.stretch_observer.DrumTensionObserver`, set before
            every step) or ``"truth"`` (the plant's true tensions: not a controller, the bound
            of what any estimate can give). The last two turn the compensation on.
    """
    from ..environment import Plane, Scene
    from ..simulation import HandModel, SimulatedDevice
    from .recording import record_closed_loop

    if tension_source not in _TENSION_SOURCES:
        raise ConfigurationError("tension_source", tension_source,
                                 f"one of {list(_TENSION_SOURCES)}")
    nominal = _paper_device()
    start = nominal.home_position()
    floor_z = float(start[2]) - _GAP
    wall = Plane((0.0, 0.0, floor_z), (0.0, 0.0, 1.0), stiffness=stiffness, damping=damping,
                 name="floor")
    scene = Scene([wall], mass=mass, damping=4.0, name="floor")
    f1, f2 = _FORCES
    t1 = _RAMP
    t2 = t1 + _HOLD
    t3 = t2 + _RAMP
    t4 = t3 + _HOLD
    hand = HandModel.pushing([(0.0, (0.0, 0.0, 0.0)), (t1, (0.0, 0.0, -f1)),
                              (t2, (0.0, 0.0, -f1)), (t3, (0.0, 0.0, -f2)),
                              (t4, (0.0, 0.0, -f2))])
    from ..control import AdmittanceController

    nan = math.nan
    failed = FeltStiffness(stiffness, nan, nan, nan, False, nan, nan, nan, nan)
    try:
        true_spec = _true_spec(nominal, true_ea_factor)
        device = SimulatedDevice(true_spec, plant=plant, hand=hand, start_position=start,
                                 seed=seed)
        # the controller's spec: the nominal one with the encoders' start lengths (the
        # device's own when its cables are the nominal ones)
        spec = (device.spec if true_spec is nominal
                else replace(nominal, initial_lengths=device.spec.initial_lengths))
        options = dict(controller_options or {})
        if tension_source != "filter":
            options["stretch_compensation"] = True
        ctrl = AdmittanceController(spec, scene, **options)
        ctrl.reset(start)
        ctrl = _with_tension_source(ctrl, device, tension_source)

        def stop(t: np.ndarray, position: np.ndarray, penetration: np.ndarray) -> np.ndarray:
            far = np.abs(position[:, 2] - floor_z) > 0.2
            return (penetration > 0.05) | far  # type: ignore[no-any-return]

        rec = record_closed_loop(device, ctrl, t4, dt=1e-3, stop_rows=stop)
    except (CableHapticsError, FloatingPointError, OverflowError, ValueError):
        return failed
    n = len(rec)
    if n < round(t4 / 1e-3) or not np.all(np.isfinite(rec.true_position)):
        return failed
    dt = rec.dt
    hold = round(0.4 * _HOLD / dt)
    first = slice(round(t2 / dt) - hold, round(t2 / dt))
    second = slice(n - hold, n)
    push = -rec.hand_force[:, 2]
    felt = felt_stiffness(push, -rec.true_position[:, 2], first, second)
    rendered = felt_stiffness(push, -rec.position[:, 2], first, second)
    energy = port_energy(rec.time, rec.hand_force, rec.true_velocity)
    touching = np.nonzero(rec.in_contact)[0]
    c = int(touching[0]) if touching.size else 0
    min_energy = float(min(0.0, (energy[c:] - energy[c]).min()))
    ripple = float(np.std(rec.true_position[second, 2]))
    fk_error = float(np.linalg.norm(rec.position - rec.true_position, axis=1).max())
    # a wall that gives way backward as the push grows (felt < 0: over-compensation) returns the
    # work of the push: not a passive rendering, however little energy it is
    stable = (min_energy >= -energy_tolerance and ripple <= ripple_tolerance
              and float(rec.penetration.max()) < 0.05 and felt > 0.0)
    return FeltStiffness(
        stiffness, felt, rendered, felt / stiffness, bool(stable), min_energy,
        float(np.nanmin(rec.tensions)), fk_error, ripple,
    )


class _SourcedController:
    """A controller whose tension estimate is set from outside before every step (the
    ``tension_source`` of :func:`measure_felt_stiffness`); it runs period by period."""

    def __init__(self, ctrl: Any, estimate: Any) -> None:
        self._ctrl = ctrl
        self._estimate = estimate

    def step(self, lengths, rates, force):
        self._ctrl.tension_estimate = self._estimate(lengths)
        out = self._ctrl.step(lengths, rates, force)
        self._torques = out.torques
        return out


def _with_tension_source(ctrl: Any, device: Any, source: str) -> Any:
    """``ctrl``, or a wrapper setting its tension estimate from ``source`` every period."""
    if source == "filter":
        return ctrl
    if source == "truth":
        return _SourcedController(ctrl, lambda lengths: device.diagnostics()["tensions"])
    from ..control.stretch_observer import DrumTensionObserver

    observer = DrumTensionObserver(ctrl.spec, ctrl.dt)
    observer.reset(device.read_cable_lengths(), ctrl.tension_estimate)
    wrapper = _SourcedController(ctrl, None)
    wrapper._torques = None

    def estimate(lengths):
        if wrapper._torques is None:  # the first period: nothing commanded yet
            return observer.tensions
        return observer.update(lengths, wrapper._torques)

    wrapper._estimate = estimate
    return wrapper


def felt_stiffness_table(stiffnesses, **options: Any) -> list[dict[str, Any]]:
    """:func:`measure_felt_stiffness` for each K_w [N/m], as dicts (for metrics.json)."""
    return [asdict(measure_felt_stiffness(float(k), **options)) for k in stiffnesses]


@dataclass(frozen=True)
class ForceReversal:
    """One force-reversal test.

    Attributes:
        max_fk_error: Largest |FK position - true position| after the start settled [m].
        min_tension: Least true cable tension after the start settled [N].
        stable: Whether the run stayed bounded and between the plates.
    """

    max_fk_error: float
    min_tension: float
    stable: bool


def measure_force_reversal(
    force: float = 30.0,
    *,
    stiffness: float = 5.0e4,
    plant: str = "lumped",
    controller_options: dict[str, Any] | None = None,
    seed: int = 0,
) -> ForceReversal:
    """A force hand presses the handle down onto a floor, up against a ceiling, down again.

    The floor (normal +z) and the ceiling (normal -z) are virtual planes of stiffness K_w through
    the home pose (a two-sided wall holding the handle's height); the hand's force goes -F, +F,
    -F along z (ramps of 0.1 s, holds of 0.25 s), so every cable's tension swings by tens of
    newtons. The figure is the
    largest error of the controller's forward kinematics against the true handle position.

    Args:
        force: F [N].
        stiffness: K_w [N/m] of both plates.
        plant: ``"lumped"`` or ``"rigid"``.
        controller_options: Extra ``AdmittanceController`` keywords.
        seed: Sensor noise seed.
    """
    from ..control import AdmittanceController
    from ..device.spec import paper_device
    from ..environment import Plane, Scene
    from ..simulation import HandModel, SimulatedDevice
    from .recording import record_closed_loop

    spec0 = paper_device()
    start = spec0.home_position()
    z = float(start[2])
    plates = [
        Plane((0.0, 0.0, z), (0.0, 0.0, 1.0), stiffness=stiffness, damping=50.0,
              name="floor"),
        Plane((0.0, 0.0, z), (0.0, 0.0, -1.0), stiffness=stiffness, damping=50.0,
              name="ceiling"),
    ]
    # The paper's penalty law: the two plates share one plane (a proxy could not sit between
    # two opposite constraints on it).
    scene = Scene(plates, mass=0.5, damping=4.0, name="plates", rendering="penalty")
    ramp, hold = 0.1, 0.25
    times, values, t = [0.0], [0.0], 0.0
    for f in (-force, force, -force):
        t += ramp
        times.append(t)
        values.append(f)
        t += hold
        times.append(t)
        values.append(f)
    hand = HandModel.pushing([(ti, (0.0, 0.0, fi)) for ti, fi in zip(times, values, strict=True)])
    device = SimulatedDevice(spec0, plant=plant, hand=hand, start_position=start, seed=seed)
    spec = device.spec
    ctrl = AdmittanceController(spec, scene, **(controller_options or {}))
    ctrl.reset(start)
    rec = record_closed_loop(device, ctrl, t, dt=1e-3)
    settled = slice(round(0.05 / rec.dt), len(rec))
    error = np.linalg.norm(rec.position - rec.true_position, axis=1)[settled]
    inside = bool(np.all(np.abs(rec.true_position[:, 2] - z) < 0.02))
    return ForceReversal(float(error.max()), float(np.nanmin(rec.tensions[settled])), inside)

