"""Benchmark logs in OMPL's format, one per problem (an OMPL "experiment").

OMPL's benchmark tools (``ompl_benchmark_statistics.py``, in the wheel as
``ompl.tools.readBenchmarkLog(database, [logs], moveitformat=False)``) turn these logs
into an SQLite database that Planner Arena plots. The grammar, as OMPL documents it and
its reader parses it::

    <library> version <version>
    Experiment <experiment name>
    <k> experiment properties
    <name> <SQL type> = <value>                      (k lines)
    Running on <hostname>
    Starting at <date>
    <<<|
    <problem description, several lines>
    |>>>
    <<<|
    <CPU description>
    |>>>
    <seed> is the random seed
    <time limit> seconds per run
    <memory limit> MB per run
    <n> runs per planner
    <total time> seconds spent to collect the data
    1 enum types
    status|Unknown status|Invalid start|...          (the names of OMPL's PlannerStatus values)
    <p> planners
    then for each planner:
    <planner name>
    <c> common properties
    <name> = <value>                                 (c lines: the solver's parameters)
    <r> properties for each run
    <name> <type>                                    (r lines; BOOLEAN, INTEGER, REAL, ENUM)
    <n> runs
    <value>; <value>; ...;                           (n lines, r values each, empty = null)
    .

Each run's ``status`` is OMPL's ``PlannerStatus`` number (6 exact, 5 approximate,
4 timeout, 9 infeasible, 1 invalid start, 2 invalid goal; a solver that raised is 7,
"Crash"). ``solved`` is true for exact and approximate plans, as in OMPL.
``solution length`` is the object's path length (m), ``best cost`` the plan's lattice
cost (A*'s units, m); there is no per-run ``memory`` (see :mod:`vfopt.bench.summary`);
the other per-run properties are vfopt's own (``docs/bench.md``). The experiment name is
one token (OMPL's reader keeps the last word of its line) and unique within a benchmark:
the log's file name, from the problem file and the case; the problem's own name is the
``problem_name`` property.
"""

from __future__ import annotations

import math
import os
import re
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path

from vfopt.bench.records import RunRecord, RunStatus

OMPL_STATUS_NAMES = (
    "Unknown status",
    "Invalid start",
    "Invalid goal",
    "Unrecognized goal type",
    "Timeout",
    "Approximate solution",
    "Exact solution",
    "Crash",
    "Abort",
    "Infeasible",
)
"""OMPL's ``PlannerStatus::StatusType`` values in order (their numbers are the indices)."""

OMPL_STATUS = {
    RunStatus.INVALID_START: 1,
    RunStatus.INVALID_GOAL: 2,
    RunStatus.TIMEOUT: 4,
    RunStatus.APPROXIMATE: 5,
    RunStatus.EXACT: 6,
    RunStatus.ERROR: 7,
    RunStatus.INFEASIBLE: 9,
}

_Getter = Callable[[RunRecord], object]

RUN_PROPERTIES: tuple[tuple[str, str, _Getter], ...] = (
    ("time", "REAL", lambda r: r.time_s),
    ("solved", "BOOLEAN", lambda r: r.success),
    ("approximate solution", "BOOLEAN", lambda r: r.status is RunStatus.APPROXIMATE),
    ("status", "ENUM", lambda r: OMPL_STATUS[r.status]),
    ("solution length", "REAL", lambda r: r.path_length_m),
    ("best cost", "REAL", lambda r: r.cost),
    ("switches", "INTEGER", lambda r: r.switches),
    ("actions", "INTEGER", lambda r: r.actions),
    ("rotations", "INTEGER", lambda r: r.rotations),
    ("expansions", "INTEGER", lambda r: r.expansions),
    ("generated", "INTEGER", lambda r: r.generated),
    ("optimizer calls", "INTEGER", lambda r: r.optimizer_calls),
    ("goal error", "REAL", lambda r: r.goal_error_m),
    ("solver time", "REAL", lambda r: r.solver_time_s),
    ("peak rss", "REAL", lambda r: r.peak_rss_mb),
    ("run", "INTEGER", lambda r: r.key.run),
    ("seed", "INTEGER", lambda r: r.key.seed),
)
"""Per-run properties: (name, type, how to read it from a record)."""


