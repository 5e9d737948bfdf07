"""Calibration data files: MEASUREMENTS.csv and VISITS.csv, as loggers write them.

The canonical file is comma-separated with the header ``d_rho_1,...,d_rho_m`` (one column per
cable, 1-based like the paper) and values in metres:

- MEASUREMENTS.csv: one row per calibration pose j; the value in column i is Delta rho_ij, the
  encoder-measured change of cable i's length since the encoders were initialised.
- VISITS.csv: m rows; row k holds the same readings with the platform held at anchor k.

Files as data loggers write them are read too:

- **Columns by name**: ``columns=["enc_a", ...]`` picks the m cable columns (in cable order) by
  header name, or by 1-based position in a header-less file; other columns are then ignored.
  Without ``columns`` the cable columns are ``d_rho_1..d_rho_m`` if the header has them (in any
  order), or else every column that is not the time column, which must then be exactly m.
- **A time column** is recognised by its name (``t``, ``time``, ``timestamp``, ``seconds``, ...,
  with or without a unit such as ``time [s]`` or ``t_s``) or named with ``time_column`` (a
  name, or a 1-based position in a header-less file), and ignored: its cells are not read, so an
  ISO date is as good as a number.
- **A header-less file** (the first non-blank line is all numbers) has its columns by position.
- **A UTF-8 BOM** and **Windows line endings** are accepted; blank lines are skipped.
- **Units** (``units``): ``"m"`` (length changes), ``"counts"`` (encoder counts) or ``"rad"``
  (reel angles), the latter two converted through the device file: Delta rho_i =
  s_i * reading * L, with L = 2 pi radius / encoder_counts_per_turn [m per count] or L = radius
  [m per rad], and s_i the cable's ``reel.encoder_signs`` entry (+1 when the reading grows as the
  cable pays out).

Memory is bounded: the file is parsed in blocks of about ``block_bytes`` by numpy's C reader
(:func:`numpy.loadtxt` on the cable columns only), with no Python object per row, and a file of
more than ``max_rows`` data rows (default :data:`MAX_ROWS`) is refused with that limit after
reading at most ``max_rows + 1`` rows. A block that the fast reader rejects is re-read by an
exact cell-by-cell reader, which names the first bad cell.

Readers check everything and raise :class:`~cablehaptics.errors.ConfigurationError` naming the
file, the row (1-based, not counting the header or blank lines) and the column.
"""

from __future__ import annotations

import csv
import io
import math
import re
import warnings
from collections.abc import Sequence
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np
from numpy.typing import ArrayLike, NDArray

from ..errors import ConfigurationError

if TYPE_CHECKING:
    from ..device.spec import DeviceSpec

__all__ = [
    "MAX_ABS_LENGTH_CHANGE",
    "MAX_ROWS",
    "TIME_COLUMN_NAMES",
    "UNITS",
    "header",
    "read_measurements",
    "read_readings",
    "read_visits",
    "write_readings",
]

#: Units a reading may be given in.
UNITS: tuple[str, ...] = ("m", "counts", "rad")
#: Default limit on the number of data rows of a calibration file (a calibration needs tens to
#: thousands of poses; a million is far beyond what adds information).
MAX_ROWS = 1_000_000
#: Largest |Delta rho| accepted [m]: no cable of a haptic device pays out a kilometre.
MAX_ABS_LENGTH_CHANGE = 1000.0
#: Header names recognised as a time column (compared in lower case, unit suffix removed).
TIME_COLUMN_NAMES: frozenset[str] = frozenset(
    {"t", "time", "timestamp", "time_stamp", "stamp", "seconds", "sec", "secs", "elapsed",
     "datetime", "date", "clock", "ms", "us", "ns"}
)
_UNIT_SUFFIX = re.compile(r"\s*(\[[^\]]*\]|\([^)]*\))\s*$|_(s|ms|us|ns)$")
_BOM = b"\xef\xbb\xbf"


