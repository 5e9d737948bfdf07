"""``cablehaptics run``: a closed-loop session on the simulated device, logged to a directory."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path


def register(subparsers: argparse._SubParsersAction) -> None:
    p = subparsers.add_parser(
        "run",
        help="run the closed loop on the simulated device and log every signal",
        description=(
            "Run the admittance controller with the safety supervisor on the simulated device: "
            "by default the paper's device and box-and-sphere scene, explored by a scripted hand. "
            "Shows a progress bar, then the timing, the largest penetration, the minimum tension "
            "and the events. The log goes to --out (see docs/runtime.md for its format)."
        ),
    )
    p.add_argument("--scene", default="box_sphere",
                   help="built-in scene name or scene TOML file (default: box_sphere)")
    p.add_argument("--device", type=Path, default=None,
                   help="device TOML file (default: the paper's device)")
    p.add_argument("--hand", default="explore",
                   help="hand script TOML file, 'explore' (default: a scripted hand exploring "
                        "the scene's objects) or 'none'")
    p.add_argument("--duration", type=float, default=None,
                   help="run length [s] (default: the hand script's length, else 10 s)")
    p.add_argument("--realtime", action="store_true", help="pace the loop to the wall clock")
    p.add_argument("--plant", choices=["lumped", "rigid"], default="lumped",
                   help="simulated plant (default: lumped)")
    p.add_argument("--rate", type=float, default=1000.0, help="control rate [Hz] (default 1000)")
    p.add_argument("--seed", type=int, default=0, help="sensor noise seed (default 0)")
    p.add_argument("--out", type=Path, default=Path("runs/run"),
                   help="log directory, must not hold a log yet (default: runs/run)")
    p.add_argument("--force", action="store_true",
                   help="log into a directory that holds other files (never over a log)")
    p.add_argument("--hardware", type=Path, default=None, metavar="FILE",
                   help="hardware TOML file ([hardware] section): run on that device backend "
                        "instead of the simulated device (see docs/hardware.md)")
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    p.add_argument("--stretch-compensation", action=argparse.BooleanOptionalAction,
                   default=None,
                   help="the controller's cable-stretch compensation (off by default)")
    p.add_argument("--view", action="store_true",
                   help="show the run live in the browser (on 127.0.0.1; the 'viewer' extra); "
                        "with --hand live, drag the hand there yourself")
    p.set_defaults(func=_run)


def _run(args: argparse.Namespace) -> int:
    from ..config import in_range
    from ..experiments.scenarios import build_session, format_summary, run_session
    from ..files import claim_output_dir
    from ..runtime import ProgressBar

    in_range("--rate", args.rate, 50.0, 20000.0, "Hz")  # a control loop that can work
    if args.duration is not None:
        in_range("--duration", args.duration, 0.0, 86400.0, "s", low_inclusive=False)
    hand = None if args.hand == "none" else args.hand
    if args.view:
        from ..viewer.live import run_viewed

        result = run_viewed(args, sys.stderr)
        print(format_summary(result.summary()))
        print(f"log: {args.out}")
        return 0
    stretch = args.stretch_compensation
    session = build_session(args.scene, device=args.device, hand=hand, plant=args.plant,
                            dt=1.0 / args.rate if args.rate > 0 else args.rate, seed=args.seed,
                            hardware=args.hardware,
                            controller_options=(None if stretch is None
                                                else {"stretch_compensation": stretch}))
    from ..device.scene_fit import scene_fit_warnings

    for text in scene_fit_warnings(session.scene, session.spec):
        print(f"cablehaptics run: warning: {text}", file=sys.stderr)
    claim_output_dir(args.out, "run", force=args.force)
    bar = None if args.quiet else ProgressBar(sys.stderr)
    try:
        result = run_session(session, args.out, duration=args.duration, realtime=args.realtime,
                             progress=bar)
    finally:
        if bar is not None:
            bar.close()
    print(format_summary(result.summary()))
    print(f"log: {args.out}")
    return 0
