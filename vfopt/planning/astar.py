r"""One best-first search for the paper's four A* variants (section IV).

Nodes are lattice keys. With g the cost so far and h a heuristic of
:mod:`vfopt.planning.heuristics`, a node reached by action a from a parent that was itself
reached by action a gets beta * h (eqs. 10-11, 0 < beta <= 1), and nodes are expanded in
order of

.. math::  f = g + \epsilon \cdot h_\beta \qquad (\epsilon \ge 1, \text{eq. 12}).

Ties go to the smaller h_beta, then to the later-generated node (the heap holds minus
its counter, so equal entries come out last in, first out): deterministic, and never
decided by comparing payloads. The goal test is made at expansion, and a node whose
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
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from functools import partial
from typing import TYPE_CHECKING

from vfopt.lazy import lazy_module
from vfopt.model import Action, FingerState, KinematicModel
from vfopt.planning.base import Budget, PlanResult, PlanStatus, SearchStats, StateRows, no_states
from vfopt.planning.heuristics import HEURISTICS
from vfopt.planning.lattice import ACTIONS, Lattice
from vfopt.planning.lattice_cache import LatticeCache, LatticeEndpoints
from vfopt.planning.specs import ParamSpec, SolverSpec
from vfopt.planning.waypoints import build_waypoints

if TYPE_CHECKING:
    import numpy as np
else:
    np = lazy_module("numpy")

if TYPE_CHECKING:
    from vfopt.problem import Problem

NODE_KINDS = ("state", "state-action")


class _Outcome(enum.Enum):
    FOUND = "found"
    EXHAUSTED = "exhausted"  # the open list emptied: every reachable state was explored
    BUDGET = "budget"


_SLOTS = len(ACTIONS) + 1  # per lattice key with node="state-action": each action, and none (the start)
_MODE_OF = [a.mode for a in ACTIONS]  # per action index
_CHECK_EVERY = 512  # expansions between clock reads


class LatticeSearch:
    """What the lattice searches (A* family, ARA*) share: the lattice step and roll cost, the
    heuristic, whether expanded nodes are kept, snapping, the lattices, and their parameters."""

    def __init__(
        self,
        name: str,
        own: Mapping[str, object],
        *,
        step_cm: float,
        gamma_rotate_cm: float,
        heuristic: str,
        record_expanded: bool,
        snap_start: bool,
        more: Mapping[str, object] | None = None,
    ) -> None:
        self.name = name
        self._params: dict[str, object] = {
            **own,
            "step_cm": step_cm,
            "gamma_rotate_cm": gamma_rotate_cm,
            "heuristic": heuristic,
            "record_expanded": record_expanded,
            **(more or {}),
            "snap_start": snap_start,
        }
        self.step_m = step_cm / 100.0
        self.gamma_rotate_m = gamma_rotate_cm / 100.0
        self.heuristic = heuristic
        self.record_expanded = record_expanded
        self.snap_start = snap_start
        self._lattices = LatticeCache(self.step_m)

    @property
    def params(self) -> Mapping[str, object]:
        return dict(self._params)


class BestFirstSearch(LatticeSearch):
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
    node
        What a search node is: ``"state"`` (a lattice state; duplicates merged whatever
        action reached them) or ``"state-action"`` (the paper's node: state and the action
        that reached it, so beta can prefer a continuing action among equal-cost paths;
        up to 7 times the nodes). Both keep the same guarantee.
    snap_start
        Move a start that is off the fixed grid d = travel_min + i * step to its nearest
        feasible node and plan from there, so that replans from measured states share one
        lattice (:mod:`vfopt.planning.lattice_cache`); a start on the grid is unaffected.
    merge_slides
        Reorder each run of slides between rolls into one slide per finger where every
        state on the way is on the lattice (:func:`merged_slides`): the same steps, so the
        same cost and guarantee, and fewer friction switches. A slide's cost is its length
        in (d_L, d_R), so a staircase between two states costs what the one-switch path
        does, and A* returns whichever its queue order meets first: replans from measured
        states planned 5 to 7 switches where 1 or 2 would do (set F pair 13, session 10).
        Replan does not use it: on six tuning sets it reached 172 of 180 runs with it against
        177 without (docs/issue10_history.md, sessions 10 and 11).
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
        node: str = "state",
        snap_start: bool = False,
        merge_slides: bool = False,
    ) -> None:
        if node not in NODE_KINDS:
            raise ValueError(f"expected node to be one of {NODE_KINDS}, found {node!r}")
        more: dict[str, object] = {"node": node}
        if merge_slides:  # (only when set: the records of plans made without it stay as they were)
            more["merge_slides"] = True
        super().__init__(
            name, {"epsilon": epsilon, "beta": beta}, step_cm=step_cm, gamma_rotate_cm=gamma_rotate_cm,
            heuristic=heuristic, record_expanded=record_expanded, snap_start=snap_start, more=more,
        )
        self.epsilon = epsilon
        self.beta = beta
        self.node = node
        self.merge_slides = merge_slides

    # -- set-up (the process's lattice store: each lattice is built once per process) ----
    def lattice(self, model: KinematicModel, anchor: FingerState) -> Lattice:
        """The lattice of ``model`` through ``anchor``, built once and shared."""
        return self._lattices.get(model, anchor)

    # -- solve ----------------------------------------------------------------------
    def solve(self, problem: Problem, budget: Budget | None = None) -> PlanResult:
        budget = budget or Budget()
        started = time.perf_counter()
        model = problem.model
        ends = self._lattices.endpoints(problem, self.snap_start)
        if not isinstance(ends, LatticeEndpoints):
            return self._result(*ends)
        lattice, start, goal_key = ends.lattice, ends.start, ends.goal
        h = self._lattices.heuristic(lattice, goal_key, self.heuristic, self.gamma_rotate_m)
        outcome, stats, tree, expanded, end = _search(
            lattice, h, start, goal_key, self.epsilon, self.beta, self.gamma_rotate_m, budget, started,
            self.record_expanded, by_action=self.node == "state-action",
        )
        expanded_states = _states_of(lattice, expanded)
        found = outcome is _Outcome.FOUND
        if found:
            status, message = PlanStatus.EXACT, "reached the goal's lattice node" + ends.snap_note()
        elif outcome is _Outcome.BUDGET:
            status = PlanStatus.TIMEOUT
            message = (
                f"budget exhausted after {stats.expansions} expansions; plan ends at the node nearest the goal"
                + ends.snap_note()
            )
        else:
            return self._result(
                PlanStatus.INFEASIBLE,
                f"the goal is not reachable from the start: all {stats.expansions} reachable lattice states explored",
                stats=stats,
                expanded=expanded_states,
            )
        steps = tree.steps_to(lattice, end, start if self.merge_slides else None)
        waypoints, metrics = build_waypoints(model, lattice.state(start), steps, lattice)
        step_m, roll_m = lattice.step_m, lattice.roll_cost_m(self.gamma_rotate_m)
        cost = sum([roll_m if a is Action.ROTATE_CCW or a is Action.ROTATE_CW else step_m for a, _ in steps])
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
        expanded: StateRows | None = None,
    ) -> PlanResult:
        return PlanResult(
            status=status,
            message=message,
            solver=self.name,
            params=self.params,
            stats=stats or SearchStats(),
            expanded=expanded if expanded is not None else StateRows(no_states),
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
    by_action: bool = False,
) -> tuple[_Outcome, SearchStats, _Tree, list[int], int]:
    """The A* loop. Returns (outcome, stats, search tree, expanded keys, end node).

    A search node is a lattice key, or with ``by_action`` a (key, arriving action) pair
    ``key * SLOTS + action`` (the paper's node: state, action, cost, parent), so the same
    state reached by different actions is kept apart. The end node is the goal's when
    found, otherwise the expanded node nearest the goal.
    """
    slots = _SLOTS if by_action else 1
    successors = lattice.successors
    costs = [lattice.roll_cost_m(gamma_rotate_m) if a.is_rotation else lattice.step_m for a in ACTIONS]
    edges = [(a, table, cost, a if by_action else 0) for a, (table, cost) in enumerate(zip(successors, costs))]
    size = lattice.size * slots
    g = [math.inf] * size
    parent = [-1] * size
    parent_action = [-1] * size
    closed = bytearray(size)
    expanded: list[int] = []
    first = start * slots + (slots - 1)  # arrived by no action
    g[first] = 0.0
    heap: list[tuple[float, float, int, int, float]] = [(epsilon * h[start], h[start], 0, first, 0.0)]
    counter = 1
    expansions = generated = reopened = 0
    closest, closest_h = first, h[start]
    max_expansions = budget.max_expansions if budget.max_expansions is not None else -1
    deadline = started + budget.time_s if budget.time_s is not None else math.inf
    outcome = _Outcome.EXHAUSTED
    push, pop = heapq.heappush, heapq.heappop
    while heap:
        _, _, _, node, g_node = pop(heap)
        if g_node != g[node]:
            continue  # stale entry: a cheaper path to this node was found after this push
        key = node // slots
        if key == goal:
            outcome, closest = _Outcome.FOUND, node
            break
        if closed[node]:
            reopened += 1
        closed[node] = 1
        expansions += 1
        if record:
            expanded.append(key)
        if h[key] < closest_h:
            closest, closest_h = node, h[key]
        if expansions == max_expansions or (expansions % _CHECK_EVERY == 0 and time.perf_counter() >= deadline):
            outcome = _Outcome.BUDGET
            break
        arrived_by = parent_action[node]
        for action, table, cost, slot in edges:
            nxt = table[key]
            if nxt < 0:
                continue
            child = nxt * slots + slot
            new_g = g_node + cost
            if new_g < g[child]:
                g[child] = new_g
                parent[child] = node
                parent_action[child] = action
                h_next = h[nxt] * beta if action == arrived_by else h[nxt]
                push(heap, (new_g + epsilon * h_next, h_next, -counter, child, new_g))
                counter += 1
                generated += 1
    stats = SearchStats(
        expansions=expansions,
        generated=generated,
        reopened=reopened,
        time_s=time.perf_counter() - started,
    )
    return outcome, stats, _Tree(parent, parent_action, slots), expanded, closest


@dataclass(frozen=True, slots=True)
class _Tree:
    """Parent pointers of a search, over nodes of ``slots`` per lattice key."""

    parent: list[int]
    parent_action: list[int]
    slots: int

    def steps_to(self, lattice: Lattice, end: int,
                 merge_from: int | None = None) -> list[tuple[Action, FingerState]]:
        """The (action, state) steps from the start to node ``end``; with ``merge_from`` (the start's
        lattice key) their slides merged (:func:`merged_slides`)."""
        parent, parent_action, slots = self.parent, self.parent_action, self.slots
        indices: list[int] = []
        keys: list[int] = []
        node = end
        while parent[node] >= 0:
            indices.append(parent_action[node])
            keys.append(node // slots)
            node = parent[node]
        indices.reverse()
        keys.reverse()
        if merge_from is not None:
            merged = merged_slides(lattice.successors, merge_from, indices)
            if merged != indices:
                walked = _walk(lattice.successors, merge_from, merged)
                assert walked is not None  # (every run merged_slides changes walks the lattice)
                indices, keys = merged, walked
        return list(zip([ACTIONS[a] for a in indices], lattice.states(keys)))


def merged_slides(successors: Sequence[Sequence[int]], start: int, actions: list[int]) -> list[int]:
    """``actions`` (indices into ``ACTIONS``) from lattice key ``start``, each run of slides between rolls
    reordered into one slide per finger where every state on the way is on the lattice.

    A run whose slides along one finger go both ways, or that switches at most once, stays as
    it is. Otherwise its slides are regrouped by finger, the run's first finger first, else the
    other first, whichever walks the lattice (``successors[action][key]`` >= 0 at every step);
    neither: as it was. The steps are the same, so the end and the cost are.
    """
    out: list[int] = []
    key, i = start, 0
    while i < len(actions):
        j = i
        while j < len(actions) and not ACTIONS[actions[j]].is_rotation:
            j += 1
        if j > i:  # a run of slides
            run = actions[i:j]
            out += _merged_run(successors, key, run)
            for a in run:
                key = successors[a][key]
        if j < len(actions):  # the roll after it
            out.append(actions[j])
            key = successors[actions[j]][key]
        i = j + 1
    return out


def _merged_run(successors: Sequence[Sequence[int]], key: int, run: list[int]) -> list[int]:
    modes = [_MODE_OF[a] for a in run]
    if sum(a is not b for a, b in zip(modes, modes[1:])) <= 1:
        return run
    first = [a for a, m in zip(run, modes) if m is modes[0]]
    other = [a for a, m in zip(run, modes) if m is not modes[0]]
    if len(set(first)) > 1 or len(set(other)) > 1:
        return run  # a finger slid both ways: keep its detour as planned
    for candidate in (first + other, other + first):
        if _walk(successors, key, candidate) is not None:
            return candidate
    return run


def _walk(successors: Sequence[Sequence[int]], key: int, actions: list[int]) -> list[int] | None:
    """The lattice keys ``actions`` pass from ``key`` (one per action), or None where one leaves the lattice."""
    keys = []
    for a in actions:
        key = successors[a][key]
        if key < 0:
            return None
        keys.append(key)
    return keys


LOWER_BOUND_EXPANSIONS = 20_000
"""Most expansions :func:`lattice_lower_bound` spends on the exact optimum."""


def lattice_lower_bound(lattice: Lattice, h: list[float], start: int, goal: int, gamma_rotate_m: float) -> float:
    """No plan from ``start`` to ``goal`` on ``lattice`` costs less than this: the optimum (A*
    with ``h``, admissible) when it takes at most :data:`LOWER_BOUND_EXPANSIONS`, else
    ``h[start]``; inf when the goal is unreachable."""
    budget = Budget(time_s=None, max_expansions=LOWER_BOUND_EXPANSIONS)
    outcome, _, tree, _, end = _search(
        lattice, h, start, goal, 1.0, 1.0, gamma_rotate_m, budget, time.perf_counter(), False
    )
    if outcome is _Outcome.EXHAUSTED:
        return math.inf
    if outcome is _Outcome.BUDGET:
        return h[start]
    costs = (lattice.step_m, lattice.roll_cost_m(gamma_rotate_m))
    return sum(costs[1] if a.is_rotation else costs[0] for a, _ in tree.steps_to(lattice, end))


def _states_of(lattice: Lattice, keys: list[int]) -> StateRows:
    """The (d_L, d_R, k) of ``keys``, as an array made when first read."""
    return StateRows(partial(_state_array, lattice, keys))


def _state_array(lattice: Lattice, keys: list[int]) -> np.ndarray:
    if not keys:
        return np.zeros((0, 3))
    arr = np.asarray(keys)
    rest, i_right = np.divmod(arr, lattice.n_right)
    k, i_left = np.divmod(rest, lattice.n_left)
    return np.column_stack(
        [lattice.d0_left_m + i_left * lattice.step_m, lattice.d0_right_m + i_right * lattice.step_m, k]
    )


def heuristic_param(default: str) -> ParamSpec:
    """The ``heuristic`` parameter of a lattice search, with its default."""
    return ParamSpec(
        "heuristic", str, default,
        "paper: eq. (7); shift: counts the rolls' fixed shifts (tighter); both admissible",
        choices=HEURISTICS,
    )


def lattice_params() -> tuple[ParamSpec, ...]:
    """The parameters every lattice search shares: step, roll cost, expanded nodes, snapping."""
    return (
        ParamSpec("step_cm", float, 0.1, "lattice step gamma_slide, also a slide's cost (eq. 5)", 0.0, 5.0, True),
        ParamSpec(
            "gamma_rotate_cm", float, 90.0,
            "a roll's cost beyond 2 l (eq. 6); the paper's 90, alpha in degrees as cost", 0.0,
        ),
        ParamSpec("record_expanded", bool, True, "keep the expanded nodes for plots"),
        ParamSpec(
            "snap_start", bool, False,
            "move a start off the fixed grid (travel_min + i step) to its nearest node, so replans share a lattice",
        ),
    )


def solver_specs() -> list[SolverSpec]:
    """The registry entries of the A* family (section IV)."""
    step, gamma, record, snap = lattice_params()
    common = (
        step,
        gamma,
        record,
        ParamSpec(
            "node", str, "state",
            "search node: state, or state-action (the paper's: state and the action reaching it)",
            choices=NODE_KINDS,
        ),
        snap,
        ParamSpec(
            "merge_slides", bool, False,
            "regroup each run of slides between rolls by finger where the lattice allows: same cost, fewer switches",
        ),
    )
    epsilon = ParamSpec("epsilon", float, 2.0, "heuristic weight (eq. 12); cost <= epsilon x optimal", 1.0)

    def beta(default: float) -> ParamSpec:
        return ParamSpec(
            "beta", float, default, "heuristic factor when an action repeats its parent's (eqs. 10-11)",
            0.0, 1.0, True,
        )

    # Optimal A* defaults to the tighter heuristic: the same cost, a fraction of the
    # expansions (solvers/fig4a.toml is the paper's Fig. 4a, with eq. 7). The variants whose
    # plans depend on the heuristic's shape (beta, epsilon) keep the paper's.
    paper = (heuristic_param("paper"), *common)
    return [
        SolverSpec(
            "astar", "A*: optimal on the lattice (section IV-B)", BestFirstSearch, (heuristic_param("shift"), *common)
        ),
        SolverSpec(
            "astar-smooth", "A* with the modified heuristic beta (section IV-C)", BestFirstSearch,
            (beta(0.7), *paper),
        ),
        SolverSpec("wastar", "weighted A*, epsilon (section IV-D)", BestFirstSearch, (epsilon, *paper)),
        SolverSpec(
            "wastar-smooth", "weighted A* with the modified heuristic (the paper's choice)", BestFirstSearch,
            (epsilon, beta(0.1), *paper),
        ),
    ]
