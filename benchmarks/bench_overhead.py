"""What the benchmark harness costs on top of the solvers: measures, never asserts.

Run from the repository root::

    .venv/bin/python benchmarks/bench_overhead.py                       # random100 x the A* family
    .venv/bin/python benchmarks/bench_overhead.py --solvers astar,ompl-kpiece1 --problems problems/hard.toml

1. bare: one process, one planner per solver (as a worker keeps), ``planner.solve`` over
   every (problem, solver) run in the benchmark's order: the solvers' own time, nothing else.
2. ``run_benchmark(jobs=1)``: the same runs through the harness (a worker process, chunks,
   a JSON line per run). Overhead = its wall time / the bare loop's - 1; also the time
   outside ``solve`` in the worker (the records' ``overhead_s``) against the time inside.
3. ``run_benchmark(jobs=2)``: wall time and speed-up over the bare loop.
4. ``write_report`` with and without plots (not part of the run loop: it reads the JSON lines
   once at the end, or on ``vfopt report``).
5. Memory: this (parent) process's peak RSS at the start, after the bare loop (which solved
   in this process) and after the benchmarks, and each worker's peak over its runs (first and
   last run): flat means results are not accumulated.
6. Dask (when ``distributed`` is installed; ``--no-dask`` skips it): ``--rounds`` rounds of the
   same runs on a local pool of 2 processes and on a fresh 2-worker LocalCluster (its start-up
   and its workers' import of vfopt timed apart, not in the run's wall time; no lattice built
   yet, like the pool's), alternating, and
   the ratio of their wall times, the time inside ``solve`` summed over the runs (the same runs
   slower in one kind of worker than in the other show here) and the CPU time of this process
   during the run (the runner; with Dask also the scheduler, the client and the nannies, which
   share the machine's CPUs with the workers); then the executors' own cost per task: the round
   trip of an empty chunk, one at a time, through each, and the wall-time difference per chunk sent.

Every time is ``time.perf_counter`` wall time; the first line prints the load average, since
other processes on a shared machine make the parallel numbers noisy.
"""

from __future__ import annotations

import argparse
import os
import resource
import shutil
import statistics
import sys
import tempfile
import time
from collections import defaultdict
from pathlib import Path

REPO = Path(__file__).resolve().parent.parent
if str(REPO) not in sys.path:  # run as a script from anywhere, without installing
    sys.path.insert(0, str(REPO))

from vfopt.bench.config import ProblemCase, SolverConfig, load_cases, parse_solvers  # noqa: E402
from vfopt.bench.executors import ExecutorKind, ExecutorSpec, Workers, open_workers  # noqa: E402
from vfopt.bench.report import write_report  # noqa: E402
from vfopt.bench.runner import BenchConfig, enumerate_tasks, run_benchmark  # noqa: E402
from vfopt.bench.store import ResultStore  # noqa: E402
from vfopt.bench.worker import run_chunk  # noqa: E402
from vfopt.planning.base import Budget  # noqa: E402


