"""The device specification: geometry plus the reel, actuator, cable and sensor parameters.

Sign conventions for the drive train (stated once, used by the controller, the plant and drivers):

- The reel angle theta [rad] increases when the reel **pays cable out**, so the cable length is
  rho = rho_0 + radius * (theta - theta_0) and rho_dot = radius * theta_dot.
- A **positive motor torque winds the cable in**, that is, it pulls. In steady state a torque tau
  [N m] holds the cable at the tension t = tau / radius [N]. Tensions are positive when the cable
  pulls; a cable can never push, so t >= 0 always.
- The reel's equation of motion is therefore
  I theta_ddot = radius * t - tau - b theta_dot - tau_c sign(theta_dot)
  (the cable pulls cable off the drum, the motor winds it back on).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, replace
from importlib import resources
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from ..config import Table, in_range, load_toml
from ..errors import ConfigurationError
from ..kinematics.mechanism import Mechanism

__all__ = [
    "MAX_CABLES",
    "RANGES",
    "ActuatorSpec",
    "CableSpec",
    "DeviceSpec",
    "PlatformSpec",
    "ReelSpec",
    "SensorSpec",
    "load_device",
    "paper_device",
]


@dataclass(frozen=True)
class PlatformSpec:
    """The moving platform.

    Attributes:
        mass: Platform mass without the handle [kg].
    """

    mass: float = 0.25

    def __post_init__(self) -> None:
        _check("platform.mass", self.mass)


@dataclass(frozen=True)
class ReelSpec:
    """One reel (all reels are alike).

    Attributes:
        radius: Drum radius [m]; rho_dot = radius * theta_dot.
        rotor_inertia: Motor rotor plus drum inertia about the reel axis [kg m^2].
        viscous_friction: Viscous friction coefficient [N m s/rad].
        coulomb_friction: Coulomb (dry) friction torque [N m].
        encoder_counts_per_turn: Encoder counts per drum turn (after quadrature decoding).
    """

    radius: float = 0.02
    rotor_inertia: float = 6.0e-5
    viscous_friction: float = 2.0e-4
    coulomb_friction: float = 4.0e-3
    encoder_counts_per_turn: int = 16384

    def __post_init__(self) -> None:
        _check("reel.radius", self.radius)
        _check("reel.rotor_inertia", self.rotor_inertia)
        _check("reel.viscous_friction", self.viscous_friction)
        _check("reel.coulomb_friction", self.coulomb_friction)
        low, high, _ = RANGES["reel.encoder_counts_per_turn"]
        if (
            isinstance(self.encoder_counts_per_turn, bool)
            or not isinstance(self.encoder_counts_per_turn, int)
            or not low <= self.encoder_counts_per_turn <= high
        ):
            raise ConfigurationError(
                "reel.encoder_counts_per_turn", self.encoder_counts_per_turn,
                f"an integer between {low:g} and {high:g} (2^32; the plausible range)",
            )

    @property
    def length_per_count(self) -> float:
        """Cable length per encoder count [m]."""
        return 2.0 * math.pi * self.radius / self.encoder_counts_per_turn


@dataclass(frozen=True)
class ActuatorSpec:
    """The motors' limits.

    Attributes:
        max_torque: Largest winding torque a motor may be commanded [N m].
        min_tension: Least tension any cable is commanded [N]; tau_min = min_tension * radius.
    """

    max_torque: float = 2.0
    min_tension: float = 5.0

    def __post_init__(self) -> None:
        _check("actuator.max_torque", self.max_torque)
        _check("actuator.min_tension", self.min_tension)


@dataclass(frozen=True)
class CableSpec:
    """The cables.

    Attributes:
        max_stretch: Axial strain at the maximum tension (dimensionless); sets the axial stiffness
            EA = max_tension / max_stretch [N].
        linear_density: Mass per unit length [kg/m].
        damping_ratio: Damping ratio of the axial cable mode in simulation.
    """

    max_stretch: float = 0.005
    linear_density: float = 0.0015
    damping_ratio: float = 0.05

    def __post_init__(self) -> None:
        _check("cable.max_stretch", self.max_stretch)
        _check("cable.linear_density", self.linear_density)
        _check("cable.damping_ratio", self.damping_ratio)


@dataclass(frozen=True)
class SensorSpec:
    """The force sensor under the handle.

    Attributes:
        range: Largest force it reads on each axis [N]; beyond it the reading saturates.
        noise_std: Standard deviation of white noise on each axis [N].
        bias: Constant offset, base frame [N], 3 numbers.
        bandwidth: Cut-off of its first-order low-pass [Hz].
        handle_mass: Mass of the handle above the sensor [kg]; the sensor reads the hand's force
            minus handle_mass times the platform's acceleration.
    """

    range: float = 200.0
    noise_std: float = 0.05
    bias: tuple[float, float, float] = (0.0, 0.0, 0.0)
    bandwidth: float = 500.0
    handle_mass: float = 0.05

    def __post_init__(self) -> None:
        _check("sensor.range", self.range)
        _check("sensor.noise_std", self.noise_std)
        _check("sensor.bandwidth", self.bandwidth)
        _check("sensor.handle_mass", self.handle_mass)
        b = tuple(self.bias)
        if len(b) != 3 or not all(
            isinstance(v, int | float) and not isinstance(v, bool) and math.isfinite(v)
            and abs(v) <= self.range for v in b
        ):
            raise ConfigurationError(
                "sensor.bias", self.bias, f"3 finite numbers within +-range = {self.range:g} [N]"
            )
        object.__setattr__(self, "bias", tuple(float(v) for v in b))


@dataclass(frozen=True)
class DeviceSpec:
    """Everything known about one device.

    Attributes:
        mechanism: Geometry and kinematics (anchors a_i and attachments r_i).
        initial_lengths: Cable lengths rho_i0 at encoder initialisation [m], shape (m,), or
            ``None`` if unknown (before calibration).
        platform, reel, actuator, cable, sensor: The component parameters.
        name: A label for reports.
        encoder_signs: One sign per cable, +1 if its encoder reading (counts or reel angle)
            grows as the cable pays out, -1 if it shrinks; ``None`` means all +1 (the
            convention of the module docstring). TOML: ``reel.encoder_signs``.
    """

    mechanism: Mechanism
    initial_lengths: NDArray[np.float64] | None = None
    platform: PlatformSpec = field(default_factory=PlatformSpec)
    reel: ReelSpec = field(default_factory=ReelSpec)
    actuator: ActuatorSpec = field(default_factory=ActuatorSpec)
    cable: CableSpec = field(default_factory=CableSpec)
    sensor: SensorSpec = field(default_factory=SensorSpec)
    name: str = "device"
    encoder_signs: tuple[int, ...] | None = None

    def __post_init__(self) -> None:
        if self.encoder_signs is None:
            object.__setattr__(self, "encoder_signs", (1,) * self.n_cables)
        signs = tuple(self.encoder_signs)
        if len(signs) != self.n_cables or any(
            isinstance(v, bool) or v not in (1, -1) for v in signs
        ):
            raise ConfigurationError(
                "reel.encoder_signs", list(signs), f"{self.n_cables} signs, each 1 or -1"
            )
        object.__setattr__(self, "encoder_signs", tuple(int(v) for v in signs))
        if self.initial_lengths is not None:
            rho = np.asarray(self.initial_lengths, dtype=float)
            if rho.shape != (self.n_cables,) or not np.all(np.isfinite(rho)) or np.any(rho <= 0):
                raise ConfigurationError(
                    "geometry.initial_lengths",
                    np.asarray(self.initial_lengths).tolist(),
                    f"{self.n_cables} positive lengths [m], one per cable",
                )
            rho.setflags(write=False)
            object.__setattr__(self, "initial_lengths", rho)
        if self.actuator.min_tension >= self.max_tension:
            raise ConfigurationError(
                "actuator.min_tension",
                self.actuator.min_tension,
                f"less than the maximum tension max_torque / radius = {self.max_tension:g} N",
            )

    # ------------------------------------------------------------------ derived values
    @property
    def n_cables(self) -> int:
        """Number of cables m."""
        return self.mechanism.n_cables

    @property
    def max_tension(self) -> float:
        """Largest cable tension the motors can hold, max_torque / radius [N]."""
        return self.actuator.max_torque / self.reel.radius

    @property
    def min_torque(self) -> float:
        """tau_min of eq. (23): the winding torque that holds the minimum tension [N m]."""
        return self.actuator.min_tension * self.reel.radius

    @property
    def cable_stiffness_ea(self) -> float:
        """Axial stiffness EA of every cable [N]: strain = tension / EA."""
        return self.max_tension / self.cable.max_stretch

    def home_position(self) -> NDArray[np.float64]:
        """Platform position at encoder initialisation [m], base frame, from initial_lengths.

        Raises:
            ConfigurationError: If the spec has no initial lengths.
        """
        if self.initial_lengths is None:
            raise ConfigurationError(
                "geometry.initial_lengths", None,
                "the initial cable lengths rho_i0 [m] in the device file, needed to run: they "
                "locate the pose where the encoders were initialised; get them from calibration "
                "(cablehaptics calibrate MEASUREMENTS.csv --visits VISITS.csv --device FILE "
                "--write-device calibrated.toml) and run with --device calibrated.toml",
            )
        return self.mechanism.forward_kinematics(self.initial_lengths)

    def with_geometry(
        self, anchors: ArrayLike, initial_lengths: ArrayLike | None = None
    ) -> DeviceSpec:
        """A copy with new anchors (and initial lengths), for example after calibration."""
        mech = Mechanism(anchors, self.mechanism.attachments)
        return replace(self, mechanism=mech, initial_lengths=initial_lengths)

    # ------------------------------------------------------------------ I/O
    @classmethod
    def from_dict(cls, data: Any, source: str | None = None) -> DeviceSpec:
        """Build and validate a spec from parsed TOML (see ``data/paper_device.toml``).

        Raises:
            ConfigurationError: Naming the first bad field.
        """
        root = Table(data, "", source)
        name = root.string("name", "device")
        geo = root.table("geometry", required=True)
        anchors = geo.matrix("anchors", unit="m", limit=MAX_ANCHOR_COORDINATE,
                             max_rows=MAX_CABLES)
        attachments = geo.matrix("attachments", unit="m", limit=MAX_ATTACHMENT_COORDINATE,
                                 max_rows=MAX_CABLES)
        lengths = geo.raw("initial_lengths", None)
        if lengths is not None:
            lengths = geo.vector("initial_lengths", length=len(anchors), unit="m",
                                 limit=2.0 * math.sqrt(3.0) * MAX_ANCHOR_COORDINATE)
        geo.finish()
        try:
            mech = Mechanism(anchors, attachments)
        except ConfigurationError as exc:
            raise ConfigurationError(
                f"geometry.{exc.field}", exc.value, exc.expected, source=source
            ) from None
        parts: dict[str, Any] = {}
        signs = None
        for key, kind, fields in _SECTIONS:
            t = root.table(key)
            t.expect(*(f for f, _ in fields), *(("encoder_signs",) if key == "reel" else ()))
            values = {}
            if key == "reel" and t.has("encoder_signs"):
                raw_signs = t.raw("encoder_signs")
                if (
                    not isinstance(raw_signs, list)
                    or len(raw_signs) != len(anchors)
                    or any(isinstance(v, bool) or v not in (1, -1) for v in raw_signs)
                ):
                    raise t.error(
                        "encoder_signs", raw_signs, f"{len(anchors)} signs, each 1 or -1"
                    )
                signs = tuple(int(v) for v in raw_signs)
            for fname, unit in fields:
                if not t.has(fname):
                    continue
                if fname == "encoder_counts_per_turn":
                    values[fname] = t.integer(fname, minimum=1)
                elif fname == "bias":
                    values[fname] = t.vector(fname, unit=unit)
                else:
                    values[fname] = t.number(fname, unit=unit)
            t.finish()
            try:
                parts[key] = kind(**values)
            except ConfigurationError as exc:
                raise ConfigurationError(
                    exc.field, exc.value, exc.expected, source=source
                ) from None
        root.expect("name", "geometry", *(key for key, _, _ in _SECTIONS))
        root.finish()
        try:
            spec = cls(mechanism=mech, initial_lengths=lengths, name=name, encoder_signs=signs,
                       **parts)
        except ConfigurationError as exc:
            raise ConfigurationError(exc.field, exc.value, exc.expected, source=source) from None
        spec.check_initial_lengths(source=source)
        return spec

    def check_initial_lengths(self, *, source: str | None = None, tolerance: float = 2e-3) -> None:
        """Raise if no platform position has the initial lengths (within ``tolerance`` [m] RMS).

        The initial lengths rho_i0 must be the lengths of one pose, the one at which the encoders
        were initialised; lengths measured by hand or copied from another device usually are not.

        Raises:
            ConfigurationError: Naming ``geometry.initial_lengths``, the forward-kinematics
                residual and where correct values come from.
        """
        if self.initial_lengths is None:
            return
        from ..errors import KinematicsError

        try:  # one solve: plain Python, so that loading a device never starts numba
            self.mechanism.solve_forward_kinematics(
                self.initial_lengths, max_residual=tolerance, compiled=False
            )
            return
        except KinematicsError as exc:
            residual = exc.residual
        shown = "" if residual is None else f" (the best fit misses them by {residual:.3g} m RMS)"
        raise ConfigurationError(
            "geometry.initial_lengths",
            self.initial_lengths.tolist(),
            f"the cable lengths of one platform position for these anchors and attachments"
            f"{shown}; get them from calibration: cablehaptics calibrate ... --write-device",
            source=source,
        )

    def to_dict(self) -> dict[str, Any]:
        """The spec as plain data, the inverse of :meth:`from_dict`."""
        geometry: dict[str, Any] = {
            "anchors": self.mechanism.anchors.tolist(),
            "attachments": self.mechanism.attachments.tolist(),
        }
        if self.initial_lengths is not None:
            geometry["initial_lengths"] = self.initial_lengths.tolist()
        out: dict[str, Any] = {"name": self.name, "geometry": geometry}
        for key, _kind, fields in _SECTIONS:
            part = getattr(self, key)
            out[key] = {
                f: (list(getattr(part, f)) if f == "bias" else getattr(part, f)) for f, _ in fields
            }
        if any(v != 1 for v in self.encoder_signs):
            out["reel"]["encoder_signs"] = list(self.encoder_signs)
        return out

    def to_toml_text(self) -> str:
        """The spec as device TOML text, loadable by :func:`load_device`."""
        import tomli_w

        return tomli_w.dumps(self.to_dict())

    def to_toml(self, path: str | Path) -> None:
        """Write the spec as a device TOML file (atomically), loadable by :func:`load_device`."""
        from ..files import atomic_write_text

        atomic_write_text(path, self.to_toml_text())


_SECTIONS = (
    ("platform", PlatformSpec, (("mass", "kg"),)),
    (
        "reel",
        ReelSpec,
        (
            ("radius", "m"),
            ("rotor_inertia", "kg m^2"),
            ("viscous_friction", "N m s/rad"),
            ("coulomb_friction", "N m"),
            ("encoder_counts_per_turn", ""),
        ),
    ),
    ("actuator", ActuatorSpec, (("max_torque", "N m"), ("min_tension", "N"))),
    (
        "cable",
        CableSpec,
        (("max_stretch", ""), ("linear_density", "kg/m"), ("damping_ratio", "")),
    ),
    (
        "sensor",
        SensorSpec,
        (
            ("range", "N"),
            ("noise_std", "N"),
            ("bias", "N"),
            ("bandwidth", "Hz"),
            ("handle_mass", "kg"),
        ),
    ),
)


def load_device(path: str | Path) -> DeviceSpec:
    """Load and validate a device spec from a TOML file.

    Raises:
        ConfigurationError: If the file is missing, malformed, or a field is missing or invalid;
            the message names the file and the field.
    """
    return DeviceSpec.from_dict(load_toml(path), source=str(path))


def paper_device() -> DeviceSpec:
    """The paper's device: Table I anchors, Table II initial lengths, and documented defaults."""
    text = resources.files("cablehaptics").joinpath("data/paper_device.toml").read_text()
    import tomllib

    return DeviceSpec.from_dict(tomllib.loads(text), source="paper_device.toml")


