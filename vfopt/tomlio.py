"""Reading TOML files with errors that name the file, line and column (tomllib or tomli)."""

from __future__ import annotations

import os
import re
import sys
from pathlib import Path
from typing import Any

from vfopt.errors import ConfigError

if sys.version_info >= (3, 11):
    import tomllib
else:  # pragma: no cover - Python 3.10
    import tomli as tomllib

_TOML_POSITION = re.compile(
    r"^(?P<what>.*) \(at (?:line (?P<line>\d+), column (?P<col>\d+)|end of document)\)$"
)


def read_toml(path: str | os.PathLike[str], what: str = "a TOML file") -> dict[str, Any]:
    """The parsed file, or a one-line ConfigError naming the file, the line and the column."""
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
