"""Levenberg-Marquardt with the poses eliminated by a Schur complement (method ``"schur"``).

Given the geometry (anchors and initial lengths), each pose p_j enters only its own m residuals,
so the normal matrix H^T H of eqs. (13)-(14) is an *arrowhead*: a small dense geometry block V
(4m - 6 square), one 3 x 3 block U_j per pose, and the coupling blocks W_j (4m - 6 x 3). Eliminating
the poses leaves the reduced system

    S dg = -(b_g - sum_j W_j U_j^-1 b_j),   S = V - sum_j W_j U_j^-1 W_j^T,

then dp_j = -U_j^-1 (b_j + W_j^T dg). One iteration costs O(n m (4m)^2) flops in a few batched numpy
calls and O(n m) memory, against a sparse QR or LSMR on the full (n m) x (4m + 3n - 6) Jacobian.
S^-1 is also exactly the geometry block of (H^T H)^-1, which gives the covariance of the identified
geometry without forming any n-sized matrix.

Robust losses are handled by iteratively reweighted least squares: with z = (e / f_scale)^2 the
weights are rho'(z), whose fixed point is a stationary point of the robust cost
0.5 f_scale^2 sum rho(z) (the same cost scipy's ``least_squares`` minimises).
"""

from __future__ import annotations

import math
import sys
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from ..errors import CalibrationError, ConfigurationError
from ._numba_switch import lazy_switch
from .problem import CalibrationProblem

__all__ = [
    "KERNELS",
    "LOSSES",
    "ROBUST_CURVATURE_FLOOR",
    "BlockSolveResult",
    "CompiledTerms",
    "ReducedNormalEquations",
    "apply_3x3",
    "block_terms",
    "gram_3x3",
    "inverse_3x3",
    "loss_cost",
    "loss_terms",
    "loss_weights",
    "resolve_kernels",
    "solve_schur",
    "vector_dot",
    "vector_norm",
]

#: Loss functions accepted (the names of scipy's ``least_squares``).
LOSSES: tuple[str, ...] = ("linear", "soft_l1", "huber", "cauchy")
#: The implementations of the per-pose algebra: ``"numpy"`` (cable-major numpy,
#: :mod:`.arrowhead`; no numba, so no compiler start-up), ``"compiled"`` (the numba kernels of
#: :mod:`._schur_kernels` on pose-major arrays, or their numpy formulation without numba) and
#: ``"auto"`` (see :func:`resolve_kernels`).
KERNELS: tuple[str, ...] = ("auto", "numpy", "compiled")


def resolve_kernels(kernels: str) -> str:
    """``"numpy"`` or ``"compiled"`` for one of :data:`KERNELS`.

    ``"auto"`` is ``"compiled"`` when numba is already imported in this process (its import and
    start-up, about half a second, are paid, and the compiled kernels are then about 1.5 times
    faster than the numpy algebra at 100,000 poses and twice as fast at 30), and ``"numpy"``
    otherwise, so that a command or a fresh session never starts numba for a calibration.
    """
    if kernels == "auto":
        return "compiled" if sys.modules.get("numba") is not None and _have_numba() else "numpy"
    if kernels not in KERNELS:
        raise ConfigurationError("kernels", kernels, f"one of {list(KERNELS)}")
    return kernels


# HAVE_NUMBA, found out when first asked (importing this module does not import numba)
__getattr__, _have_numba = lazy_switch(globals())


def _kernels():
    from . import _schur_kernels

    return _schur_kernels


class CompiledTerms:
    """The pose-major layout of :meth:`CalibrationProblem.terms` and
    :class:`ReducedNormalEquations` (the numba kernels where numba is installed), behind the
    interface of :class:`~cablehaptics.calibration.arrowhead.CableMajorTerms`."""

    def __init__(self, problem: CalibrationProblem) -> None:
        self.problem = problem

    def terms(self, x: NDArray[np.float64]):
        """``(e (n, m), g (n, m, 3), c (n, m))``, as :meth:`CalibrationProblem.terms`."""
        return self.problem.terms(x)

    def normal_equations(self, e, g, c, weights=None) -> ReducedNormalEquations:
        """:class:`ReducedNormalEquations` of these terms (weights pose-major, (n, m))."""
        return ReducedNormalEquations(self.problem, e, g, c, weights)

    def length_residuals(self, x: NDArray[np.float64]) -> NDArray[np.float64]:
        """Length residuals [m], pose-major (n, m)."""
        return self.problem.length_residuals(x)

    @staticmethod
    def pose_major(values: NDArray[np.float64] | None) -> NDArray[np.float64] | None:
        """Per-residual values (e, c, weights) of this layout as (n, m): already so."""
        return values

    @staticmethod
    def pose_major_g(g: NDArray[np.float64]) -> NDArray[np.float64]:
        """The derivatives g of this layout as (n, m, 3): already so."""
        return g

    @staticmethod
    def from_pose_major(values: NDArray[np.float64] | None) -> NDArray[np.float64] | None:
        """Per-residual values given as (n, m) in this layout: unchanged."""
        return values


