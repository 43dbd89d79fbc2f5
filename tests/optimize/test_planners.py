"""sequence-nlp and minlp beyond the shared contract: sequences, bounds, the refined trajectory."""

from __future__ import annotations

import math

import numpy as np
import pytest

pytest.importorskip("casadi")

from vfopt.model import FingerState, HandGeometry, KinematicModel, Rectangle
from vfopt.optimize.checks import trajectory_violations
from vfopt.optimize.planners import OptimizationPlanResult, exact_goal_ends
from vfopt.optimize.rounding import lattice_steps
from vfopt.optimize.segments import SegmentKind, end_state
from vfopt.optimize.sequences import _spread, allowed_rolls, enumerate_sequences
from vfopt.planning.base import Budget, PlanStatus
from vfopt.planning.lattice import Lattice
from vfopt.planning.registry import REGISTRY
from vfopt.planning.validate import plan_violations
from vfopt.problem import Problem

FIG4 = Problem(FingerState(0.070, 0.075, 3), FingerState(0.12, 0.12, 0), name="fig4")
FIG5 = Problem(FingerState(0.07, 0.07, 0), FingerState(0.12, 0.12, 0), name="fig5")
R, L, CCW, CW = SegmentKind.SLIDE_RIGHT, SegmentKind.SLIDE_LEFT, SegmentKind.ROLL_CCW, SegmentKind.ROLL_CW


def test_allowed_rolls_are_the_fewest_quarter_turns() -> None:
    assert allowed_rolls(0) == ((), 0)
    assert allowed_rolls(1) == ((CCW,), 1)
    assert allowed_rolls(-1) == ((CW,), 1)
    assert allowed_rolls(2) == ((CCW, CW), 2)


def test_spread_is_the_least_slide_length_within_feasible_runs() -> None:
    rng = np.random.default_rng(0)
    feasible = rng.random((7, 9)) > 0.25
    cost = np.where(rng.random((7, 9)) > 0.8, rng.random((7, 9)), math.inf)
    got = _spread(np.where(feasible, cost, math.inf), feasible, axis=1, step=1.0)
    for i in range(7):
        for j in range(9):
            best = math.inf
            for j0 in range(9):
                lo, hi = min(j, j0), max(j, j0)
                if feasible[i, lo : hi + 1].all():
                    best = min(best, cost[i, j0] + abs(j - j0))
            assert got[i, j] == best


def test_fig4_sequences_reach_the_goal_and_prune_the_rest() -> None:
    lattice = Lattice.build(FIG4.model, 0.001, FIG4.start)
    start = lattice.nearest_key(FIG4.start)[0]
    goal = lattice.nearest_key(FIG4.goal)[0]
    found = enumerate_sequences(lattice, start, goal, 4, lambda n: False)
    kinds = {c.kinds for c in found.candidates}
    assert (R, CCW, R, L) in kinds  # the A* plan's sequence
    assert all(sum(k.is_roll for k in c.kinds) == 1 for c in found.candidates)
    for c in found.candidates:  # each realisation really ends at the goal node
        end = end_state(FIG4.model, FIG4.start, c.kinds, c.slide_ends)
        assert abs(end.d_left_m - 0.12) < 1e-9 and abs(end.d_right_m - 0.12) < 1e-9 and end.quarter_turns == 0
        steps = lattice_steps(lattice, start, goal, c.kinds, c.slide_ends)
        assert steps is not None and len(steps) == round(c.slide_length_m / 0.001) + 1
    cut = enumerate_sequences(lattice, start, goal, 4, lambda n: n >= 3)
    assert cut.budget_hit and cut.expansions == 3


def test_exact_goal_ends_move_the_last_slides() -> None:
    kinds = (R, CCW, R, L)
    ends = exact_goal_ends(FIG4.model, FIG4.start, kinds, (0.1, 0.1196, 0.1203), FingerState(0.1204, 0.1199, 0))
    assert ends[0] == 0.1 and ends[1] == pytest.approx(0.1199) and ends[2] == pytest.approx(0.1204)


@pytest.fixture(scope="module")
def sequence_nlp():  # type: ignore[no-untyped-def]
    return REGISTRY.create("sequence-nlp")


