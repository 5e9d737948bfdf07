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

numba is imported on first need (the first :func:`maybe_jit`, :func:`float_buffer` or
``HAVE_NUMBA``), not with this module: a command that only loads a device or prints a summary
never pays numba's start-up (its import and its initialisation on the first kernel). For one-off
calls in such commands, :func:`plain_kernels` gives a kernel module's functions as plain Python
without importing numba at all (the same source, so the same arithmetic).
"""

from __future__ import annotations

import hashlib
import importlib.util
import os
import threading
from collections.abc import Callable, Iterable
from pathlib import Path
from types import ModuleType
from typing import Any, TypeVar

__all__ = [  # noqa: F822 (PEP 562)
    "HAVE_NUMBA", "direct_entry", "float_buffer", "maybe_jit", "plain_kernels",
]

F = TypeVar("F", bound=Callable[..., Any])

#: numba once imported (``None`` without it); valid once ``_LOADED`` is set.
_numba: Any = None
_LOADED = False
_LOCK = threading.RLock()
#: ``_PLAINING.module``: while :func:`plain_kernels` runs a module in this thread, its name (its
#: kernels stay plain; the same module imported by another thread meanwhile is compiled).
_PLAINING = threading.local()
_PLAIN: dict[str, ModuleType] = {}


def _load_numba() -> Any:
    """numba, imported (and the kernel cache checked) on the first call; ``None`` without it."""
    global _numba, _LOADED
    if _LOADED:
        return _numba
    with _LOCK:
        if not _LOADED:
            try:  # pragma: no cover - depends on the environment
                if os.environ.get("CABLEHAPTICS_NO_NUMBA"):
                    raise ImportError("disabled by CABLEHAPTICS_NO_NUMBA")
                import numba

                _invalidate_stale_kernels(Path(__file__).resolve().parent)
                _numba = numba
            except ImportError:  # pragma: no cover - depends on the environment
                _numba = None
            _LOADED = True
    return _numba


def __getattr__(name: str) -> Any:
    # ``HAVE_NUMBA`` (PEP 562): whether numba is there, found out (by importing it) when asked.
    if name == "HAVE_NUMBA":
        return _load_numba() is not None
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")


_STAMP = "kernels.sha256"


def _fingerprint(package: Path) -> str:
    digest = hashlib.sha256()
    for path in sorted(package.rglob("*.py")):
        source = path.read_bytes()
        if b"@maybe_jit" in source or path == package / "_jit.py":  # and how they compile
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


def maybe_jit(func: F) -> F:
    """Compile ``func`` with ``numba.njit(cache=True, error_model="numpy")`` when numba is
    available.

    ``error_model="numpy"``: a float division by zero gives IEEE inf or nan, as numpy does, and
    raises nothing. numba's default (``"python"``) guards every division with a test that raises
    ``ZeroDivisionError``; such a division can then neither be removed when its result is unused
    nor moved out of a loop, and the guards cost branches in every sub-step. Numerically the
    two models are the same floats; only a division by zero differs, and the kernels test their
    divisors (a zero span, a singular matrix) or their results' finiteness explicitly. No
    ``fastmath``: the kernels' floats are the plain IEEE operations in source order, the same
    in every caller, which the fused path's bit-for-bit contract needs.
    """
    plain = getattr(_PLAINING, "module", None)
    if plain is not None and getattr(func, "__module__", None) == plain:
        return func
    numba = _load_numba()
    if numba is None:
        return func
    return numba.njit(cache=True, fastmath=False, error_model="numpy")(func)  # type: ignore[return-value]


def direct_entry(kernel: Any, *examples: Any) -> Any:
    """``kernel``'s compiled entry point for arguments of exactly the types of ``examples``
    (numba's ``Dispatcher.compile``: loaded from the disk cache, or compiled, once): the same
    machine code without the dispatcher's work at every call (typing every argument, then
    looking the overload up, about 0.1-0.2 us), for a per-period caller that always passes its
    own preallocated arrays, of those types. ``kernel`` itself when it is plain Python."""
    compile_for = getattr(kernel, "compile", None)
    if compile_for is None:
        return kernel
    return compile_for(tuple(_numba.typeof(a) for a in examples))


def plain_kernels(module: str) -> ModuleType:
    """A kernel module's functions as plain Python, without importing numba.

    The module's source is run once more, as a separate module object (not in ``sys.modules``),
    with its own ``@maybe_jit`` kernels left undecorated; kernels it imports from other modules
    are not affected. For one-off calls, where loading the compiled kernels (and numba) costs far
    more than running them once in Python. The plain functions run on lists of floats (or
    arrays) and give the compiled kernels' results (the parity tests compare them).

    Args:
        module: The kernel module's full name, e.g. ``"cablehaptics.kinematics._kernels"``.
    """
    with _LOCK:
        cached = _PLAIN.get(module)
        if cached is not None:
            return cached
        spec = importlib.util.find_spec(module)
        if spec is None or spec.loader is None:
            raise ImportError(f"no module named {module!r}")
        twin = importlib.util.module_from_spec(spec)
        previous = getattr(_PLAINING, "module", None)
        _PLAINING.module = module
        try:
            spec.loader.exec_module(twin)
        finally:
            _PLAINING.module = previous
        _PLAIN[module] = twin
        return twin


def float_buffer(values: Iterable[float]) -> Any:
    """A mutable float buffer for the kernels: a float64 array under numba, else a list.

    Plain Python indexes lists several times faster than numpy arrays, so the pure-Python path
    of the kernels runs on lists.
    """
    data = [float(v) for v in values]
    if _load_numba() is None:
        return data
    import numpy as np

    return np.array(data, dtype=np.float64)
