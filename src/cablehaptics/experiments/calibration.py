"""Figs. 3 and 4: the self-calibration study, run through the experiment command.

A thin wrapper: :func:`cablehaptics.calibration.run_calibration_study` does the work (synthetic
encoder data on the paper's device, identification for a growing number of poses n, the anchor
coordinate of Fig. 3 and the RMS residual of Fig. 4); this module adds the report's summary rows
and the common ``metrics.json`` fields.
"""

from __future__ import annotations

import json
import math
import time
from pathlib import Path
from typing import Any

__all__ = ["run_calibration"]


def run_calibration(
    out_dir: str | Path, *, plant: str = "lumped", quick: bool = False, executor=None
) -> dict[str, Any]:
    """Run the calibration study into ``out_dir`` and return its metrics.

    Args:
        out_dir: Directory for the study's PNG figures and ``metrics.json``.
        plant: Unused (the study needs no plant); accepted for a uniform interface.
        quick: Fewer poses and repetitions.
        executor: Unused; accepted for a uniform interface.
    """
    from ..calibration import run_calibration_study

    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    started = time.perf_counter()
    study = dict(run_calibration_study(out, quick=quick, seed=0))
    figures = sorted(p.name for p in out.glob("*.png"))
    rows = []
    for key, value in study.items():
        if isinstance(value, bool) or not isinstance(value, int | float):
            continue
        if isinstance(value, float) and not math.isfinite(value):
            continue
        rows.append({"quantity": key, "value": value, "unit": "", "paper": _claim(key)})
    metrics = {
        **study,
        "experiment": "calibration",
        "title": "Self-calibration (Figs. 3 and 4)",
        "description": (
            "Self-calibration from encoders alone (Section III): an anchor coordinate and the RMS "
            "residual as functions of the number of poses n; the paper sees both plateau near "
            "n = 30, a standard deviation near 0.01 m, a condition number near 1e3 for n > 15 and "
            "1-2 % error on the anchors."
        ),
        "plant": plant,
        "quick": quick,
        "figures": figures,
        "elapsed_s": time.perf_counter() - started,
        "summary": rows,
    }
    (out / "metrics.json").write_text(json.dumps(metrics, indent=2, default=_plain))
    return metrics


def _claim(key: str) -> str:
    k = key.lower()
    if "cond" in k:
        return "about 1e3 for n > 15"
    if "std" in k:
        return "about 0.01 m (up to 0.03 m) for n >= 30"
    if "error" in k:
        return "1-2 % on the anchor positions"
    if "plateau" in k:
        return "plateaus around n = 30"
    return ""


def _plain(value: Any) -> Any:
    tolist = getattr(value, "tolist", None)
    if tolist is not None:
        return tolist()
    return str(value)
