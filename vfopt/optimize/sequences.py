r"""Mode sequences: enumerate them, prune them by what they can reach, seed their NLPs.

A mode sequence is a tuple of :class:`SegmentKind`. The tree of sequences (each node a
prefix, each child one more segment) is walked breadth-first, shortest first, up to a
number of segments. Each node carries the set of finger states the prefix can reach and
the least slide length to each, on a grid of states (the feasibility tables of
:class:`vfopt.planning.lattice.Lattice`: which states close in each sliding mode within
limits, where each roll fits). A slide reaches every state of the connected run of
feasible states through its start along its finger; a roll shifts the set by its fixed
amount. That is the cheap bound: a prefix that reaches nothing is pruned with its whole
subtree, and a sequence is a candidate only if it reaches the goal's grid state with the
goal's orientation. The grid is never searched node by node: one node of this tree is a
whole segment, computed for all states at once (two sweeps of a distance transform).

Which rolls: the fewest quarter turns that reach the goal's orientation (one CCW for +90,
one CW for -90, two in one direction for 180), never a roll that undoes the previous.

For each candidate the cheapest realisation (least total slide length) is traced back:
its switch points seed the candidate's NLP.
"""

from __future__ import annotations

import math
import time
from collections import deque
from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np

from vfopt.model import Mode
from vfopt.optimize.segments import SegmentKind, switch_count
from vfopt.planning.lattice import Lattice

KINDS = tuple(SegmentKind)


@dataclass(frozen=True, slots=True)
class Candidate:
    """A mode sequence that reaches the goal's grid state, and its cheapest realisation.

    ``slide_ends`` are the grid values of the moving d at the end of each slide segment;
    ``slide_length_m`` the realisation's total slide length.
    """

    kinds: tuple[SegmentKind, ...]
    slide_ends: tuple[float, ...]
    slide_length_m: float
    switches: int

    def estimate(self, switch_cost_m: float) -> float:
        """The ranking cost: slide length plus a cost per friction switch."""
        return self.slide_length_m + switch_cost_m * self.switches


@dataclass(frozen=True, slots=True)
class Enumeration:
    """What the enumeration found. ``expansions`` counts expanded tree nodes (prefixes),
    ``generated`` their children; ``budget_hit`` says whether the budget cut it short."""

    candidates: tuple[Candidate, ...]
    expansions: int
    generated: int
    budget_hit: bool
    time_s: float


@dataclass(slots=True)
class _Node:
    kinds: tuple[SegmentKind, ...]
    k: int
    cost: np.ndarray  # (n_left, n_right) least slide length (or time), inf where unreachable
    parent: _Node | None = field(default=None, repr=False)
    edges: np.ndarray | None = field(default=None, repr=False)  # a timed slide's step_times


def _chain_back(node: _Node) -> list[_Node]:
    """The walk's nodes from ``node`` back to (not including) the start, the last segment first."""
    chain: list[_Node] = []
    walked: _Node | None = node
    while walked is not None and walked.parent is not None:
        chain.append(walked)
        walked = walked.parent
    return chain


def allowed_rolls(turns_needed: int) -> tuple[tuple[SegmentKind, ...], int]:
    """(roll kinds allowed, how many rolls) for ``turns_needed`` quarter turns modulo 4."""
    need = turns_needed % 4
    if need == 0:
        return (), 0
    if need == 1:
        return (SegmentKind.ROLL_CCW,), 1
    if need == 3:
        return (SegmentKind.ROLL_CW,), 1
    return (SegmentKind.ROLL_CCW, SegmentKind.ROLL_CW), 2


def enumerate_sequences(
    lattice: Lattice,
    start_key: int,
    goal_key: int,
    max_segments: int,
    stop: Callable[[int], bool],
) -> Enumeration:
    """All mode sequences of up to ``max_segments`` segments that reach ``goal_key``.

    ``stop(expansions)`` is asked before each expansion; True ends the walk (the budget).
    """
    started = time.perf_counter()
    i_left, i_right, k0 = lattice.unpack(start_key)
    g_left, g_right, g_k = lattice.unpack(goal_key)
    roll_kinds, roll_count = allowed_rolls(g_k - k0)
    root_cost = np.full((lattice.n_left, lattice.n_right), math.inf)
    root_cost[i_left, i_right] = 0.0
    queue: deque[_Node] = deque([_Node((), k0, root_cost)])
    candidates: list[Candidate] = []
    expansions = generated = 0
    budget_hit = False
    while queue:
        if stop(expansions):
            budget_hit = True
            break
        node = queue.popleft()
        expansions += 1
        if len(node.kinds) >= max_segments:
            continue
        rolls_done = sum(1 for kind in node.kinds if kind.is_roll)
        for kind in KINDS:
            if node.kinds and kind is node.kinds[-1] and not kind.is_roll:
                continue  # two slides of one mode are one segment
            if kind.is_roll and (kind not in roll_kinds or rolls_done >= roll_count):
                continue
            child = _extend(lattice, node, kind)
            if child is None:
                continue
            generated += 1
            complete = child.k == g_k and rolls_done + kind.is_roll == roll_count
            if complete and math.isfinite(child.cost[g_left, g_right]):
                candidate = _trace(lattice, child, (g_left, g_right))
                if candidate is not None:
                    candidates.append(candidate)
            queue.append(child)
    return Enumeration(tuple(candidates), expansions, generated, budget_hit, time.perf_counter() - started)


