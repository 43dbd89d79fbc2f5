"""The planner contract: what every planner must do, as one set of checks (the OMPL way).

The package's own contract test (tests/planning/test_contract.py) runs every check on
every registered planner; a plugin author runs the same on theirs::

    from vfopt import check_planner
    assert check_planner(lambda: MyPlanner("mine")) == []

Each check takes ``make_planner`` (a callable returning a fresh planner) and returns what
failed, in words (empty: it passed). Checked, on the paper's Fig. 4 and Fig. 5 problems:

- ``solves-fig4``, ``solves-fig5``: status ``exact``, the planner's own name on the
  result, a plan from the start to within half a lattice step of the goal with its
  orientation, valid waypoints (:func:`~vfopt.planning.validate.plan_violations`), the
  right rolls (exactly the turns needed when the planner claims a suboptimality bound;
  otherwise rolls that add up to them), a path longer than the object, a finite positive
  cost, a bound >= 1 if any, and counters (expansions > 0, generated >= expansions - 1);
- ``invalid-endpoints``: a start below the finger travel and a goal with no closed chain
  are the statuses ``invalid_start`` / ``invalid_goal``, with messages naming the limit
  (use :func:`~vfopt.planning.validate.endpoint_problem`, as every built-in planner does);
- ``infeasible``: an unreachable goal is the status ``infeasible`` ("not reachable" in
  the message) within the budget, not a hang;
- ``budget``: ``Budget(max_expansions=5)`` ends in ``timeout`` after exactly 5 expansions,
  with no bound, a valid partial plan, and at most ``1 + 5 *
  planner.max_actions_per_expansion`` waypoints (1 if the planner has no such attribute);
- ``deterministic``: two fresh planners give the same actions, cost and expansions.
"""

from __future__ import annotations

import math
from collections.abc import Callable

from vfopt.model import Action, FingerState, HandGeometry, KinematicModel
from vfopt.planning.base import Budget, Planner, PlanResult, PlanStatus
from vfopt.planning.validate import plan_violations
from vfopt.problem import Problem

MakePlanner = Callable[[], Planner]
Check = Callable[[MakePlanner, float], list[str]]

FIG4 = Problem(FingerState(0.070, 0.075, 3), FingerState(0.12, 0.12, 0), name="fig4")
FIG5 = Problem(FingerState(0.07, 0.07, 0), FingerState(0.12, 0.12, 0), name="fig5")
STEP_M = 0.001
"""The lattice step the checks assume by default (the built-in planners' 0.1 cm)."""
SOLVE_BUDGET = Budget(time_s=30)
BAD_START_MESSAGE = "d_left = 6.00 cm is below finger travel 6.50 cm by 0.50 cm"
PARTIAL_EXPANSIONS = 5


def check_planner(make_planner: MakePlanner, step_m: float = STEP_M) -> list[str]:
    """Run every check of :data:`CONTRACT` on a planner; what failed, each line naming its check.

    Parameters
    ----------
    make_planner
        Returns a fresh planner (called a few times: each check starts from a new one).
    step_m
        The planner's lattice step, for the goal tolerance and the slide lengths.
    """
    failures = []
    for name, check in CONTRACT:
        try:
            found = check(make_planner, step_m)
        except Exception as exc:  # a planner that raises fails its check; the others still run
            found = [f"raised {type(exc).__name__}: {exc}"]
        failures += [f"{name}: {failure}" for failure in found]
    return failures


def _solves(problem: Problem, turns: int) -> Check:
    def check(make_planner: MakePlanner, step_m: float) -> list[str]:
        planner = make_planner()
        return _valid_plan(planner.solve(problem, SOLVE_BUDGET), planner.name, problem, turns, step_m)

    return check


def _valid_plan(result: PlanResult, name: str, problem: Problem, turns: int, step_m: float) -> list[str]:
    if result.status is not PlanStatus.EXACT:
        return [f"expected status exact, found {result.status.value}: {result.message}"]
    if not result.waypoints:
        return ["expected waypoints with an exact plan, found none"]
    failures = []
    if result.solver != name:
        failures.append(f"expected the result's solver to be the planner's name {name!r}, found {result.solver!r}")
    first, last = result.waypoints[0].configuration.state, result.waypoints[-1].configuration.state
    if first != problem.start:
        failures.append(f"expected the plan to begin at the start {problem.start}, found {first}")
    off_m = max(abs(last.d_left_m - problem.goal.d_left_m), abs(last.d_right_m - problem.goal.d_right_m))
    if off_m > step_m / 2 + 1e-12:
        failures.append(f"expected the plan to end within {step_m / 2 * 1000:g} mm of the goal, "
                        f"found {off_m * 1000:.3g} mm away")
    if last.quarter_turns != problem.goal.quarter_turns:
        failures.append(f"expected the plan to end at quarter turn {problem.goal.quarter_turns}, "
                        f"found {last.quarter_turns}")
    failures += plan_violations(result, problem.model, step_m)
    rotations = result.metrics.rotations
    if result.suboptimality_bound is None:  # no optimality claim (e.g. OMPL): the rolls need only add up to the turn
        net = sum(1 if a is Action.ROTATE_CCW else -1 for a in result.actions if a.is_rotation)
        if (net - turns) % 4 != 0 or rotations < turns:
            failures.append(f"expected rolls adding up to {turns} quarter turn(s), found {rotations} "
                            f"with a net {net}")
    elif rotations != turns:
        failures.append(f"expected {turns} roll(s) from a planner with a suboptimality bound, found {rotations}")
    if not result.metrics.path_length_m > problem.model.obj.width_m:
        failures.append(f"expected a path longer than the object ({problem.model.obj.width_m * 100:g} cm), "
                        f"found {result.metrics.path_length_m * 100:.3g} cm")
    if not (math.isfinite(result.cost) and result.cost > 0):
        failures.append(f"expected a finite cost > 0, found {result.cost}")
    if result.suboptimality_bound is not None and not result.suboptimality_bound >= 1.0:
        failures.append(f"expected a suboptimality bound >= 1 or None, found {result.suboptimality_bound}")
    stats = result.stats
    if not (stats.expansions > 0 and stats.generated >= stats.expansions - 1):
        failures.append(f"expected expansions > 0 and generated >= expansions - 1, found {stats.expansions} "
                        f"expansions and {stats.generated} generated")
    return failures


