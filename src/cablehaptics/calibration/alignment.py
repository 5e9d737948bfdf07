"""Calibration in the device's own frame: the rigid motion that best aligns a result to anchors.

The self-calibration determines the anchors only up to a rigid motion (Section III), so it is
solved in a gauge (six prescribed anchor components, :class:`~cablehaptics.calibration.Gauge`).
The paper's gauge puts a_2 at the origin, a_1 on +y and a_4 in x = 0: the frame of its Table I.
A lab's device file has its own frame (z up, say, with gravity along -z), and no gauge of that
kind can reproduce an arbitrary frame. :func:`align_result` therefore takes a result solved in any
gauge and moves it by the proper rigid motion (rotation R, translation t, no scale) that best
fits its anchors to the *reference anchors* of the device file in the least-squares sense,

    min_{R in SO(3), t}  sum_i |R b_i + t - b_i^ref|^2,   b_i = a_i - r_i,

(the effective anchors, which is what the lengths determine up to a rigid motion; see
:func:`align_result`),
solved in closed form by the Kabsch / Umeyama method (:func:`rigid_fit`). The rigid motion is
reported (:class:`RigidAlignment`: its rotation angle, translation and the RMS distance that
remains between the aligned and the reference anchors), so a device file whose anchors are far
from what the encoders say is visible.

Uncertainty in the aligned frame. A covariance in the gauge frame has zero variance on the six
prescribed components; in the aligned frame the frame is instead fixed by the fit to the reference
anchors. To first order the aligned estimate is the gauge estimate with its rigid component
removed: delta a' = R P delta a, where P projects out orthogonally the six infinitesimal rigid
motions of the effective anchors b_i = a_i - r_i (translations and rotations about their centroid).
The aligned covariance is therefore ``B P S P^T B^T`` with S the full (4m x 4m) covariance of the
gauge solution (zeros on the prescribed components) and B = blockdiag(R, ..., R, I_m). This is
independent of the gauge the problem was solved in (P annihilates exactly the gauge freedom), and
it is the covariance of the aligned anchors about the true anchors expressed in the reference frame
when the reference anchors are exact (a reference with errors moves the frame by the rigid fit of
those errors, which is the frame the user defined).
"""

from __future__ import annotations

from dataclasses import dataclass, replace
from typing import TYPE_CHECKING

import numpy as np
from numpy.typing import ArrayLike, NDArray

from ..errors import ConfigurationError

if TYPE_CHECKING:
    from .result import CalibrationResult

__all__ = ["RigidAlignment", "align_result", "rigid_fit"]


@dataclass(frozen=True)
class RigidAlignment:
    """The rigid motion that took a calibration result into the reference frame.

    A point x [m] of the solver's gauge frame is ``rotation @ x + translation`` in the reference
    frame.

    Attributes:
        rotation: Proper rotation matrix, shape (3, 3).
        translation: Translation [m], reference frame, shape (3,).
        angle: Rotation angle of ``rotation`` [rad], in [0, pi].
        rms_misfit: RMS distance between the aligned anchors and the reference anchors [m].
        max_misfit: Largest such distance [m].
    """

    rotation: NDArray[np.float64]
    translation: NDArray[np.float64]
    angle: float
    rms_misfit: float
    max_misfit: float

    def to_dict(self) -> dict:
        """Plain JSON-ready data (angle also in degrees)."""
        return {
            "rotation": self.rotation.tolist(),
            "translation": self.translation.tolist(),
            "angle_rad": self.angle,
            "angle_deg": float(np.degrees(self.angle)),
            "translation_norm": float(np.linalg.norm(self.translation)),
            "rms_misfit": self.rms_misfit,
            "max_misfit": self.max_misfit,
        }


def rigid_fit(
    points: ArrayLike, reference: ArrayLike, *, allow_reflection: bool = False
) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """The least-squares rigid motion (no scale) taking ``points`` onto ``reference``.

    Args:
        points: Points [m], shape (k, 3), k >= 3 not collinear.
        reference: Corresponding reference points [m], shape (k, 3).
        allow_reflection: Also allow an improper orthogonal matrix (det = -1).

    Returns:
        ``(rotation, translation)`` minimising sum_i |rotation @ p_i + translation - q_i|^2.

    Raises:
        ConfigurationError: If the shapes differ, a value is not finite, or the points are
            (nearly) collinear so the rotation is not determined.
    """
    p = np.asarray(points, dtype=float)
    q = np.asarray(reference, dtype=float)
    if p.ndim != 2 or p.shape[1] != 3 or p.shape != q.shape or p.shape[0] < 3:
        raise ConfigurationError(
            "reference anchors", q.shape, f"shape {p.shape} like the calibrated anchors [m]"
        )
    if not (np.all(np.isfinite(p)) and np.all(np.isfinite(q))):
        raise ConfigurationError("reference anchors", q.tolist(), "finite coordinates [m]")
    cp, cq = p.mean(axis=0), q.mean(axis=0)
    h = (p - cp).T @ (q - cq)
    u, s, vt = np.linalg.svd(h)
    if s[1] <= 1e-12 * max(s[0], 1e-300):
        raise ConfigurationError(
            "reference anchors", q.tolist(), "anchors that are not all on one line [m]"
        )
    d = 1.0 if allow_reflection else float(np.sign(np.linalg.det(vt.T @ u.T)) or 1.0)
    rotation = vt.T @ np.diag([1.0, 1.0, d]) @ u.T
    translation = cq - rotation @ cp
    return rotation, translation


