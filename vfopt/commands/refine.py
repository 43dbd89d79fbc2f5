"""``vfopt refine PLAN.json``, and ``vfopt plan ... --refine``: a plan into a trajectory.

Exit codes (DESIGN.md): 0 the refinement solved, 1 it fell back to the time-parametrised
plan (or there was no plan), 2 bad input (an empty or inconsistent plan, a plan for another
hand, bad weights, an unknown solver option).
"""

from __future__ import annotations

import argparse
import json
import sys
from collections.abc import Callable
from pathlib import Path
from typing import TYPE_CHECKING, Any

from vfopt.commands.common import (
    EXIT_FAILED,
    EXIT_OK,
    plot_paths,
    print_summary,
    select_problem,
    write_json,
    write_plots,
)
from vfopt.commands.options import FIGURE_SUFFIXES, PLOT_NEEDS, Integer, OutputPath, Outputs
from vfopt.errors import ConfigError

if TYPE_CHECKING:
    from vfopt.optimize.objective import Objective
    from vfopt.optimize.refine import CasadiRefiner, RefineResult
    from vfopt.planning.base import PlanResult
    from vfopt.problem import Problem

OBJECTIVES = ("time", "length", "smooth")
DEFAULT_NLP_SOLVER = "sqpmethod+ipopt"  # vfopt.optimize.refine.default_solver()
DEFAULT_KNOTS = 12
REFINE_ONLY: tuple[tuple[str, str, object], ...] = (("objective", "--objective", None), ("weights", "--weight", []),
               ("nlp_solver", "--nlp-solver", DEFAULT_NLP_SOLVER), ("knots", "--knots", DEFAULT_KNOTS),
               ("nlp_options", "--option", []), ("allow_worse", "--allow-worse", False))
"""The refinement options (dest, flag, default): they do nothing without --refine."""
PLOT = OutputPath(FIGURE_SUFFIXES, needs=PLOT_NEEDS, what="figure")


def add_refine_arguments(parser: argparse.ArgumentParser, *, flag: bool) -> None:
    """The refinement options; with ``flag`` also ``--refine`` (for ``vfopt plan``)."""
    if flag:
        parser.add_argument(
            "--refine", action="store_true",
            help="refine the plan into a trajectory (CasADi); --json then prints vfopt.trajectory/1",
        )
    parser.add_argument(
        "--objective", choices=OBJECTIVES, default=None,
        help="what the refinement minimises (default time, or the optimization planner's own)",
    )
    parser.add_argument(
        "--weight", dest="weights", action="append", default=[], metavar="NAME=VALUE",
        help="override one objective weight (time, length, smooth; each >= 0), e.g. --weight length=0.5",
    )
    parser.add_argument(
        "--nlp-solver", default=DEFAULT_NLP_SOLVER,
        help="sqpmethod+ipopt (default: IPOPT where sqpmethod fails), ipopt, sqpmethod or fatrop",
    )
    parser.add_argument("--knots", type=Integer(1), default=DEFAULT_KNOTS,
                        help=f"knot intervals per slide segment (default {DEFAULT_KNOTS})")
    parser.add_argument(
        "--option", dest="nlp_options", action="append", default=[], metavar="KEY=VALUE",
        help="an NLP solver option (repeatable), e.g. --option max_iter=200 for IPOPT",
    )
    parser.add_argument(
        "--allow-worse", action="store_true",
        help="do not constrain the refined trajectory to be no slower and no longer than the plan",
    )


def register(commands: argparse._SubParsersAction) -> None:
    refine = commands.add_parser("refine", help="refine a plan (vfopt.plan/1 JSON) into a trajectory")
    refine.add_argument("plan", help="plan JSON from `vfopt plan --json`; '-' reads standard input")
    refine.add_argument(
        "--problem", metavar="FILE.toml",
        help="the problem the plan solves (its goal, limits and hand); default: the plan's hand, its first "
        "waypoint as the start and its last as the goal, default limits",
    )
    refine.add_argument("--case", type=Integer(1), help="which problem of a problem-set file (1-based)")
    add_refine_arguments(refine, flag=False)
    refine.add_argument("--json", action="store_true", help="print the trajectory as JSON (vfopt.trajectory/1)")
    refine.add_argument(
        "--plot", metavar="FILE.png", type=PLOT,
        help="write the finger angles over time to FILE.png and the object path in the hand to FILE_hand.png",
    )
    refine.set_defaults(handler=run)


