"""The refinement problem of Section III: residuals and the sparse analytic Jacobian H.

Unknowns (eq. 12): the anchors a_i [m] (base frame), the initial lengths rho_i0 [m] and every
calibration pose p_j [m] (base frame), minus the six anchor components that the :class:`Gauge`
prescribes. The parameter vector is laid out as in eq. (12) with the prescribed components left out:
``x = [free components of a_1 .. a_m, rho_10 .. rho_m0, p_1 .. p_n]``.

Residuals, one per cable i and pose j, stacked pose by pose (eqs. 10-11):

- ``"length"`` (the default): e_ij = |p_j - a_i + r_i| - (Delta rho_ij + rho_i0) [m], the
  maximum-likelihood residual for independent Gaussian noise on the measured lengths;
- ``"squared"``: u_ij = |p_j - a_i + r_i|^2 - (Delta rho_ij + rho_i0)^2 [m^2], eq. (9) of the paper,
  which weights cable i's length error by about 2 rho_ij.

Both residuals have the same sparsity: row (j, i) depends only on a_i, rho_i0 and p_j (eq. 14), so
H has at most 7 non-zeros per row. Writing v_ij = p_j - a_i + r_i, the non-zero derivatives are

- length: de/dp_j = v/|v|, de/da_i = -v/|v|, de/drho_i0 = -1;
- squared (eq. 14): du/dp_j = 2 v, du/da_i = -2 v, du/drho_i0 = -2 (Delta rho_ij + rho_i0).
"""

from __future__ import annotations

from typing import TYPE_CHECKING, Literal

import numpy as np
from numpy.typing import ArrayLike, NDArray

from ..errors import CalibrationError, ConfigurationError
from ._numba_switch import lazy_switch
from .gauge import Gauge

if TYPE_CHECKING:
    import scipy.sparse as sp

__all__ = ["RESIDUALS", "CalibrationProblem", "minimum_poses"]


# HAVE_NUMBA, found out when first asked (importing this module does not import numba)
__getattr__, _have_numba = lazy_switch(globals())

Residual = Literal["length", "squared"]
#: The residuals offered, the maximum-likelihood one first (the default).
RESIDUALS: tuple[str, ...] = ("length", "squared")