def _extend(lattice: Lattice, node: _Node, kind: SegmentKind) -> _Node | None:
    if kind.is_roll:
        ccw = kind is SegmentKind.ROLL_CCW
        k_next = (node.k + kind.turns) % 4
        di_left, di_right = lattice.roll_steps[ccw][node.k]
        end_ok = lattice.slide_ok[Mode.SLIDE_LEFT][k_next] | lattice.slide_ok[Mode.SLIDE_RIGHT][k_next]
        source = np.where(lattice.roll_ok[ccw][node.k], node.cost, math.inf)
        cost = _shift(source, di_left, di_right)
        cost = np.where(end_ok, cost, math.inf)
        k = k_next
    else:
        feasible = lattice.slide_ok[kind.mode][node.k]
        cost = _spread(np.where(feasible, node.cost, math.inf), feasible, axis=0 if kind.moves_left else 1,
                       step=lattice.step_m)
        k = node.k
    if not np.isfinite(cost).any():
        return None
    return _Node((*node.kinds, kind), k, cost, node)


def _spread(cost: np.ndarray, feasible: np.ndarray, axis: int, step: float) -> np.ndarray:
    """Least cost after one slide along ``axis``: a distance transform within feasible runs."""
    out = np.moveaxis(cost.copy(), axis, 0)
    ok = np.moveaxis(feasible, axis, 0)
    for j in range(1, out.shape[0]):
        out[j] = np.where(ok[j], np.minimum(out[j], out[j - 1] + step), math.inf)
    for j in range(out.shape[0] - 2, -1, -1):
        out[j] = np.where(ok[j], np.minimum(out[j], out[j + 1] + step), math.inf)
    return np.moveaxis(out, 0, axis)


def _shift(values: np.ndarray, di_left: int, di_right: int) -> np.ndarray:
    """out[i + di_left, j + di_right] = values[i, j] (inf where nothing lands)."""
    out = np.full_like(values, math.inf)
    n_left, n_right = values.shape
    src_l = slice(max(-di_left, 0), n_left - max(di_left, 0))
    dst_l = slice(max(di_left, 0), n_left - max(-di_left, 0))
    src_r = slice(max(-di_right, 0), n_right - max(di_right, 0))
    dst_r = slice(max(di_right, 0), n_right - max(-di_right, 0))
    if src_l.start < src_l.stop and src_r.start < src_r.stop:
        out[dst_l, dst_r] = values[src_l, src_r]
    return out


def _trace(lattice: Lattice, node: _Node, goal: tuple[int, int]) -> Candidate | None:
    """The cheapest realisation of ``node``'s sequence ending at ``goal`` (None if a slide of it is empty)."""
    ends = _trace_ends(lattice, node, goal)
    if any(end is None for kind, end in zip(node.kinds, ends) if not kind.is_roll):
        return None  # an empty slide: a shorter sequence does the same
    kinds = node.kinds
    slide_ends = tuple(end for kind, end in zip(kinds, ends) if not kind.is_roll and end is not None)
    return Candidate(kinds, slide_ends, float(node.cost[goal]), switch_count(kinds))


