"""The benchmark runner: solver lists, problem loading, seeds, errors, crashes, resume."""

from __future__ import annotations

import json
import os
from collections.abc import Mapping
from pathlib import Path

import pytest

from vfopt.bench.config import ProblemCase, load_cases, parse_solvers
from vfopt.bench.records import RunStatus, derive_seed
from vfopt.bench.runner import BenchConfig, enumerate_tasks, read_meta, run_benchmark
from vfopt.bench.store import ResultStore
from vfopt.errors import ConfigError, UnknownNameError
from vfopt.model import FingerState
from vfopt.planning.base import Budget, PlanResult, PlanStatus
from vfopt.planning.registry import REGISTRY, ParamSpec, Registry, SolverSpec
from vfopt.problem import Problem

ROOT = Path(__file__).resolve().parents[2]
FIG4 = Problem(FingerState(0.070, 0.075, 3), FingerState(0.12, 0.12, 0), name="fig4")
FIG5 = Problem(FingerState(0.07, 0.07, 0), FingerState(0.12, 0.12, 0), name="fig5")
CASES = [
    ProblemCase("mem/fig4.toml", 1, FIG4),
    ProblemCase("mem/fig5.toml", 1, FIG5),
    ProblemCase("mem/pair.toml", 1, Problem(FingerState(0.08, 0.09, 0), FingerState(0.10, 0.11, 1), name="pair-1")),
    ProblemCase("mem/pair.toml", 2, Problem(FingerState(0.11, 0.09, 2), FingerState(0.09, 0.10, 2), name="pair-2")),
]


class _Wrapped:
    """Test planners: wastar-smooth, except where they misbehave on purpose."""

    def __init__(self, name: str, **params: object) -> None:
        self.name = name
        self._params = dict(params)
        self._inner = REGISTRY.create("wastar-smooth")

    @property
    def params(self) -> Mapping[str, object]:
        return dict(self._params)

    def solve(self, problem: Problem, budget: Budget | None = None) -> PlanResult:
        return self._inner.solve(problem, budget)


class Boom(_Wrapped):
    def solve(self, problem: Problem, budget: Budget | None = None) -> PlanResult:
        if problem.name == "fig5":
            raise ValueError(f"boom on {problem.name}")
        return super().solve(problem, budget)


class Crash(_Wrapped):
    def solve(self, problem: Problem, budget: Budget | None = None) -> PlanResult:
        if problem.name == "pair-1":
            os._exit(3)  # a segfault in native code, as far as the pool can tell
        return super().solve(problem, budget)


class Seeded(_Wrapped):
    def __init__(self, name: str, *, seed: int = 0, step: int = 1) -> None:
        super().__init__(name, seed=seed, step=step)
        self.seed = seed

    def solve(self, problem: Problem, budget: Budget | None = None) -> PlanResult:
        return PlanResult(PlanStatus.INFEASIBLE, f"seed {self.seed}", self.name, self.params)


TEST_REGISTRY = Registry(
    [
        *(REGISTRY.spec(n) for n in ("astar", "wastar-smooth")),
        SolverSpec("boom", "raises on fig5", Boom),
        SolverSpec("crash", "kills its process on pair-1", Crash),
        SolverSpec("seeded", "reports its seed", Seeded,
                   (ParamSpec("seed", int, 0, "seed", 0.0), ParamSpec("step", int, 1, "unused", 1.0))),
    ]
)


def outcomes(path: Path) -> dict[tuple[object, ...], tuple[object, ...]]:
    """What must not depend on the order of runs, the worker or the clock."""
    return {
        (r.key.problem_file, r.key.case, r.solver, r.key.run, r.key.seed): (
            r.status, r.message, r.cost, r.actions, r.switches, r.expansions, r.path_length_m,
        )
        for r in ResultStore(path).records()
    }


# -- solver lists ---------------------------------------------------------------------


