"""How often each controller reaches the goal, over many problems: a robustness sweep.

Run from the repository root::

    .venv/bin/python experiments/controller_sweep.py                      # random100 cases 1-30
    .venv/bin/python experiments/controller_sweep.py --cases 100 --jobs 2 --json-out out/sweep.json
    .venv/bin/python experiments/controller_sweep.py --cases 31-100 --executor dask --scheduler tcp://HOST:8786
    .venv/bin/python experiments/controller_sweep.py --problems problems/table2_task3.toml --cases 5

Each case of the problem file runs with IBVS (the paper's roll rule, ``extreme``), IBVS
rolling at first fit and hybrid (the plan from ``--solver``, default the paper's settings),
on the simulator with its default faults and its rendered camera with ArUco detection,
seeded by the case (a rerun prints the same numbers). Printed: per controller, how many
runs ended in each status, and the mean accuracy, path length and switches over the runs
that reached the goal; then every run that did not, with its message. Table II (five pairs
per task) is too small to show rare failures; this is where they show.

The script measures and prints; it asserts nothing.
"""

from __future__ import annotations

import math
import statistics
import sys
import time
from collections import Counter
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any

REPO = Path(__file__).resolve().parent.parent
if str(REPO) not in sys.path:  # run as a script from anywhere, without installing
    sys.path.insert(0, str(REPO))

CONTROLLERS = ("ibvs", "ibvs-first-fit", "hybrid", "replan")
SOLVER = "solvers/paper.toml"


@dataclass(frozen=True)
class Job:
    problems: str
    case: int  # 0-based
    controller: str
    solver: str = SOLVER
    faults: str = "default"  # a fault set (vfopt.sim.faults.FaultPreset)
    fault_values: tuple[str, ...] = ()  # NAME=VALUE overrides of it
    seed_base: int = 1000

    @property
    def seed(self) -> int:
        return self.seed_base + self.case


def run_job(job: Job) -> dict[str, Any]:
    """One controller on one problem: its status and metrics."""
    from vfopt.commands.common import resolve_solver
    from vfopt.control import make_controller
    from vfopt.control.ibvs import IbvsParams
    from vfopt.execution import run
    from vfopt.planning.base import Budget
    from vfopt.planning.registry import REGISTRY
    from vfopt.problem import load_problems
    from vfopt.sim import CameraSettings, SimHand
    from vfopt.sim.faults import fault_preset

    problem = load_problems(REPO / job.problems)[job.case]
    out: dict[str, Any] = {"job": asdict(job), "problem": problem.name}
    if job.controller in ("hybrid", "replan"):
        preset = REPO / job.solver
        solver, params, source = resolve_solver(str(preset) if preset.is_file() else job.solver, [])
        plan = REGISTRY.create(solver, source=source, **params).solve(problem, Budget(time_s=30.0))
        if not plan.success:
            return {**out, "status": f"no plan ({plan.status.value})", "message": plan.message}
        controller = make_controller(job.controller, problem, plan=plan)
    else:
        rule = "first-fit" if job.controller == "ibvs-first-fit" else "extreme"
        controller = make_controller("ibvs", problem, ibvs=IbvsParams(roll_at=rule))
    faults = fault_preset(job.faults, job.fault_values)
    result = run(controller, SimHand(problem, faults, CameraSettings()), problem, seed=job.seed)
    m = result.metrics
    return {**out, "status": result.status.value, "message": result.message, "error_cm": m.position_error_m * 100,
            "path_cm": m.path_length_m * 100, "switches": m.switches, "time_s": m.time_s}