# ---------------------------------------------------------------------------------------
def _settings(items: list[str], source: str) -> dict[str, object]:
    out: dict[str, object] = {}
    for item in items:
        key, sep, value = item.partition("=")
        if not sep or not key.strip():
            raise ConfigError(f"expected KEY=VALUE, found {item!r}", source=source)
        out[key.strip()] = _typed(value.strip())
    return out


def _typed(text: str) -> object:
    """Command-line text as the type a solver option needs: int, then float, else the string."""
    for kind in (int, float):
        try:
            return kind(text)
        except ValueError:
            continue
    return text


def make_refiner(args: argparse.Namespace) -> CasadiRefiner:
    from vfopt.optimize.refine import CasadiRefiner

    return CasadiRefiner(
        args.nlp_solver,
        slide_knots=args.knots,
        solver_options=_settings(args.nlp_options, "--option"),
        not_worse=not args.allow_worse,
    )


def make_objective(args: argparse.Namespace, default: str = "time") -> Objective:
    from vfopt.optimize.objective import Objective

    weights = _settings(args.weights, "--weight")
    try:
        return Objective.parse(args.objective or default, weights)
    except ConfigError as exc:
        raise ConfigError(str(exc), source="--weight" if weights else "--objective") from None


def prepare_plan_refinement(args: argparse.Namespace) -> Callable[[PlanResult, Problem], int] | None:
    """For ``vfopt plan --refine``: check the options now (before planning), refine later."""
    if not getattr(args, "refine", False):
        return None
    refiner = make_refiner(args)
    make_objective(args)  # bad weights fail before the search

    def finish(result: PlanResult, problem: Problem) -> int:
        return _refine_planned(args, refiner, result, problem)

    return finish


def _refine_planned(args: argparse.Namespace, refiner: CasadiRefiner, result: PlanResult, problem: Problem) -> int:
    from vfopt.optimize.serialize import no_plan_trajectory_json
    from vfopt.optimize.timing import time_parametrize
    from vfopt.planning.serialize import plan_to_json

    outputs = Outputs()
    if not result.success:
        if args.plot:
            outputs.write("--plot", args.plot, lambda: write_plots(result, problem, args.plot))
        if args.json:
            write_json(no_plan_trajectory_json(problem, plan_to_json(result, problem), make_objective(args)))
        else:
            print_summary(result, problem, outputs.written)
            print("  refined        not run: there is no plan to refine")
        outputs.finish()
        return EXIT_FAILED
    own = getattr(result, "refined", None)
    planner_objective = str(result.params.get("objective", "time"))
    if own is not None and own.success and args.objective in (None, planner_objective) and not args.weights:
        refined = own  # the optimization planner refined its own sequence already
    else:
        refined = refiner.refine(problem, result, make_objective(args, planner_objective))
    before = time_parametrize(problem, result)
    if args.plot:
        from vfopt.plots.trajectory import plot_angles, plot_refined_hand

        path, hand = plot_paths(args.plot)
        angles = path.with_name(f"{path.stem}_angles{path.suffix}")
        outputs.write("--plot", args.plot, lambda: write_plots(result, problem, args.plot, hand=False))
        outputs.write("--plot", str(hand), lambda: plot_refined_hand(refined, problem, hand, before))
        outputs.write("--plot", str(angles), lambda: plot_angles(refined, problem, angles, before))
    if args.json:
        write_json(_json(refined, problem, plan_to_json(result, problem)))
    else:
        print_summary(result, problem, [])
        _print_refined(refined, outputs.written)
    outputs.finish()
    return EXIT_OK if refined.success else EXIT_FAILED


def run(args: argparse.Namespace) -> int:
    from vfopt.model import KinematicModel
    from vfopt.optimize.serialize import hand_from_json, plan_from_json
    from vfopt.optimize.timing import time_parametrize
    from vfopt.problem import Problem

    refiner = make_refiner(args)
    objective = make_objective(args)
    source = "<stdin>" if args.plan == "-" else args.plan
    data = _read_json(args.plan, source)
    plan = plan_from_json(data, source)
    hand, obj = hand_from_json(data, source)
    if args.problem:
        problem = select_problem(args.problem, args.case)
        _same_hand(problem, hand, obj, source, args.problem)
        note = ""
    else:
        if not plan.waypoints:
            raise ConfigError(
                f"expected a plan with waypoints, found an empty plan (status {plan.status.value}: {plan.message})",
                source=source,
            )
        model = KinematicModel(hand, obj)
        name = str(data.get("problem", Path(source).stem)) if isinstance(data, dict) else "plan"
        problem = Problem(
            plan.waypoints[0].configuration.state, plan.waypoints[-1].configuration.state, model=model,
            true_model=model, name=name, source=source,
        )
        note = "goal: the plan's last waypoint (pass --problem for the problem's own goal and limits)"
    refined = refiner.refine(problem, plan, objective)
    outputs = Outputs()
    if args.plot:
        from vfopt.plots.trajectory import plot_angles, plot_refined_hand

        before = time_parametrize(problem, plan)
        path = Path(args.plot)
        hand_view = path.with_name(f"{path.stem}_hand{path.suffix}")
        outputs.write("--plot", args.plot, lambda: plot_angles(refined, problem, path, before))
        outputs.write("--plot", str(hand_view), lambda: plot_refined_hand(refined, problem, hand_view, before))
    if args.json:
        write_json(_json(refined, problem, None))
    else:
        print(f"{problem.name}: {refined.status.value}")
        if note:
            print(f"  {note}")
        _print_refined(refined, outputs.written)
    outputs.finish()
    return EXIT_OK if refined.success else EXIT_FAILED


