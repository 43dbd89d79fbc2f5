"""The benchmark problem sets: random100, hard (the "hard" generator) and the infeasible cases."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from vfopt.errors import ConfigError
from vfopt.model import KinematicModel
from vfopt.planning.base import Budget, PlanStatus
from vfopt.planning.lattice import Lattice
from vfopt.planning.registry import REGISTRY
from vfopt.problem import load_problem, load_problems, problems_from_dict
from vfopt.problem_sets import HARD_MARGIN_M, hard_pairs

PROBLEMS = Path(__file__).resolve().parents[2] / "problems"
STEP_M = 0.001


def near_travel_end(model: KinematicModel, d_left: float, d_right: float) -> bool:
    hand = model.hand
    return any(d <= hand.travel_min_m + HARD_MARGIN_M + 1e-9 or d >= hand.travel_max_m - HARD_MARGIN_M - 1e-9
               for d in (d_left, d_right))


def test_random100_is_100_distinct_reachable_pairs_with_a_label_change() -> None:
    problems = load_problems(PROBLEMS / "random100.toml")
    assert [p.name for p in problems[:2]] == ["random100-1", "random100-2"] and len(problems) == 100
    assert len({(p.start, p.goal) for p in problems}) == 100
    lattice = Lattice.build(problems[0].model, STEP_M, problems[0].start)
    for p in problems:
        assert p.start.quarter_turns != p.goal.quarter_turns
        start, goal = lattice.nearest_key(p.start), lattice.nearest_key(p.goal)
        assert start and goal and start[1] < 1e-9 and goal[1] < 1e-9
        assert lattice.reachable(start[0])[goal[0]]


def test_hard_pairs_start_and_end_near_travel_ends_half_a_turn_apart() -> None:
    problems = load_problems(PROBLEMS / "hard.toml")
    assert len(problems) == 20
    lattice = Lattice.build(problems[0].model, STEP_M, problems[0].start)
    for p in problems:
        for state in (p.start, p.goal):
            assert near_travel_end(p.model, state.d_left_m, state.d_right_m), (p.name, state)
            assert p.model.feasible_modes(state)
        assert (p.goal.quarter_turns - p.start.quarter_turns) % 4 == 2
        start, goal = lattice.nearest_key(p.start), lattice.nearest_key(p.goal)
        assert start and goal and lattice.reachable(start[0])[goal[0]]


def test_hard_plans_need_two_rolls_or_more() -> None:
    planner = REGISTRY.create("wastar-smooth")
    for p in load_problems(PROBLEMS / "hard.toml")[:8]:
        result = planner.solve(p, Budget(time_s=10))
        assert result.status is PlanStatus.EXACT and result.metrics.rotations >= 2


def test_hard_generator_is_seeded_and_needs_orientation_different() -> None:
    model = KinematicModel()
    a = hard_pairs(model, 4, np.random.default_rng(1), "different")
    assert a == hard_pairs(model, 4, np.random.default_rng(1), "different")
    assert a != hard_pairs(model, 4, np.random.default_rng(2), "different")
    with pytest.raises(ConfigError, match=r"expected orientation 'different' for generator 'hard'.*found 'same'"):
        hard_pairs(model, 4, np.random.default_rng(1), "same")
    with pytest.raises(ConfigError, match=r"set: orientation: expected orientation 'different'"):
        problems_from_dict({"set": {"generator": "hard", "count": 2, "seed": 1}}, "x.toml")
    same = problems_from_dict({"set": {"generator": "hard", "count": 3, "seed": 1, "orientation": "different"}},
                              "x.toml")
    assert [(p.start, p.goal) for p in same] == hard_pairs(model, 3, np.random.default_rng(1), "different")


@pytest.mark.parametrize(
    ("stem", "status", "phrase"),
    [
        ("unreachable_short_travel", PlanStatus.INFEASIBLE, "not reachable"),
        ("unreachable_big_object", PlanStatus.INFEASIBLE, "not reachable"),
        ("start_outside_travel", PlanStatus.INVALID_START, "d_left = 6.00 cm is below finger travel 6.50 cm"),
        ("goal_no_closed_chain", PlanStatus.INVALID_GOAL, "no closed chain"),
        ("goal_joint_limit", PlanStatus.INVALID_GOAL, "theta_right = 36.2 deg is below its joint limit 37.5 deg"),
    ],
)
@pytest.mark.parametrize("solver", ["astar", "ompl-rrt"])
def test_infeasible_cases_give_their_status(stem: str, status: PlanStatus, phrase: str, solver: str) -> None:
    if solver.startswith("ompl"):
        pytest.importorskip("ompl")
    problem = load_problem(PROBLEMS / "infeasible" / f"{stem}.toml")
    result = REGISTRY.create(solver).solve(problem, Budget(time_s=10))
    assert result.status is status and phrase in result.message
