"""``cablehaptics report --out DIR [--quick] [--plant P] [--dask ADDRESS] [--rerun]``."""

from __future__ import annotations

import argparse
import sys


def register(subparsers) -> None:
    parser = subparsers.add_parser(
        "report",
        help="run every experiment (or reuse results in DIR) and write one HTML page",
        description="Run every experiment into DIR/<name>/, reusing results already there, and "
        "write the self-contained DIR/report.html.",
    )
    parser.add_argument("--out", required=True, help="report directory")
    parser.add_argument("--device", default=None,
                        help="device TOML file to run on (default: the paper's device); it "
                        "needs initial_lengths (from calibrate --write-device)")
    parser.add_argument("--scene", default=None,
                        help="scene TOML file or built-in name for the experiment that renders "
                        "a general scene (trajectory; the others build their own walls and "
                        "floors at the device's home pose)")
    parser.add_argument("--quick", action="store_true", help="short runs and small grids")
    parser.add_argument("--plant", choices=["lumped", "rigid"], default="lumped")
    parser.add_argument("--hardware", default=None, metavar="FILE",
                        help="hardware TOML file; the experiments need the simulated device's "
                             "ground truth, so only backend = 'simulated' (its plant) is accepted")
    parser.add_argument("--dask", metavar="ADDRESS", default=None,
                        help="run sweeps on this Dask scheduler (default: local processes)")
    parser.add_argument("--rerun", action="store_true", help="ignore results already in DIR")
    parser.add_argument("--force", action="store_true",
                        help="write into a directory that holds another kind of output")
    parser.set_defaults(func=_run)


def _run(args: argparse.Namespace) -> int:
    from ..device.backends import simulated_plant
    from ..experiments import build_report
    from ..experiments.target import experiment_run

    plant = simulated_plant(args.hardware, args.plant)
    with experiment_run(args.out, "report", device=args.device, scene=args.scene,
                        dask=args.dask, force=args.force,
                        warn=lambda text: print(f"cablehaptics {args.command}: warning: {text}",
                                                file=sys.stderr)) as executor:
        path = build_report(args.out, plant=plant, quick=args.quick, executor=executor,
                            rerun=args.rerun, progress=print)
    from ..fused import EXPERIMENT_PATH

    print(EXPERIMENT_PATH)
    print(f"wrote {path}")
    return 0