def summary(rows: list[dict[str, Any]]) -> str:
    lines = [f"{'controller':16} {'runs':>4}  {'statuses':40} {'error cm':>9} {'path cm':>8} {'switches':>8}"]
    for name in CONTROLLERS:
        mine = [r for r in rows if r["job"]["controller"] == name]
        if not mine:
            continue
        counts = Counter(r["status"] for r in mine)
        reached = [r for r in mine if r["status"] == "reached"]

        def mean(key: str, runs: list[dict[str, Any]] = reached) -> str:
            return f"{statistics.fmean(r[key] for r in runs):.2f}" if runs else "n/a"

        statuses = ", ".join(f"{status} {n}" for status, n in counts.most_common())
        lines.append(f"{name:16} {len(mine):4d}  {statuses:40} {mean('error_cm'):>9} {mean('path_cm'):>8} "
                     f"{mean('switches'):>8}")
    failures = [r for r in rows if r["status"] != "reached"]
    if failures:
        lines.append("\nnot reached:")
        for r in sorted(failures, key=lambda r: (r["job"]["case"], r["job"]["controller"])):
            error = r.get("error_cm", math.nan)
            lines.append(f"  {r['problem']:16} {r['job']['controller']:16} {r['status']:12} {error:6.2f} cm  "
                         f"{r['message'][:90]}")
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    from vfopt.commands.common import add_deprecated_alias, add_executor_arguments, executor_spec
    from vfopt.commands.options import ArgumentParser, Integer, OutputPath

    parser = ArgumentParser(prog="controller_sweep.py", description=__doc__.split("\n\n")[0])
    parser.add_argument("--problems", default="problems/random100.toml", help="problem file (default random100)")
    parser.add_argument("--cases", default="30", metavar="N|A-B",
                        help="the first N cases of the file, or cases A to B (1-based; default 30)")
    parser.add_argument("--solver", default=SOLVER, help=f"hybrid's planner, a name or preset (default {SOLVER})")
    add_executor_arguments(parser)
    add_deprecated_alias(parser, "--workers", "--jobs", "jobs", kind=Integer(0))
    parser.add_argument("--json-out", metavar="FILE", type=OutputPath((".json",)),
                        help="also write every run to this JSON file (schema vfopt.experiment/1)")
    add_deprecated_alias(parser, "--json", "--json-out", "json_out", kind=OutputPath((".json",)))
    parser.add_argument("--faults", choices=("default", "none", "hardware"), default="default",
                        help="the simulator's fault set (default: default)")
    parser.add_argument("--fault", dest="fault_values", action="append", default=[], metavar="NAME=VALUE",
                        help="override one field of the fault set (repeatable, SI units)")
    parser.add_argument("--controllers", default=",".join(CONTROLLERS),
                        help=f"comma-separated, among {', '.join(CONTROLLERS)} (default all)")
    parser.add_argument("--seed-base", type=Integer(0), default=1000,
                        help="case i runs with seed base + i (default 1000)")
    args = parser.parse_args(argv)
    from vfopt.bench.executors import open_workers
    from vfopt.bench.partition import CaseRange
    from vfopt.bench.runner import progress_bar
    from vfopt.errors import ConfigError
    from vfopt.problem import load_problems

    available = len(load_problems(REPO / args.problems))
    from vfopt.sim.faults import fault_preset

    try:
        wanted = CaseRange.parse(args.cases if "-" in args.cases else f"1-{args.cases}")
        spec = executor_spec(args)
        fault_preset(args.faults, args.fault_values)
    except ConfigError as exc:
        parser.error(str(exc))
    controllers = [c.strip() for c in args.controllers.split(",") if c.strip()]
    if not controllers or any(c not in CONTROLLERS for c in controllers):
        parser.error(f"expected --controllers among {', '.join(CONTROLLERS)}, found {args.controllers!r}")
    first, last = wanted.first, min(wanted.last, available)
    todo = [Job(args.problems, case, name, args.solver, args.faults, tuple(args.fault_values), args.seed_base)
            for case in range(first - 1, last) for name in controllers]
    started = time.perf_counter()
    bar = progress_bar(len(todo))
    rows = []
    with open_workers(spec) as workers:
        ran_on = workers.description
        for row in workers.executor.map(run_job, todo):
            rows.append(row)
            bar(1)
    bar(None)
    overrides = f" ({', '.join(args.fault_values)})" if args.fault_values else ""
    print(f"{args.problems}, cases {first}-{last}, simulator with {args.faults} faults{overrides} and the rendered "
          "camera\n")
    print(summary(rows))
    print(f"\n{len(rows)} runs in {time.perf_counter() - started:.1f} s on {ran_on}")
    if args.json_out:
        from vfopt.schemas import experiment_json, write_json_file

        write_json_file(args.json_out, experiment_json("controller_sweep", args, rows))
    return 0


if __name__ == "__main__":
    from vfopt.cli import run_script

    raise SystemExit(run_script(main))
