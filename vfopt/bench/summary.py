"""Summary statistics of a benchmark: per problem file and solver, and over all problems.

For each group the success rate (exact or approximate plans over all runs) stands next to
the times, then the median and interquartile range (25th to 75th percentile, numpy's
linear interpolation) of

==================  ===========================  ======================================
column              from                         over
==================  ===========================  ======================================
time                ``time_s`` (wall, solve)     every run (a failed run's time counts)
cost                ``cost``                     successful runs
path length         ``path_length_m``            successful runs
switches            ``switches``                 successful runs
actions             ``actions``                  successful runs
rotations           ``rotations``                successful runs
expansions          ``expansions``               every run that reports them
goal error          ``goal_error_m``             successful runs
==================  ===========================  ======================================

There is no memory column: a run's memory cannot be told apart from its worker's (the
lattice it shares with the other runs, the solvers run before it), and the per-run
increase of the worker's peak was 0 for almost every run. Each record keeps the worker's
peak (``peak_rss_mb``), for spotting a worker that grows.

:class:`Summarizer` takes records one at a time and keeps only these numbers (a few
floats per run), never the records.
"""

from __future__ import annotations

import csv
import io
import math
from collections.abc import Callable, Iterable, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from vfopt.bench.records import RunRecord, RunStatus

ALL_PROBLEMS = "all problems"


@dataclass(frozen=True, slots=True)
class Metric:
    """One summarised quantity: its column name, unit, scale for display, and source."""

    name: str
    unit: str
    scale: float  # display value = SI value * scale
    get: Callable[[RunRecord], float | int | None]
    successful_only: bool
    digits: int = 2


METRICS: tuple[Metric, ...] = (
    Metric("time", "ms", 1e3, lambda r: r.time_s, False, 2),
    Metric("cost", "m", 1.0, lambda r: r.cost, True, 4),
    Metric("path_length", "cm", 1e2, lambda r: r.path_length_m, True, 2),
    Metric("switches", "", 1.0, lambda r: r.switches, True, 1),
    Metric("actions", "", 1.0, lambda r: r.actions, True, 0),
    Metric("rotations", "", 1.0, lambda r: r.rotations, True, 1),
    Metric("expansions", "", 1.0, lambda r: r.expansions, False, 0),
    Metric("goal_error", "mm", 1e3, lambda r: r.goal_error_m, True, 2),
)
METRIC_BY_NAME = {m.name: m for m in METRICS}


@dataclass(frozen=True, slots=True)
class Quartiles:
    """Median and interquartile range of ``n`` values (NaN when n = 0)."""

    n: int
    q1: float
    median: float
    q3: float

    @classmethod
    def of(cls, values: Sequence[float]) -> Quartiles:
        if not values:
            return cls(0, math.nan, math.nan, math.nan)
        q1, median, q3 = np.percentile(np.asarray(values, dtype=float), [25.0, 50.0, 75.0])
        return cls(len(values), float(q1), float(median), float(q3))


@dataclass(frozen=True, slots=True)
class GroupSummary:
    """One (problem file, solver) group; ``problem_file`` is ALL_PROBLEMS for the totals."""

    problem_file: str
    solver: str
    runs: int
    successes: int
    errors: int
    statuses: tuple[tuple[str, int], ...]  # (status, count), most frequent first
    stats: tuple[tuple[str, Quartiles], ...]  # per metric name, in METRICS order

    @property
    def success_rate(self) -> float:
        return self.successes / self.runs if self.runs else math.nan

    def stat(self, name: str) -> Quartiles:
        return dict(self.stats)[name]


class _Group:
    __slots__ = ("errors", "runs", "statuses", "successes", "values")

    def __init__(self) -> None:
        self.runs = 0
        self.successes = 0
        self.errors = 0
        self.statuses: dict[str, int] = {}
        self.values: dict[str, list[float]] = {m.name: [] for m in METRICS}

    def add(self, record: RunRecord) -> None:
        self.runs += 1
        self.successes += record.success
        self.errors += record.status is RunStatus.ERROR
        self.statuses[record.status.value] = self.statuses.get(record.status.value, 0) + 1
        for metric in METRICS:
            if metric.successful_only and not record.success:
                continue
            value = metric.get(record)
            if value is not None and math.isfinite(value):
                self.values[metric.name].append(float(value))

    def summary(self, problem_file: str, solver: str) -> GroupSummary:
        statuses = tuple(sorted(self.statuses.items(), key=lambda kv: (-kv[1], kv[0])))
        stats = tuple((m.name, Quartiles.of(self.values[m.name])) for m in METRICS)
        return GroupSummary(problem_file, solver, self.runs, self.successes, self.errors, statuses, stats)


