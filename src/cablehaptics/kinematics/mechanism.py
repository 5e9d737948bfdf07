"""The cable mechanism: geometry, cable lengths, the Jacobian and forward kinematics (Section II).

Frames and conventions (stated once, used everywhere in cablehaptics):

- The **base frame** is fixed to the frame of the device, with origin O. In the paper's device it is
  the frame of Table I (a_2 at the origin, a_1 on +y); z points up, so virtual gravity is along -z.
- ``anchors`` a_i are the points where cable i leaves its reel, in the base frame [m].
- ``attachments`` r_i are the points where cable i meets the platform, relative to the platform
  reference point P (the handle), in the platform frame [m]. The platform's orientation is taken as
  constant and equal to the base frame's (the paper's assumption), so r_i is also a base-frame
  offset.
- The platform position p is the base-frame position of P [m].
- Cable i's length is rho_i = |p + r_i - a_i| (eq. 1). The cable-side unit vector
  u_i = (p + r_i - a_i) / rho_i points from the anchor to the platform; the Jacobian's rows are
  u_i^T (eq. 4), so rho_dot = J p_dot (eq. 3).
- A cable with tension t_i >= 0 (positive when it pulls) applies the force -t_i u_i to the platform,
  so the cables together apply W t with the structure matrix W = -J^T.

Forward kinematics depends only on the *effective anchors* b_i = a_i - r_i, since
rho_i = |p - b_i|. It is a small nonlinear least-squares problem solved by Gauss-Newton on floats
(faster than numpy for 3 unknowns) in the kernel :mod:`cablehaptics.kinematics._kernels`, the one
implementation shared with the control step (jitted with numba when installed), started from the
exact linear solution of the differences of squared lengths when no guess is given.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from ..errors import ConfigurationError, KinematicsError

__all__ = ["ForwardKinematicsResult", "Mechanism"]

# The kernels of :mod:`._kernels`, and numba with them, are imported on the first call that runs
# one, not with this module: loading a device or summarising its workspace (numpy only) then
# never pays numba's start-up. :func:`_load_kernels` binds these names to the kernels (and the
# Mechanism's float buffers are made on first use, see ``Mechanism.__getattr__``), so after the
# first call the methods see the kernels themselves, with no indirection left.
_KERNELS = ("gauss_newton_fk", "pose_forward_kinematics", "pose_jacobian", "pose_lengths")
_CONSTANTS = ("FK_OK", "FK_SINGULAR", "POSE_ON_ANCHOR")
#: The per-instance float buffers of the kernels, made on first use.
_BUFFERS = ("_b_flat", "_pinv_flat", "_squares")
# Placeholders, rebound by _load_kernels before any use (every use follows a kernel call or a
# buffer's first use, which loads the kernels).
HAVE_NUMBA = False
FK_OK = FK_SINGULAR = POSE_ON_ANCHOR = -(2**31)
_NumbaTypingError: type[Exception] = TypeError
_loaded = False


def _load_kernels() -> None:
    """Import the kernels (numba too, when installed) and bind them in this module."""
    global _loaded
    if _loaded:
        return
    namespace = globals()
    from .. import _jit
    from . import _kernels

    have = _jit.HAVE_NUMBA
    if have:  # pragma: no branch - depends on the environment
        from numba.core.errors import TypingError

        namespace["_NumbaTypingError"] = TypingError
    else:  # pragma: no cover - depends on the environment
        namespace["_NumbaTypingError"] = TypeError
    namespace["float_buffer"] = _jit.float_buffer
    for name in _KERNELS + _CONSTANTS:
        namespace[name] = getattr(_kernels, name)
    namespace["HAVE_NUMBA"] = have
    _loaded = True


def _first_use(name: str) -> Any:
    def call(*args: Any) -> Any:
        _load_kernels()
        return globals()[name](*args)

    call.__name__ = call.__qualname__ = name
    call.__doc__ = f"Loads the kernels, then calls :func:`._kernels.{name}` (first call only)."
    return call


gauss_newton_fk = _first_use("gauss_newton_fk")
pose_forward_kinematics = _first_use("pose_forward_kinematics")
pose_jacobian = _first_use("pose_jacobian")
pose_lengths = _first_use("pose_lengths")
float_buffer = _first_use("float_buffer")

#: Relative tolerance on the tetrahedral volume below which effective anchors count as coplanar.
_COPLANAR_RTOL = 1e-6
#: Smallest distance [m] between two anchors (or two attachments) that counts as distinct.
_DUPLICATE_TOL = 1e-6
#: The dtype of the one-pose fast paths' inputs (anything else is converted and checked first).
_F64 = np.dtype(np.float64)
#: The (unused) guess passed to the kernel for a cold start, typed like a real one.
_NO_GUESS = np.zeros(3)
_NO_GUESS.setflags(write=False)


@dataclass(frozen=True)
class ForwardKinematicsResult:
    """Outcome of one forward-kinematics solve.

    Attributes:
        position: Least-squares platform position p in the base frame [m], shape (3,).
        residual: RMS of rho_i(p) - lengths_i over the cables [m]; zero for consistent lengths.
        residuals: Per-cable residual rho_i(p) - lengths_i [m], shape (m,).
        iterations: Gauss-Newton iterations taken.
    """

    position: NDArray[np.float64]
    residual: float
    residuals: NDArray[np.float64]
    iterations: int


class Mechanism:
    """Geometry and kinematics of a point-positioning cable mechanism with m >= 4 cables.

    Args:
        anchors: Anchor points a_i in the base frame [m], shape (m, 3).
        attachments: Attachment points r_i relative to P, in the platform frame [m], shape (m, 3).

    Raises:
        ConfigurationError: If the shapes are wrong, a value is not finite, two anchors or two
            attachments coincide, or the anchors a_i or the effective anchors a_i - r_i are
            coplanar, in which case no pose can be fully constrained by cables that only pull.
    """

    def __init__(self, anchors: ArrayLike, attachments: ArrayLike) -> None:
        a = _points("anchors", anchors)
        r = _points("attachments", attachments)
        if r.shape[0] != a.shape[0]:
            raise ConfigurationError(
                "attachments",
                f"{r.shape[0]} points",
                f"one attachment per anchor ({a.shape[0]} points)",
            )
        _check_distinct("anchors", a)
        # Coplanar anchors are rejected even if a platform of finite size lifts the effective
        # anchors off the plane: the workspace would be a sliver as thin as the platform, held
        # only thanks to the constant-orientation assumption, which fails there.
        _check_spatial("anchors", a)
        b = a - r
        # Attachments may coincide (a point platform has r_i = 0); only the effective anchors
        # a_i - r_i enter the model, and those must be distinct.
        _check_distinct("anchors - attachments", b)
        _check_spatial("anchors - attachments", b)
        self._anchors = a
        self._attachments = r
        self._effective = b
        self._effective.setflags(write=False)
        self._anchors.setflags(write=False)
        self._attachments.setflags(write=False)
        # Plain-float copies for the per-step code path.
        self._b_rows = [(float(bx), float(by), float(bz)) for bx, by, bz in b]
        self._center = tuple(float(v) for v in a.mean(axis=0))
        self._linear = _LinearInitialiser(b)
        self._m = a.shape[0]
        # The kernels' float buffers (_BUFFERS) are made on first use, by __getattr__.

    def __getattr__(self, name: str) -> Any:
        # Called only for attributes not found: the kernels' float buffers, made (and the
        # kernels imported) by the first kernel call, then ordinary attributes.
        if name not in _BUFFERS or "_linear" not in self.__dict__:
            raise AttributeError(f"{type(self).__name__!r} object has no attribute {name!r}")
        self._make_buffers()
        return self.__dict__[name]

    def _make_buffers(self) -> None:
        _load_kernels()
        # b_0, b_1, ... flat, for the forward-kinematics kernel; the one-pose public calls run
        # whole in a kernel (no small-array numpy calls): the linear initialiser's
        # pseudo-inverse and |b_i|^2 flat for it.
        self._b_flat = float_buffer(self._effective.ravel())
        self._pinv_flat = float_buffer(self._linear.pinv.ravel())
        self._squares = float_buffer(self._linear.squares)

    # ------------------------------------------------------------------ geometry
    @property
    def n_cables(self) -> int:
        """Number of cables m."""
        return self._anchors.shape[0]

    @property
    def anchors(self) -> NDArray[np.float64]:
        """Anchor points a_i in the base frame [m], shape (m, 3), read-only."""
        return self._anchors

    @property
    def attachments(self) -> NDArray[np.float64]:
        """Attachment points r_i in the platform frame [m], shape (m, 3), read-only."""
        return self._attachments

    @property
    def effective_anchors(self) -> NDArray[np.float64]:
        """Effective anchors b_i = a_i - r_i in the base frame [m], shape (m, 3), read-only."""
        return self._effective

    @property
    def center(self) -> NDArray[np.float64]:
        """Centroid of the anchors in the base frame [m], shape (3,)."""
        return np.array(self._center)

    def __repr__(self) -> str:
        return f"Mechanism(n_cables={self.n_cables})"

    # ------------------------------------------------------------------ eq. (1)
    def cable_lengths(self, position: ArrayLike) -> NDArray[np.float64]:
        """Cable lengths at one or many platform positions, eq. (1).

        Args:
            position: Platform position p in the base frame [m], shape (..., 3).

        Returns:
            Cable lengths rho [m], shape (..., m).
        """
        if type(position) is np.ndarray and position.shape == (3,) and position.dtype == _F64:
            # One pose: one kernel call, no numpy temporaries.
            out = np.empty(self._m)
            pose_lengths(self._b_flat, self._m, position, out)
            return out
        p = _positions(position)
        if p.shape == (3,):
            out = np.empty(self._m)
            pose_lengths(self._b_flat, self._m, p, out)
            return out
        # Coordinates as contiguous rows and one in-place pass per cable into a contiguous row of
        # an (m, N) buffer: no (N, m, 3) temporary and no strided access (~2x faster at 1e6
        # points than strided per-cable temporaries; bitwise the same result).
        q = np.ascontiguousarray(p.reshape(-1, 3).T)
        buf = np.empty((self.n_cables, q.shape[1]))
        d = np.empty(q.shape[1])
        for i, (bx, by, bz) in enumerate(self._b_rows):
            acc = buf[i]
            np.subtract(q[0], bx, out=d)
            np.multiply(d, d, out=acc)
            np.subtract(q[1], by, out=d)
            d *= d
            acc += d
            np.subtract(q[2], bz, out=d)
            d *= d
            acc += d
            np.sqrt(acc, out=acc)
        return np.ascontiguousarray(buf.T).reshape(*p.shape[:-1], self.n_cables)

    def cable_vectors(self, position: ArrayLike) -> NDArray[np.float64]:
        """Vectors from each anchor to its attachment, p + r_i - a_i [m], shape (..., m, 3)."""
        p = _positions(position)
        return p[..., None, :] - self._effective

    # ------------------------------------------------------------------ eq. (4)
    def jacobian(self, position: ArrayLike) -> NDArray[np.float64]:
        """The Jacobian J of eq. (4), with rho_dot = J p_dot.

        Args:
            position: Platform position p in the base frame [m], shape (3,) or (..., 3).

        Returns:
            J with rows (p + r_i - a_i)^T / rho_i, shape (m, 3) (or (..., m, 3) for batches).

        Raises:
            KinematicsError: If p lies on an effective anchor, where J is undefined.
        """
        if type(position) is np.ndarray and position.shape == (3,) and position.dtype == _F64:
            p = position
        else:
            p = _positions(position)
        if p.shape == (3,):
            # One pose: one kernel call, no numpy temporaries.
            out = np.empty((self._m, 3))
            if pose_jacobian(self._b_flat, self._m, p, out) != POSE_ON_ANCHOR:
                return out
            raise KinematicsError(
                "jacobian: platform position coincides with an effective anchor a_i - r_i; "
                "the cable direction is undefined there"
            )
        v = self.cable_vectors(p)
        rho = np.sqrt(np.einsum("...ij,...ij->...i", v, v))
        if np.any(rho == 0.0):
            raise KinematicsError(
                "jacobian: platform position coincides with an effective anchor a_i - r_i; "
                "the cable direction is undefined there"
            )
        return v / rho[..., None]

    def structure_matrix(self, position: ArrayLike) -> NDArray[np.float64]:
        """The structure matrix W = -J^T, shape (3, m): cable tensions t [N] give the force W t [N].

        Args:
            position: Platform position p in the base frame [m], shape (3,).
        """
        return -self.jacobian(position).T

    def condition_number(self, position: ArrayLike) -> NDArray[np.float64] | float:
        """2-norm condition number of J at p (dexterity: 1 is isotropic, large is near-singular).

        Args:
            position: Platform position p in the base frame [m], shape (3,) or (..., 3).
        """
        s = np.linalg.svd(self.jacobian(position), compute_uv=False)
        cond = s[..., 0] / s[..., -1]
        return float(cond) if np.ndim(cond) == 0 else cond

    # ------------------------------------------------------------------ forward kinematics
    def forward_kinematics(
        self,
        lengths: ArrayLike,
        guess: ArrayLike | None = None,
        *,
        tol: float = 1e-10,
        max_iterations: int = 50,
        max_residual: float = 1e-2,
    ) -> NDArray[np.float64]:
        """Platform position from cable lengths: the least-squares inverse of eq. (1).

        Args:
            lengths: Cable lengths rho [m], shape (m,).
            guess: Starting position in the base frame [m], shape (3,), for example the last pose
                (warm start). ``None`` starts from the exact linear solution of the differences of
                squared lengths, which converges from anywhere in the workspace.
            tol: Convergence threshold on the Gauss-Newton step [m].
            max_iterations: Gauss-Newton iterations before giving up.
            max_residual: Largest RMS length residual [m] accepted; a larger one means the lengths
                cannot belong to this mechanism and raises.

        Returns:
            Platform position p in the base frame [m], shape (3,).

        Raises:
            KinematicsError: If the lengths are malformed, the iteration does not converge, or the
                least-squares residual exceeds ``max_residual``; the message names the lengths and
                the residual.
        """
        return self._solve(lengths, guess, tol, max_iterations, max_residual)[0][:3]

    def solve_forward_kinematics(
        self,
        lengths: ArrayLike,
        guess: ArrayLike | None = None,
        *,
        tol: float = 1e-10,
        max_iterations: int = 50,
        max_residual: float = 1e-2,
        compiled: bool = True,
    ) -> ForwardKinematicsResult:
        """Like :meth:`forward_kinematics`, returning the residuals and iteration count too.

        ``compiled=False`` runs the same kernel as plain Python
        (:func:`cablehaptics._jit.plain_kernels`), without importing numba: for a one-off
        solve in a short command, where numba's start-up would cost far more than the solve.
        """
        if compiled:
            out, rms, iterations = self._solve(lengths, guess, tol, max_iterations, max_residual)
        else:
            out, rms, iterations = self._solve_plain(
                lengths, guess, tol, max_iterations, max_residual
            )
        return ForwardKinematicsResult(
            position=out[:3].copy(), residual=rms, residuals=out[3:], iterations=iterations
        )

    def _solve(
        self,
        lengths: ArrayLike,
        guess: ArrayLike | None,
        tol: float,
        max_iterations: int,
        max_residual: float,
    ) -> tuple[NDArray[np.float64], float, int]:
        """One kernel call: ``(out, rms, iterations)`` with p in ``out[:3]`` and the residuals
        in ``out[3:]``, or the documented :class:`KinematicsError`."""
        m = self._m
        if type(lengths) is np.ndarray and lengths.shape == (m,) and lengths.dtype == _F64:
            rho = lengths
        else:
            rho = _lengths(lengths, m)
        if guess is None:
            start = _NO_GUESS
        elif type(guess) is np.ndarray and guess.shape == (3,) and guess.dtype == _F64:
            start = guess
        else:
            start = _guess(guess)
        out = np.empty(3 + m)
        status, rms, iterations = pose_forward_kinematics(
            rho, self._b_flat, m, start, guess is None, self._pinv_flat, self._squares,
            tol, max_iterations, out,
        )
        if status != FK_OK or rms > max_residual:
            _fk_failure(rho, guess, status, FK_OK, rms, max_iterations, max_residual)
        return out, rms, iterations

    def _solve_plain(
        self,
        lengths: ArrayLike,
        guess: ArrayLike | None,
        tol: float,
        max_iterations: int,
        max_residual: float,
    ) -> tuple[NDArray[np.float64], float, int]:
        """:meth:`_solve` with the kernel run as plain Python (numba not imported)."""
        from .._jit import plain_kernels

        kernels = plain_kernels(f"{__package__}._kernels")
        m = self._m
        rho = _lengths(lengths, m)
        start = [0.0, 0.0, 0.0] if guess is None else _guess(guess).tolist()
        out = [0.0] * (3 + m)
        status, rms, iterations = kernels.pose_forward_kinematics(
            rho.tolist(), self._effective.ravel().tolist(), m, start, guess is None,
            self._linear.pinv.ravel().tolist(), self._linear.squares.tolist(), tol,
            max_iterations, out,
        )
        if status != kernels.FK_OK or rms > max_residual:
            _fk_failure(rho, guess, status, kernels.FK_OK, rms, max_iterations, max_residual)
        return np.array(out), rms, iterations

    def fk_floats(
        self,
        lengths: Sequence[float],
        x: float,
        y: float,
        z: float,
        tol: float = 1e-10,
        max_iterations: int = 50,
    ) -> tuple[float, float, float, float, int, bool]:
        """Gauss-Newton forward kinematics on plain floats: the per-step code path.

        No input checking is done here; callers in the control loop pass m finite lengths. The
        iteration is the kernel :func:`cablehaptics.kinematics._kernels.gauss_newton_fk` (jitted
        with numba when installed).

        Args:
            lengths: Cable lengths rho [m], m floats.
            x, y, z: Starting platform position in the base frame [m].
            tol: Convergence threshold on the step length [m].
            max_iterations: Iteration limit.

        Returns:
            ``(x, y, z, rms_residual, iterations, converged)`` with the position in the base frame
            [m] and the RMS length residual [m]: on an early exit that of the iterate one step
            before the answer; at the iteration limit (a nanometre step accepted) that at the
            answer; infinite if the iteration hit an effective anchor or a singular J^T J.
        """
        b = self._b_flat
        x, y, z, rms, iterations, status = _run_kernel(
            lengths, b, len(self._b_rows), x, y, z, tol, max_iterations, False, b, -1
        )
        return x, y, z, rms, iterations, status == FK_OK

    def fk_floats_jacobian(
        self,
        lengths: Sequence[float],
        x: float,
        y: float,
        z: float,
        tol: float = 1e-10,
        max_iterations: int = 50,
    ) -> tuple[float, float, float, float, int, bool, list, tuple]:
        """:meth:`fk_floats` that also returns the Jacobian it used: the control step's variant.

        The last Gauss-Newton iteration evaluates the unit vectors u_i and J^T J at the iterate
        p_k one step s before the answer p_k + s; they are returned rather than recomputed. Their
        error against J at the answer is of order |s| / rho_i (1e-5 for the warm-started control
        step's ~5 um steps), far below what the velocity law can resolve.

        Args:
            lengths: Cable lengths rho [m], m floats.
            x, y, z: Starting platform position in the base frame [m].
            tol: Convergence threshold on the step length [m].
            max_iterations: Iteration limit.

        Returns:
            ``(x, y, z, rms_residual, iterations, converged, units, inverse)``: the position in
            the base frame [m]; the RMS length residual [m] at the answer, linearised:
            |e + J s|^2 = |e|^2 + (J^T e) . s for the Gauss-Newton step s (exact to second order
            in s); the iteration count and convergence flag; ``units``, m tuples (u_x, u_y, u_z)
            (the rows of J, eq. 4, base frame); ``inverse``, the six distinct entries
            (xx, xy, xz, yy, yz, zz) of (J^T J)^-1. On failure ``units`` and ``inverse`` are
            those of the last iterate (``inverse`` is empty if J^T J was singular, and ``units``
            stops before the cable whose effective anchor the iterate hit).
        """
        m = len(self._b_rows)
        work = float_buffer([0.0] * (6 + 3 * m))
        x, y, z, rms, iterations, status = _run_kernel(
            lengths, self._b_flat, m, x, y, z, tol, max_iterations, True, work, 0
        )
        w = work.tolist() if HAVE_NUMBA else work
        n_units = m
        if status == FK_SINGULAR:
            # The units written before the iteration stopped: those before the first cable
            # whose effective anchor the iterate lies on (all m if J^T J was singular).
            for i, (bx, by, bz) in enumerate(self._b_rows):
                if x == bx and y == by and z == bz:
                    n_units = i
                    break
        units = [(w[k], w[k + 1], w[k + 2]) for k in range(6, 6 + 3 * n_units, 3)]
        inverse = () if status == FK_SINGULAR else tuple(w[:6])
        return x, y, z, rms, iterations, status == FK_OK, units, inverse

    def initial_position(self, lengths: ArrayLike) -> NDArray[np.float64]:
        """Linear least-squares position from differences of squared lengths [m], shape (3,).

        Exact for consistent lengths; the starting point of cold forward kinematics.
        """
        return np.array(self._linear(_lengths(lengths, self.n_cables)))

    def contains(self, position: ArrayLike) -> NDArray[np.bool_] | bool:
        """Whether p lies strictly inside the convex hull of the effective anchors.

        Inside that hull, and only there, cables that can only pull can hold the platform against
        any small force (the controllable workspace of a point mechanism).

        Args:
            position: Platform position in the base frame [m], shape (3,) or (..., 3).
        """
        return self._hull_contains(_positions(position))

    def _hull_contains(self, p: NDArray[np.float64]) -> NDArray[np.bool_] | bool:
        from scipy.spatial import Delaunay

        if not hasattr(self, "_delaunay"):
            self._delaunay = Delaunay(self._effective)
        inside = self._delaunay.find_simplex(p) >= 0
        return bool(inside) if np.ndim(inside) == 0 else inside


def _fk_failure(
    rho: NDArray[np.float64],
    guess: ArrayLike | None,
    status: int,
    ok: int,
    rms: float,
    max_iterations: int,
    max_residual: float,
) -> None:
    """Raise the :class:`KinematicsError` of a failed forward-kinematics solve."""
    if status < 0:  # a bad input: the checks say which, with the value
        _lengths(rho, len(rho))
        _guess(guess)
    if status != ok:
        raise KinematicsError(
            f"forward_kinematics did not converge in {max_iterations} iterations for "
            f"lengths {rho.tolist()!r} [m]; RMS residual {rms:.3e} m",
            lengths=rho,
            residual=rms,
        )
    raise KinematicsError(
        f"forward_kinematics: lengths {rho.tolist()!r} [m] are inconsistent with this "
        f"mechanism: RMS residual {rms:.3e} m exceeds max_residual = {max_residual:.3e} m",
        lengths=rho,
        residual=rms,
    )


def _run_kernel(
    lengths: Sequence[float],
    anchors: Any,
    m: int,
    x: float,
    y: float,
    z: float,
    tol: float,
    max_iterations: int,
    linearised: bool,
    work: Any,
    w0: int,
) -> tuple[float, float, float, float, int, int]:
    """Call :func:`gauss_newton_fk` with the effective anchors at offset 0 of ``anchors``.

    Under numba a list of lengths is passed as a tuple (unboxed several times faster than a
    list); a tuple that mixes ints and floats, which numba cannot index, as a float array.
    """
    if not HAVE_NUMBA:
        return gauss_newton_fk(
            lengths, anchors, 0, m, x, y, z, tol, max_iterations, linearised, work, w0
        )
    if not isinstance(lengths, np.ndarray):
        lengths = tuple(lengths)
    try:
        return gauss_newton_fk(
            lengths, anchors, 0, m, x, y, z, tol, max_iterations, linearised, work, w0
        )
    except _NumbaTypingError:
        return gauss_newton_fk(
            np.asarray(lengths, dtype=np.float64), anchors, 0, m, x, y, z, tol,
            max_iterations, linearised, work, w0,
        )


class _LinearInitialiser:
    """Exact solution of rho_i^2 - rho_0^2 = linear in p, in the least-squares sense.

    |p - b_i|^2 - |p - b_0|^2 = -2 (b_i - b_0) . p + |b_i|^2 - |b_0|^2, so
    2 (b_i - b_0) . p = |b_i|^2 - |b_0|^2 - (rho_i^2 - rho_0^2), for i = 1..m-1.
    """

    def __init__(self, b: NDArray[np.float64]) -> None:
        self._a = 2.0 * (b[1:] - b[0])
        self._sq = np.einsum("ij,ij->i", b, b)
        self._pinv = np.linalg.pinv(self._a)

    @property
    def pinv(self) -> NDArray[np.float64]:
        """Pseudo-inverse of the system's matrix 2 (b_i - b_0), shape (3, m - 1) [1/m]."""
        return self._pinv

    @property
    def squares(self) -> NDArray[np.float64]:
        """|b_i|^2 [m^2], shape (m,)."""
        return self._sq

    def __call__(self, rho: NDArray[np.float64]) -> tuple[float, float, float]:
        r2 = rho * rho
        rhs = self._sq[1:] - self._sq[0] - (r2[1:] - r2[0])
        p = self._pinv @ rhs
        return float(p[0]), float(p[1]), float(p[2])


def _points(field: str, value: ArrayLike) -> NDArray[np.float64]:
    if np.iscomplexobj(value):
        raise ConfigurationError(field, value, "an m x 3 array of real numbers [m], not complex")
    try:
        arr = np.array(value, dtype=float)
    except (TypeError, ValueError) as exc:
        raise ConfigurationError(field, value, "an m x 3 array of numbers [m]") from exc
    if arr.ndim != 2 or arr.shape[1] != 3:
        raise ConfigurationError(
            field, value, f"an m x 3 array of points [m], got shape {arr.shape}"
        )
    if arr.shape[0] < 4:
        raise ConfigurationError(
            field,
            value,
            f"at least 4 points (m >= 4 cables are needed to hold a point), got {arr.shape[0]}",
        )
    if not np.all(np.isfinite(arr)):
        raise ConfigurationError(field, value, "finite coordinates [m]")
    if np.max(np.abs(arr)) > 1e4:  # beyond any cable robot: a typo or a wrong unit
        raise ConfigurationError(field, value, "coordinates within +-1e4 m (the plausible range)")
    return arr


def _check_distinct(field: str, pts: NDArray[np.float64]) -> None:
    d = np.linalg.norm(pts[:, None, :] - pts[None, :, :], axis=-1)
    i, j = np.triu_indices(len(pts), k=1)
    close = d[i, j] < _DUPLICATE_TOL
    if np.any(close):
        k = int(np.argmax(close))
        raise ConfigurationError(
            f"{field}[{i[k]}], {field}[{j[k]}]",
            pts[i[k]].tolist(),
            "distinct points: these two coincide",
        )


def _check_spatial(field: str, b: NDArray[np.float64]) -> None:
    centred = b - b.mean(axis=0)
    s = np.linalg.svd(centred, compute_uv=False)
    scale = max(float(s[0]), 1e-300)
    if s[2] / scale < _COPLANAR_RTOL:
        raise ConfigurationError(
            field,
            b.tolist(),
            "points that span 3-D space: these are coplanar (or collinear), so cables that only "
            "pull cannot fully constrain the platform anywhere",
        )


def _positions(position: ArrayLike) -> NDArray[np.float64]:
    p = np.asarray(position, dtype=float)
    if p.ndim == 0 or p.shape[-1] != 3:
        raise ConfigurationError("position", p.shape, "an array of shape (..., 3) [m]")
    return p


def _guess(guess: ArrayLike) -> NDArray[np.float64]:
    g = np.asarray(guess, dtype=float)
    if g.shape != (3,) or not np.all(np.isfinite(g)):
        raise KinematicsError(
            f"forward_kinematics: guess = {g.tolist()!r}: expected 3 finite numbers [m]"
        )
    return g


def _lengths(lengths: ArrayLike, m: int) -> NDArray[np.float64]:
    try:
        rho = np.asarray(lengths, dtype=float)
    except (TypeError, ValueError) as exc:
        raise KinematicsError(
            f"forward_kinematics: lengths = {lengths!r}: expected {m} numbers [m]", lengths=lengths
        ) from exc
    if rho.shape != (m,):
        raise KinematicsError(
            f"forward_kinematics: lengths of shape {rho.shape}: expected shape ({m},) [m]",
            lengths=rho,
        )
    if not np.all(np.isfinite(rho)) or np.any(rho < 0.0):
        raise KinematicsError(
            f"forward_kinematics: lengths = {rho.tolist()!r}: expected finite, non-negative "
            "lengths [m]",
            lengths=rho,
        )
    return rho
