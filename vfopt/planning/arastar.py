r"""ARA*, anytime repairing A* (Likhachev, Gordon and Thrun, NIPS 2003; SBPL's ``ARAPlanner``).

A weighted A* that starts at a large weight, publishes its plan, and then lowers the weight
and repairs the same search instead of starting again, until the plan is proven optimal or
the budget ends. With g the cost so far and h an admissible, consistent heuristic of
:mod:`vfopt.planning.heuristics`, states are expanded in order of

.. math::  f(s) = g(s) + \epsilon \, h(s).

``ImprovePath`` expands while :math:`f(s_{goal}) > \min_{s \in OPEN} f(s)`; each state is
expanded at most once per call (CLOSED). A state whose g drops after it was expanded in the
current call is locally inconsistent and waits in INCONS. Between calls epsilon is lowered
by ``epsilon_step`` (never below 1), INCONS moves into OPEN, every key is recomputed with the
new epsilon and CLOSED is emptied: the g values, parents and OPEN of the earlier searches are
kept, so a repair expands only what the new weight changes.

After each call the plan's cost is at most :math:`\epsilon'` times the optimal lattice cost,

.. math::  \epsilon' = \min\left(\epsilon,\; \frac{g(s_{goal})}{\min_{s \in OPEN \cup INCONS} g(s) + h(s)}\right)

(Likhachev et al., eq. 3: every state of an optimal path not yet settled with its optimal g
is in OPEN or INCONS, with g + h at most the optimal cost), and :math:`\epsilon' = 1`
proves the plan optimal. Every improvement is recorded (:class:`~vfopt.planning.base.Solution`:
time, cost, the bound, expansions so far) in ``PlanResult.improvements``; the result is the
last plan, with ``suboptimality_bound`` its :math:`\epsilon'`.

Statuses as the A* family's: ``exact`` once a plan exists (when the budget ends first,
with the bound proven so far), ``timeout`` when it ends before the first plan (the plan to
the expanded node nearest the goal), ``infeasible`` when the first search exhausts the
reachable lattice. A node is a lattice state; ties go to the smaller h, then to the later
generated node, as in :mod:`vfopt.planning.astar`.
"""

from __future__ import annotations

import heapq
import math
import time
from dataclasses import dataclass
from typing import TYPE_CHECKING

from vfopt.model import Action, FingerState
from vfopt.planning.astar import LatticeSearch, _states_of, heuristic_param, lattice_params
from vfopt.planning.base import Budget, PlanResult, PlanStatus, SearchStats, Solution
from vfopt.planning.lattice import ACTIONS, Lattice
from vfopt.planning.lattice_cache import LatticeEndpoints
from vfopt.planning.specs import ParamSpec, SolverSpec
from vfopt.planning.waypoints import build_waypoints

if TYPE_CHECKING:
    from vfopt.problem import Problem

_CHECK_EVERY = 256  # expansions between clock reads


@dataclass(frozen=True, slots=True)
class _Published:
    """A plan the search found: its steps, cost and proven bound, when and after how much work."""

    steps: list[tuple[Action, FingerState]]
    cost: float
    bound: float
    time_s: float
    expansions: int