def test_sequence_nlp_reaches_an_off_lattice_goal_exactly(sequence_nlp) -> None:  # type: ignore[no-untyped-def]
    problem = Problem(FIG5.start, FingerState(0.1183, 0.1217, 0))
    result = sequence_nlp.solve(problem, Budget(time_s=30))
    assert isinstance(result, OptimizationPlanResult)
    assert result.status is PlanStatus.EXACT, result.message
    assert plan_violations(result, problem.model, 0.001) == []
    last = result.waypoints[-1].configuration.state
    assert (last.d_left_m, last.d_right_m) == pytest.approx((0.118, 0.122), abs=1e-9)  # the lattice node
    refined = result.refined
    assert refined is not None and refined.success
    assert refined.metrics.goal_reached and refined.metrics.goal_error_m < 1e-9  # the goal itself
    assert trajectory_violations(refined.trajectory, problem) == []
    assert result.nlp_solves >= 1 and f"solved {result.nlp_solves} NLP" in result.message
    assert result.sequence == refined.sequence and result.cost == pytest.approx(refined.objective)
    assert refined.baseline is not None and not refined.baseline.goal_reached  # the lattice plan stops short


def test_sequence_nlp_with_one_segment_too_few_is_infeasible(sequence_nlp) -> None:  # type: ignore[no-untyped-def]
    planner = REGISTRY.create("sequence-nlp", max_segments=3)
    result = planner.solve(FIG4)
    assert result.status is PlanStatus.INFEASIBLE
    assert "not reachable from the start by any mode sequence of up to 3 segments" in result.message


def test_minlp_refines_its_sequence_and_reports_bonmin() -> None:
    result = REGISTRY.create("minlp").solve(FIG5, Budget(time_s=30))
    assert isinstance(result, OptimizationPlanResult)
    assert result.status is PlanStatus.EXACT, result.message
    assert "bonmin: SUCCESS" in result.message
    assert result.stats.expansions > 0 and result.stats.generated > 0
    assert result.refined is not None and result.refined.success
    assert trajectory_violations(result.refined.trajectory, FIG5) == []
    assert result.suboptimality_bound is not None and result.suboptimality_bound >= 1.0  # its lattice gap


def test_minlp_short_horizon_cannot_roll() -> None:
    short = KinematicModel(HandGeometry(travel_min_m=0.065, travel_max_m=0.085))
    problem = Problem(FingerState(0.07, 0.07, 0), FingerState(0.075, 0.075, 1), model=short, true_model=short)
    result = REGISTRY.create("minlp", horizon=1).solve(problem)
    assert result.status is PlanStatus.INFEASIBLE
    assert "the MINLP's horizon would be 1 slide)" in result.message
    from vfopt.optimize.minlp import MinlpOptions, solve_minlp

    outcome = solve_minlp(short, problem.start, problem.goal, MinlpOptions(horizon=1))
    assert not outcome.feasible and "horizon of one slide leaves no room for a roll" in outcome.message


def test_a_rectangle_is_refined_and_planned_by_both() -> None:
    rectangle = KinematicModel(obj=Rectangle(0.02, 0.03))  # extents swap with every roll
    problem = Problem(FingerState(0.066, 0.101, 3), FingerState(0.122, 0.127, 2), model=rectangle,
                      true_model=rectangle)
    for name in ("sequence-nlp", "minlp"):
        result = REGISTRY.create(name).solve(problem, Budget(time_s=30))
        assert result.status is PlanStatus.EXACT, (name, result.message)
        assert plan_violations(result, rectangle, 0.001) == []
        assert result.refined is not None and result.refined.success, (name, result.refined)
        assert trajectory_violations(result.refined.trajectory, problem) == []
        assert result.refined.metrics.goal_reached
        assert any(k.is_roll for k in result.sequence)


def test_start_at_the_goal_needs_no_action(sequence_nlp) -> None:  # type: ignore[no-untyped-def]
    problem = Problem(FingerState(0.09, 0.09, 0), FingerState(0.09, 0.09, 0))
    for planner in (sequence_nlp, REGISTRY.create("minlp")):
        result = planner.solve(problem)
        assert result.status is PlanStatus.EXACT and len(result.waypoints) == 1 and result.cost == 0.0
        assert result.refined is not None and result.refined.success
        assert result.refined.metrics.duration_s == 0.0


@pytest.mark.parametrize("name", ["sequence-nlp", "minlp"])
def test_the_optimization_planners_report_their_gap_on_the_lattice(name: str) -> None:
    """suboptimality_bound: the waypoints' lattice cost (eqs. 5-6) over A*'s optimum on the same lattice."""
    optimum = REGISTRY.create("astar").solve(FIG4).cost
    result = REGISTRY.create(name).solve(FIG4, Budget(time_s=60))
    roll = FIG4.model.obj.width_m + FIG4.model.obj.height_m + 0.9
    lattice_cost = sum(roll if a.is_rotation else 0.001 for a in result.actions)
    assert result.suboptimality_bound == pytest.approx(max(1.0, lattice_cost / optimum), rel=1e-12)
    assert result.suboptimality_bound >= 1.0