def header(n_cables: int) -> list[str]:
    """The column names ``d_rho_1 .. d_rho_m``."""
    return [f"d_rho_{i + 1}" for i in range(n_cables)]


def read_measurements(path: str | Path, n_cables: int, **options) -> NDArray[np.float64]:
    """Read MEASUREMENTS.csv: Delta rho_ij [m], shape (n, m).

    Args:
        path: The CSV file.
        n_cables: Number of cables m of the device.
        **options: As :func:`read_readings` (``columns``, ``time_column``, ``units``,
            ``device``, ``max_rows``).

    Raises:
        ConfigurationError: If the file is missing, not UTF-8 or empty, the columns cannot be
            chosen, a row has the wrong number of cells, a cell is not a finite number or is
            beyond :data:`MAX_ABS_LENGTH_CHANGE`, or there are more than ``max_rows`` rows.
    """
    return read_readings(path, n_cables, **options)


def read_visits(path: str | Path, n_cables: int, **options) -> NDArray[np.float64]:
    """Read VISITS.csv: readings at the anchors [m], shape (m, m), row k at anchor k.

    Raises:
        ConfigurationError: As :func:`read_measurements`, and if there are not exactly m rows.
    """
    values = read_readings(path, n_cables, **options)
    if values.shape != (n_cables, n_cables):
        raise ConfigurationError(
            "rows",
            values.shape[0],
            f"exactly m = {n_cables} rows (one per anchor, an m x m table)",
            source=str(path),
        )
    return values


def write_readings(path: str | Path, readings: ArrayLike) -> None:
    """Write readings [m], shape (rows, m), with the ``d_rho_i`` header (17 significant digits).

    The file is written atomically (a temporary file in the same directory, then renamed).
    """
    from ..files import atomic_write

    values = np.asarray(readings, dtype=float)
    if values.ndim != 2:
        raise ConfigurationError("readings", values.shape, "a 2-D array (rows, m) [m]")
    with atomic_write(path, "w", newline="") as fh:
        writer = csv.writer(fh)
        writer.writerow(header(values.shape[1]))
        for row in values:
            writer.writerow([repr(float(v)) for v in row])


def read_readings(
    path: str | Path,
    n_cables: int,
    *,
    columns: Sequence[str] | None = None,
    time_column: str | None = None,
    units: str = "m",
    device: DeviceSpec | None = None,
    max_rows: int = MAX_ROWS,
    block_bytes: int = 1 << 22,
) -> NDArray[np.float64]:
    """Read encoder readings from a CSV file as Delta rho [m], shape (rows, m).

    Args:
        path: The CSV file.
        n_cables: Number of cables m.
        columns: The m cable columns in cable order: header names, or 1-based positions (as
            strings or ints) in a header-less file. Default: see the module docstring.
        time_column: The time column's name (or 1-based position); default: recognised by name.
        units: ``"m"``, ``"counts"`` or ``"rad"``; the latter two need ``device``.
        device: The device whose reels convert counts or angles into lengths.
        max_rows: Largest number of data rows accepted.
        block_bytes: Size of the blocks the file is parsed in [bytes].

    Raises:
        ConfigurationError: Naming the file, the row, the column and the value.
    """
    source = str(path)
    if units not in UNITS:
        raise ConfigurationError("units", units, f"one of {list(UNITS)}", source=source)
    scale = _scale(units, n_cables, device, source)
    if isinstance(max_rows, bool) or not isinstance(max_rows, int) or max_rows < 1:
        raise ConfigurationError("max_rows", max_rows, "a positive integer")
    try:
        fh = Path(path).open("rb")
    except FileNotFoundError:
        raise ConfigurationError("file", source, "an existing CSV file") from None
    except OSError as exc:
        raise ConfigurationError(
            "file", source, f"a readable CSV file ({exc.strerror or exc})"
        ) from None
    with fh:
        reader = _BlockReader(fh, source, block_bytes)
        first = reader.first_line()
        if first is None:
            raise ConfigurationError(
                "header", "<empty file>", f"the header {','.join(header(n_cables))}",
                source=source,
            )
        names, line_no = first
        layout = _Layout.choose(names, n_cables, columns, time_column, source)
        values = _parse_blocks(reader, layout, max_rows, source, units, line_no)
    values *= scale
    _check_magnitude(values, layout, source, units)
    return values


