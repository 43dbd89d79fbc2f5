"""The OMPL adapter: availability, seeds, status mapping, budgets, simplification, validity.

The planner contract every solver meets (Fig. 4 and 5 exact, invalid start and goal,
unreachable goal, expansion budget, determinism) is tests/planning/test_contract.py; this
file tests what is particular to the OMPL planners.
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest

from vfopt.errors import ConfigError
from vfopt.model import Action, FingerState, HandGeometry, KinematicModel
from vfopt.planning.base import Budget, PlanStatus
from vfopt.planning.lattice import ACTIONS, Lattice
from vfopt.planning.registry import REGISTRY
from vfopt.planning.validate import plan_violations
from vfopt.problem import Problem, Tolerances, load_problems

pytest.importorskip("ompl")
pytestmark = pytest.mark.ompl

from vfopt.planning import ompl_planners  # noqa: E402
from vfopt.planning.ompl_planners import (  # noqa: E402
    Algorithm,
    OmplControlPlanner,
    available,
    simplify_path,
    straight_connection,
)

PROBLEMS = Path(__file__).resolve().parents[2] / "problems"
STEP_M = 0.001
FIG4 = Problem(FingerState(0.070, 0.075, 3), FingerState(0.12, 0.12, 0), name="fig4")
FIG5 = Problem(FingerState(0.07, 0.07, 0), FingerState(0.12, 0.12, 0), name="fig5")
RUNNABLE = ("ompl-rrt", "ompl-kpiece1", "ompl-est")


def test_runnable_planners_are_available_and_the_others_say_why() -> None:
    for name in RUNNABLE:
        assert REGISTRY.spec(name).available() is None
    for name, cls in (("ompl-sst", "SST"), ("ompl-pdst", "PDST")):
        why = REGISTRY.spec(name).available()
        assert why is not None and f"cannot construct control.{cls}" in why and "ompl-rrt" in why
        with pytest.raises(ConfigError, match=f"solver '{name}' is not available: .*control.{cls}"):
            REGISTRY.create(name)
    assert available(Algorithm.RRT) is None


def test_bad_parameters_are_config_errors() -> None:
    with pytest.raises(ConfigError, match=r"params.seed: expected a value >= 0, found -1"):
        REGISTRY.create("ompl-rrt", seed=-1)
    with pytest.raises(ConfigError, match=r"goal_bias: expected a value >= 0 and <= 1, found 2.0"):
        REGISTRY.create("ompl-rrt", goal_bias=2.0)
    with pytest.raises(ConfigError, match="has no parameter 'goal_bias'"):
        REGISTRY.create("ompl-est", goal_bias=0.1)  # the 2.0.1 bindings expose no setter for EST


@pytest.mark.parametrize("name", RUNNABLE)
def test_same_seed_same_plan_whatever_ran_before(name: str) -> None:
    first = REGISTRY.create(name, seed=1).solve(FIG4, Budget(time_s=30))
    REGISTRY.create(name, seed=4).solve(FIG5, Budget(time_s=30))  # consumes OMPL's RNGs in between
    again = REGISTRY.create(name, seed=1).solve(FIG4, Budget(time_s=30))
    other = REGISTRY.create(name, seed=7).solve(FIG4, Budget(time_s=30))
    assert first.status is PlanStatus.EXACT
    assert again.actions == first.actions and again.stats.expansions == first.stats.expansions
    assert again.stats.generated == first.stats.generated
    assert (other.stats.expansions, other.actions) != (first.stats.expansions, first.actions)


def test_reseeded_shares_the_lattice_and_matches_a_fresh_planner() -> None:
    planner = REGISTRY.create("ompl-rrt", seed=0)
    assert isinstance(planner, OmplControlPlanner)
    planner.solve(FIG5)
    twin = planner.reseeded(7)
    assert twin._lattices is planner._lattices and twin.params["seed"] == 7 and planner.params["seed"] == 0
    fresh = REGISTRY.create("ompl-rrt", seed=7).solve(FIG4)
    assert twin.solve(FIG4).actions == fresh.actions


@pytest.mark.parametrize("name", RUNNABLE)
def test_plans_on_benchmark_sets_pass_the_closed_chain_checks(name: str) -> None:
    problems = load_problems(PROBLEMS / "table2_task2.toml")[1:3] + load_problems(PROBLEMS / "hard.toml")[1:3]
    planner = REGISTRY.create(name, seed=1)
    for problem in problems:
        result = planner.solve(problem, Budget(time_s=20))
        assert result.status is PlanStatus.EXACT, (problem.name, result.message)
        assert plan_violations(result, problem.model, STEP_M) == [], problem.name
        last = result.waypoints[-1].configuration.state
        assert max(abs(last.d_left_m - problem.goal.d_left_m), abs(last.d_right_m - problem.goal.d_right_m)) < 1e-9
        assert last.quarter_turns == problem.goal.quarter_turns
        turns = (problem.goal.quarter_turns - problem.start.quarter_turns) % 4
        net = sum(1 if a is Action.ROTATE_CCW else -1 for a in result.actions if a.is_rotation)
        assert (net - turns) % 4 == 0
        # lattice costs of A*: a slide the step, a roll 2 l + gamma_rotate
        expected = sum(0.95 if a.is_rotation else STEP_M for a in result.actions)
        assert math.isclose(result.cost, expected, rel_tol=1e-9)


def test_unreachable_goal_is_infeasible_before_any_ompl_iteration() -> None:
    short = KinematicModel(HandGeometry(travel_min_m=0.065, travel_max_m=0.085))
    problem = Problem(FingerState(0.07, 0.07, 0), FingerState(0.075, 0.075, 1), model=short, true_model=short)
    result = REGISTRY.create("ompl-rrt").solve(problem, Budget(time_s=30))
    assert result.status is PlanStatus.INFEASIBLE
    assert result.stats.expansions == 0 and result.stats.generated == 0  # OMPL never iterated nor propagated
    assert "breadth-first search before planning" in result.message


def test_budget_stop_is_timeout_far_from_the_goal_and_approximate_within_tolerance() -> None:
    result = REGISTRY.create("ompl-rrt").solve(FIG4, Budget(max_expansions=3))
    assert result.status is PlanStatus.TIMEOUT and result.stats.expansions == 3
    assert "budget exhausted after 3 iterations" in result.message
    loose = Problem(FIG5.start, FIG5.goal, tolerances=Tolerances(position_m=0.2))
    result = REGISTRY.create("ompl-rrt").solve(loose, Budget(max_expansions=3))
    assert result.status is PlanStatus.APPROXIMATE, result.message
    assert result.success and result.suboptimality_bound is None
    assert plan_violations(result, loose.model, STEP_M) == []


class _TickingClock:
    """Stands in for the ``time`` module: every reading advances the clock by ``tick_s``, so a
    time budget becomes a number of readings, the same on any machine however loaded."""

    def __init__(self, tick_s: float) -> None:
        self.tick_s = tick_s
        self.now_s = 0.0

    def perf_counter(self) -> float:
        self.now_s += self.tick_s
        return self.now_s


def test_time_budget_is_kept(monkeypatch: pytest.MonkeyPatch) -> None:
    problem = load_problems(PROBLEMS / "hard.toml")[0]
    clock = _TickingClock(0.001)
    monkeypatch.setattr(ompl_planners, "time", clock)
    budget = Budget(time_s=0.05)
    result = REGISTRY.create("ompl-est", seed=5).solve(problem, budget)
    assert result.status is PlanStatus.TIMEOUT
    assert f"budget exhausted after {result.stats.expansions} iterations" in result.message
    # The clock is read once per OMPL iteration: the search stops at the first reading past
    # the deadline (one more reading times the stats), after about budget / tick iterations.
    assert budget.time_s <= result.stats.time_s <= budget.time_s + 2 * clock.tick_s + 1e-12
    assert budget.time_s / clock.tick_s - 3 <= result.stats.expansions <= budget.time_s / clock.tick_s
    assert result.waypoints and plan_violations(result, problem.model, STEP_M) == []


def test_simplification_never_costs_more_and_keeps_the_plan_valid() -> None:
    raw = REGISTRY.create("ompl-kpiece1", seed=2, simplify=False).solve(FIG4)
    simple = REGISTRY.create("ompl-kpiece1", seed=2).solve(FIG4)
    assert raw.stats.expansions == simple.stats.expansions  # the same OMPL run
    assert simple.cost < raw.cost and simple.metrics.actions < raw.metrics.actions
    assert "simplified from" in simple.message and "simplified" not in raw.message
    for result in (raw, simple):
        assert plan_violations(result, FIG4.model, STEP_M) == []


def _lattice() -> Lattice:
    return Lattice.build(KinematicModel(), STEP_M, FingerState(0.09, 0.09, 0))


def test_simplify_cuts_loops_and_shortcuts_a_detour() -> None:
    lattice = _lattice()
    up, down = ACTIONS.index(Action.LEFT_SLIDE_UP), ACTIONS.index(Action.LEFT_SLIDE_DOWN)
    right_up = ACTIONS.index(Action.RIGHT_SLIDE_UP)
    start = lattice.nearest_key(FingerState(0.09, 0.09, 0))
    assert start is not None
    keys, actions = [start[0]], []
    for action in [up] * 5 + [down] * 5 + [right_up] * 4 + [up] * 3 + [down] * 3:  # two loops
        keys.append(lattice.successors[action][keys[-1]])
        actions.append(action)
    assert min(keys) >= 0
    out_keys, out_actions = simplify_path(lattice, keys, actions, lattice.roll_cost_m(0.9))
    assert out_keys[0] == keys[0] and out_keys[-1] == keys[-1]
    assert out_actions == [right_up] * 4
    for a, k0, k1 in zip(out_actions, out_keys, out_keys[1:]):
        assert lattice.successors[a][k0] == k1


def test_straight_connection_follows_lattice_edges_or_gives_none() -> None:
    lattice = _lattice()
    a = lattice.nearest_key(FingerState(0.09, 0.09, 0))
    b = lattice.nearest_key(FingerState(0.095, 0.085, 0))
    far = lattice.nearest_key(FingerState(0.13, 0.065, 0))  # no closed chain there
    other_label = lattice.nearest_key(FingerState(0.095, 0.085, 1))
    assert a and b and far and other_label
    steps = straight_connection(lattice, a[0], b[0])
    assert steps is not None and len(steps) == 10 and steps[-1][1] == b[0]
    assert straight_connection(lattice, a[0], far[0]) is None
    assert straight_connection(lattice, a[0], other_label[0]) is None


def test_tree_is_recorded_for_plots_unless_disabled() -> None:
    result = REGISTRY.create("ompl-rrt").solve(FIG5)
    tree = result.expanded
    assert tree.ndim == 2 and tree.shape[1] == 3 and tree.shape[0] > 10
    assert np.all((tree[:, :2] >= 0.065 - 1e-9) & (tree[:, :2] <= 0.13 + 1e-9))
    assert set(np.unique(tree[:, 2])) <= {0.0, 1.0, 2.0, 3.0}
    assert REGISTRY.create("ompl-rrt", record_expanded=False).solve(FIG5).expanded.shape == (0, 3)