def block_terms(problem: CalibrationProblem, kernels: str = "numpy"):
    """The terms and normal equations of ``problem`` by the implementation ``kernels``
    (one of :data:`KERNELS`): a :class:`~cablehaptics.calibration.arrowhead.CableMajorTerms`
    or a :class:`CompiledTerms`."""
    kernels = resolve_kernels(kernels)
    if kernels == "numpy":
        from .arrowhead import CableMajorTerms

        return CableMajorTerms(problem)
    if kernels == "compiled":
        return CompiledTerms(problem)
    raise ConfigurationError("kernels", kernels, f"one of {list(KERNELS)}")


def loss_cost(e: NDArray[np.float64], loss: str, f_scale: float) -> float:
    """The robust cost 0.5 f_scale^2 sum rho((e / f_scale)^2) (0.5 sum e^2 for ``"linear"``)."""
    if loss == "linear":
        return 0.5 * float(np.einsum("i,i->", e.ravel(), e.ravel()))
    z = (e / f_scale) ** 2
    if loss == "soft_l1":
        rho = 2.0 * (np.sqrt(1.0 + z) - 1.0)
    elif loss == "huber":
        rho = np.where(z <= 1.0, z, 2.0 * np.sqrt(z) - 1.0)
    elif loss == "cauchy":
        rho = np.log1p(z)
    else:
        raise ConfigurationError("loss", loss, f"one of {list(LOSSES)}")
    return 0.5 * f_scale * f_scale * float(rho.sum())


def loss_terms(
    e: NDArray[np.float64], loss: str, f_scale: float
) -> tuple[NDArray[np.float64], NDArray[np.float64], NDArray[np.float64]]:
    """Per-residual ``(cost, slope, curvature)`` of a robust loss, with z = (e / f_scale)^2.

    ``cost`` is 0.5 f_scale^2 rho(z) (its sum is :func:`loss_cost`), ``slope`` is rho'(z) (the
    cost's derivative with respect to e is rho'(z) e, so the IRLS weight) and ``curvature`` is
    its second derivative with respect to e, rho'(z) + 2 z rho''(z) (the weight of the exact
    second-order model, Triggs et al.'s correction; negative for ``"cauchy"`` beyond
    |e| = f_scale, zero for ``"huber"`` there).
    """
    z = (e / f_scale) ** 2
    half = 0.5 * f_scale * f_scale
    if loss == "soft_l1":
        root = np.sqrt(1.0 + z)
        slope = 1.0 / root
        return half * 2.0 * (root - 1.0), slope, slope / (1.0 + z)
    if loss == "huber":
        inside = z <= 1.0
        root = np.sqrt(np.maximum(z, 1.0))
        return (half * np.where(inside, z, 2.0 * root - 1.0), np.where(inside, 1.0, 1.0 / root),
                np.where(inside, 1.0, 0.0))
    if loss == "cauchy":
        slope = 1.0 / (1.0 + z)
        return half * np.log1p(z), slope, (1.0 - z) * slope * slope
    raise ConfigurationError("loss", loss, f"one of {list(LOSSES[1:])}")


def loss_weights(e: NDArray[np.float64], loss: str, f_scale: float) -> NDArray[np.float64] | None:
    """IRLS weights rho'(z), z = (e / f_scale)^2; ``None`` for the linear loss (all ones)."""
    if loss == "linear":
        return None
    z = (e / f_scale) ** 2
    if loss == "soft_l1":
        return 1.0 / np.sqrt(1.0 + z)
    if loss == "huber":
        return np.where(z <= 1.0, 1.0, 1.0 / np.sqrt(np.maximum(z, 1.0)))
    if loss == "cauchy":
        return 1.0 / (1.0 + z)
    raise ConfigurationError("loss", loss, f"one of {list(LOSSES)}")


