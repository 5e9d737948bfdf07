"""Replays: a recorded run (also one killed mid-run) played through the live view's scene."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from cablehaptics.cli.main import main
from cablehaptics.errors import ConfigurationError
from cablehaptics.experiments.scenarios import build_session, run_session
from cablehaptics.runtime import load_log

SRC = str(Path(__file__).resolve().parents[1] / "src")


@pytest.fixture(scope="module")
def killed_run(tmp_path_factory):
    """A real-time ``cablehaptics run`` killed with SIGKILL after it logged for a while."""
    out = tmp_path_factory.mktemp("killed") / "log"
    proc = subprocess.Popen(
        [sys.executable, "-m", "cablehaptics.cli.main", "run", "--realtime", "--duration", "30",
         "--quiet", "--out", str(out)], env={**os.environ, "PYTHONPATH": SRC},
        stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    try:
        deadline = time.monotonic() + 60
        signals = out / "signals.f64"
        while time.monotonic() < deadline:
            if signals.exists() and signals.stat().st_size > 8 * 200 * 300:
                break
            time.sleep(0.1)
    finally:
        os.kill(proc.pid, signal.SIGKILL)
        proc.wait()
    return out


def test_replay_of_a_killed_run_plays_and_seeks(killed_run):
    pytest.importorskip("viser")
    from cablehaptics.viewer.replay import ReplayViewer

    log = load_log(killed_run)
    assert log.timing is None and len(log) > 200  # cut short, records up to the last flush
    with ReplayViewer(killed_run, port=0, speed=5.0, autoplay=False) as rv:
        assert not rv.complete
        t = log.time
        # index: the last record at or before t
        for k in (0, 1, len(t) // 2, len(t) - 1):
            assert rv.index(t[k]) == k
            assert rv.index(t[k] + 0.4 / 1000) == k
        assert rv.index(-1.0) == 0 and rv.index(1e9) == len(t) - 1
        frames = rv.app.frames
        rv.seek(t[len(t) // 2])
        assert rv.app.frames == frames + 1
        assert rv.t == t[len(t) // 2]
        # playing at 5x covers about 5 s of log per second of wall time
        rv.seek(t[0])
        rv.set_playing(True)
        time.sleep(0.6)
        rv.set_playing(False)
        advanced = rv.t - t[0]
        assert 0.5 < advanced <= 5.0 * 3.0
        assert rv.url.startswith("http://127.0.0.1:")


def test_replay_rejects_what_is_not_a_replayable_log(tmp_path):
    pytest.importorskip("viser")
    from cablehaptics.viewer.replay import ReplayViewer

    with pytest.raises(ConfigurationError, match=r"header\.json"):
        ReplayViewer(tmp_path)
    s = build_session("free", hand=None)
    from cablehaptics.runtime import run_loop

    run_loop(s.device, s.controller, duration=0.01, log=tmp_path / "bare")  # no scene in it
    with pytest.raises(ConfigurationError, match=r"metadata\.device"):
        ReplayViewer(tmp_path / "bare")


def test_replay_of_a_demo_directory_finds_its_log(tmp_path):
    pytest.importorskip("viser")
    from cablehaptics.viewer.replay import ReplayViewer

    s = build_session("box_sphere")
    run_session(s, tmp_path / "log", duration=0.2)
    with ReplayViewer(tmp_path, autoplay=False) as rv:
        assert rv.complete and len(rv.time) == 200
        np.testing.assert_allclose(rv.time[[0, -1]], [0.0, 0.199])


def test_cli_view_of_a_missing_run_is_one_line_and_exit_2(tmp_path, capsys):
    pytest.importorskip("viser")
    assert main(["view", str(tmp_path / "nothing")]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "header.json" in err[0]
