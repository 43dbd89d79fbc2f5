"""Calibrate a fault set: feedforward's accuracy on fresh Table II-like pairs, next to the paper's hand.

Run from the repository root::

    .venv/bin/python experiments/calibrate_faults.py                          # hardware, 30 pairs per task
    .venv/bin/python experiments/calibrate_faults.py --pair-seed 21 --run-seed 5000   # a fresh seed set
    .venv/bin/python experiments/calibrate_faults.py --grid slip_bias=0.2,0.3 --grid slip_std=0.1,0.2

The paper's offline row of Table II (feedforward execution of the plan on its hand:
task 1 3.1 +- 2.3 cm, task 2 2.0 +- 1.8 cm, task 3 1.0 +- 0.8 cm) is the target. For each
task, ``--pairs`` start/goal pairs are drawn by the task's own generator
(problems/table2_task{1,2,3}.toml) with its seed replaced by ``--pair-seed`` plus the task
number, so they are not the five Table II pairs; each is planned with the paper's settings
(solvers/paper.toml) and executed feedforward through its time-parametrisation on the
simulator with the fault set (``--faults``, ``--fault NAME=VALUE``), seeded by
``--run-seed`` plus the task and the pair. Feedforward waits ``--dwell`` seconds after
every reported friction change before it moves (``MotionSettings.switch_max_s``; it must
cover the slowest switch, or feedforward moves under the wrong friction). No camera: the
plan is executed blind, and the accuracy is the true pose's.

Printed: per task, the mean +- sample standard deviation of the final position error over
every run (runs ended by a travel or joint limit included, with how many there were),
the paper's value, and whether the mean lies within the paper's spread (mean +- one
standard deviation). With ``--grid``, every combination of the listed values is run
and ranked by the calibration loss

.. math:: L = \\sum_{tasks} ((m - m_p) / s_p)^2 + ((s - s_p) / s_p)^2,

m, s the simulated mean and standard deviation, m_p, s_p the paper's. The script
measures and prints; it asserts nothing.
"""

from __future__ import annotations

import itertools
import math
import statistics
import sys
import time
from collections import Counter
from dataclasses import dataclass
from pathlib import Path
from typing import Any

REPO = Path(__file__).resolve().parent.parent
if str(REPO) not in sys.path:  # run as a script from anywhere, without installing
    sys.path.insert(0, str(REPO))

TASKS = ("problems/table2_task1.toml", "problems/table2_task2.toml", "problems/table2_task3.toml")
PAPER = ((3.1, 2.3), (2.0, 1.8), (1.0, 0.8))
"""The paper's offline motion planning accuracy (cm): mean and standard deviation per task."""
SOLVER = "solvers/paper.toml"


@dataclass(frozen=True)
class Job:
    task: int  # 0-based
    pair: int  # 0-based
    pairs: int
    pair_seed: int
    run_seed: int
    dwell_s: float
    faults: str
    values: tuple[str, ...]

    @property
    def seed(self) -> int:
        return self.run_seed + 1000 * self.task + self.pair


def problems(task: int, pairs: int, pair_seed: int) -> list[Any]:
    """``pairs`` problems of task ``task``'s generator with its seed set to ``pair_seed + task + 1``."""
    from vfopt.problem import problems_from_dict
    from vfopt.tomlio import read_toml

    path = REPO / TASKS[task]
    data = read_toml(path, "a problem file (TOML)")
    data["set"] = {**data["set"], "count": pairs, "seed": pair_seed + task + 1}
    return problems_from_dict(data, str(path))


_PLANS: dict[tuple[int, int, int], Any] = {}  # per worker process: the plans of one seed set, planned once


def _timed_plan(job: Job) -> tuple[Any, Any]:
    from vfopt.commands.common import resolve_solver
    from vfopt.optimize.timing import time_parametrize
    from vfopt.planning.base import Budget
    from vfopt.planning.registry import REGISTRY

    key = (job.task, job.pairs, job.pair_seed)
    if key not in _PLANS:
        found = []
        for problem in problems(job.task, job.pairs, job.pair_seed):
            solver, params, source = resolve_solver(str(REPO / SOLVER), [])
            plan = REGISTRY.create(solver, source=source, **params).solve(problem, Budget(time_s=30.0))
            found.append((problem, time_parametrize(problem, plan) if plan.success else None))
        _PLANS[key] = found
    return _PLANS[key][job.pair]


