"""What several commands share: exit codes, reading --set items, choosing a problem, a plan's
summary and plots, executor options."""

from __future__ import annotations

import argparse
import contextlib
import json
import logging
import math
import os
import sys
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import TYPE_CHECKING, Any

from vfopt.commands.options import TIME_LIMIT, Integer, warn
from vfopt.errors import ConfigError

if TYPE_CHECKING:
    from vfopt.bench.executors import ExecutorSpec
    from vfopt.planning.base import Budget, PlanResult
    from vfopt.problem import Problem

EXIT_OK, EXIT_FAILED, EXIT_BAD_INPUT = 0, 1, 2
DEFAULT_SOLVER = "wastar-smooth"
DEFAULT_TIME_LIMIT_S = 10.0


def add_problem_and_planner_arguments(parser: argparse.ArgumentParser, purpose: str = "") -> None:
    """PROBLEM, --case, --solver, --set and --time-limit, shared by the commands that plan."""
    parser.add_argument("problem", help="problem file (TOML), see problems/README.md")
    parser.add_argument("--case", type=Integer(1), help="which problem of a problem-set file (1-based)")
    parser.add_argument(
        "--solver", default=DEFAULT_SOLVER,
        help=f"planner: a name or a preset file (solvers/*.toml){purpose}; default {DEFAULT_SOLVER}",
    )
    parser.add_argument(
        "--set", dest="settings", action="append", default=[], metavar="KEY=VALUE",
        help="set a planner parameter (repeatable), e.g. --set epsilon=2",
    )
    parser.add_argument("--time-limit", type=TIME_LIMIT, default=DEFAULT_TIME_LIMIT_S,
                        help=f"planning time budget in s (default {DEFAULT_TIME_LIMIT_S:g})")


PLANNER_ONLY: tuple[tuple[str, str, object], ...] = (("solver", "--solver", DEFAULT_SOLVER), ("settings", "--set", []),
                ("time_limit", "--time-limit", DEFAULT_TIME_LIMIT_S))
"""The planning options of :func:`add_problem_and_planner_arguments`: (dest, flag, default)."""


def warn_unused(args: argparse.Namespace, options: Sequence[tuple[str, str, object]], why: str) -> None:
    """Say, on stderr, which of ``options`` (dest, flag, default) were given but do nothing ``why``."""
    given = [flag for dest, flag, default in options if getattr(args, dest, default) != default]
    if given:
        verb = "does" if len(given) == 1 else "do"
        warn(f"{', '.join(given)} {verb} nothing {why}")


def planning_budget(args: argparse.Namespace) -> Budget:
    """The --time-limit as a Budget, or a ConfigError for a limit that is not > 0."""
    from vfopt.planning.base import Budget

    if not (math.isfinite(args.time_limit) and args.time_limit > 0):
        raise ConfigError(f"expected a finite time limit > 0 s, found {args.time_limit}", source="--time-limit")
    return Budget(time_s=args.time_limit)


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
    from vfopt.planning.presets import is_preset_path, load_preset

    params: dict[str, object] = {}
    source = None
    if is_preset_path(solver):
        preset = load_preset(solver)
        solver, params, source = preset.solver, dict(preset.params), preset.source
    if settings:
        params.update(parse_settings(settings))
        source = "--set"
    return solver, params, source


def add_executor_arguments(parser: argparse.ArgumentParser, what: str = "runs") -> None:
    """--executor local|dask, --scheduler ADDRESS and --jobs J: where the tasks run (docs/cluster.md).

    Shared by ``vfopt bench`` and the experiment scripts, so all spell them alike.
    """
    parser.add_argument("--executor", choices=("local", "dask"), default="local",
                        help=f"where the {what} run: local worker processes (default) or a Dask cluster")
    parser.add_argument("--scheduler", metavar="ADDRESS",
                        help="with --executor dask: the address of a running Dask scheduler (tcp://HOST:8786); "
                        "default: a LocalCluster of --jobs workers on this machine")
    parser.add_argument("--jobs", type=Integer(0), default=os.cpu_count() or 1,
                        help="worker processes, local or in the LocalCluster (default: the number of CPUs; "
                        "0 = in this process, local only)")


def executor_spec(args: argparse.Namespace) -> ExecutorSpec:
    """The ExecutorSpec of the options :func:`add_executor_arguments` added (ConfigError when inconsistent)."""
    from vfopt.bench.executors import ExecutorKind, ExecutorSpec

    spec = ExecutorSpec.parse(args.executor, args.jobs, args.scheduler)
    if spec.kind is ExecutorKind.DASK and getattr(args, "verbose", 0) < 2:
        with contextlib.suppress(ImportError):  # open_workers says what to install
            import distributed  # noqa: F401  (its import sets the "distributed" logger to INFO)
        logging.getLogger("distributed").setLevel(logging.WARNING)  # Dask's start-up chatter only with -vv
    return spec


