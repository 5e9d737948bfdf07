"""Start, watch and stop the viewer in its own process.

The viewer (the viser web server and its scene) never runs in the control loop's process: a page
being served there stalls a 1 kHz loop for milliseconds. :class:`ViewerProcess` creates the
shared :class:`~cablehaptics.viewer.snapshot.SnapshotChannel`, starts ``python -m
cablehaptics.viewer.serve`` with a description of the device, the scene and the log columns,
and waits until it listens. The child dies with its parent: it asks the kernel for ``SIGTERM``
when the parent dies (``prctl(PR_SET_PDEATHSIG)``, set before ``exec`` and again in the child)
and also polls ``os.getppid()``. It runs on the CPUs the real-time loop leaves free (and at a lower
priority, ``nice`` 10, when the loop cannot have SCHED_FIFO), so it never competes with the loop.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
import tempfile
import time
from collections.abc import Mapping
from pathlib import Path
from typing import Any

from .._lifecycle import child_setup, set_parent_death_signal
from ..errors import CableHapticsError, ConfigurationError, DriverNotAvailableError
from .snapshot import SnapshotChannel

__all__ = ["LOOPBACK", "ViewerProcess", "check_viewer_installed", "host_warning",
           "may_use_fifo", "set_parent_death_signal", "viewer_placement"]

#: The viewer's default address: this machine only.
LOOPBACK = "127.0.0.1"


def check_viewer_installed() -> None:
    """Raise :class:`DriverNotAvailableError` with the fix if viser is missing."""
    try:
        import viser  # noqa: F401
    except ImportError as exc:
        raise DriverNotAvailableError(
            "the live view needs viser: pip install 'cablehaptics[viewer]'"
        ) from exc


def host_warning(host: str) -> str | None:
    """The warning to print for a viewer bound to ``host`` (``None`` for loopback)."""
    if host in (LOOPBACK, "localhost", "::1"):
        return None
    return (f"warning: the viewer listens on {host}: anyone who can reach this address can see "
            "the device and move the hand")


class ViewerProcess:
    """The viewer's process and the shared channel to it.

    Args:
        meta: What the viewer draws: ``columns`` (the log's), ``scene`` and ``device`` (their
            dicts), ``start_position``, and optionally ``log_dir`` (its events are shown),
            ``title``, ``simulated``, ``live_hand`` (whether the gizmo moves a hand).
        host: Address to listen on (default loopback; any other prints :func:`host_warning`).
        port: TCP port (0: a free one).
        timeout: How long to wait for the viewer to listen [s].
        cpus: The CPUs the viewer may run on: ``"auto"`` (the default) every CPU but the one
            a real-time loop is pinned to by default (:func:`~cablehaptics.runtime.pacing.
            companion_cpus`; none on a one-CPU machine), a set of indices, or ``None`` (any).
        nice: How much to lower the viewer's priority (``os.nice``): ``"auto"`` (the default)
            10 when this process may not use SCHED_FIFO (a normal-priority loop must not share
            its CPU time with the viewer), else none (a SCHED_FIFO loop is never preempted by a
            normal process, and a lowered viewer would only lose its frame rate to every other
            process of a busy machine); an integer 0..19, or ``None``: not lowered.

    Raises:
        DriverNotAvailableError: If viser is missing.
        CableHapticsError: If the viewer does not start within ``timeout``.
    """

    def __init__(self, meta: Mapping[str, Any], *, host: str = LOOPBACK, port: int = 0,
                 timeout: float = 60.0, cpus: set[int] | str | None = "auto",
                 nice: int | str | None = "auto") -> None:
        check_viewer_installed()
        if not isinstance(port, int) or isinstance(port, bool) or not 0 <= port <= 65535:
            raise ConfigurationError("port", port, "a TCP port 0..65535 (0: a free one)")
        columns = list(meta["columns"])
        self.channel = SnapshotChannel(len(columns))
        info = dict(meta)
        info.update(channel=self.channel.name, host=host, port=port, parent_pid=os.getpid())
        fd, path = tempfile.mkstemp(prefix="cablehaptics-view-", suffix=".json")
        with os.fdopen(fd, "w") as f:
            json.dump(info, f, default=_jsonable)
        self._meta_path = Path(path)
        warning = host_warning(host)
        if warning:
            print(warning, file=sys.stderr)
        env = dict(os.environ)
        src = str(Path(__file__).resolve().parents[2])
        env["PYTHONPATH"] = src + (os.pathsep + env["PYTHONPATH"] if env.get("PYTHONPATH")
                                   else "")
        # the child's messages go to a file (a pipe nobody reads could fill and block it)
        self._err = tempfile.TemporaryFile()
        self.placement = viewer_placement(cpus, nice)
        self.proc = subprocess.Popen(
            [sys.executable, "-m", "cablehaptics.viewer.serve", str(path)],
            env=env,
            stdin=subprocess.DEVNULL,
            stdout=subprocess.DEVNULL,
            stderr=self._err,
            preexec_fn=child_setup(*self.placement),
        )
        self.host = host
        self.port = 0
        deadline = time.monotonic() + timeout
        while True:
            _pid, port_now, ready = self.channel.viewer()
            if ready == 1:
                self.port = port_now
                break
            if ready < 0 or self.proc.poll() is not None:
                err = self._stderr()
                self.close()
                raise CableHapticsError(f"the viewer did not start: {err or 'exited'}")
            if time.monotonic() > deadline:
                self.close()
                raise CableHapticsError(f"the viewer did not start within {timeout:g} s")
            time.sleep(0.02)

    @property
    def url(self) -> str:
        """The page's address."""
        host = "localhost" if self.host == "0.0.0.0" else self.host
        return f"http://{host}:{self.port}"

    @property
    def alive(self) -> bool:
        return self.proc.poll() is None

    def _stderr(self) -> str:
        """The last line the viewer wrote to stderr."""
        try:
            self.proc.wait(2)
        except subprocess.TimeoutExpired:
            pass
        self._err.seek(0)
        lines = self._err.read().decode(errors="replace").strip().splitlines()
        return lines[-1] if lines else ""

    def close(self, timeout: float = 5.0) -> None:
        """Stop the viewer and remove the shared block and the description file."""
        if self.proc.poll() is None:
            self.proc.terminate()
            try:
                self.proc.wait(timeout)
            except subprocess.TimeoutExpired:
                self.proc.kill()
                self.proc.wait(timeout)
        self._err.close()
        self.channel.close()
        try:
            self._meta_path.unlink()
        except FileNotFoundError:
            pass

    def __enter__(self) -> ViewerProcess:
        return self

    def __exit__(self, *exc: Any) -> None:
        self.close()