def minimum_poses(n_cables: int) -> int:
    """Least number of calibration poses for which the problem is not under-determined, eq. (7).

    n m >= 4 m + 3 n - 6, i.e. n >= (4 m - 6) / (m - 3): 10 poses for m = 4.

    Args:
        n_cables: Number of cables m (at least 4).
    """
    if n_cables < 4:
        raise ConfigurationError("n_cables", n_cables, "at least 4 cables")
    return -(-(4 * n_cables - 6) // (n_cables - 3))


class CalibrationProblem:
    """Residuals and Jacobian of the self-calibration least-squares problem, eqs. (6)-(14).

    Args:
        measurements: Encoder-measured length changes Delta rho_ij [m], shape (n, m): row j is
            pose j, column i is cable i.
        attachments: Attachment points r_i in the platform frame [m], shape (m, 3).
        fixed_anchors: Anchor values from which the six prescribed components are taken [m],
            base frame, shape (m, 3) (only the gauge's components are read).
        gauge: The prescribed components.
        residual: ``"length"`` (maximum likelihood, default) or ``"squared"`` (eq. 9).

    Raises:
        CalibrationError: If there are fewer poses than eq. (7) requires.
        ConfigurationError: If the shapes or the residual name are wrong.
    """

    def __init__(
        self,
        measurements: ArrayLike,
        attachments: ArrayLike,
        fixed_anchors: ArrayLike,
        *,
        gauge: Gauge | None = None,
        residual: Residual = "length",
    ) -> None:
        r = np.array(attachments, dtype=float)
        if r.ndim != 2 or r.shape[1] != 3:
            raise ConfigurationError("attachments", r.shape, "shape (m, 3) [m]")
        m = r.shape[0]
        d = np.array(measurements, dtype=float)
        if d.ndim != 2 or d.shape[1] != m:
            raise ConfigurationError(
                "measurements", d.shape, f"shape (n, {m}): one column per cable [m]"
            )
        if not np.all(np.isfinite(d)):
            raise ConfigurationError("measurements", "non-finite values", "finite lengths [m]")
        if residual not in RESIDUALS:
            raise ConfigurationError("residual", residual, f"one of {list(RESIDUALS)}")
        n_min = minimum_poses(m)
        if d.shape[0] < n_min:
            raise CalibrationError(
                f"calibration needs at least {n_min} poses for m = {m} cables (eq. 7: "
                f"n >= (4m - 6)/(m - 3)), got n = {d.shape[0]}"
            )
        fixed = np.array(fixed_anchors, dtype=float)
        if fixed.shape != (m, 3) or not np.all(np.isfinite(fixed)):
            raise ConfigurationError("anchors", fixed.shape, f"shape ({m}, 3), finite [m]")
        self.gauge = gauge if gauge is not None else Gauge()
        self.measurements = d
        self.attachments = r
        self.residual: Residual = residual
        self.n_cables = m
        self.n_poses = d.shape[0]
        self.free_anchor_mask = self.gauge.free_mask(m)
        self.fixed_anchors = np.where(self.free_anchor_mask, 0.0, fixed)
        self.n_geometry = int(self.free_anchor_mask.sum()) + m
        self.n_parameters = self.n_geometry + 3 * self.n_poses
        self._structure: tuple | None = None  # the sparsity of H, built when first needed

    # ------------------------------------------------------------------ layout
    def pack(
        self, anchors: ArrayLike, initial_lengths: ArrayLike, positions: ArrayLike
    ) -> NDArray[np.float64]:
        """The parameter vector x of eq. (12) without the prescribed components."""
        a = np.asarray(anchors, dtype=float)
        return np.concatenate(
            [
                a[self.free_anchor_mask],
                np.asarray(initial_lengths, dtype=float).ravel(),
                np.asarray(positions, dtype=float).ravel(),
            ]
        )

    def unpack(
        self, x: NDArray[np.float64]
    ) -> tuple[NDArray[np.float64], NDArray[np.float64], NDArray[np.float64]]:
        """``(anchors (m, 3), initial_lengths (m,), positions (n, 3))`` from x [m]."""
        k = self.n_geometry - self.n_cables
        anchors = self.fixed_anchors.copy()
        anchors[self.free_anchor_mask] = x[:k]
        rho0 = x[k : self.n_geometry]
        positions = x[self.n_geometry :].reshape(self.n_poses, 3)
        return anchors, rho0, positions

    def geometry_vector(self, anchors: ArrayLike, initial_lengths: ArrayLike) -> NDArray:
        """The free geometry parameters (first ``n_geometry`` entries of x)."""
        a = np.asarray(anchors, dtype=float)
        return np.concatenate([a[self.free_anchor_mask], np.asarray(initial_lengths).ravel()])

    # ------------------------------------------------------------------ residuals, eqs. (6)-(9)
    def terms(
        self, x: NDArray[np.float64]
    ) -> tuple[NDArray[np.float64], NDArray[np.float64], NDArray[np.float64]]:
        """Residuals and their per-row derivatives.

        Returns:
            ``(e, g, c)``: the residuals e_ij, shape (n, m); g_ij = de_ij/dp_j = -de_ij/da_i,
            shape (n, m, 3); c_ij = de_ij/drho_i0, shape (n, m).
        """
        anchors, rho0, positions = self.unpack(x)
        b = anchors - self.attachments
        if _have_numba():  # one compiled pass, no (n, m, 3) temporaries
            from ._schur_kernels import residual_terms

            n, m = self.measurements.shape
            e = np.empty((n, m))
            g = np.empty((n, m, 3))
            c = np.empty((n, m))
            residual_terms(b, np.ascontiguousarray(rho0), np.ascontiguousarray(positions),
                           self.measurements, self.residual == "squared", e, g, c)
            return e, g, c
        v = positions[:, None, :] - b[None, :, :]
        measured = self.measurements + rho0
        if self.residual == "length":
            dist = np.sqrt((v * v).sum(axis=2))
            e = dist - measured
            with np.errstate(divide="ignore", invalid="ignore"):
                g = v / dist[..., None]
            g = np.nan_to_num(g, nan=0.0, posinf=0.0, neginf=0.0)
            c = np.full_like(e, -1.0)
        else:
            e = (v * v).sum(axis=2) - measured * measured  # eq. (9)
            g = 2.0 * v  # eq. (14)
            c = -2.0 * measured  # eq. (14)
        return e, g, c

    def residuals(self, x: NDArray[np.float64]) -> NDArray[np.float64]:
        """Stacked residuals u = [u_1^T ... u_n^T]^T of eqs. (10)-(11), shape (n m,)."""
        anchors, rho0, positions = self.unpack(x)
        b = anchors - self.attachments
        v = positions[:, None, :] - b[None, :, :]
        sq = np.einsum("nmk,nmk->nm", v, v)
        measured = self.measurements + rho0
        if self.residual == "length":
            return (np.sqrt(sq) - measured).ravel()
        return (sq - measured * measured).ravel()

    def length_residuals(self, x: NDArray[np.float64]) -> NDArray[np.float64]:
        """Length residuals |p_j - a_i + r_i| - (Delta rho_ij + rho_i0) [m], shape (n, m)."""
        anchors, rho0, positions = self.unpack(x)
        b = anchors - self.attachments
        v = positions[:, None, :] - b[None, :, :]
        return np.sqrt(np.einsum("nmk,nmk->nm", v, v)) - (self.measurements + rho0)

    # ------------------------------------------------------------------ eqs. (13)-(14)
    def jacobian(self, x: NDArray[np.float64]) -> sp.csr_matrix:
        """The analytic sparse Jacobian H = du/dx of eqs. (13)-(14), shape (n m, n_parameters)."""
        _e, g, c = self.terms(x)
        return self.jacobian_from_terms(g, c)

    def jacobian_from_terms(self, g: NDArray[np.float64], c: NDArray[np.float64]) -> sp.csr_matrix:
        """H assembled from the per-row derivatives of :meth:`terms`."""
        import scipy.sparse as sp  # imported here: only the TRF method and diagnostics need H

        entry_mask, indices, indptr = self._sparsity()
        full = np.concatenate([-g, c[..., None], g], axis=2)  # (n, m, 7): a_i, rho_i0, p_j
        data = full[:, entry_mask].ravel()
        return sp.csr_matrix(
            (data, indices, indptr), shape=(self.n_poses * self.n_cables, self.n_parameters)
        )

    def dense_jacobian_from_terms(
        self, g: NDArray[np.float64], c: NDArray[np.float64]
    ) -> NDArray[np.float64]:
        """:meth:`jacobian_from_terms` as a dense array (the same entries, no scipy.sparse)."""
        entry_mask, indices, indptr = self._sparsity()
        full = np.concatenate([-g, c[..., None], g], axis=2)
        rows = self.n_poses * self.n_cables
        h = np.zeros((rows, self.n_parameters))
        h[np.repeat(np.arange(rows), np.diff(indptr)), indices] = full[:, entry_mask].ravel()
        return h

    def jacobian_sparsity(self) -> sp.csr_matrix:
        """The 0/1 sparsity pattern of H, for finite-difference Jacobians (``jac_sparsity``)."""
        import scipy.sparse as sp

        _entry_mask, indices, indptr = self._sparsity()
        ones = np.ones(indices.shape)
        return sp.csr_matrix(
            (ones, indices, indptr),
            shape=(self.n_poses * self.n_cables, self.n_parameters),
        )

    def _sparsity(self) -> tuple:
        """``(entry_mask (m, 7), indices, indptr)`` of H in CSR form, made on first use (the
        pose-eliminated solver never needs them)."""
        if self._structure is None:
            self._structure = self._build_structure()
        return self._structure

    def _build_structure(self) -> tuple:
        m, n = self.n_cables, self.n_poses
        k = int(self.free_anchor_mask.sum())
        col_a = -np.ones((m, 3), dtype=np.int64)
        col_a[self.free_anchor_mask] = np.arange(k)
        # Row (j, i) holds, in column order: the free components of a_i, rho_i0, then p_j.
        entry_mask = np.concatenate(
            [self.free_anchor_mask, np.ones((m, 4), dtype=bool)], axis=1
        )  # (m, 7)
        per_row = entry_mask.sum(axis=1)
        first_pose, is_pose = [], []
        for i in range(m):
            cols = np.concatenate(
                [col_a[i][self.free_anchor_mask[i]], [k + i], self.n_geometry + np.arange(3)]
            )
            first_pose.append(cols)
            is_pose.append(np.arange(len(cols)) >= len(cols) - 3)
        one = np.concatenate(first_pose)
        shift = 3 * np.concatenate(is_pose).astype(np.int64)
        indices = (one[None, :] + shift[None, :] * np.arange(n)[:, None]).ravel()
        indptr = np.concatenate([[0], np.cumsum(np.tile(per_row, n))])
        return entry_mask, indices, indptr
