"""Compare the A* family with and without refinement against the optimization planners.

Run from the repository root::

    .venv/bin/python experiments/compare_refinement.py [--random 6] [--seed 0] [--objective time]
    .venv/bin/python experiments/compare_refinement.py --solvers wastar-smooth,sequence-nlp --random 0

Problems: the paper's Fig. 4 and Fig. 5, and a seeded random set of feasible start/goal
pairs on the reference hand (half with the same orientation, half with another;
:func:`vfopt.problem_sets.random_feasible_pairs`). Methods: each A* variant as planned (its
lattice plan, time-parametrised under the problem's motion limits), the same plan refined
by :class:`vfopt.optimize.refine.CasadiRefiner`, and ``sequence-nlp`` and ``minlp`` (which
refine their own mode sequence).

Columns: ``ok`` problems solved (for "+refine": the refinement solved, not fell back);
``plan ms`` planning time; ``refine ms`` refinement time (for the optimization planners:
the part of their planning time spent in their trajectory NLP); ``duration s``, ``path cm``,
``switches`` of the trajectory (friction switches included in the duration); ``goal mm``
the distance of the final object centre from the goal pose (the lattice plans stop at the
node nearest the goal: 0 when the goal is a lattice node). Means over the problems each
method solved; the last table lists every problem.

This script measures and prints; it asserts nothing.
"""

from __future__ import annotations

import statistics
import sys
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np

REPO = Path(__file__).resolve().parent.parent
if str(REPO) not in sys.path:  # run as a script from anywhere, without installing
    sys.path.insert(0, str(REPO))

from vfopt.model import FingerState, KinematicModel  # noqa: E402
from vfopt.optimize.checks import trajectory_metrics  # noqa: E402
from vfopt.optimize.objective import Objective  # noqa: E402
from vfopt.optimize.refine import CasadiRefiner, available  # noqa: E402
from vfopt.optimize.timing import time_parametrize  # noqa: E402
from vfopt.planning.base import Budget  # noqa: E402
from vfopt.planning.registry import REGISTRY  # noqa: E402
from vfopt.problem import Problem  # noqa: E402
from vfopt.problem_sets import Orientation, random_feasible_pairs  # noqa: E402

A_STAR = ("astar", "astar-smooth", "wastar", "wastar-smooth")
OPTIMIZATION = ("sequence-nlp", "minlp")


@dataclass(frozen=True, slots=True)
class Row:
    problem: str
    method: str
    ok: bool
    plan_s: float
    refine_s: float
    duration_s: float
    path_m: float
    switches: int
    goal_m: float
    note: str = ""
    valid: bool = True  # a trajectory exists (a fallback is the plan, time-parametrised)


