"""Structure stiffness of the cable mechanism: what the cables themselves let the handle do.

With the reels held (every free length L_i fixed), a displacement dp of the platform point P
changes the cable forces by df = -K dp (base frame), with the 3 x 3 structure stiffness

    K = sum_i ((EA + t_i) / rho_i) u_i u_i^T + sum_i (t_i / rho_i) (1 - u_i u_i^T)   [N/m],

where rho_i = |p + r_i - a_i| is the geometric (stretched) cable length [m], u_i its unit vector
from the anchor to the platform (rows of J), t_i >= 0 the tension [N] and EA the axial stiffness
[N]. The first sum is the elastic term: t_i = EA (rho_i - L_i) / L_i gives
dt_i / drho_i = EA / L_i = (EA + t_i) / rho_i (the usual EA / rho_i to within t_i / EA, at most
``cable.max_stretch``). The second is the tension (geometric) term: a taut cable of tension t
resists sideways motion like a string, since du_i / dp = (1 - u_i u_i^T) / rho_i.

Derivation of the sign: cable i applies f_i = -t_i u_i to the platform (``docs/ARCHITECTURE.md``),
so -df_i/dp = u_i (dt_i/dp) + t_i du_i/dp, which is the i-th term above. K is symmetric and, with
positive tensions, positive definite whenever J has rank 3.

This is the stiffness the user feels in series with whatever the controller renders: a virtual
wall K_w shows up on the true handle as about (1/K_w + n^T K^-1 n)^-1 along the wall's normal n,
because the encoders measure the reels, not the stretch. :func:`series_stiffness` gives that.
"""

from __future__ import annotations

import itertools
from collections.abc import Sequence

import numpy as np
from numpy.typing import ArrayLike, NDArray

from ..errors import ConfigurationError
from .mechanism import Mechanism

#: Slack [N], relative to the force's scale, within which a basic solution counts as feasible.
_VERTEX_ATOL = 1e-9

__all__ = [
    "directional_stiffness",
    "holding_tensions",
    "series_stiffness",
    "structure_stiffness",
]


def structure_stiffness(
    mechanism: Mechanism,
    position: ArrayLike,
    tensions: ArrayLike,
    ea: float,
    *,
    geometric: bool = True,
) -> NDArray[np.float64]:
    """The structure stiffness K at a pose, base frame [N/m], shape (3, 3) (module docstring).

    Args:
        mechanism: The mechanism (anchors a_i, attachments r_i).
        position: Platform point P, base frame [m], shape (3,).
        tensions: Cable tensions t_i [N], shape (m,), >= 0 (slack cables add nothing).
        ea: Axial stiffness EA of the cables [N], > 0.
        geometric: Whether to include the tension (geometric) term.

    Raises:
        ConfigurationError: On a bad EA, tension vector or position.
    """
    p = np.asarray(position, dtype=float)
    if p.shape != (3,) or not np.all(np.isfinite(p)):
        raise ConfigurationError("position", position, "3 finite numbers [m]")
    t = np.asarray(tensions, dtype=float)
    m = mechanism.n_cables
    if t.shape != (m,) or not np.all(np.isfinite(t)) or np.any(t < 0.0):
        raise ConfigurationError("tensions", tensions, f"{m} finite tensions >= 0 [N]")
    if not (isinstance(ea, int | float) and np.isfinite(ea) and ea > 0.0):
        raise ConfigurationError("ea", ea, "an axial stiffness EA > 0 [N]")
    d = p - mechanism.effective_anchors
    rho = np.linalg.norm(d, axis=1)
    u = d / rho[:, None]
    taut = t > 0.0
    axial = np.where(taut, (ea + t) / rho, 0.0)
    k = np.einsum("i,ij,ik->jk", axial, u, u)
    if geometric:
        lateral = t / rho
        k += np.einsum("i,ijk->jk", lateral, np.eye(3)[None, :, :] - u[:, :, None] * u[:, None, :])
    return k


def directional_stiffness(stiffness: ArrayLike, direction: ArrayLike) -> float:
    """The stiffness felt along a direction n, 1 / (n^T K^-1 n) [N/m].

    It is the force per unit displacement along n when the force is applied along n (the other
    directions free to move), the relevant figure for a hand pressing along n.

    Args:
        stiffness: K [N/m], shape (3, 3), positive definite.
        direction: n, base frame, shape (3,), any non-zero length.
    """
    k = np.asarray(stiffness, dtype=float)
    n = np.asarray(direction, dtype=float)
    norm = float(np.linalg.norm(n))
    if k.shape != (3, 3) or n.shape != (3,) or not norm > 0.0:
        raise ConfigurationError("direction", direction, "a non-zero 3-vector")
    n = n / norm
    return float(1.0 / (n @ np.linalg.solve(k, n)))


