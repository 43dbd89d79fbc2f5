"""What a solver is to the registry: its parameters (:class:`ParamSpec`) and how to make it
(:class:`SolverSpec`). A leaf module: every planner module imports it to declare its
solvers, and the registry (:mod:`vfopt.planning.registry`) imports the planner modules.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Iterable
from dataclasses import dataclass, field
from typing import TYPE_CHECKING

from vfopt.errors import ConfigError, UnknownNameError
from vfopt.names import suggestion

if TYPE_CHECKING:
    from vfopt.planning.base import Planner

_KIND_WORDS = {float: "a number", int: "an integer", bool: "true or false"}
TEXT_SOURCE = "--set"
"""The source of parameters given as command-line text (``--set``, ``--solvers NAME:KEY=VALUE``)."""

@dataclass(frozen=True, slots=True)
class ParamSpec:
    """One solver parameter: its type, default, range and meaning."""

    name: str
    kind: type
    default: object
    doc: str
    minimum: float | None = None
    maximum: float | None = None
    minimum_exclusive: bool = False
    choices: tuple[str, ...] | None = None

    def coerce(self, value: object, source: str | None = None) -> object:
        """``value`` converted to this parameter's type, or a ConfigError saying why not.

        One rule for every way in: text is parsed (``"2"`` to 2.0) only when it comes from
        the command line (``source`` ``"--set"``); the Python API and preset files take
        typed values, so ``epsilon="2"`` there is refused as a string, not guessed at.
        """
        key = self.name if source == TEXT_SOURCE else f"params.{self.name}"
        if isinstance(value, str) and self.kind is not str and source == TEXT_SOURCE:
            value = _parse_text(value, self.kind, source, key)
        if isinstance(value, str) and self.kind is not str:
            raise ConfigError(f"expected {_KIND_WORDS[self.kind]}, found the string {value!r} (typed values here; "
                              "text is parsed only from the command line)", source=source, key=key)
        if self.kind is float:
            if isinstance(value, bool) or not isinstance(value, int | float):
                raise ConfigError(f"expected a number, found {value!r}", source=source, key=key)
            value = float(value)
            if not math.isfinite(value):
                raise ConfigError(f"expected a finite number, found {value!r}", source=source, key=key)
        elif self.kind is int:
            if isinstance(value, bool) or not isinstance(value, int):
                raise ConfigError(f"expected an integer, found {value!r}", source=source, key=key)
        elif self.kind is bool:
            if not isinstance(value, bool):
                raise ConfigError(f"expected true or false, found {value!r}", source=source, key=key)
        elif self.kind is str and not isinstance(value, str):
            raise ConfigError(f"expected a string, found {value!r}", source=source, key=key)
        if self.choices is not None and value not in self.choices:
            raise ConfigError(
                f"expected one of {', '.join(self.choices)}, found {value!r}", source=source, key=key
            )
        if isinstance(value, int | float) and not isinstance(value, bool):
            low_fails = self.minimum is not None and (
                value <= self.minimum if self.minimum_exclusive else value < self.minimum
            )
            if low_fails or (self.maximum is not None and value > self.maximum):
                raise ConfigError(f"expected {self.range_text()}, found {value!r}", source=source, key=key)
        return value

    def range_text(self) -> str:
        parts = []
        if self.minimum is not None:
            parts.append(f"{'>' if self.minimum_exclusive else '>='} {self.minimum:g}")
        if self.maximum is not None:
            parts.append(f"<= {self.maximum:g}")
        return "a value " + " and ".join(parts) if parts else "any value"


def _parse_text(text: str, kind: type, source: str | None, key: str) -> object:
    """Command-line text to a typed value (``--set epsilon=2``)."""
    lowered = text.strip().lower()
    if kind is bool:
        if lowered in ("true", "yes", "1"):
            return True
        if lowered in ("false", "no", "0"):
            return False
        raise ConfigError(f"expected true or false, found {text!r}", source=source, key=key)
    try:
        return int(lowered) if kind is int else float(lowered)
    except ValueError:
        expected = "an integer" if kind is int else "a number"
        raise ConfigError(f"expected {expected}, found {text!r}", source=source, key=key) from None


@dataclass(frozen=True, slots=True)
class SolverSpec:
    """A registered solver: how to make it and what it accepts."""

    name: str
    summary: str
    factory: Callable[..., Planner]
    params: tuple[ParamSpec, ...] = ()
    available: Callable[[], str | None] = field(default=lambda: None)

    def param(self, name: str, source: str | None = None) -> ParamSpec:
        for spec in self.params:
            if spec.name == name:
                return spec
        names = [p.name for p in self.params]
        hint = suggest(name, names)
        known = ", ".join(names) if names else "none"
        raise UnknownNameError(
            f"{source + ': ' if source else ''}solver {self.name!r} has no parameter {name!r}"
            f"{hint} (its parameters: {known})"
        )

    def defaults(self) -> dict[str, object]:
        return {p.name: p.default for p in self.params}


def suggest(name: str, candidates: Iterable[str]) -> str:
    """'; did you mean ...?' for the closest of ``candidates``, or '' (:mod:`vfopt.names`: one rule)."""
    return suggestion(name, candidates)
