"""``cablehaptics home``: take the encoder offsets with the handle held at the home pose."""

from __future__ import annotations

import argparse
from pathlib import Path


def register(subparsers: argparse._SubParsersAction) -> None:
    p = subparsers.add_parser(
        "home",
        help="take the encoder offsets with the handle held at home; write a home file",
        description=(
            "Hold the handle at the home pose (whose cable lengths are the initial lengths "
            "rho_i0), then run this: it connects to the hardware, reads the drives' positions "
            "at zero torque and writes them with rho_i0 into --out. Put home = \"FILE\" in the "
            "[hardware] section to use them instead of homing at every activation. See "
            "docs/hardware.md."
        ),
    )
    p.add_argument("--hardware", type=Path, required=True, metavar="H.toml",
                   help="hardware TOML file ([hardware] section, backend = 'hardware')")
    p.add_argument("--device", type=Path, default=None,
                   help="device TOML file (default: the paper's device)")
    p.add_argument("--out", type=Path, required=True, help="home file to write")
    p.set_defaults(func=_run)


def _run(args: argparse.Namespace) -> int:
    from ..drivers.hardware_device import home_device

    rho0, offsets = home_device(args.hardware, args.out, spec=args.device)
    print("initial lengths [m]: " + ", ".join(f"{v:.6f}" for v in rho0))
    print("drive payouts at home [m]: " + ", ".join(f"{v:.6f}" for v in offsets))
    print(f"wrote {args.out}")
    return 0
