"""``cablehaptics plot``: the standard figures of a run log.

Every figure is rendered to a temporary file in the figure directory and renamed into place
(:func:`cablehaptics.files.atomic_write`), so a full disk or an error leaves no empty or partial
PNG: each figure is either its previous version or complete.
"""

from __future__ import annotations

import argparse
from pathlib import Path


def register(subparsers: argparse._SubParsersAction) -> None:
    p = subparsers.add_parser(
        "plot",
        help="draw the standard figures of a run (trajectory, forces, tensions, timing)",
        description="Draw the standard figures of a run log as PNG files.",
    )
    p.add_argument("run", type=Path, help="run log directory")
    p.add_argument("--out", type=Path, default=None,
                   help="figure directory (default: RUN/figures)")
    p.set_defaults(func=_run)


def _run(args: argparse.Namespace) -> int:
    from ..errors import ConfigurationError
    from ..experiments.scenarios import scene_of_log
    from ..files import atomic_write, output_error
    from ..plotting import standard_figures
    from ..runtime import load_log

    log = load_log(args.run)
    out = args.out or args.run / "figures"
    if out.exists() and not out.is_dir():
        raise ConfigurationError("--out", str(out), "a directory for the figures (it is a file)")
    figures = standard_figures(log, scene_of_log(log))
    try:
        out.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise output_error(out, exc) from None
    paths = {}
    for name, fig in figures.items():
        path = out / f"{name}.png"
        with atomic_write(path, "wb") as fh:
            fig.savefig(fh, dpi=110, format="png")
        paths[name] = path
    for name, path in paths.items():
        print(f"{name}: {path}")
    return 0
