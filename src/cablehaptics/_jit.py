"""Optional numba JIT for the per-step kernels (one source of truth, jitted or not).

The kernels are written in a numba-compatible subset of Python: floats, ints and small float
arrays indexed element by element, no objects. With numba installed (the ``fast`` extra) they are
compiled with :func:`numba.njit`; without it the very same functions run as plain Python, on
lists of floats, which is correct but slower. Set the environment variable
``CABLEHAPTICS_NO_NUMBA=1`` to force the pure-Python path.

Used by the simulation's plant kernels and by the control step (environment contacts, the
admittance step, forward kinematics, the velocity law).

Compiled kernels are cached on disk (``cache=True``, in ``__pycache__`` next to the source): the
first call compiles (seconds), later processes load them (milliseconds). numba keys a cached
kernel on the file that defines it, not on the files of the kernels it calls (the control step's
kernel inlines the environment's contact kernels; the device's period kernel inlines the
encoder, sensor, hand and sub-step kernels), so an edit of a callee alone would leave a stale
caller running. At import this module therefore fingerprints the sources of every module of the
package that defines kernels (uses ``@maybe_jit``) and, when the fingerprint differs from the one
stored in ``cablehaptics/__pycache__/kernels.sha256``, removes every cached kernel of the package
first: after any edit each kernel recompiles once, and none ever runs stale. The parity tests
(``tests/test_control_kernels.py``, the simulation's) compare the jitted with the pure-Python path.
"""

from __future__ import annotations

import hashlib
import os
from collections.abc import Callable, Iterable
from pathlib import Path
from typing import Any, TypeVar

__all__ = ["HAVE_NUMBA", "float_buffer", "maybe_jit"]

F = TypeVar("F", bound=Callable[..., Any])

try:  # pragma: no cover - depends on the environment
    if os.environ.get("CABLEHAPTICS_NO_NUMBA"):
        raise ImportError("disabled by CABLEHAPTICS_NO_NUMBA")
    import numba as _numba

    HAVE_NUMBA = True
except ImportError:  # pragma: no cover - depends on the environment
    _numba = None
    HAVE_NUMBA = False


_STAMP = "kernels.sha256"


def _fingerprint(package: Path) -> str:
    digest = hashlib.sha256()
    for path in sorted(package.rglob("*.py")):
        source = path.read_bytes()
        if b"@maybe_jit" in source:
            digest.update(str(path.relative_to(package)).encode())
            digest.update(source)
    return digest.hexdigest()


def _invalidate_stale_kernels(package: Path) -> None:
    """Remove the package's cached kernels if any kernel source changed since they were made."""
    try:
        current = _fingerprint(package)
        stamp = package / "__pycache__" / _STAMP
        if stamp.is_file() and stamp.read_text().strip() == current:
            return
        for cache in package.rglob("__pycache__"):
            for pattern in ("*.nbi", "*.nbc"):
                for path in cache.glob(pattern):
                    path.unlink(missing_ok=True)
        stamp.parent.mkdir(exist_ok=True)
        stamp.write_text(current + "\n")
    except OSError:  # pragma: no cover - a read-only install: its sources do not change
        return


if HAVE_NUMBA:  # pragma: no branch
    _invalidate_stale_kernels(Path(__file__).resolve().parent)


def maybe_jit(func: F) -> F:
    """Compile ``func`` with ``numba.njit(cache=True)`` when numba is available."""
    if _numba is None:
        return func
    return _numba.njit(cache=True, fastmath=False)(func)  # type: ignore[return-value]


def float_buffer(values: Iterable[float]) -> Any:
    """A mutable float buffer for the kernels: a float64 array under numba, else a list.

    Plain Python indexes lists several times faster than numpy arrays, so the pure-Python path
    of the kernels runs on lists.
    """
    data = [float(v) for v in values]
    if _numba is None:
        return data
    import numpy as np

    return np.array(data, dtype=np.float64)
