"""The admittance model of Section IV-A: a virtual mass and damper driven by the force f.

The model is eqs. (15)-(16), f = M xdd + C xd with M = m_p 1. In free space C = c 1; in contact
each object adds c_w n n^T, eq. (26), so C = c 1 + S with S a sum of rank-1 terms.

Exact step (``method="exact"``). For f held constant over the step dt, eq. (19) integrates in
closed form. With A = C / m_p,

    v(t + dt) = v + Phi (f - C v) / m_p,   Phi = int_0^dt exp(-A s) ds = phi(A),

with the scalar function phi(a) = (1 - exp(-a dt)) / a (phi(0) = dt, so c = 0 is allowed). Since
C is symmetric, Phi acts on each eigenvector of C with phi of its eigenvalue over m_p:

- free space, C = c 1: Phi = phi(c / m_p) 1, so v(t + dt) = f/c + (v - f/c) exp(-c dt / m_p);
- one contact, C = c 1 + c_w n n^T: the eigenvalues are c (on the plane normal to n) and c + c_w
  (along n), so Phi = phi1 (1 - n n^T) + phi2 n n^T = phi1 1 + (phi2 - phi1) S / c_w, with
  phi1 = phi(c / m_p), phi2 = phi((c + c_w) / m_p) and c_w = trace(S): no normal needed;
- several contacts (S of rank 2 or 3), or any symmetric C: the 3x3 eigen-decomposition of C by
  cyclic Jacobi rotations on floats (:func:`symmetric_eigen`), then Phi = sum_k phi_k e_k e_k^T.

Semi-implicit Euler (``method="semi_implicit"``), for comparison: the damping is taken at the end
of the step, (m_p 1 + dt C) v(t + dt) = m_p v + dt f. It is unconditionally stable but only first
order accurate; its error for c dt / m_p = 0.008 (1 kHz, the paper scenes) is 0.4 % per step of
the velocity change.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from ..config import finite_number as _scalar
from ..config import vector3 as _vec3
from ..errors import ConfigurationError
from ._kernels import admittance_step, phi, symmetric_eigen_floats

__all__ = ["AdmittanceModel", "symmetric_eigen"]

_METHODS = ("exact", "semi_implicit")
#: Relative asymmetry |C - C^T| / |C| above which a damping matrix is rejected.
_SYMMETRY_RTOL = 1e-9


class AdmittanceModel:
    """The virtual mass-damper of eqs. (15)-(19), stepped with the force held over each step.

    Args:
        mass: Virtual mass m_p [kg], > 0.
        damping: Free-space damping c [N s/m], >= 0.
        method: ``"exact"`` (closed-form integration of eq. (19)) or ``"semi_implicit"``.
        velocity: Initial velocity, base frame [m/s], shape (3,).
        velocity_buffer: Where the model keeps its velocity (its state): a mutable buffer of 3
            floats (a float64 array or a list) shared with a compiled step that reads and
            advances the velocity in place (the controller's lean step passes a slot of its
            kernel buffer); ``velocity`` is written into it. ``None``: a list of its own.
            Either way it is :attr:`velocity_buffer`.

    Raises:
        ConfigurationError: If a parameter is out of range or the method is unknown.
    """

    def __init__(
        self,
        mass: float,
        damping: float,
        *,
        method: str = "exact",
        velocity: ArrayLike = (0.0, 0.0, 0.0),
        velocity_buffer: Any = None,
    ) -> None:
        self._mass = _scalar("mass", mass, "kg", positive=True)
        self._c = _scalar("damping", damping, "N s/m", positive=False)
        if method not in _METHODS:
            raise ConfigurationError("method", method, f"one of {list(_METHODS)}")
        self._method = method
        self._exact = method == "exact"
        if velocity_buffer is None:
            velocity_buffer = [0.0, 0.0, 0.0]
        elif len(velocity_buffer) != 3:
            raise ConfigurationError("velocity_buffer", velocity_buffer, "a buffer of 3 floats")
        self._v = velocity_buffer
        # the buffer's floats as a list (a list's copy, or an array's tolist)
        self._floats = getattr(velocity_buffer, "tolist", None) or velocity_buffer.copy
        self._v[:] = _vec3("velocity", velocity, "m/s")
        self._cached_dt = math.nan
        self._free_gain = 0.0
        self._phi_free = 0.0

    # ------------------------------------------------------------------ state
    @property
    def mass(self) -> float:
        """Virtual mass m_p [kg]."""
        return self._mass

    @property
    def damping(self) -> float:
        """Free-space damping c [N s/m]."""
        return self._c

    @property
    def method(self) -> str:
        """``"exact"`` or ``"semi_implicit"``."""
        return self._method

    @property
    def velocity(self) -> NDArray[np.float64]:
        """Current velocity xd of the virtual object, base frame [m/s], shape (3,)."""
        return np.array(self._floats())

    @property
    def velocity_floats(self) -> tuple[float, float, float]:
        """Current velocity, base frame [m/s], as floats.

        Settable with three floats, unchecked: a compiled step that advances the model itself
        hands the velocity back here (use :meth:`reset` for a checked set).
        """
        return tuple(self._floats())  # type: ignore[return-value]

    @velocity_floats.setter
    def velocity_floats(self, velocity: Sequence[float]) -> None:
        v = self._v
        v[0], v[1], v[2] = velocity  # exactly three (a slice assignment would resize a list)

    @property
    def velocity_buffer(self) -> Any:
        """The model's state itself: its velocity, base frame [m/s], in a buffer of 3 floats
        (a list, or the float64 array given as ``velocity_buffer`` to the constructor).
        A compiled step may read and write it in place; it stays the same object for the
        model's life."""
        return self._v

    def free_space_coefficients(self, dt: float) -> tuple[float, float]:
        """``(phi, phi / m_p)`` of the exact free-space step over dt [s]: with no contact,
        xd(t + dt) = xd(t) + phi / m_p (f - c xd(t)), phi = (1 - exp(-c dt / m_p)) m_p / c
        [s] (dt when c = 0); what a compiled step needs to advance the model itself."""
        if dt != self._cached_dt:
            self._cache(dt)
        return self._phi_free, self._free_gain

    def reset(self, velocity: ArrayLike = (0.0, 0.0, 0.0)) -> None:
        """Set the velocity, base frame [m/s], shape (3,)."""
        self._v[:] = _vec3("velocity", velocity, "m/s")

    # ------------------------------------------------------------------ stepping
    def step(
        self, force: ArrayLike, dt: float, damping: ArrayLike | None = None
    ) -> NDArray[np.float64]:
        """Advance by dt with the force held constant, eq. (19).

        Args:
            force: Resultant force f on the virtual object, base frame [N], shape (3,).
            dt: Time step [s], > 0.
            damping: The full damping matrix C for this step [N s/m], shape (3, 3), symmetric and
                positive semi-definite; ``None`` for the free-space c 1.

        Returns:
            The new velocity, base frame [m/s], shape (3,).

        Raises:
            ConfigurationError: If the force, dt or damping matrix is malformed.
        """
        fx, fy, fz = _vec3("force", force, "N")
        dt = _scalar("dt", dt, "s", positive=True)
        if damping is None:
            return np.array(self.step_floats(fx, fy, fz, dt))
        cm = _damping_matrix(damping)
        c = self._c
        s = (cm[0][0] - c, cm[0][1], cm[0][2], cm[1][1] - c, cm[1][2], cm[2][2] - c)
        return np.array(self.step_floats(fx, fy, fz, dt, *s, rank=3))

    def step_floats(
        self,
        fx: float,
        fy: float,
        fz: float,
        dt: float,
        sxx: float = 0.0,
        sxy: float = 0.0,
        sxz: float = 0.0,
        syy: float = 0.0,
        syz: float = 0.0,
        szz: float = 0.0,
        rank: int = 0,
    ) -> tuple[float, float, float]:
        """One step on plain floats: the per-step code path (no input checking).

        The damping matrix is C = c 1 + S, with S given by its six distinct entries (the contact
        terms sum_k c_w,k n_k n_k^T of eq. (26), as :meth:`Scene.contact_floats` returns them).

        Args:
            fx, fy, fz: Force f, base frame [N].
            dt: Time step [s].
            sxx, sxy, sxz, syy, syz, szz: The entries of S [N s/m].
            rank: 0 if S = 0 (free space), 1 if S = c_w n n^T with a unit n (one contact), any
                other value for a general symmetric S.

        Returns:
            The new velocity ``(vx, vy, vz)``, base frame [m/s].
        """
        if dt != self._cached_dt:
            self._cache(dt)
        vx0, vy0, vz0 = self._floats()
        vx, vy, vz = admittance_step(
            vx0, vy0, vz0, fx, fy, fz, self._mass, self._c, dt, sxx, sxy, sxz,
            syy, syz, szz, rank, self._exact, self._free_gain, self._phi_free,
        )
        self._v[:] = vx, vy, vz
        return vx, vy, vz

    def _cache(self, dt: float) -> None:
        self._cached_dt = dt
        self._phi_free = phi(self._c / self._mass, dt)
        self._free_gain = self._phi_free / self._mass


