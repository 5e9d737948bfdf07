"""``cablehaptics device [--config FILE]``: show a device's geometry and its workspace summary."""

from __future__ import annotations

import argparse
from typing import TYPE_CHECKING, Any

if TYPE_CHECKING:  # imported in the functions, so that `cablehaptics --help` stays light
    from ..device import DeviceSpec
    from ..kinematics import WorkspaceSummary

__all__ = ["register", "run"]


def register(subparsers: Any) -> None:
    """Add the ``device`` subcommand."""
    parser = subparsers.add_parser(
        "device",
        help="show the device geometry and its workspace summary",
        description=(
            "Print the device's geometry (anchors, attachments, initial lengths) and a workspace "
            "summary: volume, condition-number range, and the largest force renderable in every "
            "direction at the centre. Without --config, the paper's device."
        ),
    )
    parser.add_argument("--config", metavar="FILE", help="device TOML file (default: paper device)")
    parser.add_argument(
        "--force",
        type=float,
        default=10.0,
        metavar="N",
        help="force [N] the cables must render in every direction, on top of holding the "
        "platform and handle, for the wrench-feasible volume (default 10)",
    )
    parser.add_argument(
        "--resolution",
        type=float,
        default=0.05,
        metavar="M",
        help="grid cell size [m] of the workspace map (default 0.05)",
    )
    parser.add_argument("--plot", metavar="FILE", default=None,
                        help="also draw the wrench-feasible workspace (coloured by the condition "
                             "number, with the anchors and the home pose) into FILE (.png, .pdf, "
                             ".svg)")
    parser.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    """Load the device, summarise its workspace and print both."""
    from ..device import load_device, paper_device
    from ..kinematics import ForceBall, workspace_summary

    spec = load_device(args.config) if args.config else paper_device()
    force_set = ForceBall.holding(spec.platform.mass + spec.sensor.handle_mass, args.force)
    summary = workspace_summary(
        spec.mechanism,
        force_set,
        min_tension=spec.actuator.min_tension,
        max_tension=spec.max_tension,
        resolution=args.resolution,
    )
    print(format_report(spec, summary, args.config or "built-in paper device"))
    if args.plot:
        _plot(spec, force_set, args.resolution, args.plot)
    return 0


def _plot(spec: DeviceSpec, force_set: Any, resolution: float, path: str) -> None:
    """Draw the workspace figure into ``path`` (written whole, or not at all)."""
    import os
    from pathlib import Path

    from ..errors import ConfigurationError
    from ..kinematics import workspace_map
    from ..plotting import plot_workspace

    out = Path(path)
    suffix = out.suffix.lower().lstrip(".")
    if suffix not in ("png", "pdf", "svg"):
        raise ConfigurationError("--plot", path, "a file name ending in .png, .pdf or .svg")
    if not out.parent.is_dir():
        raise ConfigurationError("--plot", path, "a file in an existing directory")
    wmap = workspace_map(spec.mechanism, force_set, min_tension=spec.actuator.min_tension,
                         max_tension=spec.max_tension, resolution=resolution)
    fig = plot_workspace(spec, wmap)
    tmp = out.with_name(f".{out.name}.partial")
    fig.savefig(tmp, dpi=110, format=suffix)
    os.replace(tmp, out)
    print(f"workspace figure: {out}")


def format_report(spec: DeviceSpec, summary: WorkspaceSummary, source: str) -> str:
    """The text printed by ``cablehaptics device``."""
    mech = spec.mechanism
    lines = [
        f"device: {spec.name} ({source})",
        f"cables: m = {spec.n_cables}",
        "geometry (base frame [m]):",
        "  cable   anchor a_i                   attachment r_i (platform frame)   rho_i0",
    ]
    rho0 = spec.initial_lengths
    for i in range(spec.n_cables):
        length = f"{rho0[i]:.4f}" if rho0 is not None else "-"
        lines.append(
            f"  {i + 1:>5}   {_vec(mech.anchors[i]):<28} {_vec(mech.attachments[i]):<33} {length}"
        )
    if rho0 is not None:
        home = mech.solve_forward_kinematics(rho0, compiled=False).position  # = home_position()
        lines.append(f"home position (from rho_i0): {_vec(home)} m")
    fs = summary.force_set
    lines += [
        f"tensions: {summary.min_tension:g} .. {summary.max_tension:g} N",
        "workspace summary:",
        f"  centre (anchors' centroid):      {_vec(summary.center)} m",
        f"  controllable volume (hull):      {summary.hull_volume:.4f} m^3",
        f"  wrench-feasible volume:          {summary.feasible_volume:.4f} m^3 "
        f"(any {fs.radius:g} N force around {_vec(fs.center, 2)} N, grid {summary.resolution:g} m)",
        f"  condition number of J:           {summary.condition_number_min:.3f} .. "
        f"{summary.condition_number_max:.3f} (feasible cells); "
        f"{summary.condition_number_center:.3f} at the centre",
        f"  largest force in every direction at the centre: {summary.max_force_center:.2f} N",
    ]
    lines += _stiffness_lines(spec, summary)
    return "\n".join(lines)


def _stiffness_lines(spec: DeviceSpec, summary: WorkspaceSummary) -> list[str]:
    """The structure stiffness K (kinematics.structure_stiffness) at home, or at the centre."""
    import numpy as np

    from ..errors import ConfigurationError
    from ..kinematics import directional_stiffness, holding_tensions, structure_stiffness

    at_home = spec.initial_lengths is not None
    # One pose: the plain-Python forward kinematics and the numpy tension solve, so that this
    # command imports neither numba nor scipy.
    p = (
        spec.mechanism.solve_forward_kinematics(spec.initial_lengths, compiled=False).position
        if at_home else np.asarray(summary.center, dtype=float)
    )
    weight = (spec.platform.mass + spec.sensor.handle_mass) * 9.81
    try:
        t = holding_tensions(spec.mechanism, p, (0.0, 0.0, -weight), spec.actuator.min_tension,
                             method="vertices")
    except ConfigurationError:
        return ["structure stiffness: the weight cannot be held at " + _vec(p) + " m"]
    k = structure_stiffness(spec.mechanism, p, t, spec.cable_stiffness_ea)
    eig = np.linalg.eigvalsh(k)
    where = "home" if at_home else "the centre"
    return [
        f"structure stiffness at {where} (reels held, EA = {spec.cable_stiffness_ea:.4g} N, "
        f"tensions {_vec(t, 1)} N holding the weight):",
        f"  K [kN/m], base frame:            {_vec(k[0] / 1e3, 2)}",
        f"                                   {_vec(k[1] / 1e3, 2)}",
        f"                                   {_vec(k[2] / 1e3, 2)}",
        f"  along z (pressing down):         {directional_stiffness(k, (0, 0, 1)) / 1e3:.2f} kN/m",
        f"  softest .. stiffest direction:   {eig[0] / 1e3:.2f} .. {eig[-1] / 1e3:.2f} kN/m "
        "(in series with every rendered wall)",
    ]


def _vec(v: Any, digits: int = 4) -> str:
    return "(" + ", ".join(f"{float(x):.{digits}f}" for x in v) + ")"
