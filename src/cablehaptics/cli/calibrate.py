"""``cablehaptics calibrate``: self-calibrate a device from encoder readings (Section III).

Usage::

    cablehaptics calibrate MEASUREMENTS.csv [--visits VISITS.csv] [--device device.toml]
                           [--columns NAME,...] [--time-column NAME] [--units m|counts|rad]
                           [--out result.json] [--write-device calibrated.toml]

Without ``--visits`` the device file's geometry is the starting guess. With ``--device`` the
result is in the device file's frame (solved in a gauge, then moved by the rigid motion that best
aligns it to the file's anchors, reported with its size); without it, in the paper's gauge. The
CSV formats accepted are those of :mod:`cablehaptics.calibration.data`. Nothing is written unless
the calibration succeeds and its residual is one that encoder noise can explain; the outputs are
written atomically.
"""

from __future__ import annotations

import argparse
import sys
import time
from typing import TYPE_CHECKING

from ..calibration.data import MAX_ROWS, UNITS
from ..calibration.plausibility import MAX_ANCHOR_STD, MAX_RMS_RESIDUAL
from ..errors import ConfigurationError
from ..files import atomic_write_text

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
    p.add_argument("measurements", help="MEASUREMENTS.csv: header d_rho_1..d_rho_m (or see "
                   "--columns), one row per pose")
    p.add_argument("--visits", help="VISITS.csv: m rows, row i read at anchor i (step 1); "
                   "without it the device's geometry is the starting guess")
    p.add_argument("--device", help="device TOML (attachments r_i, nominal geometry); default: "
                   "the paper's device")
    p.add_argument("--columns", metavar="NAME,...",
                   help="the m cable columns in cable order, by header name (or 1-based "
                   "position in a header-less file); other columns are ignored")
    p.add_argument("--time-column", metavar="NAME",
                   help="the time column, ignored (default: recognised by name: t, time, ...)")
    p.add_argument("--units", choices=UNITS, default="m",
                   help="m: length changes; counts: encoder counts; rad: reel angles (both "
                   "converted with the device file's reel; default: %(default)s)")
    p.add_argument("--max-rows", type=int, default=MAX_ROWS,
                   help="refuse files with more data rows (default: %(default)s)")
    p.add_argument("--frame", choices=("device", "gauge"), default=None,
                   help="device: the device file's frame (default with --device); gauge: the "
                   "frame of --gauge (default without --device: the paper's)")
    p.add_argument("--max-residual", type=float, default=MAX_RMS_RESIDUAL,
                   help="largest plausible RMS length residual [m] (default: %(default)s)")
    p.add_argument("--max-std", type=float, default=MAX_ANCHOR_STD,
                   help="largest plausible anchor std [m] (default: %(default)s)")
    p.add_argument("--out", default="calibration.json", help="result JSON (default: %(default)s)")
    p.add_argument("--write-device", metavar="TOML",
                   help="also write the calibrated device as a device TOML")
    p.add_argument("--residual", choices=("length", "squared"), default="length",
                   help="length: maximum likelihood (default); squared: the paper's eq. (9)")
    p.add_argument("--method", choices=("schur", "trf"), default="schur",
                   help="schur: pose-eliminated Levenberg-Marquardt (default); trf: scipy "
                   "least_squares")
    p.add_argument("--kernels", choices=("auto", "numpy", "compiled"), default="auto",
                   help="numpy: the cable-major numpy algebra, which starts at once; compiled: "
                   "the numba kernels, which first load numba and its compiler (about 0.5 s); "
                   "auto: compiled only if numba is already loaded, so numpy for this command "
                   "(default: %(default)s)")
    p.add_argument("--loss", choices=("linear", "soft_l1", "huber", "cauchy"), default="linear")
    p.add_argument("--f-scale", type=float, default=None,
                   help="robust-loss soft margin [m] (length residual) or [m^2] (squared)")
    p.add_argument("--max-iterations", type=int, default=200,
                   help="limit on solver iterations; a solve that reaches it is refused in "
                   "one line, with nothing written (default: %(default)s)")
    p.add_argument("--gauge", default=None, metavar="O,A,P",
                   help="1-based anchors at the origin, on +y, and in x=0 (default: 2,1,4, "
                   "the paper's frame)")
    p.add_argument("--visit-point", choices=("attachment", "handle"), default="attachment",
                   help="platform point held at each anchor during the visits")
    p.add_argument("--poses", action="store_true", help="include the poses in the JSON")
    p.add_argument("--quiet", action="store_true", help="no progress line")
    p.set_defaults(func=run)


def _gauge(text: str | None) -> Gauge:
    from ..calibration import Gauge

    if text is None:
        return Gauge()
    try:
        o, a, pl = (int(v) - 1 for v in text.split(","))
    except ValueError:
        raise ConfigurationError("--gauge", text, "three 1-based anchor indices O,A,P") from None
    return Gauge(origin=o, axis=a, plane=pl)


def run(args: argparse.Namespace) -> int:
    """Run the calibration; returns the exit code."""
    from ..calibration import calibrate
    from ..calibration.data import read_measurements, read_visits
    from ..calibration.plausibility import check_limits, check_plausible
    from ..device import load_device, paper_device

    check_limits(args.max_residual, args.max_std)
    if args.max_iterations < 1:
        raise ConfigurationError("--max-iterations", args.max_iterations, "a positive integer")
    spec = load_device(args.device) if args.device else paper_device()
    m = spec.n_cables
    frame = args.frame or ("device" if args.device and args.gauge is None else "gauge")
    gauge = _gauge(args.gauge)
    options = {
        "columns": None if args.columns is None else args.columns.split(","),
        "time_column": args.time_column,
        "units": args.units,
        "device": spec,
        "max_rows": args.max_rows,
    }
    measurements = read_measurements(args.measurements, m, **options)
    visits = read_visits(args.visits, m, **options) if args.visits else None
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

    try:
        result = calibrate(
            measurements,
            spec.mechanism.attachments,
            visits=visits,
            gauge=gauge,
            frame_anchors=spec.mechanism.anchors if frame == "device" else None,
            visit_point=args.visit_point,
            residual=args.residual,
            method=args.method,
            loss=args.loss,
            f_scale=args.f_scale,
            progress=progress,
            kernels=args.kernels,
            max_iterations=args.max_iterations,
            **nominal,
        )
    finally:  # end the progress line, so that an error is a line of its own
        if show and time.perf_counter() - start > 0.5:
            print(file=sys.stderr)
    check_plausible(result, units=args.units, max_rms_residual=args.max_residual,
                    max_anchor_std=args.max_std)
    text = result.to_json(include_poses=args.poses) + "\n"
    toml_text = result.device(spec).to_toml_text() if args.write_device else None
    atomic_write_text(args.out, text)
    if toml_text is not None:
        atomic_write_text(args.write_device, toml_text)
    where = "the paper's gauge" if args.gauge is None else f"gauge {args.gauge}"
    if result.alignment is not None:
        a = result.alignment
        where = (f"the device file's frame (moved {a.angle * 57.29577951308232:.3g} deg and "
                 f"{float((a.translation ** 2).sum()) ** 0.5:.3g} m from the solver's gauge; "
                 f"anchors {a.rms_misfit:.3g} m RMS from the file's)")
    print(
        f"calibrated {m} cables from {result.n_poses} poses in {where} ({result.iterations} "
        f"iterations): RMS residual "
        f"{result.rms_residual:.3e}, condition number {result.condition_number:.3g}, "
        f"largest anchor std {result.anchor_std.max():.3e} m, "
        f"{len(result.outlier_poses)} outlier poses -> {args.out}"
    )
    return 0