# ---------------------------------------------------------------------------------- internals
class _BlockReader:
    """Decoded text of a binary file in blocks that end at a line break."""

    def __init__(self, fh, source: str, block_bytes: int) -> None:
        self.fh = fh
        self.source = source
        self.block_bytes = max(int(block_bytes), 64)
        self.pending = b""
        self.line = 0  # physical lines consumed so far
        self.eof = False

    def _raw_block(self) -> bytes | None:
        while not self.eof:
            try:
                data = self.fh.read(self.block_bytes)
            except OSError as exc:
                raise ConfigurationError(
                    "file", self.source, f"a readable CSV file ({exc.strerror or exc})"
                ) from None
            if not data:
                self.eof = True
                break
            buf = self.pending + data
            cut = buf.rfind(b"\n")
            if cut < 0:
                self.pending = buf
                continue
            self.pending = buf[cut + 1 :]
            return buf[: cut + 1]
        if self.pending:
            buf, self.pending = self.pending, b""
            return buf + b"\n"
        return None

    def _decode(self, raw: bytes) -> str:
        try:
            return raw.decode("utf-8")
        except UnicodeDecodeError as exc:
            line = self.line + raw.count(b"\n", 0, exc.start) + 1
            raise ConfigurationError(
                f"line {line}",
                raw[exc.start : exc.start + 4],
                "UTF-8 text (the file is in another encoding; save it as UTF-8)",
                source=self.source,
            ) from None

    def first_line(self) -> tuple[list[str], int] | None:
        """The first non-blank line split into cells, and its physical line number.

        Lines are looked at one by one, and the rest of the block goes back, undecoded, in front
        of the stream (decoding, splitting and re-encoding a whole block of a large file cost
        more than parsing its header).
        """
        while True:
            raw = self._raw_block()
            if raw is None:
                return None
            if self.line == 0 and raw.startswith(_BOM):
                raw = raw[len(_BOM) :]
            start = 0
            while start < len(raw):
                end = raw.index(b"\n", start)  # every block ends with a line break
                text = self._decode(raw[start:end])
                self.line += 1
                start = end + 1
                if text.strip().strip(","):
                    self.pending = raw[start:] + self.pending
                    try:
                        return next(csv.reader([text.rstrip("\r")])), self.line
                    except csv.Error:  # a bare carriage return or a NUL in the line
                        raise ConfigurationError(
                            f"line {self.line}", text[:80],
                            "a CSV line without a bare carriage return or NUL byte in it",
                            source=self.source,
                        ) from None

    def blocks(self):
        """Yield ``(first physical line number, text)`` of the remaining blocks."""
        while True:
            raw = self._raw_block()
            if raw is None:
                return
            start = self.line + 1
            text = self._decode(raw)
            self.line += raw.count(b"\n")
            yield start, text


