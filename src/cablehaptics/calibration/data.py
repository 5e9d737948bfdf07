"""Calibration data files: MEASUREMENTS.csv and VISITS.csv.

Both files are comma-separated with the header ``d_rho_1,...,d_rho_m`` (one column per cable,
1-based like the paper) and values in metres:

- MEASUREMENTS.csv: one row per calibration pose j; the value in column i is Delta rho_ij, the
  encoder-measured change of cable i's length since the encoders were initialised.
- VISITS.csv: m rows; row k holds the same readings with the platform held at anchor k.

Readers check everything and raise :class:`~cablehaptics.errors.ConfigurationError` naming the
file, the row (1-based, not counting the header or blank lines) and the column.
"""

from __future__ import annotations

import csv
import math
from pathlib import Path

import numpy as np
from numpy.typing import ArrayLike, NDArray

from ..errors import ConfigurationError

__all__ = ["header", "read_measurements", "read_visits", "write_readings"]


def header(n_cables: int) -> list[str]:
    """The column names ``d_rho_1 .. d_rho_m``."""
    return [f"d_rho_{i + 1}" for i in range(n_cables)]


def read_measurements(path: str | Path, n_cables: int) -> NDArray[np.float64]:
    """Read MEASUREMENTS.csv: Delta rho_ij [m], shape (n, m).

    Args:
        path: The CSV file.
        n_cables: Number of cables m of the device.

    Raises:
        ConfigurationError: If the file is missing or empty, the header is not
            ``d_rho_1..d_rho_m``, a row has the wrong number of cells, or a cell is not a finite
            number.
    """
    return _read(path, n_cables)


def read_visits(path: str | Path, n_cables: int) -> NDArray[np.float64]:
    """Read VISITS.csv: readings at the anchors [m], shape (m, m), row k at anchor k.

    Raises:
        ConfigurationError: As :func:`read_measurements`, and if there are not exactly m rows.
    """
    values = _read(path, n_cables)
    if values.shape != (n_cables, n_cables):
        raise ConfigurationError(
            "rows",
            values.shape[0],
            f"exactly m = {n_cables} rows (one per anchor, an m x m table)",
            source=str(path),
        )
    return values


def write_readings(path: str | Path, readings: ArrayLike) -> None:
    """Write readings [m], shape (rows, m), with the ``d_rho_i`` header (17 significant digits)."""
    values = np.asarray(readings, dtype=float)
    if values.ndim != 2:
        raise ConfigurationError("readings", values.shape, "a 2-D array (rows, m) [m]")
    with Path(path).open("w", newline="") as fh:
        writer = csv.writer(fh)
        writer.writerow(header(values.shape[1]))
        for row in values:
            writer.writerow([repr(float(v)) for v in row])


def _read(path: str | Path, n_cables: int) -> NDArray[np.float64]:
    p = Path(path)
    source = str(p)
    try:
        with p.open(newline="") as fh:
            rows = list(csv.reader(fh))
    except FileNotFoundError:
        raise ConfigurationError("file", source, "an existing CSV file") from None
    except (OSError, UnicodeDecodeError) as exc:
        raise ConfigurationError("file", source, f"a readable text CSV file ({exc})") from None
    rows = [row for row in rows if any(cell.strip() for cell in row)]
    if not rows:
        raise ConfigurationError(
            "header", "<empty file>", f"the header {','.join(header(n_cables))}", source=source
        )
    names = [cell.strip() for cell in rows[0]]
    expected = header(n_cables)
    if len(names) != n_cables:
        raise ConfigurationError(
            "header",
            ",".join(names),
            f"{n_cables} columns {','.join(expected)} for this {n_cables}-cable device, got "
            f"{len(names)}",
            source=source,
        )
    if names != expected:
        raise ConfigurationError("header", ",".join(names), ",".join(expected), source=source)
    out = np.empty((len(rows) - 1, n_cables))
    for j, row in enumerate(rows[1:]):
        if len(row) != n_cables:
            raise ConfigurationError(
                f"row {j + 1}",
                ",".join(row),
                f"{n_cables} cells (one per cable), got {len(row)}",
                source=source,
            )
        for i, cell in enumerate(row):
            try:
                value = float(cell)
            except ValueError:
                value = None
            if value is None or not math.isfinite(value):
                raise ConfigurationError(
                    f"row {j + 1}, column {expected[i]}",
                    cell,
                    "a finite number [m]",
                    source=source,
                )
            out[j, i] = value
    return out
