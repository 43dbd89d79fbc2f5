"""The A* family: optimality against Dijkstra, the epsilon bound, heuristic properties."""

from __future__ import annotations

import heapq
import math

import numpy as np
import pytest

from vfopt.model import Action, AngleRange, FingerState, HandGeometry, KinematicModel, Mode, Rectangle
from vfopt.planning.astar import BestFirstSearch
from vfopt.planning.heuristics import heuristic_table
from vfopt.planning.lattice import ACTIONS, Lattice
from vfopt.planning.registry import REGISTRY
from vfopt.problem import Problem

MODEL = KinematicModel()
STEP = 0.001
GAMMA_ROTATE = 0.9
FIG4 = Problem(FingerState(0.070, 0.075, 3), FingerState(0.12, 0.12, 0), name="fig4")


def _lattice() -> Lattice:
    return Lattice.build(MODEL, STEP, FingerState(0.070, 0.075, 0))


def _costs(lattice: Lattice) -> list[float]:
    return [lattice.roll_cost_m(GAMMA_ROTATE) if a.is_rotation else lattice.step_m for a in ACTIONS]


def _cost_to_go(lattice: Lattice, goal: int) -> np.ndarray:
    """Exact cost to ``goal`` from every key: Dijkstra over the reversed edges."""
    preds: list[list[tuple[int, float]]] = [[] for _ in range(lattice.size)]
    for table, cost in zip(lattice.successors, _costs(lattice)):
        for key, nxt in enumerate(table):
            if nxt >= 0:
                preds[nxt].append((key, cost))
    dist = np.full(lattice.size, math.inf)
    dist[goal] = 0.0
    heap = [(0.0, goal)]
    while heap:
        d, key = heapq.heappop(heap)
        if d > dist[key]:
            continue
        for prev, cost in preds[key]:
            if d + cost < dist[prev]:
                dist[prev] = d + cost
                heapq.heappush(heap, (d + cost, prev))
    return dist


def _random_problems(count: int, seed: int) -> list[Problem]:
    lattice = _lattice()
    rng = np.random.default_rng(seed)
    feasible = np.flatnonzero(
        (lattice.slide_ok[Mode.SLIDE_LEFT] | lattice.slide_ok[Mode.SLIDE_RIGHT]).ravel()
    )
    problems = []
    while len(problems) < count:
        start, goal = rng.choice(feasible, size=2, replace=False)
        if lattice.reachable(int(start))[goal]:
            problems.append(Problem(lattice.state(int(start)), lattice.state(int(goal))))
    return problems


RANDOM = _random_problems(12, seed=7)


@pytest.mark.parametrize("heuristic", ["paper", "shift"])
def test_astar_cost_equals_dijkstra(heuristic: str) -> None:
    lattice = _lattice()
    for problem in [FIG4, *RANDOM[:4]]:
        goal_key = lattice.nearest_key(problem.goal)[0]  # type: ignore[index]
        start_key = lattice.nearest_key(problem.start)[0]  # type: ignore[index]
        exact = _cost_to_go(lattice, goal_key)[start_key]
        result = BestFirstSearch("astar", heuristic=heuristic).solve(problem)
        assert result.cost == pytest.approx(exact, abs=1e-9)
        assert result.suboptimality_bound == 1.0


@pytest.mark.parametrize("heuristic", ["paper", "shift"])
def test_heuristics_are_admissible_and_consistent(heuristic: str) -> None:
    lattice = _lattice()
    goal = lattice.nearest_key(FingerState(0.12, 0.12, 0))[0]  # type: ignore[index]
    h = np.asarray(heuristic_table(lattice, goal, heuristic, GAMMA_ROTATE))
    exact = _cost_to_go(lattice, goal)
    reachable = np.isfinite(exact)
    assert reachable.sum() > 1000
    assert np.all(h[reachable] <= exact[reachable] + 1e-9)
    for table, cost in zip(lattice.successors, _costs(lattice)):
        succ = np.asarray(table)
        has = succ >= 0
        assert np.all(h[has] <= cost + h[succ[has]] + 1e-9)