def _trace_ends(lattice: Lattice, node: _Node, goal: tuple[int, int]) -> list[float | None]:
    """Per segment of ``node``'s sequence, where its slide ends in the cheapest realisation
    ending at ``goal`` (None for a roll, and for a slide that realisation leaves empty)."""
    chain = _chain_back(node)
    cell = goal
    ends: list[float | None] = []
    for current in chain:  # from the last segment back
        parent = current.parent
        assert parent is not None
        kind = current.kinds[-1]
        if kind.is_roll:
            di_left, di_right = lattice.roll_steps[kind is SegmentKind.ROLL_CCW][parent.k]
            cell = (cell[0] - di_left, cell[1] - di_right)
            ends.append(None)
            continue
        axis = 0 if kind.moves_left else 1
        target = current.cost[cell]
        feasible = lattice.slide_ok[kind.mode][parent.k]
        line = parent.cost[:, cell[1]] if axis == 0 else parent.cost[cell[0], :]
        ok = feasible[:, cell[1]] if axis == 0 else feasible[cell[0], :]
        index = np.arange(line.size)
        # Only the feasible run through the cell: the slide cannot cross an infeasible state.
        blocked = np.flatnonzero(~ok)
        low = blocked[blocked < cell[axis]].max(initial=-1) + 1
        high = blocked[blocked > cell[axis]].min(initial=line.size)
        total = np.where((index >= low) & (index < high), line + np.abs(index - cell[axis]) * lattice.step_m, math.inf)
        choices = np.flatnonzero(np.isclose(total, target, rtol=0.0, atol=lattice.step_m * 1e-6))
        origin = int(choices[np.argmin(np.abs(choices - cell[axis]))]) if choices.size else cell[axis]
        d0 = lattice.d0_left_m if axis == 0 else lattice.d0_right_m
        ends.append(None if origin == cell[axis] else d0 + cell[axis] * lattice.step_m)
        cell = (origin, cell[1]) if axis == 0 else (cell[0], origin)
    ends.reverse()
    return ends


def walk(lattice: Lattice, start_key: int, kinds: tuple[SegmentKind, ...]) -> _Node | None:
    """The least slide length to every state after each prefix of ``kinds`` from ``start_key``
    (the tree path of that one sequence; None when it reaches nothing). Independent of the
    goal, so one walk serves every goal (:func:`simplest_realisation`)."""
    i_left, i_right, k0 = lattice.unpack(start_key)
    cost = np.full((lattice.n_left, lattice.n_right), math.inf)
    cost[i_left, i_right] = 0.0
    node: _Node | None = _Node((), k0, cost)
    for kind in kinds:
        assert node is not None
        node = _extend(lattice, node, kind)
        if node is None:
            return None
    return node


def simplest_realisation(
    lattice: Lattice, start_key: int, goal_key: int, kinds: tuple[SegmentKind, ...], walked: _Node | None = None
) -> Candidate | None:
    """``kinds`` without the slides its cheapest realisation on the lattice leaves empty.

    The sequence is walked as given (each slide within its feasible run, each roll where it
    fits) to the least total slide length at the goal; the slides that realisation does not
    move are dropped, and slides of one mode that then meet are merged. The result is a
    subsequence of ``kinds`` (never a mode that ``kinds`` lacks, never a switch more) with
    the same least slide length, or None when ``kinds`` does not reach the goal on the lattice.
    ``walked`` is :func:`walk` of the same lattice, start and kinds, when the caller has it.
    """
    node = walked if walked is not None else walk(lattice, start_key, kinds)
    g_left, g_right, _ = lattice.unpack(goal_key)
    if node is None or not math.isfinite(node.cost[g_left, g_right]):
        return None
    kept: list[SegmentKind] = []
    slide_ends: list[float] = []
    for kind, end in zip(kinds, _trace_ends(lattice, node, (g_left, g_right))):
        if kind.is_roll:
            kept.append(kind)
        elif end is not None:
            if kept and kept[-1] is kind:
                slide_ends[-1] = end
            else:
                kept.append(kind)
                slide_ends.append(end)
    simple = tuple(kept)
    return Candidate(simple, tuple(slide_ends), float(node.cost[g_left, g_right]), switch_count(simple))


def step_times(lattice: Lattice, kind: SegmentKind, k: int, speed_rad_s: float) -> np.ndarray:
    r"""The least time of each one-step slide of ``kind`` on the lattice, at label ``k``.

    Between neighbouring nodes a and b along the moving finger the hand needs
    :math:`\max(|\theta_L(b) - \theta_L(a)|, |\theta_R(b) - \theta_R(a)|) / \omega_\text{max}`
    (the time-parametrisation's model, :mod:`vfopt.optimize.timing`). Shape: one fewer along
    the moving finger's axis than the grid; inf where either node has no chain.
    """
    chains = lattice.node_chains(kind.mode, k)
    table = chains.table.reshape(6, lattice.n_left, lattice.n_right)
    axis = 0 if kind.moves_left else 1
    move = np.maximum(np.abs(np.diff(table[0], axis=axis)), np.abs(np.diff(table[1], axis=axis)))
    return np.where(np.isfinite(move), move / speed_rad_s, math.inf)


