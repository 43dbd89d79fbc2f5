"""What a benchmark runs: solver configurations and problem cases.

Solvers are given as a comma-separated list; each item is

- a registered solver name: ``astar``;
- a name with parameters: ``wastar:epsilon=3:heuristic=shift`` (``:``-separated KEY=VALUE);
- a solver preset file: ``solvers/paper.toml`` (optionally with ``:KEY=VALUE`` overrides).

The item's text is the solver's label in tables, plots and logs. Every item is checked
against the registry before any run: an unknown solver or parameter raises
:class:`~vfopt.errors.UnknownNameError`, an unavailable one (a missing optional
dependency) :class:`~vfopt.errors.ConfigError`. A solver's ``seed`` parameter, when it
has one, is set per run by the benchmark (see :func:`vfopt.bench.records.derive_seed`), so
it may not be given here.

Problem arguments are problem files (single problems or ``[set]`` files, each expanded
into its cases) or directories (their ``*.toml`` files, sorted). A file that fails to
load is returned as a :class:`LoadFailure` (file and reason) and skipped.
"""

from __future__ import annotations

import os
import pickle
from collections.abc import Callable, Iterable, Sequence
from dataclasses import dataclass, field
from pathlib import Path

from vfopt.bench.records import canonical_json
from vfopt.errors import ConfigError
from vfopt.planning.base import Planner
from vfopt.planning.registry import REGISTRY, Registry
from vfopt.problem import Problem

SEED_PARAM = "seed"


@dataclass(frozen=True, slots=True)
class SolverConfig:
    """One solver configuration of a benchmark: label, registered name, all parameters."""

    label: str
    name: str
    params: tuple[tuple[str, object], ...]  # every parameter (defaults filled in), seed excluded, sorted
    # Not part of equality: a factory unpickled in a worker is a new object (functools.partial)
    # and must not make the worker's planner cache miss.
    factory: Callable[..., Planner] = field(compare=False)
    seeded: bool = False  # has a seed parameter, set per run

    @property
    def params_json(self) -> str:
        return canonical_json(dict(self.params))

    @property
    def solver_id(self) -> str:
        return f"{self.name}{self.params_json}"

    def create(self, seed: int) -> Planner:
        values = dict(self.params)
        if self.seeded:
            values[SEED_PARAM] = seed
        return self.factory(name=self.name, **values)


def parse_solvers(text: str | Sequence[str], registry: Registry = REGISTRY) -> list[SolverConfig]:
    """Solver configurations from ``"a,b:key=value,solvers/x.toml"`` (or a list of items)."""
    from vfopt.planning.presets import is_preset_path, load_preset

    items = [item.strip() for item in (text.split(",") if isinstance(text, str) else text)]
    if not items or any(not item for item in items):
        raise ConfigError(f"expected a comma-separated list of solvers, found {text!r}", source="--solvers")
    configs: list[SolverConfig] = []
    seen: dict[str, str] = {}
    for item in items:
        head, *settings = item.split(":")
        params: dict[str, object] = {}
        source: str | None = "--solvers"
        if is_preset_path(head):
            preset = load_preset(head, registry)
            name, params, source = preset.solver, dict(preset.params), preset.source
        else:
            name = head
        for setting in settings:
            key, sep, value = setting.partition("=")
            if not sep or not key.strip():
                raise ConfigError(f"expected NAME:KEY=VALUE, found {item!r}", source="--solvers")
            params[key.strip()] = value.strip()
            source = "--set"
        spec = registry.spec(name)  # UnknownNameError, with a suggestion
        seeded = any(p.name == SEED_PARAM for p in spec.params)
        if seeded and SEED_PARAM in params:
            raise ConfigError(
                f"expected no seed for {item!r}: the benchmark sets each run's seed (use --seed for the base seed)",
                source="--solvers",
            )
        values = registry.validate(name, params, source)
        why_not = spec.available()
        if why_not is not None:
            raise ConfigError(f"solver {name!r} is not available: {why_not}", source="--solvers")
        values.pop(SEED_PARAM, None)
        config = SolverConfig(item, name, tuple(sorted(values.items())), spec.factory, seeded)
        if config.solver_id in seen:
            raise ConfigError(
                f"expected each solver configuration once, found {item!r} and {seen[config.solver_id]!r} "
                "with the same solver and parameters",
                source="--solvers",
            )
        seen[config.solver_id] = item
        configs.append(config)
    return configs


def check_picklable(solvers: Iterable[SolverConfig], registry: Registry = REGISTRY) -> None:
    """Refuse, before any run, a solver whose factory cannot travel to a worker process.

    Tasks reach the workers (a process pool, a cluster) by pickling, factory included: a
    lambda or a local function cannot (docs/extending.md); ``--jobs 0`` needs no pickling.
    """
    for solver in solvers:
        try:
            pickle.dumps(solver.factory)
        except (pickle.PicklingError, AttributeError, TypeError) as exc:
            raise ConfigError(
                f"solver {solver.name!r} (from {registry.origin(solver.name)}) cannot be sent to worker processes: "
                f"its factory cannot be pickled ({exc}); expected a module-level class or function, "
                "or run with --jobs 0",
                source="--solvers",
            ) from None


@dataclass(frozen=True, slots=True)
class ProblemCase:
    """Case ``case`` (1-based) of a problem file."""

    problem_file: str
    case: int
    problem: Problem


@dataclass(frozen=True, slots=True)
class LoadFailure:
    """A problem file that could not be loaded, and why."""

    problem_file: str
    reason: str


def expand_paths(paths: Iterable[str | os.PathLike[str]]) -> list[str]:
    """Problem files from files and directories (a directory: its ``*.toml``, sorted)."""
    out: list[str] = []
    for path in paths:
        p = Path(path)
        if p.is_dir():
            out += [os.path.normpath(f) for f in sorted(p.glob("*.toml"))]
        else:
            out.append(os.path.normpath(p))
    return out


def load_cases(paths: Iterable[str | os.PathLike[str]]) -> tuple[list[ProblemCase], list[LoadFailure]]:
    """Every case of every problem file, and the files that failed to load (with the reason).

    A directory with no ``*.toml`` file is a failure too.
    """
    from vfopt.problem import load_problems

    cases: list[ProblemCase] = []
    failures: list[LoadFailure] = []
    for path in paths:
        if Path(path).is_dir() and not any(Path(path).glob("*.toml")):
            failures.append(LoadFailure(os.path.normpath(path), "expected problem files (*.toml), found none"))
            continue
        for problem_file in expand_paths([path]):
            try:
                problems = load_problems(problem_file)
            except ConfigError as exc:
                reason, prefix = str(exc), f"{problem_file}: "
                failures.append(LoadFailure(problem_file, reason.removeprefix(prefix)))
                continue
            cases += [ProblemCase(problem_file, i, p) for i, p in enumerate(problems, start=1)]
    return cases, failures
