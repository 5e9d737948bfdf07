"""``cablehaptics view``: the live 3D browser view with a person's hand, or a replay of a run."""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path


def register(subparsers: argparse._SubParsersAction) -> None:
    p = subparsers.add_parser(
        "view",
        help="live 3D view in the browser with a draggable hand, or replay a recorded run",
        description=(
            "Without RUN_DIR: run the simulated device in real time with a person's hand: drag "
            "the gizmo (or use the arrow and page keys) to move the hand's target and push the "
            "handle into the scene. The run is logged to --out, replayable later. With RUN_DIR: "
            "replay that run's log (also one that was killed) with a time slider at any speed. "
            "The page is served on 127.0.0.1 only unless --host is given. Needs the 'viewer' "
            "extra: pip install 'cablehaptics[viewer]'. See docs/viewer.md."
        ),
    )
    p.add_argument("run_dir", nargs="?", type=Path, default=None,
                   help="a run's log directory to replay (default: a live session)")
    p.add_argument("--scene", default="box_sphere",
                   help="live: built-in scene name or scene TOML file (default: box_sphere)")
    p.add_argument("--device", type=Path, default=None,
                   help="live: device TOML file (default: the paper's device)")
    p.add_argument("--plant", choices=["lumped", "rigid"], default="lumped",
                   help="live: simulated plant (default: lumped)")
    p.add_argument("--duration", type=float, default=3600.0,
                   help="live: longest run [s] (default 3600; stop earlier from the page or "
                        "with Ctrl-C)")
    p.add_argument("--out", type=Path, default=None,
                   help="live: log directory (default: runs/view-<date>-<time>)")
    p.add_argument("--speed", type=float, default=1.0,
                   help="replay: initial speed, x real time (default 1)")
    p.add_argument("--host", default="127.0.0.1",
                   help="address to serve the page on (default 127.0.0.1: this machine only; "
                        "any other address lets others on the network see and move the hand)")
    p.add_argument("--port", type=int, default=8080, help="TCP port (default 8080; 0: any)")
    p.set_defaults(func=_run)


def _run(args: argparse.Namespace) -> int:
    from ..viewer.process import check_viewer_installed

    check_viewer_installed()
    if args.run_dir is not None:
        from ..viewer.replay import ReplayViewer

        viewer = ReplayViewer(args.run_dir, host=args.host, port=args.port, speed=args.speed)
        print(f"replay of {args.run_dir}: open {viewer.url} (Ctrl-C to quit)", flush=True)
        try:
            viewer.wait()
        except KeyboardInterrupt:
            pass
        finally:
            viewer.close()
        return 0
    from ..experiments.scenarios import format_summary
    from ..viewer.live import run_live

    out = args.out or Path("runs") / time.strftime("view-%Y%m%d-%H%M%S")

    def ready(url: str) -> None:
        print(f"live view: open {url} and drag the red gizmo (Ctrl-C or 'stop the run' to "
              "end)", flush=True)

    result = run_live(args.scene, device=args.device, out=out, duration=args.duration,
                      host=args.host, port=args.port, plant=args.plant, on_ready=ready)
    print(format_summary(result.summary()))
    print(f"log: {out}  (replay: cablehaptics view {out})", file=sys.stdout)
    return 0
