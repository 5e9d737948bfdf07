"""Figures people look at: Bode helpers, the timing plot's first period, per-cable colours and
legends for m = 8, the workspace figure, units in the report's parameter tables (files and data,
not pixels)."""

from __future__ import annotations

import numpy as np
import pytest

from cablehaptics.cli.main import main
from cablehaptics.experiments.common import spec_parameters
from cablehaptics.experiments.scenarios import build_session, run_session
from cablehaptics.plotting import (
    cable_colors,
    log_frequency_axis,
    plot_tensions,
    plot_timing,
    unwrap_degrees,
)


def test_unwrap_degrees_recovers_a_phase_lag_beyond_180_degrees():
    f = np.geomspace(0.5, 200.0, 40)
    true = -360.0 * f * 0.004 - 90.0 * f / (f + 5.0)  # a delay of 4 ms and a lag: down to -378
    wrapped = (true + 180.0) % 360.0 - 180.0
    assert np.max(np.abs(np.diff(wrapped))) > 180.0  # the wrapped curve jumps
    np.testing.assert_allclose(unwrap_degrees(wrapped), true, atol=1e-9)


def test_log_frequency_axis_labels_plain_numbers_at_1_2_5():
    from matplotlib.figure import Figure

    fig = Figure()
    ax = fig.add_subplot()
    ax.plot([0.5, 50.0], [0.0, 1.0])
    log_frequency_axis(ax)
    ax.set_xlim(0.5, 50.0)
    fig.canvas.draw() if hasattr(fig.canvas, "draw") else None
    ticks = [t for t in ax.get_xticks() if 0.5 <= t <= 50.0]
    labels = [ax.xaxis.get_major_formatter()(t, 0) for t in ticks]
    assert labels == ["0.5", "1", "2", "5", "10", "20", "50"]
    assert ax.xaxis.get_minor_formatter()(3.0, 0) == ""


@pytest.fixture(scope="module")
def short_log():
    s = build_session("box_sphere")
    return run_session(s, None, duration=0.2).log


def test_timing_plot_marks_the_first_period_and_scales_to_the_rest(short_log):
    log = short_log
    k = log.columns.index("compute_time")
    log.data[0, k] = 0.8  # a first period that compiled kernels: 800 ms
    fig = plot_timing(log)
    ax = fig.axes[0]
    rest = 1e6 * log["compute_time"][1:]
    top = ax.get_ylim()[1]
    assert top < 1e5 and top >= np.max(rest)  # the scale is the other periods', in us
    texts = [t.get_text() for t in ax.texts]
    assert any("first period 800.0 ms" in t for t in texts)
    # the p99 line is the other periods' p99
    p99 = float(np.percentile(rest, 99))
    assert any(f"p99 {p99:.0f} us" in line.get_label() for line in ax.get_lines())


def test_eight_cables_get_distinct_colours_and_a_legend_that_fits():
    colors = cable_colors(8)
    assert len(set(colors)) == 8
    assert len(set(cable_colors(12))) == 12
    from cablehaptics.runtime import RunLog

    m = 8
    cols = ["t"] + [f"tension_{i}" for i in range(1, m + 1)] + [
        f"torque_command_{i}" for i in range(1, m + 1)]
    t = np.linspace(0.0, 1.0, 50)
    data = np.column_stack([t] + [10 + i + t for i in range(m)] + [0.1 * i + t for i in range(m)])
    fig = plot_tensions(RunLog(cols, data))
    legend = fig.legends[0]
    assert [x.get_text() for x in legend.get_texts()] == [str(i) for i in range(1, 9)]
    line_colors = {tuple(np.round(line.get_color(), 3)) for line in fig.axes[0].get_lines()}
    assert len(line_colors) == 8
    # the legend sits outside both axes: it covers no data
    fig.canvas.draw() if hasattr(fig.canvas, "draw") else fig.savefig(__import__("io").BytesIO())
    box = legend.get_window_extent()
    for ax in fig.axes:
        assert not box.overlaps(ax.get_window_extent())


def test_report_parameter_tables_carry_units():
    from cablehaptics.device.spec import paper_device

    data = spec_parameters(paper_device())
    assert data["platform"] == {"mass [kg]": paper_device().platform.mass}
    assert "radius [m]" in data["reel"]
    assert "anchors [m]" in data
    for section in ("platform", "reel", "actuator", "cable", "sensor"):
        for key in data[section]:
            assert key.endswith("]") and " [" in key, (section, key)
    assert "max_stretch [-]" in data["cable"]


def test_device_plot_writes_the_workspace_figure(tmp_path, capsys):
    out = tmp_path / "ws.png"
    assert main(["device", "--resolution", "0.1", "--plot", str(out)]) == 0
    assert out.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n" and out.stat().st_size > 10000
    bad = tmp_path / "ws.txt"
    assert main(["device", "--resolution", "0.1", "--plot", str(bad)]) == 2
    assert not bad.exists()
    assert "--plot" in capsys.readouterr().err
