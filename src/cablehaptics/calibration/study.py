"""The calibration study: the paper's Figs. 3 and 4, and the estimates against the Cramer-Rao bound.

:func:`run_calibration_study` writes into ``out_dir``:

- ``fig3_anchor_coordinate.png``: the identified y coordinate of anchor A_3 against the number of
  poses n (10 to 100), mean and spread (one standard deviation) over repeated draws, for the
  maximum-likelihood length residual and the paper's squared residual (eq. 9), with the truth;
- ``fig4_rms_residual.png``: the RMS residual of the least-squares problem against n (Fig. 4),
  for the squared residual of eq. (8) [m^2] and the length residual [m];
- ``crb_ratio.png``: per parameter, the RMS error over repeated draws divided by the Cramer-Rao
  bound, for both residuals;
- ``metrics.json``: every number plotted, and the summary the function returns.

Data: the synthetic model of :mod:`cablehaptics.calibration.synthetic` on the paper's device. For
Figs. 3-4 the full model (Gaussian noise, encoder quantisation, stretch, tilt up to 15 degrees), a
fresh set of poses per draw, and step 1 from the visits. For the bound, pure Gaussian length noise
(no tilt, stretch or quantisation) on one fixed set of poses, so the Cramer-Rao bound
sigma^2 (H^T H)^-1 at the truth applies exactly; each draw is a new noise sample, solved from
the true geometry perturbed by a few millimetres.
"""

from __future__ import annotations

import json
import math
from pathlib import Path
from typing import Any

import numpy as np

from ..device.spec import DeviceSpec, paper_device
from ..errors import CalibrationError
from .problem import CalibrationProblem
from .solver import calibrate
from .synthetic import synthesize
from .uncertainty import cramer_rao_covariance

__all__ = ["run_calibration_study"]

#: The anchor coordinate plotted in Fig. 3: A_3's y (0-based cable 2, axis 1).
FIG3_COORDINATE = (2, 1)


def run_calibration_study(
    out_dir: str | Path,
    *,
    quick: bool = False,
    seed: int = 0,
    spec: DeviceSpec | None = None,
    n_values: list[int] | None = None,
    draws: int | None = None,
    crb_draws: int | None = None,
    crb_poses: int = 30,
    noise_std: float = 5e-4,
) -> dict[str, Any]:
    """Run the study, write the PNGs and ``metrics.json``, and return the metrics.

    Args:
        out_dir: Directory for the outputs (created).
        quick: Fewer pose counts and draws (a smoke run of a few seconds).
        seed: Base seed; every draw uses its own seed derived from it.
        spec: True device (default: the paper's).
        n_values: Pose counts of Figs. 3-4 (default 10, 20, ..., 100; quick: 10, 25, 50, 100).
        draws: Draws per pose count (default 20; quick 4).
        crb_draws: Noise draws for the Cramer-Rao comparison (default 300; quick 60).
        crb_poses: Poses of the Cramer-Rao comparison.
        noise_std: Gaussian length noise [m] in both parts.

    Returns:
        The metrics: ``fig3`` and ``fig4`` series, ``crb`` (per-parameter ratios, their maximum
        ``max_ratio`` and whitened aggregate ``aggregate_ratio`` per residual) and ``summary``.
    """
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    spec = spec if spec is not None else paper_device()
    if n_values is None:
        n_values = [10, 25, 50, 100] if quick else list(range(10, 101, 10))
    draws = draws if draws is not None else (4 if quick else 20)
    crb_draws = crb_draws if crb_draws is not None else (60 if quick else 300)
    residuals = ("length", "squared")

    fig: dict[str, Any] = {"n": list(n_values), "draws": draws, "noise_std": noise_std}
    truth = float(spec.mechanism.anchors[FIG3_COORDINATE])
    for res in residuals:
        coordinate, rms, rms_len, errors, failures = [], [], [], [], 0
        for n in n_values:
            row_c, row_r, row_l, row_e = [], [], [], []
            for d in range(draws):
                data = synthesize(spec, n, seed=seed * 100_003 + 1000 * n + d, noise_std=noise_std)
                try:
                    r = calibrate(
                        data.measurements, data.attachments, visits=data.visits, residual=res,
                        condition_number=False,
                    )
                except CalibrationError:
                    failures += 1
                    continue
                row_c.append(float(r.anchors[FIG3_COORDINATE]))
                row_r.append(r.rms_residual)
                row_l.append(r.rms_length_residual)
                row_e.append(float(np.abs(r.anchors - data.anchors).max()))
            coordinate.append(_stats(row_c))
            rms.append(_stats(row_r))
            rms_len.append(_stats(row_l))
            errors.append(_stats(row_e))
        fig[res] = {
            "anchor_coordinate": coordinate,
            "rms_residual": rms,
            "rms_length_residual": rms_len,
            "max_anchor_error": errors,
            "failures": failures,
        }
    fig["truth"] = truth
    crb = _cramer_rao_part(spec, crb_poses, crb_draws, noise_std, seed)
    metrics: dict[str, Any] = {
        "fig3_fig4": fig,
        "crb": crb,
        "summary": {
            "crb_max_ratio_length": crb["length"]["max_ratio"],
            "crb_max_ratio_squared": crb["squared"]["max_ratio"],
            "crb_aggregate_ratio_length": crb["length"]["aggregate_ratio"],
            "crb_aggregate_ratio_squared": crb["squared"]["aggregate_ratio"],
            "anchor_std_at_n30_m": crb["bound_std_max_anchor"],
            "fig3_std_at_largest_n_length_m": fig["length"]["anchor_coordinate"][-1]["std"],
            "fig3_std_at_largest_n_squared_m": fig["squared"]["anchor_coordinate"][-1]["std"],
            "quick": quick,
        },
    }
    _plot(out, fig, crb)
    (out / "metrics.json").write_text(json.dumps(_clean(metrics), indent=2) + "\n")
    return metrics


