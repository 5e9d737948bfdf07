"""``cablehaptics plot``: the standard figures of a run log."""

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
    from ..experiments.scenarios import scene_of_log
    from ..plotting import save_standard_figures
    from ..runtime import load_log

    log = load_log(args.run)
    paths = save_standard_figures(log, args.out or args.run / "figures", scene=scene_of_log(log))
    for name, path in paths.items():
        print(f"{name}: {path}")
    return 0