class ReducedNormalEquations:
    """The blocks of H^T Q H and H^T Q e for one iterate, with Q = diag(weights).

    The coupling blocks are stored geometry-major, ``W[g, j, :]`` = row g of W_j, shape (G, n, 3),
    so that every sum over poses is one BLAS product on a contiguous (G, 3n) view.

    Args:
        problem: The calibration problem (for its gauge layout).
        e, g, c: Residuals and derivatives from :meth:`CalibrationProblem.terms`.
        weights: Per-residual weights, shape (n, m), or ``None`` for ones.
    """

    def __init__(
        self,
        problem: CalibrationProblem,
        e: NDArray[np.float64],
        g: NDArray[np.float64],
        c: NDArray[np.float64],
        weights: NDArray[np.float64] | None = None,
    ) -> None:
        n, m = e.shape
        mask = problem.free_anchor_mask
        # Position of each free geometry parameter in the per-cable local layout (a_x, a_y, a_z,
        # rho_0) flattened over cables, in the order of the parameter vector.
        local = np.arange(4 * m).reshape(m, 4)
        sel = np.concatenate([local[:, :3][mask], local[:, 3]])
        self.n_poses = n
        self.n_geometry = len(sel)
        self._factor: tuple | None = None
        self._factor_damping: float | None = None
        self._compiled = _have_numba()
        if self._compiled:
            # One pass over the poses in a kernel (no (n, m, G) temporaries).
            slots = -np.ones((m, 4), dtype=np.int64)
            slots.ravel()[sel] = np.arange(len(sel))
            G = len(sel)
            self.V = np.zeros((G, G))
            self.W = np.zeros((G, n, 3))
            self.U = np.empty((n, 3, 3))
            self.b_geometry = np.zeros(G)
            self.b_poses = np.empty((n, 3))
            w = weights if weights is not None else e
            _kernels().normal_blocks(
                np.ascontiguousarray(e), np.ascontiguousarray(g), np.ascontiguousarray(c),
                np.ascontiguousarray(w), weights is not None, slots, self.V, self.W, self.U,
                self.b_geometry, self.b_poses,
            )
            return
        jl = np.concatenate([-g, c[..., None]], axis=2)  # (n, m, 4): d e_ij / d(a_i, rho_i0)
        wjl = jl if weights is None else jl * weights[..., None]
        we = e if weights is None else e * weights
        # (m, 4, 4), one block per cable: sum over poses of wjl^T jl, as one batched matmul.
        blocks = np.matmul(wjl.transpose(1, 2, 0), jl.transpose(1, 0, 2))
        big = np.zeros((4 * m, 4 * m))
        for i in range(m):
            big[4 * i : 4 * i + 4, 4 * i : 4 * i + 4] = blocks[i]
        self.V = big[np.ix_(sel, sel)]
        gt = g.transpose(1, 0, 2)  # (m, n, 3)
        cable = sel // 4
        comp = sel % 4
        self.W = wjl[:, cable, comp].T[:, :, None] * gt[cable]  # (G, n, 3)
        wg = g if weights is None else g * weights[..., None]
        self.U = gram_3x3(wg, g)
        self.b_geometry = (jl * we[..., None]).sum(axis=0).reshape(4 * m)[sel]
        self.b_poses = np.stack([(g[..., k] * we).sum(axis=1) for k in range(3)], axis=1)

    @property
    def gradient_norm(self) -> float:
        """Infinity norm of the gradient H^T Q e."""
        return float(max(np.abs(self.b_geometry).max(), np.abs(self.b_poses).max()))

    def diagonal(self) -> NDArray[np.float64]:
        """diag(H^T Q H) in the order of the parameter vector (geometry, then x, y, z per pose)."""
        return np.concatenate([np.diag(self.V), np.diagonal(self.U, axis1=1, axis2=2).ravel()])

    def _factorise(self, damping: float, pose_damping: NDArray[np.float64] | None = None) -> None:
        key = (damping, None if pose_damping is None else pose_damping.tobytes())
        if self._factor is not None and self._factor_damping == key:
            return
        if self._compiled:
            self._factorise_compiled(damping, pose_damping)
            self._factor_damping = key
            return
        U = self.U
        V = self.V
        if pose_damping is not None:
            U = _damped_pose_blocks(U, pose_damping)
        if damping > 0.0:
            if pose_damping is None:
                du = np.diagonal(U, axis1=1, axis2=2)
                U = U.copy()
                idx = np.arange(3)
                U[:, idx, idx] += damping * np.maximum(du, 1e-12 * max(float(du.max()), 1e-300))
            dv = np.diag(V)
            V = V + np.diag(damping * np.maximum(dv, 1e-12 * max(float(dv.max()), 1e-300)))
        u_inv, det = inverse_3x3(U)
        scale = np.einsum("nii->n", U) ** 3
        if not np.all(det > 1e-14 * scale) or not np.all(np.isfinite(det)):
            bad = int(np.argmin(np.nan_to_num(det / np.maximum(scale, 1e-300), nan=-1.0)))
            raise CalibrationError(
                f"pose {bad} is not determined by its cable lengths (singular 3 x 3 block "
                "of H^T H): is the platform on an anchor or are the cables coplanar there?"
            )
        w = self.W
        y = np.empty_like(w)  # Y_j = W_j U_j^-1, geometry-major (G, n, 3)
        for k in range(3):
            y[..., k] = (
                w[..., 0] * u_inv[:, 0, k] + w[..., 1] * u_inv[:, 1, k] + w[..., 2] * u_inv[:, 2, k]
            )
        G = self.n_geometry
        y_flat = y.reshape(G, -1)
        s = V - y_flat @ w.reshape(G, -1).T
        try:
            chol = _cholesky(s)
        except np.linalg.LinAlgError as exc:
            raise CalibrationError(
                "the reduced geometry system is singular: the poses do not identify the "
                "geometry (too few or too close together, or a wrong gauge)"
            ) from exc
        self._factor = (u_inv, y_flat, chol, s)
        self._factor_damping = key

    def _factorise_compiled(self, damping: float,
                            pose_damping: NDArray[np.float64] | None = None) -> None:
        V = self.V
        U = self.U
        floor = 0.0
        u_damping = damping
        if pose_damping is not None:  # damped here; the kernel then adds nothing
            U = _damped_pose_blocks(U, pose_damping)
            u_damping = 0.0
        if damping > 0.0:
            du = np.diagonal(self.U, axis1=1, axis2=2)
            floor = 1e-12 * max(float(du.max()), 1e-300)
            dv = np.diag(V)
            V = V + np.diag(damping * np.maximum(dv, 1e-12 * max(float(dv.max()), 1e-300)))
        s = np.array(V)
        u_inv = np.empty_like(U)
        y = np.empty_like(self.W)
        bad = _kernels().schur_eliminate(U, self.W, u_damping, floor, u_inv, y, s)
        if bad >= 0:
            raise CalibrationError(
                f"pose {bad} is not determined by its cable lengths (singular 3 x 3 block "
                "of H^T H): is the platform on an anchor or are the cables coplanar there?"
            )
        try:
            chol = _cholesky(s)
        except np.linalg.LinAlgError as exc:
            raise CalibrationError(
                "the reduced geometry system is singular: the poses do not identify the "
                "geometry (too few or too close together, or a wrong gauge)"
            ) from exc
        self._factor = (u_inv, y.reshape(self.n_geometry, -1), chol, s)

    def solve(
        self,
        rhs_geometry: NDArray[np.float64],
        rhs_poses: NDArray[np.float64],
        damping: float = 0.0,
        pose_damping: NDArray[np.float64] | None = None,
    ) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        """Solve (H^T Q H + damping diag(H^T Q H)) [xg; xp] = [rg; rp] by pose elimination.

        Args:
            rhs_geometry: Right-hand side of the geometry rows, shape (G,).
            rhs_poses: Right-hand side of the pose rows, shape (n, 3).
            damping: Marquardt damping factor (0 for the plain normal equations).
            pose_damping: Per-pose Marquardt factors, shape (n,), for the pose blocks U_j
                (``damping`` then damps only the geometry block V); ``None``: ``damping``
                for all.

        Returns:
            ``(xg (G,), xp (n, 3))``.
        """
        self._factorise(damping, pose_damping)
        u_inv, y_flat, chol, _s = self._factor
        G = self.n_geometry
        if self._compiled:
            rp = np.ascontiguousarray(rhs_poses, dtype=float)
            reduced = np.empty(G)
            _kernels().schur_reduce_rhs(y_flat.reshape(G, -1, 3), np.asarray(rhs_geometry, float),
                                     rp, reduced)
            xg = _cholesky_solve(chol, reduced)
            xp = np.empty_like(rp)
            _kernels().schur_back_substitute(u_inv, self.W, xg, rp, xp)
            return xg, xp
        xg = _cholesky_solve(chol, rhs_geometry - y_flat @ rhs_poses.ravel())
        wx = (xg @ self.W.reshape(G, -1)).reshape(-1, 3)  # W_j^T xg, (n, 3)
        return xg, apply_3x3(u_inv, rhs_poses - wx)

    def matvec(self, v: NDArray[np.float64]) -> NDArray[np.float64]:
        """(H^T Q H) v for a stacked v = (geometry (G,), poses (3n,)), through the blocks."""
        G = self.n_geometry
        vg = np.ascontiguousarray(v[:G], dtype=float)
        vp = np.ascontiguousarray(v[G:], dtype=float).reshape(-1, 3)
        if self._compiled:
            out = np.empty(G + vp.size)
            out_p = out[G:].reshape(-1, 3)
            _kernels().normal_matvec(self.V, self.W, self.U, vg, vp, out[:G], out_p)
            return out
        wflat = self.W.reshape(G, -1)
        out_g = self.V @ vg + wflat @ vp.ravel()
        out_p = np.einsum("njk,nk->nj", self.U, vp) + (vg @ wflat).reshape(-1, 3)
        return np.concatenate([out_g, out_p.ravel()])

    def geometry_covariance(self) -> NDArray[np.float64]:
        """S^-1, the geometry block of (H^T Q H)^-1 (the covariance for unit noise), (G, G)."""
        self._factorise(0.0)
        return _cholesky_solve(self._factor[2], np.eye(self.n_geometry))

    def pose_variances(self, geometry_covariance: NDArray[np.float64]) -> NDArray[np.float64]:
        """Diagonal of the pose blocks of (H^T Q H)^-1, shape (n, 3) (unit noise).

        The pose block j of the inverse is U_j^-1 + Y_j^T S^-1 Y_j with Y_j = W_j U_j^-1.
        """
        self._factorise(0.0)
        u_inv, y_flat, _chol, _s = self._factor
        diag_u = np.diagonal(u_inv, axis1=1, axis2=2)
        # diag(Y^T S^-1 Y), column by column (no (G, 3n) temporary for the product).
        quad = np.einsum("gk,gk->k", y_flat, geometry_covariance @ y_flat)
        return diag_u + quad.reshape(-1, 3)