class Summarizer:
    """Feed records with :meth:`add`; :meth:`groups` gives the summaries.

    Order: problem files in ``file_order`` (then the rest sorted), solvers in
    ``solver_order`` (then the rest sorted); the totals over all problems come last.
    """

    def __init__(self, solver_order: Sequence[str] = (), file_order: Sequence[str] = ()) -> None:
        self.solver_order = list(solver_order)
        self.file_order = list(file_order)
        self._groups: dict[tuple[str, str], _Group] = {}
        self._traces: dict[str, list[tuple[tuple[float, float, float | None], ...]]] = {}

    def add(self, record: RunRecord) -> None:
        for file in (record.key.problem_file, ALL_PROBLEMS):
            self._groups.setdefault((file, record.solver), _Group()).add(record)
        if record.success and record.solutions:
            self._traces.setdefault(record.solver, []).append(record.solutions)

    def traces(self, solver: str) -> list[tuple[tuple[float, float, float | None], ...]]:
        """Each successful run's plans over time, (time_s, cost, bound), for the anytime plot."""
        return list(self._traces.get(solver, []))

    def values(self, problem_file: str, solver: str, metric: str) -> list[float]:
        """The raw values behind a group's statistics (SI units), e.g. for box plots."""
        group = self._groups.get((problem_file, solver))
        return list(group.values[metric]) if group else []

    def solvers(self) -> list[str]:
        present = {solver for _, solver in self._groups}
        return [s for s in self.solver_order if s in present] + sorted(present - set(self.solver_order))

    def problem_files(self) -> list[str]:
        present = {file for file, _ in self._groups} - {ALL_PROBLEMS}
        return [f for f in self.file_order if f in present] + sorted(present - set(self.file_order))

    def groups(self) -> list[GroupSummary]:
        files = self.problem_files()
        if len(files) > 1:
            files.append(ALL_PROBLEMS)
        out = []
        for file in files:
            for solver in self.solvers():
                group = self._groups.get((file, solver))
                if group is not None:
                    out.append(group.summary(file, solver))
        return out


def summarize(records: Iterable[RunRecord], solver_order: Sequence[str] = ()) -> list[GroupSummary]:
    summarizer = Summarizer(solver_order)
    for record in records:
        summarizer.add(record)
    return summarizer.groups()


# ---------------------------------------------------------------------------------------
# Output
# ---------------------------------------------------------------------------------------


def _fmt(x: float, digits: int) -> str:
    return "-" if not math.isfinite(x) else f"{x:.{digits}f}"


def _cell(q: Quartiles, metric: Metric) -> str:
    if q.n == 0:
        return "-"
    s = metric.scale
    return f"{_fmt(q.median * s, metric.digits)} [{_fmt(q.q1 * s, metric.digits)}, {_fmt(q.q3 * s, metric.digits)}]"


_TABLE_METRICS = ("time", "cost", "path_length", "switches", "actions", "rotations", "expansions", "goal_error")


def to_markdown(groups: Sequence[GroupSummary]) -> str:
    """One table per problem file (and one over all problems): success beside the times."""
    out = [
        "Cells: median [25th, 75th percentile]. time over all runs; cost, path length, switches, "
        "actions, rotations and goal error over successful runs only.",
        "",
    ]
    files = list(dict.fromkeys(g.problem_file for g in groups))
    headers = ["solver", "runs", "success", *(_header(METRIC_BY_NAME[m]) for m in _TABLE_METRICS), "statuses"]
    for file in files:
        out.append(f"### {file}")
        out.append("")
        out.append("| " + " | ".join(headers) + " |")
        out.append("|" + "|".join("---" if i == 0 else "---:" for i in range(len(headers) - 1)) + "|---|")
        for g in (g for g in groups if g.problem_file == file):
            success = f"{g.successes}/{g.runs} ({_fmt(100 * g.success_rate, 0)} %)"
            cells = [_cell(g.stat(m), METRIC_BY_NAME[m]) for m in _TABLE_METRICS]
            statuses = ", ".join(f"{k} {v}" for k, v in g.statuses)
            out.append("| " + " | ".join([f"`{g.solver}`", str(g.runs), success, *cells, statuses]) + " |")
        out.append("")
    return "\n".join(out)


def _header(metric: Metric) -> str:
    name = metric.name.replace("_", " ")
    return f"{name} ({metric.unit})" if metric.unit else name


def csv_rows(groups: Sequence[GroupSummary]) -> list[dict[str, Any]]:
    rows = []
    for g in groups:
        row: dict[str, Any] = {
            "problem_file": g.problem_file,
            "solver": g.solver,
            "runs": g.runs,
            "successes": g.successes,
            "success_rate": g.success_rate,
            "errors": g.errors,
        }
        for name, q in g.stats:
            unit = "_s" if name == "time" else {"path_length": "_m", "goal_error": "_m", "cost": "_m"}.get(name, "")
            row[f"{name}{unit}_n"] = q.n
            row[f"{name}{unit}_median"] = q.median
            row[f"{name}{unit}_q1"] = q.q1
            row[f"{name}{unit}_q3"] = q.q3
        rows.append(row)
    return rows


def to_csv(groups: Sequence[GroupSummary]) -> str:
    """SI units (s, m, MB), NaN written as an empty cell."""
    rows = csv_rows(groups)
    buffer = io.StringIO()
    if not rows:
        return ""
    writer = csv.DictWriter(buffer, fieldnames=list(rows[0]), lineterminator="\n")
    writer.writeheader()
    for row in rows:
        writer.writerow({k: ("" if isinstance(v, float) and not math.isfinite(v) else v) for k, v in row.items()})
    return buffer.getvalue()
