"""``cablehaptics export``: write a run log as CSV with named columns."""

from __future__ import annotations

import argparse
from pathlib import Path


def register(subparsers: argparse._SubParsersAction) -> None:
    p = subparsers.add_parser(
        "export",
        help="export a run log (CSV with named columns: t, p_x, p_y, p_z, tension_1, ...)",
        description="Export a run log directory to CSV, one row per control step.",
    )
    p.add_argument("run", type=Path, help="run log directory")
    p.add_argument("--csv", nargs="?", const=True, default=True, metavar="PATH",
                   help="write CSV to PATH (default: RUN/run.csv)")
    p.add_argument("--columns", default=None,
                   help="comma-separated columns to export (default: all)")
    p.set_defaults(func=_run)


def _run(args: argparse.Namespace) -> int:
    from ..runtime import export_csv

    path = args.run / "run.csv" if args.csv is True else Path(args.csv)
    columns = None if args.columns is None else [c.strip() for c in args.columns.split(",")]
    out = export_csv(args.run, path, columns=columns)
    print(f"wrote {out}")
    return 0