def test_solver_items_names_parameters_and_presets() -> None:
    configs = parse_solvers(f"astar,wastar:epsilon=3:heuristic=shift,{ROOT / 'solvers' / 'paper.toml'}")
    assert [c.name for c in configs] == ["astar", "wastar", "wastar-smooth"]
    assert configs[1].label == "wastar:epsilon=3:heuristic=shift"
    assert dict(configs[1].params)["epsilon"] == 3.0 and dict(configs[1].params)["heuristic"] == "shift"
    assert dict(configs[2].params)["beta"] == 0.1  # the preset's value
    assert not configs[0].seeded and parse_solvers("ompl-rrt")[0].seeded
    assert "seed" not in dict(parse_solvers("ompl-rrt")[0].params)


@pytest.mark.parametrize(
    ("text", "error", "match"),
    [
        ("astar,wastar-smoth", UnknownNameError, r"unknown solver 'wastar-smoth'; did you mean 'wastar-smooth'\?"),
        ("astar:epsilon=2", UnknownNameError, "solver 'astar' has no parameter 'epsilon'"),
        ("wastar:epsilon=0.5", ConfigError, r"epsilon: expected a value >= 1, found 0.5"),
        ("wastar:epsilon", ConfigError, "expected NAME:KEY=VALUE, found 'wastar:epsilon'"),
        ("astar,,wastar", ConfigError, "expected a comma-separated list of solvers"),
        ("astar,astar:step_cm=0.1", ConfigError, "expected each solver configuration once"),
        ("ompl-rrt:seed=3", ConfigError, "the benchmark sets each run's seed"),
        ("ompl-sst", ConfigError, "solver 'ompl-sst' is not available: .*cannot construct control.SST"),
    ],
)
def test_bad_solver_lists_stop_before_any_run(text: str, error: type[Exception], match: str) -> None:
    if "ompl" in text:
        pytest.importorskip("ompl")
    with pytest.raises(error, match=match):
        parse_solvers(text)


# -- problems -------------------------------------------------------------------------


def test_problem_files_and_directories_expand_into_cases_and_failures_are_reported(tmp_path: Path) -> None:
    (tmp_path / "good.toml").write_text("[start]\nd_left_cm = 7\nd_right_cm = 7\n[goal]\nd_left_cm = 9\n"
                                        "d_right_cm = 9\n", encoding="utf-8")
    (tmp_path / "bad.toml").write_text("[start]\nd_left_cm = 'seven'\n", encoding="utf-8")
    empty = tmp_path / "empty"
    empty.mkdir()
    cases, failures = load_cases([ROOT / "problems" / "table2_task1.toml", tmp_path, empty, tmp_path / "none.toml"])
    assert [(Path(c.problem_file).name, c.case) for c in cases] == [
        *(("table2_task1.toml", i) for i in range(1, 6)), ("good.toml", 1),
    ]
    reasons = {Path(f.problem_file).name: f.reason for f in failures}
    assert reasons["bad.toml"] == "start.d_left_cm: expected a number (cm), found the string 'seven'"
    assert reasons["empty"] == "expected problem files (*.toml), found none"
    assert reasons["none.toml"] == "expected a problem file (TOML), found no such file"


# -- running --------------------------------------------------------------------------


def test_every_run_is_recorded_with_its_measures(tmp_path: Path) -> None:
    solvers = parse_solvers("astar,wastar-smooth")
    outcome = run_benchmark(CASES, solvers, tmp_path, BenchConfig(runs=2, seed=5, jobs=0), progress=False)
    assert (outcome.total, outcome.skipped, outcome.ran) == (16, 0, 16)
    records = list(ResultStore(outcome.results_path).records())
    assert len(records) == 16
    for r in records:
        assert r.status is RunStatus.EXACT and r.success
        assert r.time_s is not None and r.solver_time_s is not None and 0 < r.solver_time_s <= r.time_s
        assert r.cost and r.path_length_m and r.actions and r.expansions and r.generated
        assert r.goal_error_m is not None and r.goal_error_m < 0.001 and r.goal_turns_error == 0
        assert r.peak_rss_mb and r.peak_rss_mb > 10 and r.memory_mb is None  # no longer measured: it meant nothing
        assert r.key.seed == derive_seed(5, r.key.problem_file, r.key.case, r.key.solver_id, r.key.run)
    meta = read_meta(tmp_path)
    assert [s["label"] for s in meta["solvers"]] == ["astar", "wastar-smooth"]
    last = meta["invocations"][-1]
    assert last["ran"] == 16 and meta["seed"] == 5 and last["interrupted"] is False


