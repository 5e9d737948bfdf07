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
trajectory experiment's tour of the box and the sphere is written in the paper's frame: with
another device or a scene (``--scene``, which only the trajectory experiment renders), the hand
explores the scene's objects from the device's home pose instead
(:func:`~cablehaptics.experiments.scenarios.exploration_script`, as ``cablehaptics run`` does).
"""

from __future__ import annotations

from collections.abc import Iterator
from contextlib import contextmanager
from typing import Any

from ..device.spec import DeviceSpec, paper_device
from ..errors import ConfigurationError

__all__ = [
    "custom_target",
    "describe",
    "experiment_device",
    "experiment_scene",
    "paper_description",
    "restore",
    "state",
    "targeting",
]

_DEVICE: DeviceSpec | None = None
_SOURCE: str | None = None
_SCENE: Any = None  # a Scene for the experiments that render a general scene (trajectory)


def experiment_scene() -> Any:
    """The scene given with ``--scene`` (a :class:`~cablehaptics.environment.Scene`), or
    ``None``: only the trajectory experiment renders a general scene; the others build theirs."""
    return _SCENE


def custom_target() -> bool:
    """Whether a device or a scene other than the paper's was given."""
    return _DEVICE is not None or _SCENE is not None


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
    out = paper_description() if _DEVICE is None else {
        "name": _DEVICE.name, "source": _SOURCE or "given in code", "n_cables": _DEVICE.n_cables}
    if _SCENE is not None:
        out["scene"] = _SCENE.name
    return out


def paper_description() -> dict[str, Any]:
    """:func:`describe` of the paper's device (what results without a device entry ran on)."""
    spec = paper_device()
    return {"name": spec.name, "source": "the paper's device (built in)",
            "n_cables": spec.n_cables}


def state() -> tuple[Any, ...]:
    """Picklable state for a worker process (see :func:`restore`)."""
    return ((None if _DEVICE is None else _DEVICE.to_dict()), _SOURCE,
            (None if _SCENE is None else _SCENE.to_dict()))


def restore(saved: tuple[Any, ...]) -> None:
    """Set the state saved by :func:`state` (in a pool worker)."""
    global _DEVICE, _SOURCE, _SCENE
    data, source, scene = saved
    _DEVICE = None if data is None else DeviceSpec.from_dict(data, source=source)
    _SOURCE = source
    if scene is None:
        _SCENE = None
    else:
        from ..environment import Scene

        _SCENE = Scene.from_dict(scene)


@contextmanager
def targeting(device: DeviceSpec | None, *, source: str | None = None,
              dask: bool = False, scene: Any = None) -> Iterator[None]:
    """Run the experiments of the block on ``device`` (``None``: the paper's), and the trajectory
    experiment on ``scene`` (``None``: its box and sphere).

    Raises:
        ConfigurationError: If ``device`` needs initial lengths it does not have (the home pose),
            or it is combined with a Dask cluster.
    """
    global _DEVICE, _SOURCE, _SCENE
    if device is not None or scene is not None:
        if dask:
            raise ConfigurationError(
                "--device", source or (device.name if device is not None else "--scene"),
                "the paper's device with --dask (remote workers cannot receive another device "
                "yet; run locally)",
            )
    if device is not None:
        device.home_position()  # needs initial lengths: says where to get them
    saved = (_DEVICE, _SOURCE, _SCENE)
    _DEVICE, _SOURCE, _SCENE = device, (source if device is not None else None), scene
    try:
        yield
    finally:
        _DEVICE, _SOURCE, _SCENE = saved


@contextmanager
def experiment_run(
    out: Any,
    kind: str,
    *,
    device: str | None = None,
    scene: str | None = None,
    dask: str | None = None,
    workers: int | None = None,
    force: bool = False,
    warn: Any = None,
) -> Iterator[Any]:
    """Everything around a run of experiments (``cablehaptics experiment`` and ``report``).

    Loads the device file and the scene, passes the scene's workspace warnings to ``warn``,
    claims ``out`` for outputs of ``kind``, and yields an executor (a local process pool, or the
    Dask scheduler at ``dask``) inside :func:`~.executor.interruptible` and :func:`targeting`,
    so that Ctrl-C stops the workers and every experiment runs on that device.

    Args:
        out: Output directory.
        kind: The kind of output (``"experiment"``, ``"report"``) that may live in ``out``.
        device: A device TOML file, or ``None`` for the paper's device.
        scene: A scene TOML file or built-in name for the trajectory experiment, or ``None``.
        dask: A Dask scheduler address, or ``None``.
        workers: Local worker processes (``None``: every core).
        force: Write into a directory that holds another kind of output.
        warn: Called with each warning's text, or ``None``.

    Raises:
        ConfigurationError: On a bad device or scene file, an output directory of another kind,
            or a device or scene combined with Dask.
    """
    from ..device import load_device
    from ..device.scene_fit import scene_fit_warnings
    from ..files import claim_output_dir
    from .executor import interruptible, make_executor
    from .scenarios import resolve_scene

    spec = load_device(device) if device else None
    the_scene = resolve_scene(scene) if scene else None
    if the_scene is not None and warn is not None:
        for text in scene_fit_warnings(the_scene, spec or paper_device()):
            warn(text)
    claim_output_dir(out, kind, force=force)
    with (interruptible(), targeting(spec, source=device, dask=dask is not None,
                                     scene=the_scene),
          make_executor(dask, workers) as executor):
        yield executor