def _cramer_rao_part(spec, n, draws, noise_std, seed) -> dict[str, Any]:
    base = synthesize(spec, n, seed=seed + 7, noise_std=0.0, max_tilt=0.0, stretch=False,
                      quantise=False)
    problem = CalibrationProblem(base.measurements, base.attachments, base.anchors)
    truth = problem.geometry_vector(base.anchors, base.initial_lengths)
    bound = cramer_rao_covariance(base.anchors, base.initial_lengths, base.positions,
                                  base.attachments, noise_std)
    bound_std = np.sqrt(np.diag(bound))
    inverse = np.linalg.inv(bound)
    rng = np.random.default_rng(seed + 11)
    out: dict[str, Any] = {"n_poses": n, "draws": draws, "noise_std": noise_std,
                           "bound_std": bound_std.tolist()}
    k = int(problem.free_anchor_mask.sum())
    out["bound_std_max_anchor"] = float(bound_std[:k].max())
    errors: dict[str, list[np.ndarray]] = {"length": [], "squared": []}
    reported: dict[str, list[np.ndarray]] = {"length": [], "squared": []}
    for _ in range(draws):
        meas = base.measurements + rng.normal(0.0, noise_std, base.measurements.shape)
        jitter = rng.normal(0.0, 3e-3, base.anchors.shape)
        start = base.anchors + np.where(problem.free_anchor_mask, jitter, 0.0)
        for res in errors:
            r = calibrate(meas, base.attachments, anchors=start,
                          initial_lengths=base.initial_lengths, residual=res,
                          condition_number=False, noise_std=noise_std)
            errors[res].append(problem.geometry_vector(r.anchors, r.initial_lengths) - truth)
            reported[res].append(np.sqrt(np.diag(r.geometry_covariance)))
    for res, errs in errors.items():
        e = np.array(errs)
        rms = np.sqrt((e**2).mean(axis=0))
        ratio = rms / bound_std
        whitened = np.einsum("dg,gh,dh->d", e, inverse, e)
        out[res] = {
            "rms_error": rms.tolist(),
            "ratio": ratio.tolist(),
            "max_ratio": float(ratio.max()),
            "aggregate_ratio": float(math.sqrt(whitened.mean() / e.shape[1])),
            "reported_std_over_bound": (np.mean(reported[res], axis=0) / bound_std).tolist(),
        }
    return out


def _stats(values: list[float]) -> dict[str, float]:
    if not values:
        return {"mean": float("nan"), "std": float("nan"), "count": 0}
    v = np.asarray(values)
    return {"mean": float(v.mean()), "std": float(v.std(ddof=1)) if len(v) > 1 else 0.0,
            "count": len(v)}


def _plot(out: Path, fig: dict[str, Any], crb: dict[str, Any]) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    n = np.array(fig["n"])
    labels = {"length": "length residual (ML)", "squared": "squared residual (eq. 9)"}
    f3, ax = plt.subplots(figsize=(6, 4))
    for res, dx in (("length", -0.6), ("squared", 0.6)):
        mean = np.array([s["mean"] for s in fig[res]["anchor_coordinate"]])
        std = np.array([s["std"] for s in fig[res]["anchor_coordinate"]])
        ax.errorbar(n + dx, mean, yerr=std, marker="o", capsize=3, label=labels[res])
    ax.axhline(fig["truth"], color="k", ls="--", lw=1, label="true value")
    ax.set_xlabel("number of poses n")
    ax.set_ylabel("y of anchor A_3 [m]")
    ax.set_title("Fig. 3: identified anchor coordinate (mean ± 1 std)")
    ax.legend()
    f3.tight_layout()
    f3.savefig(out / "fig3_anchor_coordinate.png", dpi=120)
    plt.close(f3)

    f4, axes = plt.subplots(1, 2, figsize=(10, 4))
    for ax, res, unit in ((axes[0], "squared", "m^2"), (axes[1], "length", "m")):
        mean = np.array([s["mean"] for s in fig[res]["rms_residual"]])
        std = np.array([s["std"] for s in fig[res]["rms_residual"]])
        ax.errorbar(n, mean, yerr=std, marker="o", capsize=3)
        ax.set_xlabel("number of poses n")
        ax.set_ylabel(f"RMS residual [{unit}]")
        ax.set_title(f"Fig. 4: {labels[res]}")
    f4.tight_layout()
    f4.savefig(out / "fig4_rms_residual.png", dpi=120)
    plt.close(f4)

    fc, ax = plt.subplots(figsize=(7, 4))
    k = np.arange(len(crb["bound_std"]))
    ax.bar(k - 0.2, crb["length"]["ratio"], width=0.4, label=labels["length"])
    ax.bar(k + 0.2, crb["squared"]["ratio"], width=0.4, label=labels["squared"])
    ax.axhline(1.0, color="k", lw=1)
    ax.axhline(1.2, color="r", ls="--", lw=1, label="target 1.2")
    ax.set_xlabel("free geometry parameter (anchor components, then rho_i0)")
    ax.set_ylabel("RMS error / Cramer-Rao bound")
    ax.set_title(f"n = {crb['n_poses']}, {crb['draws']} draws, sigma = {crb['noise_std']:g} m")
    ax.legend()
    fc.tight_layout()
    fc.savefig(out / "crb_ratio.png", dpi=120)
    plt.close(fc)


def _clean(value: Any) -> Any:
    if isinstance(value, float):
        return value if math.isfinite(value) else None
    if isinstance(value, dict):
        return {k: _clean(v) for k, v in value.items()}
    if isinstance(value, list | tuple):
        return [_clean(v) for v in value]
    return value