#: Largest |coordinate| of an anchor [m] (cable robots span up to hundreds of metres).
MAX_ANCHOR_COORDINATE = 1000.0
#: Largest |coordinate| of an attachment point on the platform [m].
MAX_ATTACHMENT_COORDINATE = 10.0
#: Most cables a device may have (memory of the workspace and calibration grows with m^2 .. m^3).
MAX_CABLES = 64

#: Plausible range of every scalar device field: (lowest, highest, unit), both included. Values
#: outside are refused as typos or wrong units (a reel of 1e-300 m, a sensor of 1e300 Hz); the
#: table of docs/device-file.md is this one.
RANGES: dict[str, tuple[float, float, str]] = {
    "platform.mass": (1e-4, 100.0, "kg"),
    "reel.radius": (1e-3, 1.0, "m"),
    "reel.rotor_inertia": (1e-10, 10.0, "kg m^2"),
    "reel.viscous_friction": (0.0, 10.0, "N m s/rad"),
    "reel.coulomb_friction": (0.0, 100.0, "N m"),
    "reel.encoder_counts_per_turn": (1, 2**32, ""),
    "actuator.max_torque": (1e-4, 1000.0, "N m"),
    "actuator.min_tension": (0.0, 10000.0, "N"),
    "cable.max_stretch": (1e-7, 0.2, ""),
    "cable.linear_density": (0.0, 1.0, "kg/m"),
    "cable.damping_ratio": (0.0, 10.0, ""),
    "sensor.range": (1e-3, 1e5, "N"),
    "sensor.noise_std": (0.0, 100.0, "N"),
    "sensor.bandwidth": (0.1, 1e5, "Hz"),
    "sensor.handle_mass": (0.0, 10.0, "kg"),
}
def _check(name: str, value: Any) -> None:
    low, high, unit = RANGES[name]
    in_range(name, value, low, high, unit)
