"""The benchmark loop: every solver on every problem case, N runs each, in worker processes.

Runs are enumerated problem case by problem case, each solver, each run index; a run's
seed is :func:`~vfopt.bench.records.derive_seed` of (base seed, problem file and case,
solver and parameters, run index), so a run is the same whether it runs in a clean
benchmark or a resumed one, in whichever worker. Runs already in the results file are
skipped (resume); the others are sent, in small chunks, to a
``concurrent.futures.ProcessPoolExecutor``. Workers append each run's line to the results
file as the run finishes (:mod:`vfopt.bench.worker`), so Ctrl-C or a crash loses only
the runs in progress. The parent holds no results: it counts new lines for the progress
bar and keeps at most ``2 x jobs`` chunks in flight.

A worker process that dies (a crash inside a solver's native code) breaks the pool: the
unfinished runs of the chunks in flight are then retried one at a time in a new pool, and
a run that kills its worker again is recorded with status ``error``.

``jobs = 0`` runs everything in the calling process (no pool; for debugging and tests).
"""

from __future__ import annotations

import json
import logging
import math
import os
import platform
import signal
import sys
import time
from collections import deque
from collections.abc import Callable, Iterator, Sequence
from concurrent.futures import FIRST_COMPLETED, Future, ProcessPoolExecutor, wait
from concurrent.futures.process import BrokenProcessPool
from dataclasses import dataclass, field
from datetime import datetime, timezone
from pathlib import Path
from typing import Any

from vfopt.bench.config import ProblemCase, SolverConfig
from vfopt.bench.records import RunKey, RunRecord, RunStatus, derive_seed
from vfopt.bench.store import CorruptLine, ResultStore, append_line
from vfopt.bench.worker import ChunkReport, RunTask, run_chunk
from vfopt.errors import ConfigError

logger = logging.getLogger(__name__)

META_FILE = "bench.json"
META_SCHEMA = "vfopt.bench/1"
_MAX_CHUNK = 16
_POLL_S = 0.2


@dataclass(frozen=True, slots=True)
class BenchConfig:
    """How to run: runs per (problem, solver), base seed, worker processes, time limit per run."""

    runs: int = 1
    seed: int = 0
    jobs: int = field(default_factory=lambda: os.cpu_count() or 1)
    time_limit_s: float = 10.0

    def __post_init__(self) -> None:
        if isinstance(self.runs, bool) or not isinstance(self.runs, int) or self.runs < 1:
            raise ConfigError(f"expected an integer number of runs >= 1, found {self.runs!r}", source="--runs")
        if isinstance(self.seed, bool) or not isinstance(self.seed, int) or self.seed < 0:
            raise ConfigError(f"expected an integer seed >= 0, found {self.seed!r}", source="--seed")
        if isinstance(self.jobs, bool) or not isinstance(self.jobs, int) or self.jobs < 0:
            raise ConfigError(f"expected an integer number of jobs >= 0, found {self.jobs!r}", source="--jobs")
        if not (isinstance(self.time_limit_s, int | float) and math.isfinite(self.time_limit_s)
                and self.time_limit_s > 0):
            raise ConfigError(f"expected a time limit > 0 s, found {self.time_limit_s!r}", source="--time-limit")


@dataclass(frozen=True, slots=True)
class BenchOutcome:
    """What one invocation did."""

    total: int  # runs the benchmark consists of
    skipped: int  # already in the results file
    ran: int  # run now
    crashed: int  # recorded as errors because their worker process died
    corrupt: tuple[CorruptLine, ...]  # lines set aside before running
    wall_s: float  # of the run loop
    solve_s: float  # summed over runs: time inside Planner.solve
    worker_s: float  # summed over chunks: wall time in the workers
    results_path: Path


def enumerate_tasks(
    cases: Sequence[ProblemCase], solvers: Sequence[SolverConfig], config: BenchConfig
) -> list[RunTask]:
    """Every run of the benchmark, with its key and seed, in a fixed order."""
    tasks = []
    for case in cases:
        for solver in solvers:
            for run in range(config.runs):
                seed = derive_seed(config.seed, case.problem_file, case.case, solver.solver_id, run)
                key = RunKey(case.problem_file, case.case, solver.name, solver.params_json, run, seed)
                tasks.append(RunTask(key, case.problem, solver, float(config.time_limit_s)))
    return tasks


