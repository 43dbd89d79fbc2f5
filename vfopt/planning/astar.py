r"""One best-first search for the paper's four A* variants (section IV).

Nodes are lattice keys. With g the cost so far and h a heuristic of
:mod:`vfopt.planning.heuristics`, a node reached by action a from a parent that was itself
reached by action a gets beta * h (eqs. 10-11, 0 < beta <= 1), and nodes are expanded in
order of

.. math::  f = g + \epsilon \cdot h_\beta \qquad (\epsilon \ge 1, \text{eq. 12}).

Ties go to the smaller h_beta, then to the earlier-generated node: deterministic, and
never decided by comparing payloads. The goal test is made at expansion, and a node whose
g improves is pushed again even if it was expanded (re-expansion). Together, with an
admissible h (both heuristics are, and beta only lowers them), this gives the bound that
:attr:`PlanResult.suboptimality_bound` reports: cost <= epsilon x the optimal lattice
cost, and optimal for epsilon = 1 whatever beta. (A node on an optimal path is always
open with its optimal g, and its f is at most epsilon times the optimal cost.)

The search ends with status ``infeasible`` once the reachable lattice is exhausted, and
``timeout`` when the budget runs out, with the plan to the most promising node so far.
"""

from __future__ import annotations

import enum
import heapq
import math
import time
from collections.abc import Mapping

import numpy as np

from vfopt.model import Action, FingerState, KinematicModel
from vfopt.planning.base import Budget, PlanResult, PlanStatus, SearchStats
from vfopt.planning.heuristics import heuristic_table
from vfopt.planning.lattice import ACTIONS, Lattice, LatticeCache
from vfopt.planning.validate import endpoint_problem
from vfopt.planning.waypoints import build_waypoints
from vfopt.problem import Problem


class _Outcome(enum.Enum):
    FOUND = "found"
    EXHAUSTED = "exhausted"  # the open list emptied: every reachable state was explored
    BUDGET = "budget"


_CHECK_EVERY = 512  # expansions between clock reads


class BestFirstSearch:
    """A*, A* with the modified heuristic, weighted A* and both, by their parameters.

    Parameters are in the units of files and the command line (cm).

    Parameters
    ----------
    epsilon
        Heuristic weight, >= 1 (eq. 12).
    beta
        Heuristic factor for a node that repeats its parent's action, 0 < beta <= 1
        (eqs. 10-11).
    step_cm
        Lattice step gamma_slide, the cost of a slide (eq. 5).
    gamma_rotate_cm
        Extra cost of a roll beyond 2 l (eq. 6); the paper's 90 (its gamma_rotate, in
        the cost units where alpha is in degrees).
    heuristic
        ``"paper"`` (eq. 7) or ``"shift"`` (tighter; REFERENCE.md section 5).
    record_expanded
        Keep every expanded node, for plots.
    """

    def __init__(
        self,
        name: str,
        *,
        epsilon: float = 1.0,
        beta: float = 1.0,
        step_cm: float = 0.1,
        gamma_rotate_cm: float = 90.0,
        heuristic: str = "paper",
        record_expanded: bool = True,
    ) -> None:
        self.name = name
        self._params: dict[str, object] = {
            "epsilon": epsilon,
            "beta": beta,
            "step_cm": step_cm,
            "gamma_rotate_cm": gamma_rotate_cm,
            "heuristic": heuristic,
            "record_expanded": record_expanded,
        }
        self.epsilon = epsilon
        self.beta = beta
        self.step_m = step_cm / 100.0
        self.gamma_rotate_m = gamma_rotate_cm / 100.0
        self.heuristic = heuristic
        self.record_expanded = record_expanded
        self._lattices = LatticeCache(self.step_m)

    @property
    def params(self) -> Mapping[str, object]:
        return dict(self._params)

    # -- set-up (cached: a planner reused over problems builds each lattice once) ------
    def lattice(self, model: KinematicModel, anchor: FingerState) -> Lattice:
        """The lattice of ``model`` through ``anchor``, built once and cached."""
        return self._lattices.get(model, anchor)

    # -- solve ----------------------------------------------------------------------
    def solve(self, problem: Problem, budget: Budget | None = None) -> PlanResult:
        budget = budget or Budget()
        started = time.perf_counter()
        model = problem.model

        invalid = endpoint_problem(problem)
        if invalid is not None:
            return self._result(*invalid)
        lattice = self.lattice(model, problem.start)
        start_key = lattice.nearest_key(problem.start)
        assert start_key is not None
        start = start_key[0]
        goal_key = lattice.clamped_key(problem.goal)
        if not lattice.node_feasible(goal_key):
            return self._result(
                PlanStatus.INVALID_GOAL,
                "the lattice node nearest the goal is infeasible (the goal lies within half a step of a limit)",
            )
        h = heuristic_table(lattice, goal_key, self.heuristic, self.gamma_rotate_m)
        outcome, stats, parents, expanded, closest = _search(
            lattice, h, start, goal_key, self.epsilon, self.beta, self.gamma_rotate_m, budget, started,
            self.record_expanded,
        )
        expanded_states = _states_of(lattice, expanded)
        found = outcome is _Outcome.FOUND
        if found:
            status, end, message = PlanStatus.EXACT, goal_key, "reached the goal's lattice node"
        elif outcome is _Outcome.BUDGET:
            status, end = PlanStatus.TIMEOUT, closest
            message = f"budget exhausted after {stats.expansions} expansions; plan ends at the node nearest the goal"
        else:
            return self._result(
                PlanStatus.INFEASIBLE,
                f"the goal is not reachable from the start: all {stats.expansions} reachable lattice states explored",
                stats=stats,
                expanded=expanded_states,
            )
        steps = _trace(lattice, parents, end)
        waypoints, metrics = build_waypoints(model, lattice.state(start), steps)
        cost = sum(
            lattice.roll_cost_m(self.gamma_rotate_m) if a.is_rotation else lattice.step_m for a, _ in steps
        )
        return PlanResult(
            status=status,
            message=message,
            solver=self.name,
            params=self.params,
            waypoints=waypoints,
            cost=cost,
            suboptimality_bound=max(1.0, self.epsilon) if found else None,
            stats=stats,
            metrics=metrics,
            expanded=expanded_states,
        )

    def _result(
        self,
        status: PlanStatus,
        message: str,
        stats: SearchStats | None = None,
        expanded: np.ndarray | None = None,
    ) -> PlanResult:
        return PlanResult(
            status=status,
            message=message,
            solver=self.name,
            params=self.params,
            stats=stats or SearchStats(),
            expanded=expanded if expanded is not None else np.zeros((0, 3)),
        )