class _Layout:
    """Which cells of a row are the cable columns."""

    def __init__(self, n_columns: int, usecols: list[int], names: list[str], has_header: bool):
        self.n_columns = n_columns
        self.usecols = usecols
        self.names = names  # the names used in messages, one per cable column
        self.has_header = has_header

    @classmethod
    def choose(cls, cells, n_cables, columns, time_column, source) -> _Layout:
        cells = [c.strip() for c in cells]
        has_header = not all(_is_number(c) for c in cells)
        width = len(cells)
        if columns is not None:
            wanted = [str(c).strip() for c in columns]
            if len(wanted) != n_cables:
                raise ConfigurationError(
                    "columns", ",".join(wanted),
                    f"{n_cables} column names, one per cable of this {n_cables}-cable device",
                    source=source,
                )
            use = [cls._find(w, cells, has_header, "columns", source) for w in wanted]
            if len(set(use)) != len(use):
                raise ConfigurationError(
                    "columns", ",".join(wanted), "distinct columns", source=source
                )
            return cls(width, use, cls._labels(cells, use, has_header), has_header)
        time_idx: int | None = None
        if time_column is not None:
            time_idx = cls._find(str(time_column).strip(), cells, has_header, "time_column",
                                 source)
        elif has_header:
            found = [i for i, c in enumerate(cells) if _is_time_name(c)]
            time_idx = found[0] if found else None
        canonical = header(n_cables)
        if has_header and all(name in cells for name in canonical):
            use = [cells.index(name) for name in canonical]
            others = [c for i, c in enumerate(cells) if i not in use and i != time_idx]
            if others:
                raise ConfigurationError(
                    "header", ",".join(cells),
                    f"the cable columns {','.join(canonical)} and at most a time column; got "
                    f"also {others} (name the time column with --time-column, or choose the cable "
                    "columns with --columns)",
                    source=source,
                )
            return cls(width, use, canonical, has_header)
        use = [i for i in range(width) if i != time_idx]
        if len(use) != n_cables:
            what = "header" if has_header else "columns"
            raise ConfigurationError(
                what, ",".join(cells),
                f"{n_cables} columns {','.join(canonical)} for this {n_cables}-cable device, "
                f"got {len(use)} (plus at most a time column; choose the cable columns with "
                "--columns and the time column with --time-column)",
                source=source,
            )
        if has_header:
            raise ConfigurationError(
                "header", ",".join(cells),
                f"the columns {','.join(canonical)} (plus at most a time column), or the cable "
                "columns named with --columns",
                source=source,
            )
        return cls(width, use, cls._labels(cells, use, has_header), has_header)

    @staticmethod
    def _find(wanted: str, cells: list[str], has_header: bool, field: str, source) -> int:
        if has_header:
            if wanted in cells:
                return cells.index(wanted)
            lowered = [c.lower() for c in cells]
            if wanted.lower() in lowered:
                return lowered.index(wanted.lower())
        if wanted.isdigit() and 1 <= int(wanted) <= len(cells):
            return int(wanted) - 1
        options = cells if has_header else f"positions 1..{len(cells)} (the file has no header)"
        raise ConfigurationError(field, wanted, f"a column of the file: {options}", source=source)

    @staticmethod
    def _labels(cells, use, has_header) -> list[str]:
        return [cells[i] if has_header else f"column {i + 1}" for i in use]


def _parse_blocks(reader, layout, max_rows, source, units, header_line) -> NDArray[np.float64]:
    parts: list[NDArray[np.float64]] = []
    total = 0
    if not layout.has_header:
        # The first line was data: put it back in front of the stream.
        reader.line = 0
        reader.pending = b""
        reader.fh.seek(0)
        reader.eof = False
    for start, text in reader.blocks():
        if not layout.has_header and start == 1 and text.startswith("\ufeff"):
            text = text[1:]
        block = _parse_block(text, layout, source, units, total, start)
        if block.shape[0]:
            total += block.shape[0]
            if total > max_rows:
                raise ConfigurationError(
                    "rows", f"more than {max_rows}",
                    f"at most {max_rows} data rows (the limit of max_rows / --max-rows; a "
                    "calibration needs far fewer poses: subsample the log)",
                    source=source,
                )
            parts.append(block)
    if not parts:
        return np.empty((0, len(layout.usecols)))
    return np.concatenate(parts) if len(parts) > 1 else parts[0]


