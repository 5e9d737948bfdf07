"""Optional numba JIT for the plant's sub-step kernels (one source of truth, jitted or not).

The kernels are written in a numba-compatible subset of Python: floats, ints and small float
arrays indexed element by element, no objects. With numba installed (the ``fast`` extra) they are
compiled with :func:`numba.njit`; without it the very same functions run as plain Python, on
lists of floats, which is correct but about a hundred times slower. Set the environment variable
``CABLEHAPTICS_NO_NUMBA=1`` to force the pure-Python path.
"""

from __future__ import annotations

import os
from collections.abc import Callable
from typing import Any, TypeVar

__all__ = ["HAVE_NUMBA", "maybe_jit"]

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
