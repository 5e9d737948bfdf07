"""Reading and validating TOML configuration (device specs, scenes, hand scripts).

:class:`Table` wraps one TOML table and hands out typed, validated values. Every failure raises
:class:`~cablehaptics.errors.ConfigurationError` naming the dotted field, the value and what was
expected, plus the file it came from. Unknown keys are rejected too, since a misspelt key that is
silently ignored is a silent default.
"""

from __future__ import annotations

import math
import tomllib
from collections.abc import Iterable, Mapping
from pathlib import Path
from typing import Any

from .errors import ConfigurationError

__all__ = ["MAX_TOML_BYTES", "Table", "finite_number", "in_range", "load_toml", "vector3"]

_MISSING = object()
#: Largest TOML configuration file read [bytes].
MAX_TOML_BYTES = 16 << 20


def load_toml(path: str | Path) -> dict[str, Any]:
    """Parse a TOML file.

    Raises:
        ConfigurationError: If the file is missing, unreadable (a directory, no permission) or is
            not valid TOML.
    """
    p = Path(path)
    try:
        with p.open("rb") as fh:
            raw = fh.read(MAX_TOML_BYTES + 1)
    except FileNotFoundError:
        raise ConfigurationError("file", str(p), "an existing TOML file") from None
    except OSError as exc:
        raise ConfigurationError(
            "file", str(p), f"a readable TOML file ({exc.strerror or exc})"
        ) from None
    if len(raw) > MAX_TOML_BYTES:
        raise ConfigurationError(
            "file", str(p), f"a TOML file of at most {MAX_TOML_BYTES} bytes", source=str(p)
        )
    if raw.startswith(b"\xef\xbb\xbf"):  # a UTF-8 byte-order mark, as some editors write
        raw = raw[3:]
    try:
        text = raw.decode("utf-8")
    except UnicodeDecodeError as exc:
        line = raw.count(b"\n", 0, exc.start) + 1
        raise ConfigurationError(
            f"line {line}", raw[exc.start : exc.start + 4],
            "UTF-8 text (TOML files are UTF-8; save the file as UTF-8)", source=str(p),
        ) from None
    try:
        return tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise ConfigurationError("file", str(p), f"valid TOML ({exc})", source=str(p)) from None
    except RecursionError:
        raise ConfigurationError(
            "file", str(p), "valid TOML (nesting too deep)", source=str(p)
        ) from None


class Table:
    """A validated view of one TOML table.

    Args:
        data: The table's key-value pairs.
        prefix: Dotted name of the table, prepended to field names in errors ("" for the root).
        source: The file the table came from, for error messages.
    """

    def __init__(self, data: Any, prefix: str = "", source: str | None = None) -> None:
        if not isinstance(data, Mapping):
            raise ConfigurationError(prefix or "<root>", data, "a table", source=source)
        self.data = data
        self.prefix = prefix
        self.source = source
        self._used: set[str] = set()

    def name(self, key: str) -> str:
        """Dotted name of ``key`` in this table."""
        return f"{self.prefix}.{key}" if self.prefix else key

    def error(self, key: str, value: Any, expected: str) -> ConfigurationError:
        """A :class:`ConfigurationError` for ``key`` of this table."""
        return ConfigurationError(self.name(key), value, expected, source=self.source)

    def has(self, key: str) -> bool:
        return key in self.data

    def raw(self, key: str, default: Any = _MISSING) -> Any:
        """The value of ``key`` as parsed, or ``default``; raises if missing without default."""
        self._used.add(key)
        if key in self.data:
            return self.data[key]
        if default is _MISSING:
            raise ConfigurationError(
                self.name(key), "<missing>", "this required field", source=self.source
            )
        return default

    def table(self, key: str, *, required: bool = False) -> Table:
        """The sub-table ``key`` (an empty one if absent and not required)."""
        value = self.raw(key, _MISSING if required else {})
        return Table(value, self.name(key), self.source)

    def tables(self, key: str) -> list[Table]:
        """An array of tables, ``[[key]]`` in TOML."""
        value = self.raw(key, [])
        if not isinstance(value, list):
            raise self.error(key, value, "an array of tables ([[...]])")
        return [Table(v, f"{self.name(key)}[{i}]", self.source) for i, v in enumerate(value)]

    def string(self, key: str, default: Any = _MISSING, *, choices: Iterable[str] | None = None):
        value = self.raw(key, default)
        if value is default and default is not _MISSING:
            return value
        if not isinstance(value, str):
            raise self.error(key, value, "a string")
        if choices is not None:
            options = list(choices)
            if value not in options:
                raise self.error(key, value, f"one of {options}")
        return value

    def number(
        self,
        key: str,
        default: Any = _MISSING,
        *,
        unit: str = "",
        minimum: float | None = None,
        maximum: float | None = None,
        exclusive_minimum: bool = False,
    ) -> float:
        """A finite real number, optionally bounded."""
        value = self.raw(key, default)
        if value is default and default is not _MISSING:
            return value
        return self._check_number(key, value, unit, minimum, maximum, exclusive_minimum)

    def integer(self, key: str, default: Any = _MISSING, *, minimum: int | None = None) -> int:
        value = self.raw(key, default)
        if value is default and default is not _MISSING:
            return value
        if isinstance(value, bool) or not isinstance(value, int):
            raise self.error(key, value, "an integer")
        if minimum is not None and value < minimum:
            raise self.error(key, value, f"an integer >= {minimum}")
        return value

    def vector(
        self,
        key: str,
        default: Any = _MISSING,
        *,
        length: int = 3,
        unit: str = "",
        limit: float | None = None,
    ):
        """A list of ``length`` finite numbers (each within +-``limit``), as a tuple of floats."""
        value = self.raw(key, default)
        if value is default and default is not _MISSING:
            return value
        what = f"{length} numbers{_unit(unit)}"
        if not isinstance(value, list) or len(value) != length:
            raise self.error(key, value, what)
        for item in value:
            if not _is_real(item) or not math.isfinite(item):
                raise self.error(key, value, f"{length} finite numbers{_unit(unit)}")
            if limit is not None and abs(item) > limit:
                raise self.error(
                    key, value, f"{length} numbers within +-{limit:g}{_unit(unit)} (the "
                    "plausible range)"
                )
        return tuple(float(v) for v in value)

    def matrix(
        self,
        key: str,
        default: Any = _MISSING,
        *,
        columns: int = 3,
        unit: str = "",
        limit: float | None = None,
        max_rows: int | None = None,
    ):
        """A list of rows of ``columns`` finite numbers (within +-``limit``), as float tuples."""
        value = self.raw(key, default)
        if value is default and default is not _MISSING:
            return value
        what = f"a list of [{', '.join(['x', 'y', 'z'][:columns]) if columns <= 3 else '...'}] rows"
        if not isinstance(value, list) or not value:
            raise self.error(key, value, what + _unit(unit))
        if max_rows is not None and len(value) > max_rows:
            raise self.error(key, f"<{len(value)} rows>", f"at most {max_rows} rows")
        rows = []
        for i, row in enumerate(value):
            if not isinstance(row, list) or len(row) != columns:
                raise ConfigurationError(
                    f"{self.name(key)}[{i}]", row, f"{columns} numbers{_unit(unit)}",
                    source=self.source,
                )
            for item in row:
                if not _is_real(item) or not math.isfinite(item):
                    raise ConfigurationError(
                        f"{self.name(key)}[{i}]", row, f"{columns} finite numbers{_unit(unit)}",
                        source=self.source,
                    )
                if limit is not None and abs(item) > limit:
                    raise ConfigurationError(
                        f"{self.name(key)}[{i}]", row,
                        f"{columns} numbers within +-{limit:g}{_unit(unit)} (the plausible "
                        "range)",
                        source=self.source,
                    )
            rows.append(tuple(float(v) for v in row))
        return rows

    def expect(self, *keys: str) -> None:
        """Declare optional fields of this table, so a misspelling's message lists them."""
        self._used.update(keys)

    def finish(self) -> None:
        """Reject keys that no reader asked for (misspelt or unsupported fields)."""
        unknown = [k for k in self.data if k not in self._used]
        if unknown:
            known = sorted(self._used)
            raise ConfigurationError(
                self.name(unknown[0]),
                self.data[unknown[0]],
                f"no such field here; known fields are {known}",
                source=self.source,
            )

    def _check_number(self, key, value, unit, minimum, maximum, exclusive_minimum) -> float:
        if not _is_real(value) or not math.isfinite(value):
            raise self.error(key, value, f"a finite number{_unit(unit)}")
        v = float(value)
        if minimum is not None:
            if exclusive_minimum and not v > minimum:
                raise self.error(key, value, f"a number > {minimum:g}{_unit(unit)}")
            if not exclusive_minimum and v < minimum:
                raise self.error(key, value, f"a number >= {minimum:g}{_unit(unit)}")
        if maximum is not None and v > maximum:
            raise self.error(key, value, f"a number <= {maximum:g}{_unit(unit)}")
        return v


