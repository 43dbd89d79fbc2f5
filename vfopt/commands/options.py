"""What every command line of vfopt shares: the parser, typed values, output paths, extras.

One rule per class of input, so a new command or experiment gets it by using these:

- :class:`ArgumentParser`: a usage error is exit 2 with one line, ``vfopt: error: ...``
  (the experiment scripts use it too);
- :class:`Number` and :class:`Integer`: a value that is not finite or out of range is a
  usage error, before any work (``--time-limit inf``, ``--seed -1``);
- :class:`OutputPath`: a file or directory the command will write is checked before the
  work: a supported suffix, not a directory where a file is meant (or the reverse), a
  writable place, and the optional extras that writing it needs (``--plot`` without
  matplotlib);
- :class:`Outputs`: a write that still fails after the work (a full disk) is reported
  after the summary and the JSON, as exit 2 naming the path, so no result is lost.

The sweep over every subcommand and experiment (``tests/test_cli_sweep.py``) finds these
by type in the argparse tree.
"""

from __future__ import annotations

import argparse
import errno
import importlib.util
import math
import os
import sys
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import NoReturn, TypeVar

from vfopt.errors import ConfigError

EXIT_BAD_INPUT = 2
ERROR_PREFIX = "vfopt: error: "
WARNING_PREFIX = "vfopt: warning: "

_T = TypeVar("_T")


class ArgumentParser(argparse.ArgumentParser):
    """argparse, with a usage error as one line on stderr (``vfopt: error: ...``) and exit 2."""

    def error(self, message: str) -> NoReturn:
        command = self.prog.removeprefix("vfopt").strip()
        self.exit(EXIT_BAD_INPUT, f"{ERROR_PREFIX}{command + ': ' if command else ''}{message}\n")


def warn(message: str) -> None:
    """One warning line on stderr, with the prefix every vfopt command uses."""
    print(f"{WARNING_PREFIX}{message}", file=sys.stderr)


# ---------------------------------------------------------------------------------------
# Numbers
# ---------------------------------------------------------------------------------------


@dataclass(frozen=True, slots=True)
class Number:
    """A finite float, optionally bounded below (``exclusive``: strictly) and above; the unit for messages."""

    minimum: float | None = None
    maximum: float | None = None
    exclusive: bool = False
    unit: str = ""

    def __call__(self, text: str) -> float:
        try:
            value = float(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"expected a number, found {text!r}") from None
        if not math.isfinite(value):
            raise argparse.ArgumentTypeError(f"expected a finite number{self._range()}, found {text!r}")
        low = self.minimum is not None and (value <= self.minimum if self.exclusive else value < self.minimum)
        if low or (self.maximum is not None and value > self.maximum):
            raise argparse.ArgumentTypeError(f"expected a number{self._range()}, found {text!r}")
        return value

    def _range(self) -> str:
        unit = f" {self.unit}" if self.unit else ""
        parts = []
        if self.minimum is not None:
            parts.append(f"{'>' if self.exclusive else '>='} {self.minimum:g}{unit}")
        if self.maximum is not None:
            parts.append(f"<= {self.maximum:g}{unit}")
        return " " + " and ".join(parts) if parts else ""


@dataclass(frozen=True, slots=True)
class Integer:
    """An integer within [minimum, maximum] (either bound optional)."""

    minimum: int | None = None
    maximum: int | None = None

    def __call__(self, text: str) -> int:
        try:
            value = int(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"expected an integer, found {text!r}") from None
        if (self.minimum is not None and value < self.minimum) or (self.maximum is not None and value > self.maximum):
            bounds = [f">= {self.minimum}" if self.minimum is not None else "",
                      f"<= {self.maximum}" if self.maximum is not None else ""]
            raise argparse.ArgumentTypeError(f"expected an integer {' and '.join(b for b in bounds if b)}, "
                                             f"found {text!r}")
        return value


TIME_LIMIT = Number(0.0, exclusive=True, unit="s")
"""A time budget: finite and > 0 s (``--time-limit``)."""


# ---------------------------------------------------------------------------------------
# Optional extras
# ---------------------------------------------------------------------------------------


def missing_extra(needs: Sequence[tuple[str, str]]) -> str | None:
    """For (module, extra) pairs: the first module that cannot be imported, as an install hint; else None."""
    for module, extra in needs:
        try:
            found = importlib.util.find_spec(module) is not None
        except (ImportError, ValueError):
            found = False
        if not found:
            return f"needs {module}, which is not installed: pip install 'vfopt[{extra}]'"
    return None


