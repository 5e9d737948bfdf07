"""The optional numba JIT of the plant's kernels: a re-export of :mod:`cablehaptics._jit`.

That module also keeps the on-disk kernel cache of the whole package consistent across modules.
"""

from __future__ import annotations

from .._jit import HAVE_NUMBA, direct_entry, maybe_jit

__all__ = ["HAVE_NUMBA", "direct_entry", "maybe_jit"]
