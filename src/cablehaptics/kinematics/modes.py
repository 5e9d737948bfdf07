"""Small-motion modes of the platform as a rigid body on its cables: where the rotations ring.

The constant-orientation model of Section II gives the platform 3 degrees of freedom; the real
platform has 6, and m = 4 cables leave rotations held only by the cables' tension. Linearised
about a pose (orientation R = 1, reels held, tensions t_i), a twist q = (dp, dtheta) (base frame:
P's displacement [m], small rotation [rad]) meets the restoring wrench -K q, with (b_i = r_i the
attachment about P, K_i = ((EA + t_i)/rho_i) u_i u_i^T + (t_i/rho_i)(1 - u_i u_i^T) the
attachment's translational stiffness of :func:`~.stiffness.structure_stiffness`, [x]_x the
cross-product matrix):

    K_pp = sum K_i,   K_p0 = sum K_i [b_i]_x,   K_0p = K_p0^T,
    K_00 = sum [b_i]_x^T K_i [b_i]_x - sum_j [f_j]_x [c_j]_x,

where the last sum runs over every force f_j applied at a point c_j of the body (the cables,
f_i = -t_i u_i at b_i, and the weight M g at the mass centre c): the load's own (geometric)
stiffness of a rotating body. The mass matrix about P with the mass centre at c is
[[M 1, -M [c]_x], [M [c]_x, I_P]], I_P the inertia about P. The modes solve K phi = w^2 M phi.

On the paper's device every cable line passes through P at home (the attachments lie on the
rays toward the anchors, and the paper puts the handle at the centroid for that reason), so the
cables give no moment arm: a rotation lengthens no cable, and the rotations are held by the
tension term alone, about t |b| (1 - |b| / rho) per cable (N m/rad) -- soft, a few N m/rad for
tens of newtons on a 0.17 m arm, against the frame's 1e-3 kg m^2: modes near 10 Hz, whose
frequency rises as the square root of the pretension. With the mass centre at P they are not
coupled to translation at all; a mass centre off P (force sensor and handle hung below the
platform) couples them to the platform's acceleration, and a sinusoidal velocity command then
excites them: the paper's "oscillations caused by unconstrained end-effector rotations" at
10 Hz.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray

from ..errors import ConfigurationError
from .mechanism import Mechanism

__all__ = ["PlatformModes", "platform_modes", "platform_stiffness_6"]

GRAVITY = 9.81


def _cross(v: NDArray[np.float64]) -> NDArray[np.float64]:
    return np.array([[0.0, -v[2], v[1]], [v[2], 0.0, -v[0]], [-v[1], v[0], 0.0]])


def platform_stiffness_6(
    mechanism: Mechanism,
    position: ArrayLike,
    tensions: ArrayLike,
    ea: float,
    *,
    weight: float = 0.0,
    mass_centre: ArrayLike = (0.0, 0.0, 0.0),
) -> NDArray[np.float64]:
    """The 6 x 6 stiffness K of the platform about P at R = 1 (module docstring) [N/m, N, N m].

    Args:
        mechanism: Anchors a_i and attachments r_i (about P).
        position: P, base frame [m].
        tensions: t_i [N], (m,), the tensions at the pose.
        ea: Axial stiffness EA [N] (reels held); 0 for reels at constant torque.
        weight: M g [N] of the moving body, acting at ``mass_centre`` along -z.
        mass_centre: c, the mass centre relative to P, base frame [m].

    Returns:
        K, symmetric part, rows and columns (dp_x, dp_y, dp_z, dtheta_x, dtheta_y, dtheta_z).
    """
    p = np.asarray(position, dtype=float)
    t = np.asarray(tensions, dtype=float)
    if p.shape != (3,) or t.shape != (mechanism.n_cables,) or np.any(t < 0.0):
        raise ConfigurationError("tensions", tensions, f"{mechanism.n_cables} tensions >= 0 [N]")
    if not ea >= 0.0:
        raise ConfigurationError("ea", ea, "an axial stiffness EA >= 0 [N]")
    k = np.zeros((6, 6))
    for a, r, ti in zip(mechanism.anchors, mechanism.attachments, t, strict=True):
        d = p + r - a
        rho = float(np.linalg.norm(d))
        u = d / rho
        ki = ((ea + ti) / rho if ea > 0.0 else 0.0) * np.outer(u, u) + (ti / rho) * (
            np.eye(3) - np.outer(u, u))
        bx = _cross(r)
        k[:3, :3] += ki
        k[:3, 3:] += ki @ bx.T
        k[3:, :3] += bx @ ki
        k[3:, 3:] += bx @ ki @ bx.T - _cross(-ti * u) @ bx
    c = np.asarray(mass_centre, dtype=float)
    k[3:, 3:] -= _cross(np.array([0.0, 0.0, -float(weight)])) @ _cross(c)
    return 0.5 * (k + k.T)


@dataclass(frozen=True)
class PlatformModes:
    """The platform's small-motion modes, slowest first.

    Attributes:
        frequencies: Natural frequencies [Hz], (6,) (NaN for a non-positive stiffness).
        shapes: Mode shapes, columns (dp [m], dtheta [rad]) per unit modal mass, (6, 6).
        rotation_share: Per mode, the fraction of its kinetic energy in rotation, (6,).
    """

    frequencies: NDArray[np.float64]
    shapes: NDArray[np.float64]
    rotation_share: NDArray[np.float64]

    def rotation_modes(self, share: float = 0.5) -> NDArray[np.float64]:
        """Frequencies [Hz] of the modes mostly rotational (rotation share above ``share``)."""
        return self.frequencies[self.rotation_share > share]


def platform_modes(
    mechanism: Mechanism,
    position: ArrayLike,
    tensions: ArrayLike,
    ea: float,
    mass: float,
    inertia: ArrayLike,
    *,
    mass_centre: ArrayLike = (0.0, 0.0, 0.0),
    gravity: bool = True,
) -> PlatformModes:
    """The 6 modes of the platform (+ sensor + handle) on its cables at a pose.

    Args:
        mechanism, position, tensions, ea: As :func:`platform_stiffness_6`.
        mass: Moving mass M [kg] (platform, sensor, handle, and a gripping hand if any).
        inertia: Inertia about P, base frame at R = 1 [kg m^2], (3, 3).
        mass_centre: The mass centre relative to P, base frame [m].
        gravity: Whether the weight's own stiffness enters (a mass centre below P steadies).
    """
    c = np.asarray(mass_centre, dtype=float)
    i_p = np.asarray(inertia, dtype=float)
    if i_p.shape != (3, 3) or not mass > 0.0:
        raise ConfigurationError("inertia", inertia, "a 3 x 3 inertia [kg m^2] and a mass > 0")
    k = platform_stiffness_6(mechanism, position, tensions, ea,
                             weight=mass * GRAVITY if gravity else 0.0, mass_centre=c)
    mm = np.zeros((6, 6))
    mm[:3, :3] = mass * np.eye(3)
    mm[:3, 3:] = -mass * _cross(c)
    mm[3:, :3] = mass * _cross(c)
    mm[3:, 3:] = i_p
    from scipy.linalg import eigh

    w2, shapes = eigh(k, 0.5 * (mm + mm.T))
    freqs = np.where(w2 > 0.0, np.sqrt(np.abs(w2)) / (2.0 * np.pi), np.nan)
    rot = np.array([
        float(s[3:] @ i_p @ s[3:]) / float(s @ mm @ s) for s in shapes.T
    ])
    return PlatformModes(freqs, shapes, np.clip(rot, 0.0, 1.0))