def mirror_consistent_start(
    anchors: NDArray[np.float64], attachments: NDArray[np.float64], reference: ArrayLike
) -> NDArray[np.float64]:
    """A step-1 anchor estimate on the same mirror side as the reference anchors.

    Distances alone fix the effective anchors b_i = a_i - r_i only up to a rigid motion *and a
    reflection*; the gauge picks one mirror image (the remaining anchors at x > 0). If the
    reference's effective anchors are fitted better by a reflection than by a rotation, the
    estimate is reflected through the gauge's plane x = 0, which keeps the gauge's prescribed
    components (the refinement then removes the O(|r|) error this makes in b).

    Returns:
        Anchor estimates [m], gauge frame, shape (m, 3).
    """
    b = anchors - attachments
    b_ref = np.asarray(reference, dtype=float) - attachments
    misfit = []
    for reflect in (False, True):
        rotation, translation = rigid_fit(b, b_ref, allow_reflection=reflect)
        misfit.append(float(np.sum((b @ rotation.T + translation - b_ref) ** 2)))
    if misfit[1] < misfit[0]:
        return anchors * np.array([-1.0, 1.0, 1.0])
    return anchors


def align_result(
    result: CalibrationResult, reference_anchors: ArrayLike, attachments: ArrayLike
) -> CalibrationResult:
    """``result`` moved into the frame of ``reference_anchors`` (see the module docstring).

    The model holds the platform's orientation at the identity, so the lengths see only the
    effective anchors b_i = a_i - r_i and the poses; those are what is determined up to a rigid
    motion. The fit is therefore made on b_i against a_i^ref - r_i, and the anchors are
    a_i' = R b_i + t + r_i: exact for a reference that is the true geometry.

    Args:
        result: A calibration result in any gauge frame.
        reference_anchors: The anchors that define the target frame [m], shape (m, 3), for
            example those of the device file.
        attachments: The attachments r_i the result was calibrated with [m], platform frame,
            shape (m, 3).

    Returns:
        A result whose anchors and poses are in the reference frame, with ``anchor_std`` and
        ``geometry_covariance`` (now the full 4m x 4m matrix over all anchor components in
        row-major order, then rho_i0) of the aligned frame, no prescribed components, and
        ``alignment`` the :class:`RigidAlignment`. ``position_std`` is the gauge frame's pose
        standard deviation rotated into the reference frame.

    Raises:
        ConfigurationError: If ``reference_anchors`` does not match the result's shape.
    """
    a = np.asarray(result.anchors, dtype=float)
    ref = np.asarray(reference_anchors, dtype=float)
    r = np.asarray(attachments, dtype=float)
    m = a.shape[0]
    if r.shape != a.shape:
        raise ConfigurationError("attachments", r.shape, f"shape {a.shape} [m]")
    if ref.shape != a.shape:
        raise ConfigurationError(
            "reference anchors", ref.shape, f"shape {a.shape} like the calibrated anchors [m]"
        )
    rotation, translation = rigid_fit(a - r, ref - r)
    aligned = (a - r) @ rotation.T + translation + r
    misfit = np.linalg.norm(aligned - ref, axis=1)
    cos = np.clip(0.5 * (np.trace(rotation) - 1.0), -1.0, 1.0)
    info = RigidAlignment(
        rotation=rotation,
        translation=translation,
        angle=float(np.arccos(cos)),
        rms_misfit=float(np.sqrt(np.mean(misfit**2))),
        max_misfit=float(misfit.max()),
    )
    cov = _aligned_covariance(result, a - r, rotation)
    var_a = np.clip(np.diag(cov)[: 3 * m], 0.0, None).reshape(m, 3)
    pos_var = np.asarray(result.position_std, dtype=float) ** 2
    pos_std = np.sqrt(np.clip(pos_var @ (rotation**2).T, 0.0, None))
    return replace(
        result,
        anchors=aligned,
        anchor_std=np.sqrt(var_a),
        positions=np.asarray(result.positions) @ rotation.T + translation,
        position_std=pos_std,
        geometry_covariance=cov,
        fixed_components=(),
        alignment=info,
    )


def rigid_basis(anchors: NDArray[np.float64]) -> NDArray[np.float64]:
    """The six infinitesimal rigid motions of ``anchors`` as columns, shape (3m, 6) (row-major)."""
    m = anchors.shape[0]
    c = anchors - anchors.mean(axis=0)
    g = np.zeros((m, 3, 6))
    for k in range(3):
        g[:, k, k] = 1.0  # translation along axis k
        e = np.zeros(3)
        e[k] = 1.0
        g[:, :, 3 + k] = np.cross(e, c)  # rotation about axis k: e x (a - c)
    return g.reshape(3 * m, 6)


def _aligned_covariance(
    result: CalibrationResult, anchors: NDArray[np.float64], rotation: NDArray[np.float64]
) -> NDArray[np.float64]:
    m = anchors.shape[0]
    cov = np.asarray(result.geometry_covariance, dtype=float)
    n_full = 4 * m
    if cov.shape == (n_full, n_full) and not result.fixed_components:
        full = cov  # already a full covariance (a result aligned before)
    else:
        mask = np.ones((m, 3), dtype=bool)
        for i, k in result.fixed_components:
            mask[i, k] = False
        index = np.concatenate([np.flatnonzero(mask.ravel()), 3 * m + np.arange(m)])
        if cov.shape != (index.size, index.size):
            raise ConfigurationError(
                "geometry_covariance", cov.shape, f"shape ({index.size}, {index.size})"
            )
        full = np.zeros((n_full, n_full))
        full[np.ix_(index, index)] = cov
    g = rigid_basis(anchors)
    q, _ = np.linalg.qr(g)
    p = np.eye(n_full)
    p[: 3 * m, : 3 * m] -= q @ q.T
    b = np.eye(n_full)
    b[: 3 * m, : 3 * m] = np.kron(np.eye(m), rotation)
    t = b @ p
    out = t @ full @ t.T
    return 0.5 * (out + out.T)