def symmetric_eigen(
    axx: float, axy: float, axz: float, ayy: float, ayz: float, azz: float
) -> tuple[tuple[float, float, float], tuple[tuple[float, float, float], ...]]:
    """Eigen-decomposition of a symmetric 3x3 matrix by cyclic Jacobi rotations, on floats.

    Robust for repeated eigenvalues (the usual case here: c 1 plus one or two rank-1 terms);
    converges quadratically, to machine precision in a few sweeps.

    Args:
        axx, axy, axz, ayy, ayz, azz: The six distinct entries of the matrix.

    Returns:
        ``(eigenvalues, eigenvectors)``: three eigenvalues (unsorted) and the three matching unit
        eigenvectors, each a 3-tuple, mutually orthogonal.
    """
    e = symmetric_eigen_floats(
        float(axx), float(axy), float(axz), float(ayy), float(ayz), float(azz)
    )
    return (e[0], e[1], e[2]), ((e[3], e[4], e[5]), (e[6], e[7], e[8]), (e[9], e[10], e[11]))




def _damping_matrix(value) -> list[list[float]]:
    expected = "a symmetric positive semi-definite 3x3 matrix [N s/m]"
    try:
        arr = np.asarray(value, dtype=float)
    except (TypeError, ValueError):
        raise ConfigurationError("damping", value, expected) from None
    if arr.shape != (3, 3) or not np.all(np.isfinite(arr)):
        raise ConfigurationError("damping", arr.tolist(), expected)
    size = float(np.abs(arr).max())
    if float(np.abs(arr - arr.T).max()) > _SYMMETRY_RTOL * size:
        raise ConfigurationError("damping", arr.tolist(), expected + " (it is not symmetric)")
    sym = 0.5 * (arr + arr.T)
    lam, _ = symmetric_eigen(sym[0, 0], sym[0, 1], sym[0, 2], sym[1, 1], sym[1, 2], sym[2, 2])
    if min(lam) < -_SYMMETRY_RTOL * size:
        raise ConfigurationError(
            "damping", arr.tolist(), expected + f" (it has the eigenvalue {min(lam):.3g})"
        )
    return sym.tolist()