class _Deprecated(argparse.Action):
    """An old spelling of an option: stores into the new one's destination and says so on stderr."""

    def __init__(self, option_strings: Sequence[str], dest: str, new: str = "", **kwargs: Any) -> None:
        self.new = new
        super().__init__(option_strings, dest, **kwargs)

    def __call__(self, parser: argparse.ArgumentParser, namespace: argparse.Namespace, values: Any,
                 option_string: str | None = None) -> None:
        print(f"{parser.prog}: warning: {option_string} is deprecated; use {self.new}", file=sys.stderr)
        setattr(namespace, self.dest, True if self.nargs == 0 else values)


def add_deprecated_alias(parser: argparse.ArgumentParser, old: str, new: str, dest: str, *,
                         flag: bool = False, kind: Callable[[str], Any] = str) -> None:
    """Accept ``old`` as a hidden, deprecated spelling of the option ``new`` (stored in ``dest``)."""
    if flag:
        parser.add_argument(old, dest=dest, action=_Deprecated, new=new, nargs=0, help=argparse.SUPPRESS)
    else:
        parser.add_argument(old, dest=dest, action=_Deprecated, new=new, type=kind, help=argparse.SUPPRESS)


def write_json(data: dict[str, Any] | list[Any]) -> None:
    json.dump(data, sys.stdout, indent=1, allow_nan=False)
    sys.stdout.write("\n")


def plot_paths(target: str) -> tuple[Path, Path]:
    """The finger-space figure and the hand view ``--plot FILE.png`` names: FILE.png, FILE_hand.png."""
    path = Path(target)
    return path, path.with_name(f"{path.stem}_hand{path.suffix}")


def write_plots(result: PlanResult, problem: Problem, target: str, *, hand: bool = True) -> list[Path]:
    from vfopt.plots import plot_finger_space, plot_hand

    path, hand_path = plot_paths(target)
    written = [plot_finger_space(result, problem, path)]
    if hand:
        written.append(plot_hand(result, problem, hand_path))
    return written


def _guarantee(bound: float | None) -> str:
    return "no bound" if bound is None else ("optimal" if bound == 1 else f"<= {bound:g} x optimal")


def _cost_text(result: PlanResult, cost: float) -> str:
    if "objective" in result.params:
        return f"{cost:.4f}"
    return f"{cost * 100:.2f} cm"


def cost_line(result: PlanResult) -> str:
    """The plan's cost in the summary's words: the lattice cost in cm, or the NLP planners' objective.

    The A* family and OMPL report the lattice cost of eqs. (5)-(6) (metres in the code: a
    slide its length, a roll 2 l + gamma_rotate); the optimization planners report the
    objective value of their trajectory NLP (``params["objective"]``), which is not a length.
    """
    if not math.isfinite(result.cost):
        return "cost           none"
    guarantee = _guarantee(result.suboptimality_bound)
    if "objective" in result.params:
        return f"objective      {result.cost:.4f}  (the {result.params['objective']} objective of the NLP; {guarantee})"
    return f"lattice cost   {result.cost * 100:.2f} cm  ({guarantee})"


def print_summary(result: PlanResult, problem: Problem, plots: list[Path]) -> None:
    """The plan in words, with units (docs/formats.md, "Words and units")."""
    shown = {k: v for k, v in result.params.items() if k in ("epsilon", "beta", "heuristic")}
    settings = ", ".join(f"{k}={v}" for k, v in shown.items())
    lines = [f"{problem.name}: {result.status.value} ({result.solver}{', ' + settings if settings else ''})"]
    lines.append(f"  {result.message}")
    stats, metrics = result.stats, result.metrics
    if result.waypoints:
        rolls = metrics.rotations
        lines += [
            f"  {cost_line(result)}",
            f"  path length    {metrics.path_length_m * 100:.2f} cm  (object centre, rolls along their four-bar)",
            f"  switches       {metrics.switches}  (friction changes)",
            f"  actions        {metrics.actions}  ({metrics.actions - rolls} slides of one step, "
            f"{rolls} roll{'' if rolls == 1 else 's'})",
        ]
    lines.append(
        f"  search         {stats.expansions} expanded, {stats.generated} generated, "
        f"{stats.time_s * 1000:.1f} ms"
    )
    if len(result.solutions) > 1:  # an anytime planner: every plan it published
        for i, x in enumerate(result.solutions):
            lines.append(
                f"  {'plans' if i == 0 else '':14s} {x.time_s * 1000:8.2f} ms  cost {_cost_text(result, x.cost)}  "
                f"({_guarantee(x.bound)}, {x.expansions} expanded)"
            )
    for plot in plots:
        lines.append(f"  wrote          {plot}")
    print("\n".join(lines))
