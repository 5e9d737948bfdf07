"""``cablehaptics calibrate``: self-calibrate a device from encoder readings (Section III).

Usage::

    cablehaptics calibrate MEASUREMENTS.csv [--visits VISITS.csv] [--device device.toml]
                           [--out result.json] [--write-device calibrated.toml]

Without ``--visits`` the device file's geometry is the starting guess. Nothing is written unless
the calibration succeeds.
"""

from __future__ import annotations

import argparse
import sys
import time
from typing import TYPE_CHECKING

from ..errors import ConfigurationError

if TYPE_CHECKING:  # imported in the functions, so that `cablehaptics --help` stays light
    from ..calibration import Gauge

__all__ = ["register"]


def register(subparsers: argparse._SubParsersAction) -> None:
    """Add the ``calibrate`` subcommand."""
    p = subparsers.add_parser(
        "calibrate",
        help="identify anchors and initial cable lengths from encoder readings",
        description=(
            "Self-calibration from encoders alone (Section III): step 1 from the readings at "
            "the anchors (--visits), then the least-squares refinement of all poses. Writes the "
            "result as JSON."
        ),
    )
    p.add_argument("measurements", help="MEASUREMENTS.csv: header d_rho_1..d_rho_m, one row "
                   "per pose, metres")
    p.add_argument("--visits", help="VISITS.csv: m rows, row i read at anchor i (step 1); "
                   "without it the device's geometry is the starting guess")
    p.add_argument("--device", help="device TOML (attachments r_i, nominal geometry); default: "
                   "the paper's device")
    p.add_argument("--out", default="calibration.json", help="result JSON (default: %(default)s)")
    p.add_argument("--write-device", metavar="TOML",
                   help="also write the calibrated device as a device TOML")
    p.add_argument("--residual", choices=("length", "squared"), default="length",
                   help="length: maximum likelihood (default); squared: the paper's eq. (9)")
    p.add_argument("--method", choices=("schur", "trf"), default="schur",
                   help="schur: pose-eliminated Levenberg-Marquardt (default); trf: scipy "
                   "least_squares")
    p.add_argument("--loss", choices=("linear", "soft_l1", "huber", "cauchy"), default="linear")
    p.add_argument("--f-scale", type=float, default=None,
                   help="robust-loss soft margin [m] (length residual) or [m^2] (squared)")
    p.add_argument("--gauge", default="2,1,4", metavar="O,A,P",
                   help="1-based anchors at the origin, on +y, and in x=0 (default: %(default)s, "
                   "the paper's frame)")
    p.add_argument("--visit-point", choices=("attachment", "handle"), default="attachment",
                   help="platform point held at each anchor during the visits")
    p.add_argument("--poses", action="store_true", help="include the poses in the JSON")
    p.add_argument("--quiet", action="store_true", help="no progress line")
    p.set_defaults(func=run)


def _gauge(text: str) -> Gauge:
    from ..calibration import Gauge

    try:
        o, a, pl = (int(v) - 1 for v in text.split(","))
    except ValueError:
        raise ConfigurationError("--gauge", text, "three 1-based anchor indices O,A,P") from None
    return Gauge(origin=o, axis=a, plane=pl)


def run(args: argparse.Namespace) -> int:
    """Run the calibration; returns the exit code."""
    from ..calibration import calibrate
    from ..calibration.data import read_measurements, read_visits
    from ..device import load_device, paper_device

    spec = load_device(args.device) if args.device else paper_device()
    m = spec.n_cables
    measurements = read_measurements(args.measurements, m)
    visits = read_visits(args.visits, m) if args.visits else None
    nominal = {}
    if visits is None:
        if spec.initial_lengths is None:
            raise ConfigurationError(
                "--visits", None, "a visits file, or a device file with initial_lengths"
            )
        nominal = {"anchors": spec.mechanism.anchors, "initial_lengths": spec.initial_lengths}
    start = time.perf_counter()
    show = not args.quiet  # only solves longer than 0.5 s print a progress line

    def progress(iteration: int, cost: float) -> None:
        if show and time.perf_counter() - start > 0.5:
            print(f"\rcalibrate: iteration {iteration}, cost {cost:.6e}", end="",
                  file=sys.stderr, flush=True)

    result = calibrate(
        measurements,
        spec.mechanism.attachments,
        visits=visits,
        gauge=_gauge(args.gauge),
        visit_point=args.visit_point,
        residual=args.residual,
        method=args.method,
        loss=args.loss,
        f_scale=args.f_scale,
        progress=progress,
        **nominal,
    )
    if show and time.perf_counter() - start > 0.5:
        print(file=sys.stderr)
    calibrated = result.device(spec) if args.write_device else None
    result.to_json(args.out, include_poses=args.poses)
    if calibrated is not None:
        calibrated.to_toml(args.write_device)
    print(
        f"calibrated {m} cables from {result.n_poses} poses: RMS residual "
        f"{result.rms_residual:.3e}, condition number {result.condition_number:.3g}, "
        f"largest anchor std {result.anchor_std.max():.3e} m, "
        f"{len(result.outlier_poses)} outlier poses -> {args.out}"
    )
    return 0