def _read_json(path: str, source: str) -> Any:
    try:
        text = sys.stdin.read() if path == "-" else Path(path).read_text(encoding="utf-8")
    except OSError as exc:
        raise ConfigError(f"expected a readable plan file, found: {exc.strerror or exc}", source=source) from None
    try:
        return json.loads(text)
    except json.JSONDecodeError as exc:
        raise ConfigError(f"expected JSON (vfopt.plan/1), found invalid JSON: {exc}", source=source) from None


def _same_hand(problem: Problem, hand: Any, obj: Any, source: str, problem_path: str) -> None:
    model = problem.model
    pairs = (
        ("hand.palm_width_m", hand.palm_width_m, model.hand.palm_width_m),
        ("hand.finger_width_m", hand.finger_width_m, model.hand.finger_width_m),
        ("hand.object_width_m", obj.width_m, model.obj.width_m),
        ("hand.object_height_m", obj.height_m, model.obj.height_m),
        ("hand.travel_m[0]", hand.travel_min_m, model.hand.travel_min_m),
        ("hand.travel_m[1]", hand.travel_max_m, model.hand.travel_max_m),
        ("hand.left_range_rad[0]", hand.left_range.min_rad, model.hand.left_range.min_rad),
        ("hand.left_range_rad[1]", hand.left_range.max_rad, model.hand.left_range.max_rad),
        ("hand.right_range_rad[0]", hand.right_range.min_rad, model.hand.right_range.min_rad),
        ("hand.right_range_rad[1]", hand.right_range.max_rad, model.hand.right_range.max_rad),
    )
    for key, in_plan, in_problem in pairs:
        if abs(in_plan - in_problem) > 1e-12:
            raise ConfigError(
                f"expected the hand of {problem_path} ({in_problem:g}), found {in_plan:g}: the plan was made for a "
                "different hand geometry",
                source=source,
                key=key,
            )


def _json(refined: RefineResult, problem: Problem, plan: dict[str, Any] | None) -> dict[str, Any]:
    from vfopt.optimize.serialize import trajectory_to_json

    return trajectory_to_json(refined, problem, plan)


def _print_refined(refined: RefineResult, plots: list[Path]) -> None:
    """The refinement in words: the refined trajectory next to the plan, timed the same way."""
    m, s = refined.metrics, refined.stats
    lines = [f"  refined        {refined.status.value}: {s.solver} {s.solver_status}, {s.iterations} iterations, "
             f"{s.variables} variables, {s.constraints} constraints; build {s.build_time_s * 1000:.0f} ms, "
             f"solve {s.solve_time_s * 1000:.1f} ms"]
    if not refined.success:
        lines.append(f"                 {refined.message}")
    b = refined.baseline
    lines.append(f"  {'':14} {'refined':>10}  {'timed plan' if b is not None else '':>10}")
    rows = (("duration", "s", 1.0, ".3f", "duration_s"), ("sampled path", "cm", 100.0, ".2f", "path_length_m"),
            ("switches", "", 1.0, "d", "switches"))
    for label, unit, scale, fmt, name in rows:
        mine = format(getattr(m, name) * scale if unit else getattr(m, name), fmt)
        theirs = "" if b is None else format(getattr(b, name) * scale if unit else getattr(b, name), fmt)
        lines.append(f"  {label:14} {mine + (' ' + unit if unit else ''):>10}  "
                     f"{theirs + (' ' + unit if unit and theirs else ''):>10}")
    lines.append(f"  goal error     {m.goal_error_m * 1000:.3g} mm  (max chain residual {m.max_violation_m:.1e} m)")
    lines.append("  (sampled path: the polyline through the samples' object centres, not the plan's path length)")
    for plot in plots:
        lines.append(f"  wrote          {plot}")
    print("\n".join(lines))
