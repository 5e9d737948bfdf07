"""The unilateral elastic cable: it pulls, never pushes.

Model (one cable i, base frame):

- ``free_length`` L is the unstretched length of cable between the anchor a_i and the platform
  attachment: L = L_0 + radius * theta when the reel has turned by theta (paying out, the
  contract's sign).
- The geometric length rho = |p + R r_i - a_i| (eq. 1, R = identity for the lumped plant).
- The strain is (rho - L) / L; while rho > L the elastic tension is t_el = EA (rho - L) / L,
  with EA = ``DeviceSpec.cable_stiffness_ea`` = max_tension / max_stretch, so a cable stretches
  ``max_stretch`` (0.5 %) at the maximum tension. Its stiffness k = EA / L [N/m] grows as the
  cable gets shorter.
- Axial damping adds c (rho_dot - L_dot) with c = 2 zeta sqrt(k m_eff), zeta the spec's
  ``cable.damping_ratio`` and m_eff the reduced mass of the cable mode (platform against the
  drum's reflected inertia I / radius^2). The sum is clipped at zero: t = max(0, t_el + t_d),
  and t = 0 whenever rho <= L (slack): **a cable never pushes**.
- The elastic energy is U = EA (rho - L)^2 / (2 L) for rho > L, zero otherwise. It is the
  potential of t_el (dU/drho = t_el) and it gives the drum the generalised force
  -dU/dtheta = radius (t_el + t_el^2 / (2 EA)): the second term (at most max_stretch / 2 =
  0.25 % of t_el) is the energy carried by cable paid out under tension. With it the model is
  exactly conservative, which the energy tests check.

These are plain float functions in a numba-compatible style, inlined in the plant kernels.
"""

from __future__ import annotations

import math

from ._jit import maybe_jit

__all__ = [
    "cable_damping_coefficient",
    "cable_elastic_energy",
    "cable_elastic_tension",
    "free_length_for_tension",
]


@maybe_jit
def cable_elastic_tension(rho: float, free_length: float, ea: float) -> float:
    """Elastic tension t_el = EA (rho - L) / L of a taut cable, 0 if slack [N].

    Args:
        rho: Geometric length |p + R r_i - a_i| [m].
        free_length: Unstretched length L of the span [m].
        ea: Axial stiffness EA [N].
    """
    stretch = rho - free_length
    if stretch <= 0.0:
        return 0.0
    return ea * stretch / free_length


@maybe_jit
def cable_elastic_energy(rho: float, free_length: float, ea: float) -> float:
    """Elastic energy U = EA (rho - L)^2 / (2 L) of a taut cable, 0 if slack [J]."""
    stretch = rho - free_length
    if stretch <= 0.0:
        return 0.0
    return 0.5 * ea * stretch * stretch / free_length


@maybe_jit
def cable_damping_coefficient(
    free_length: float, ea: float, damping_ratio: float, effective_mass: float
) -> float:
    """Axial damping c = 2 zeta sqrt(k m_eff) with k = EA / L [N s/m]."""
    return 2.0 * damping_ratio * math.sqrt(ea / free_length * effective_mass)


def free_length_for_tension(rho: float, tension: float, ea: float) -> float:
    """Unstretched length L [m] at which a cable of geometric length rho [m] holds tension [N].

    Inverse of :func:`cable_elastic_tension`: L = rho EA / (EA + t).
    """
    return rho * ea / (ea + tension)
