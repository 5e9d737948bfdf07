"""The self-contained HTML report of every experiment.

:func:`build_report` runs each experiment of :data:`~cablehaptics.experiments.EXPERIMENTS` into
``out_dir/<name>/`` (or reuses a result already there, made with the same plant and quick flag),
then writes ``out_dir/report.html``: one section per experiment with its figures inlined as base64
PNG, a table of its key numbers beside the paper's own claims, and the device and scene parameters.
The page loads nothing from the network, so it reads the same offline.
"""

from __future__ import annotations

import base64
import html
import json
import math
import time
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

from ..errors import ConfigurationError

__all__ = ["build_report", "load_result", "render_html"]

_STYLE = """
body { font-family: system-ui, sans-serif; max-width: 1100px; margin: 2em auto; color: #222;
       line-height: 1.45; padding: 0 1em; }
h1 { border-bottom: 2px solid #444; } h2 { margin-top: 2.2em; border-bottom: 1px solid #bbb; }
table { border-collapse: collapse; margin: 0.8em 0; font-size: 0.93em; }
th, td { border: 1px solid #ccc; padding: 0.3em 0.6em; text-align: left; vertical-align: top; }
th { background: #f0f0f0; } td.num { text-align: right; font-variant-numeric: tabular-nums; }
.ok { color: #176317; font-weight: 600; } .miss { color: #a31515; font-weight: 600; }
figure { margin: 1em 0; } figure img { max-width: 100%; border: 1px solid #ddd; }
figcaption { font-size: 0.9em; color: #555; } .note { color: #555; font-size: 0.92em; }
details { margin: 0.6em 0; } pre { background: #f7f7f7; padding: 0.6em; overflow-x: auto;
font-size: 0.85em; }
"""


def load_result(directory: str | Path) -> dict[str, Any] | None:
    """The metrics of an experiment already run in ``directory``, or ``None`` if there are none.

    Raises:
        ConfigurationError: If ``metrics.json`` exists but is not valid JSON.
    """
    path = Path(directory) / "metrics.json"
    if not path.is_file():
        return None
    try:
        return json.loads(path.read_text())
    except json.JSONDecodeError as exc:
        raise ConfigurationError("metrics.json", str(path), f"valid JSON ({exc})") from exc


def build_report(
    out_dir: str | Path,
    *,
    plant: str = "lumped",
    quick: bool = False,
    executor=None,
    names: Sequence[str] | None = None,
    rerun: bool = False,
    progress: Callable[[str], None] | None = None,
) -> Path:
    """Run (or reuse) every experiment and write ``out_dir/report.html``.

    Args:
        out_dir: Report directory; experiment ``name`` goes to ``out_dir/name``.
        plant: ``"lumped"`` or ``"rigid"``, for the experiments that simulate the device.
        quick: Short runs and small grids (for tests and a first look).
        executor: Executor for sweeps (``None``: a local process pool on every core).
        names: Experiments to include, in order (default: all of ``EXPERIMENTS``).
        rerun: Run every experiment even if a matching result is in its directory.
        progress: Optional callback given one line of text per experiment.

    Returns:
        Path of the HTML file.
    """
    from . import EXPERIMENTS, run_experiment
    from .target import describe, paper_description

    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    chosen = list(EXPERIMENTS) if names is None else list(names)
    for name in chosen:
        if name not in EXPERIMENTS:
            raise ConfigurationError("experiment", name, f"one of {sorted(EXPERIMENTS)}")
    results: dict[str, dict[str, Any]] = {}
    start = time.perf_counter()
    for name in chosen:
        directory = out / name
        previous = None if rerun else load_result(directory)
        if (
            previous is not None
            and previous.get("quick") == quick
            and previous.get("plant", plant) == plant
            and previous.get("device", paper_description()) == describe()
        ):
            results[name] = previous
            if progress:
                progress(f"{name}: reused {directory / 'metrics.json'}")
            continue
        t0 = time.perf_counter()
        results[name] = run_experiment(
            name, directory, plant=plant, quick=quick, executor=executor
        )
        if progress:
            progress(f"{name}: ran in {time.perf_counter() - t0:.1f} s")
    total = time.perf_counter() - start
    page = render_html(results, out, elapsed_s=total, plant=plant, quick=quick)
    path = out / "report.html"
    path.write_text(page)
    return path