def test_seeded_solvers_get_each_runs_derived_seed(tmp_path: Path) -> None:
    solvers = parse_solvers("seeded", TEST_REGISTRY)
    config = BenchConfig(runs=3, seed=9, jobs=0)
    run_benchmark(CASES[:2], solvers, tmp_path, config, progress=False)
    records = list(ResultStore.in_directory(tmp_path).records())
    assert sorted(r.message for r in records) == sorted(f"seed {t.key.seed}" for t in
                                                       enumerate_tasks(CASES[:2], solvers, config))
    assert len({r.key.seed for r in records}) == 6
    assert all("seed" not in r.params for r in records)


def test_a_solver_that_raises_is_an_error_record_and_the_rest_runs(tmp_path: Path) -> None:
    solvers = parse_solvers("boom,astar", TEST_REGISTRY)
    outcome = run_benchmark(CASES, solvers, tmp_path, BenchConfig(jobs=0), progress=False)
    records = {(r.problem, r.solver): r for r in ResultStore(outcome.results_path).records()}
    assert len(records) == 8
    failed = records[("fig5", "boom")]
    assert failed.status is RunStatus.ERROR and failed.message == "ValueError: boom on fig5"
    assert failed.cost is None and failed.time_s is not None
    assert all(r.status is RunStatus.EXACT for k, r in records.items() if k != ("fig5", "boom"))


def test_a_run_that_kills_its_worker_is_an_error_record_and_the_rest_runs(tmp_path: Path) -> None:
    solvers = parse_solvers("crash,wastar-smooth", TEST_REGISTRY)
    outcome = run_benchmark(CASES, solvers, tmp_path, BenchConfig(jobs=1), progress=False)
    assert outcome.crashed == 1
    records = {(r.problem, r.solver): r for r in ResultStore(outcome.results_path).records()}
    assert len(records) == 8
    crashed = records[("pair-1", "crash")]
    assert crashed.status is RunStatus.ERROR and "worker process died" in crashed.message
    assert all(r.status is RunStatus.EXACT for k, r in records.items() if k != ("pair-1", "crash"))


def test_resume_runs_only_what_is_missing_and_equals_a_clean_run(tmp_path: Path) -> None:
    solvers = parse_solvers("astar,wastar:epsilon=3")
    config = BenchConfig(runs=2, seed=1, jobs=0)
    clean = tmp_path / "clean"
    run_benchmark(CASES, solvers, clean, config, progress=False)
    partial = tmp_path / "partial"
    partial.mkdir()
    lines = (clean / "results.jsonl").read_bytes().splitlines(keepends=True)
    kept = lines[::3]
    (partial / "results.jsonl").write_bytes(b"".join(kept) + lines[4][:40])  # and an interrupted write
    outcome = run_benchmark(CASES, solvers, partial, config, progress=False)
    assert outcome.skipped == len(kept) and outcome.ran == 16 - len(kept)
    assert len(outcome.corrupt) == 1
    assert outcomes(partial / "results.jsonl") == outcomes(clean / "results.jsonl")
    again = run_benchmark(CASES, solvers, partial, config, progress=False)
    assert (again.ran, again.skipped) == (0, 16)
    assert len(list(ResultStore.in_directory(partial).records())) == 16


