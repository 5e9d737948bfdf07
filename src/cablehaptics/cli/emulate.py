"""``cablehaptics emulate``: the simulated plant behind the real wire protocols on 127.0.0.1."""

from __future__ import annotations

import argparse
from pathlib import Path


def register(subparsers: argparse._SubParsersAction) -> None:
    p = subparsers.add_parser(
        "emulate",
        help="run the simulated device behind emulated CiA 402 drives and a Net F/T sensor",
        description=(
            "Serve the simulated plant behind a socketcand CAN hub with one emulated CiA 402 "
            "drive per cable and an emulated ATI Net F/T (RDT over UDP), on 127.0.0.1. The "
            "physics advances one control period per CANopen SYNC; each controller session "
            "(NMT reset) restarts it at home with the hand script at t = 0. The defaults play "
            "what 'cablehaptics run' plays (paper device, lumped plant, box_sphere exploration, "
            "seed 0). Prints 'ready can=P ft=P control=P' when listening; stops on Ctrl-C, "
            "SIGTERM or when its parent dies. See docs/hardware.md."
        ),
    )
    p.add_argument("--device", type=Path, default=None,
                   help="device TOML file (default: the paper's device)")
    p.add_argument("--hardware", type=Path, default=None, metavar="H.toml",
                   help="hardware file whose drives and sensor to emulate (ports, node ids, "
                        "counts per turn, directions); default: the emulator's defaults")
    p.add_argument("--drives", choices=["cia402", "odrive"], default="cia402",
                   help="drives to emulate when there is no --hardware file (default: cia402)")
    p.add_argument("--write-config", type=Path, default=None, metavar="H.toml",
                   help="write the hardware file that connects 'run --hardware' to this emulator")
    p.add_argument("--plant", choices=["lumped", "rigid"], default="lumped",
                   help="simulated plant (default: lumped)")
    p.add_argument("--hand", default="explore",
                   help="hand script TOML file, 'explore' (default) or 'none'")
    p.add_argument("--scene", default="box_sphere",
                   help="scene the exploration script explores (default: box_sphere)")
    p.add_argument("--seed", type=int, default=0, help="sensor noise seed (default 0)")
    p.add_argument("--rate", type=float, default=1000.0, help="control rate [Hz] (default 1000)")
    p.add_argument("--can-port", type=int, default=None,
                   help="socketcand TCP port (default 29536 or the hardware file's; 0: free)")
    p.add_argument("--ft-port", type=int, default=None,
                   help="Net F/T UDP port (default 49152 or the hardware file's; 0: free)")
    p.add_argument("--control-port", type=int, default=29537,
                   help="control port for status and fault injection (default 29537; 0: free)")
    p.add_argument("--fault", action="append", default=[], metavar="NAME[@T][:k=v,...]",
                   help="inject a fault at session time T in every session, e.g. "
                        "'encoder_freeze@1.0:cable=0', 'sensor_loss@0.5:n=20', "
                        "'drive_fault@2:cable=1,code=0x2310' (repeatable)")
    p.set_defaults(func=_run)


def _run(args: argparse.Namespace) -> int:
    from ..emulator.server import run_emulator

    return run_emulator(device=args.device, hardware=args.hardware, plant=args.plant,
                        hand=args.hand, scene=args.scene, seed=args.seed, rate=args.rate,
                        write_config=args.write_config, can_port=args.can_port,
                        ft_port=args.ft_port, control_port=args.control_port,
                        faults=args.fault, drives=args.drives)
