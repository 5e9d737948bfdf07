"""The pose-eliminated calibration algebra in numpy, cable-major (the ``"numpy"`` backend).

The same quantities as :class:`~cablehaptics.calibration.schur.ReducedNormalEquations` and
:meth:`~cablehaptics.calibration.problem.CalibrationProblem.terms` (see :mod:`.schur` for the
arrowhead H^T Q H and its Schur complement), laid out so that every operation is a handful of
numpy calls on long contiguous vectors, with no compiled kernel and therefore no numba:

- per-cable quantities are (m, n) arrays, cable i in row i (``e``, ``c``, the weights), and the
  derivatives with respect to the pose are one (3, m, n) array ``g`` (component, cable, pose);
- the per-pose 3 x 3 blocks U_j and their inverses are six (n,) vectors (a symmetric 3 x 3 has
  six distinct entries), inverted by their adjugates;
- the coupling block W_j (G x 3) is never stored: its row for cable i's local parameter a
  (a_ix, a_iy, a_iz, rho_i0) is w_ij f_ija g_ij^T, with f_ij = (-g_ij, c_ij) the local
  derivative of e_ij. With U_j^-1 = L_j L_j^T (a 3 x 3 Cholesky factor per pose, six vectors),
  W_j U_j^-1 W_j^T = K_j K_j^T, where K_j's row for (i, a) is wf_ija z_ij^T, z_ij = L_j^T g_ij;
  so the elimination sum over the poses of a chunk is three (G, chunk) x (chunk, G) products.

Memory is O(n m) floats (a few (m, m, n) and (m, 4, n) arrays), about 60 MB at n = 100,000 and
m = 4, against the (G, n, 3) coupling blocks of the compiled route.

The arithmetic is the compiled kernels' up to the order of the long sums (numpy sums a vector
pairwise, the kernels sequentially): the residuals and derivatives are the same floats, the
blocks and solutions agree to rounding (about 1e-13 relative; the tests compare both routes and
both with the dense H).
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

from ..errors import CalibrationError
from .problem import CalibrationProblem

__all__ = ["CableMajorNormalEquations", "CableMajorTerms", "poses_forward_kinematics"]


#: Poses per chunk: every pass over the poses works on chunks whose temporaries stay in the CPU's
#: cache (a (3, m, CHUNK) array of floats is 390 kB at m = 4), rather than on n-sized temporaries,
#: whose allocation and memory traffic cost several times their arithmetic.
CHUNK = 4096


#: The forward kinematics' stopping rules, those of :mod:`cablehaptics.kinematics._kernels`
#: (``QUADRATIC_STEP2`` [m^2], ``QUADRATIC_EE`` [m^2], ``_MIN_DET``), repeated here because
#: importing that module compiles its kernels (a test checks that they are equal).
FK_QUADRATIC_STEP2 = 1e-12
FK_QUADRATIC_EE = 1e-8
FK_MIN_DET = 1e-14


def _chunks(n: int, size: int):
    """Slices of ``size`` poses covering 0..n."""
    return [slice(s, min(s + size, n)) for s in range(0, n, size)]


class CableMajorTerms:
    """Residuals and their derivatives of a :class:`CalibrationProblem`, cable-major.

    Args:
        problem: The calibration problem (its measurements, attachments, gauge and residual).
        chunk: Poses per chunk of every pass over the poses (see :data:`CHUNK`).
    """

    def __init__(self, problem: CalibrationProblem, chunk: int = CHUNK) -> None:
        self.problem = problem
        self.chunk = int(chunk)
        self.n_poses = problem.n_poses
        self.n_cables = problem.n_cables
        self.measurements = np.ascontiguousarray(problem.measurements.T)  # (m, n) [m]
        m = problem.n_cables
        local = np.arange(4 * m).reshape(m, 4)
        #: Index of each free geometry parameter in the per-cable local layout (a_x, a_y, a_z,
        #: rho_0) flattened over cables, in the order of the parameter vector.
        self.selection = np.concatenate([local[:, :3][problem.free_anchor_mask], local[:, 3]])
        self.squared = problem.residual == "squared"

    def terms(
        self, x: NDArray[np.float64]
    ) -> tuple[NDArray[np.float64], NDArray[np.float64], NDArray[np.float64]]:
        """``(e (m, n), g (3, m, n), c (m, n))`` at x: the residuals e_ij, g_ij = de_ij/dp_j
        (base frame) and c_ij = de_ij/drho_i0, in the units of the residual ([m] or [m^2])."""
        anchors, rho0, positions = self.problem.unpack(x)
        b = anchors - self.problem.attachments  # effective anchors (m, 3) [m]
        bx, by, bz = (np.ascontiguousarray(b[:, k : k + 1]) for k in range(3))
        rho0 = rho0[:, None]
        m, n = self.n_cables, self.n_poses
        e = np.empty((m, n))
        g = np.empty((3, m, n))
        c = np.empty((m, n))
        p = positions.T
        for s in _chunks(n, self.chunk):
            vx = p[0, s] - bx
            vy = p[1, s] - by
            vz = p[2, s] - bz
            sq = vx * vx
            sq += vy * vy
            sq += vz * vz
            measured = self.measurements[:, s] + rho0
            if self.squared:  # eq. (9) and its derivatives, eq. (14)
                np.subtract(sq, measured * measured, out=e[:, s])
                np.multiply(vx, 2.0, out=g[0, :, s])
                np.multiply(vy, 2.0, out=g[1, :, s])
                np.multiply(vz, 2.0, out=g[2, :, s])
                np.multiply(measured, -2.0, out=c[:, s])
                continue
            dist = np.sqrt(sq)
            np.subtract(dist, measured, out=e[:, s])
            inv = np.divide(1.0, dist, out=np.zeros_like(dist), where=dist > 0.0)
            np.multiply(vx, inv, out=g[0, :, s])
            np.multiply(vy, inv, out=g[1, :, s])
            np.multiply(vz, inv, out=g[2, :, s])
        if not self.squared:
            c.fill(-1.0)
        return e, g, c

    def length_residuals(self, x: NDArray[np.float64]) -> NDArray[np.float64]:
        """|p_j - a_i + r_i| - (Delta rho_ij + rho_i0) [m], cable-major (m, n)."""
        anchors, rho0, positions = self.problem.unpack(x)
        b = anchors - self.problem.attachments
        p = positions.T
        out = np.empty((self.n_cables, self.n_poses))
        for s in _chunks(self.n_poses, self.chunk):
            sq = np.zeros((self.n_cables, s.stop - s.start))
            for k in range(3):
                d = p[k, s][None, :] - b[:, k : k + 1]
                sq += d * d
            np.subtract(np.sqrt(sq), self.measurements[:, s] + rho0[:, None], out=out[:, s])
        return out

    def normal_equations(
        self,
        e: NDArray[np.float64],
        g: NDArray[np.float64],
        c: NDArray[np.float64],
        weights: NDArray[np.float64] | None = None,
    ) -> CableMajorNormalEquations:
        """The blocks of H^T Q H and H^T Q e for the terms of :meth:`terms` (weights (m, n))."""
        return CableMajorNormalEquations(self, e, g, c, weights)

    @staticmethod
    def pose_major(values: NDArray[np.float64] | None) -> NDArray[np.float64] | None:
        """Per-residual values (e, c, weights) of this layout, (m, n), as (n, m)."""
        return None if values is None else np.ascontiguousarray(values.T)

    @staticmethod
    def pose_major_g(g: NDArray[np.float64]) -> NDArray[np.float64]:
        """The derivatives g of this layout, (3, m, n), as (n, m, 3)."""
        return np.ascontiguousarray(g.transpose(2, 1, 0))

    @staticmethod
    def from_pose_major(values: NDArray[np.float64] | None) -> NDArray[np.float64] | None:
        """Per-residual values given as (n, m) in this layout, (m, n)."""
        return None if values is None else np.ascontiguousarray(np.asarray(values, float).T)


class CableMajorNormalEquations:
    """The arrowhead normal equations H^T Q H, H^T Q e of one iterate, cable-major.

    The interface of :class:`~cablehaptics.calibration.schur.ReducedNormalEquations` (``solve``,
    ``matvec``, ``geometry_covariance``, ``pose_variances``, ``b_geometry``, ``b_poses``,
    ``V``, ``U``, ``W``, ``gradient_norm``, ``diagonal``), with the per-pose blocks kept as
    vectors (see the module docstring). Every pass over the poses runs in chunks of
    :data:`CHUNK` poses.

    Args:
        terms: The problem's cable-major layout.
        e, g, c: The terms at the iterate, from :meth:`CableMajorTerms.terms`.
        weights: Per-residual weights, (m, n), or ``None`` for ones.
    """

    def __init__(
        self,
        terms: CableMajorTerms,
        e: NDArray[np.float64],
        g: NDArray[np.float64],
        c: NDArray[np.float64],
        weights: NDArray[np.float64] | None = None,
    ) -> None:
        m, n = e.shape
        self.n_poses = n
        self.n_cables = m
        self.selection = sel = terms.selection
        self.n_geometry = len(sel)
        self.g = g
        self.chunks = _chunks(n, terms.chunk)
        #: Weighted local derivatives w_ij (-g_ij, c_ij) of e_ij along (a_i, rho_i0), (m, 4, n).
        self.wf = wf = np.empty((m, 4, n))
        #: The six distinct entries (xx, xy, xz, yy, yz, zz) of every U_j, (6, n).
        self.u = u = np.empty((6, n))
        b_poses = np.empty((3, n))
        blocks = np.zeros((m, 4, 4))
        b_local = np.zeros((m, 4))
        for s in self.chunks:
            gc = g[:, :, s]
            f = np.empty((m, 4, s.stop - s.start))
            np.negative(gc.transpose(1, 0, 2), out=f[:, :3])
            f[:, 3] = c[:, s]
            if weights is None:
                wfc = f
                wgc = gc
                wec = e[:, s]
            else:
                w = weights[:, s]
                wfc = f * w[:, None, :]
                wgc = gc * w[None]
                wec = e[:, s] * w
            wf[:, :, s] = wfc
            blocks += np.matmul(wfc, f.transpose(0, 2, 1))
            b_local += np.matmul(f, wec[:, :, None])[:, :, 0]
            gx, gy, gz = gc
            wx, wy, wz = wgc
            for k, (a, bb) in enumerate(((wx, gx), (wx, gy), (wx, gz), (wy, gy), (wy, gz),
                                         (wz, gz))):
                np.einsum("in,in->n", a, bb, out=u[k, s])
            for k in range(3):
                np.einsum("in,in->n", gc[k], wec, out=b_poses[k, s])
        full = np.zeros((4 * m, 4 * m))
        for i in range(m):
            full[4 * i : 4 * i + 4, 4 * i : 4 * i + 4] = blocks[i]
        #: V, the geometry block of H^T Q H, (G, G).
        self.V = full[np.ix_(sel, sel)]
        #: The geometry rows of H^T Q e, (G,).
        self.b_geometry = b_local.ravel()[sel]
        #: The pose rows of H^T Q e, (n, 3).
        self.b_poses = np.ascontiguousarray(b_poses.T)
        self._factor: tuple | None = None
        self._factor_damping: float | None = None

    # ------------------------------------------------------------------ the blocks, for callers
    @property
    def U(self) -> NDArray[np.float64]:
        """The pose blocks U_j, (n, 3, 3)."""
        u11, u12, u13, u22, u23, u33 = self.u
        return np.stack([np.stack([u11, u12, u13], axis=1), np.stack([u12, u22, u23], axis=1),
                         np.stack([u13, u23, u33], axis=1)], axis=1)

    @property
    def W(self) -> NDArray[np.float64]:
        """The coupling blocks, geometry-major (G, n, 3): ``W[q, j]`` is row q of W_j."""
        m, n = self.n_cables, self.n_poses
        full = self.wf[:, :, None, :] * self.g.transpose(1, 0, 2)[:, None]  # (m, 4, 3, n)
        return full.reshape(4 * m, 3, n)[self.selection].transpose(0, 2, 1)

    @property
    def gradient_norm(self) -> float:
        """Infinity norm of the gradient H^T Q e."""
        return float(max(np.abs(self.b_geometry).max(), np.abs(self.b_poses).max()))

    def diagonal(self) -> NDArray[np.float64]:
        """diag(H^T Q H) in the order of the parameter vector (geometry, then x, y, z per pose)."""
        return np.concatenate([np.diag(self.V), self.u[[0, 3, 5]].T.ravel()])

    # ------------------------------------------------------------------ elimination
    def _factorise(self, damping: float, pose_damping: NDArray[np.float64] | None = None) -> None:
        key = (damping, None if pose_damping is None else pose_damping.tobytes())
        if self._factor is not None and self._factor_damping == key:
            return
        u = self.u
        V = self.V
        floor = 0.0
        if damping > 0.0 or pose_damping is not None:
            floor = 1e-12 * max(float(u[[0, 3, 5]].max()), 1e-300)
        if damping > 0.0:
            dv = np.diag(V)
            V = V + np.diag(damping * np.maximum(dv, 1e-12 * max(float(dv.max()), 1e-300)))
        m, n = self.n_cables, self.n_poses
        sel = self.selection
        cable = sel // 4
        inverse = np.empty((6, n))
        elimination = np.zeros((len(sel), len(sel)))
        for s in self.chunks:
            a11, a12, a13, a22, a23, a33 = u[:, s]
            dj = damping if pose_damping is None else pose_damping[s]
            if pose_damping is not None or damping > 0.0:
                a11 = a11 + dj * np.maximum(a11, floor)
                a22 = a22 + dj * np.maximum(a22, floor)
                a33 = a33 + dj * np.maximum(a33, floor)
            c11 = a22 * a33 - a23 * a23
            c12 = a13 * a23 - a12 * a33
            c13 = a12 * a23 - a13 * a22
            det = a11 * c11 + a12 * c12 + a13 * c13
            trace = a11 + a22 + a33
            ok = (det > 1e-14 * trace * trace * trace) & (det < 1e300)
            if not ok.all():
                bad = s.start + int(np.argmin(ok))
                raise CalibrationError(
                    f"pose {bad} is not determined by its cable lengths (singular 3 x 3 block "
                    "of H^T H): is the platform on an anchor or are the cables coplanar there?"
                )
            inv_det = 1.0 / det
            inv = inverse[:, s]
            np.multiply(c11, inv_det, out=inv[0])
            np.multiply(c12, inv_det, out=inv[1])
            np.multiply(c13, inv_det, out=inv[2])
            np.multiply(a11 * a33 - a13 * a13, inv_det, out=inv[3])
            np.multiply(a12 * a13 - a11 * a23, inv_det, out=inv[4])
            np.multiply(a11 * a22 - a12 * a12, inv_det, out=inv[5])
            # W_j U_j^-1 W_j^T = K_j K_j^T with K_j = W_j L_j, U_j^-1 = L_j L_j^T (Cholesky):
            # the row of K_j for cable i's parameter a is wf_ija z_ij^T, z_ij = L_j^T g_ij.
            l11 = np.sqrt(inv[0])
            l21 = inv[1] / l11
            l31 = inv[2] / l11
            l22 = np.sqrt(np.maximum(inv[3] - l21 * l21, 0.0))
            l32 = (inv[4] - l31 * l21) / l22
            l33 = np.sqrt(np.maximum(inv[5] - l31 * l31 - l32 * l32, 0.0))
            gx, gy, gz = self.g[:, :, s]
            z = np.empty((3, m, s.stop - s.start))
            np.multiply(l11, gx, out=z[0])
            z[0] += l21 * gy
            z[0] += l31 * gz
            np.multiply(l22, gy, out=z[1])
            z[1] += l32 * gz
            np.multiply(l33, gz, out=z[2])
            rows = self.wf[:, :, s].reshape(4 * m, -1)[sel]  # (G, chunk)
            k = rows[None] * z[:, cable]  # (3, G, chunk)
            for t in range(3):
                elimination += k[t] @ k[t].T
        s_matrix = V - elimination  # symmetric to rounding; the Cholesky reads its lower half
        try:
            chol = np.linalg.cholesky(s_matrix)
        except np.linalg.LinAlgError as exc:
            raise CalibrationError(
                "the reduced geometry system is singular: the poses do not identify the "
                "geometry (too few or too close together, or a wrong gauge)"
            ) from exc
        self._factor = (inverse, chol, s_matrix)
        self._factor_damping = key

    def _scatter(self, xg: NDArray[np.float64]) -> NDArray[np.float64]:
        """Free geometry parameters (G,) into the per-cable layout (m, 1, 4), zeros elsewhere."""
        full = np.zeros(4 * self.n_cables)
        full[self.selection] = xg
        return full.reshape(self.n_cables, 1, 4)

    def _w_transpose(self, xg_local: NDArray[np.float64], s: slice) -> NDArray[np.float64]:
        """W_j^T xg for the poses of chunk s, (3, chunk): sum_i g_ij (wf_ij . xg_i)."""
        q = np.matmul(xg_local, self.wf[:, :, s])[:, 0, :]  # (m, chunk)
        gc = self.g[:, :, s]
        return np.stack([np.einsum("in,in->n", gc[k], q) for k in range(3)])

    def _w_times(self, vp: NDArray[np.float64], s: slice) -> NDArray[np.float64]:
        """sum over the poses j of chunk s of W_j vp_j, per-cable layout (m, 4), vp (3, chunk)."""
        gc = self.g[:, :, s]
        dots = gc[0] * vp[0]
        dots += gc[1] * vp[1]
        dots += gc[2] * vp[2]  # g_ij . vp_j, (m, chunk)
        return np.matmul(self.wf[:, :, s], dots[:, :, None])[:, :, 0]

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
        inverse, chol, _s = self._factor
        rp = np.asarray(rhs_poses, dtype=float).T  # (3, n)
        reduced = np.zeros((self.n_cables, 4))
        for s in self.chunks:
            reduced += self._w_times(_apply_symmetric(inverse[:, s], rp[:, s]), s)
        xg = _cholesky_solve(
            chol, np.asarray(rhs_geometry, dtype=float) - reduced.ravel()[self.selection]
        )
        local = self._scatter(xg)
        xp = np.empty((self.n_poses, 3))
        for s in self.chunks:
            xp[s] = _apply_symmetric(inverse[:, s], rp[:, s] - self._w_transpose(local, s)).T
        return xg, xp

    def matvec(self, v: NDArray[np.float64]) -> NDArray[np.float64]:
        """(H^T Q H) v for a stacked v = (geometry (G,), poses (3n,)), through the blocks."""
        G = self.n_geometry
        vg = np.asarray(v[:G], dtype=float)
        vp = np.asarray(v[G:], dtype=float).reshape(-1, 3).T
        local = self._scatter(vg)
        out = np.empty(G + 3 * self.n_poses)
        out_p = out[G:].reshape(-1, 3)
        coupled = np.zeros((self.n_cables, 4))
        for s in self.chunks:
            coupled += self._w_times(vp[:, s], s)
            out_p[s] = (_apply_symmetric(self.u[:, s], vp[:, s])
                        + self._w_transpose(local, s)).T
        out[:G] = self.V @ vg + coupled.ravel()[self.selection]
        return out

    def geometry_covariance(self) -> NDArray[np.float64]:
        """S^-1, the geometry block of (H^T Q H)^-1 (the covariance for unit noise), (G, G)."""
        self._factorise(0.0)
        return _cholesky_solve(self._factor[1], np.eye(self.n_geometry))

    def pose_variances(self, geometry_covariance: NDArray[np.float64]) -> NDArray[np.float64]:
        """Diagonal of the pose blocks of (H^T Q H)^-1, shape (n, 3) (unit noise).

        The pose block j of the inverse is U_j^-1 + Y_j^T S^-1 Y_j with Y_j = W_j U_j^-1, whose
        row for cable i's parameter a is wf_ija h_ij^T (h_ij = U_j^-1 g_ij).
        """
        self._factorise(0.0)
        inverse = self._factor[0]
        m, n = self.n_cables, self.n_poses
        sel = self.selection
        out = np.empty((n, 3))
        for s in self.chunks:
            h = _apply_symmetric(inverse[:, s], self.g[:, :, s])
            wfc = self.wf[:, :, s]
            for k, diag in enumerate((inverse[0, s], inverse[3, s], inverse[5, s])):
                y = (wfc * h[k][:, None, :]).reshape(4 * m, -1)[sel]  # (G, chunk)
                out[s, k] = diag + np.einsum("gn,gn->n", y, geometry_covariance @ y)
        return out


def _apply_symmetric(a, x: NDArray[np.float64]) -> NDArray[np.float64]:
    """a_j x_j for symmetric 3 x 3 blocks given by their six entries (each broadcastable against
    x[0]), and x of shape (3, ...); returns the shape of x."""
    a11, a12, a13, a22, a23, a33 = a
    out = np.empty((3, *np.broadcast_shapes(np.shape(x[0]), np.shape(a11))))
    np.multiply(a11, x[0], out=out[0])
    out[0] += a12 * x[1]
    out[0] += a13 * x[2]
    np.multiply(a12, x[0], out=out[1])
    out[1] += a22 * x[1]
    out[1] += a23 * x[2]
    np.multiply(a13, x[0], out=out[2])
    out[2] += a23 * x[1]
    out[2] += a33 * x[2]
    return out


def _cholesky_solve(factor: NDArray[np.float64], rhs: NDArray[np.float64]) -> NDArray[np.float64]:
    """x with L L^T x = rhs (G is at most a few hundred)."""
    return np.linalg.solve(factor.T, np.linalg.solve(factor, rhs))


def poses_forward_kinematics(
    effective_anchors: NDArray[np.float64],
    lengths: NDArray[np.float64],
    *,
    iterations: int = 10,
    tol: float = 1e-9,
    chunk: int = CHUNK,
) -> NDArray[np.float64]:
    """Forward kinematics of many poses at once, every pose as the compiled kernel does it.

    The exact linear solution of the differences of squared lengths, then Gauss-Newton on
    |p - b_i| - rho_i, the poses of a chunk in lockstep: a pose stops after the step at which
    :func:`~cablehaptics.kinematics._kernels.gauss_newton_fk` stops (step below ``tol``, or
    below 1 um with the lengths consistent to 0.1 mm), or on a singular step, keeping its
    iterate, as the kernel does.

    Args:
        effective_anchors: b_i = a_i - r_i in the base frame [m], shape (m, 3).
        lengths: Cable lengths rho_ij [m], shape (n, m).
        iterations: Gauss-Newton iteration limit.
        tol: Convergence threshold on the step length [m].
        chunk: Poses per chunk (see :data:`CHUNK`).

    Returns:
        Platform positions p_j in the base frame [m], shape (n, 3).
    """
    b = np.asarray(effective_anchors, dtype=float)
    lengths = np.asarray(lengths, dtype=float)
    n, m = lengths.shape
    a = 2.0 * (b[1:] - b[0])
    sq = np.einsum("ij,ij->i", b, b)
    pinv = np.linalg.pinv(a)  # (3, m - 1)
    bt = np.ascontiguousarray(b.T)[:, :, None]  # (3, m, 1)
    tol2 = tol * tol
    out = np.empty((n, 3))
    for s in _chunks(n, chunk):
        rho = np.ascontiguousarray(lengths[s].T)  # (m, chunk)
        r2 = rho * rho
        p = pinv @ ((sq[1:] - sq[0])[:, None] - (r2[1:] - r2[0]))  # (3, chunk)
        # The poses still iterating: their indices in the chunk, positions and lengths.
        index = np.arange(rho.shape[1])
        pa, ra = p, rho
        for _ in range(iterations):
            v = pa[:, None, :] - bt  # (3, m, active)
            ux, uy, uz = v
            dist = np.sqrt(ux * ux + uy * uy + uz * uz)
            singular = (dist == 0.0).any(axis=0)
            with np.errstate(divide="ignore", invalid="ignore"):
                v *= (1.0 / dist)[None]  # the unit vectors u_ij
            e = dist - ra
            a11, a12, a13 = (ux * ux).sum(axis=0), (ux * uy).sum(axis=0), (ux * uz).sum(axis=0)
            a22, a23, a33 = (uy * uy).sum(axis=0), (uy * uz).sum(axis=0), (uz * uz).sum(axis=0)
            g = (v * e[None]).sum(axis=1)  # (3, active)
            ee = (e * e).sum(axis=0)
            c11 = a22 * a33 - a23 * a23
            c12 = a13 * a23 - a12 * a33
            c13 = a12 * a23 - a13 * a22
            det = a11 * c11 + a12 * c12 + a13 * c13
            singular |= ~(det > FK_MIN_DET)
            with np.errstate(divide="ignore", invalid="ignore"):
                inv_det = 1.0 / det
                inverse = (c11 * inv_det, c12 * inv_det, c13 * inv_det,
                           (a11 * a33 - a13 * a13) * inv_det, (a12 * a13 - a11 * a23) * inv_det,
                           (a11 * a22 - a12 * a12) * inv_det)
                step = -_apply_symmetric(inverse, g)
            step2 = (step * step).sum(axis=0)
            done = (step2 <= tol2) | ((step2 <= FK_QUADRATIC_STEP2) & (ee <= FK_QUADRATIC_EE * m))
            if singular.any():  # a singular pose keeps its iterate, as in the kernel
                step[:, singular] = 0.0
            pa = pa + step
            p[:, index] = pa
            keep = ~(singular | done)
            if keep.all():
                continue
            if not keep.any():
                break
            index, pa, ra = index[keep], pa[:, keep], ra[:, keep]
        out[s] = p.T
    return out
