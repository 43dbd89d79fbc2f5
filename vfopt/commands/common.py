"""What several commands share: exit codes, reading --set items, choosing a problem."""

from __future__ import annotations

import json
import sys
from pathlib import Path
from typing import TYPE_CHECKING, Any

from vfopt.errors import ConfigError

if TYPE_CHECKING:
    from vfopt.problem import Problem

EXIT_OK, EXIT_FAILED, EXIT_BAD_INPUT = 0, 1, 2


def parse_settings(settings: list[str]) -> dict[str, object]:
    """``["epsilon=2", ...]`` to a dict of strings (the registry converts the types)."""
    params: dict[str, object] = {}
    for item in settings:
        key, sep, value = item.partition("=")
        if not sep or not key.strip():
            raise ConfigError(f"expected KEY=VALUE, found {item!r}", source="--set")
        params[key.strip()] = value.strip()
    return params


def select_problem(path: str, case: int | None) -> Problem:
    """The problem of a file, or case N (1-based) of a problem-set file."""
    from vfopt.problem import load_problems

    problems = load_problems(path)
    if case is None:
        if len(problems) == 1:
            return problems[0]
        raise ConfigError(
            f"is a problem set of {len(problems)} problems; choose one with --case 1..{len(problems)}",
            source=path,
        )
    if not 1 <= case <= len(problems):
        raise ConfigError(f"--case {case} is out of range: expected 1..{len(problems)}", source=path)
    return problems[case - 1]


def resolve_solver(solver: str, settings: list[str]) -> tuple[str, dict[str, object], str | None]:
    """(solver name, parameters, source for error messages) from a name or preset plus --set."""
    from vfopt.planning.presets import load_preset

    params: dict[str, object] = {}
    source = None
    if solver.endswith(".toml") or Path(solver).is_file():
        preset = load_preset(solver)
        solver, params, source = preset.solver, dict(preset.params), preset.source
    if settings:
        params.update(parse_settings(settings))
        source = "--set"
    return solver, params, source


def write_json(data: dict[str, Any] | list[Any]) -> None:
    json.dump(data, sys.stdout, indent=1, allow_nan=False)
    sys.stdout.write("\n")