def test_parallel_and_in_process_runs_agree(tmp_path: Path) -> None:
    solvers = parse_solvers("astar,wastar-smooth")
    config = BenchConfig(runs=1, seed=2, jobs=2)
    run_benchmark(CASES, solvers, tmp_path / "pool", config, progress=False)
    run_benchmark(CASES, solvers, tmp_path / "here", BenchConfig(runs=1, seed=2, jobs=0), progress=False)
    assert outcomes(tmp_path / "pool" / "results.jsonl") == outcomes(tmp_path / "here" / "results.jsonl")
    pids = {json.loads(line)["pid"] for line in (tmp_path / "pool" / "results.jsonl").read_text().splitlines()}
    assert os.getpid() not in pids


@pytest.mark.parametrize(
    ("kwargs", "match"),
    [
        ({"runs": 0}, "--runs: expected an integer number of runs >= 1, found 0"),
        ({"seed": -1}, "--seed: expected an integer seed >= 0, found -1"),
        ({"jobs": -2}, "--jobs: expected an integer number of jobs >= 0, found -2"),
        ({"time_limit_s": 0.0}, "--time-limit: expected a time limit > 0 s, found 0.0"),
    ],
)
def test_bad_bench_settings(kwargs: dict[str, object], match: str) -> None:
    with pytest.raises(ConfigError, match=match):
        BenchConfig(**kwargs)  # type: ignore[arg-type]


def _sizes_until_done(sizer: object, total: int, per_run_s: float, slots: int = 2) -> list[int]:
    """The chunk sizes the runner would send for ``total`` runs of ``per_run_s`` each."""
    from types import SimpleNamespace

    sizes, remaining = [], total
    while remaining:
        size = min(sizer.size(remaining, slots), remaining)  # type: ignore[attr-defined]
        sizes.append(size)
        remaining -= size
        sizer.observe(SimpleNamespace(runs=size, wall_s=size * per_run_s))  # type: ignore[attr-defined]
    return sizes


def test_chunks_grow_to_spread_the_executors_round_trip_and_the_local_pool_keeps_its_sizes() -> None:
    from vfopt.bench.runner import CHUNK_TARGET_S, DISPATCH_SHARE, MAX_CHUNK, _ChunkSizer

    local = _sizes_until_done(_ChunkSizer(0.0), 400, 0.01)
    dask = _sizes_until_done(_ChunkSizer(0.02), 400, 0.01)
    assert sum(local) == sum(dask) == 400
    assert local[0] == dask[0] == 1  # nothing measured yet: one run
    assert max(local + dask) <= min(MAX_CHUNK, CHUNK_TARGET_S / 0.01)
    # the local pool's tail shrinks to single runs so that both slots finish together ...
    assert local[-3:] == [1, 1, 1]
    # ... a chunk through a 20 ms round trip is worth at least 20 / (share x 10 ms) runs, down to the last one
    floor = round(0.02 / (DISPATCH_SHARE * 0.01))
    assert all(size >= floor for size in dask[1:-1])
    assert len(dask) < len(local) / 2


def test_a_dask_clusters_round_trip_is_learned_from_the_chunks_as_the_least_time_outside_the_worker() -> None:
    from types import SimpleNamespace

    from vfopt.bench.runner import DISPATCH_SHARE, _ChunkSizer

    sizer = _ChunkSizer(None)
    assert sizer.dispatch_s == 0.0  # nothing measured: no floor
    for wall_s, round_trip_s in ((0.10, 0.12), (0.10, 0.11), (0.20, 0.45)):  # the last one waited behind another
        sizer.observe(SimpleNamespace(runs=10, wall_s=wall_s), round_trip_s)  # type: ignore[arg-type]
    assert abs(sizer.dispatch_s - 0.01) < 1e-12
    per_run_s = 0.01  # the median of 10, 10 and 20 ms
    assert sizer.size(2, 2) == round(0.01 / (DISPATCH_SHARE * per_run_s)) == 20  # the floor of a 10 ms round trip
    fixed = _ChunkSizer(0.0)
    fixed.observe(SimpleNamespace(runs=10, wall_s=0.1), 0.5)  # type: ignore[arg-type]
    assert fixed.dispatch_s == 0.0  # the local pool's floor stays 0