class AnytimeRepairingAStar(LatticeSearch):
    """ARA* on the planning lattice (module docstring).

    Parameters are in the units of files and the command line (cm).

    Parameters
    ----------
    epsilon
        The first search's heuristic weight, >= 1.
    epsilon_step
        How much each repair lowers epsilon (SBPL's ``decrease_eps``); epsilon never goes
        below 1.
    step_cm, gamma_rotate_cm, heuristic, record_expanded, snap_start
        As for :class:`vfopt.planning.astar.BestFirstSearch`.
    """

    def __init__(
        self,
        name: str,
        *,
        epsilon: float = 3.0,
        epsilon_step: float = 0.5,
        step_cm: float = 0.1,
        gamma_rotate_cm: float = 90.0,
        heuristic: str = "shift",
        record_expanded: bool = True,
        snap_start: bool = False,
    ) -> None:
        if not (math.isfinite(epsilon) and epsilon >= 1.0):
            raise ValueError(f"expected epsilon >= 1, found {epsilon!r}")
        if not (math.isfinite(epsilon_step) and epsilon_step > 0.0):
            raise ValueError(f"expected epsilon_step > 0, found {epsilon_step!r}")
        super().__init__(
            name, {"epsilon": epsilon, "epsilon_step": epsilon_step}, step_cm=step_cm,
            gamma_rotate_cm=gamma_rotate_cm, heuristic=heuristic, record_expanded=record_expanded,
            snap_start=snap_start,
        )
        self.epsilon = epsilon
        self.epsilon_step = epsilon_step

    def solve(self, problem: Problem, budget: Budget | None = None) -> PlanResult:
        budget = budget or Budget()
        started = time.perf_counter()
        ends = self._lattices.endpoints(problem, self.snap_start)
        if not isinstance(ends, LatticeEndpoints):
            return PlanResult(ends[0], ends[1], self.name, self.params)
        lattice, goal = ends.lattice, ends.goal
        h = self._lattices.heuristic(lattice, goal, self.heuristic, self.gamma_rotate_m)
        search = _Search(lattice, h, ends.start, goal, self.gamma_rotate_m, budget, started, self.record_expanded)
        published = search.run(self.epsilon, self.epsilon_step)
        stats = search.stats()
        expanded = _states_of(lattice, search.expanded)
        if not published:
            if search.exhausted:
                return PlanResult(
                    PlanStatus.INFEASIBLE,
                    f"the goal is not reachable from the start: all {stats.expansions} reachable lattice states "
                    "explored",
                    self.name, self.params, stats=stats, expanded=expanded,
                )
            end = search.closest
            status = PlanStatus.TIMEOUT
            message = (
                f"budget exhausted after {stats.expansions} expansions, before the first plan (epsilon "
                f"{self.epsilon:g}); plan ends at the node nearest the goal" + ends.snap_note()
            )
            bound: float | None = None
            steps = search.steps_to(end)
        else:
            last = published[-1]
            steps, bound = last.steps, (None if math.isnan(last.bound) else last.bound)
            status = PlanStatus.EXACT
            if last.bound <= 1.0:
                how = "proven optimal"
            elif math.isnan(last.bound):
                how = "the budget ended the first search before it could bound the plan's cost"
            else:
                how = f"the budget ended the search with the plan proven within {last.bound:.4g} x optimal"
            message = (
                f"reached the goal's lattice node; {len(published)} plan{'s' if len(published) != 1 else ''} "
                f"of falling cost or bound, {how}" + ends.snap_note()
            )
        waypoints, metrics = build_waypoints(problem.model, lattice.state(ends.start), steps, lattice)
        cost = search.path_cost(steps)
        improvements = tuple(
            Solution(p.time_s, p.cost, None if math.isnan(p.bound) else p.bound, p.expansions) for p in published
        )
        return PlanResult(
            status=status,
            message=message,
            solver=self.name,
            params=self.params,
            waypoints=waypoints,
            cost=cost,
            suboptimality_bound=bound,
            stats=stats,
            metrics=metrics,
            expanded=expanded,
            improvements=improvements,
        )


