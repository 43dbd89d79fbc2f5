"""``vfopt plan``: plan a problem file, print a summary or the JSON, draw the plots."""

from __future__ import annotations

import argparse

from vfopt.commands.common import (
    EXIT_FAILED,
    EXIT_OK,
    add_problem_and_planner_arguments,
    planning_budget,
    print_summary,
    resolve_solver,
    select_problem,
    write_json,
    write_plots,
)
from vfopt.commands.refine import add_refine_arguments, prepare_plan_refinement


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
