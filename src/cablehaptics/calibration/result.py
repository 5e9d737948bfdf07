"""The result of a self-calibration: estimates, uncertainties, diagnostics and convergence."""

from __future__ import annotations

import json
import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from ..device.spec import DeviceSpec

__all__ = ["CalibrationResult"]


@dataclass(frozen=True)
class CalibrationResult:
    """Identified geometry of a cable device (Section III) with its uncertainty.

    All vectors are in the gauge's base frame (by default the paper's, Table I). Standard
    deviations come from the covariance of the gauge-reduced problem (sigma^2 (H^T H)^-1 for the
    length residual; see :mod:`~cablehaptics.calibration.uncertainty`), with sigma the given noise
    level or, if none was given, sqrt(sum e^2 / (n m - n_parameters)) of the length residuals.
    They are ``nan`` when the problem has no redundancy (n m = n_parameters) and no noise level
    was given. The six prescribed components have std 0.

    Attributes:
        anchors: Anchors a_i [m], base frame, shape (m, 3).
        initial_lengths: Initial cable lengths rho_i0 [m], shape (m,).
        anchor_std: Standard deviation of every anchor component [m], shape (m, 3).
        initial_length_std: Standard deviation of every initial length [m], shape (m,).
        positions: Calibration poses p_j [m], base frame, shape (n, 3).
        position_std: Standard deviation of every pose coordinate [m], shape (n, 3).
        residuals: Residuals of the minimised problem at the solution, shape (n, m), in [m] for the
            ``"length"`` residual and [m^2] for ``"squared"`` (eq. 9).
        length_residuals: |p_j - a_i + r_i| - (Delta rho_ij + rho_i0) [m], shape (n, m), whatever
            residual was minimised.
        rms_residual: Root mean square of ``residuals`` (the quantity of the paper's Fig. 4).
        rms_length_residual: Root mean square of ``length_residuals`` [m].
        noise_std: The sigma used for the covariance [m] or [m^2], given or estimated.
        geometry_covariance: Covariance of the free geometry parameters (free anchor components in
            row-major order, then rho_i0), shape (4m - 6, 4m - 6).
        condition_number: 2-norm condition number of the gauge-reduced Jacobian H at the solution
            (unweighted; see :func:`~cablehaptics.calibration.jacobian_condition_number`), or
            ``None`` if it was not computed.
        outlier_poses: Indices of the poses whose residuals are outliers.
        residual: ``"length"`` or ``"squared"``.
        method: ``"trf"`` (scipy ``least_squares``) or ``"schur"`` (block Levenberg-Marquardt).
        loss: The loss function (``"linear"`` or a robust one).
        status: Solver status code (scipy's meaning for ``"trf"``; > 0 is success).
        message: The solver's sentence about ``status``.
        converged: Whether the solver reported convergence.
        cost: Final cost 0.5 sum rho(u^2).
        nfev: Residual evaluations.
        n_poses: Number of calibration poses n.
        fixed_components: The gauge's prescribed components as (anchor, axis) pairs; empty for a
            result aligned to reference anchors.
        iterations: Solver iterations, accepted plus rejected steps (``"schur"``); for
            ``"trf"``, scipy's count of Jacobian evaluations is not reported, so ``nfev``.
        alignment: ``None`` for a result in the gauge's frame; for a result moved into the frame
            of reference anchors (a device file's), the
            :class:`~cablehaptics.calibration.alignment.RigidAlignment` that did it. Such a result
            has ``geometry_covariance`` of shape (4m, 4m) over all anchor components (row-major)
            then rho_i0, and nonzero std on every anchor component.
    """

    anchors: NDArray[np.float64]
    initial_lengths: NDArray[np.float64]
    anchor_std: NDArray[np.float64]
    initial_length_std: NDArray[np.float64]
    positions: NDArray[np.float64]
    position_std: NDArray[np.float64]
    residuals: NDArray[np.float64]
    length_residuals: NDArray[np.float64]
    rms_residual: float
    rms_length_residual: float
    noise_std: float
    geometry_covariance: NDArray[np.float64]
    condition_number: float | None
    outlier_poses: NDArray[np.int64]
    residual: str
    method: str
    loss: str
    status: int
    message: str
    converged: bool
    cost: float
    nfev: int
    n_poses: int
    fixed_components: tuple[tuple[int, int], ...] = field(default=())
    alignment: Any = None
    iterations: int = 0

    @property
    def n_cables(self) -> int:
        """Number of cables m."""
        return int(self.anchors.shape[0])

    def device(self, spec: DeviceSpec) -> DeviceSpec:
        """``spec`` with the calibrated anchors and initial lengths."""
        return spec.with_geometry(self.anchors, self.initial_lengths)

    def to_dict(self, *, include_poses: bool = False) -> dict[str, Any]:
        """Plain JSON-ready data; ``nan`` becomes ``None``.

        Args:
            include_poses: Also include ``positions``, ``position_std`` and ``length_residuals``
                (n x 3 and n x m arrays, large for long logs).
        """
        out: dict[str, Any] = {
            "anchors": self.anchors.tolist(),
            "initial_lengths": self.initial_lengths.tolist(),
            "anchor_std": self.anchor_std.tolist(),
            "initial_length_std": self.initial_length_std.tolist(),
            "rms_residual": self.rms_residual,
            "rms_length_residual": self.rms_length_residual,
            "noise_std": self.noise_std,
            "condition_number": self.condition_number,
            "n_poses": self.n_poses,
            "n_cables": self.n_cables,
            "converged": self.converged,
            "status": self.status,
            "message": self.message,
            "cost": self.cost,
            "nfev": self.nfev,
            "iterations": self.iterations,
            "residual": self.residual,
            "method": self.method,
            "loss": self.loss,
            "outlier_poses": self.outlier_poses.tolist(),
            "fixed_components": [list(c) for c in self.fixed_components],
            "frame": "gauge" if self.alignment is None else "reference anchors",
        }
        if self.alignment is not None:
            out["alignment"] = self.alignment.to_dict()
        if include_poses:
            out["positions"] = self.positions.tolist()
            out["position_std"] = self.position_std.tolist()
            out["length_residuals"] = self.length_residuals.tolist()
        return _clean(out)

    def to_json(self, path: str | Path | None = None, *, include_poses: bool = False) -> str:
        """The result as JSON text; also written to ``path`` if given."""
        text = json.dumps(self.to_dict(include_poses=include_poses), indent=2)
        if path is not None:
            from ..files import atomic_write_text

            atomic_write_text(path, text + "\n")
        return text


def _clean(value: Any) -> Any:
    if isinstance(value, float):
        return value if math.isfinite(value) else None
    if isinstance(value, dict):
        return {k: _clean(v) for k, v in value.items()}
    if isinstance(value, list):
        return [_clean(v) for v in value]
    return value
