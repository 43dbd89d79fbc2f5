"""The benchmark loop: every solver on every problem case, N runs each, on an executor.

Runs are enumerated problem case by problem case, each solver, each run index; a run's
seed is :func:`~vfopt.bench.records.derive_seed` of (base seed, problem file and case,
solver and parameters, run index), so a run is the same whether it runs in a clean
benchmark or a resumed one, in whichever worker, on whichever machine. Runs already in
the results file are skipped (resume), and so are runs of other shards
(:class:`~vfopt.bench.partition.Shard`); the others are sent in chunks to the executor of
:mod:`vfopt.bench.executors` (a local process pool, this process, a Dask cluster).
Workers return records; this process is the only writer of the results file and appends
each chunk's records as the chunk comes back, so Ctrl-C or a crash loses only the chunks
in flight. It holds no results, and keeps at most ``2 x slots`` chunks in flight.

A chunk is sized to take about :data:`CHUNK_TARGET_S` in its worker (from the time per
run of the last chunks; single runs until the first chunk is back), at most
:data:`MAX_CHUNK` runs, and small enough near the end that every slot still gets work:
short runs (A*) travel in chunks, so the per-task cost of the executor (a Dask
scheduler's round trip) is spread over many runs, and long runs (OMPL, optimisation) one
at a time, so an interrupt loses little.

A worker process that dies (a crash inside a solver's native code) loses its chunk (in a
local pool, every chunk in flight: the pool breaks and is replaced; on Dask the scheduler
first retries the chunk on other workers itself). The runs of lost chunks are retried one
at a time, each alone in flight, and a run that kills its worker again is recorded with
status ``error``.
"""

from __future__ import annotations

import json
import logging
import math
import os
import platform
import statistics
import sys
import time
from collections import deque
from collections.abc import Callable, Sequence
from concurrent.futures import FIRST_COMPLETED, CancelledError, Future, wait
from dataclasses import dataclass, field
from datetime import datetime, timezone
from pathlib import Path
from typing import Any

from vfopt.bench.config import ProblemCase, SolverConfig
from vfopt.bench.executors import ExecutorKind, ExecutorSpec, Workers, open_workers
from vfopt.bench.partition import Shard
from vfopt.bench.records import RunKey, RunRecord, RunStatus, derive_seed
from vfopt.bench.store import CorruptLine, ResultStore, append_line
from vfopt.bench.worker import ChunkReport, RunTask, run_chunk
from vfopt.errors import ConfigError, VfoptError

logger = logging.getLogger(__name__)

META_FILE = "bench.json"
META_SCHEMA = "vfopt.bench/1"
MAX_CHUNK = 64
CHUNK_TARGET_S = 0.5
DISPATCH_SHARE = 0.05
"""At most this share of a chunk's time goes to the executor's own round trip (near the end of a run)."""
_POLL_S = 0.2


@dataclass(frozen=True, slots=True)
class BenchConfig:
    """How to run: runs per (problem, solver), base seed, local worker processes, time limit, shard.

    ``jobs`` is the size of the local process pool :func:`run_benchmark` opens when it is
    given no executor (0: in this process).
    """

    runs: int = 1
    seed: int = 0
    jobs: int = field(default_factory=lambda: os.cpu_count() or 1)
    time_limit_s: float = 10.0
    shard: Shard = field(default_factory=Shard)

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

    total: int  # runs the benchmark (this shard of it) consists of
    skipped: int  # already in the results file
    ran: int  # run now
    crashed: int  # recorded as errors because their worker process died
    corrupt: tuple[CorruptLine, ...]  # lines set aside before running
    wall_s: float  # of the run loop
    solve_s: float  # summed over runs: time inside Planner.solve
    worker_s: float  # summed over chunks: wall time in the workers
    results_path: Path
    chunks: int = 0  # chunks sent to the executor (retries included)


