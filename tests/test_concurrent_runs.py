"""Two runs into one ``--out``: the log is created exclusively, so the second is refused and the
first's log is never mixed; a directory of another kind of output is refused unless --force."""

import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from cablehaptics.cli.main import main
from cablehaptics.errors import ConfigurationError
from cablehaptics.files import claim_output_dir
from cablehaptics.runtime import LogWriter, load_log

SRC = Path(__file__).resolve().parents[1] / "src"


def _run(out: Path, barrier: Path) -> subprocess.Popen:
    # Both children wait on the same file, then start their run at the same moment.
    code = (
        "import os, sys, time\n"
        f"while not os.path.exists({str(barrier)!r}): time.sleep(0.001)\n"
        "from cablehaptics.cli.main import main\n"
        f"sys.exit(main(['run', '--duration', '1', '--hand', 'none', '--quiet', '--out', "
        f"{str(out)!r}]))\n"
    )
    env = {**os.environ, "PYTHONPATH": str(SRC)}
    return subprocess.Popen([sys.executable, "-c", code], env=env, stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True)


def test_two_concurrent_runs_into_one_out(tmp_path):
    out, barrier = tmp_path / "same", tmp_path / "go"
    procs = [_run(out, barrier) for _ in range(2)]
    barrier.touch()
    results = [(p.wait(timeout=300), *p.communicate()) for p in procs]
    codes = sorted(r[0] for r in results)
    assert codes == [0, 2], results
    loser = next(r for r in results if r[0] == 2)
    lines = loser[2].strip().splitlines()
    assert len(lines) == 1 and "--out" in lines[0] and "another run" in lines[0], lines
    log = load_log(out)  # the winner's log, alone
    assert len(log) == 1000
    np.testing.assert_allclose(np.diff(log["t"]), 1e-3, rtol=1e-9)
    assert log.timing is not None
    assert sorted(p.name for p in out.iterdir()) == ["events.jsonl", "header.json",
                                                    "signals.f64", "timing.json"]


def test_log_writer_is_exclusive_in_process(tmp_path):
    first = LogWriter(tmp_path / "x", ["t", "v"])
    with pytest.raises(ConfigurationError, match="another run"):
        LogWriter(tmp_path / "x", ["t", "v"])
    first.append((0.0, 1.0))
    first.close()
    assert len(load_log(tmp_path / "x")) == 1
    (tmp_path / "file").write_text("x")
    with pytest.raises(ConfigurationError, match="names an existing file"):
        LogWriter(tmp_path / "file", ["t"])


def test_a_directory_of_another_kind_is_refused_unless_forced(tmp_path, capsys):
    exp = tmp_path / "exp"
    exp.mkdir()
    (exp / "metrics.json").write_text("{}")
    code = main(["run", "--duration", "0.01", "--hand", "none", "--quiet", "--out", str(exp)])
    err = capsys.readouterr().err.strip().splitlines()
    assert code == 2 and len(err) == 1 and "the output of an experiment" in err[0], err
    assert sorted(p.name for p in exp.iterdir()) == ["metrics.json"]
    assert main(["run", "--duration", "0.01", "--hand", "none", "--quiet", "--force",
                 "--out", str(exp)]) == 0
    assert len(load_log(exp)) == 10
    # ... but never over a log, even with --force.
    assert main(["run", "--duration", "0.01", "--hand", "none", "--quiet", "--force",
                 "--out", str(exp)]) == 2
    notes = tmp_path / "notes"
    notes.mkdir()
    (notes / "todo.txt").write_text("x")
    for kind in ("run", "experiment", "report"):
        with pytest.raises(ConfigurationError, match="other files"):
            claim_output_dir(notes, kind)
        claim_output_dir(notes, kind, force=True)
    run_dir = tmp_path / "runlog"
    LogWriter(run_dir, ["t"]).close()
    with pytest.raises(ConfigurationError, match="output of a run"):
        claim_output_dir(run_dir, "experiment")
    claim_output_dir(tmp_path / "new", "report")
    assert not (tmp_path / "new").exists()  # nothing created by the check
