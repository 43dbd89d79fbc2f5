"""ARA*: plans of falling cost with honest bounds, ending at A*'s optimum."""

from __future__ import annotations

import math

import numpy as np
import pytest

from vfopt.model import FingerState, KinematicModel
from vfopt.planning.base import Budget, PlanStatus
from vfopt.planning.registry import REGISTRY
from vfopt.planning.serialize import plan_to_json
from vfopt.planning.validate import plan_violations
from vfopt.problem import Problem
from vfopt.problem_sets import random_feasible_pairs

MODEL = KinematicModel()
FIG4 = Problem(FingerState(0.070, 0.075, 3), FingerState(0.12, 0.12, 0), name="fig4")
_RNG = np.random.default_rng(7)
RANDOM = [
    Problem(s, g, name=f"random-{i}")
    for i, (s, g) in enumerate(
        random_feasible_pairs(MODEL, 6, _RNG, "same") + random_feasible_pairs(MODEL, 10, _RNG, "different")
    )
]
SETTINGS = [{"heuristic": "paper"}, {"heuristic": "paper", "epsilon": 5.0, "epsilon_step": 1.0}, {}]


def _optimum(problem: Problem) -> float:
    return REGISTRY.create("astar").solve(problem).cost


@pytest.mark.parametrize("params", SETTINGS, ids=["paper", "paper-eps5", "defaults"])
def test_costs_and_bounds_fall_and_the_last_plan_is_astars_optimum(params: dict[str, object]) -> None:
    planner = REGISTRY.create("arastar", **params)
    several = 0
    for problem in [FIG4, *RANDOM]:
        result = planner.solve(problem, Budget(time_s=60))
        assert result.status is PlanStatus.EXACT, result.message
        solutions = result.solutions
        assert solutions and solutions == result.improvements
        for before, after in zip(solutions, solutions[1:]):
            assert after.cost <= before.cost and after.bound is not None and before.bound is not None
            assert after.bound <= before.bound
            assert after.cost < before.cost or after.bound < before.bound  # only improvements are published
            assert after.time_s >= before.time_s and after.expansions >= before.expansions
        several += len(solutions) > 1
        assert solutions[-1].bound == 1.0 and result.suboptimality_bound == 1.0
        assert result.cost == pytest.approx(_optimum(problem), abs=1e-9)
        assert result.cost == pytest.approx(solutions[-1].cost, abs=1e-12)
        assert plan_violations(result, problem.model, 0.001) == []
    if params.get("heuristic") == "paper":
        assert several >= 3  # the repairs do lower the bound on these problems


@pytest.mark.parametrize("max_expansions", [100, 300, 1000, 3000])
def test_every_published_bound_is_honest_even_when_the_budget_cuts_the_search(max_expansions: int) -> None:
    planner = REGISTRY.create("arastar", heuristic="paper", epsilon=4.0)
    for problem in [FIG4, *RANDOM]:
        optimum = _optimum(problem)
        result = planner.solve(problem, Budget(max_expansions=max_expansions))
        for solution in result.solutions:
            assert solution.cost >= optimum - 1e-9
            if solution.bound is not None:
                assert 1.0 <= solution.bound <= 4.0
                assert solution.cost <= solution.bound * optimum + 1e-9, (problem.name, solution)
        if result.status is PlanStatus.EXACT:
            assert result.suboptimality_bound == result.solutions[-1].bound
            assert result.cost == pytest.approx(result.solutions[-1].cost, abs=1e-12)
        else:
            assert result.status is PlanStatus.TIMEOUT and result.solutions == ()
            assert result.stats.expansions == max_expansions


def test_fig4_with_the_papers_heuristic_publishes_twice() -> None:
    """Epsilon 3: the first plan is already optimal in cost, proven within 1.05; the repairs prove it optimal."""
    result = REGISTRY.create("arastar", heuristic="paper").solve(FIG4, Budget(time_s=60))
    first, last = result.solutions[0], result.solutions[-1]
    assert len(result.solutions) == 2
    assert first.cost == pytest.approx(last.cost, abs=1e-12) and 1.0 < first.bound < 1.1 and last.bound == 1.0
    assert first.expansions < last.expansions
    assert "2 plans of falling cost or bound, proven optimal" in result.message


def test_a_budget_after_the_first_plan_returns_it_with_its_bound() -> None:
    result = REGISTRY.create("arastar", heuristic="paper").solve(FIG4, Budget(max_expansions=500))
    assert result.status is PlanStatus.EXACT and len(result.solutions) == 1
    assert result.suboptimality_bound == result.solutions[0].bound and result.suboptimality_bound > 1.0
    assert "proven within" in result.message


def test_the_json_carries_the_solutions_over_time() -> None:
    result = REGISTRY.create("arastar", heuristic="paper").solve(FIG4, Budget(time_s=60))
    data = plan_to_json(result, FIG4)
    assert [s["bound"] for s in data["solutions"]] == [s.bound for s in result.solutions]
    assert set(data["solutions"][0]) == {"time_s", "cost", "bound", "expansions"}
    single = REGISTRY.create("wastar-smooth").solve(FIG4)
    (only,) = plan_to_json(single, FIG4)["solutions"]
    assert only["cost"] == single.cost and only["bound"] == 2.0 and only["time_s"] == single.stats.time_s


def test_an_unreachable_goal_is_infeasible() -> None:
    from vfopt.model import HandGeometry

    short = KinematicModel(HandGeometry(travel_min_m=0.065, travel_max_m=0.085))
    problem = Problem(FingerState(0.07, 0.07, 0), FingerState(0.075, 0.075, 1), model=short, true_model=short)
    result = REGISTRY.create("arastar").solve(problem)
    assert result.status is PlanStatus.INFEASIBLE and result.solutions == ()
    assert math.isnan(result.cost)
