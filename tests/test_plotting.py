"""The standard figures: handles returned, data drawn, files written (no pixel checks)."""

import numpy as np
from matplotlib.figure import Figure

import cablehaptics as ch
from _runtime_fakes import FakeController, FakeDevice
from cablehaptics.environment import builtin_scene
from cablehaptics.plotting import (
    plot_forces,
    plot_tensions,
    plot_timing,
    plot_trajectory,
    save_standard_figures,
    standard_figures,
)
from cablehaptics.runtime import run_loop


def _log():
    spec = ch.paper_device()
    home = spec.home_position()
    path = lambda t: (home[0] + 0.1 * t, home[1], home[2] + 0.05 * t)  # noqa: E731
    return run_loop(FakeDevice(spec, path), FakeController(spec), duration=0.2).log


def test_figures_draw_the_logged_signals():
    log = _log()
    fig = plot_trajectory(log, builtin_scene("box_sphere"))
    assert isinstance(fig, Figure)
    line = fig.axes[0].lines[0]
    x, y, z = line.get_data_3d()
    np.testing.assert_array_equal(y, log["p_y"])
    np.testing.assert_array_equal(x, log["p_x"])
    np.testing.assert_array_equal(z, log["p_z"])
    assert len(fig.axes[0].lines) > 2  # the box's 12 edges are drawn too
    forces = plot_forces(log)
    np.testing.assert_array_equal(forces.axes[0].lines[1].get_ydata(), log["f_sensor_y"])
    np.testing.assert_array_equal(forces.axes[2].lines[0].get_ydata(), 1e3 * log["penetration"])
    tensions = plot_tensions(log)
    np.testing.assert_array_equal(tensions.axes[0].lines[2].get_ydata(), log["tension_3"])
    timing = plot_timing(log)
    # the first period (start-up) is marked apart: the line is every later period
    np.testing.assert_allclose(timing.axes[0].lines[0].get_ydata(),
                               1e6 * log["compute_time"][1:])
    assert set(standard_figures(log)) == {"trajectory", "forces", "tensions", "timing"}


def test_save_standard_figures_writes_pngs(tmp_path):
    paths = save_standard_figures(_log(), tmp_path / "fig")
    assert sorted(paths) == ["forces", "tensions", "timing", "trajectory"]
    for p in paths.values():
        assert p.read_bytes()[:4] == b"\x89PNG" and p.stat().st_size > 1000