def rss_mb() -> float:
    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--problems", nargs="+", default=["problems/random100.toml"])
    parser.add_argument("--solvers", default="astar,astar-smooth,wastar,wastar-smooth")
    parser.add_argument("--runs", type=int, default=1)
    parser.add_argument("--time-limit", type=float, default=10.0)
    parser.add_argument("--no-dask", action="store_true", help="skip 6., the Dask LocalCluster")
    parser.add_argument("--rounds", type=int, default=2, help="rounds of local pool vs LocalCluster in 6.")
    parser.add_argument("--only-dask", action="store_true", help="only 6.")
    args = parser.parse_args()

    print(f"load average {os.getloadavg()[0]:.2f} {os.getloadavg()[1]:.2f}; {os.cpu_count()} CPUs")
    cases, failures = load_cases(args.problems)
    for failure in failures:
        print(f"skipped {failure.problem_file}: {failure.reason}")
    solvers = parse_solvers(args.solvers)
    config = BenchConfig(runs=args.runs, time_limit_s=args.time_limit, jobs=1)
    tasks = enumerate_tasks(cases, solvers, config)
    print(f"{len(tasks)} runs: {len(cases)} problems x {len(solvers)} solvers x {args.runs}")
    if args.only_dask:
        tmp = Path(tempfile.mkdtemp(prefix="vfopt-overhead-"))
        try:
            compare_dask(cases, solvers, BenchConfig(runs=args.runs, time_limit_s=args.time_limit, jobs=2), tmp,
                         args.rounds)
        finally:
            shutil.rmtree(tmp, ignore_errors=True)
        return 0
    rss_start = rss_mb()

    planners = {s.label: s.create(0) for s in solvers}
    started = time.perf_counter()
    for task in tasks:
        planner = planners[task.solver.label]
        if task.solver.seeded and hasattr(planner, "reseeded"):
            planner = planner.reseeded(task.key.seed)
        planner.solve(task.problem, Budget(time_s=args.time_limit))
    bare_s = time.perf_counter() - started
    rss_bare = rss_mb()
    print(f"\n1. bare loop (this process)        {bare_s:8.2f} s")

    tmp = Path(tempfile.mkdtemp(prefix="vfopt-overhead-"))
    try:
        results = {}
        rss_after: dict[int, float] = {}
        for jobs in (1, 2):
            out = tmp / f"jobs{jobs}"
            outcome = run_benchmark(cases, solvers, out, BenchConfig(runs=args.runs, time_limit_s=args.time_limit,
                                                                     jobs=jobs), progress=False)
            records = list(ResultStore(outcome.results_path).records())
            solve = sum(r.time_s or 0.0 for r in records)
            inside = sum(r.overhead_s or 0.0 for r in records)
            results[jobs] = (outcome, records, solve, inside)
            del records
            rss_after[jobs] = rss_mb()
        outcome, records, solve, inside = results[1]
        print(f"2. run_benchmark(jobs=1)           {outcome.wall_s:8.2f} s   vs bare loop "
              f"{100 * (outcome.wall_s / bare_s - 1):+.1f} % (solver times vary between processes too)")
        print(f"   harness time: wall - time inside solve = {outcome.wall_s - solve:.3f} s = "
              f"{100 * (outcome.wall_s - solve) / solve:.2f} % of the solvers' time (pool start-up, IPC, writes)")
        chunk = outcome.worker_s - outcome.solve_s
        print(f"   time inside solve (sum)         {solve:8.2f} s   worker time outside solve "
              f"{inside:.3f} s = {100 * inside / solve:.2f} % of it; chunk time outside solve "
              f"{chunk:.3f} s = {100 * chunk / solve:.2f} %")
        overheads = sorted(r.overhead_s or 0.0 for r in records)
        print(f"   per-run overhead_s              median {1e6 * statistics.median(overheads):.0f} us, "
              f"max {1e3 * overheads[-1]:.2f} ms")
        outcome2, records2, solve2, _ = results[2]
        print(f"3. run_benchmark(jobs=2)           {outcome2.wall_s:8.2f} s   speed-up over bare "
              f"{bare_s / outcome2.wall_s:.2f}x; solve times summed {solve2:.2f} s (jobs=1: {solve:.2f} s)")

        out = tmp / "jobs2"
        started = time.perf_counter()
        write_report(out, plots=False)
        no_plots = time.perf_counter() - started
        started = time.perf_counter()
        write_report(out, plots=True)
        with_plots = time.perf_counter() - started
        print(f"4. write_report                    {no_plots:8.2f} s without plots, {with_plots:.2f} s with plots")

        by_pid: dict[int, list[float]] = defaultdict(list)
        for r in records2:  # file order = finishing order
            if r.pid is not None and r.peak_rss_mb is not None:
                by_pid[r.pid].append(r.peak_rss_mb)
        workers = ", ".join(f"{v[0]:.1f} -> {v[-1]:.1f} MB over {len(v)} runs" for v in by_pid.values())
        print(f"5. memory: parent peak RSS {rss_start:.1f} MB at start, {rss_bare:.1f} after the bare loop, "
              f"{rss_after[1]:.1f} after jobs=1, {rss_after[2]:.1f} after jobs=2, {rss_mb():.1f} after the "
              f"reports (matplotlib); worker peaks {workers}")
        if not args.no_dask:
            compare_dask(cases, solvers, BenchConfig(runs=args.runs, time_limit_s=args.time_limit, jobs=2), tmp,
                         args.rounds)
    finally:
        shutil.rmtree(tmp, ignore_errors=True)
    return 0


