"""``bfs``: breadth-first search on vfopt's lattice, the plan with the fewest actions.

A planner is anything with a ``name``, ``params`` and ``solve(problem, budget) ->
PlanResult`` (:class:`vfopt.Planner`). This one starts the way every built-in lattice
planner does (:meth:`LatticeCache.endpoints`: the lattice of the problem's model through
its start, or the ``invalid_start`` / ``invalid_goal`` status with the violated limit),
searches level by level, and measures its plan with vfopt's :func:`build_waypoints`, so
its plans carry the same configurations and metrics as the built-ins'.

Breadth-first search minimises the number of actions, not the cost (a roll costs more
than a slide), so it claims no suboptimality bound.
"""

from __future__ import annotations

import time
from collections import deque
from collections.abc import Mapping
from typing import TYPE_CHECKING

from vfopt import Budget, ParamSpec, PlanResult, PlanStatus, SolverSpec
from vfopt.planning.base import SearchStats
from vfopt.planning.lattice import ACTIONS, Lattice
from vfopt.planning.lattice_cache import LatticeCache, LatticeEndpoints
from vfopt.planning.waypoints import build_waypoints

if TYPE_CHECKING:
    from vfopt import Problem

CHECK_EVERY = 256
"""Expansions between clock reads."""


class BreadthFirst:
    """Breadth-first search over the lattice (first in, first out; goal test at expansion).

    Parameters
    ----------
    name
        The name it is registered under (the registry passes it).
    step_cm
        Lattice step, the length of one slide.
    gamma_rotate_cm
        A roll's extra cost beyond 2 l, for the reported cost only (the search counts actions).
    """

    max_actions_per_expansion = 1  # one expansion adds one action to a partial plan

    def __init__(self, name: str = "bfs", *, step_cm: float = 0.1, gamma_rotate_cm: float = 90.0) -> None:
        self.name = name
        self.step_cm = step_cm
        self.gamma_rotate_cm = gamma_rotate_cm
        self._lattices = LatticeCache(step_cm / 100.0)

    @property
    def params(self) -> Mapping[str, object]:
        return {"step_cm": self.step_cm, "gamma_rotate_cm": self.gamma_rotate_cm}

    def solve(self, problem: Problem, budget: Budget | None = None) -> PlanResult:
        budget = budget or Budget()
        started = time.perf_counter()
        ends = self._lattices.endpoints(problem)
        if not isinstance(ends, LatticeEndpoints):
            status, message = ends
            return PlanResult(status, message, self.name, self.params)
        lattice, start, goal = ends.lattice, ends.start, ends.goal
        parent = [-1] * lattice.size
        arrived_by = [-1] * lattice.size
        parent[start] = start
        queue = deque([start])
        expansions = generated = 0
        deadline = started + budget.time_s if budget.time_s is not None else float("inf")
        status, end = PlanStatus.INFEASIBLE, start
        closest = _distance(lattice, start, goal)
        while queue:
            key = queue.popleft()
            if key == goal:
                status, end = PlanStatus.EXACT, key
                break
            expansions += 1
            distance = _distance(lattice, key, goal)
            if distance < closest:
                closest, end = distance, key
            if expansions == budget.max_expansions or (
                expansions % CHECK_EVERY == 0 and time.perf_counter() >= deadline
            ):
                status = PlanStatus.TIMEOUT
                break
            for action, table in enumerate(lattice.successors):
                child = table[key]
                if child >= 0 and parent[child] < 0:
                    parent[child], arrived_by[child] = key, action
                    queue.append(child)
                    generated += 1
        stats = SearchStats(expansions=expansions, generated=generated, time_s=time.perf_counter() - started)
        if status is PlanStatus.INFEASIBLE:
            return PlanResult(status, f"the goal is not reachable from the start: all {expansions} reachable "
                              "lattice states explored", self.name, self.params, stats=stats)
        steps = []
        node = end
        while node != start:
            steps.append((ACTIONS[arrived_by[node]], lattice.state(node)))
            node = parent[node]
        steps.reverse()
        waypoints, metrics = build_waypoints(problem.model, lattice.state(start), steps)
        roll_m = lattice.roll_cost_m(self.gamma_rotate_cm / 100.0)
        cost = sum(roll_m if action.is_rotation else lattice.step_m for action, _ in steps)
        message = "reached the goal's lattice node with the fewest actions" if status is PlanStatus.EXACT else (
            f"budget exhausted after {expansions} expansions; plan ends at the node nearest the goal")
        return PlanResult(status, message, self.name, self.params, waypoints, cost, None, stats, metrics)


def _distance(lattice: Lattice, key: int, goal: int) -> tuple[int, int]:
    """How far ``key`` is from ``goal``: (quarter turns apart, lattice steps apart)."""
    i_left, i_right, k = lattice.unpack(key)
    g_left, g_right, g_k = lattice.unpack(goal)
    turns = min((k - g_k) % 4, (g_k - k) % 4)
    return turns, abs(i_left - g_left) + abs(i_right - g_right)


def solver_specs() -> list[SolverSpec]:
    return [
        SolverSpec(
            "bfs", "breadth-first search: the fewest actions, no cost bound", BreadthFirst,
            (
                ParamSpec("step_cm", float, 0.1, "lattice step, the length of one slide", 0.0, 5.0, True),
                ParamSpec("gamma_rotate_cm", float, 90.0, "a roll's cost beyond 2 l, for the reported cost", 0.0),
            ),
        )
    ]
