"""The ``[hardware]`` section of a hardware TOML file, for the ``hardware`` backend.

::

    [hardware]
    backend = "hardware"
    realtime = true             # pace the loop to the wall clock (false only against the
                                # emulator, whose physics advances one period per SYNC)
    sensor_lockstep = false     # wait each period for the sensor record sent after the SYNC
                                # (the emulator sends one per step); false: take the newest
    sensor_timeout = 0.005      # longest wait for that record [s]
    velocity = "drive"          # cable rates from the drives' velocity ("drive") or from the
                                # difference of successive positions ("encoder")
    ramp_time = 0.2             # deactivation: ramp to the least tension over this [s]
    torque_tolerance = 0.04     # [N m] a drive whose reported torque differs from both its
    torque_periods = 3          # last two commands by more, this many periods running, is
                                # stuck: every drive is quick-stopped (when the drives report
                                # their torque: CiA 402 torque actual 0x6077)
    pipeline = true             # send torques + SYNC at the end of a period and take the
                                # answers at the next one's readings (the wait on the wire
                                # overlaps the sleep; same readings); false: wait in advance
    home = "activation"         # encoder offsets taken at activation with the handle held at
                                # home, or the path of a home file written by `cablehaptics home`
    initial_lengths = [...]     # rho_i0 at home [m]; default: the device file's
    [hardware.sensor]           # type = "netft": cablehaptics.drivers.netft.NetFtConfig
    [hardware.drives]           # type = "cia402" or "odrive": the drive driver's Config

The sensor and drive tables are parsed by their driver modules' ``Config.from_table``; the
driver modules are imported only here, when a hardware device is opened.
"""

from __future__ import annotations

import importlib
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from ..config import Table, load_toml
from ..errors import ConfigurationError

__all__ = ["DRIVE_TYPES", "SENSOR_TYPES", "HardwareConfig", "read_home_file",
           "write_home_file"]

#: Sensor drivers by ``[hardware.sensor] type``: (module, config class, driver class).
SENSOR_TYPES: dict[str, tuple[str, str, str]] = {
    "netft": ("cablehaptics.drivers.netft", "NetFtConfig", "NetFtSensor"),
}
#: Drive drivers by ``[hardware.drives] type``: (module, config class, driver class).
DRIVE_TYPES: dict[str, tuple[str, str, str]] = {
    "cia402": ("cablehaptics.drivers.cia402", "Cia402Config", "Cia402Drives"),
    "odrive": ("cablehaptics.drivers.odrive", "OdriveConfig", "OdriveDrives"),
}


