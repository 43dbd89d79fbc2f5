"""What a worker process does: solve, measure, return one record per run.

Workers write nothing: :func:`run_chunk` returns the chunk's records and the parent
(:mod:`vfopt.bench.runner`) is the only writer of the results file, so the same code
runs in a local process pool, in this process, or on a Dask worker on another machine.
A task carries everything a run needs (the problem itself, the solver's factory and
parameters, the key), so a worker never reads problem files or the registry. Each worker
process keeps one planner per solver configuration (:func:`_planner`), as a user solving
many problems with one planner would. Lattices are shared by every planner of the process
(and kept on disk across processes, :mod:`vfopt.planning.lattice_cache`), so only the first
run on a grid of a worker without a disk cache pays for building one. A seeded solver gets each run's
seed through the planner's ``reseeded`` (a copy sharing the lattice cache), see
:func:`_planner_for`.
"""

from __future__ import annotations

import math
import os
import platform
import sys
import time
from collections.abc import Sequence
from dataclasses import dataclass
from functools import lru_cache, partial

from vfopt.bench.config import SolverConfig
from vfopt.bench.records import RunKey, RunRecord, RunStatus
from vfopt.planning.base import Budget, Planner, PlanResult
from vfopt.problem import Problem

_RSS_UNIT_MB = 1.0 / 1024.0 if sys.platform != "darwin" else 1.0 / (1024.0 * 1024.0)  # KiB on Linux, bytes on macOS


@dataclass(frozen=True, slots=True)
class RunTask:
    """One run: its key, the problem, the solver configuration, the time limit."""

    key: RunKey
    problem: Problem
    solver: SolverConfig
    time_limit_s: float


@dataclass(frozen=True, slots=True)
class ChunkReport:
    """A chunk's records, and what it cost in its worker: wall time in all, and inside ``solve``."""

    records: tuple[RunRecord, ...]
    wall_s: float
    solve_s: float

    @property
    def runs(self) -> int:
        return len(self.records)


def peak_rss_mb() -> float | None:
    """This process's peak resident set size so far (MB); None where :mod:`resource` is missing (Windows)."""
    try:
        import resource
    except ImportError:
        return None
    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss * _RSS_UNIT_MB


def factory_id(factory: object) -> tuple[object, ...]:
    """What identifies a factory across pickling: its qualified name (and a partial's arguments)."""
    if isinstance(factory, partial):
        return (factory_id(factory.func), factory.args, tuple(sorted(factory.keywords.items())))
    return (getattr(factory, "__module__", None), getattr(factory, "__qualname__", repr(factory)))


@lru_cache(maxsize=64)
def _cached_planner(solver: SolverConfig, factory: tuple[object, ...]) -> Planner:
    return solver.create(0)


def _planner(solver: SolverConfig) -> Planner:
    """One planner per configuration (name, parameters, factory) and process; seeds are set per run."""
    return _cached_planner(solver, factory_id(solver.factory))


def _planner_for(solver: SolverConfig, seed: int) -> Planner:
    """The worker's planner for ``solver``, with ``seed`` when the solver is seeded.

    A planner with a ``reseeded(seed)`` method (the OMPL planners) gives a copy with the new
    seed that shares its lattice cache; any other seeded planner is created afresh.
    """
    planner = _planner(solver)
    if not solver.seeded:
        return planner
    reseeded = getattr(planner, "reseeded", None)
    return reseeded(seed) if callable(reseeded) else solver.create(seed)


def execute(task: RunTask) -> RunRecord:
    """Solve one task and measure it; a solver that raises gives status ``error``."""
    entered = time.perf_counter()
    key, solver = task.key, task.solver
    result: PlanResult | None = None
    message = ""
    solve_s = 0.0
    try:
        planner = _planner_for(solver, key.seed)
        budget = Budget(time_s=task.time_limit_s)
        started = time.perf_counter()
        try:
            result = planner.solve(task.problem, budget)
        finally:
            solve_s = time.perf_counter() - started
    except Exception as exc:  # a solver that raises is a result of the benchmark, not its end
        message = f"{type(exc).__name__}: {exc}"
    common = {
        "key": key,
        "problem": task.problem.name,
        "solver": solver.label,
        "params": dict(solver.params),
        "time_s": solve_s,
        "time_limit_s": task.time_limit_s,
        "peak_rss_mb": peak_rss_mb(),
        "pid": os.getpid(),
        "host": platform.node(),
    }
    if result is None:
        return RunRecord(status=RunStatus.ERROR, message=message, solver_time_s=None,
                         overhead_s=time.perf_counter() - entered - solve_s, **common)  # type: ignore[arg-type]
    goal_error_m: float | None = None
    turns_error: int | None = None
    if result.waypoints:
        end = result.waypoints[-1].configuration.state
        goal = task.problem.goal
        goal_error_m = math.hypot(end.d_left_m - goal.d_left_m, end.d_right_m - goal.d_right_m)
        turns = (end.quarter_turns - goal.quarter_turns) % 4
        turns_error = min(turns, 4 - turns)
    stats = result.stats
    calls = getattr(result, "nlp_solves", None)  # the optimization planners count their NLP solves
    metrics = result.metrics if result.waypoints else None
    return RunRecord(
        status=RunStatus.of(result.status),
        message=result.message,
        solver_time_s=stats.time_s,
        cost=result.cost if result.waypoints else None,
        path_length_m=metrics.path_length_m if metrics else None,
        switches=metrics.switches if metrics else None,
        actions=metrics.actions if metrics else None,
        rotations=metrics.rotations if metrics else None,
        expansions=stats.expansions,
        generated=stats.generated,
        optimizer_calls=calls if isinstance(calls, int) else None,
        goal_error_m=goal_error_m,
        goal_turns_error=turns_error,
        suboptimality_bound=result.suboptimality_bound,
        solutions=tuple((x.time_s, x.cost, x.bound) for x in result.solutions),
        overhead_s=time.perf_counter() - entered - solve_s,
        **common,  # type: ignore[arg-type]
    )


def run_chunk(tasks: Sequence[RunTask]) -> ChunkReport:
    """Run ``tasks`` in order; their records, for the parent to write."""
    started = time.perf_counter()
    records = tuple(execute(task) for task in tasks)
    solve_s = sum(record.time_s or 0.0 for record in records)
    return ChunkReport(records, time.perf_counter() - started, solve_s)