def run_benchmark(
    cases: Sequence[ProblemCase],
    solvers: Sequence[SolverConfig],
    out_dir: str | os.PathLike[str],
    config: BenchConfig | None = None,
    *,
    progress: bool | None = None,
) -> BenchOutcome:
    """Run every solver on every case ``config.runs`` times; results go to ``out_dir/results.jsonl``.

    Parameters
    ----------
    cases, solvers
        From :func:`vfopt.bench.config.load_cases` and :func:`~vfopt.bench.config.parse_solvers`.
    out_dir
        Created if needed. Holds ``results.jsonl`` (appended) and ``bench.json`` (the
        configuration and a line per invocation).
    progress
        Show a tqdm progress bar on stderr; default: when stderr is a terminal (and tqdm
        is installed).
    """
    config = config or BenchConfig()
    if not solvers:
        raise ConfigError("expected at least one solver, found none", source="--solvers")
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    store = ResultStore.in_directory(out)
    scan = store.prepare()
    tasks = enumerate_tasks(cases, solvers, config)
    todo = [t for t in tasks if t.key not in scan.finished]
    _write_meta(out, cases, solvers, config)
    started_utc = datetime.now(timezone.utc).isoformat(timespec="seconds")
    started = time.perf_counter()
    bar = progress_bar(len(tasks), len(tasks) - len(todo), progress)
    reports: list[ChunkReport] = []
    crashed = 0
    try:
        if config.jobs == 0:
            for chunk in _chunks(todo, 1):
                reports.append(run_chunk(str(store.path), chunk))
                bar(len(chunk))
        elif todo:
            crashed = _run_pool(store, todo, config.jobs, reports, bar)
    finally:
        bar(None)
    wall_s = time.perf_counter() - started
    outcome = BenchOutcome(
        total=len(tasks),
        skipped=len(tasks) - len(todo),
        ran=len(todo),
        crashed=crashed,
        corrupt=scan.corrupt,
        wall_s=wall_s,
        solve_s=sum(r.solve_s for r in reports),
        worker_s=sum(r.wall_s for r in reports),
        results_path=store.path,
    )
    _log_invocation(out, outcome, config, started_utc)
    return outcome


def _chunks(tasks: Sequence[RunTask], size: int) -> Iterator[tuple[RunTask, ...]]:
    for i in range(0, len(tasks), size):
        yield tuple(tasks[i : i + size])


def _ignore_sigint() -> None:
    """Worker initializer: Ctrl-C reaches the parent, which stops the workers itself."""
    signal.signal(signal.SIGINT, signal.SIG_IGN)


def _stop_workers(pool: ProcessPoolExecutor) -> None:
    terminate = getattr(pool, "terminate_workers", None)  # Python >= 3.14
    if callable(terminate):
        terminate()
    else:
        for process in list(getattr(pool, "_processes", {}).values()):
            process.terminate()
    pool.shutdown(wait=False, cancel_futures=True)


def _run_pool(
    store: ResultStore,
    todo: Sequence[RunTask],
    jobs: int,
    reports: list[ChunkReport],
    bar: Callable[[int | None], None],
) -> int:
    """The process-pool loop; returns how many runs were recorded as crashed."""
    size = max(1, min(_MAX_CHUNK, math.ceil(len(todo) / (jobs * 8))))
    queue: deque[tuple[tuple[RunTask, ...], bool]] = deque((chunk, False) for chunk in _chunks(todo, size))
    path = str(store.path)
    tail = _LineCounter(store.path)
    crashed = 0
    pool = ProcessPoolExecutor(max_workers=jobs, initializer=_ignore_sigint)
    in_flight: dict[Future[ChunkReport], tuple[tuple[RunTask, ...], bool]] = {}
    try:
        while queue or in_flight:
            while queue and len(in_flight) < 2 * jobs:
                chunk, isolated = queue[0]
                if in_flight and (isolated or any(iso for _, iso in in_flight.values())):
                    break  # a suspect run runs alone, so that a crash is its own
                queue.popleft()
                in_flight[pool.submit(run_chunk, path, chunk)] = (chunk, isolated)
                if isolated:
                    break
            done, _ = wait(in_flight, timeout=_POLL_S, return_when=FIRST_COMPLETED)
            bar(tail.new_lines())
            broken = False
            for future in done:
                try:
                    reports.append(future.result())
                except BrokenProcessPool:
                    broken = True
                    continue
                del in_flight[future]
            if not broken:
                continue
            finished = store.scan()[0].finished
            retry: list[tuple[tuple[RunTask, ...], bool]] = []
            fd = store.open_append()
            try:
                for chunk, isolated in in_flight.values():
                    for task in chunk:
                        if task.key in finished:
                            continue
                        if isolated:
                            append_line(fd, _crash_record(task).to_line())
                            crashed += 1
                        else:
                            retry.append(((task,), True))
            finally:
                os.close(fd)
            in_flight.clear()
            pool.shutdown(wait=False, cancel_futures=True)
            queue.extendleft(reversed(retry))
            logger.warning("a worker process died; retrying %d unfinished runs one at a time", len(retry))
            pool = ProcessPoolExecutor(max_workers=jobs, initializer=_ignore_sigint)
        bar(tail.new_lines())
    except BaseException:
        _stop_workers(pool)
        raise
    pool.shutdown(wait=True)
    return crashed


