"""Cables that never go slack: with the stretch compensation and the tracking floor, the demo and
the trajectory tour keep every true tension at or above half the minimum tension, contact onsets
included; the paper's fixed floor does not. (The compensation is off by default, see
test_stretch_compensation.py: the defaults do not meet this.)"""

import numpy as np
import pytest

from cablehaptics.experiments.recording import record_closed_loop
from cablehaptics.experiments.scenarios import build_session

HALF = 0.5 * 5.0  # half of actuator.min_tension of the paper device [N]


def _demo_min_tension(**options):
    s = build_session("box_sphere", controller_options={"stretch_compensation": True, **options})
    rec = record_closed_loop(s.device, s.controller, s.duration, dt=s.dt)
    return float(np.nanmin(rec.tensions))


def test_compensated_demo_keeps_every_cable_taut():
    assert _demo_min_tension() >= HALF


def test_the_fixed_floor_slackens_a_cable_in_the_same_demo():
    # the cause the tracking floor removes: the same run with the paper's floor tau_min
    assert _demo_min_tension(tracking_floor=False) < 1.0


@pytest.mark.parametrize("options", [{}, {"feedforward": "full"}])
def test_trajectory_tour_keeps_every_cable_taut(options):
    from cablehaptics.environment import builtin_scene
    from cablehaptics.experiments import trajectory

    path = trajectory._path(1.0)
    rec = trajectory._tour(builtin_scene("box_sphere"), path, "lumped", path[-1][0] + 0.3,
                           {"stretch_compensation": True, **options})[0]
    assert float(np.nanmin(rec.tensions)) >= HALF
