"""One contract over every registered planner (the OMPL way: one test, all planners)."""

from __future__ import annotations

import math

import pytest

from vfopt.model import Action, FingerState, HandGeometry, KinematicModel
from vfopt.planning.base import Budget, PlanStatus
from vfopt.planning.registry import REGISTRY
from vfopt.planning.validate import plan_violations
from vfopt.problem import Problem

FIG4 = Problem(FingerState(0.070, 0.075, 3), FingerState(0.12, 0.12, 0), name="fig4")
FIG5 = Problem(FingerState(0.07, 0.07, 0), FingerState(0.12, 0.12, 0), name="fig5")
AVAILABLE = [name for name in REGISTRY.names() if REGISTRY.spec(name).available() is None]
STEP_M = 0.001


def _create(name: str):  # type: ignore[no-untyped-def]
    return REGISTRY.create(name)


@pytest.mark.parametrize("name", AVAILABLE)
@pytest.mark.parametrize("problem", [FIG4, FIG5], ids=["fig4", "fig5"])
def test_solves_with_a_valid_plan(name: str, problem: Problem) -> None:
    result = _create(name).solve(problem, Budget(time_s=30))
    assert result.status is PlanStatus.EXACT, result.message
    assert result.solver == name
    first, last = result.waypoints[0].configuration.state, result.waypoints[-1].configuration.state
    assert first == problem.start
    assert abs(last.d_left_m - problem.goal.d_left_m) <= STEP_M / 2 + 1e-12
    assert abs(last.d_right_m - problem.goal.d_right_m) <= STEP_M / 2 + 1e-12
    assert last.quarter_turns == problem.goal.quarter_turns
    assert plan_violations(result, problem.model, STEP_M) == []
    turns = 1 if problem is FIG4 else 0
    if result.suboptimality_bound is None:  # no optimality claim (e.g. OMPL): the rolls need only add up to the turn
        net = sum(1 if a is Action.ROTATE_CCW else -1 for a in result.actions if a.is_rotation)
        assert (net - turns) % 4 == 0 and result.metrics.rotations >= turns
    else:
        assert result.metrics.rotations == turns
    assert result.metrics.path_length_m > problem.model.obj.width_m
    assert math.isfinite(result.cost) and result.cost > 0
    assert result.suboptimality_bound is None or result.suboptimality_bound >= 1.0
    assert result.stats.expansions > 0 and result.stats.generated >= result.stats.expansions - 1


@pytest.mark.parametrize("name", AVAILABLE)
def test_invalid_start_and_goal_are_statuses_naming_the_limit(name: str) -> None:
    planner = _create(name)
    bad_start = Problem(FingerState(0.060, 0.075, 3), FIG4.goal)
    result = planner.solve(bad_start)
    assert result.status is PlanStatus.INVALID_START
    assert "d_left = 6.00 cm is below finger travel 6.50 cm by 0.50 cm" in result.message
    bad_goal = Problem(FIG4.start, FingerState(0.13, 0.07, 0))
    result = planner.solve(bad_goal)
    assert result.status is PlanStatus.INVALID_GOAL
    assert "no closed chain" in result.message
    assert result.waypoints == ()


@pytest.mark.parametrize("name", AVAILABLE)
def test_unreachable_goal_is_infeasible_not_a_hang(name: str) -> None:
    short = KinematicModel(HandGeometry(travel_min_m=0.065, travel_max_m=0.085))
    problem = Problem(FingerState(0.07, 0.07, 0), FingerState(0.075, 0.075, 1), model=short, true_model=short)
    result = _create(name).solve(problem, Budget(time_s=30))
    assert result.status is PlanStatus.INFEASIBLE
    assert "not reachable" in result.message


@pytest.mark.parametrize("name", AVAILABLE)
def test_budget_ends_in_timeout_with_a_partial_plan(name: str) -> None:
    planner = _create(name)
    result = planner.solve(FIG4, Budget(max_expansions=5))
    assert result.status is PlanStatus.TIMEOUT
    assert result.stats.expansions == 5
    assert result.suboptimality_bound is None
    # One expansion adds one action (A*), or one control held for up to N steps (OMPL).
    assert 1 <= len(result.waypoints) <= 1 + 5 * getattr(planner, "max_actions_per_expansion", 1)
    assert plan_violations(result, FIG4.model, STEP_M) == []


@pytest.mark.parametrize("name", AVAILABLE)
def test_deterministic(name: str) -> None:
    a = _create(name).solve(FIG4)
    b = _create(name).solve(FIG4)
    assert a.actions == b.actions and a.cost == b.cost and a.stats.expansions == b.stats.expansions