def _invalid_endpoints(make_planner: MakePlanner, step_m: float) -> list[str]:
    planner = make_planner()
    failures = []
    result = planner.solve(Problem(FingerState(0.060, 0.075, 3), FIG4.goal))
    if result.status is not PlanStatus.INVALID_START or BAD_START_MESSAGE not in result.message:
        failures.append(f"a start below the travel: expected status invalid_start naming {BAD_START_MESSAGE!r}, "
                        f"found {result.status.value}: {result.message}")
    result = planner.solve(Problem(FIG4.start, FingerState(0.13, 0.07, 0)))
    if result.status is not PlanStatus.INVALID_GOAL or "no closed chain" not in result.message:
        failures.append(f"a goal with no closed chain: expected status invalid_goal saying 'no closed chain', "
                        f"found {result.status.value}: {result.message}")
    if result.waypoints:
        failures.append(f"an invalid goal: expected no waypoints, found {len(result.waypoints)}")
    return failures


def _infeasible(make_planner: MakePlanner, step_m: float) -> list[str]:
    short = KinematicModel(HandGeometry(travel_min_m=0.065, travel_max_m=0.085))
    problem = Problem(FingerState(0.07, 0.07, 0), FingerState(0.075, 0.075, 1), model=short, true_model=short)
    result = make_planner().solve(problem, SOLVE_BUDGET)
    if result.status is not PlanStatus.INFEASIBLE or "not reachable" not in result.message:
        return [f"a goal that cannot be reached: expected status infeasible saying 'not reachable', "
                f"found {result.status.value}: {result.message}"]
    return []


def _budget(make_planner: MakePlanner, step_m: float) -> list[str]:
    planner = make_planner()
    result = planner.solve(FIG4, Budget(max_expansions=PARTIAL_EXPANSIONS))
    failures = []
    if result.status is not PlanStatus.TIMEOUT:
        failures.append(f"expected status timeout, found {result.status.value}: {result.message}")
    if result.stats.expansions != PARTIAL_EXPANSIONS:
        failures.append(f"expected {PARTIAL_EXPANSIONS} expansions, found {result.stats.expansions}")
    if result.suboptimality_bound is not None:
        failures.append(f"expected no suboptimality bound on a timeout, found {result.suboptimality_bound}")
    # One expansion adds one action (A*), or one control held for up to N steps (OMPL).
    most = 1 + PARTIAL_EXPANSIONS * getattr(planner, "max_actions_per_expansion", 1)
    if not 1 <= len(result.waypoints) <= most:
        failures.append(f"expected a partial plan of 1 to {most} waypoints, found {len(result.waypoints)}")
    failures += plan_violations(result, FIG4.model, step_m)
    return failures


def _deterministic(make_planner: MakePlanner, step_m: float) -> list[str]:
    a, b = make_planner().solve(FIG4), make_planner().solve(FIG4)
    same_cost = a.cost == b.cost or (math.isnan(a.cost) and math.isnan(b.cost))
    if a.actions == b.actions and same_cost and a.stats.expansions == b.stats.expansions:
        return []
    return [f"two planners gave different plans for the same problem: {len(a.actions)} actions, cost {a.cost}, "
            f"{a.stats.expansions} expansions; then {len(b.actions)}, {b.cost}, {b.stats.expansions}"]


CONTRACT: tuple[tuple[str, Check], ...] = (
    ("solves-fig4", _solves(FIG4, 1)),
    ("solves-fig5", _solves(FIG5, 0)),
    ("invalid-endpoints", _invalid_endpoints),
    ("infeasible", _infeasible),
    ("budget", _budget),
    ("deterministic", _deterministic),
)
"""The checks, (name, check), in the order :func:`check_planner` runs them."""
