"""The optional numba JIT of the plant's kernels: the shared helper of :mod:`cablehaptics._jit`,
with the simulation's on-disk kernel cache kept consistent across its modules.

numba keys a cached kernel on the source of the file that defines it, not on the files of the
kernels it calls: the device's period kernel (``lumped.lumped_period``) inlines kernels of
:mod:`._period`, :mod:`.encoder`, :mod:`.sensor`, :mod:`.hand`, :mod:`._substep`, :mod:`.cable`
and :mod:`.reel`, and would keep running their old code after an edit of one of those alone.
So at import this module fingerprints the sources of every module of the package that defines
kernels (uses ``@maybe_jit``), and when the
fingerprint differs from the one stored next to the cache (``__pycache__/kernels.sha256``) it
removes the package's cached kernels (``*.nbi``, ``*.nbc``) first: after any edit every kernel
recompiles once (a few seconds), and never runs stale.
"""

from __future__ import annotations

import hashlib
from pathlib import Path

from .._jit import HAVE_NUMBA, maybe_jit

__all__ = ["HAVE_NUMBA", "maybe_jit"]

_STAMP = "kernels.sha256"


def _fingerprint(package: Path) -> str:
    digest = hashlib.sha256()
    for path in sorted(package.glob("*.py")):
        source = path.read_bytes()
        if b"@maybe_jit" in source:
            digest.update(path.name.encode())
            digest.update(source)
    return digest.hexdigest()


def _invalidate_stale_kernels(package: Path) -> None:
    """Remove the package's cached kernels if any of its sources changed since they were made."""
    cache = package / "__pycache__"
    try:
        current = _fingerprint(package)
        stamp = cache / _STAMP
        if stamp.is_file() and stamp.read_text().strip() == current:
            return
        cache.mkdir(exist_ok=True)
        for pattern in ("*.nbi", "*.nbc"):
            for path in cache.glob(pattern):
                path.unlink(missing_ok=True)
        stamp.write_text(current + "\n")
    except OSError:  # pragma: no cover - a read-only install: its sources do not change
        return


if HAVE_NUMBA:  # pragma: no branch
    _invalidate_stale_kernels(Path(__file__).resolve().parent)
