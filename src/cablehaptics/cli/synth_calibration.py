"""``cablehaptics synth-calibration``: synthetic MEASUREMENTS.csv and VISITS.csv with ground truth.

Usage::

    cablehaptics synth-calibration OUT_DIR [--poses 30] [--seed 0] [--noise-std 0.0005]
                                   [--max-tilt-deg 15] [--no-stretch] [--no-quantise]
                                   [--device device.toml]

Writes ``OUT_DIR/measurements.csv``, ``OUT_DIR/visits.csv`` and ``OUT_DIR/truth.json`` (true
anchors, initial lengths, poses and the noise model). The measurement model (tilt, cable stretch,
Gaussian noise, encoder quantisation) is documented in :mod:`cablehaptics.calibration.synthetic`.
Then try ``cablehaptics calibrate OUT_DIR/measurements.csv --visits OUT_DIR/visits.csv``.
"""

from __future__ import annotations

import argparse
import json
import math
from pathlib import Path

__all__ = ["register"]


def register(subparsers: argparse._SubParsersAction) -> None:
    """Add the ``synth-calibration`` subcommand."""
    p = subparsers.add_parser(
        "synth-calibration",
        help="generate synthetic calibration data (measurements, visits, truth)",
        description=__doc__.split("\n\n")[0] if __doc__ else None,
    )
    p.add_argument("out_dir", help="directory for measurements.csv, visits.csv, truth.json")
    p.add_argument("--device", help="true device TOML (default: the paper's device)")
    p.add_argument("--poses", type=int, default=30, help="number of poses n (default: 30)")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--noise-std", type=float, default=5e-4,
                   help="Gaussian length noise [m] (default: %(default)s)")
    p.add_argument("--max-tilt-deg", type=float, default=15.0,
                   help="largest platform tilt [deg] (default: %(default)s)")
    p.add_argument("--tension", type=float, default=None,
                   help="nominal cable tension [N] (default: the device's minimum tension)")
    p.add_argument("--no-stretch", action="store_true", help="rigid cables")
    p.add_argument("--no-quantise", action="store_true", help="no encoder quantisation")
    p.add_argument("--visit-point", choices=("attachment", "handle"), default="attachment")
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    """Generate and write the files; returns the exit code."""
    from ..calibration import synthesize
    from ..calibration.data import write_readings
    from ..device import load_device, paper_device

    spec = load_device(args.device) if args.device else paper_device()
    data = synthesize(
        spec,
        args.poses,
        seed=args.seed,
        noise_std=args.noise_std,
        max_tilt=math.radians(args.max_tilt_deg),
        stretch=not args.no_stretch,
        tension=args.tension,
        quantise=not args.no_quantise,
        visit_point=args.visit_point,
    )
    out = Path(args.out_dir)
    out.mkdir(parents=True, exist_ok=True)
    write_readings(out / "measurements.csv", data.measurements)
    write_readings(out / "visits.csv", data.visits)
    truth = {
        "anchors": data.anchors.tolist(),
        "initial_lengths": data.initial_lengths.tolist(),
        "attachments": data.attachments.tolist(),
        "positions": data.positions.tolist(),
        "noise_model": data.noise,
    }
    (out / "truth.json").write_text(json.dumps(truth, indent=2) + "\n")
    print(f"wrote {args.poses} poses and {spec.n_cables} visits to {out}")
    return 0
