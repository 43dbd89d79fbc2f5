"""Reading TOML files with errors that name the file, line and column (tomllib or tomli).

:func:`read_toml` parses a file; :class:`TomlTable` reads typed values out of one of its
tables with one-line :class:`ConfigError` messages that name the file and the dotted key
and say what was expected and what was found (the problem loader and the hardware
configuration share it).
"""

from __future__ import annotations

import math
import os
import re
import sys
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any, TypeVar

from vfopt.errors import ConfigError, UnknownNameError
from vfopt.names import suggestion

if sys.version_info >= (3, 11):
    import tomllib
else:  # pragma: no cover - Python 3.10
    import tomli as tomllib

_TOML_POSITION = re.compile(
    r"^(?P<what>.*) \(at (?:line (?P<line>\d+), column (?P<col>\d+)|end of document)\)$"
)


def read_toml(path: str | os.PathLike[str], what: str = "a TOML file") -> dict[str, Any]:
    """The parsed file, or a one-line ConfigError naming the file, the line and the column.

    ``path`` that is not a path (a dict of already parsed data, None) is a ConfigError too:
    every loader built on this one refuses it alike.
    """
    if not isinstance(path, str | os.PathLike):
        hint = " (for parsed data use the loader's *_from_dict)" if isinstance(path, Mapping) else ""
        raise ConfigError(f"expected the path of {what}, found {type(path).__name__}{hint}", source="<api>")
    source = str(path)
    path = Path(path)
    try:
        raw = path.read_bytes()
    except FileNotFoundError:
        raise ConfigError(f"expected {what}, found no such file", source=source) from None
    except IsADirectoryError:
        raise ConfigError(f"expected {what}, found a directory", source=source) from None
    except OSError as exc:
        raise ConfigError(f"expected {what}, found an unreadable file: {exc.strerror}", source=source) from None
    try:
        text = raw.decode("utf-8")
    except UnicodeDecodeError as exc:
        raise ConfigError(
            f"expected UTF-8 text (TOML), found an invalid byte at offset {exc.start}", source=source
        ) from None
    try:
        return tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        message = " ".join(str(exc).split())
        match = _TOML_POSITION.match(message)
        if match is None:
            where, what = "", message
        else:
            what = match["what"]
            if match["line"] is not None:
                line, col = int(match["line"]), int(match["col"])
            else:  # at end of document: the position after the last character
                line = text.count("\n") + 1
                col = len(text) - (text.rfind("\n") + 1) + 1
            where = f" at line {line}, column {col}"
        raise ConfigError(
            f"expected valid TOML, found a syntax error{where}: {what}", source=source
        ) from None


def describe_value(value: object) -> str:
    """How a found value reads in a message: its TOML type and value."""
    if isinstance(value, bool):
        return f"the boolean {str(value).lower()}"
    if isinstance(value, str):
        return f"the string {value!r}"
    if isinstance(value, Mapping):
        return "a table"
    if isinstance(value, (list, tuple)):
        return f"an array of {len(value)} item{'s' if len(value) != 1 else ''}"
    if isinstance(value, (int, float)):
        return repr(value)
    return f"{type(value).__name__} {value!s}"


_T = TypeVar("_T", bound="TomlTable")


@dataclass(frozen=True, slots=True)
class TomlTable:
    """One TOML table and where it is (file and dotted path), for typed reads and errors."""

    source: str
    path: str  # dotted path of the table, "" at the top level
    data: Mapping[str, Any]

    def dotted(self, name: str | None) -> str | None:
        if name is None:
            return self.path or None
        return f"{self.path}.{name}" if self.path else name

    def error(self, name: str | None, message: str) -> ConfigError:
        return ConfigError(message, source=self.source, key=self.dotted(name))

    def check_keys(self, allowed: Sequence[str]) -> None:
        for name in self.data:
            if name not in allowed:
                hint = suggestion(str(name), allowed)
                where = f"in [{self.path}]" if self.path else "at the top level"
                raise UnknownNameError(
                    f"expected one of {', '.join(allowed)} {where}, found unknown key {name!r}{hint}",
                    source=self.source,
                    key=self.dotted(str(name)),
                )

    def table(self: _T, name: str) -> _T | None:
        """The sub-table ``name`` (None when absent), of the same class as this one."""
        if name not in self.data:
            return None
        value = self.data[name]
        if not isinstance(value, Mapping):
            raise self.error(name, f"expected a table ([{self.dotted(name)}]), found {describe_value(value)}")
        return type(self)(self.source, self.dotted(name) or name, value)

    def number(self, name: str, unit: str, *, positive: bool = False, required: bool = False) -> float | None:
        """The number at ``name`` (None when absent and not ``required``)."""
        expected = f"a number > 0 ({unit})" if positive else f"a number ({unit})"
        if name not in self.data:
            if required:
                raise self.error(name, f"expected {expected}, found no such key")
            return None
        value = self.data[name]
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            raise self.error(name, f"expected {expected}, found {describe_value(value)}")
        try:
            x = float(value)
        except OverflowError:  # an integer beyond float range
            x = math.inf
        if not math.isfinite(x):
            raise self.error(name, f"expected a finite number ({unit}), found {describe_value(value)}")
        if positive and x <= 0.0:
            raise self.error(name, f"expected {expected}, found {describe_value(value)}")
        return x

    def integer(self, name: str, minimum: int, maximum: int | None = None, *, default: int | None = None) -> int:
        """The integer in [minimum, maximum] at ``name``; required unless a ``default`` is given."""
        bounds = f">= {minimum}" if maximum is None else f"from {minimum} to {maximum}"
        if name not in self.data:
            if default is not None:
                return default
            raise self.error(name, f"expected an integer {bounds}, found no such key")
        value = self.data[name]
        if isinstance(value, bool) or not isinstance(value, int):
            raise self.error(name, f"expected an integer {bounds}, found {describe_value(value)}")
        if value < minimum or (maximum is not None and value > maximum):
            raise self.error(name, f"expected an integer {bounds}, found {value}")
        return value

    def string(self, name: str) -> str | None:
        if name not in self.data:
            return None
        value = self.data[name]
        if not isinstance(value, str):
            raise self.error(name, f"expected a string, found {describe_value(value)}")
        return value

    def choice(self, name: str, choices: Sequence[str]) -> str | None:
        """One of ``choices`` (None when absent); an unknown one suggests the closest."""
        value = self.string(name)
        if value is None or value in choices:
            return value
        hint = suggestion(value, choices)
        raise UnknownNameError(
            f"expected one of {', '.join(map(repr, choices))}, found {value!r}{hint}",
            source=self.source,
            key=self.dotted(name),
        )

    def interval(self, name: str, unit: str) -> tuple[float, float] | None:
        """``[min, max]`` with min < max, in ``unit`` (None when absent)."""
        if name not in self.data:
            return None
        value = self.data[name]
        expected = f"an array of two numbers [min, max] ({unit})"
        if not isinstance(value, (list, tuple)) or len(value) != 2:
            raise self.error(name, f"expected {expected}, found {describe_value(value)}")
        for item in value:
            if isinstance(item, bool) or not isinstance(item, (int, float)):
                raise self.error(name, f"expected {expected}, found an item that is {describe_value(item)}")
            if not math.isfinite(item):
                raise self.error(name, f"expected {expected} with finite numbers, found {item!r}")
        low, high = float(value[0]), float(value[1])
        if low >= high:
            raise self.error(name, f"expected [min, max] with min < max ({unit}), found [{low:g}, {high:g}]")
        return low, high
