"""Which device the experiments run on: the paper's by default, or a lab's own device file.

``cablehaptics experiment NAME --device lab.toml`` and ``report --device lab.toml`` run every
experiment on that device: :func:`targeting` makes it the device of
:func:`~cablehaptics.experiments.scenarios.build_session` and of the experiments' start poses
(:func:`experiment_device`) for the duration of a ``with`` block. The local process pool's
workers receive it in their initializer (:func:`state` / :func:`restore`), so fork and spawn
start methods both see it; remote Dask workers do not, and :func:`targeting` refuses to be
combined with them (``dask=True``).

The experiments place their scenes relative to the device's home pose (the walls of the
stability map and the bounce floor under it, the corner's edge and the tones at it); the
trajectory experiment's tour of the box and the sphere is written in the paper's frame, so on
another device it can leave the workspace, which the run then reports.
"""

from __future__ import annotations

from collections.abc import Iterator
from contextlib import contextmanager
from typing import Any

from ..device.spec import DeviceSpec, paper_device
from ..errors import ConfigurationError

__all__ = [
    "describe",
    "experiment_device",
    "paper_description",
    "restore",
    "state",
    "targeting",
]

_DEVICE: DeviceSpec | None = None
_SOURCE: str | None = None


def experiment_device() -> DeviceSpec:
    """The device experiments run on: the one of :func:`targeting`, else the paper's (parsed
    once per process: a sweep's every run starts from it, and sessions only derive new specs
    from it, never change it)."""
    if _DEVICE is not None:
        return _DEVICE
    if not _PAPER:
        _PAPER.append(paper_device())
    return _PAPER[0]


_PAPER: list[DeviceSpec] = []


def describe() -> dict[str, Any]:
    """The device of the experiments, for metrics and the report: name, source, cables."""
    if _DEVICE is None:
        return paper_description()
    return {"name": _DEVICE.name, "source": _SOURCE or "given in code",
            "n_cables": _DEVICE.n_cables}


def paper_description() -> dict[str, Any]:
    """:func:`describe` of the paper's device (what results without a device entry ran on)."""
    spec = paper_device()
    return {"name": spec.name, "source": "the paper's device (built in)",
            "n_cables": spec.n_cables}


def state() -> tuple[dict[str, Any] | None, str | None]:
    """Picklable state for a worker process (see :func:`restore`)."""
    return (None if _DEVICE is None else _DEVICE.to_dict()), _SOURCE


def restore(saved: tuple[dict[str, Any] | None, str | None]) -> None:
    """Set the state saved by :func:`state` (in a pool worker)."""
    global _DEVICE, _SOURCE
    data, source = saved
    _DEVICE = None if data is None else DeviceSpec.from_dict(data, source=source)
    _SOURCE = source


@contextmanager
def targeting(device: DeviceSpec | None, *, source: str | None = None,
              dask: bool = False) -> Iterator[None]:
    """Run the experiments of the block on ``device`` (``None``: the paper's).

    Raises:
        ConfigurationError: If ``device`` needs initial lengths it does not have (the home pose),
            or it is combined with a Dask cluster.
    """
    global _DEVICE, _SOURCE
    if device is not None:
        if dask:
            raise ConfigurationError(
                "--device", source or device.name,
                "the paper's device with --dask (remote workers cannot receive another device "
                "yet; run locally)",
            )
        device.home_position()  # needs initial lengths: says where to get them
    saved = (_DEVICE, _SOURCE)
    _DEVICE, _SOURCE = device, (source if device is not None else None)
    try:
        yield
    finally:
        _DEVICE, _SOURCE = saved
