"""From continuous switch points to a plan on the 1 mm lattice (the vfopt.plan/1 contract).

The optimization planners find a mode sequence and continuous switch points, and refine
them into a trajectory that ends exactly at the goal. Their ``PlanResult`` must still be
the same kind of plan as the A* family's, checked by the same
:func:`vfopt.planning.validate.plan_violations`: waypoints one lattice step apart (the
lattice anchored at the start), rolls by their fixed shift, ending at the lattice node
nearest the goal. So each switch point is rounded to the lattice and every step is
checked against the lattice's feasibility tables; where rounding lands a slide or a roll
on an infeasible node, nearby roundings are tried.
"""

from __future__ import annotations

import itertools
from collections.abc import Sequence

from vfopt.model import Action, FingerState
from vfopt.optimize.segments import SegmentKind
from vfopt.planning.lattice import ACTIONS, Lattice

OFFSETS = (0, -1, 1, -2, 2, -3, 3)
"""Lattice steps by which an intermediate switch point may move when rounding fails."""
MAX_TRIES = 400

_INDEX = {action: i for i, action in enumerate(ACTIONS)}


def lattice_steps(
    lattice: Lattice,
    start_key: int,
    goal_key: int,
    kinds: Sequence[SegmentKind],
    slide_ends: Sequence[float],
) -> list[tuple[Action, FingerState]] | None:
    """(action, state) steps of ``kinds`` from ``start_key`` to ``goal_key``, or None.

    Slide i ends at the lattice node nearest ``slide_ends[i]``, except the last slide of
    each finger, which ends where the goal node requires. Intermediate ends are moved by
    up to three steps (nearest first) when a step is infeasible.
    """
    slides = [i for i, kind in enumerate(kinds) if not kind.is_roll]
    if len(slides) != len(slide_ends):
        raise ValueError(f"expected {len(slides)} slide ends, found {len(slide_ends)}")
    _, _, k0 = lattice.unpack(start_key)
    g_left, g_right, _ = lattice.unpack(goal_key)
    # Index targets: the last slide of each finger ends at the goal minus the later rolls' shifts.
    targets: list[int] = []
    last_of_axis = {axis: max((i for i in slides if _axis(kinds[i]) == axis), default=-1) for axis in (0, 1)}
    turns = _turns(k0, kinds)
    free: list[int] = []
    for n, i in enumerate(slides):
        axis = _axis(kinds[i])
        if i == last_of_axis[axis]:
            later = _later_shift(lattice, kinds, turns, i, axis)
            targets.append((g_left if axis == 0 else g_right) - later)
        else:
            d0 = lattice.d0_left_m if axis == 0 else lattice.d0_right_m
            targets.append(round((slide_ends[n] - d0) / lattice.step_m))
            free.append(n)
    tries = 0
    for offsets in itertools.product(OFFSETS, repeat=len(free)):
        tries += 1
        if tries > MAX_TRIES:
            break
        chosen = list(targets)
        for n, offset in zip(free, offsets):
            chosen[n] += offset
        steps = _walk(lattice, start_key, kinds, chosen)
        if steps is None:
            continue
        end = steps[-1][0] if steps else start_key
        if end == goal_key:
            return [(action, lattice.state(key)) for key, action in steps]
    return None


def _walk(
    lattice: Lattice, start_key: int, kinds: Sequence[SegmentKind], targets: Sequence[int]
) -> list[tuple[int, Action]] | None:
    key = start_key
    out: list[tuple[int, Action]] = []
    target = iter(targets)
    for kind in kinds:
        if kind.is_roll:
            action = Action.ROTATE_CCW if kind is SegmentKind.ROLL_CCW else Action.ROTATE_CW
            nxt = lattice.successors[_INDEX[action]][key]
            if nxt < 0:
                return None
            out.append((nxt, action))
            key = nxt
            continue
        axis = _axis(kind)
        goal_index = next(target)
        here = lattice.unpack(key)[axis]
        if not 0 <= goal_index < (lattice.n_left if axis == 0 else lattice.n_right):
            return None
        if goal_index == here:
            return None  # an empty slide: the sequence is not what it says
        up = goal_index > here
        action = {
            (0, True): Action.LEFT_SLIDE_UP,
            (0, False): Action.LEFT_SLIDE_DOWN,
            (1, True): Action.RIGHT_SLIDE_UP,
            (1, False): Action.RIGHT_SLIDE_DOWN,
        }[(axis, up)]
        table = lattice.successors[_INDEX[action]]
        for _ in range(abs(goal_index - here)):
            nxt = table[key]
            if nxt < 0:
                return None
            out.append((nxt, action))
            key = nxt
    return out


def _axis(kind: SegmentKind) -> int:
    return 0 if kind.moves_left else 1


def _turns(k0: int, kinds: Sequence[SegmentKind]) -> list[int]:
    out, k = [], k0
    for kind in kinds:
        out.append(k % 4)
        k += kind.turns
    return out


def _later_shift(lattice: Lattice, kinds: Sequence[SegmentKind], turns: Sequence[int], i: int, axis: int) -> int:
    total = 0
    for j in range(i + 1, len(kinds)):
        if kinds[j].is_roll:
            total += lattice.roll_steps[kinds[j] is SegmentKind.ROLL_CCW][turns[j]][axis]
    return total