def viewer_placement(cpus: set[int] | str | None = "auto",
                     nice: int | str | None = "auto") -> tuple[frozenset[int] | None, int | None]:
    """Where a companion of the real-time loop runs: ``(cpus, nice)`` with ``"auto"`` resolved
    (the CPUs: every CPU but the loop's, :func:`~cablehaptics.runtime.pacing.companion_cpus`;
    nice: 10 unless this process may use SCHED_FIFO, :func:`may_use_fifo`).

    Raises:
        ConfigurationError: If ``cpus`` or ``nice`` is not one of the forms documented in
            :class:`ViewerProcess`.
    """
    from ..runtime.pacing import companion_cpus

    if cpus == "auto":
        chosen = companion_cpus("auto")
    elif cpus is None:
        chosen = None
    elif isinstance(cpus, set | frozenset | list | tuple) and cpus and all(
            isinstance(c, int) and not isinstance(c, bool) and c >= 0 for c in cpus):
        chosen = set(cpus)
    else:
        raise ConfigurationError("viewer.cpus", cpus, "'auto', a set of CPU indices, or None")
    if nice == "auto":
        nice = None if may_use_fifo() else 10
    if nice is not None and (isinstance(nice, bool) or not isinstance(nice, int)
                             or not 0 <= nice <= 19):
        raise ConfigurationError("viewer.nice", nice, "'auto', an integer 0..19, or None")
    return (frozenset(chosen) if chosen else None), (nice or None)


def may_use_fifo() -> bool:
    """Whether this process may switch to SCHED_FIFO: root (CAP_SYS_NICE assumed) or a
    non-zero ``RLIMIT_RTPRIO``."""
    try:
        import resource

        if os.geteuid() == 0:
            return True
        return resource.getrlimit(resource.RLIMIT_RTPRIO)[0] != 0
    except (ImportError, AttributeError, OSError, ValueError):
        return False


def _jsonable(value: Any) -> Any:
    tolist = getattr(value, "tolist", None)
    if tolist is not None:
        return tolist()
    return str(value)