def test_shift_heuristic_dominates_the_papers() -> None:
    lattice = _lattice()
    goal = lattice.nearest_key(FingerState(0.12, 0.12, 0))[0]  # type: ignore[index]
    paper = np.asarray(heuristic_table(lattice, goal, "paper", GAMMA_ROTATE))
    shift = np.asarray(heuristic_table(lattice, goal, "shift", GAMMA_ROTATE))
    assert np.all(shift >= paper - 1e-12)
    assert np.mean(shift > paper + 1e-9) > 0.3


@pytest.mark.parametrize("heuristic", ["paper", "shift"])
@pytest.mark.parametrize("epsilon", [1.5, 2.0, 3.0])
def test_weighted_costs_are_within_the_bound(heuristic: str, epsilon: float) -> None:
    astar = REGISTRY.create("astar", heuristic=heuristic)
    wastar = REGISTRY.create("wastar", epsilon=epsilon, heuristic=heuristic)
    smooth = REGISTRY.create("wastar-smooth", epsilon=epsilon, beta=0.1, heuristic=heuristic)
    for problem in [FIG4, *RANDOM]:
        best = astar.solve(problem).cost
        for planner in (wastar, smooth):
            result = planner.solve(problem)
            assert best - 1e-9 <= result.cost <= epsilon * best + 1e-9, problem
            assert result.suboptimality_bound == epsilon


def test_astar_smooth_is_still_optimal() -> None:
    astar = REGISTRY.create("astar")
    smooth = REGISTRY.create("astar-smooth", beta=0.7)
    for problem in [FIG4, *RANDOM[:6]]:
        assert smooth.solve(problem).cost == pytest.approx(astar.solve(problem).cost, abs=1e-9)


# A left finger that opens only to upright (45 to 90 deg) and a 2 cm cube: the feasible region is
# narrow, so a beta-shortened run of one action reaches some nodes first by a detour. On each
# problem below, A* with beta = 0.7 expands such a node, later finds it cheaper and expands it
# again; without the re-expansion its cost comes out higher (measured with the "paper"
# heuristic: 2.966, 1.997, 1.995 against the optimal 2.920, 1.965, 1.969; with "shift" on the
# second: 1.983 against 1.965).
NARROW = KinematicModel(HandGeometry(left_range=AngleRange.from_degrees(45.0, 90.0)), Rectangle.square(0.02))
REEXPANDED = [
    Problem(FingerState(*start), FingerState(*goal), model=NARROW, true_model=NARROW)
    for start, goal in (
        ((0.125, 0.090, 3), (0.085, 0.070, 0)),
        ((0.117, 0.096, 2), (0.069, 0.073, 0)),
        ((0.118, 0.105, 3), (0.087, 0.065, 1)),
    )
]


@pytest.mark.parametrize("heuristic", ["paper", "shift"])
def test_astar_smooth_reexpands_improved_nodes_and_stays_optimal(heuristic: str) -> None:
    reopened = 0
    for problem in REEXPANDED:
        result = REGISTRY.create("astar-smooth", heuristic=heuristic).solve(problem)  # beta = 0.7
        lattice = Lattice.build(NARROW, STEP, problem.start)
        goal_key = lattice.nearest_key(problem.goal)[0]  # type: ignore[index]
        start_key = lattice.nearest_key(problem.start)[0]  # type: ignore[index]
        assert result.cost == pytest.approx(_cost_to_go(lattice, goal_key)[start_key], abs=1e-9), problem
        reopened += result.stats.reopened
    assert reopened > 0  # the problems exercise the re-expansion


