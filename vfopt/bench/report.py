"""Every output of a benchmark, regenerated from its JSON lines (``vfopt report DIR``).

In ``DIR``: ``summary.md`` and ``summary.csv`` (:mod:`vfopt.bench.summary`), ``ompl/*.log``
(one OMPL benchmark log per problem, :mod:`vfopt.bench.ompl_log`) and, unless disabled,
``plots/time.png``, ``plots/path_length.png``, ``plots/switches.png`` and
``plots/success.png`` (:mod:`vfopt.bench.plots`). The records are streamed (twice: once to
find labels whose parameters changed between invocations, :func:`display_labels`); what is
kept per run is a handful of numbers for the statistics and the logs.
"""

from __future__ import annotations

import os
import re
from collections import defaultdict
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Any

from vfopt.bench.ompl_log import Experiment, PlannerRuns, log_row, write_log
from vfopt.bench.records import RunRecord
from vfopt.bench.runner import read_meta
from vfopt.bench.store import CorruptLine, ResultStore
from vfopt.bench.summary import Summarizer, to_csv, to_markdown
from vfopt.errors import ConfigError

OMPL_DIR = "ompl"
PLOTS_DIR = "plots"


@dataclass(frozen=True, slots=True)
class ReportOutcome:
    records: int
    files: tuple[Path, ...]
    summary_markdown: Path
    summary_csv: Path
    logs: tuple[Path, ...]
    plots: tuple[Path, ...]
    results: Path | None = None
    skipped: tuple[CorruptLine, ...] = ()  # corrupt lines of the results file, not counted


class _ProblemLog:
    """What one problem's OMPL log needs, gathered while streaming."""

    __slots__ = ("hosts", "name", "runs", "settings", "time_limit_s", "total_s")

    def __init__(self, name: str) -> None:
        self.name = name
        self.hosts: set[str] = set()
        self.runs: dict[str, list[tuple[int, tuple[object, ...]]]] = defaultdict(list)
        self.settings: dict[str, dict[str, object]] = {}
        self.total_s = 0.0
        self.time_limit_s = 0.0

    def add(self, record: RunRecord) -> None:
        self.runs[record.solver].append((record.key.run, log_row(record)))
        if record.solver not in self.settings:
            self.settings[record.solver] = {"solver": record.key.solver_name, **dict(record.params)}
        self.total_s += record.time_s or 0.0
        if record.host:
            self.hosts.add(record.host)
        self.time_limit_s = max(self.time_limit_s, record.time_limit_s or 0.0)


def write_report(out_dir: str | os.PathLike[str], *, plots: bool = True) -> ReportOutcome:
    """Regenerate the summary tables, the OMPL logs and (``plots``) the figures of ``out_dir``.

    Raises :class:`ConfigError` when ``out_dir`` has no results file.
    """
    out = Path(out_dir)
    store = ResultStore.in_directory(out)
    if not store.path.exists():
        raise ConfigError(f"expected a benchmark directory with {store.path.name}, found none", source=str(out))
    meta = read_meta(out)
    solver_order = [s["label"] for s in meta.get("solvers", []) if isinstance(s, dict) and "label" in s]
    summarizer = Summarizer(solver_order, meta.get("problem_files", []))
    problems: dict[tuple[str, int], _ProblemLog] = {}
    labels = display_labels(store)
    count = 0
    skipped: list[CorruptLine] = []
    for record in store.records(skipped):
        count += 1
        label = labels[(record.solver, record.key.params_json)]
        if label != record.solver:
            record = replace(record, solver=label)
        summarizer.add(record)
        key = (record.key.problem_file, record.key.case)
        if key not in problems:
            problems[key] = _ProblemLog(record.problem)
        problems[key].add(record)

    groups = summarizer.groups()
    md_path = out / "summary.md"
    md_path.write_text(_markdown_header(out, meta, count) + to_markdown(groups), encoding="utf-8")
    csv_path = out / "summary.csv"
    csv_path.write_text(to_csv(groups), encoding="utf-8")
    logs = _write_logs(out / OMPL_DIR, problems, summarizer.solvers(), meta)
    figures: list[Path] = []
    if plots and count:
        from vfopt.bench.plots import write_plots

        figures = write_plots(summarizer, out / PLOTS_DIR)
    files = (md_path, csv_path, *logs, *figures)
    return ReportOutcome(count, files, md_path, csv_path, tuple(logs), tuple(figures), store.path, tuple(skipped))