def _damped_pose_blocks(U: NDArray[np.float64], pose_damping: NDArray[np.float64]):
    """U_j + pose_damping_j diag(max(U_j[k, k], floor)), floor = 1e-12 of the largest diagonal
    entry (the damping of :meth:`ReducedNormalEquations.solve`, per pose), a new (n, 3, 3)."""
    du = np.diagonal(U, axis1=1, axis2=2)
    floor = 1e-12 * max(float(du.max()), 1e-300)
    out = U.copy()
    idx = np.arange(3)
    out[:, idx, idx] += np.asarray(pose_damping, dtype=float)[:, None] * np.maximum(du, floor)
    return out


def vector_dot(a: NDArray[np.float64], b: NDArray[np.float64]) -> float:
    """a . b of two long 1-D vectors, in numpy's own loop (einsum).

    BLAS's ``ddot`` can be multithreaded, and on a busy machine its threads cost far more than
    a pass over a few megabytes; einsum stays on one thread.
    """
    return float(np.einsum("i,i->", a, b))


def vector_norm(a: NDArray[np.float64]) -> float:
    """|a| of a long 1-D vector (see :func:`vector_dot`)."""
    return math.sqrt(vector_dot(a, a))


def _cholesky(s: NDArray[np.float64]) -> NDArray[np.float64]:
    """Lower Cholesky factor L of the small SPD matrix s (numpy's LAPACK ``potrf``); raises
    ``LinAlgError`` if s is not positive definite."""
    return np.linalg.cholesky(s)


