"""The standard figures of a run: 3D trajectory in the scene, forces, tensions and timing.

Every function takes a :class:`~cablehaptics.runtime.RunLog` (or anything with the same column
access), builds a :class:`matplotlib.figure.Figure` without touching pyplot's global state, and
returns it; nothing here calls ``show()``. :func:`save_standard_figures` writes them as PNG files.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np

__all__ = [
    "cable_colors",
    "log_frequency_axis",
    "plot_forces",
    "plot_tensions",
    "plot_timing",
    "plot_trajectory",
    "plot_workspace",
    "save_standard_figures",
    "standard_figures",
    "unwrap_degrees",
]


#: Distinct colours for up to 10 cables (matplotlib's "tab10", RGB in [0, 1]).
_TAB10 = (
    (0.122, 0.467, 0.706), (1.000, 0.498, 0.055), (0.173, 0.627, 0.173), (0.839, 0.153, 0.157),
    (0.580, 0.404, 0.741), (0.549, 0.337, 0.294), (0.890, 0.467, 0.761), (0.498, 0.498, 0.498),
    (0.737, 0.741, 0.133), (0.090, 0.745, 0.812),
)


def cable_colors(m: int) -> list[tuple[float, float, float]]:
    """m distinct colours (RGB in [0, 1]), one per cable: tab10 up to 10 cables, evenly spaced
    hues beyond."""
    if m <= len(_TAB10):
        return list(_TAB10[:m])
    import colorsys

    return [colorsys.hsv_to_rgb(i / m, 0.75, 0.85) for i in range(m)]


def unwrap_degrees(phase_deg: Any) -> np.ndarray:
    """A phase curve [deg] without its 360-degree jumps (``numpy.unwrap`` in degrees), for Bode
    plots: consecutive points never differ by more than 180 degrees."""
    return np.degrees(np.unwrap(np.radians(np.asarray(phase_deg, dtype=float))))


def log_frequency_axis(ax: Any) -> None:
    """Clean log ticks on a frequency x axis: plain numbers at 1, 2, 5 x 10^k (no 10^k
    exponents, no crowded minor labels), minor ticks unlabelled."""
    from matplotlib.ticker import FuncFormatter, LogLocator, NullFormatter

    ax.set_xscale("log")
    ax.xaxis.set_major_locator(LogLocator(base=10.0, subs=(1.0, 2.0, 5.0)))
    ax.xaxis.set_major_formatter(FuncFormatter(lambda v, _pos: f"{v:g}"))
    ax.xaxis.set_minor_locator(LogLocator(base=10.0, subs=np.arange(2, 10) * 1.0))
    ax.xaxis.set_minor_formatter(NullFormatter())


def _figure(width: float = 7.0, height: float = 4.5) -> Any:
    from matplotlib.figure import Figure

    return Figure(figsize=(width, height), layout="constrained")


def plot_trajectory(log: Any, scene: Any = None) -> Any:
    """3D trajectory of the handle (FK position, and true position if logged) in the scene.

    Args:
        log: The run log (columns ``p_*``, optionally ``true_p_*`` and ``in_contact``).
        scene: A :class:`~cablehaptics.environment.Scene` to draw (boxes as wireframes, spheres
            as meshes, planes as patches), or ``None``.

    Returns:
        The figure; its single axes is a 3D axes in the base frame [m].
    """
    fig = _figure(6.5, 6.0)
    ax = fig.add_subplot(projection="3d")
    p = log.vector("p")
    ax.plot(p[:, 0], p[:, 1], p[:, 2], lw=1.0, color="C0", label="FK of encoders")
    if "in_contact" in log:
        c = log["in_contact"] > 0.5
        ax.scatter(p[c, 0], p[c, 1], p[c, 2], s=1.5, color="C3", label="in contact")
    if "true_p_x" in log:
        q = log.vector("true_p")
        ax.plot(q[:, 0], q[:, 1], q[:, 2], lw=0.6, ls="--", color="0.4", label="true")
    if scene is not None:
        for obj in scene.objects:
            _draw_shape(ax, obj)
    ax.set_xlabel("x [m]")
    ax.set_ylabel("y [m]")
    ax.set_zlabel("z [m]")
    ax.set_title("Handle trajectory (base frame)")
    finite = p[np.all(np.isfinite(p), axis=1)]
    if len(finite):
        lo, hi = finite.min(axis=0), finite.max(axis=0)
        mid, half = 0.5 * (lo + hi), 0.5 * float(np.max(hi - lo)) + 0.05
        ax.set_xlim(mid[0] - half, mid[0] + half)
        ax.set_ylim(mid[1] - half, mid[1] + half)
        ax.set_zlim(mid[2] - half, mid[2] + half)
        ax.set_box_aspect((1.0, 1.0, 1.0))  # equal ranges in a cube: spheres look round
    ax.legend(loc="upper left", fontsize="small")
    return fig


def _draw_shape(ax: Any, obj: Any) -> None:
    kind = type(obj).__name__
    if kind == "Box":
        c = np.asarray(obj.center, dtype=float)
        h = 0.5 * np.asarray(obj.size, dtype=float)
        corners = np.array([[sx, sy, sz] for sx in (-1, 1) for sy in (-1, 1) for sz in (-1, 1)])
        pts = c + corners * h
        for i in range(8):
            for j in range(i + 1, 8):
                if np.sum(corners[i] != corners[j]) == 1:
                    ax.plot(*pts[[i, j]].T, color="k", lw=0.8)
    elif kind == "Sphere":
        c = np.asarray(obj.center, dtype=float)
        r = float(obj.radius)
        u, v = np.meshgrid(np.linspace(0, 2 * np.pi, 24), np.linspace(0, np.pi, 12))
        ax.plot_wireframe(
            c[0] + r * np.cos(u) * np.sin(v),
            c[1] + r * np.sin(u) * np.sin(v),
            c[2] + r * np.cos(v),
            color="0.5",
            lw=0.4,
        )
    elif kind == "Mesh":
        r = np.asarray(obj.rotation_matrix, dtype=float)
        v = obj.vertices @ r.T + np.asarray(obj.position, dtype=float)
        ax.plot_trisurf(v[:, 0], v[:, 1], v[:, 2], triangles=obj.faces, color="0.6", alpha=0.3,
                        lw=0.1)
    elif kind == "Plane":
        q = np.asarray(obj.point, dtype=float)
        n = np.asarray(obj.unit_normal, dtype=float)
        a = np.cross(n, [1.0, 0.0, 0.0] if abs(n[0]) < 0.9 else [0.0, 1.0, 0.0])
        a /= np.linalg.norm(a)
        b = np.cross(n, a)
        s = np.linspace(-0.3, 0.3, 2)
        g1, g2 = np.meshgrid(s, s)
        pts = q[:, None, None] + a[:, None, None] * g1 + b[:, None, None] * g2
        ax.plot_surface(pts[0], pts[1], pts[2], alpha=0.2, color="C2")


def plot_forces(log: Any) -> Any:
    """Sensor, contact and total forces of eq. (24), base frame [N], and the penetration [mm]."""
    fig = _figure(7.5, 6.0)
    axes = fig.subplots(3, 1, sharex=True)
    t = log.time
    for ax, prefix, title in (
        (axes[0], "f_sensor", "sensor force f_s (user on handle)"),
        (axes[1], "f_contact", "contact force f_c, eq. (25)"),
    ):
        f = log.vector(prefix)
        for i, a in enumerate("xyz"):
            ax.plot(t, f[:, i], lw=0.8, label=a)
        ax.set_ylabel("[N]")
        ax.set_title(title, fontsize="medium")
        ax.legend(loc="upper right", fontsize="small", ncol=3)
    axes[2].plot(t, 1e3 * log["penetration"], color="C3", lw=0.8)
    axes[2].set_ylabel("[mm]")
    axes[2].set_title("deepest penetration", fontsize="medium")
    axes[2].set_xlabel("t [s]")
    return fig


def plot_tensions(log: Any) -> Any:
    """Cable tensions [N] (if logged by the device) and commanded torques [N m] per cable."""
    fig = _figure(7.5, 5.0)
    axes = fig.subplots(2, 1, sharex=True)
    t = log.time
    tau = log.per_cable("torque_command")
    colors = cable_colors(tau.shape[1])
    if "tension_1" in log:
        ten = log.per_cable("tension")
        for i in range(ten.shape[1]):
            axes[0].plot(t, ten[:, i], lw=0.8, color=colors[i], label=f"cable {i + 1}")
    for i in range(tau.shape[1]):
        axes[1].plot(t, tau[:, i], lw=0.8, color=colors[i],
                     label=None if "tension_1" in log else f"cable {i + 1}")
    # one legend for both panels, outside the data, in at most two rows
    fig.legend(loc="outside right upper", fontsize="small", ncol=1 if tau.shape[1] <= 8 else 2,
               title="cable", title_fontsize="small",
               handles=axes[0 if "tension_1" in log else 1].get_lines(),
               labels=[str(i + 1) for i in range(tau.shape[1])])
    axes[0].set_ylabel("tension [N]")
    axes[1].set_ylabel("torque [N m]")
    axes[1].set_xlabel("t [s]")
    axes[0].set_title("Cable tensions and commanded motor torques", fontsize="medium")
    return fig


def plot_timing(log: Any) -> Any:
    """Per-period compute time and (real time) lateness [us], with their histograms."""
    fig = _figure(7.5, 5.0)
    axes = fig.subplots(2, 2, width_ratios=[3, 1])
    t = log.time
    series = [("compute_time", "compute per period [us]")]
    if "lateness" in log and np.any(np.isfinite(log["lateness"])):
        series.append(("lateness", "lateness [us]"))
    for row, (name, label) in enumerate(series):
        v = 1e6 * log[name]
        # the first period pays one-off costs (loading the compiled kernels, first reads): it
        # is marked and left out of the axes' scale and of the statistics
        rest = v[1:] if v.size > 1 else v
        axes[row, 0].plot(t[1:], rest, lw=0.5)
        axes[row, 0].set_ylabel(label)
        finite = rest[np.isfinite(rest)]
        if name == "compute_time" and v.size > 1 and np.isfinite(v[0]):
            top = float(np.percentile(finite, 99.9)) * 1.3 if finite.size else v[0]
            if v[0] > top:
                axes[row, 0].set_ylim(0.0, top)
                axes[row, 0].annotate(
                    f"first period {v[0] / 1e3:.1f} ms (start-up, off scale)",
                    xy=(t[0], top), xytext=(0.02, 0.92), textcoords="axes fraction",
                    fontsize="small", color="C3", va="top",
                    arrowprops={"arrowstyle": "->", "color": "C3"})
            axes[row, 0].plot([t[0]], [min(v[0], top)], marker="^", color="C3", ms=6,
                              clip_on=False)
        if finite.size:
            axes[row, 1].hist(finite, bins=50, orientation="horizontal")
            p99 = float(np.percentile(finite, 99))
            axes[row, 0].axhline(p99, color="C3", lw=0.8, ls="--", label=f"p99 {p99:.0f} us")
            axes[row, 0].legend(loc="upper right", fontsize="small")
    if len(series) == 1:
        axes[1, 0].text(0.5, 0.5, "simulation: no wall-clock pacing", ha="center",
                        va="center", transform=axes[1, 0].transAxes)
        axes[1, 1].set_axis_off()
    axes[1, 0].set_xlabel("t [s]")
    return fig


def plot_workspace(spec: Any, wmap: Any) -> Any:
    """The wrench-feasible workspace of a device: the feasible cells coloured by the condition
    number of J, the anchors and the home pose, in the base frame [m].

    Args:
        spec: The :class:`~cablehaptics.device.DeviceSpec`.
        wmap: Its :class:`~cablehaptics.kinematics.WorkspaceMap`.

    Returns:
        The figure: a 3D view and the three projections' feasible area.
    """
    fig = _figure(11.0, 4.2)
    pts = wmap.points[wmap.feasible]
    cond = wmap.condition_number[wmap.feasible]
    anchors = np.asarray(spec.mechanism.anchors, dtype=float)
    home = np.asarray(spec.home_position(), dtype=float)
    ax = fig.add_subplot(1, 4, 1, projection="3d")
    sc = ax.scatter(pts[:, 0], pts[:, 1], pts[:, 2], c=cond, s=4, cmap="viridis_r", alpha=0.6)
    ax.scatter(*anchors.T, color="k", marker="^", s=25, label="anchors")
    ax.scatter(*home, color="C3", s=30, label="home")
    ax.set_xlabel("x [m]")
    ax.set_ylabel("y [m]")
    ax.set_zlabel("z [m]")
    ax.set_box_aspect(tuple(np.ptp(np.vstack([anchors, pts]), axis=0) + 1e-9))
    ax.legend(loc="upper left", fontsize="small")
    names = "xyz"
    for k, (i, j) in enumerate(((0, 1), (0, 2), (1, 2))):
        a = fig.add_subplot(1, 4, k + 2)
        a.scatter(pts[:, i], pts[:, j], c=cond, s=3, cmap="viridis_r", alpha=0.3)
        a.scatter(anchors[:, i], anchors[:, j], color="k", marker="^", s=20)
        a.scatter(home[i], home[j], color="C3", s=25)
        a.set_xlabel(f"{names[i]} [m]")
        a.set_ylabel(f"{names[j]} [m]")
        a.set_aspect("equal")
    fig.colorbar(sc, ax=fig.axes, shrink=0.8, label="condition number of J")
    fig.suptitle(f"Wrench-feasible workspace of {spec.name}: {wmap.volume * 1e3:.1f} L, "
                 f"{int(np.count_nonzero(wmap.feasible))} cells of {wmap.resolution * 100:g} cm")
    return fig


def standard_figures(log: Any, scene: Any = None) -> dict[str, Any]:
    """All four standard figures, by name: trajectory, forces, tensions, timing."""
    return {
        "trajectory": plot_trajectory(log, scene),
        "forces": plot_forces(log),
        "tensions": plot_tensions(log),
        "timing": plot_timing(log),
    }


def save_standard_figures(
    log: Any, out_dir: str | Path, scene: Any = None, dpi: int = 110
) -> dict[str, Path]:
    """Write the standard figures as ``out_dir/<name>.png``; returns the paths by name."""
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    paths = {}
    for name, fig in standard_figures(log, scene).items():
        path = out / f"{name}.png"
        fig.savefig(path, dpi=dpi)
        paths[name] = path
    return paths
