"""Synthetic calibration data with ground truth: a documented encoder measurement model.

The model of one reading of cable i with the platform at position p (base frame) and
orientation R:

1. **Geometry with tilt**: the attachments turn with the platform, r_i -> R r_i, so the stretched
   cable spans L_i = |p + R r_i - a_i| [m]. R is a rotation by an angle drawn uniformly in
   [0, ``max_tilt``] about an axis drawn uniformly on the sphere (the paper: up to 15 degrees).
   The calibration model assumes R = I; the tilt is a model error.
2. **Stretch**: cable i carries the tension t_i [N] and stretches by the strain t_i / EA, with
   EA = :attr:`DeviceSpec.cable_stiffness_ea` (the paper: under 0.5 % at the maximum tension). The
   encoder counts the unstretched cable paid out, L_i / (1 + t_i / EA). The tension model is the
   paper's "cables under constant tension": every cable at ``tension`` [N] (default the spec's
   minimum tension), times (1 + ``tension_jitter`` N(0, 1)), clipped at zero.
3. **Encoders** are initialised at the true initial lengths rho_i0 = ``spec.initial_lengths``
   under the same nominal tension, so Delta rho_i = L_i / (1 + t_i / EA) - rho_i0 / (1 + t / EA).
4. **Noise**: independent Gaussian noise of standard deviation ``noise_std`` [m] is added.
5. **Quantisation**: the reading is rounded to whole encoder counts of
   ``reel.length_per_count`` [m] (7.7 um for the paper's reels).

Poses are drawn uniformly in the wrench-feasible workspace: rejection sampling in the bounding box
of the effective anchors, keeping points that :meth:`Mechanism.contains` accepts after scaling
about the anchors' centroid by 1 / ``workspace_scale`` (so they lie in the hull shrunk by
``workspace_scale``, away from the singular boundary).

The anchor visits of step 1 put the platform at p_k = a_k - R r_k (``visit_point="attachment"``:
cable k's attachment at its reel, cable k fully wound in) or p_k = a_k (``"handle"``), with the
same tilt, stretch, noise and quantisation.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from ..device.spec import DeviceSpec
from ..errors import ConfigurationError

__all__ = ["SyntheticCalibrationData", "random_rotations", "sample_workspace", "synthesize"]


@dataclass(frozen=True)
class SyntheticCalibrationData:
    """Synthetic encoder readings with their ground truth.

    Attributes:
        measurements: Delta rho_ij [m], shape (n, m).
        visits: Readings at the anchors [m], shape (m, m), row k at anchor k.
        anchors: True anchors a_i [m], base frame, shape (m, 3).
        initial_lengths: True rho_i0 [m], shape (m,).
        attachments: r_i [m], platform frame, shape (m, 3).
        positions: True poses p_j [m], base frame, shape (n, 3).
        rotations: True platform orientations, shape (n, 3, 3).
        noise: The model's settings, for reports (``noise_std`` [m], ``max_tilt`` [rad],
            ``tension`` [N], ``tension_jitter``, ``stretch``, ``quantise``, ``length_per_count``
            [m], ``visit_point``, ``workspace_scale``, ``seed``).
    """

    measurements: NDArray[np.float64]
    visits: NDArray[np.float64]
    anchors: NDArray[np.float64]
    initial_lengths: NDArray[np.float64]
    attachments: NDArray[np.float64]
    positions: NDArray[np.float64]
    rotations: NDArray[np.float64]
    noise: dict


def random_rotations(
    rng: np.random.Generator, count: int, max_angle: float
) -> NDArray[np.float64]:
    """Rotation matrices, angle uniform in [0, max_angle] [rad] about uniform random axes."""
    axes = rng.normal(size=(count, 3))
    axes /= np.linalg.norm(axes, axis=1, keepdims=True)
    angles = rng.uniform(0.0, max_angle, size=count)
    k = np.zeros((count, 3, 3))
    k[:, 0, 1], k[:, 0, 2] = -axes[:, 2], axes[:, 1]
    k[:, 1, 0], k[:, 1, 2] = axes[:, 2], -axes[:, 0]
    k[:, 2, 0], k[:, 2, 1] = -axes[:, 1], axes[:, 0]
    s = np.sin(angles)[:, None, None]
    c = (1.0 - np.cos(angles))[:, None, None]
    return np.eye(3)[None] + s * k + c * (k @ k)  # Rodrigues' formula


def sample_workspace(
    spec: DeviceSpec, count: int, rng: np.random.Generator, *, workspace_scale: float = 0.8
) -> NDArray[np.float64]:
    """Positions drawn uniformly in the workspace hull shrunk by ``workspace_scale`` [m]."""
    mech = spec.mechanism
    b = mech.effective_anchors
    centre = b.mean(axis=0)
    lo, hi = b.min(axis=0), b.max(axis=0)
    lo = centre + workspace_scale * (lo - centre)
    hi = centre + workspace_scale * (hi - centre)
    out: list[NDArray[np.float64]] = []
    have = 0
    while have < count:
        batch = rng.uniform(lo, hi, size=(max(64, 4 * (count - have)), 3))
        inside = np.asarray(mech.contains(centre + (batch - centre) / workspace_scale))
        keep = batch[inside]
        out.append(keep)
        have += len(keep)
    return np.concatenate(out)[:count]


def synthesize(
    spec: DeviceSpec,
    n_poses: int,
    *,
    seed: int = 0,
    noise_std: float = 0.0,
    max_tilt: float = math.radians(15.0),
    stretch: bool = True,
    tension: float | None = None,
    tension_jitter: float = 0.2,
    quantise: bool = True,
    visit_point: str = "attachment",
    workspace_scale: float = 0.8,
) -> SyntheticCalibrationData:
    """Encoder readings of a calibration run on ``spec``'s true geometry (see the module doc).

    Args:
        spec: The true device; ``spec.initial_lengths`` are the true rho_i0 (computed at the
            workspace centre if ``None``).
        n_poses: Number of calibration poses n.
        seed: Seed of the random generator.
        noise_std: Gaussian length noise [m].
        max_tilt: Largest platform tilt [rad].
        stretch: Model cable stretch.
        tension: Nominal cable tension [N] during calibration (default the spec's minimum).
        tension_jitter: Relative standard deviation of the tension about the nominal.
        quantise: Round readings to encoder counts.
        visit_point: ``"attachment"`` or ``"handle"``: the platform point brought to each anchor.
        workspace_scale: Shrink factor of the sampled workspace hull, in (0, 1].

    Raises:
        ConfigurationError: Naming a bad argument.
    """
    if isinstance(n_poses, bool) or not isinstance(n_poses, int) or n_poses < 1:
        raise ConfigurationError("n_poses", n_poses, "a positive integer")
    for name, value in (("noise_std", noise_std), ("tension_jitter", tension_jitter)):
        if not (value >= 0.0 and math.isfinite(value)):
            raise ConfigurationError(name, value, "a non-negative finite number")
    if not 0.0 <= max_tilt <= math.pi / 2:
        raise ConfigurationError("max_tilt", max_tilt, "an angle in [0, pi/2] [rad]")
    if not 0.0 < workspace_scale <= 1.0:
        raise ConfigurationError("workspace_scale", workspace_scale, "a number in (0, 1]")
    if visit_point not in ("attachment", "handle"):
        raise ConfigurationError("visit_point", visit_point, "one of ['attachment', 'handle']")
    rng = np.random.default_rng(seed)
    mech = spec.mechanism
    a, r = mech.anchors, mech.attachments
    m = mech.n_cables
    rho0 = (
        np.array(spec.initial_lengths)
        if spec.initial_lengths is not None
        else mech.cable_lengths(mech.effective_anchors.mean(axis=0))
    )
    nominal = spec.actuator.min_tension if tension is None else float(tension)
    if not (nominal >= 0.0 and math.isfinite(nominal)):
        raise ConfigurationError("tension", tension, "a non-negative finite tension [N]")
    ea = spec.cable_stiffness_ea

    def read(positions, rotations):
        count = len(positions)
        turned = np.einsum("nkl,ml->nmk", rotations, r)  # R r_i, (count, m, 3)
        v = positions[:, None, :] + turned - a[None, :, :]
        lengths = np.linalg.norm(v, axis=2)
        if stretch:
            t = nominal * (1.0 + tension_jitter * rng.normal(size=(count, m)))
            t = np.maximum(t, 0.0)
            paid = lengths / (1.0 + t / ea) - rho0 / (1.0 + nominal / ea)
        else:
            paid = lengths - rho0
        if noise_std > 0.0:
            paid = paid + rng.normal(0.0, noise_std, size=paid.shape)
        if quantise:
            q = spec.reel.length_per_count
            paid = np.round(paid / q) * q
        return paid

    positions = sample_workspace(spec, n_poses, rng, workspace_scale=workspace_scale)
    rotations = random_rotations(rng, n_poses, max_tilt)
    measurements = read(positions, rotations)
    visit_rot = random_rotations(rng, m, max_tilt)
    turned = np.einsum("nkl,nl->nk", visit_rot, r)
    visit_p = a - turned if visit_point == "attachment" else a.copy()
    visits = read(visit_p, visit_rot)
    noise = {
        "noise_std": noise_std,
        "max_tilt": max_tilt,
        "tension": nominal,
        "tension_jitter": tension_jitter if stretch else 0.0,
        "stretch": stretch,
        "quantise": quantise,
        "length_per_count": spec.reel.length_per_count,
        "visit_point": visit_point,
        "workspace_scale": workspace_scale,
        "seed": seed,
    }
    return SyntheticCalibrationData(
        measurements, visits, np.array(a), rho0, np.array(r), positions, rotations, noise
    )