def display_labels(store: ResultStore) -> dict[tuple[str, str], str]:
    """(label, parameters) -> the name shown in tables, plots and logs.

    The label itself, unless runs under one label have different parameters (a solver's
    default changed between invocations): then each variant gets the differing
    parameters appended, ``sequence-nlp [max_segments=5]``. One streaming pass.
    """
    variants: dict[str, dict[str, dict[str, object]]] = defaultdict(dict)
    for record in store.records():
        variants[record.solver].setdefault(record.key.params_json, dict(record.params))
    out: dict[tuple[str, str], str] = {}
    for label, by_params in variants.items():
        names = sorted({k for params in by_params.values() for k in params})
        differing = [k for k in names if len({repr(p.get(k)) for p in by_params.values()}) > 1]
        for params_json, params in by_params.items():
            if len(by_params) == 1:
                out[(label, params_json)] = label
            else:
                out[(label, params_json)] = f"{label} [{', '.join(f'{k}={params.get(k)}' for k in differing)}]"
    return out


def _markdown_header(out: Path, meta: dict[str, Any], count: int) -> str:
    lines = [f"# Benchmark {out.name}", ""]
    lines.append(f"{count} runs from `{ResultStore.in_directory(out).path.name}`.")
    if meta:
        lines.append(
            f"Base seed {meta.get('seed')}, time limit {meta.get('time_limit_s')} s per run, "
            f"{meta.get('runs')} run(s) per problem and solver; host {meta.get('host')} ({meta.get('cpu')})."
        )
        solvers = meta.get("solvers", [])
        if solvers:
            lines += ["", "| solver | registered name | parameters |", "|---|---|---|"]
            for s in solvers:
                params = ", ".join(f"{k}={v}" for k, v in sorted(dict(s.get("params", {})).items()))
                lines.append(f"| `{s.get('label')}` | {s.get('name')} | {params} |")
    lines += ["", ""]
    return "\n".join(lines)


def _log_names(problems: dict[tuple[str, int], _ProblemLog]) -> dict[tuple[str, int], str]:
    """A name per (problem file, case), for the log file and its OMPL experiment: one token, unique.

    The file's stem (with its folder when two files share a stem), ``-case`` for a set's
    cases; any character OMPL's reader or a file system could trip on (a space) becomes
    ``_``, and a name still taken gets ``~2``, ``~3``, ...
    """
    files = sorted({file for file, _ in problems})
    stems: dict[str, list[str]] = defaultdict(list)
    for file in files:
        stems[Path(file).stem].append(file)
    base = {}
    for stem, group in stems.items():
        for file in group:
            base[file] = stem if len(group) == 1 else f"{Path(file).parent.name}_{stem}"
    cases = defaultdict(set)
    for file, case in problems:
        cases[file].add(case)
    out: dict[tuple[str, int], str] = {}
    taken: set[str] = set()
    for file, case in sorted(problems):
        name = _token(base[file] if cases[file] == {1} else f"{base[file]}-{case}")
        unique, n = name, 1
        while unique in taken:
            n += 1
            unique = f"{name}~{n}"
        taken.add(unique)
        out[(file, case)] = unique
    return out


def _token(text: str) -> str:
    return re.sub(r"[^A-Za-z0-9._+~-]", "_", text) or "_"


def _by_run(item: tuple[int, tuple[object, ...]]) -> int:
    return item[0]


def _write_logs(
    directory: Path, problems: dict[tuple[str, int], _ProblemLog], solver_order: list[str], meta: dict[str, Any]
) -> list[Path]:
    names = _log_names(problems)
    if directory.exists():
        for old in directory.glob("*.log"):
            old.unlink()
    paths = []
    for (file, case), data in sorted(problems.items()):
        planners = [
            PlannerRuns(solver, data.settings[solver], [row for _, row in sorted(data.runs[solver], key=_by_run)])
            for solver in solver_order
            if solver in data.runs
        ]
        experiment = Experiment(
            name=names[(file, case)],  # one token, unique: OMPL's reader keeps the last word of the line
            setup=f"vfopt problem {data.name}: case {case} of {file}\nsolvers: {', '.join(p.name for p in planners)}",
            properties={"problem_file": ("VARCHAR(512)", file), "problem_case": ("INTEGER", case),
                        "problem_name": ("VARCHAR(512)", data.name)},
            host=",".join(sorted(data.hosts)) or str(meta.get("host", "")),  # one token: OMPL reads the last
            date=str(meta.get("started_utc", "")),
            cpu=str(meta.get("cpu", "")),
            seed=int(meta.get("seed", 0) or 0),
            time_limit_s=float(data.time_limit_s),
            total_time_s=float(data.total_s),
            planners=planners,
        )
        paths.append(write_log(directory / f"{names[(file, case)]}.log", experiment))
    return paths