def require_extra(source: str, needs: Sequence[tuple[str, str]]) -> None:
    """A ConfigError (exit 2) naming the extra, when one of ``needs`` is missing; call it before the work."""
    why = missing_extra(needs)
    if why is not None:
        raise ConfigError(why, source=source)


PLOT_NEEDS = (("matplotlib", "plot"),)
GIF_NEEDS = (("PIL", "plot"),)


# ---------------------------------------------------------------------------------------
# Output paths
# ---------------------------------------------------------------------------------------

FIGURE_SUFFIXES = (".png", ".pdf", ".svg", ".jpg", ".jpeg", ".eps", ".tif", ".tiff", ".webp")


@dataclass(frozen=True, slots=True)
class OutputPath:
    """A file (or, with ``directory``, a directory) the command writes; checked when parsed.

    A file name without a suffix gets ``suffixes[0]``; another suffix is an error. The
    path must not be a directory (a file: not an existing directory; a directory: not an
    existing file), its nearest existing parent must be a directory this process can
    create files in (checked by creating and removing a temporary file, so read-only
    file systems and missing permissions are caught as they are), and the modules of
    ``needs`` must be importable. The parsed value is the path as a string, suffix added.
    """

    suffixes: tuple[str, ...] = ()
    directory: bool = False
    needs: tuple[tuple[str, str], ...] = ()
    what: str = "file"

    def __call__(self, text: str) -> str:
        try:
            return self.check(text)
        except ConfigError as exc:
            raise argparse.ArgumentTypeError(str(exc)) from None

    def check(self, text: str) -> str:
        """The checked path (suffix added), or a ConfigError naming it."""
        if not text.strip():
            raise ConfigError(f"expected a {self.what} name, found an empty string")
        path = Path(text)
        if not self.directory and path.is_dir():
            raise ConfigError(f"expected a {self.what} name, found the directory {text!r}"
                              + (f" (e.g. {os.path.join(text, 'out' + self.suffixes[0])})" if self.suffixes else ""))
        if self.suffixes and not self.directory:
            suffix = path.suffix.lower()
            if not suffix:
                path = path.with_name(path.name + self.suffixes[0])
            elif suffix not in self.suffixes:
                raise ConfigError(f"expected a file name ending in {', '.join(self.suffixes)}, found {text!r}")
        if self.directory and path.exists() and not path.is_dir():
            raise ConfigError(f"expected a directory, found the file {text!r}")
        if not self.directory and path.is_dir():  # FILE, suffix added: FILE.png an existing directory
            raise ConfigError(f"expected a {self.what} name, found the directory {str(path)!r}")
        check_writable(path)
        why = missing_extra(self.needs)
        if why is not None:
            raise ConfigError(f"writing {text!r} {why}")
        return str(path)


def check_writable(path: Path) -> None:
    """A ConfigError unless files can be created where ``path`` is (or would be, its parents created)."""
    place = path if path.is_dir() else path.parent
    while not place.exists():
        if place == place.parent:
            break
        place = place.parent
    if not place.is_dir():
        raise ConfigError(f"cannot write {str(path)!r}: {str(place)!r} is a file, not a directory")
    if path.exists() and not path.is_dir() and not os.access(path, os.W_OK):
        raise ConfigError(f"cannot write {str(path)!r}: {os.strerror(errno.EACCES)}")
    import tempfile  # here: it imports random, shutil and more, which `vfopt plan` without --out does not need

    try:
        fd, probe = tempfile.mkstemp(dir=place, prefix=".vfopt-write-check-")
    except OSError as exc:
        reason = exc.strerror or str(exc)
        raise ConfigError(f"cannot write {str(path)!r}: {str(place)!r}: {reason}") from None
    os.close(fd)
    os.unlink(probe)


@dataclass(slots=True)
class Outputs:
    """The files a command writes after its work: what was written, and the first write that failed.

    ``write`` runs one writer and keeps an OSError instead of raising it, so the command
    can print its summary and JSON first; ``finish`` then raises the failure as a
    ConfigError (exit 2) naming the path.
    """

    written: list[Path] = field(default_factory=list)
    failure: ConfigError | None = None

    def write(self, source: str, target: str, writer: Callable[[], _T]) -> _T | None:
        try:
            result = writer()
        except OSError as exc:
            if self.failure is None:
                where = exc.filename or target
                self.failure = ConfigError(f"could not write {str(where)!r}: {exc.strerror or exc}", source=source)
            return None
        if isinstance(result, Path):
            self.written.append(result)
        elif isinstance(result, list):
            self.written += [p for p in result if isinstance(p, Path)]
        return result

    def finish(self) -> None:
        if self.failure is not None:
            raise self.failure
