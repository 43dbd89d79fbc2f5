"""``vfopt plan``: plan a problem file, print a summary or the JSON, draw the plots."""

from __future__ import annotations

import argparse
from pathlib import Path
from typing import TYPE_CHECKING

from vfopt.commands.common import (
    EXIT_FAILED,
    EXIT_OK,
    add_problem_and_planner_arguments,
    planning_budget,
    resolve_solver,
    select_problem,
    write_json,
)
from vfopt.commands.refine import add_refine_arguments, prepare_plan_refinement

if TYPE_CHECKING:
    from vfopt.planning.base import PlanResult
    from vfopt.problem import Problem


def register(commands: argparse._SubParsersAction) -> None:
    plan = commands.add_parser("plan", help="plan a problem file and print or save the plan")
    add_problem_and_planner_arguments(plan)
    plan.add_argument("--json", action="store_true", help="print the plan as JSON (schema vfopt.plan/1)")
    plan.add_argument(
        "--plot", metavar="FILE.png",
        help="write the finger-space figure to FILE.png and the hand view to FILE_hand.png",
    )
    add_refine_arguments(plan, flag=True)  # --refine, --objective, ...: see vfopt/commands/refine.py
    plan.set_defaults(handler=run)


def run(args: argparse.Namespace) -> int:
    from vfopt.planning.registry import REGISTRY
    from vfopt.planning.serialize import plan_to_json

    budget = planning_budget(args)
    solver, params, source = resolve_solver(args.solver, args.settings)
    planner = REGISTRY.create(solver, source=source, **params)
    problem = select_problem(args.problem, args.case)
    refine = prepare_plan_refinement(args)
    result = planner.solve(problem, budget)
    if refine is not None:
        return refine(result, problem)
    plots = write_plots(result, problem, args.plot) if args.plot else []
    if args.json:
        write_json(plan_to_json(result, problem))
    else:
        print_summary(result, problem, plots)
    return EXIT_OK if result.success else EXIT_FAILED


def write_plots(result: PlanResult, problem: Problem, target: str) -> list[Path]:
    from vfopt.plots import plot_finger_space, plot_hand

    path = Path(target)
    hand_path = path.with_name(f"{path.stem}_hand{path.suffix or '.png'}")
    return [plot_finger_space(result, problem, path), plot_hand(result, problem, hand_path)]


def print_summary(result: PlanResult, problem: Problem, plots: list[Path]) -> None:
    shown = {k: v for k, v in result.params.items() if k in ("epsilon", "beta", "heuristic")}
    settings = ", ".join(f"{k}={v}" for k, v in shown.items())
    lines = [f"{problem.name}: {result.status.value} ({result.solver}{', ' + settings if settings else ''})"]
    lines.append(f"  {result.message}")
    stats, metrics = result.stats, result.metrics
    if result.waypoints:
        bound = "none" if result.suboptimality_bound is None else f"{result.suboptimality_bound:g} x optimal"
        lines += [
            f"  cost           {result.cost:.4f}  (bound: {bound})",
            f"  path length    {metrics.path_length_m * 100:.2f} cm",
            f"  switches       {metrics.switches}",
            f"  actions        {metrics.actions} ({metrics.rotations} rotation{'' if metrics.rotations == 1 else 's'})",
        ]
    lines.append(
        f"  search         {stats.expansions} expanded, {stats.generated} generated, "
        f"{stats.time_s * 1000:.1f} ms"
    )
    for plot in plots:
        lines.append(f"  wrote          {plot}")
    print("\n".join(lines))