def render_html(
    results: dict[str, dict[str, Any]],
    out_dir: Path,
    *,
    elapsed_s: float | None = None,
    plant: str = "lumped",
    quick: bool = False,
) -> str:
    """The report page for already-computed results (each read from ``out_dir/<name>``)."""
    parts = [
        "<!DOCTYPE html>",
        '<html lang="en"><head><meta charset="utf-8">',
        "<title>cablehaptics: experiments of Section V</title>",
        f"<style>{_STYLE}</style></head><body>",
        "<h1>cablehaptics: the experiments of Section V, reproduced</h1>",
        "<p>Every experiment of Section V of <em>An Admittance Control Scheme for Haptic "
        "Interfaces Based on Cable-Driven Parallel Mechanisms</em>, and a Z-width map beyond it, "
        f"run on the simulated device with the <b>{html.escape(plant)}</b> plant"
        f"{' in <b>quick</b> mode (short runs, small grids)' if quick else ''}. Each section "
        "gives the figures, its key numbers beside the paper's claims, and the parameters. "
        "The numbers come from each experiment's <code>metrics.json</code>.</p>",
    ]
    from .target import describe

    dev = next((r["device"] for r in results.values() if isinstance(r.get("device"), dict)),
               describe())
    parts.append(f"<p>Device: <b>{html.escape(str(dev['name']))}</b>, {dev['n_cables']} cables "
                 f"({html.escape(str(dev['source']))}).</p>")
    if elapsed_s is not None:
        parts.append(f'<p class="note">Report built in {elapsed_s:.1f} s (experiments run or '
                     "reused).</p>")
    parts.append(_overview(results))
    device_shown = False
    for name, result in results.items():
        parts.append(_section(name, result, out_dir / name))
        if not device_shown and isinstance(result.get("parameters", {}).get("device"), dict):
            device = result["parameters"]["device"]
            device_shown = True
    if device_shown:
        parts.append("<h2>Device parameters</h2>")
        parts.append(_parameter_table(device))
    parts.append("</body></html>")
    return "\n".join(parts)


def _overview(results: dict[str, dict[str, Any]]) -> str:
    rows = ["<h2>Summary</h2><table><tr><th>experiment</th><th>quantity</th><th>value</th>"
            "<th>paper / target</th><th>met</th></tr>"]
    for name, result in results.items():
        for row in result.get("summary", []):
            if not row.get("headline"):
                continue
            rows.append(_summary_row(row, name))
    rows.append("</table>")
    return "\n".join(rows)


def _summary_row(row: dict[str, Any], name: str | None = None) -> str:
    met = row.get("met")
    mark = "" if met is None else ('<span class="ok">yes</span>' if met
                                   else '<span class="miss">no</span>')
    first = f"<td>{html.escape(name)}</td>" if name is not None else ""
    return (
        f"<tr>{first}<td>{html.escape(str(row.get('quantity', '')))}</td>"
        f'<td class="num">{html.escape(_fmt(row.get("value")))} '
        f"{html.escape(str(row.get('unit', '')))}</td>"
        f"<td>{html.escape(str(row.get('paper', '')))}</td><td>{mark}</td></tr>"
    )


def _section(name: str, result: dict[str, Any], directory: Path) -> str:
    title = result.get("title", name)
    parts = [f'<h2 id="{html.escape(name)}">{html.escape(title)}</h2>']
    if result.get("description"):
        parts.append(f"<p>{html.escape(result['description'])}</p>")
    rows = result.get("summary", [])
    if rows:
        parts.append("<table><tr><th>quantity</th><th>value</th><th>paper / target</th>"
                     "<th>met</th></tr>")
        parts.extend(_summary_row(row) for row in rows)
        parts.append("</table>")
    for note in result.get("notes", []):
        parts.append(f'<p class="note">{html.escape(note)}</p>')
    for figure in result.get("figures", []):
        path = directory / figure
        if not path.is_file():
            parts.append(f'<p class="miss">missing figure {html.escape(figure)}</p>')
            continue
        data = base64.b64encode(path.read_bytes()).decode("ascii")
        parts.append(
            f'<figure><img alt="{html.escape(figure)}" src="data:image/png;base64,{data}">'
            f"<figcaption>{html.escape(figure)}</figcaption></figure>"
        )
    params = result.get("parameters", {})
    scene = {k: v for k, v in params.items() if k != "device"}
    if scene:
        parts.append("<details><summary>Parameters of this experiment</summary>")
        parts.append(_parameter_table(scene))
        parts.append("</details>")
    return "\n".join(parts)


def _parameter_table(data: dict[str, Any], prefix: str = "") -> str:
    rows = ["<table><tr><th>parameter</th><th>value</th></tr>"]
    for key, value in _flatten(data, prefix):
        rows.append(f"<tr><td>{html.escape(key)}</td><td>{html.escape(_fmt(value))}</td></tr>")
    rows.append("</table>")
    return "\n".join(rows)


def _flatten(data: Any, prefix: str):
    if isinstance(data, dict):
        for key, value in data.items():
            yield from _flatten(value, f"{prefix}.{key}" if prefix else str(key))
    else:
        yield prefix, data


def _fmt(value: Any) -> str:
    if isinstance(value, bool) or value is None:
        return str(value)
    if isinstance(value, float):
        if not math.isfinite(value):
            return str(value)
        return f"{value:.4g}"
    if isinstance(value, list | tuple):
        if len(value) > 12:
            return "[" + ", ".join(_fmt(v) for v in value[:12]) + f", ... ({len(value)} values)]"
        return "[" + ", ".join(_fmt(v) for v in value) + "]"
    return str(value)