def _search(
    lattice: Lattice,
    h: list[float],
    start: int,
    goal: int,
    epsilon: float,
    beta: float,
    gamma_rotate_m: float,
    budget: Budget,
    started: float,
    record: bool,
) -> tuple[_Outcome, SearchStats, tuple[list[int], list[int]], list[int], int]:
    """The A* loop. Returns (outcome, stats, (parent, parent_action), expanded, closest)."""
    successors = lattice.successors
    costs = [lattice.roll_cost_m(gamma_rotate_m) if a.is_rotation else lattice.step_m for a in ACTIONS]
    edges = list(zip(range(len(ACTIONS)), successors, costs))
    size = lattice.size
    g = [math.inf] * size
    parent = [-1] * size
    parent_action = [-1] * size
    closed = bytearray(size)
    expanded: list[int] = []
    g[start] = 0.0
    heap: list[tuple[float, float, int, int, float]] = [(epsilon * h[start], h[start], 0, start, 0.0)]
    counter = 1
    expansions = generated = reopened = 0
    closest, closest_h = start, h[start]
    max_expansions = budget.max_expansions if budget.max_expansions is not None else -1
    deadline = started + budget.time_s if budget.time_s is not None else math.inf
    outcome = _Outcome.EXHAUSTED
    push, pop = heapq.heappush, heapq.heappop
    while heap:
        _, _, _, key, g_key = pop(heap)
        if g_key != g[key]:
            continue  # stale entry: a cheaper path to key was found after this push
        if key == goal:
            outcome = _Outcome.FOUND
            break
        if closed[key]:
            reopened += 1
        closed[key] = 1
        expansions += 1
        if record:
            expanded.append(key)
        if h[key] < closest_h:
            closest, closest_h = key, h[key]
        if expansions == max_expansions or (expansions % _CHECK_EVERY == 0 and time.perf_counter() >= deadline):
            outcome = _Outcome.BUDGET
            break
        arrived_by = parent_action[key]
        for action, table, cost in edges:
            nxt = table[key]
            if nxt < 0:
                continue
            new_g = g_key + cost
            if new_g < g[nxt]:
                g[nxt] = new_g
                parent[nxt] = key
                parent_action[nxt] = action
                h_next = h[nxt] * beta if action == arrived_by else h[nxt]
                push(heap, (new_g + epsilon * h_next, h_next, -counter, nxt, new_g))
                counter += 1
                generated += 1
    stats = SearchStats(
        expansions=expansions,
        generated=generated,
        reopened=reopened,
        time_s=time.perf_counter() - started,
    )
    return outcome, stats, (parent, parent_action), expanded, closest


def _trace(lattice: Lattice, parents: tuple[list[int], list[int]], end: int) -> list[tuple[Action, FingerState]]:
    parent, parent_action = parents
    steps: list[tuple[Action, FingerState]] = []
    key = end
    while parent[key] >= 0:
        steps.append((ACTIONS[parent_action[key]], lattice.state(key)))
        key = parent[key]
    steps.reverse()
    return steps


def _states_of(lattice: Lattice, keys: list[int]) -> np.ndarray:
    if not keys:
        return np.zeros((0, 3))
    arr = np.asarray(keys)
    rest, i_right = np.divmod(arr, lattice.n_right)
    k, i_left = np.divmod(rest, lattice.n_left)
    return np.column_stack(
        [lattice.d0_left_m + i_left * lattice.step_m, lattice.d0_right_m + i_right * lattice.step_m, k]
    )
