"""``cablehaptics experiment NAME [--plant lumped|rigid] [--quick] [--dask ADDRESS] --out DIR``."""

from __future__ import annotations

import argparse
import json
import sys


def register(subparsers) -> None:
    from ..experiments import EXPERIMENTS

    parser = subparsers.add_parser(
        "experiment",
        help="run one experiment of Section V (figures + metrics.json)",
        description="Run one experiment on the simulated device; writes PNG figures and "
        "metrics.json to --out.",
    )
    parser.add_argument("name", choices=list(EXPERIMENTS), help="the experiment")
    parser.add_argument("--plant", choices=["lumped", "rigid"], default="lumped")
    parser.add_argument("--hardware", default=None, metavar="FILE",
                        help="hardware TOML file; the experiments need the simulated device's "
                             "ground truth, so only backend = 'simulated' (its plant) is accepted")
    parser.add_argument("--quick", action="store_true", help="short runs and small grids")
    parser.add_argument("--dask", metavar="ADDRESS", default=None,
                        help="run sweeps on this Dask scheduler (default: local processes)")
    parser.add_argument("--workers", type=int, default=None,
                        help="local worker processes (default: every core)")
    parser.add_argument("--device", default=None,
                        help="device TOML file to run on (default: the paper's device); it "
                        "needs initial_lengths (from calibrate --write-device)")
    parser.add_argument("--scene", default=None,
                        help="scene TOML file or built-in name for the experiment that renders "
                        "a general scene (trajectory; the others build their own walls and "
                        "floors at the device's home pose)")
    parser.add_argument("--out", required=True, help="output directory")
    parser.add_argument("--force", action="store_true",
                        help="write into a directory that holds another kind of output")
    parser.add_argument("--stretch-compensation", action=argparse.BooleanOptionalAction,
                        default=None,
                        help="the controller's cable-stretch compensation (off by default)")
    parser.set_defaults(func=_run)


def _run(args: argparse.Namespace) -> int:
    from ..device.backends import simulated_plant
    from ..experiments import run_experiment
    from ..experiments.target import experiment_run

    plant = simulated_plant(args.hardware, args.plant)
    options = (None if args.stretch_compensation is None
               else {"stretch_compensation": args.stretch_compensation})
    with experiment_run(args.out, "experiment", device=args.device, scene=args.scene,
                        dask=args.dask, workers=args.workers, force=args.force,
                        warn=lambda text: _warn(args, text)) as executor:
        metrics = run_experiment(args.name, args.out, plant=plant, quick=args.quick,
                                 executor=executor, controller_options=options)
    rows = metrics.get("summary", [])
    for row in rows:
        print(f"{row['quantity']}: {json.dumps(row['value'])} {row.get('unit', '')}")
    from ..fused import EXPERIMENT_PATH

    print(EXPERIMENT_PATH)
    print(f"wrote {args.out}/metrics.json")
    return 0


def _warn(args: argparse.Namespace, text: str) -> None:
    print(f"cablehaptics {args.command}: warning: {text}", file=sys.stderr)
