"""``cablehaptics identify``: identify the cables' axial stiffness EA on the (simulated) device.

Usage::

    cablehaptics identify [--device device.toml] [--plant lumped|rigid]
                          [--simulated-ea-factor F] [--low N] [--high N] [--steps K]
                          [--out result.json] [--write-device identified.toml]

The pretension-step procedure of :mod:`cablehaptics.calibration.stiffness_identification`: the
handle free, the internal tension stepped between ``--low`` and ``--high``, EA from the null-space
share of the encoder length changes. ``--simulated-ea-factor`` gives the simulated cables an EA
that many times the device file's, which the procedure is not told (to try it). Nothing is
written unless the identification succeeds.
"""

from __future__ import annotations

import argparse
import json
from dataclasses import replace
from pathlib import Path

from ..errors import ConfigurationError

__all__ = ["register"]


def register(subparsers: argparse._SubParsersAction) -> None:
    """Add the ``identify`` subcommand."""
    p = subparsers.add_parser(
        "identify",
        help="identify the cables' axial stiffness EA from pretension steps",
        description=(
            "Identify EA on the simulated device: with nobody holding the handle, step the "
            "internal (pretension) tension of the cables and read EA from the part of the "
            "encoder length changes no platform motion explains. Prints EA with its standard "
            "deviation."
        ),
    )
    p.add_argument("--device", help="device TOML (default: the paper's device)")
    p.add_argument("--plant", choices=["lumped", "rigid"], default="lumped",
                   help="simulated plant (default: lumped)")
    p.add_argument("--simulated-ea-factor", type=float, default=1.0, metavar="F",
                   help="the simulated cables' EA relative to the device file's (default 1)")
    p.add_argument("--low", type=float, default=20.0, help="low pretension [N] (default 20)")
    p.add_argument("--high", type=float, default=60.0, help="high pretension [N] (default 60)")
    p.add_argument("--steps", type=int, default=6, help="pretension changes (default 6)")
    p.add_argument("--seed", type=int, default=0, help="sensor noise seed (default 0)")
    p.add_argument("--out", type=Path, default=None, help="also write the result as JSON")
    p.add_argument("--write-device", type=Path, metavar="TOML", default=None,
                   help="also write the device TOML with the identified EA (cable.max_stretch)")
    p.set_defaults(func=_run)


def _run(args: argparse.Namespace) -> int:
    from ..calibration.stiffness_identification import identify_cable_stiffness
    from ..device import load_device, paper_device
    from ..experiments.transparency import scaled_ea_spec
    from ..simulation import SimulatedDevice

    factor = args.simulated_ea_factor
    if not factor > 0.0:
        raise ConfigurationError("--simulated-ea-factor", factor, "a number > 0")
    nominal = load_device(args.device) if args.device else paper_device()
    device = SimulatedDevice(scaled_ea_spec(nominal, factor), plant=args.plant, seed=args.seed)
    try:
        spec = replace(nominal, initial_lengths=device.spec.initial_lengths)
        result = identify_cable_stiffness(device, spec, low=args.low, high=args.high,
                                          steps=args.steps)
    finally:
        device.close()
    print(f"EA = {result.ea:.6g} N +- {result.uncertainty:.3g} N (1 sigma, "
          f"{100 * result.relative_uncertainty:.2f} %) from {len(result.estimates)} steps "
          f"{result.pretensions[0]:g} <-> {result.pretensions[1]:g} N")
    print(f"device file's EA: {nominal.cable_stiffness_ea:.6g} N; null-space stretch per step "
          f"{1e3 * result.null_space_stretch:.3f} mm")
    if args.out is not None:
        args.out.write_text(json.dumps(result.to_dict(), indent=1))
        print(f"result: {args.out}")
    if args.write_device is not None:
        stretch = result.max_stretch(nominal.max_tension)
        replace(nominal, cable=replace(nominal.cable, max_stretch=stretch)).to_toml(
            args.write_device)
        print(f"device: {args.write_device} (cable.max_stretch = {stretch:.6g})")
    return 0