class _Search:
    """The state of one ARA* run: g, parents, OPEN, INCONS and the counters, kept across repairs."""

    def __init__(
        self, lattice: Lattice, h: list[float], start: int, goal: int, gamma_rotate_m: float, budget: Budget,
        started: float, record: bool,
    ) -> None:
        size = lattice.size
        self.lattice, self.h, self.start, self.goal = lattice, h, start, goal
        self.budget, self.started, self.record = budget, started, record
        self.costs = (lattice.step_m, lattice.roll_cost_m(gamma_rotate_m))
        self.edges = [
            (a, table, self.costs[1] if ACTIONS[a].is_rotation else self.costs[0])
            for a, table in enumerate(lattice.successors)
        ]
        self.g = [math.inf] * size
        self.parent = [-1] * size
        self.parent_action = [-1] * size
        self.closed = [0] * size  # the repair (1, 2, ...) in which a state was last expanded
        self.in_open = bytearray(size)
        self.in_incons = bytearray(size)
        self.incons: list[int] = []
        self.heap: list[tuple[float, float, int, int, float]] = []
        self.counter = 0
        self.expansions = self.generated = self.reopened = 0
        self.expanded: list[int] = []
        self.closest, self.closest_h = start, h[start]
        self.exhausted = False
        self.out_of_budget = False
        self.max_expansions = budget.max_expansions if budget.max_expansions is not None else -1
        self.deadline = started + budget.time_s if budget.time_s is not None else math.inf
        self.g[start] = 0.0

    def stats(self) -> SearchStats:
        return SearchStats(self.expansions, self.generated, self.reopened, time.perf_counter() - self.started)

    def _push(self, key: int, epsilon: float) -> None:
        g, h = self.g[key], self.h[key]
        self.counter += 1
        heapq.heappush(self.heap, (g + epsilon * h, h, -self.counter, key, g))
        self.in_open[key] = 1

    def run(self, epsilon: float, epsilon_step: float) -> list[_Published]:
        """Search, publish and repair until the plan is proven optimal or the budget ends.

        A repair cut short by the budget may still lower the goal's cost; that plan keeps
        the bound of the last finished search (its cost is no higher). A first search cut
        short with a path to the goal already found publishes it with no bound (nan).
        """
        published: list[_Published] = []
        self._push(self.start, epsilon)
        iteration = 0
        while True:
            iteration += 1
            self._improve_path(epsilon, iteration)
            if not math.isfinite(self.g[self.goal]):
                self.exhausted = not self.out_of_budget
                return published
            # The parents' path: no dearer than g(goal) (a parent's g only falls after it is set).
            steps = self.steps_to(self.goal)
            cost = self.path_cost(steps)
            if self.out_of_budget:
                if not published or cost < published[-1].cost:
                    published.append(self._publish(steps, cost, published[-1].bound if published else math.nan))
                return published
            # cost <= g(goal) <= epsilon x optimal, and no plan is cheaper than the lower bound.
            bound = max(1.0, min(epsilon, cost / self._lower_bound(self.g[self.goal])))
            if not published or cost < published[-1].cost or bound < published[-1].bound:
                published.append(self._publish(steps, cost, bound))
            if bound <= 1.0:
                return published
            epsilon = max(1.0, epsilon - epsilon_step)
            self._repair(epsilon)

    def _publish(self, steps: list[tuple[Action, FingerState]], cost: float, bound: float) -> _Published:
        return _Published(steps, cost, bound, time.perf_counter() - self.started, self.expansions)

    def _lower_bound(self, cost: float) -> float:
        """min of g + h over OPEN and INCONS: no plan is cheaper (the goal's cost if both are empty)."""
        g, h, in_open = self.g, self.h, self.in_open
        best = cost
        for entry in self.heap:
            key = entry[3]
            if in_open[key] and entry[4] == g[key]:
                best = min(best, g[key] + h[key])
        for key in self.incons:
            best = min(best, g[key] + h[key])
        return best

    def _repair(self, epsilon: float) -> None:
        """OPEN and INCONS, keyed anew with ``epsilon``; CLOSED emptied (by the next iteration's number)."""
        keys = {entry[3] for entry in self.heap if self.in_open[entry[3]] and entry[4] == self.g[entry[3]]}
        keys.update(self.incons)
        for key in self.incons:
            self.in_incons[key] = 0
        self.incons = []
        self.heap = []
        for key in sorted(keys):
            self._push(key, epsilon)

    def _improve_path(self, epsilon: float, iteration: int) -> None:
        g, h, parent, parent_action = self.g, self.h, self.parent, self.parent_action
        closed, in_open, in_incons, incons = self.closed, self.in_open, self.in_incons, self.incons
        heap, edges, goal = self.heap, self.edges, self.goal
        pop, push = heapq.heappop, heapq.heappush
        record, expanded = self.record, self.expanded
        max_expansions, deadline = self.max_expansions, self.deadline
        expansions, generated, reopened, counter = self.expansions, self.generated, self.reopened, self.counter
        closest, closest_h = self.closest, self.closest_h
        while heap:
            f_top, _, _, key, g_key = heap[0]
            if not in_open[key] or g_key != g[key]:
                pop(heap)  # stale: expanded since, or a cheaper path pushed it again
                continue
            if g[goal] <= f_top:  # f(goal) = g(goal): nothing in OPEN can beat it at this epsilon
                break
            pop(heap)
            in_open[key] = 0
            if closed[key]:
                reopened += 1
            closed[key] = iteration
            expansions += 1
            if record:
                expanded.append(key)
            if h[key] < closest_h:
                closest, closest_h = key, h[key]
            for action, table, cost in edges:
                nxt = table[key]
                if nxt < 0:
                    continue
                new_g = g_key + cost
                if new_g < g[nxt]:
                    g[nxt] = new_g
                    parent[nxt] = key
                    parent_action[nxt] = action
                    generated += 1
                    if closed[nxt] == iteration:
                        if not in_incons[nxt]:
                            in_incons[nxt] = 1
                            incons.append(nxt)
                    else:
                        counter += 1
                        push(heap, (new_g + epsilon * h[nxt], h[nxt], -counter, nxt, new_g))
                        in_open[nxt] = 1
            if expansions == max_expansions or (
                expansions % _CHECK_EVERY == 0 and time.perf_counter() >= deadline
            ):
                self.out_of_budget = True
                break
        self.expansions, self.generated, self.reopened, self.counter = expansions, generated, reopened, counter
        self.closest, self.closest_h = closest, closest_h

    def path_cost(self, steps: list[tuple[Action, FingerState]]) -> float:
        """Eqs. (5)-(6) summed along ``steps``, in order (as the A* family sums them)."""
        slide, roll = self.costs
        return sum(roll if a.is_rotation else slide for a, _ in steps)

    def steps_to(self, end: int) -> list[tuple[Action, FingerState]]:
        parent, parent_action = self.parent, self.parent_action
        actions: list[Action] = []
        keys: list[int] = []
        node = end
        while parent[node] >= 0:
            actions.append(ACTIONS[parent_action[node]])
            keys.append(node)
            node = parent[node]
        actions.reverse()
        keys.reverse()
        return list(zip(actions, self.lattice.states(keys)))


def solver_specs() -> list[SolverSpec]:
    """The registry entry of ARA*."""
    return [
        SolverSpec(
            "arastar",
            "anytime repairing A* (SBPL's ARA*): plans of falling cost, each with its proven bound",
            AnytimeRepairingAStar,
            (
                ParamSpec("epsilon", float, 3.0, "the first search's heuristic weight (eq. 12)", 1.0),
                ParamSpec(
                    "epsilon_step", float, 0.5, "how much each repair lowers epsilon (never below 1)", 0.0, None, True
                ),
                heuristic_param("shift"),
                *lattice_params(),
            ),
        )
    ]