def _parse_block(text, layout, source, units, rows_before, first_line) -> NDArray[np.float64]:
    try:
        with warnings.catch_warnings():
            # A block of blank lines (after the header, say) is no data, which is no error here;
            # numpy would print a UserWarning for it.
            warnings.simplefilter("ignore", UserWarning)
            values = np.loadtxt(
                io.StringIO(text), delimiter=",", usecols=layout.usecols, ndmin=2, dtype=float,
                comments=None, quotechar='"',
            )
    except ValueError:
        return _parse_exact(text, layout, source, units, rows_before)
    if values.shape[0] and '"' not in text:
        commas = text.count(",")
        if commas != values.shape[0] * (layout.n_columns - 1):
            return _parse_exact(text, layout, source, units, rows_before)
    elif values.shape[0]:
        return _parse_exact(text, layout, source, units, rows_before)
    bad = ~np.isfinite(values)
    if bad.any():
        j, i = np.argwhere(bad)[0]
        raise ConfigurationError(
            f"row {rows_before + j + 1}, column {layout.names[i]}", repr(float(values[j, i])),
            f"a finite number [{units}]", source=source,
        )
    return values


def _parse_exact(text, layout, source, units, rows_before) -> NDArray[np.float64]:
    """Cell by cell: the same result as the fast path, or the first bad cell named."""
    rows = []
    reader = csv.reader(io.StringIO(text))
    try:
        for row in reader:
            if any(c.strip() for c in row):
                rows.append(row)
    except csv.Error:  # a bare carriage return or a NUL inside a row, say
        bad = next((ln for ln in text.split("\n") if "\r" in ln.rstrip("\r") or "\0" in ln), "")
        raise ConfigurationError(
            f"row {rows_before + len(rows) + 1}", bad[:80],
            "a CSV row of numbers without a bare carriage return or NUL byte in it",
            source=source,
        ) from None
    out = np.empty((len(rows), len(layout.usecols)))
    for j, row in enumerate(rows):
        if len(row) != layout.n_columns:
            raise ConfigurationError(
                f"row {rows_before + j + 1}", ",".join(row)[:80],
                f"{layout.n_columns} cells (as the header), got {len(row)}"
                if layout.has_header else
                f"{layout.n_columns} cells (as the first row), got {len(row)}",
                source=source,
            )
        for i, col in enumerate(layout.usecols):
            cell = row[col]
            value = _float(cell)
            if value is None or not math.isfinite(value):
                raise ConfigurationError(
                    f"row {rows_before + j + 1}, column {layout.names[i]}", cell,
                    f"a finite number [{units}]", source=source,
                )
            out[j, i] = value
    return out


def _check_magnitude(values, layout, source, units) -> None:
    if not values.size:
        return
    big = np.abs(values) > MAX_ABS_LENGTH_CHANGE
    if big.any():
        j, i = np.argwhere(big)[0]
        hint = "" if units != "m" else " (are these counts? use --units counts)"
        raise ConfigurationError(
            f"row {j + 1}, column {layout.names[i]}", f"{values[j, i]:g} m",
            f"a length change within +-{MAX_ABS_LENGTH_CHANGE:g} m{hint}", source=source,
        )


def _scale(units, n_cables, device, source) -> NDArray[np.float64] | float:
    if units == "m":
        return 1.0
    if device is None:
        raise ConfigurationError(
            "units", units, "a device file (--device) whose reels convert "
            f"{units} into metres", source=source,
        )
    if device.n_cables != n_cables:
        raise ConfigurationError("device", device.n_cables, f"{n_cables} cables")
    per = (2.0 * math.pi * device.reel.radius / device.reel.encoder_counts_per_turn
           if units == "counts" else device.reel.radius)
    return per * np.asarray(device.encoder_signs, dtype=float)


def _is_time_name(name: str) -> bool:
    base = _UNIT_SUFFIX.sub("", name.strip().lower()).strip()
    return base in TIME_COLUMN_NAMES or name.strip().lower() in TIME_COLUMN_NAMES


def _is_number(cell: str) -> bool:
    return _float(cell) is not None


def _float(cell: str) -> float | None:
    text = cell.strip()
    if not text or "_" in text:
        return None
    try:
        return float(text)
    except ValueError:
        return None