@dataclass
class HardwareConfig:
    """The parsed ``[hardware]`` section (see the module docstring).

    Attributes:
        realtime, sensor_lockstep, sensor_timeout [s], velocity, ramp_time [s], home,
        initial_lengths [m] or ``None``, torque_tolerance [N m] (``None``: 2 % of the
        device's largest torque), torque_periods: the device's own keys.
        sensor_type, drive_type: The driver names.
        sensor, drives: The drivers' parsed configurations.
        source: The file, or ``None``.
    """

    realtime: bool
    sensor_lockstep: bool
    sensor_timeout: float
    velocity: str
    ramp_time: float
    home: str
    initial_lengths: tuple[float, ...] | None
    sensor_type: str
    drive_type: str
    sensor: Any
    drives: Any
    source: str | None = None
    torque_tolerance: float | None = None
    torque_periods: int = 3
    pipeline: bool = True

    @classmethod
    def from_table(cls, table: Table, *, reel_radius: float = 0.02, rate: float = 1000.0
                   ) -> HardwareConfig:
        """Parse the section; unknown keys are rejected.

        Args:
            table: The ``[hardware]`` table.
            reel_radius: The device spec's drum radius [m] (the drives' default).
            rate: The session's control rate [Hz] (the drives' default).

        Raises:
            ConfigurationError: Naming the file, the field, the value and what was expected.
            DriverNotAvailableError: A driver module's import failed for a missing library.
        """
        table.string("backend", "hardware")
        realtime = _boolean(table, "realtime", True)
        lockstep = _boolean(table, "sensor_lockstep", False)
        timeout = table.number("sensor_timeout", 0.005, unit="s", minimum=0,
                               exclusive_minimum=True)
        velocity = table.string("velocity", "drive", choices=("drive", "encoder"))
        ramp = table.number("ramp_time", 0.2, unit="s", minimum=0)
        tolerance = (table.number("torque_tolerance", 0.04, unit="N m", minimum=0.0,
                                  exclusive_minimum=True)
                     if table.has("torque_tolerance") else None)
        periods = table.integer("torque_periods", 3, minimum=1)
        pipeline = _boolean(table, "pipeline", True)
        home = table.string("home", "activation")
        rho0 = None
        if table.has("initial_lengths"):
            raw = table.raw("initial_lengths")
            if not isinstance(raw, list) or not raw:
                raise table.error("initial_lengths", raw, "a list of cable lengths [m]")
            rho0 = table.vector("initial_lengths", length=len(raw), unit="m")
            if min(rho0) <= 0:
                raise table.error("initial_lengths", raw, "positive lengths [m]")
        sensor_t = table.table("sensor", required=True)
        drives_t = table.table("drives", required=True)
        sensor_type = sensor_t.data.get("type", "netft")
        drive_type = drives_t.data.get("type", "cia402")
        sensor_cfg = _driver_config(sensor_t, sensor_type, SENSOR_TYPES)
        drive_cfg = _driver_config(drives_t, drive_type, DRIVE_TYPES,
                                   reel_radius=reel_radius, rate=rate, velocity=velocity)
        table.finish()
        return cls(realtime, lockstep, timeout, velocity, ramp, home, rho0, sensor_type,
                   drive_type, sensor_cfg, drive_cfg, table.source,
                   torque_tolerance=tolerance, torque_periods=periods, pipeline=pipeline)

    def build_drivers(self) -> tuple[Any, Any]:
        """New (unopened) sensor and drive drivers of this configuration."""
        sensor_cls = _attr(SENSOR_TYPES[self.sensor_type], 2)
        drive_cls = _attr(DRIVE_TYPES[self.drive_type], 2)
        return sensor_cls(self.sensor), drive_cls(self.drives)

    def home_path(self) -> Path | None:
        """The home file, resolved against the hardware file's folder, or ``None``."""
        if self.home == "activation":
            return None
        p = Path(self.home)
        if not p.is_absolute() and self.source is not None:
            p = Path(self.source).parent / p
        return p


def _boolean(table: Table, key: str, default: bool) -> bool:
    value = table.raw(key, default)
    if not isinstance(value, bool):
        raise table.error(key, value, "true or false")
    return value


def _attr(entry: tuple[str, str, str], index: int) -> Any:
    from ..device.backends import _missing

    try:
        module = importlib.import_module(entry[0])
    except ImportError as exc:
        raise _missing("hardware", exc) from None
    return getattr(module, entry[index])


def _driver_config(table: Table, kind: Any, types: dict[str, tuple[str, str, str]],
                   **defaults: Any) -> Any:
    if not isinstance(kind, str) or kind not in types:
        raise table.error("type", kind, f"one of {list(types)}")
    return _attr(types[kind], 1).from_table(table, **defaults)


def write_home_file(path: str | Path, initial_lengths: Any, offsets: Any, *,
                    note: str = "") -> Path:
    """Write a home file: the cable lengths at home rho_i0 [m] and the drives' payouts there
    [m] (the encoder offsets). Written whole to a temporary file, then renamed.

    Raises:
        ConfigurationError: The file cannot be written.
    """
    import tomli_w

    p = Path(path)
    data = {"home": {"initial_lengths": [float(v) for v in initial_lengths],
                     "payout_offsets": [float(v) for v in offsets]}}
    if note:
        data["home"]["note"] = note
    tmp = p.with_name(p.name + ".tmp")
    try:
        tmp.write_text(tomli_w.dumps(data))
        tmp.replace(p)
    except OSError as exc:
        raise ConfigurationError("home file", str(p), f"a writable path ({exc.strerror})") from None
    return p


def read_home_file(path: str | Path, n: int) -> tuple[tuple[float, ...], tuple[float, ...]]:
    """``(initial_lengths, payout_offsets)`` of a home file, n of each.

    Raises:
        ConfigurationError: Missing file, malformed TOML or wrong sizes.
    """
    root = Table(load_toml(path), "", str(path))
    home = root.table("home", required=True)
    rho0 = home.vector("initial_lengths", length=n, unit="m")
    offsets = home.vector("payout_offsets", length=n, unit="m")
    home.string("note", "")
    home.finish()
    root.finish()
    return rho0, offsets