def _cholesky_solve(factor: NDArray[np.float64], rhs: NDArray[np.float64]) -> NDArray[np.float64]:
    """x with L L^T x = rhs, by two triangular solves (G is at most a few hundred)."""
    return np.linalg.solve(factor.T, np.linalg.solve(factor, rhs))


def gram_3x3(a: NDArray[np.float64], b: NDArray[np.float64]) -> NDArray[np.float64]:
    """Batched a_j^T b_j for a, b of shape (n, m, 3), assumed to give symmetric results, (n, 3, 3).

    Written out per entry: numpy's batched ``matmul`` has a large per-matrix overhead at 3 x 3.
    """
    out = np.empty((a.shape[0], 3, 3))
    for k in range(3):
        for q in range(k, 3):
            out[:, k, q] = (a[..., k] * b[..., q]).sum(axis=1)
            if q != k:
                out[:, q, k] = out[:, k, q]
    return out


def apply_3x3(a: NDArray[np.float64], x: NDArray[np.float64]) -> NDArray[np.float64]:
    """Batched a_j x_j for a of shape (n, 3, 3) and x of shape (n, 3), written out per entry."""
    return np.stack(
        [a[:, k, 0] * x[:, 0] + a[:, k, 1] * x[:, 1] + a[:, k, 2] * x[:, 2] for k in range(3)],
        axis=1,
    )


def inverse_3x3(
    a: NDArray[np.float64],
) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """Inverses and determinants of a batch of symmetric 3 x 3 matrices by their adjugates.

    Several times faster than ``numpy.linalg.inv`` on (n, 3, 3) batches; singular matrices give
    ``inf``/``nan`` entries and a zero determinant, which the caller checks.
    """
    a11, a12, a13 = a[:, 0, 0], a[:, 0, 1], a[:, 0, 2]
    a22, a23, a33 = a[:, 1, 1], a[:, 1, 2], a[:, 2, 2]
    c11 = a22 * a33 - a23 * a23
    c12 = a13 * a23 - a12 * a33
    c13 = a12 * a23 - a13 * a22
    c22 = a11 * a33 - a13 * a13
    c23 = a12 * a13 - a11 * a23
    c33 = a11 * a22 - a12 * a12
    det = a11 * c11 + a12 * c12 + a13 * c13
    with np.errstate(divide="ignore", invalid="ignore"):
        inv_det = 1.0 / det
    out = np.empty_like(a)
    out[:, 0, 0] = c11 * inv_det
    out[:, 0, 1] = out[:, 1, 0] = c12 * inv_det
    out[:, 0, 2] = out[:, 2, 0] = c13 * inv_det
    out[:, 1, 1] = c22 * inv_det
    out[:, 1, 2] = out[:, 2, 1] = c23 * inv_det
    out[:, 2, 2] = c33 * inv_det
    return out, det


@dataclass(frozen=True)
class BlockSolveResult:
    """Outcome of :func:`solve_schur`, mirroring scipy's ``OptimizeResult``.

    Attributes:
        x: Final parameter vector.
        cost: Final (robust) cost 0.5 sum rho(e^2).
        status: 0 iteration limit, 1 gradient tolerance, 2 cost tolerance, 3 step tolerance.
        message: A sentence describing ``status``.
        iterations: Accepted plus rejected Levenberg-Marquardt steps.
        nfev: Residual evaluations.
    """

    x: NDArray[np.float64]
    cost: float
    status: int
    message: str
    iterations: int
    nfev: int

    @property
    def success(self) -> bool:
        return self.status > 0