def problems(random: int, seed: int) -> list[Problem]:
    out = [
        Problem(FingerState(0.070, 0.075, 3), FingerState(0.12, 0.12, 0), name="fig4"),
        Problem(FingerState(0.07, 0.07, 0), FingerState(0.12, 0.12, 0), name="fig5"),
    ]
    model = KinematicModel()
    rng = np.random.default_rng(seed)
    same = random - random // 2
    for orientation, count in ((Orientation.SAME, same), (Orientation.DIFFERENT, random // 2)):
        if count <= 0:
            continue
        for i, (start, goal) in enumerate(random_feasible_pairs(model, count, rng, orientation), start=1):
            out.append(Problem(start, goal, name=f"random-{orientation.value}-{i}"))
    return out


def run(problem: Problem, planners: list[str], refiner: CasadiRefiner, objective: Objective,
        budget: Budget) -> list[Row]:
    rows = []
    for name in planners:
        planner = REGISTRY.create(name, objective=objective.kind.value) if name in OPTIMIZATION else (
            REGISTRY.create(name))
        started = time.perf_counter()
        plan = planner.solve(problem, budget)
        plan_s = time.perf_counter() - started
        if not plan.success:
            rows.append(Row(problem.name, name, False, plan_s, 0.0, np.nan, np.nan, 0, np.nan, plan.status.value,
                            False))
            if name in A_STAR:
                rows.append(Row(problem.name, f"{name} +refine", False, plan_s, 0.0, np.nan, np.nan, 0, np.nan,
                                "no plan", False))
            continue
        if name in OPTIMIZATION:
            refined = getattr(plan, "refined", None)
            if refined is None:
                rows.append(Row(problem.name, name, False, plan_s, 0.0, np.nan, np.nan, 0, np.nan, "no trajectory",
                                False))
                continue
            m = refined.metrics
            rows.append(Row(problem.name, name, refined.success, plan_s, refined.stats.solve_time_s, m.duration_s,
                            m.path_length_m, m.switches, m.goal_error_m, refined.status.value))
            continue
        lattice = trajectory_metrics(time_parametrize(problem, plan), problem)
        rows.append(Row(problem.name, name, True, plan_s, 0.0, lattice.duration_s, lattice.path_length_m,
                        lattice.switches, lattice.goal_error_m))
        started = time.perf_counter()
        refined = refiner.refine(problem, plan, objective)
        refine_s = time.perf_counter() - started
        m = refined.metrics
        note = refined.status.value if refined.success else f"fallback: {refined.message[:70]}"
        rows.append(Row(problem.name, f"{name} +refine", refined.success, plan_s, refine_s, m.duration_s,
                        m.path_length_m, m.switches, m.goal_error_m, note))
    return rows


def table(headers: list[str], rows: list[list[str]]) -> str:
    widths = [max(len(h), *(len(r[i]) for r in rows)) if rows else len(h) for i, h in enumerate(headers)]
    lines = ["  ".join(h.ljust(w) if i == 0 else h.rjust(w) for i, (h, w) in enumerate(zip(headers, widths)))]
    lines.append("  ".join("-" * w for w in widths))
    for r in rows:
        lines.append("  ".join(v.ljust(w) if i == 0 else v.rjust(w) for i, (v, w) in enumerate(zip(r, widths))))
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    from vfopt.commands.common import add_deprecated_alias
    from vfopt.commands.options import TIME_LIMIT, ArgumentParser, Integer
    from vfopt.errors import ConfigError

    parser = ArgumentParser(prog="compare_refinement.py",
                            description="A* with and without refinement against the optimization planners")
    parser.add_argument("--random", type=Integer(0), default=6, help="random start/goal pairs (default 6)")
    parser.add_argument("--seed", type=Integer(0), default=0)
    parser.add_argument("--objective", choices=("time", "length", "smooth"), default="time")
    parser.add_argument("--solvers", dest="planners", default=",".join((*A_STAR, *OPTIMIZATION)),
                        help="comma-separated planners (default: the A* family and the optimization planners)")
    add_deprecated_alias(parser, "--planners", "--solvers", "planners")
    parser.add_argument("--time-limit", type=TIME_LIMIT, default=30.0, help="planning budget per problem (s)")
    args = parser.parse_args(argv)
    why_not = available()
    if why_not is not None:
        raise ConfigError(f"the refinement is not available: {why_not}", source="compare_refinement.py")
    planners = [p.strip() for p in args.planners.split(",") if p.strip()]
    for name in planners:
        REGISTRY.spec(name)  # an unknown name fails here, with a suggestion
    objective = Objective.parse(args.objective)
    refiner = CasadiRefiner()  # one refiner: each sequence's NLP is built once for all problems
    budget = Budget(time_s=args.time_limit)
    rows: list[Row] = []
    cases = problems(args.random, args.seed)
    print(f"{len(cases)} problems (Fig. 4, Fig. 5, {args.random} random, seed {args.seed}); objective "
          f"{args.objective}; planners {', '.join(planners)}\n")
    for problem in cases:
        rows += run(problem, planners, refiner, objective, budget)

    methods = list(dict.fromkeys(r.method for r in rows))
    summary = []
    for method in methods:
        mine = [r for r in rows if r.method == method]
        done = [r for r in mine if r.valid]

        def mean(values: list[float]) -> str:
            return f"{statistics.fmean(values):.3f}" if values else "-"

        summary.append([
            method,
            f"{sum(r.ok for r in mine)}/{len(mine)}",
            mean([r.plan_s * 1000 for r in mine]),
            mean([r.refine_s * 1000 for r in mine]),
            mean([r.duration_s for r in done]),
            mean([r.path_m * 100 for r in done]),
            mean([float(r.switches) for r in done]),
            f"{max(r.goal_m for r in done) * 1000:.3g}" if done else "-",
        ])
    print(table(["method", "ok", "plan ms", "refine ms", "duration s", "path cm", "switches", "max goal mm"],
                summary))
    print("\nok: plans found (+refine: refinements solved). Means over every trajectory returned: a refinement\n"
          "that fell back returns the plan, time-parametrised, and is counted with the plan's numbers.\n")
    detail = [
        [r.problem, r.method, "yes" if r.ok else "no", f"{r.plan_s * 1000:.1f}", f"{r.refine_s * 1000:.1f}",
         "-" if not r.valid else f"{r.duration_s:.3f}", "-" if not r.valid else f"{r.path_m * 100:.2f}",
         "-" if not r.valid else str(r.switches), "-" if not r.valid else f"{r.goal_m * 1000:.3g}", r.note]
        for r in rows
    ]
    print(table(["problem", "method", "ok", "plan ms", "refine ms", "duration s", "path cm", "switches",
                 "goal mm", "note"], detail))
    return 0


if __name__ == "__main__":
    from vfopt.cli import run_script

    raise SystemExit(run_script(main))
