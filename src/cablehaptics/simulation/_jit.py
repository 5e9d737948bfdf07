"""The optional numba JIT of the plant's kernels: the shared helper of :mod:`cablehaptics._jit`."""

from .._jit import HAVE_NUMBA, maybe_jit

__all__ = ["HAVE_NUMBA", "maybe_jit"]