def test_ties_go_to_the_later_generated_node() -> None:
    """One step up each finger: both children of the start have the same f and h; the one
    generated later (successors come in ACTIONS order) is expanded first, so the plan moves
    the right finger first. The goal then beats the other child on h (0 against one step)."""
    assert ACTIONS.index(Action.LEFT_SLIDE_UP) < ACTIONS.index(Action.RIGHT_SLIDE_UP)
    problem = Problem(FingerState(0.090, 0.090, 0), FingerState(0.091, 0.091, 0))
    for node in ("state", "state-action"):
        result = BestFirstSearch("astar", node=node).solve(problem)
        assert result.actions == (Action.RIGHT_SLIDE_UP, Action.LEFT_SLIDE_UP), node
        np.testing.assert_allclose(result.expanded, [[0.090, 0.090, 0], [0.090, 0.091, 0]], atol=1e-12)


def test_fig4_weighted_smooth_switches_less_than_weighted() -> None:
    plain = REGISTRY.create("wastar", epsilon=2).solve(FIG4)
    smooth = REGISTRY.create("wastar-smooth", epsilon=2, beta=0.1).solve(FIG4)
    assert smooth.metrics.switches < plain.metrics.switches


def test_smooth_variants_never_switch_more_on_average() -> None:
    for plain_name, smooth_name, params in (
        ("astar", "astar-smooth", {"beta": 0.7}),
        ("wastar", "wastar-smooth", {"epsilon": 2.0, "beta": 0.1}),
    ):
        plain = REGISTRY.create(plain_name, **({"epsilon": 2.0} if plain_name == "wastar" else {}))
        smooth = REGISTRY.create(smooth_name, **params)
        plain_mean = np.mean([plain.solve(p).metrics.switches for p in RANDOM])
        smooth_mean = np.mean([smooth.solve(p).metrics.switches for p in RANDOM])
        assert smooth_mean <= plain_mean, (plain_name, plain_mean, smooth_mean)


def test_lattice_is_shared_by_planners_per_grid() -> None:
    planner = BestFirstSearch("astar")
    first = planner.lattice(MODEL, FIG4.start)
    assert planner.lattice(MODEL, FingerState(0.09, 0.1, 0)) is first
    assert BestFirstSearch("wastar", epsilon=2.0).lattice(MODEL, FingerState(0.09, 0.1, 0)) is first
    assert planner.lattice(MODEL, FingerState(0.0905, 0.1, 0)) is not first


def test_rectangle_plans_with_a_roll_on_its_chains() -> None:
    from vfopt.model import Rectangle
    from vfopt.planning.validate import plan_violations

    model = KinematicModel(obj=Rectangle(0.02, 0.03))
    problem = Problem(FingerState(0.08, 0.08, 1), FingerState(0.11, 0.12, 0), model=model, true_model=model)
    result = REGISTRY.create("astar", heuristic="shift").solve(problem)
    assert result.status.value == "exact"
    assert result.metrics.rotations == 1
    assert plan_violations(result, model, STEP) == []
    # the roll from k = 1 moves (d_L, d_R) by (-h, +a) = (-2 cm, +3 cm) for a clockwise roll
    # or (+a, -h) = (+3 cm, -2 cm) counter-clockwise, with a the extent across the grasp
    roll = next(i for i, w in enumerate(result.waypoints) if w.action is not None and w.action.is_rotation)
    before, after = result.waypoints[roll - 1].configuration.state, result.waypoints[roll].configuration.state
    shift = (round((after.d_left_m - before.d_left_m) * 100, 6), round((after.d_right_m - before.d_right_m) * 100, 6))
    assert shift in ((-2.0, 3.0), (3.0, -2.0))


@pytest.mark.parametrize("heuristic", ["paper", "shift"])
def test_state_action_nodes_keep_the_guarantees(heuristic: str) -> None:
    astar = REGISTRY.create("astar", heuristic=heuristic)
    by_action = REGISTRY.create("astar", heuristic=heuristic, node="state-action")
    smooth = REGISTRY.create("astar-smooth", heuristic=heuristic, node="state-action")
    weighted = REGISTRY.create("wastar-smooth", heuristic=heuristic, node="state-action", epsilon=2.0, beta=0.1)
    for problem in [FIG4, *RANDOM[:6]]:
        best = astar.solve(problem).cost
        assert by_action.solve(problem).cost == pytest.approx(best, abs=1e-9)
        assert smooth.solve(problem).cost == pytest.approx(best, abs=1e-9)
        assert best - 1e-9 <= weighted.solve(problem).cost <= 2.0 * best + 1e-9


