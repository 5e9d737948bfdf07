"""Atomic file output: a file is either absent, its old content, or complete; never partial.

:func:`atomic_write` writes to a temporary file in the destination's directory, flushes and
fsyncs it, then renames it over the destination (``os.replace``, atomic on POSIX within one file
system) and fsyncs the directory. If anything fails (a full disk, an exception of the caller),
the temporary file is removed and the destination is left as it was. Operating-system failures
become :class:`~cablehaptics.errors.OutputError`, one line naming the file and the reason.
"""

from __future__ import annotations

import contextlib
import errno
import os
import tempfile
from collections.abc import Callable, Iterator
from pathlib import Path
from typing import IO, Any

from .errors import OutputError

__all__ = [
    "OUTPUT_KINDS",
    "atomic_save",
    "atomic_write",
    "atomic_write_bytes",
    "atomic_write_text",
    "claim_output_dir",
    "output_error",
    "output_kind",
]


def output_error(path: str | Path, exc: OSError) -> OutputError:
    """An :class:`OutputError` for ``exc`` raised while writing ``path``."""
    reason = exc.strerror or str(exc)
    if exc.errno == errno.ENOSPC:
        reason = "no space left on the device"
    elif exc.errno == errno.EDQUOT:
        reason = "disk quota exceeded"
    return OutputError(str(path), reason, errno_code=exc.errno)


@contextlib.contextmanager
def atomic_write(path: str | Path, mode: str = "w", **open_kwargs: Any) -> Iterator[IO]:
    """Open a temporary file that replaces ``path`` when the ``with`` block ends without error.

    Args:
        path: The destination.
        mode: ``"w"`` (text) or ``"wb"`` (binary).
        **open_kwargs: Passed to :func:`open` (``newline``, ``encoding``...); text defaults to
            UTF-8.

    Raises:
        OutputError: If the directory is missing or not writable, or the disk is full; the
            destination is then untouched and no temporary file is left.
    """
    if mode not in ("w", "wb"):
        raise ValueError(f"mode must be 'w' or 'wb', not {mode!r}")
    dest = Path(path)
    if mode == "w":
        open_kwargs.setdefault("encoding", "utf-8")
    try:
        fd, tmp = tempfile.mkstemp(prefix=f".{dest.name}.", suffix=".part", dir=dest.parent)
    except OSError as exc:
        raise output_error(dest, exc) from None
    try:
        with os.fdopen(fd, mode, **open_kwargs) as fh:
            yield fh
            fh.flush()
            os.fsync(fh.fileno())
        mask = os.umask(0)
        os.umask(mask)
        os.chmod(tmp, 0o666 & ~mask)
        os.replace(tmp, dest)
    except BaseException as exc:
        with contextlib.suppress(OSError):
            os.unlink(tmp)
        if isinstance(exc, OSError):
            raise output_error(dest, exc) from None
        raise
    _fsync_dir(dest.parent)


def atomic_write_text(path: str | Path, text: str) -> None:
    """Write ``text`` (UTF-8) to ``path`` atomically."""
    with atomic_write(path, "w") as fh:
        fh.write(text)


def atomic_write_bytes(path: str | Path, data: bytes) -> None:
    """Write ``data`` to ``path`` atomically."""
    with atomic_write(path, "wb") as fh:
        fh.write(data)


def atomic_save(path: str | Path, save: Callable[[IO], None], mode: str = "wb") -> None:
    """Call ``save(fh)`` on a temporary file that then replaces ``path`` (e.g. a figure)."""
    with atomic_write(path, mode) as fh:
        save(fh)


#: The kinds of output directory, and the file that marks each.
OUTPUT_KINDS: dict[str, str] = {
    "run": "header.json",
    "experiment": "metrics.json",
    "report": "report.html",
}


def output_kind(path: str | Path) -> str | None:
    """What a directory holds: ``"empty"``, one of :data:`OUTPUT_KINDS`, ``"other"``, or ``None``
    if it does not exist.

    A run log has ``header.json`` (or ``signals.f64``); a report has ``report.html`` or only
    sub-directories of experiment results; an experiment has ``metrics.json`` or only figures
    and JSON (one interrupted before its metrics). Anything else is ``"other"``.
    """
    p = Path(path)
    if not p.is_dir():
        return None
    entries = list(p.iterdir())
    names = {q.name for q in entries}
    if not names:
        return "empty"
    if names & {"header.json", "signals.f64"}:
        return "run"
    if "report.html" in names:
        return "report"
    if "metrics.json" in names:
        return "experiment"
    if all(q.is_dir() and output_kind(q) in ("experiment", "empty") for q in entries):
        return "report"
    if all(q.suffix in (".png", ".json", ".html", ".svg") or q.name == "figures"
           for q in entries):
        return "experiment"
    return "other"


def claim_output_dir(path: str | Path, kind: str, *, force: bool = False) -> Path:
    """Check that ``path`` may receive output of ``kind`` before anything is written there.

    A new or empty directory, or one holding output of the same kind, is accepted (a run
    directory holding a log is then refused by the log writer itself, which creates its files
    exclusively). A directory holding another kind of output, or other files, is refused unless
    ``force``. Nothing is created.

    Raises:
        ConfigurationError: If ``path`` is an existing file, or a directory of another kind
            without ``force``.
    """
    from .errors import ConfigurationError

    if kind not in OUTPUT_KINDS:
        raise ValueError(f"unknown output kind {kind!r}")
    p = Path(path)
    if p.exists() and not p.is_dir():
        raise ConfigurationError(
            "--out", str(p), f"a directory for the {kind} output (it names an existing file)"
        )
    found = output_kind(p)
    if found in (None, "empty", kind) or force:
        return p
    article = "an" if found == "experiment" else "a"
    what = "other files" if found == "other" else f"the output of {article} {found}"
    raise ConfigurationError(
        "--out", str(p),
        f"a new or empty directory, or one of a previous {kind} (it holds {what}; choose "
        "another --out, or pass --force to write there anyway)",
    )


def _fsync_dir(directory: Path) -> None:
    try:
        fd = os.open(directory, os.O_RDONLY)
    except OSError:
        return
    try:
        os.fsync(fd)
    except OSError:
        pass
    finally:
        os.close(fd)
