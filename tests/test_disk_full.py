"""A full disk loses nothing: on a small tmpfs, ``run`` stops with an event and a loadable log;
``export``, ``plot`` and ``calibrate`` leave no empty or partial file (atomic writes).

The tests mount a tmpfs of a few hundred kilobytes (they need root and mount permission) and
are skipped, with the reason, where that is not possible.
"""

import json
import subprocess
import uuid
from pathlib import Path

import numpy as np
import pytest

from cablehaptics.cli.main import main
from cablehaptics.errors import OutputError
from cablehaptics.files import atomic_write_bytes, atomic_write_text
from cablehaptics.runtime import load_log


def _mount(size: str, base: Path) -> Path:
    point = base / f"tmpfs-{uuid.uuid4().hex[:8]}"
    point.mkdir()
    proc = subprocess.run(["mount", "-t", "tmpfs", "-o", f"size={size}", "tmpfs", str(point)],
                          capture_output=True, text=True)
    if proc.returncode != 0:
        pytest.skip(f"cannot mount a tmpfs here ({proc.stderr.strip() or 'not permitted'})")
    return point


@pytest.fixture
def small_disk(tmp_path):
    """A 512 KiB tmpfs, unmounted afterwards."""
    point = _mount("512k", tmp_path)
    yield point
    subprocess.run(["umount", "-l", str(point)], capture_output=True)


def fill(disk: Path, leave: int) -> None:
    """Fill ``disk`` until at most ``leave`` bytes remain."""
    import os

    st = os.statvfs(disk)
    free = st.f_bavail * st.f_frsize
    if free > leave:
        with open(disk / "filler", "wb") as fh:
            try:
                fh.write(b"\1" * (free - leave))
            except OSError:
                pass


def files(root: Path) -> set[str]:
    return {str(p.relative_to(root)) for p in root.rglob("*")}


def one_error_line(capsys) -> str:
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1, err
    return err[0]


def test_run_on_a_full_disk_stops_with_an_event_and_a_loadable_log(small_disk, capsys):
    out = small_disk / "run"
    code = main(["run", "--duration", "10", "--hand", "none", "--quiet", "--out", str(out)])
    line = one_error_line(capsys)
    assert code == 2
    assert "no space left on the device" in line and "signals.f64" in line
    log = load_log(out)
    assert len(log) > 50  # what was written before the disk filled up is kept ...
    dt = np.diff(log["t"])
    np.testing.assert_allclose(dt, dt[0], rtol=1e-9)  # ... as whole records, in order
    failed = log.events_named("log_write_failed")
    assert len(failed) == 1
    assert failed[0]["detail"]["reason"] == "no space left on the device"
    assert failed[0]["detail"]["records_kept"] == len(log)
    assert not (out / ".reserve").exists()
    size = (out / "signals.f64").stat().st_size
    assert size == len(log) * 8 * len(log.columns)


@pytest.fixture(scope="module")
def a_log(tmp_path_factory):
    out = tmp_path_factory.mktemp("logs") / "run"
    assert main(["run", "--duration", "0.5", "--hand", "explore", "--quiet",
                 "--out", str(out)]) == 0
    return out


def test_export_to_a_full_disk_leaves_no_partial_csv(a_log, small_disk, capsys):
    target = small_disk / "run.csv"
    target.write_text("previous export\n")
    fill(small_disk, 8 * 1024)
    before = files(small_disk)
    code = main(["export", str(a_log), "--csv", str(target)])
    line = one_error_line(capsys)
    assert code == 2 and "no space left" in line and "run.csv" in line
    assert files(small_disk) == before  # no temporary file left behind
    assert target.read_text() == "previous export\n"  # the old file is intact


def test_plot_to_a_full_disk_leaves_no_empty_png(a_log, small_disk, capsys):
    fill(small_disk, 4 * 1024)
    figs = small_disk / "figs"
    code = main(["plot", str(a_log), "--out", str(figs)])
    line = one_error_line(capsys)
    assert code == 2 and "no space left" in line
    for png in figs.glob("*"):
        assert png.suffix == ".png" and png.stat().st_size > 1000, png  # complete or absent
    assert not list(small_disk.rglob("*.part"))


def test_calibrate_to_a_full_disk_writes_nothing_partial(small_disk, tmp_path, capsys):
    data = tmp_path / "data"
    assert main(["synth-calibration", str(data), "--poses", "30"]) == 0
    capsys.readouterr()
    fill(small_disk, 1024)
    result = small_disk / "result.json"
    code = main(["calibrate", str(data / "measurements.csv"), "--visits",
                 str(data / "visits.csv"), "--out", str(result), "--poses", "--quiet"])
    line = one_error_line(capsys)
    assert code == 2 and "result.json" in line and "no space left" in line
    assert files(small_disk) == {"filler"}


def test_atomic_write_keeps_the_old_content_on_any_failure(tmp_path):
    path = tmp_path / "x.json"
    atomic_write_text(path, json.dumps({"v": 1}))
    with pytest.raises(RuntimeError):
        from cablehaptics.files import atomic_write

        with atomic_write(path) as fh:
            fh.write('{"v": 2, "trunc')
            raise RuntimeError("the writer failed half-way")
    assert json.loads(path.read_text()) == {"v": 1}
    assert files(tmp_path) == {"x.json"}
    with pytest.raises(OutputError, match="cannot write"):
        atomic_write_bytes(tmp_path / "no" / "such" / "dir.bin", b"x")