def solve_schur(
    problem: CalibrationProblem,
    x0: NDArray[np.float64],
    *,
    loss: str = "linear",
    f_scale: float = 1.0,
    ftol: float = 1e-10,
    xtol: float = 1e-10,
    gtol: float = 1e-12,
    max_iterations: int = 100,
    progress: Callable[[int, float], None] | None = None,
    kernels: str = "numpy",
) -> BlockSolveResult:
    """Minimise the calibration cost by Levenberg-Marquardt with the poses eliminated.

    Args:
        problem: Residuals and layout.
        x0: Starting parameter vector.
        loss: One of :data:`LOSSES`.
        f_scale: Soft margin between inliers and outliers of a robust loss, in the residual's
            unit ([m] for ``"length"``, [m^2] for ``"squared"``).
        ftol: Stop when the relative cost reduction of an accepted step is below this.
        xtol: Stop when the step is below ``xtol * (xtol + |x|)``.
        gtol: Stop when the gradient's infinity norm is below ``gtol`` times the cost's scale.
        max_iterations: Limit on Levenberg-Marquardt steps.
        progress: Called as ``progress(iteration, cost)`` after each accepted step.
        kernels: The implementation of the per-pose algebra, one of :data:`KERNELS` (the same
            iterates to rounding).
    """
    if loss != "linear":
        return _solve_robust(problem, x0, loss=loss, f_scale=f_scale, ftol=ftol, xtol=xtol,
                             gtol=gtol, max_iterations=max_iterations, progress=progress,
                             kernels=kernels)
    blocks = block_terms(problem, kernels)
    x = np.array(x0, dtype=float)
    e, g, c = blocks.terms(x)
    cost = loss_cost(e, loss, f_scale)
    nfev = 1
    damping = 1e-4
    nu = 2.0
    status = 0
    iterations = 0
    while iterations < max_iterations:
        ne = blocks.normal_equations(e, g, c, loss_weights(e, loss, f_scale))
        if ne.gradient_norm <= gtol * max(1.0, 2.0 * cost):
            status = 1
            break
        accepted = False
        while iterations < max_iterations:
            iterations += 1
            try:
                dg, dp = ne.solve(-ne.b_geometry, -ne.b_poses, damping)
            except CalibrationError:
                damping *= nu
                nu *= 2.0
                continue
            step = np.concatenate([dg, dp.ravel()])
            x_new = x + step
            e_new, g_new, c_new = blocks.terms(x_new)
            nfev += 1
            cost_new = loss_cost(e_new, loss, f_scale)
            # Predicted reduction of the damped Gauss-Newton model (Nielsen's gain ratio).
            b = np.concatenate([ne.b_geometry, ne.b_poses.ravel()])
            diag = ne.diagonal()  # the Marquardt scaling of the damped step
            predicted = 0.5 * vector_dot(step, damping * diag * step - b)
            actual = cost - cost_new
            if np.isfinite(cost_new) and actual > 0.0:
                ratio = actual / predicted if predicted > 0.0 else 1.0
                damping *= max(1.0 / 3.0, 1.0 - (2.0 * ratio - 1.0) ** 3)
                nu = 2.0
                small_step = vector_norm(step) <= xtol * (xtol + vector_norm(x))
                small_cost = actual <= ftol * cost
                x, e, g, c, cost = x_new, e_new, g_new, c_new, cost_new
                accepted = True
                if progress is not None:
                    progress(iterations, cost)
                if small_cost:
                    status = 2
                elif small_step:
                    status = 3
                break
            if vector_norm(step) <= xtol * (xtol + vector_norm(x)):
                status = 3
                break
            damping *= nu
            nu *= 2.0
        if status or not accepted:
            break
    return BlockSolveResult(x, cost, status, _MESSAGES[status].format(max_iterations),
                            iterations, nfev)


_MESSAGES = {
    0: "the iteration limit ({}) was reached",
    1: "the gradient tolerance was satisfied",
    2: "the relative cost reduction fell below ftol",
    3: "the step fell below xtol",
}


#: Floor of the curvature weights of the robust model, as a fraction of the IRLS weight rho'.
#: Where the loss's own curvature vanishes (Huber beyond f_scale) or is negative (Cauchy), the
#: model keeps this much of the IRLS curvature, so a pose block stays as well determined as in
#: IRLS; the per-pose damping does the rest.
ROBUST_CURVATURE_FLOOR = 1e-3
#: Bounds of the per-pose damping factors of the robust solve.
_POSE_DAMPING_BOUNDS = (1e-12, 1e12)


