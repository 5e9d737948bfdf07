"""The HTML report: every figure inline, no external URL, results reused; the CLI commands."""

import base64
import json
import re

from cablehaptics.cli.main import main
from cablehaptics.experiments.report import build_report, render_html


def test_report_inlines_figures_and_reuses_results(tmp_path):
    path = build_report(tmp_path, quick=True, names=["edges", "bounce"])
    page = path.read_text()
    images = re.findall(r'src="data:image/png;base64,([^"]+)"', page)
    figures = []
    for name in ("edges", "bounce"):
        metrics = json.loads((tmp_path / name / "metrics.json").read_text())
        figures += [(tmp_path / name / f).read_bytes() for f in metrics["figures"]]
    assert len(images) == len(figures) >= 2
    assert sorted(base64.b64decode(i) for i in images) == sorted(figures)
    assert not re.search(r"(src|href)\s*=\s*\"(https?:)?//", page)
    assert "http://" not in page and "https://" not in page
    assert "Device parameters" in page and "apex errors" in page
    # A second build reuses the results: the metrics files are not rewritten.
    before = {n: (tmp_path / n / "metrics.json").stat().st_mtime_ns for n in ("edges", "bounce")}
    lines = []
    build_report(tmp_path, quick=True, names=["edges", "bounce"], progress=lines.append)
    after = {n: (tmp_path / n / "metrics.json").stat().st_mtime_ns for n in ("edges", "bounce")}
    assert before == after and all("reused" in line for line in lines)


def test_render_marks_a_missing_figure(tmp_path):
    page = render_html({"x": {"title": "X", "figures": ["gone.png"], "summary": []}}, tmp_path)
    assert "missing figure gone.png" in page


def test_cli_experiment_and_errors(tmp_path, capsys):
    out = tmp_path / "bounce"
    assert main(["experiment", "bounce", "--quick", "--workers", "1", "--out", str(out)]) == 0
    assert (out / "metrics.json").is_file() and (out / "bounce.png").is_file()
    assert "apex errors" in capsys.readouterr().out
    assert main(["report", "--quick", "--out", str(tmp_path / "nothing"), "--dask",
                 "tcp://127.0.0.1:1"]) == 2
    assert "Dask scheduler" in capsys.readouterr().err
