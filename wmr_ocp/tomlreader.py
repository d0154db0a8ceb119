"""Strict reading of TOML tables into typed values.

Every configuration file of wmr_ocp (models, scenarios, solvers, studies) is read through
:class:`Table`. It records which keys were asked for, so that :meth:`Table.finish` can
reject the keys nobody asked for: a misspelt key is an error, never silently ignored.
Every error names the file, the dotted key and what is allowed.
"""

from __future__ import annotations

import math
import tomllib
from collections.abc import Sequence
from pathlib import Path
from typing import Any

from .errors import ConfigError

REQUIRED = object()
"""Default meaning 'this key must be present'."""
_MISSING = REQUIRED


def read_toml(path: str | Path) -> dict[str, Any]:
    """Read a TOML file, turning a missing file or a syntax error into a ConfigError."""
    p = Path(path)
    if not p.is_file():
        raise ConfigError(p, "", "file not found")
    try:
        with p.open("rb") as fh:
            return tomllib.load(fh)
    except tomllib.TOMLDecodeError as exc:
        raise ConfigError(p, "", f"not valid TOML: {exc}") from None


class Table:
    """A view on one TOML table that hands out validated values.

    Parameters
    ----------
    data
        The table as parsed by :mod:`tomllib`.
    file
        The file the table came from, for error messages.
    prefix
        The dotted path of this table inside the file ("" for the top level).
    """

    def __init__(self, data: dict[str, Any], file: str | Path, prefix: str = "") -> None:
        if not isinstance(data, dict):
            raise ConfigError(file, prefix, f"must be a table, got {type(data).__name__}")
        self.data = data
        self.file = Path(file)
        self.prefix = prefix
        self._asked: set[str] = set()

    # -- helpers -----------------------------------------------------------------------
    def key(self, name: str) -> str:
        """The dotted path of ``name`` inside the file."""
        return f"{self.prefix}.{name}" if self.prefix else name

    def error(self, name: str, message: str) -> ConfigError:
        """A ConfigError about key ``name`` of this table."""
        return ConfigError(self.file, self.key(name), message)

    def has(self, name: str) -> bool:
        """Whether the table holds ``name`` (marks it as known)."""
        self._asked.add(name)
        return name in self.data

    def _raw(self, name: str, default: Any) -> Any:
        self._asked.add(name)
        if name in self.data:
            return self.data[name]
        if default is _MISSING:
            raise self.error(name, "missing (required)")
        return default

    # -- scalar values -------------------------------------------------------------------
    def number(
        self,
        name: str,
        default: Any = _MISSING,
        *,
        gt: float | None = None,
        ge: float | None = None,
        lt: float | None = None,
        le: float | None = None,
    ) -> float:
        """A finite real number, optionally bounded."""
        value = self._raw(name, default)
        if isinstance(value, bool) or not isinstance(value, int | float):
            raise self.error(name, f"must be a number, got {value!r}")
        value = float(value)
        self._check_bounds(name, value, gt, ge, lt, le)
        return value

    def integer(
        self,
        name: str,
        default: Any = _MISSING,
        *,
        ge: int | None = None,
        le: int | None = None,
    ) -> int:
        """An integer, optionally bounded."""
        value = self._raw(name, default)
        if isinstance(value, bool) or not isinstance(value, int):
            raise self.error(name, f"must be an integer, got {value!r}")
        self._check_bounds(name, value, None, ge, None, le)
        return int(value)

    def boolean(self, name: str, default: Any = _MISSING) -> bool:
        """A true/false value."""
        value = self._raw(name, default)
        if not isinstance(value, bool):
            raise self.error(name, f"must be true or false, got {value!r}")
        return value

    def string(
        self, name: str, default: Any = _MISSING, *, choices: Sequence[str] | None = None
    ) -> str:
        """A string, optionally one of ``choices``."""
        value = self._raw(name, default)
        if not isinstance(value, str):
            raise self.error(name, f"must be a string, got {value!r}")
        if choices is not None and value not in choices:
            raise self.error(name, f"is {value!r}; allowed: {', '.join(map(repr, choices))}")
        return value

    def numbers(
        self,
        name: str,
        default: Any = _MISSING,
        *,
        length: int | None = None,
        ge: float | None = None,
        gt: float | None = None,
    ) -> tuple[float, ...]:
        """A list of finite numbers, optionally of a fixed length."""
        value = self._raw(name, default)
        if not isinstance(value, list | tuple):
            raise self.error(name, f"must be a list of numbers, got {value!r}")
        if length is not None and len(value) != length:
            raise self.error(name, f"must have {length} entries, got {len(value)}")
        out = []
        for i, v in enumerate(value):
            if isinstance(v, bool) or not isinstance(v, int | float) or not math.isfinite(v):
                raise self.error(f"{name}[{i}]", f"must be a finite number, got {v!r}")
            if ge is not None and v < ge:
                raise self.error(f"{name}[{i}]", f"must be >= {ge}, got {v!r}")
            if gt is not None and v <= gt:
                raise self.error(f"{name}[{i}]", f"must be > {gt}, got {v!r}")
            out.append(float(v))
        return tuple(out)

    def integers(
        self, name: str, default: Any = _MISSING, *, ge: int | None = None
    ) -> tuple[int, ...]:
        """A non-empty list of integers, each optionally ``>= ge``."""
        value = self._raw(name, default)
        if not isinstance(value, list | tuple) or not value:
            raise self.error(name, f"must be a non-empty list of integers, got {value!r}")
        for i, v in enumerate(value):
            if isinstance(v, bool) or not isinstance(v, int):
                raise self.error(f"{name}[{i}]", f"must be an integer, got {v!r}")
            if ge is not None and v < ge:
                raise self.error(f"{name}[{i}]", f"must be >= {ge}, got {v!r}")
        return tuple(int(v) for v in value)

    def booleans(self, name: str, default: Any = _MISSING) -> tuple[bool, ...]:
        """A non-empty list of true/false values."""
        value = self._raw(name, default)
        if not isinstance(value, list | tuple) or not value:
            raise self.error(name, f"must be a non-empty list of true/false, got {value!r}")
        if not all(isinstance(v, bool) for v in value):
            raise self.error(name, f"must hold only true or false, got {value!r}")
        return tuple(value)

    def strings(
        self, name: str, default: Any = _MISSING, *, choices: Sequence[str] | None = None
    ) -> tuple[str, ...]:
        """A list of strings, each optionally one of ``choices``."""
        value = self._raw(name, default)
        if not isinstance(value, list | tuple) or not all(isinstance(v, str) for v in value):
            raise self.error(name, f"must be a list of strings, got {value!r}")
        if choices is not None:
            bad = [v for v in value if v not in choices]
            if bad:
                raise self.error(name, f"has {bad[0]!r}; allowed: {', '.join(map(repr, choices))}")
        return tuple(value)

    # -- sub-tables --------------------------------------------------------------------
    def table(self, name: str, *, required: bool = True) -> Table:
        """A sub-table; an empty one when it is absent and not required."""
        value = self._raw(name, _MISSING if required else {})
        if not isinstance(value, dict):
            raise self.error(name, "must be a table")
        return Table(value, self.file, self.key(name))

    def tables(self, name: str) -> list[Table]:
        """An array of tables (``[[name]]``); empty when absent."""
        value = self._raw(name, [])
        if not isinstance(value, list) or not all(isinstance(v, dict) for v in value):
            raise self.error(name, "must be an array of tables ([[...]])")
        return [Table(v, self.file, f"{self.key(name)}[{i}]") for i, v in enumerate(value)]

    def finish(self) -> None:
        """Reject keys that were never asked for (misspellings, stale options)."""
        unknown = sorted(set(self.data) - self._asked)
        if unknown:
            allowed = ", ".join(sorted(self._asked)) or "(none)"
            raise self.error(unknown[0], f"unknown key; allowed here: {allowed}")

    def _check_bounds(self, name, value, gt, ge, lt, le) -> None:
        if isinstance(value, float) and not math.isfinite(value):
            raise self.error(name, f"must be finite, got {value!r}")
        if gt is not None and not value > gt:
            raise self.error(name, f"must be > {gt}, got {value!r}")
        if ge is not None and not value >= ge:
            raise self.error(name, f"must be >= {ge}, got {value!r}")
        if lt is not None and not value < lt:
            raise self.error(name, f"must be < {lt}, got {value!r}")
        if le is not None and not value <= le:
            raise self.error(name, f"must be <= {le}, got {value!r}")