def series_stiffness(virtual: float, structure: float) -> float:
    """The stiffness of a virtual wall K_w in series with the structure along its normal [N/m]:
    1 / (1 / K_w + 1 / K_s). Both in [N/m], > 0."""
    if not (virtual > 0.0 and structure > 0.0):
        raise ConfigurationError("stiffness", (virtual, structure), "two stiffnesses > 0 [N/m]")
    return 1.0 / (1.0 / virtual + 1.0 / structure)


def holding_tensions(
    mechanism: Mechanism,
    position: ArrayLike,
    external_force: Sequence[float],
    min_tension: float,
    *,
    method: str = "highs",
) -> NDArray[np.float64]:
    """Least-total tensions t >= min_tension [N] that hold ``external_force`` at a pose.

    The linear programme min sum(t) s.t. W t + f_ext = 0 (W = -J^T), t >= min_tension: the
    pretension a device holds while it waits for its first command (the simulated device's
    start), hence the tension at which its encoders were initialised.

    Args:
        mechanism: The mechanism.
        position: Platform point P, base frame [m].
        external_force: Force on the platform besides the cables (its weight), base frame [N].
        min_tension: Least tension in any cable [N].
        method: ``"highs"`` (scipy's HiGHS, the default) or ``"vertices"``: every basic
            solution of the programme (three cables free, the others at ``min_tension``) in
            numpy, the least total among the feasible ones. Both are exact; ``"vertices"``
            needs no scipy and suits a few cables (C(m, 3) 3 x 3 solves). Where the optimum is
            not unique the two may return different optimal vertices.

    Raises:
        ConfigurationError: If no such tensions exist (outside the wrench-feasible workspace),
            or on an unknown ``method``.
    """
    if method not in ("highs", "vertices"):
        raise ConfigurationError("method", method, "'highs' or 'vertices'")
    p = np.asarray(position, dtype=float)
    f = -np.asarray(external_force, dtype=float)
    if method == "vertices":
        if p.shape != (3,):
            raise ConfigurationError("position", position, "3 finite numbers [m]")
        w = -mechanism.jacobian(p[None])[0].T  # numpy: no kernel for one solve
        t = _least_total_vertex(w, f, float(min_tension))
    else:
        from scipy.optimize import linprog

        w = mechanism.structure_matrix(p)
        m = w.shape[1]
        res = linprog(
            np.ones(m), A_eq=w, b_eq=f, bounds=[(float(min_tension), None)] * m,
            method="highs",
        )
        t = np.asarray(res.x, dtype=float) if res.success else None
    if t is None:
        raise ConfigurationError(
            "position", [round(float(v), 4) for v in np.ravel(position)],
            f"a pose where cables pulling at least {min_tension:g} N hold the platform",
        )
    return t


def _least_total_vertex(
    w: NDArray[np.float64], f: NDArray[np.float64], lo: float
) -> NDArray[np.float64] | None:
    """min sum(t) s.t. W t = f, t >= lo, by its basic solutions; ``None`` if infeasible.

    With t = lo + s, s >= 0 and W s = f - lo W 1: an optimum, if any, is a basic solution, with
    s zero but for three cables whose columns of W are independent (W has three rows).
    """
    m = w.shape[1]
    rhs = f - lo * w.sum(axis=1)
    idx = np.array(list(itertools.combinations(range(m), 3)), dtype=np.intp)
    blocks = w[:, idx].transpose(1, 0, 2)  # (K, 3, 3): columns of the three free cables
    det = np.linalg.det(blocks)
    scale = float(np.max(np.abs(w))) ** 3
    ok = np.abs(det) > 1e-12 * scale
    if not np.any(ok):
        return None
    idx, blocks = idx[ok], blocks[ok]
    s = np.linalg.solve(blocks, np.broadcast_to(rhs, (len(blocks), 3))[..., None])[..., 0]
    feasible = np.all(s >= -_VERTEX_ATOL * max(1.0, float(np.abs(rhs).max())), axis=1)
    if not np.any(feasible):
        return None
    total = s.sum(axis=1)
    best = int(np.flatnonzero(feasible)[np.argmin(total[feasible])])
    t = np.full(m, lo)
    t[idx[best]] += np.maximum(s[best], 0.0)
    return t
