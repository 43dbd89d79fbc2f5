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
    warn_unused,
    write_json,
    write_plots,
)
from vfopt.commands.options import FIGURE_SUFFIXES, PLOT_NEEDS, OutputPath, Outputs
from vfopt.commands.refine import REFINE_ONLY, add_refine_arguments, prepare_plan_refinement

PLOT = OutputPath(FIGURE_SUFFIXES, needs=PLOT_NEEDS, what="figure")


def register(commands: argparse._SubParsersAction) -> None:
    plan = commands.add_parser("plan", help="plan a problem file and print or save the plan")
    add_problem_and_planner_arguments(plan)
    plan.add_argument("--json", action="store_true",
                      help="print the plan as JSON (schema vfopt.plan/1; with --refine vfopt.trajectory/1)")
    plan.add_argument(
        "--plot", metavar="FILE.png", type=PLOT,
        help="write the finger-space figure to FILE.png and the hand view to FILE_hand.png "
             "(with --refine also FILE_angles.png, and FILE_hand.png shows the refined path)",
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
    if not args.refine:
        warn_unused(args, REFINE_ONLY, "without --refine")
    refine = prepare_plan_refinement(args)
    result = planner.solve(problem, budget)
    if refine is not None:
        return refine(result, problem)
    outputs = Outputs()
    if args.plot:
        outputs.write("--plot", args.plot, lambda: write_plots(result, problem, args.plot))
    if args.json:
        write_json(plan_to_json(result, problem))
    else:
        print_summary(result, problem, outputs.written)
    outputs.finish()
    return EXIT_OK if result.success else EXIT_FAILED