def finite_number(field: str, value: Any, unit: str, *, positive: bool) -> float:
    """A finite real number that is positive (or, with ``positive=False``, non-negative).

    Raises:
        ConfigurationError: Naming ``field``, the value and what was expected.
    """
    import numpy as np

    ok = isinstance(value, int | float | np.floating | np.integer) and not isinstance(value, bool)
    if ok:
        v = float(value)
        ok = math.isfinite(v) and (v > 0.0 if positive else v >= 0.0)
    if not ok:
        what = "a positive" if positive else "a non-negative"
        raise ConfigurationError(field, value, f"{what} finite number [{unit}]")
    return v


def vector3(field: str, value: Any, unit: str) -> tuple[float, float, float]:
    """Three finite floats, or a ConfigurationError naming ``field``."""
    import numpy as np

    try:
        if np.iscomplexobj(value):
            raise TypeError
        arr = np.asarray(value, dtype=float)
    except (TypeError, ValueError):
        raise ConfigurationError(field, value, f"3 finite numbers [{unit}]") from None
    if arr.shape != (3,) or not np.all(np.isfinite(arr)):
        raise ConfigurationError(field, value, f"3 finite numbers [{unit}]")
    return float(arr[0]), float(arr[1]), float(arr[2])


def in_range(
    field: str, value: Any, low: float, high: float, unit: str = "", *,
    low_inclusive: bool = True, source: str | None = None,
) -> float:
    """A finite real number in the plausible range [low, high] (or (low, high]).

    Raises:
        ConfigurationError: Naming ``field``, the value and the range.
    """
    ok = _is_real(value) or _is_numpy_real(value)
    v = float(value) if ok else math.nan
    if not (ok and math.isfinite(v) and (v >= low if low_inclusive else v > low) and v <= high):
        sign = "positive " if low > 0 or not low_inclusive else "non-negative " if low == 0 else ""
        raise ConfigurationError(
            field, value,
            f"a {sign}number between {low:g} and {high:g}{_unit(unit)} (the plausible range)",
            source=source,
        )
    return v


def _is_numpy_real(value: Any) -> bool:
    import numpy as np

    return isinstance(value, np.floating | np.integer) and not isinstance(value, np.bool_)


def _is_real(value: Any) -> bool:
    return isinstance(value, int | float) and not isinstance(value, bool)


def _unit(unit: str) -> str:
    return f" [{unit}]" if unit else ""