def cpu_s() -> float:
    """CPU time (user + system) of this process so far, every thread."""
    usage = resource.getrusage(resource.RUSAGE_SELF)
    return usage.ru_utime + usage.ru_stime


def round_trip_ms(workers: Workers, n: int = 100) -> float:
    """Median time (ms) from submitting an empty chunk to having its (empty) report back, one at a time."""
    workers.executor.submit(run_chunk, ()).result()  # the worker imports vfopt on its first task
    times = []
    for _ in range(n):
        started = time.perf_counter()
        workers.executor.submit(run_chunk, ()).result()
        times.append(time.perf_counter() - started)
    return 1e3 * statistics.median(times)


def compare_dask(
    cases: list[ProblemCase], solvers: list[SolverConfig], config: BenchConfig, tmp: Path, rounds: int
) -> None:
    try:
        import distributed  # noqa: F401
    except ImportError:
        print("6. Dask: not installed (pip install 'vfopt[cluster]'); skipped")
        return
    local_spec = ExecutorSpec(ExecutorKind.LOCAL, 2)
    dask_spec = ExecutorSpec(ExecutorKind.DASK, 2, dashboard=None)
    walls: dict[str, list[float]] = {"local": [], "dask": []}
    chunks: dict[str, list[int]] = {"local": [], "dask": []}
    solves: dict[str, list[float]] = {"local": [], "dask": []}
    parent_cpu: dict[str, list[float]] = {"local": [], "dask": []}
    starts = []
    for r in range(rounds):
        for name, spec in (("local", local_spec), ("dask", dask_spec)):
            started = time.perf_counter()
            with open_workers(spec) as workers:
                for future in [workers.executor.submit(run_chunk, ()) for _ in range(4 * workers.slots())]:
                    future.result()  # the workers have imported vfopt (spawned Dask workers start bare)
                if name == "dask":
                    starts.append(time.perf_counter() - started)
                cpu = cpu_s()
                outcome = run_benchmark(cases, solvers, tmp / f"{name}{r}", config, workers=workers, progress=False)
                parent_cpu[name].append(cpu_s() - cpu)
            walls[name].append(outcome.wall_s)
            chunks[name].append(outcome.chunks)
            solves[name].append(outcome.solve_s)
    print(f"6. {config.jobs} jobs, {rounds} rounds, local pool vs a fresh 2-worker Dask LocalCluster (start-up and "
          f"the workers' import of vfopt {', '.join(f'{s:.1f}' for s in starts)} s, not counted):")
    for name in walls:
        print(f"   {name:5}  wall {', '.join(f'{w:.2f}' for w in walls[name])} s in "
              f"{', '.join(map(str, chunks[name]))} chunks; time in solve, summed over runs, "
              f"{', '.join(f'{w:.2f}' for w in solves[name])} s; CPU of this process (the runner; with Dask "
              f"also the scheduler, the client and the nannies) {', '.join(f'{w:.2f}' for w in parent_cpu[name])} s")
    ratios = [d / loc for d, loc in zip(walls["dask"], walls["local"])]
    print(f"   dask / local wall time: {', '.join(f'{x:.3f}' for x in ratios)}; of the medians "
          f"{statistics.median(walls['dask']) / statistics.median(walls['local']):.3f}; median of the ratios "
          f"{statistics.median(ratios):.3f} (target <= 1.15); load average now {os.getloadavg()[0]:.2f}")
    extra = [(d - loc) / c for d, loc, c in zip(walls["dask"], walls["local"], chunks["dask"])]
    with open_workers(local_spec) as workers:
        local_ms = round_trip_ms(workers)
    with open_workers(dask_spec) as workers:
        dask_ms = round_trip_ms(workers)
    print(f"   per task: round trip of an empty chunk, one at a time: local pool {local_ms:.2f} ms, Dask "
          f"{dask_ms:.2f} ms (scheduler + transfer: {dask_ms - local_ms:+.2f} ms); wall-time difference per "
          f"chunk sent in the runs above {', '.join(f'{1e3 * x:+.1f}' for x in extra)} ms")


if __name__ == "__main__":
    raise SystemExit(main())