def test_fig4_with_the_papers_nodes_smooth_astar_switches_less() -> None:
    # With a node per (state, arriving action), as the paper defines it, beta chooses
    # among the many equal-cost paths; with a node per state, both give 4 switches here.
    plain = REGISTRY.create("astar", node="state-action", heuristic="paper").solve(FIG4)
    smooth = REGISTRY.create("astar-smooth", node="state-action", beta=0.7).solve(FIG4)
    assert smooth.cost == pytest.approx(plain.cost, abs=1e-12)
    assert smooth.metrics.switches < plain.metrics.switches


def _grid_successors(n: int, blocked: frozenset[tuple[int, int]] = frozenset()) -> list[list[int]]:
    """Successor tables of an n x n grid of (i_left, i_right) keys i_left * n + i_right: slides step one
    cell, rolls go nowhere, a blocked cell is off the lattice."""
    moves = {Action.LEFT_SLIDE_UP: (1, 0), Action.LEFT_SLIDE_DOWN: (-1, 0), Action.RIGHT_SLIDE_UP: (0, 1),
             Action.RIGHT_SLIDE_DOWN: (0, -1)}
    tables = []
    for action in ACTIONS:
        di, dj = moves.get(action, (n, n))
        table = []
        for key in range(n * n):
            i, j = divmod(key, n)
            ok = 0 <= i + di < n and 0 <= j + dj < n and (i + di, j + dj) not in blocked
            table.append((i + di) * n + j + dj if ok else -1)
        tables.append(table)
    return tables


LU, RU, RD = (ACTIONS.index(a) for a in (Action.LEFT_SLIDE_UP, Action.RIGHT_SLIDE_UP, Action.RIGHT_SLIDE_DOWN))


def test_merged_slides_regroup_a_staircase_by_finger_first_finger_first() -> None:
    from vfopt.planning.astar import merged_slides

    stairs = [RU, LU, RU, LU, RU, LU]  # 5 switches
    assert merged_slides(_grid_successors(5), 0, stairs) == [RU, RU, RU, LU, LU, LU]


def test_merged_slides_take_the_other_order_or_none_where_the_lattice_ends() -> None:
    from vfopt.planning.astar import merged_slides

    stairs = [RU, LU, RU, LU]  # from (0, 0) to (2, 2)
    corner = _grid_successors(3, frozenset({(0, 2)}))  # right first would pass (0, 2)
    assert merged_slides(corner, 0, stairs) == [LU, LU, RU, RU]
    both = _grid_successors(3, frozenset({(0, 2), (2, 0)}))
    assert merged_slides(both, 0, stairs) == stairs
    assert merged_slides(_grid_successors(3), 0, [RU, LU, RD, LU]) == [RU, LU, RD, LU]  # the right finger both ways


def test_merge_slides_keeps_the_cost_and_never_switches_more() -> None:
    """Over the random problems: the same cost and guarantee, valid plans, never more switches, fewer somewhere."""
    from vfopt.planning.validate import plan_violations

    plain, merging = REGISTRY.create("astar"), REGISTRY.create("astar", merge_slides=True)
    fewer = 0
    for problem in RANDOM:
        a, b = plain.solve(problem), merging.solve(problem)
        assert b.status is a.status and b.cost == pytest.approx(a.cost, abs=1e-12)
        if not b.success:
            continue
        assert plan_violations(b, problem.model) == []
        assert b.metrics.switches <= a.metrics.switches
        fewer += b.metrics.switches < a.metrics.switches
    assert fewer > 0
