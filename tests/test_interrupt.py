"""Ctrl-C and SIGKILL on the long commands, with real processes and real signals.

``experiment`` and ``report`` run sweeps on a local process pool. SIGINT to the parent (what
Ctrl-C delivers) must stop the workers and exit with 130; SIGKILL to the parent (no clean-up
at all) must not leave orphaned workers behind.
"""

import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

SRC = Path(__file__).resolve().parents[1] / "src"
pytestmark = pytest.mark.skipif(not Path("/proc/self/task").is_dir(), reason="needs /proc")


def children(pid: int) -> set[int]:
    out: set[int] = set()
    try:
        for task in Path(f"/proc/{pid}/task").iterdir():
            text = (task / "children").read_text().split()
            out.update(int(c) for c in text)
    except (FileNotFoundError, ProcessLookupError):
        pass
    return out


def alive(pid: int) -> bool:
    try:
        stat = Path(f"/proc/{pid}/stat").read_text()
    except (FileNotFoundError, ProcessLookupError):
        return False
    return stat.rsplit(")", 1)[1].split()[0] != "Z"  # a zombie has exited


def start(args, tmp_path):
    env = {**os.environ, "PYTHONPATH": str(SRC)}
    return subprocess.Popen([sys.executable, "-m", "cablehaptics.cli.main", *args], cwd=tmp_path,
                            env=env, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                            start_new_session=True)


def wait_for_workers(proc, count=1, timeout=120.0) -> set[int]:
    end = time.monotonic() + timeout
    while time.monotonic() < end:
        kids = {k for k in children(proc.pid) if alive(k)}
        if len(kids) >= count:
            time.sleep(0.5)  # let them start on their tasks
            return {k for k in children(proc.pid) if alive(k)} | kids
        if proc.poll() is not None:
            pytest.fail(f"the command ended before starting workers: {proc.communicate()}")
        time.sleep(0.05)
    proc.kill()
    pytest.fail("no worker processes appeared")


def wait_gone(pids, timeout=10.0) -> set[int]:
    end = time.monotonic() + timeout
    while time.monotonic() < end:
        left = {p for p in pids if alive(p)}
        if not left:
            return set()
        time.sleep(0.05)
    return {p for p in pids if alive(p)}


@pytest.mark.parametrize("command, group", [
    (["experiment", "stability", "--quick", "--workers", "2", "--out", "exp"], True),
    (["experiment", "stability", "--quick", "--workers", "2", "--out", "exp"], False),
    (["report", "--quick", "--out", "rep"], True),
])
def test_ctrl_c_stops_the_workers_and_exits_130(tmp_path, command, group):
    """``group``: SIGINT to the whole process group, as a terminal's Ctrl-C; else the parent."""
    proc = start(command, tmp_path)
    workers = wait_for_workers(proc, 2 if command[0] == "experiment" else 1)
    t0 = time.monotonic()
    if group:
        os.killpg(proc.pid, signal.SIGINT)
    else:
        proc.send_signal(signal.SIGINT)
    try:
        _, err = proc.communicate(timeout=30)
    except subprocess.TimeoutExpired:
        proc.kill()
        pytest.fail("SIGINT was ignored for 30 s")
    assert proc.returncode == 130, err
    assert "Traceback" not in err, err
    assert err.strip().splitlines()[-1].endswith("interrupted")
    assert wait_gone(workers) == set(), "workers survived the interrupt"
    assert time.monotonic() - t0 < 30


def test_sigkill_of_the_parent_leaves_no_orphans(tmp_path):
    proc = start(["experiment", "stability", "--quick", "--workers", "2", "--out", "exp"],
                 tmp_path)
    workers = wait_for_workers(proc, 2)
    proc.send_signal(signal.SIGKILL)
    proc.wait(timeout=10)
    left = wait_gone(workers, timeout=10.0)
    for pid in left:  # clean up before failing
        os.kill(pid, signal.SIGKILL)
    assert left == set(), f"orphaned workers: {sorted(left)}"


HALF_BUILT = """
import os, signal, sys
from cablehaptics.experiments.executor import interruptible

class HalfBuilt:
    # As llvmlite's OutputString: __init__ interrupted before _ptr is set; __del__ then fails.
    def __init__(self, interrupt):
        if interrupt:
            os.kill(os.getpid(), signal.SIGINT)
        self._ptr = None

    def __del__(self):
        self._ptr

def main(interrupt):
    try:
        with interruptible():
            obj = HalfBuilt(interrupt)
            del obj._ptr          # without an interrupt: a destructor that fails all the same
            del obj
    except KeyboardInterrupt:
        print("interrupted", file=sys.stderr)
        return 130
    return 0

sys.exit(main(sys.argv[1] == "1"))
"""


@pytest.mark.parametrize("interrupt", [True, False])
def test_a_destructor_failing_after_an_interrupt_prints_no_traceback(interrupt):
    """An interrupt inside a constructor leaves a half-built object whose ``__del__`` fails;
    after an interrupt that is not printed, and without one it still is (the hook stays honest)."""
    env = {**os.environ, "PYTHONPATH": str(SRC)}
    proc = subprocess.run([sys.executable, "-c", HALF_BUILT, "1" if interrupt else "0"],
                          env=env, capture_output=True, text=True, timeout=60)
    if interrupt:
        assert proc.returncode == 130, proc.stderr
        assert proc.stderr.strip() == "interrupted"
    else:
        assert proc.returncode == 0, proc.stderr
        assert "AttributeError" in proc.stderr and "Exception ignored" in proc.stderr