def _solve_robust(problem, x0, *, loss, f_scale, ftol, xtol, gtol, max_iterations, progress,
                  kernels) -> BlockSolveResult:
    """Levenberg-Marquardt on a robust cost with second-order weights and per-pose damping.

    See :func:`solve_schur`. The model of each residual is the loss's second-order Taylor
    expansion in e (slope rho'(z) e, curvature rho' + 2 z rho'', floored at
    :data:`ROBUST_CURVATURE_FLOOR` rho'), composed with the linearised residual: near the
    minimum this is Newton's model of the robust cost in the Gauss-Newton approximation, not
    IRLS's majoriser (whose steps shrink geometrically where the loss is flat, so it needs
    hundreds of iterations to settle a pose whose residual sits in a loss's tail).

    The poses are independent given the geometry, so each pose j has its own damping factor
    lambda_j, updated from the ratio of its own actual to predicted cost reduction, and the
    geometry has one, updated from the whole step's. A pose whose model is poor (a residual
    crossing a loss's kink) is damped alone, instead of every pose with it: with one damping
    factor, at thousands of poses some pose is always crossing, and the shared damping never
    comes down. Each pose also carries a share of the IRLS curvature (1 at the start; a good
    ratio moves it towards the second-order model, a poor one back to IRLS).

    A step whose whole cost rises is not rejected at once: the geometry's step is kept, and each
    pose keeps the better of its move and its old position (given the geometry the poses are
    independent); that point is taken if its cost is lower. A small relative reduction ends the
    solve only if the undamped second-order model at the new point predicts no more than ftol
    of the cost for its own minimiser (a short, heavily damped step is not convergence).
    """
    blocks = block_terms(problem, kernels)
    n = problem.n_poses
    x = np.array(x0, dtype=float)
    e, g, c = blocks.terms(x)
    per_residual, slope, curvature = loss_terms(e, loss, f_scale)
    pose_cost = _pose_sums(blocks, per_residual)
    cost = float(pose_cost.sum())
    nfev = 1
    damping = 1e-4
    pose_damping = np.full(n, 1e-4)
    # Per pose, the share of the IRLS weight in the model's curvature: 1 is IRLS's majoriser
    # (safe far from the minimum), 0 the second-order model (fast near it).
    irls_share = np.ones(n)
    hi = _POSE_DAMPING_BOUNDS[1]
    G = problem.n_geometry
    status = 0
    iterations = 0
    while iterations < max_iterations:
        floor = np.maximum(curvature, ROBUST_CURVATURE_FLOOR * slope)
        weights = floor + _per_residual(blocks, irls_share) * (slope - floor)
        # H^T Q e' with e' = rho' e / q is the gradient H^T rho' e of the robust cost.
        ne = blocks.normal_equations(slope * e / weights, g, c, weights)
        if ne.gradient_norm <= gtol * max(1.0, 2.0 * cost):
            status = 1
            break
        accepted = False
        anchors, rho0, _ = problem.unpack(x)
        while iterations < max_iterations:
            iterations += 1
            try:
                dg, dp = ne.solve(-ne.b_geometry, -ne.b_poses, damping, pose_damping)
            except CalibrationError:
                damping *= 2.0
                pose_damping = np.minimum(pose_damping * 4.0, hi)
                continue
            step = np.concatenate([dg, dp.ravel()])
            x_new = x + step
            anchors_new, rho0_new, _ = problem.unpack(x_new)
            de = _linearised_change(blocks, g, c, anchors_new - anchors, rho0_new - rho0, dp)
            # The model's reduction, per pose: -(rho' e de + 0.5 q de^2) summed over the cables.
            predicted_pose = -_pose_sums(blocks, de * (slope * e + 0.5 * weights * de))
            e_new, g_new, c_new = blocks.terms(x_new)
            nfev += 1
            terms_new = loss_terms(e_new, loss, f_scale)
            pose_cost_new = _pose_sums(blocks, terms_new[0])
            cost_new = float(pose_cost_new.sum())
            actual_pose = pose_cost - pose_cost_new
            actual = cost - cost_new
            predicted = float(predicted_pose.sum())
            ratio_pose = _pose_ratios(actual_pose, predicted_pose, pose_cost)
            if not (np.isfinite(cost_new) and actual > 0.0):
                # Given the geometry the poses are independent: keep the geometry's step and,
                # per pose, the better of its move and its old position; the cost of that
                # point is sum min(new, held), which often decreases where the whole step's
                # does not (a few poses crossing a kink of the loss).
                x_geo = np.array(x)
                x_geo[:G] = x_new[:G]
                t_geo = blocks.terms(x_geo)
                nfev += 1
                l_geo = loss_terms(t_geo[0], loss, f_scale)
                pose_geo = _pose_sums(blocks, l_geo[0])
                keep = pose_cost_new < pose_geo
                pose_taken = np.where(keep, pose_cost_new, pose_geo)
                if np.isfinite(pose_taken.sum()) and cost - pose_taken.sum() > 0.0:
                    mask = _per_residual(blocks, keep)
                    x_new = np.array(x_geo)
                    x_new[G:] = np.where(np.repeat(keep, 3), x_new[G:] + step[G:], x_geo[G:])
                    e_new, g_new, c_new = (np.where(_per_residual_like(blocks, mask, a), a, b)
                                           for a, b in zip((e_new, g_new, c_new), t_geo,
                                                           strict=True))
                    terms_new = tuple(np.where(mask, a, b)
                                      for a, b in zip(terms_new, l_geo, strict=True))
                    pose_cost_new = pose_taken
                    cost_new = float(pose_taken.sum())
                    actual = cost - cost_new
            if np.isfinite(cost_new) and actual > 0.0:
                ratio = actual / predicted if predicted > 0.0 else 1.0
                damping *= max(1.0 / 3.0, 1.0 - (2.0 * ratio - 1.0) ** 3)
                irls_share, pose_damping = _update_poses(ratio_pose, irls_share, pose_damping)
                small_step = vector_norm(step) <= xtol * (xtol + vector_norm(x))
                # A small reduction means convergence only if the model's own undamped step
                # would not reduce the cost much more: a heavily damped step is short anyway.
                small_cost = actual <= ftol * cost and ratio > 0.25
                x, e, g, c, cost = x_new, e_new, g_new, c_new, cost_new
                per_residual, slope, curvature = terms_new
                if small_cost:
                    small_cost = _newton_decrement(blocks, e, g, c, slope, curvature) <= (
                        ftol * cost)
                pose_cost = pose_cost_new
                accepted = True
                if progress is not None:
                    progress(iterations, cost)
                if small_cost:
                    status = 2
                elif small_step:
                    status = 3
                break
            if vector_norm(step) <= xtol * (xtol + vector_norm(x)):
                status = 3
                break
            damping *= 2.0  # doubling, not Nielsen's growing nu: the poses share the blame
            irls_share, pose_damping = _update_poses(
                np.where(ratio_pose < 0.25, ratio_pose, 0.5), irls_share, pose_damping)
        if status or not accepted:
            break
    return BlockSolveResult(x, cost, status, _MESSAGES[status].format(max_iterations),
                            iterations, nfev)