def timed_walk(
    lattice: Lattice, start_key: int, kinds: tuple[SegmentKind, ...], speed_rad_s: float
) -> _Node | None:
    """:func:`walk` with time for cost: the least slide time (:func:`step_times`, every slide at
    full speed of its slower finger) to every state after each prefix of ``kinds``. Rolls and
    friction switches add no cost: a sequence has the same rolls and switches whatever its
    switch points, and a roll's duration changes little with where it starts."""
    i_left, i_right, k0 = lattice.unpack(start_key)
    cost = np.full((lattice.n_left, lattice.n_right), math.inf)
    cost[i_left, i_right] = 0.0
    node = _Node((), k0, cost)
    for kind in kinds:
        if kind.is_roll:
            extended = _extend(lattice, node, kind)
            if extended is None:
                return None
            node = extended
            continue
        feasible = lattice.slide_ok[kind.mode][node.k]
        axis = 0 if kind.moves_left else 1
        edges = step_times(lattice, kind, node.k, speed_rad_s)
        cost = _spread_timed(np.where(feasible, node.cost, math.inf), feasible, axis, edges)
        if not np.isfinite(cost).any():
            return None
        node = _Node((*node.kinds, kind), node.k, cost, node, edges)
    return node


def _spread_timed(cost: np.ndarray, feasible: np.ndarray, axis: int, edges: np.ndarray) -> np.ndarray:
    """:func:`_spread` with a cost per edge (``edges[j]`` between rows j and j + 1 along ``axis``)."""
    out = np.moveaxis(cost.copy(), axis, 0)
    ok = np.moveaxis(feasible, axis, 0)
    edge = np.moveaxis(edges, axis, 0)
    for j in range(1, out.shape[0]):
        out[j] = np.where(ok[j], np.minimum(out[j], out[j - 1] + edge[j - 1]), math.inf)
    for j in range(out.shape[0] - 2, -1, -1):
        out[j] = np.where(ok[j], np.minimum(out[j], out[j + 1] + edge[j]), math.inf)
    return np.moveaxis(out, 0, axis)


def fastest_ends(
    lattice: Lattice, node: _Node, goal_key: int, speed_rad_s: float
) -> tuple[float, ...] | None:
    """The switch points of the fastest realisation on the lattice of :func:`timed_walk`'s
    ``node`` ending at ``goal_key``: the grid value of the moving d at the end of each slide.
    None when the sequence does not reach the goal, or when that realisation leaves a slide
    empty (its NLP would start with a segment of zero length)."""
    g_left, g_right, _ = lattice.unpack(goal_key)
    if not math.isfinite(node.cost[g_left, g_right]):
        return None
    chain = _chain_back(node)
    cell = (g_left, g_right)
    ends: list[float] = []
    for current in chain:  # from the last segment back
        parent = current.parent
        assert parent is not None
        kind = current.kinds[-1]
        if kind.is_roll:
            di_left, di_right = lattice.roll_steps[kind is SegmentKind.ROLL_CCW][parent.k]
            cell = (cell[0] - di_left, cell[1] - di_right)
            continue
        axis = 0 if kind.moves_left else 1
        edges = current.edges if current.edges is not None else step_times(lattice, kind, parent.k, speed_rad_s)
        feasible = lattice.slide_ok[kind.mode][parent.k]
        line = parent.cost[:, cell[1]] if axis == 0 else parent.cost[cell[0], :]
        ok = feasible[:, cell[1]] if axis == 0 else feasible[cell[0], :]
        edge = edges[:, cell[1]] if axis == 0 else edges[cell[0], :]
        blocked = np.flatnonzero(~ok)
        low = blocked[blocked < cell[axis]].max(initial=-1) + 1
        high = blocked[blocked > cell[axis]].min(initial=line.size)
        run = slice(low, high)
        # Time along the run from each node to the cell: differences of the running sum.
        along = np.concatenate(([0.0], np.cumsum(edge[low : high - 1])))
        total = line[run] + np.abs(along - along[cell[axis] - low])
        target = current.cost[cell]
        choices = np.flatnonzero(np.isclose(total, target, rtol=1e-9, atol=1e-12)) + low
        if not choices.size:
            return None
        origin = int(choices[np.argmin(np.abs(choices - cell[axis]))])
        if origin == cell[axis]:
            return None
        d0 = lattice.d0_left_m if axis == 0 else lattice.d0_right_m
        ends.append(d0 + cell[axis] * lattice.step_m)
        cell = (origin, cell[1]) if axis == 0 else (cell[0], origin)
    ends.reverse()
    return tuple(ends)
