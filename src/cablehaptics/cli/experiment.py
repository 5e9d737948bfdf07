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
    parser.add_argument("--stretch-compensation", action="store_true",
                        help="controllers with the cable-stretch compensation (off by default)")
    parser.set_defaults(func=_run)


def _run(args: argparse.Namespace) -> int:
    from ..device import load_device, paper_device
    from ..device.backends import simulated_plant
    from ..device.scene_fit import scene_fit_warnings

    plant = simulated_plant(args.hardware, args.plant)
    from ..experiments import make_executor, run_experiment
    from ..experiments.executor import interruptible
    from ..experiments.scenarios import resolve_scene
    from ..experiments.target import targeting
    from ..files import claim_output_dir

    spec = load_device(args.device) if args.device else None
    scene = resolve_scene(args.scene) if args.scene else None
    if scene is not None:
        for text in scene_fit_warnings(scene, spec or paper_device()):
            print(f"cablehaptics {args.command}: warning: {text}", file=sys.stderr)
    claim_output_dir(args.out, "experiment", force=args.force)
    with (interruptible(), targeting(spec, source=args.device, dask=args.dask is not None,
                                     scene=scene),
          make_executor(args.dask, args.workers) as executor):
        options = {"stretch_compensation": True} if args.stretch_compensation else None
        metrics = run_experiment(args.name, args.out, plant=plant, quick=args.quick,
                                 executor=executor, controller_options=options)
    rows = metrics.get("summary", [])
    for row in rows:
        print(f"{row['quantity']}: {json.dumps(row['value'])} {row.get('unit', '')}")
    from ..fused import EXPERIMENT_PATH

    print(EXPERIMENT_PATH)
    print(f"wrote {args.out}/metrics.json")
    return 0