def _newton_decrement(blocks, e, g, c, slope, curvature) -> float:
    """The reduction 0.5 b^T A^-1 b that the undamped second-order model (the loss's own
    curvature, floored at :data:`ROBUST_CURVATURE_FLOOR` rho', no IRLS share) predicts for its
    minimiser at these terms; infinite if A is singular."""
    weights = np.maximum(curvature, ROBUST_CURVATURE_FLOOR * slope)
    ne = blocks.normal_equations(slope * e / weights, g, c, weights)
    try:
        dg, dp = ne.solve(-ne.b_geometry, -ne.b_poses, 0.0, np.zeros(ne.n_poses))
    except CalibrationError:
        return math.inf
    return -0.5 * (vector_dot(ne.b_geometry, dg) + vector_dot(ne.b_poses.ravel(), dp.ravel()))


def _update_poses(ratio, irls_share, pose_damping):
    """The per-pose model after a step, from the poses' gain ratios.

    A good ratio (above 0.5) moves the pose's curvature a factor 4 towards the second-order
    model and lowers its damping as Nielsen's rule does; a poor one (below 0.25) moves it back
    towards IRLS, and once there raises its damping fourfold.
    """
    lo, hi = _POSE_DAMPING_BOUNDS
    good = ratio > 0.5
    poor = ratio < 0.25
    share = np.where(good, irls_share * 0.25, np.where(poor, 1.0, irls_share))
    share = np.where(share < 1e-6, 0.0, share)
    at_irls = irls_share >= 1.0
    with np.errstate(invalid="ignore"):
        nielsen = np.maximum(1.0 / 3.0, 1.0 - (2.0 * ratio - 1.0) ** 3)
    factor = np.where(ratio > 0.0, nielsen, 1.0)
    factor = np.where(poor, 1.0, factor)
    damped = np.where(poor & at_irls, np.maximum(4.0 * pose_damping, 1e-3), pose_damping * factor)
    return share, np.clip(damped, lo, hi)


def _per_residual(blocks, per_pose: NDArray[np.float64]) -> NDArray[np.float64]:
    """A per-pose value (n,) broadcast over the cables in ``blocks``' layout."""
    return per_pose[:, None] if isinstance(blocks, CompiledTerms) else per_pose[None, :]


def _per_residual_like(blocks, mask: NDArray[np.bool_], values: NDArray[np.float64]):
    """``mask`` (per residual, from :func:`_per_residual`) broadcast against ``values`` (e, c
    or the derivatives g in ``blocks``' layout)."""
    if values.ndim == 2:
        return mask
    return mask[..., None] if isinstance(blocks, CompiledTerms) else mask[None]


def _pose_ratios(actual, predicted, pose_cost) -> NDArray[np.float64]:
    """How well each pose's model predicted its cost reduction, as a gain ratio (1: exactly).

    A pose's cost can rise in a good step (the geometry moves for the others' sake), and the
    model says so with a negative prediction: then the ratio is predicted / actual (below 1 when
    it rose more than predicted, negative when it fell). A prediction at rounding level counts
    as good unless the pose's cost rose beyond rounding.
    """
    tiny = 1e-13 * np.maximum(pose_cost, 1e-300)
    with np.errstate(divide="ignore", invalid="ignore"):
        rising = np.where(actual < 0.0, predicted / actual, 1.0)
        flat = np.where(actual >= -tiny, 1.0, -1.0)
        return np.where(predicted > tiny, actual / predicted,
                        np.where(predicted < -tiny, rising, flat))


def _pose_sums(blocks, values: NDArray[np.float64]) -> NDArray[np.float64]:
    """Per-pose sums over the cables of per-residual ``values`` in ``blocks``' layout, (n,)."""
    return values.sum(axis=1) if isinstance(blocks, CompiledTerms) else values.sum(axis=0)


def _linearised_change(blocks, g, c, d_anchors, d_rho0, dp) -> NDArray[np.float64]:
    """The linearised change of every residual, in ``blocks``' layout: g_ij . (dp_j - da_i)
    + c_ij drho_i0 (g_ij = de_ij/dp_j = -de_ij/da_i, c_ij = de_ij/drho_i0)."""
    if isinstance(blocks, CompiledTerms):  # pose-major: g (n, m, 3), c (n, m)
        rel = dp[:, None, :] - d_anchors[None, :, :]
        return np.einsum("nmk,nmk->nm", g, rel) + c * d_rho0[None, :]
    # cable-major: g (3, m, n), c (m, n)
    out = c * d_rho0[:, None]
    for k in range(3):
        out += g[k] * (dp[:, k][None, :] - d_anchors[:, k : k + 1])
    return out
