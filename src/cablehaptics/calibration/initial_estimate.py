"""Step 1 of the self-calibration (Section III): anchors and initial lengths from anchor visits.

The platform is held at each anchor A_k in turn and the encoders are read: ``visits[k, i]`` is
Delta rho_i (the change of cable i's length since the encoders were initialised) with the platform
at anchor k [m].

What "held at anchor A_k" means fixes the platform position p_k at the visit (``visit_point``):

- ``"attachment"`` (default): cable k's attachment point touches its anchor, p_k + r_k = a_k, so
  cable k is fully wound in (rho_k = 0), and cable i then spans
  rho_ik = |p_k + r_i - a_i| = |b_k - b_i|, the distance between the *effective anchors*
  b = a - r. Visits k and i measure the same distance, so their average is an unbiased estimate.
- ``"handle"``: the handle point P is brought to the anchor, p_k = a_k, so cable k spans |r_k| and
  cable i spans |a_k - a_i + r_i|. Visits k and i measure |d + r_i| and |d - r_k| with
  d = a_k - a_i; their average is |a_k - a_i| only up to O(|r|), a first-order approximation.

The estimate, for either convention:

1. rho_k0 = L_k - visits[k, k], where L_k is cable k's length at its own anchor (0 or |r_k|).
2. rho_ik = visits[k, i] + rho_i0; the two estimates of each pair's distance are averaged,
   D_ik = (rho_ik + rho_ki) / 2.
3. The points are placed from D by classical multidimensional scaling and moved into the gauge
   frame (origin, +y axis, x = 0 plane; the mirror image is chosen so the remaining anchors have
   x > 0).
4. Optionally (``refine=True``, the default) the 4m - 6 free parameters are polished by least
   squares on the m^2 visit readings with the exact visit model above; this removes the O(|r|)
   error of the ``"handle"`` convention and the gauge approximations of step 3.

Step 2 starts every pose from forward kinematics on this geometry, :func:`initial_positions`.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Literal

import numpy as np
from numpy.typing import ArrayLike, NDArray

from ..errors import CalibrationError, ConfigurationError
from ._numba_switch import lazy_switch
from .gauge import Gauge
from .schur import apply_3x3, gram_3x3, inverse_3x3, resolve_kernels

__all__ = ["VISIT_POINTS", "InitialEstimate", "initial_estimate", "initial_positions"]



# HAVE_NUMBA, found out when first asked (importing this module does not import numba)
__getattr__, _have_numba = lazy_switch(globals())


VisitPoint = Literal["attachment", "handle"]
#: The visit conventions offered.
VISIT_POINTS: tuple[str, ...] = ("attachment", "handle")


@dataclass(frozen=True)
class InitialEstimate:
    """The outcome of step 1.

    Attributes:
        anchors: Anchor estimates a_i in the gauge frame [m], shape (m, 3).
        initial_lengths: Initial cable length estimates rho_i0 [m], shape (m,).
        distances: Averaged pair distances D_ik [m], shape (m, m), symmetric, zero diagonal
            (between effective anchors for ``"attachment"``, anchors for ``"handle"``).
        visit_rms: RMS of the visit-model residuals at the estimate [m].
    """

    anchors: NDArray[np.float64]
    initial_lengths: NDArray[np.float64]
    distances: NDArray[np.float64]
    visit_rms: float


def visit_positions(
    anchors: NDArray[np.float64], attachments: NDArray[np.float64], visit_point: str
) -> NDArray[np.float64]:
    """Platform positions p_k at the anchor visits [m], base frame, shape (m, 3)."""
    if visit_point == "attachment":
        return anchors - attachments
    if visit_point == "handle":
        return np.array(anchors, dtype=float)
    raise ConfigurationError("visit_point", visit_point, f"one of {list(VISIT_POINTS)}")


def predicted_visits(
    anchors: NDArray[np.float64],
    initial_lengths: NDArray[np.float64],
    attachments: NDArray[np.float64],
    visit_point: str,
) -> NDArray[np.float64]:
    """Encoder readings the visit model predicts, shape (m, m): row k is the visit to anchor k."""
    p = visit_positions(anchors, attachments, visit_point)
    b = anchors - attachments
    v = p[:, None, :] - b[None, :, :]
    lengths = np.sqrt(np.einsum("kij,kij->ki", v, v))
    return lengths - initial_lengths[None, :]


def initial_estimate(
    visits: ArrayLike,
    attachments: ArrayLike,
    *,
    gauge: Gauge | None = None,
    visit_point: VisitPoint = "attachment",
    refine: bool = True,
) -> InitialEstimate:
    """Anchors and initial lengths from the readings at the anchors (step 1).

    Args:
        visits: ``visits[k, i]`` = Delta rho_i with the platform at anchor k [m], shape (m, m).
        attachments: Attachment points r_i in the platform frame [m], shape (m, 3).
        gauge: The frame to place the anchors in (default: the paper's).
        visit_point: ``"attachment"`` or ``"handle"``, see the module docstring.
        refine: Polish the closed-form estimate on the visit model by least squares.

    Raises:
        ConfigurationError: If the shapes are wrong or a value is not finite.
        CalibrationError: If the distances cannot be embedded in 3-D space.
    """
    r = np.array(attachments, dtype=float)
    m = r.shape[0]
    v = np.array(visits, dtype=float)
    if v.shape != (m, m):
        raise ConfigurationError("visits", v.shape, f"an m x m = {m} x {m} array [m]")
    if not np.all(np.isfinite(v)):
        raise ConfigurationError("visits", v.tolist(), "finite readings [m]")
    gauge = gauge if gauge is not None else Gauge()
    gauge.check(m)
    own = np.zeros(m) if visit_point == "attachment" else np.linalg.norm(r, axis=1)
    visit_positions(r, r, visit_point)  # validates visit_point
    rho0 = own - np.diag(v)  # step 1
    lengths = v + rho0[None, :]  # lengths[k, i]: cable i at anchor k
    distances = 0.5 * (lengths + lengths.T)  # step 2: average the two estimates
    np.fill_diagonal(distances, 0.0)
    points = _classical_mds(distances)  # effective anchors (attachment) or anchors (handle)
    anchors = _to_gauge(points, r, gauge, visit_point)
    if refine:
        anchors, rho0 = _refine(anchors, rho0, v, r, gauge, visit_point)
    rms = float(np.sqrt(np.mean((predicted_visits(anchors, rho0, r, visit_point) - v) ** 2)))
    return InitialEstimate(anchors, rho0, distances, rms)


def _classical_mds(distances: NDArray[np.float64]) -> NDArray[np.float64]:
    m = distances.shape[0]
    centring = np.eye(m) - np.full((m, m), 1.0 / m)
    gram = -0.5 * centring @ (distances**2) @ centring
    values, vectors = np.linalg.eigh(gram)
    order = np.argsort(values)[::-1][:3]
    top = values[order]
    if not np.all(top > 1e-9 * max(abs(values).max(), 1e-300)):
        raise CalibrationError(
            "step 1: the averaged anchor distances do not span 3-D space (eigenvalues "
            f"{top.tolist()} of the Gram matrix); check the visits file"
        )
    return vectors[:, order] * np.sqrt(top)


def _to_gauge(points, r, gauge: Gauge, visit_point: str) -> NDArray[np.float64]:
    offset = r if visit_point == "attachment" else np.zeros_like(r)
    for _attempt in range(2):
        rotation, _origin, mirrored = gauge.frame_transform(points + offset)
        if not mirrored:
            break
        points = points * np.array([-1.0, 1.0, 1.0])
    anchors_est = points + offset
    o = anchors_est[gauge.origin]
    placed = (points - o) @ rotation.T + offset
    # The rotation aligned the anchor estimates, the offsets r_i are fixed in the platform frame:
    # set the prescribed components exactly (a first-order approximation when r != 0).
    placed[~gauge.free_mask(len(points))] = 0.0
    return placed


def _refine(anchors, rho0, visits, r, gauge: Gauge, visit_point: str):
    mask = gauge.free_mask(len(r))
    fixed = np.zeros_like(anchors)

    def unpack(x):
        a = fixed.copy()
        a[mask] = x[: mask.sum()]
        return a, x[mask.sum() :]

    def fun(x):
        a, rho = unpack(x)
        return (predicted_visits(a, rho, r, visit_point) - visits).ravel()

    def jac(x):
        return _visits_jacobian(unpack(x)[0], r, visit_point, mask)

    x = _levenberg_marquardt(fun, jac, np.concatenate([anchors[mask], rho0]))
    a, rho = unpack(x)
    return a, np.array(rho)


def _visits_jacobian(anchors, r, visit_point: str, mask) -> NDArray[np.float64]:
    """d(predicted visits)/d(free anchor components, rho0), shape (m m, n_free + m), analytic.

    Reading (k, i) is |p_k - b_i| - rho_i with p_k = a_k - r_k (or a_k) and b_i = a_i - r_i: its
    gradient is u_ki along a_k, -u_ki along a_i (u_ki the unit vector of p_k - b_i, zero on the
    diagonal, where p_i - b_i does not depend on a_i) and -1 along rho_i.
    """
    m = len(r)
    v = visit_positions(anchors, r, visit_point)[:, None, :] - (anchors - r)[None, :, :]
    dist = np.sqrt(np.einsum("kij,kij->ki", v, v))
    off = ~np.eye(m, dtype=bool)
    u = np.zeros_like(v)
    u[off] = v[off] / dist[off][:, None]
    full = np.zeros((m, m, m, 3))  # reading (k, i), anchor j, component
    rows = np.arange(m)
    full[rows[:, None], rows[None, :], rows[:, None]] += u  # along a_k
    full[rows[:, None], rows[None, :], rows[None, :]] -= u  # along a_i
    j = np.concatenate([full.reshape(m * m, m, 3)[:, mask], np.zeros((m * m, m))], axis=1)
    j[np.arange(m * m), mask.sum() + np.tile(rows, m)] = -1.0
    return j


#: Stopping tolerances of the step-1 polish (relative step, relative cost decrease, gradient).
_LM_XTOL = _LM_FTOL = _LM_GTOL = 1e-12


def _levenberg_marquardt(fun, jac, x0, max_iterations: int = 200) -> NDArray[np.float64]:
    """Minimise 0.5 |fun(x)|^2 by Levenberg-Marquardt with the analytic ``jac`` (a small problem:
    the visit model, a few dozen residuals). Stops on a relative step, a relative cost decrease
    or a gradient (in the scale of the cost) below 1e-12, as scipy's ``least_squares`` did here.
    """
    x = np.array(x0, dtype=float)
    f = fun(x)
    cost = 0.5 * float(f @ f)
    lam = 1e-3
    for _ in range(max_iterations):
        j = jac(x)
        g = j.T @ f
        if float(np.abs(g).max()) <= _LM_GTOL * max(cost, 1e-300):
            break
        a = j.T @ j
        diag = np.diag(a).copy()
        while True:
            step = np.linalg.solve(a + lam * np.diag(np.maximum(diag, 1e-300)), -g)
            x_new = x + step
            f_new = fun(x_new)
            cost_new = 0.5 * float(f_new @ f_new)
            if cost_new <= cost or lam > 1e16:
                break
            lam *= 10.0
        small_step = float(np.linalg.norm(step)) <= _LM_XTOL * (float(np.linalg.norm(x)) + _LM_XTOL)
        small_gain = cost - cost_new <= _LM_FTOL * cost
        if cost_new <= cost:
            x, f, cost = x_new, f_new, cost_new
            lam = max(lam / 10.0, 1e-12)
        if small_step or small_gain:
            break
    return x


def initial_positions(
    anchors: ArrayLike,
    attachments: ArrayLike,
    lengths: ArrayLike,
    *,
    iterations: int = 10,
    tol: float = 1e-9,
    kernels: str = "numpy",
) -> NDArray[np.float64]:
    """Forward kinematics of many poses at once: least-squares p_j from cable lengths.

    Vectorised over poses: the exact linear solution of the differences of squared lengths, then
    Gauss-Newton on |p - b_i| - rho_i with b_i = a_i - r_i.

    ``kernels="numpy"`` (default) runs
    :func:`~cablehaptics.calibration.arrowhead.poses_forward_kinematics`, each pose stopping
    where the compiled kernel stops; ``"compiled"`` runs the kinematics' numba kernel
    (``poses_forward_kinematics``) where numba is installed, else a lockstep numpy iteration;
    ``"auto"`` is one of them (:func:`~cablehaptics.calibration.schur.resolve_kernels`).

    Args:
        anchors: Anchors a_i in the base frame [m], shape (m, 3).
        attachments: Attachments r_i in the platform frame [m], shape (m, 3).
        lengths: Cable lengths rho_ij [m], shape (n, m).
        iterations: Gauss-Newton iteration limit.
        tol: Stop when every step is below this [m].
        kernels: ``"numpy"``, ``"compiled"`` or ``"auto"`` (see above).

    Returns:
        Platform positions p_j in the base frame [m], shape (n, 3).
    """
    b = np.asarray(anchors, dtype=float) - np.asarray(attachments, dtype=float)
    rho = np.asarray(lengths, dtype=float)
    if resolve_kernels(kernels) == "numpy":
        from .arrowhead import poses_forward_kinematics

        return poses_forward_kinematics(b, rho, iterations=iterations, tol=tol)
    a = 2.0 * (b[1:] - b[0])
    sq = np.einsum("ij,ij->i", b, b)
    pinv = np.linalg.pinv(a)
    if _have_numba():  # one compiled pass over the poses: the kinematics' own Gauss-Newton kernel
        from ..kinematics._kernels import poses_forward_kinematics

        out = np.empty((rho.shape[0], 3))
        poses_forward_kinematics(np.ascontiguousarray(rho), np.ascontiguousarray(b.ravel()),
                                 b.shape[0], np.ascontiguousarray(pinv.ravel()), sq, tol,
                                 iterations, out)
        return out
    r2 = rho * rho
    rhs = (sq[1:] - sq[0])[None, :] - (r2[:, 1:] - r2[:, :1])
    p = rhs @ pinv.T
    for _ in range(iterations):
        v = p[:, None, :] - b[None, :, :]
        dist = np.sqrt(np.einsum("nmk,nmk->nm", v, v))
        u = v / np.maximum(dist, 1e-12)[..., None]
        e = dist - rho
        jte = np.stack([(u[..., k] * e).sum(axis=1) for k in range(3)], axis=1)
        step = -apply_3x3(inverse_3x3(gram_3x3(u, u))[0], jte)
        p = p + step
        if float(np.abs(step).max()) <= tol:
            break
    return p