def run_job(job: Job) -> dict[str, Any]:
    """Feedforward on one pair with the job's faults: status and final error (cm)."""
    from vfopt.control.feedforward import Feedforward
    from vfopt.control.motion import MotionSettings
    from vfopt.execution import run
    from vfopt.sim import SimHand
    from vfopt.sim.faults import fault_preset

    problem, trajectory = _timed_plan(job)
    if trajectory is None:
        return {"job": job, "status": "no plan", "error_cm": math.nan}
    controller = Feedforward.from_trajectory(trajectory, problem, settings=MotionSettings(switch_max_s=job.dwell_s))
    result = run(controller, SimHand(problem, fault_preset(job.faults, job.values)), problem, seed=job.seed)
    return {"job": job, "status": result.status.value, "error_cm": result.metrics.position_error_m * 100,
            "time_s": result.metrics.time_s}


def summary(rows: list[dict[str, Any]]) -> tuple[list[str], float]:
    """One line per task and the calibration loss (see the module docstring)."""
    lines, loss = [], 0.0
    for task, (paper_mean, paper_std) in enumerate(PAPER):
        mine = [r for r in rows if r["job"].task == task]
        errors = [r["error_cm"] for r in mine if math.isfinite(r["error_cm"])]
        mean = statistics.fmean(errors) if errors else math.nan
        std = statistics.stdev(errors) if len(errors) > 1 else math.nan
        median = statistics.median(errors) if errors else math.nan
        loss += ((mean - paper_mean) / paper_std) ** 2 + ((std - paper_std) / paper_std) ** 2
        within = abs(mean - paper_mean) <= paper_std
        statuses = ", ".join(f"{k} {v}" for k, v in sorted(Counter(r["status"] for r in mine).items()))
        lines.append(
            f"  task {task + 1}: {mean:5.2f} ± {std:4.2f} cm (median {median:4.2f}, n = {len(errors)}; "
            f"paper {paper_mean} ± {paper_std}: {'within' if within else 'OUTSIDE'} its spread)  [{statuses}]"
        )
    return lines, loss


def main(argv: list[str] | None = None) -> int:
    from vfopt.commands.common import add_deprecated_alias, add_executor_arguments, executor_spec
    from vfopt.commands.options import ArgumentParser, Integer, Number

    parser = ArgumentParser(prog="calibrate_faults.py", description=__doc__.splitlines()[0])
    parser.add_argument("--pairs", type=Integer(1), default=30, help="pairs per task (default 30)")
    parser.add_argument("--pair-seed", type=Integer(0), default=10,
                        help="the pairs' generator seed is this plus the task number (default 10)")
    parser.add_argument("--run-seed", type=Integer(0), default=0, help="run seeds start here (default 0)")
    parser.add_argument("--dwell", type=Number(0.0, unit="s"), default=0.8,
                        help="feedforward's wait after a reported friction change, s (default 0.8)")
    parser.add_argument("--faults", choices=("default", "none", "hardware"), default="hardware")
    parser.add_argument("--fault", dest="values", action="append", default=[], metavar="NAME=VALUE",
                        help="override a field of the fault set (repeatable)")
    parser.add_argument("--grid", action="append", default=[], metavar="NAME=V1,V2,...",
                        help="run every combination of these values (repeatable), ranked by the loss")
    add_executor_arguments(parser)
    add_deprecated_alias(parser, "--workers", "--jobs", "jobs", kind=Integer(0))
    args = parser.parse_args(argv)
    from vfopt.bench.executors import open_workers
    from vfopt.bench.runner import progress_bar
    axes = []
    for item in args.grid:
        name, _, values = item.partition("=")
        axes.append([f"{name}={v}" for v in values.split(",") if v])
    combos = [tuple(c) for c in itertools.product(*axes)] if axes else [()]
    print(f"feedforward, {args.faults} faults {' '.join(args.values)}; {args.pairs} pairs per task (pair seed "
          f"{args.pair_seed}), run seeds from {args.run_seed}, dwell {args.dwell:g} s")
    started = time.perf_counter()
    ranked = []
    bar = progress_bar(len(combos) * len(TASKS) * args.pairs)
    with open_workers(executor_spec(args)) as workers:
        for combo in combos:
            todo = [Job(t, p, args.pairs, args.pair_seed, args.run_seed, args.dwell, args.faults,
                        tuple(args.values) + combo)
                    for t in range(len(TASKS)) for p in range(args.pairs)]
            rows = []
            for row in workers.executor.map(run_job, todo):
                rows.append(row)
                bar(1)
            lines, loss = summary(rows)
            print(f"\n{' '.join(combo) or '(as given)'}: loss {loss:.2f}")
            print("\n".join(lines))
            ranked.append((loss, combo))
    bar(None)
    if len(combos) > 1:
        print("\nbest (lowest loss first):")
        for loss, combo in sorted(ranked)[:5]:
            print(f"  {loss:7.2f}  {' '.join(combo)}")
    print(f"\n{len(combos) * len(TASKS) * args.pairs} runs in {time.perf_counter() - started:.1f} s")
    return 0


if __name__ == "__main__":
    from vfopt.cli import run_script

    raise SystemExit(run_script(main))