def log_row(record: RunRecord) -> tuple[object, ...]:
    """The per-run values of ``record``, in the order of :data:`RUN_PROPERTIES`."""
    return tuple(get(record) for _, _, get in RUN_PROPERTIES)


@dataclass(frozen=True, slots=True)
class PlannerRuns:
    """One planner's entry in a log: its name, its settings, its runs (rows of :func:`log_row`)."""

    name: str
    settings: Mapping[str, object]
    rows: Sequence[tuple[object, ...]]


@dataclass(frozen=True, slots=True)
class Experiment:
    """One log file: a problem and every planner's runs on it."""

    name: str
    setup: str
    properties: Mapping[str, tuple[str, object]]  # name -> (SQL type, value)
    host: str
    date: str
    cpu: str
    seed: int
    time_limit_s: float
    total_time_s: float
    planners: Sequence[PlannerRuns]
    version: str = field(default_factory=lambda: f"vfopt version {_vfopt_version()}")


def _vfopt_version() -> str:
    from vfopt import __version__

    return __version__


def _value(value: object) -> str:
    if value is None:
        return ""
    if isinstance(value, bool):
        return "1" if value else "0"
    if isinstance(value, float):
        return repr(value) if math.isfinite(value) else "nan"
    return str(value)


def _one_line(text: str) -> str:
    return " ".join(str(text).split())


def format_log(experiment: Experiment) -> str:
    """The log's text (the grammar in the module docstring)."""
    runs_per_planner = max((len(p.rows) for p in experiment.planners), default=0)
    lines = [
        _one_line(experiment.version),
        f"Experiment {_one_line(experiment.name)}",
        f"{len(experiment.properties)} experiment properties",
    ]
    for name, (kind, value) in experiment.properties.items():
        lines.append(f"{_sql_name(name)} {kind} = {_one_line(_value(value))}")
    lines += [
        f"Running on {_one_line(experiment.host) or 'unknown'}",
        f"Starting at {_one_line(experiment.date)}",
        "<<<|",
        *(line for line in experiment.setup.splitlines() if not line.startswith(("<<<|", "|>>>"))),
        "|>>>",
        "<<<|",
        _one_line(experiment.cpu),
        "|>>>",
        f"{experiment.seed} is the random seed",
        f"{experiment.time_limit_s!r} seconds per run",
        "0 MB per run",
        f"{runs_per_planner} runs per planner",
        f"{experiment.total_time_s!r} seconds spent to collect the data",
        "1 enum types",
        "status|" + "|".join(OMPL_STATUS_NAMES),
        f"{len(experiment.planners)} planners",
    ]
    for planner in experiment.planners:
        lines.append(_one_line(planner.name))
        lines.append(f"{len(planner.settings)} common properties")
        lines += [f"{_one_line(str(k))} = {_one_line(_value(v))}" for k, v in planner.settings.items()]
        lines.append(f"{len(RUN_PROPERTIES)} properties for each run")
        lines += [f"{name} {kind}" for name, kind, _ in RUN_PROPERTIES]
        lines.append(f"{len(planner.rows)} runs")
        lines += ["".join(f"{_value(v)}; " for v in row) for row in planner.rows]
        lines.append(".")
    return "\n".join(lines) + "\n"


def write_log(path: str | os.PathLike[str], experiment: Experiment) -> Path:
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(path.name + ".tmp")
    tmp.write_text(format_log(experiment), encoding="utf-8")
    os.replace(tmp, path)
    return path


def _sql_name(name: str) -> str:
    """An experiment property name OMPL's reader turns into a valid column name."""
    cleaned = re.sub(r"[^0-9A-Za-z_]", "_", name)
    return cleaned if cleaned and not cleaned[0].isdigit() else f"p_{cleaned}"