def _crash_record(task: RunTask) -> RunRecord:
    return RunRecord(
        key=task.key,
        problem=task.problem.name,
        solver=task.solver.label,
        params=dict(task.solver.params),
        status=RunStatus.ERROR,
        message="the worker process died during this run (a crash in the solver's native code?)",
        time_s=None,
        solver_time_s=None,
        time_limit_s=task.time_limit_s,
    )


class _LineCounter:
    """Counts lines appended to a file since the last call (for the progress bar)."""

    def __init__(self, path: Path) -> None:
        self.path = path
        self.offset = path.stat().st_size if path.exists() else 0

    def new_lines(self) -> int:
        try:
            with self.path.open("rb") as f:
                f.seek(self.offset)
                data = f.read()
        except FileNotFoundError:
            return 0
        self.offset += len(data)
        return data.count(b"\n")


def progress_bar(total: int, initial: int = 0, enabled: bool | None = None) -> Callable[[int | None], None]:
    """update(n) advances by n runs; update(None) closes. A no-op without tqdm or a terminal
    (``enabled`` None: when stderr is a terminal). Shared with the experiment scripts."""
    if enabled is None:
        enabled = sys.stderr.isatty()
    if not enabled:
        return lambda n: None
    try:
        from tqdm import tqdm
    except ImportError:
        logger.info("no progress bar: tqdm is not installed (pip install 'vfopt[progress]')")
        return lambda n: None
    bar = tqdm(total=total, initial=initial, unit="run", file=sys.stderr, dynamic_ncols=True, smoothing=0.1)

    def update(n: int | None) -> None:
        if n is None:
            bar.close()
        elif n:
            bar.update(n)

    return update


# ---------------------------------------------------------------------------------------
# bench.json: the configuration and one line per invocation
# ---------------------------------------------------------------------------------------


def read_meta(out_dir: str | os.PathLike[str]) -> dict[str, Any]:
    """``bench.json`` of a benchmark directory, or {} when it has none (or it is unreadable)."""
    path = Path(out_dir) / META_FILE
    try:
        data = json.loads(path.read_text(encoding="utf-8"))
    except (OSError, ValueError):
        return {}
    return data if isinstance(data, dict) else {}


def _write_meta(out: Path, cases: Sequence[ProblemCase], solvers: Sequence[SolverConfig], config: BenchConfig) -> None:
    meta = read_meta(out)
    previous = meta.get("solvers", [])
    labels = [s["label"] for s in previous if isinstance(s, dict) and "label" in s]
    merged = list(previous) + [
        {"label": s.label, "name": s.name, "params": dict(s.params)} for s in solvers if s.label not in labels
    ]
    files = list(meta.get("problem_files", []))
    files += [f for f in dict.fromkeys(c.problem_file for c in cases) if f not in files]
    if meta.get("time_limit_s") not in (None, config.time_limit_s):
        logger.warning(
            "%s: earlier runs used a time limit of %s s, this invocation %s s; finished runs are kept as they are",
            out / META_FILE, meta["time_limit_s"], config.time_limit_s,
        )
    meta.update(
        schema=META_SCHEMA,
        solvers=merged,
        problem_files=files,
        runs=config.runs,
        seed=config.seed,
        time_limit_s=config.time_limit_s,
        jobs=config.jobs,
        host=platform.node(),
        cpu=_cpu_info(),
    )
    meta.setdefault("started_utc", datetime.now(timezone.utc).isoformat(timespec="seconds"))
    meta.setdefault("invocations", [])
    _dump_meta(out, meta)


def _log_invocation(out: Path, outcome: BenchOutcome, config: BenchConfig, started_utc: str) -> None:
    meta = read_meta(out)
    meta.setdefault("invocations", []).append(
        {
            "started_utc": started_utc,
            "jobs": config.jobs,
            "total": outcome.total,
            "skipped": outcome.skipped,
            "ran": outcome.ran,
            "crashed": outcome.crashed,
            "corrupt_lines": len(outcome.corrupt),
            "wall_s": round(outcome.wall_s, 6),
            "solve_s": round(outcome.solve_s, 6),
            "worker_s": round(outcome.worker_s, 6),
        }
    )
    _dump_meta(out, meta)


def _dump_meta(out: Path, meta: dict[str, Any]) -> None:
    tmp = out / (META_FILE + ".tmp")
    tmp.write_text(json.dumps(meta, indent=1, sort_keys=True) + "\n", encoding="utf-8")
    os.replace(tmp, out / META_FILE)


def _cpu_info() -> str:
    model = platform.processor() or platform.machine()
    try:
        with open("/proc/cpuinfo", encoding="utf-8") as f:
            for line in f:
                if line.startswith("model name"):
                    model = line.split(":", 1)[1].strip()
                    break
    except OSError:
        pass
    return f"{model}; {os.cpu_count()} CPUs; Python {platform.python_version()} on {platform.system()}"
