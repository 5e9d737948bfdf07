"""``cablehaptics demo``: the main job, the paper's box-and-sphere scene explored by a hand."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path


def register(subparsers: argparse._SubParsersAction) -> None:
    p = subparsers.add_parser(
        "demo",
        help="the main job: run the box-and-sphere scene on the simulated paper device",
        description=(
            "Run the paper's box-and-sphere scene (Fig. 7) with a scripted hand on the simulated "
            "paper device, then write the log, the figures and a short summary into --out. "
            "Needs no arguments."
        ),
    )
    p.add_argument("--out", type=Path, default=Path("runs/demo"),
                   help="output directory (default: runs/demo); its old log is replaced")
    p.add_argument("--duration", type=float, default=None,
                   help="run length [s] (default: the whole exploration, about 12 s)")
    p.add_argument("--plant", choices=["lumped", "rigid"], default="lumped",
                   help="simulated plant (default: lumped)")
    p.add_argument("--hardware", type=Path, default=None, metavar="FILE",
                   help="hardware TOML file: run the demo on that device (see docs/hardware.md)")
    p.add_argument("--no-figures", action="store_true", help="skip the figures")
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    p.add_argument("--stretch-compensation", action=argparse.BooleanOptionalAction,
                   default=None,
                   help="the controller's cable-stretch compensation (off by default)")
    p.set_defaults(func=_run)


def _run(args: argparse.Namespace) -> int:
    from ..experiments.scenarios import format_summary, run_demo
    from ..runtime import ProgressBar

    bar = None if args.quiet else ProgressBar(sys.stderr)
    try:
        summary = run_demo(args.out, duration=args.duration, plant=args.plant,
                           figures=not args.no_figures, progress=bar,
                           hardware=args.hardware,
                           controller_options=(None if args.stretch_compensation is None else
                                               {"stretch_compensation": args.stretch_compensation}))
    finally:
        if bar is not None:
            bar.close()
    print(format_summary(summary))
    for name, path in summary["files"].items():
        print(f"{name}: {path}")
    return 0