def enumerate_tasks(
    cases: Sequence[ProblemCase], solvers: Sequence[SolverConfig], config: BenchConfig
) -> list[RunTask]:
    """Every run of the benchmark's shard, with its key and seed, in a fixed order."""
    tasks = []
    for case in cases:
        for solver in solvers:
            for run in range(config.runs):
                seed = derive_seed(config.seed, case.problem_file, case.case, solver.solver_id, run)
                key = RunKey(case.problem_file, case.case, solver.name, solver.params_json, run, seed)
                tasks.append(RunTask(key, case.problem, solver, float(config.time_limit_s)))
    return config.shard.select(tasks, _key)


def _key(task: RunTask) -> RunKey:
    return task.key


def run_benchmark(
    cases: Sequence[ProblemCase],
    solvers: Sequence[SolverConfig],
    out_dir: str | os.PathLike[str],
    config: BenchConfig | None = None,
    *,
    progress: bool | None = None,
    workers: Workers | None = None,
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
        False: none; None (default): a tqdm bar on a terminal, else a progress line on
        stderr now and then (:func:`progress_bar`).
    workers
        An open executor (:func:`vfopt.bench.executors.open_workers`), e.g. a Dask
        cluster; default: a local pool of ``config.jobs`` processes, opened and closed here.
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
    loop = _Loop(store, bar)
    interrupted = False
    try:
        if todo and workers is not None:
            loop.run(workers, todo)
        elif todo:
            with open_workers(ExecutorSpec(ExecutorKind.LOCAL, config.jobs)) as local:
                workers = local
                loop.run(local, todo)
    except KeyboardInterrupt:  # Ctrl-C, or SIGTERM as vfopt bench maps it: say in bench.json what was done
        interrupted = True
        raise
    finally:
        bar(None)
        if interrupted:
            _log_invocation(out, _outcome(tasks, todo, loop, scan, started, store, interrupted), config,
                            started_utc, workers.description if workers else "", interrupted=True)
    outcome = _outcome(tasks, todo, loop, scan, started, store, interrupted)
    _log_invocation(out, outcome, config, started_utc, workers.description if workers else "")
    return outcome


def _outcome(tasks: Sequence[RunTask], todo: Sequence[RunTask], loop: _Loop, scan: Any, started: float,
             store: ResultStore, interrupted: bool) -> BenchOutcome:
    """What the invocation did; interrupted, ``ran`` counts only the runs written."""
    return BenchOutcome(
        total=len(tasks),
        skipped=len(tasks) - len(todo),
        ran=loop.written if interrupted else len(todo),
        crashed=loop.crashed,
        corrupt=scan.corrupt,
        wall_s=time.perf_counter() - started,
        solve_s=loop.solve_s,
        worker_s=loop.worker_s,
        results_path=store.path,
        chunks=loop.chunks,
    )


class _ChunkSizer:
    """Chunks of about CHUNK_TARGET_S of runs, from the time per run of the last few chunks.

    The median over recent chunks, not the mean since the start: a worker's first run of
    each solver builds its lattice (tenfold the time of a later run), which must not keep
    every later chunk small.

    Near the end a chunk is a quarter of a slot's share of what is left, so that every slot
    still gets work, but never so small that the executor's own cost of a chunk (``d``) is
    more than :data:`DISPATCH_SHARE` of the chunk's time: at least ``d / (share * t_run)`` runs.
    ``dispatch_s`` gives ``d``: 0 on the local pool (today's sizes); None (a Dask cluster,
    :meth:`Workers.dispatch_s <vfopt.bench.executors.Workers.dispatch_s>`) learns it from
    the chunks, as the least round trip (sent to collected) less the chunk's time in its
    worker, at no cost to the run (empty probe tasks before the first chunk kept both
    workers idle for four round trips). Through a Dask scheduler (``d`` 15 to 35 ms here) the
    tail of ever smaller chunks cost about 20 ms each in wall time.
    """

    def __init__(self, dispatch_s: float | None = 0.0) -> None:
        self.per_run_s: deque[float] = deque(maxlen=9)
        self.learn = dispatch_s is None
        self.dispatch_s = 0.0 if dispatch_s is None else dispatch_s
        self._least_s = math.inf

    def observe(self, report: ChunkReport, round_trip_s: float | None = None) -> None:
        if report.runs:
            self.per_run_s.append(report.wall_s / report.runs)
        if self.learn and round_trip_s is not None:
            self._least_s = min(self._least_s, max(0.0, round_trip_s - report.wall_s))
            self.dispatch_s = self._least_s

    def size(self, remaining: int, slots: int) -> int:
        balance = math.ceil(remaining / (4 * slots))  # near the end every slot still gets a few chunks
        if not self.per_run_s:
            return 1
        per_run_s = statistics.median(self.per_run_s)
        if per_run_s <= 0:
            return max(1, min(MAX_CHUNK, balance))
        by_time = math.floor(CHUNK_TARGET_S / per_run_s)
        worth_sending = math.ceil(self.dispatch_s / (DISPATCH_SHARE * per_run_s))
        return max(1, min(MAX_CHUNK, by_time, max(balance, worth_sending)))


class _Loop:
    """Sends chunks, writes what comes back, retries what a dying worker took with it."""

    def __init__(self, store: ResultStore, bar: Callable[[int | None], None]) -> None:
        self.store = store
        self.bar = bar
        self.crashed = 0
        self.written = 0  # records appended by this invocation
        self.chunks = 0
        self.solve_s = 0.0
        self.worker_s = 0.0
        self.sent: dict[Future[ChunkReport], float] = {}  # when each chunk in flight was sent

    def run(self, workers: Workers, todo: Sequence[RunTask]) -> None:
        pending: deque[RunTask] = deque(todo)
        suspects: deque[RunTask] = deque()  # runs of lost chunks: each runs alone, so that a crash is its own
        in_flight: dict[Future[ChunkReport], tuple[tuple[RunTask, ...], bool]] = {}
        sizer = _ChunkSizer(workers.dispatch_s())
        fd = self.store.open_append()
        try:
            while pending or suspects or in_flight:
                slots = workers.slots()
                while len(in_flight) < 2 * slots:
                    chunk: tuple[RunTask, ...]
                    if suspects:
                        if in_flight:
                            break
                        chunk, isolated = (suspects.popleft(),), True
                    elif pending and not any(iso for _, iso in in_flight.values()):
                        size = sizer.size(len(pending), slots)
                        chunk, isolated = tuple(pending.popleft() for _ in range(min(size, len(pending)))), False
                    else:
                        break
                    sent = time.perf_counter()
                    future = workers.executor.submit(run_chunk, chunk)
                    in_flight[future] = (chunk, isolated)
                    self.sent[future] = sent
                    self.chunks += 1
                    if isolated:
                        break
                done, _ = wait(in_flight, timeout=_POLL_S, return_when=FIRST_COMPLETED)
                lost = [item for future in done if (item := self._collect(fd, workers, future, in_flight, sizer))]
                if lost and workers.shared_fate:  # a broken pool: whatever else was in flight is gone too
                    for future in [f for f in in_flight if f.done() and f.exception() is None]:
                        self._collect(fd, workers, future, in_flight, sizer)
                    lost += in_flight.values()
                    in_flight.clear()
                    self.sent.clear()
                    workers.restart()
                retried = 0
                for chunk, isolated in lost:
                    if isolated:
                        append_line(fd, _crash_record(chunk[0]).to_line())
                        self.written += 1
                        self.crashed += 1
                        self.bar(1)
                    else:
                        suspects.extend(chunk)
                        retried += len(chunk)
                if retried:
                    logger.warning("a worker process died (%s); retrying %d runs one at a time",
                                   workers.description, retried)
        finally:
            os.close(fd)

    def _collect(
        self,
        fd: int,
        workers: Workers,
        future: Future[ChunkReport],
        in_flight: dict[Future[ChunkReport], tuple[tuple[RunTask, ...], bool]],
        sizer: _ChunkSizer,
    ) -> tuple[tuple[RunTask, ...], bool] | None:
        """Write a finished chunk's records; the chunk when its worker died, else None."""
        item = in_flight.pop(future)
        sent = self.sent.pop(future)
        try:
            report = future.result()
        except CancelledError:  # not by this loop: it cancels only when it stops
            raise VfoptError(f"{workers.description}: a chunk of runs was cancelled (was the connection to the "
                             "scheduler lost?); the finished runs are kept: rerun the command to resume") from None
        except BaseException as exc:
            if workers.lost(exc):
                return item
            raise
        for record in report.records:
            append_line(fd, record.to_line())
            self.written += 1
        self.bar(report.runs)
        sizer.observe(report, time.perf_counter() - sent)
        self.solve_s += report.solve_s
        self.worker_s += report.wall_s
        return None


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


TICK_S = 15.0
"""Without a terminal, a progress line at most this often (and one at the end)."""


def progress_bar(total: int, initial: int = 0, enabled: bool | None = None) -> Callable[[int | None], None]:
    """update(n) advances by n runs; update(None) closes. Shared with the experiment scripts.

    On a terminal with tqdm: a bar on stderr. Otherwise (a log file, a pipe, no tqdm) one
    line on stderr at most every :data:`TICK_S`, ``vfopt: 40 of 90 runs (44 %), 61 s, about
    76 s left``, so a long run is never silent. ``enabled`` False: nothing; None: as said.
    """
    if enabled is False or total <= 0:
        return lambda n: None
    if sys.stderr.isatty():
        try:
            from tqdm import tqdm
        except ImportError:
            logger.info("no progress bar: tqdm is not installed (pip install 'vfopt[progress]')")
        else:
            bar = tqdm(total=total, initial=initial, unit="run", file=sys.stderr, dynamic_ncols=True, smoothing=0.1)

            def update(n: int | None) -> None:
                if n is None:
                    bar.close()
                elif n:
                    bar.update(n)

            return update
    return _Ticker(total, initial).update


class _Ticker:
    """Progress as a line now and then, for a stderr that is not a terminal."""

    def __init__(self, total: int, initial: int) -> None:
        self.total, self.done, self.initial = total, initial, initial
        self.started = self.last = time.monotonic()

    def update(self, n: int | None) -> None:
        now = time.monotonic()
        if n:
            self.done += n
        final = n is None
        if (final and now - self.started >= TICK_S) or (not final and now - self.last >= TICK_S):
            self.last = now
            elapsed = now - self.started
            rate = (self.done - self.initial) / elapsed if elapsed > 0 else 0.0
            left = f", about {(self.total - self.done) / rate:.0f} s left" if rate > 0 and not final else ""
            sys.stderr.write(f"vfopt: {self.done} of {self.total} runs ({100 * self.done / self.total:.0f} %), "
                             f"{elapsed:.0f} s{left}\n")
            sys.stderr.flush()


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
    dump_meta(out, meta)


def _log_invocation(
    out: Path, outcome: BenchOutcome, config: BenchConfig, started_utc: str, executor: str,
    *, interrupted: bool = False,
) -> None:
    """Append this invocation to bench.json; an interrupted one too (``interrupted``, ``ran`` = runs written)."""
    meta = read_meta(out)
    meta.setdefault("invocations", []).append(
        {
            "started_utc": started_utc,
            "interrupted": interrupted,
            "jobs": config.jobs,
            "executor": executor,
            "shard": str(config.shard),
            "chunks": outcome.chunks,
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
    dump_meta(out, meta)


def dump_meta(out: Path, meta: dict[str, Any]) -> None:
    """Write ``out/bench.json`` (atomically: a temporary file, then a rename)."""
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
