"""minlp never calls a feasible problem infeasible, and says which horizon it searched when it does."""

from __future__ import annotations

import numpy as np
import pytest

pytest.importorskip("casadi")

from vfopt.model import FingerState, HandGeometry, KinematicModel
from vfopt.optimize.minlp import MinlpOptions, MinlpSeed, seed_values, slots_needed, solve_minlp
from vfopt.optimize.segments import SegmentKind
from vfopt.planning.base import Budget, PlanStatus
from vfopt.planning.registry import REGISTRY
from vfopt.planning.validate import plan_violations
from vfopt.problem import Problem
from vfopt.problem_sets import random_feasible_pairs

MODEL = KinematicModel()
R, L, CCW, CW = SegmentKind.SLIDE_RIGHT, SegmentKind.SLIDE_LEFT, SegmentKind.ROLL_CCW, SegmentKind.ROLL_CW
# Issue 11's case: the goal closes in slide-on-right only; from the old fixed guess (slots
# right, left, right, nothing moving) bonmin's root relaxation stopped locally infeasible.
ONE_MODE_GOAL = Problem(FingerState(0.13, 0.119, 0), FingerState(0.086, 0.123, 0), name="one-mode-goal")


def test_the_old_fixed_guess_is_what_failed_and_a_seed_solves_it() -> None:
    options = MinlpOptions(horizon=3, slide_samples=3)
    unseeded = solve_minlp(MODEL, ONE_MODE_GOAL.start, ONE_MODE_GOAL.goal, options)
    assert not unseeded.feasible and unseeded.status == "INFEASIBLE" and unseeded.nodes == 0
    seed = MinlpSeed((L, R), (ONE_MODE_GOAL.goal.d_left_m, ONE_MODE_GOAL.goal.d_right_m))
    seeded = solve_minlp(MODEL, ONE_MODE_GOAL.start, ONE_MODE_GOAL.goal, options, seed)
    assert seeded.feasible and seeded.kinds == (L, R)


def test_slots_of_a_sequence() -> None:
    assert slots_needed((L, R)) == 2
    assert slots_needed((CCW,)) == 2  # an empty slot before the roll, and one after it
    assert slots_needed((R, CCW, R, L)) == 3
    assert slots_needed((R, CCW, CCW, L)) == 3  # an empty slot between the two rolls
    assert slots_needed((R, L, CW)) == 3


def test_seed_values_realise_the_sequence() -> None:
    start = FingerState(0.070, 0.075, 3)
    seed = MinlpSeed((R, CCW, R, L), (0.09, 0.08, 0.115))
    values = seed_values(seed, 4, MODEL, start)
    assert [values[f"y{h}"] for h in range(4)] == [1.0, 1.0, 0.0, 0.0]  # the empty last slot keeps slide-left
    assert values["u0"] == pytest.approx(0.015) and values["v0"] == 0.0
    assert (values["rp0"], values["rm0"], values["rp1"], values["rp2"]) == (1.0, 0.0, 0.0, 0.0)
    after_roll = MODEL.roll_end(FingerState(0.070, 0.09, 3), ccw=True)
    assert values["u1"] == pytest.approx(0.08 - after_roll.d_right_m)
    assert values["v2"] == pytest.approx(0.115 - after_roll.d_left_m)
    assert [values[f"sw{h}"] for h in range(3)] == [0.0, 1.0, 0.0]  # the roll is its own switch
    with pytest.raises(ValueError, match="needs 3 slots, the horizon has 2"):
        seed_values(seed, 2, MODEL, start)


def test_the_issue_case_is_solved_with_the_default_horizon() -> None:
    result = REGISTRY.create("minlp").solve(ONE_MODE_GOAL, Budget(time_s=60))
    assert result.status is PlanStatus.EXACT, result.message
    assert "horizon 3" in result.message
    assert plan_violations(result, MODEL, 0.001) == []


def test_an_infeasible_minlp_names_the_horizon_it_searched() -> None:
    too_short = REGISTRY.create("minlp", horizon=1).solve(ONE_MODE_GOAL, Budget(time_s=60))
    assert too_short.status is PlanStatus.INFEASIBLE
    assert "not reachable from the start by any mode sequence of up to 1 slide (the horizon set)" in too_short.message
    assert "need a horizon of 2" in too_short.message
    short = KinematicModel(HandGeometry(travel_min_m=0.065, travel_max_m=0.085))
    unreachable = Problem(FingerState(0.07, 0.07, 0), FingerState(0.075, 0.075, 1), model=short, true_model=short)
    result = REGISTRY.create("minlp").solve(unreachable, Budget(time_s=60))
    assert result.status is PlanStatus.INFEASIBLE
    assert "any mode sequence of up to 8 segments on the lattice" in result.message
    assert "the MINLP's horizon would be 3 slides" in result.message


@pytest.mark.slow
def test_minlp_is_never_infeasible_where_astar_plans() -> None:
    """Issue 11's property, over 100 seeded random feasible position-only problems."""
    pairs = random_feasible_pairs(MODEL, 100, np.random.default_rng(11), "same")
    astar, minlp = REGISTRY.create("astar"), REGISTRY.create("minlp")
    wrong = []
    for i, (start, goal) in enumerate(pairs):
        problem = Problem(start, goal, name=f"same-{i + 1}")
        if astar.solve(problem).status is not PlanStatus.EXACT:
            continue
        result = minlp.solve(problem, Budget(time_s=60))
        if result.status is PlanStatus.INFEASIBLE:
            wrong.append((problem.name, result.message))
        assert result.status is not PlanStatus.INFEASIBLE or "horizon" in result.message
    assert wrong == []
