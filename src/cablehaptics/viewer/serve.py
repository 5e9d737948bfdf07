"""The viewer process's entry point: ``python -m cablehaptics.viewer.serve DESCRIPTION.json``.

Started by :class:`~cablehaptics.viewer.process.ViewerProcess`; it attaches to the shared
snapshot block, starts the viser server (loopback unless told otherwise), announces its port in
the block, renders the snapshots, and exits when its parent dies (``PR_SET_PDEATHSIG`` and a
poll of ``os.getppid()``) or on SIGTERM.
"""

from __future__ import annotations

import json
import os
import signal
import sys
import threading
from pathlib import Path


def main(argv: list[str] | None = None) -> int:
    from .process import set_parent_death_signal
    from .snapshot import SnapshotChannel

    args = sys.argv[1:] if argv is None else argv
    meta = json.loads(Path(args[0]).read_text())
    parent = int(meta["parent_pid"])
    set_parent_death_signal(signal.SIGTERM)
    if os.getppid() != parent:  # the parent died before the signal was armed
        return 1
    stop = threading.Event()
    signal.signal(signal.SIGTERM, lambda *_: stop.set())
    signal.signal(signal.SIGINT, signal.SIG_IGN)  # Ctrl-C goes to the loop, which stops us

    def watch_parent() -> None:
        while not stop.wait(0.2):
            if os.getppid() != parent:
                stop.set()

    threading.Thread(target=watch_parent, daemon=True).start()
    channel = SnapshotChannel(name=meta["channel"])
    try:
        from .app import ViewerApp, make_server

        server = make_server(meta.get("host", "127.0.0.1"), int(meta.get("port", 0)))
        app = ViewerApp(server, meta, channel)
        channel.set_viewer(os.getpid(), int(server.get_port()), 1)
    except Exception as exc:
        print(f"viewer: {type(exc).__name__}: {exc}", file=sys.stderr)
        channel.set_viewer(os.getpid(), 0, -1)
        channel.close()
        return 2
    try:
        app.run_live(stop)
    finally:
        channel.set_viewer(os.getpid(), 0, -1)
        server.stop()
        channel.close()
    return 0


if __name__ == "__main__":
    sys.exit(main())
