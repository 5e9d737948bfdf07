"""The registry of device backends and :func:`open_device`.

In the spirit of python-can's ``BACKENDS`` and ``can.Bus(interface=...)``: a backend name maps to
``(module, attribute)``, imported only when that backend is asked for, so ``import cablehaptics``
never imports a hardware library. Other packages add backends through the entry-point group
``cablehaptics.devices`` (``[project.entry-points."cablehaptics.devices"]`` in their
``pyproject.toml``: ``mydevice = "mypackage.device:open_my_device"``).

A backend's attribute is a *factory*: either a callable, or a class with a ``from_config``
classmethod, called as ``factory(table, spec=spec, dt=dt, **context)`` with

- ``table``: the ``[hardware]`` section as a :class:`~cablehaptics.config.Table` (the backend reads
  its keys and calls ``table.finish()`` so that misspelt keys are rejected);
- ``spec``: the :class:`~cablehaptics.device.DeviceSpec` the controller uses (its
  ``initial_lengths`` are the cable lengths at home, rho_i0);
- ``dt``: the control period [s];
- ``context``: what the session knows and a simulated backend needs (``plant``, ``hand``,
  ``seed``, ``start_position``, ``device_options``); a hardware backend ignores it.

It returns a :class:`~cablehaptics.device.Device` ready for the loop (a hardware device:
connected, mapping checked, sensor tared; it enables its drives at zero torque at its first
reading, the loop's first period).

The hardware configuration file::

    [hardware]
    backend = "hardware"      # a name of BACKENDS or of an entry point; "simulated" is the
                              # simulated device (keys: plant, seed, rigid_backend, substeps)
    [hardware.sensor]  ...    # see docs/hardware.md
    [hardware.drives]  ...
"""

from __future__ import annotations

import importlib
from collections.abc import Callable, Mapping
from pathlib import Path
from typing import Any

from ..config import Table, load_toml
from ..errors import ConfigurationError, DriverNotAvailableError
from .interface import Device

__all__ = ["BACKENDS", "ENTRY_POINT_GROUP", "backend_names", "load_backend", "open_device",
           "read_hardware_config"]

#: Built-in backends: name -> (module, attribute), imported only when asked for.
BACKENDS: dict[str, tuple[str, str]] = {
    "simulated": ("cablehaptics.device.backends", "open_simulated"),
    "hardware": ("cablehaptics.drivers.hardware_device", "HardwareDevice"),
}

#: The entry-point group through which other packages add backends.
ENTRY_POINT_GROUP = "cablehaptics.devices"

#: What installs the libraries a module's import needs, by top-level package name.
_EXTRAS = {"can": "hardware", "canopen": "hardware", "mujoco": "rigid"}


def _entry_points() -> dict[str, Any]:
    from importlib.metadata import entry_points

    return {ep.name: ep for ep in entry_points(group=ENTRY_POINT_GROUP)}


def backend_names() -> list[str]:
    """Every backend name: the built-in ones, then those of installed entry points."""
    names = list(BACKENDS)
    names += [n for n in sorted(_entry_points()) if n not in BACKENDS]
    return names


def load_backend(name: str) -> Callable[..., Device]:
    """The factory of backend ``name``, imported now.

    Raises:
        DriverNotAvailableError: The name is unknown (the message lists the known ones), or
            importing the backend failed for a missing library (the message gives the
            ``pip install`` command that fixes it).
    """
    if not isinstance(name, str):
        raise DriverNotAvailableError(
            f"backend {name!r} is not a name", device="backend",
            expected=f"one of {backend_names()}",
        )
    if name in BACKENDS:
        module_name, attr = BACKENDS[name]
        try:
            module = importlib.import_module(module_name)
        except ImportError as exc:
            raise _missing(name, exc) from None
        factory = getattr(module, attr, None)
        if factory is None:
            raise DriverNotAvailableError(
                f"backend {name!r}: {module_name} has no attribute {attr!r}", device=name,
                expected="an installed cablehaptics with this backend",
            )
        return _as_factory(factory)
    eps = _entry_points()
    if name in eps:
        try:
            factory = eps[name].load()
        except ImportError as exc:
            raise _missing(name, exc) from None
        except Exception as exc:  # a third-party plugin's import failed
            raise DriverNotAvailableError(
                f"backend {name!r} (entry point {eps[name].value}) failed to load: "
                f"{type(exc).__name__}: {exc}", device=name,
                expected="an importable backend",
            ) from None
        return _as_factory(factory)
    raise DriverNotAvailableError(
        f"unknown device backend {name!r}", device="backend",
        expected=f"one of {backend_names()} (or a package that registers it in the entry-point "
        f"group {ENTRY_POINT_GROUP!r})",
    )


def _as_factory(obj: Any) -> Callable[..., Device]:
    from_config = getattr(obj, "from_config", None)
    return from_config if callable(from_config) else obj  # type: ignore[no-any-return]


