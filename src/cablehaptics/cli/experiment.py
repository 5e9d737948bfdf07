"""``cablehaptics experiment NAME [--plant lumped|rigid] [--quick] [--dask ADDRESS] --out DIR``."""

from __future__ import annotations

import argparse
import json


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
    parser.add_argument("--quick", action="store_true", help="short runs and small grids")
    parser.add_argument("--dask", metavar="ADDRESS", default=None,
                        help="run sweeps on this Dask scheduler (default: local processes)")
    parser.add_argument("--workers", type=int, default=None,
                        help="local worker processes (default: every core)")
    parser.add_argument("--out", required=True, help="output directory")
    parser.add_argument("--stretch-compensation", action="store_true",
                        help="controllers with the cable-stretch compensation (off by default)")
    parser.set_defaults(func=_run)


def _run(args: argparse.Namespace) -> int:
    from ..experiments import make_executor, run_experiment

    with make_executor(args.dask, args.workers) as executor:
        options = {"stretch_compensation": True} if args.stretch_compensation else None
        metrics = run_experiment(args.name, args.out, plant=args.plant, quick=args.quick,
                                 executor=executor, controller_options=options)
    rows = metrics.get("summary", [])
    for row in rows:
        print(f"{row['quantity']}: {json.dumps(row['value'])} {row.get('unit', '')}")
    print(f"wrote {args.out}/metrics.json")
    return 0
