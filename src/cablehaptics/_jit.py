"""Optional numba JIT for the per-step kernels (one source of truth, jitted or not).

The kernels are written in a numba-compatible subset of Python: floats, ints and small float
arrays indexed element by element, no objects. With numba installed (the ``fast`` extra) they are
compiled with :func:`numba.njit`; without it the very same functions run as plain Python, on
lists of floats, which is correct but slower. Set the environment variable
``CABLEHAPTICS_NO_NUMBA=1`` to force the pure-Python path.

Used by the simulation's plant kernels and by the control step (environment contacts, the
admittance step, forward kinematics, the velocity law).

Compiled kernels are cached on disk (``cache=True``, in ``__pycache__`` next to the source): the
first call compiles (seconds), later processes load them (milliseconds). numba checks only the
time stamp of the file that defines a cached kernel, not of the files of the kernels it calls:
after editing, say, ``environment/_kernels.py``, the control step's cached kernel is stale until
``control/_kernels.py`` changes too or the ``__pycache__`` files are removed
(``tests/test_control_kernels.py`` compares the jitted with the pure-Python path and catches it).
"""

from __future__ import annotations

import os
from collections.abc import Callable, Iterable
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