def _missing(name: str, exc: ImportError) -> DriverNotAvailableError:
    top = (exc.name or "").split(".")[0]
    extra = _EXTRAS.get(top)
    fix = (f"pip install 'cablehaptics[{extra}]'" if extra
           else f"pip install {top}" if top else "reinstall cablehaptics")
    return DriverNotAvailableError(
        f"backend {name!r} needs the library {top or exc.name!r}, which is not installed; fix: "
        f"{fix}", device=name, expected="its optional dependencies installed",
    )


def read_hardware_config(config: str | Path | Mapping[str, Any] | Table | None) -> Table | None:
    """The ``[hardware]`` section of a TOML file, of a parsed dict (with or without the
    ``hardware`` key) or a Table; ``None`` when there is none.

    Raises:
        ConfigurationError: The file is missing or not TOML, or ``[hardware]`` is not a table.
    """
    if config is None:
        return None
    if isinstance(config, Table):
        return config
    source = None
    if isinstance(config, str | Path):
        source = str(config)
        data: Any = load_toml(config)
    elif isinstance(config, Mapping):
        data = config
    else:
        raise ConfigurationError("hardware", config, "a TOML file path, a dict, or None")
    root = Table(data, "", source)
    if "hardware" not in data:
        if source is not None:
            return None
        return Table(data, "hardware", source)  # the section's own keys given directly
    table = root.table("hardware")
    extra = [k for k in data if k != "hardware"]
    if extra:
        raise ConfigurationError(extra[0], data[extra[0]], "only the [hardware] section here",
                                 source=source)
    return table


def open_device(
    config: str | Path | Mapping[str, Any] | Table | None = None,
    *,
    spec: Any = None,
    dt: float = 1e-3,
    **context: Any,
) -> Device:
    """A device built from a ``[hardware]`` section (a TOML file, a dict or a Table), or the
    simulated device when there is none.

    Args:
        config: The hardware configuration, or ``None`` for the simulated device.
        spec: A DeviceSpec, a device TOML file, or ``None`` (the paper's device).
        dt: Control period [s].
        **context: For the simulated device: ``plant``, ``hand``, ``seed``, ``start_position``,
            ``device_options`` (see :class:`~cablehaptics.simulation.SimulatedDevice`).

    Returns:
        The device, ready for :func:`~cablehaptics.runtime.run_loop`. Close it after use (it is
        a context manager).

    Raises:
        ConfigurationError: A malformed file or field (naming the file and the field).
        DriverNotAvailableError: An unknown backend, or its library missing (with the fix).
        DriverInitializationError, DriverTimeoutError: The hardware did not come up.
    """
    from .spec import DeviceSpec, load_device, paper_device

    if spec is None:
        spec = paper_device()
    elif not isinstance(spec, DeviceSpec):
        spec = load_device(spec)
    table = read_hardware_config(config)
    if table is None:
        return open_simulated(Table({}, "hardware"), spec=spec, dt=dt, **context)
    name = table.string("backend", "simulated")
    factory = load_backend(name)
    return factory(table, spec=spec, dt=dt, **context)


def open_simulated(
    table: Table,
    *,
    spec: Any,
    dt: float = 1e-3,
    plant: str = "lumped",
    hand: Any = None,
    seed: int = 0,
    start_position: Any = None,
    device_options: Mapping[str, Any] | None = None,
    **_ignored: Any,
) -> Device:
    """The ``simulated`` backend: a :class:`~cablehaptics.simulation.SimulatedDevice`.

    The table's keys ``plant``, ``seed``, ``rigid_backend`` and ``substeps`` override the
    session's; other keys are rejected.
    """
    from ..simulation import PLANTS, RIGID_BACKENDS, SimulatedDevice

    plant = table.string("plant", plant, choices=PLANTS)
    seed = table.integer("seed", seed)
    options = dict(device_options or {})
    if table.has("rigid_backend"):
        options["rigid_backend"] = table.string("rigid_backend", choices=RIGID_BACKENDS)
    if table.has("substeps"):
        options["substeps"] = table.integer("substeps", minimum=1)
    table.string("backend", "simulated")
    table.finish()
    return SimulatedDevice(spec, plant=plant, hand=hand, seed=seed, control_dt=dt,
                           start_position=start_position, **options)


def simulated_plant(config: str | Path | Mapping[str, Any] | Table | None, default: str) -> str:
    """The simulated plant a hardware configuration names, for the experiments and the report
    (which measure against the simulated device's ground truth): ``default`` when there is no
    ``[hardware]`` section, its ``plant`` key when its backend is ``simulated``.

    Raises:
        ConfigurationError: The backend is not a simulated one (naming the file and the field),
            or the file is malformed.
    """
    from ..simulation import PLANTS

    table = read_hardware_config(config)
    if table is None:
        return default
    name = table.string("backend", "simulated")
    if name != "simulated":
        raise ConfigurationError(
            table.name("backend"), name,
            "'simulated': the experiments compare against the simulated device's ground truth "
            "(true position, tensions); run a session on hardware with 'cablehaptics run "
            "--hardware FILE'", source=table.source,
        )
    plant = table.string("plant", default, choices=PLANTS)
    table.integer("seed", 0)
    table.string("rigid_backend", "numba")
    table.integer("substeps", 10)
    table.finish()
    return plant
