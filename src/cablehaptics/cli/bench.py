"""``cablehaptics bench``: run every benchmark and check it against its target."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path


def register(subparsers: argparse._SubParsersAction) -> None:
    p = subparsers.add_parser(
        "bench",
        help="run the performance benchmarks against their targets",
        description=(
            "Run every benchmark after a warm-up, with its baseline in the same run, and write a "
            "JSON file and a Markdown table. Timings are medians (and p99 where stated)."
        ),
    )
    p.add_argument("--quick", action="store_true", help="shorter runs, under about 60 s in all")
    p.add_argument("--json", type=Path, default=Path("bench.json"), help="JSON output file")
    p.add_argument(
        "--markdown", type=Path, default=None, help="Markdown table file (default: JSON path .md)"
    )
    p.add_argument(
        "--only",
        action="append",
        choices=_topics(),
        help="run only this topic (repeatable)",
    )
    p.set_defaults(func=_run)


def _run(args: argparse.Namespace) -> int:
    from ..bench.runner import TOPICS, run_benchmarks, write_report

    report = run_benchmarks(
        quick=args.quick,
        topics=args.only or TOPICS,
        progress=lambda line: print(line, file=sys.stderr, flush=True),
    )
    markdown = args.markdown or args.json.with_suffix(".md")
    write_report(report, args.json, markdown)
    print(report.markdown())
    print(f"wrote {args.json} and {markdown}")
    return 1 if report.errors else 0


def _topics() -> list[str]:
    """The benchmark topics (the runner imports no topic module, so this stays light)."""
    from ..bench.runner import TOPICS

    return list(TOPICS)
