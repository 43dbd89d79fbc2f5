"""Turn a sequence of actions and finger states into waypoints and the paper's metrics.

Shared by every planner that produces a discrete action sequence, so that all plans
carry the same configurations and are measured the same way.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import TYPE_CHECKING

from vfopt.lazy import lazy_module
from vfopt.model import Action, Configuration, FingerState, KinematicModel, Mode, ObjectPose, kinematics, roll
from vfopt.model.direct import direct_constructor
from vfopt.planning.base import PlanMetrics, Waypoint, count_switches
from vfopt.planning.lattice import RollSamples

if TYPE_CHECKING:
    import numpy as np

    from vfopt.planning.lattice import Lattice
else:
    np = lazy_module("numpy")

# A plan's waypoints are its hot loop's output: four values per step (docs in vfopt.model.direct).
_pose = direct_constructor(ObjectPose)
_configuration = direct_constructor(Configuration)
_waypoint = direct_constructor(Waypoint)


def start_mode(model: KinematicModel, start: FingerState, first: Action | None) -> Mode:
    """The chain a plan's start is put on: the one its first action begins from, else
    slide-on-right, else slide-on-left, whichever is feasible first.

    Raises :class:`~vfopt.errors.InfeasibleStateError` naming the violated limits when
    the start is feasible in neither.
    """
    preferred: list[Mode] = []
    if first is not None:
        if first.is_rotation:
            preferred.append(Mode.SLIDE_RIGHT if first is Action.ROTATE_CCW else Mode.SLIDE_LEFT)
        else:
            preferred.append(first.mode)
    preferred += [Mode.SLIDE_RIGHT, Mode.SLIDE_LEFT]
    for mode in preferred:
        if model.is_feasible(start, mode):
            return mode
    model.configuration(start, preferred[0])  # raises with the violated limits
    raise AssertionError("unreachable: an infeasible start raised above")


def start_configuration(model: KinematicModel, start: FingerState, first: Action | None) -> Configuration:
    """The start on the chain the first action begins from (slide-on-right if free), mode NONE."""
    return _alone(model, start, start_mode(model, start, first))


def _alone(model: KinematicModel, start: FingerState, mode: Mode, lattice: Lattice | None = None) -> Configuration:
    if lattice is not None and lattice.stored is not None and lattice.model == model:  # its tables, no numpy
        chains = lattice.node_chains(mode, start.quarter_turns)
        columns = chains.columns([start])
        if columns is not None:
            left, right, x, y, yaw, _ = (v[0] for v in chains.values(columns))
            return Configuration(start, Mode.NONE, left, right, ObjectPose(x, y, yaw))
    sol = model.chain(start, mode)
    pose = ObjectPose(float(sol.x), float(sol.y), float(sol.yaw))
    return Configuration(start, Mode.NONE, float(sol.theta_left), float(sol.theta_right), pose)


def _chain_values(
    model: KinematicModel, mode: Mode, states: list[FingerState], k0: int, lattice: Lattice | None
) -> list[list[float]]:
    """[theta_L, theta_R, x, y, yaw, feasible] lists of ``states`` in ``mode``, all with label ``k0``."""
    chains = lattice.repeated_chains(mode, k0) if lattice is not None and lattice.model == model else None
    columns = chains.columns(states) if chains is not None else None
    if chains is not None and columns is not None:
        return chains.values(columns)
    d_left = np.array([s.d_left_m for s in states])
    d_right = np.array([s.d_right_m for s in states])
    sol = kinematics.chain(model.hand, model.obj, mode, d_left, d_right, k0)
    ok = kinematics.feasible(model.hand, sol, d_left, d_right)
    return [sol.theta_left.tolist(), sol.theta_right.tolist(), sol.x.tolist(), sol.y.tolist(), sol.yaw.tolist(),
            ok.tolist()]


def build_waypoints(
    model: KinematicModel,
    start: FingerState,
    steps: Sequence[tuple[Action, FingerState]],
    lattice: Lattice | None = None,
) -> tuple[tuple[Waypoint, ...], PlanMetrics]:
    """Waypoints for ``start`` followed by (action, resulting state) ``steps``.

    The sliding configurations are computed in one vectorised call per (mode, parity),
    the start's in the call of its chain when it has the first state's label there
    (numpy computes each element alike whatever else the array holds, so the values are
    those of a call of its own), or, when every state of the call is a node of
    ``lattice`` (a lattice of ``model``) and this is not the lattice's first plan, read from
    the lattice's table of them (:meth:`~vfopt.planning.lattice.Lattice.repeated_chains`):
    the same values, bit for bit.
    Each roll's four-bar takes one call over its samples. Raises
    :class:`~vfopt.errors.InfeasibleStateError` if a step leaves its chain.
    """
    hand, obj = model.hand, model.obj
    n = len(steps)
    actions = [a for a, _ in steps]
    states = [s for _, s in steps]
    rolls = [a is Action.ROTATE_CCW or a is Action.ROTATE_CW for a in actions]
    first_mode = start_mode(model, start, actions[0] if actions else None)
    configs: list[Configuration | None] = [None] * (n + 1)
    px, py = [0.0] * (n + 1), [0.0] * (n + 1)  # the object's centre at each waypoint
    groups: dict[int, list[int]] = {}  # 2 * (slide-on-right) + parity -> step numbers, in order of first use
    for i, (action, state, is_roll) in enumerate(zip(actions, states, rolls), start=1):
        if not is_roll:
            groups.setdefault(2 * (action.mode is Mode.SLIDE_RIGHT) + state.quarter_turns % 2, []).append(i)
    start_group = 2 * (first_mode is Mode.SLIDE_RIGHT) + start.quarter_turns % 2
    for group, indices in groups.items():
        mode = Mode.SLIDE_RIGHT if group >= 2 else Mode.SLIDE_LEFT
        members = [states[i - 1] for i in indices]
        k0 = members[0].quarter_turns
        with_start = group == start_group and start.quarter_turns == k0
        if with_start:
            members.append(start)
        lefts, rights, xs, ys, yaws, ok = _chain_values(model, mode, members, k0, lattice)
        for j, (i, state) in enumerate(zip(indices, members)):
            if not ok[j]:
                model.configuration(state, mode)  # raises, naming the violated limits
            # yaw of a k and a k + 2 state differ by pi; the chain used the first state's k
            turn = (state.quarter_turns - k0) * math.pi / 2
            x, y = px[i], py[i] = xs[j], ys[j]
            configs[i] = _configuration(state, mode, lefts[j], rights[j], _pose(x, y, yaws[j] + turn))
        if with_start:
            px[0], py[0] = xs[-1], ys[-1]
            configs[0] = _configuration(start, Mode.NONE, lefts[-1], rights[-1], _pose(xs[-1], ys[-1], yaws[-1]))
    if configs[0] is None:
        alone = configs[0] = _alone(model, start, first_mode, lattice)
        px[0], py[0] = alone.object.x_m, alone.object.y_m
    phi = None
    length = 0.0
    for i in range(1, n + 1):
        if not rolls[i - 1]:
            length += math.hypot(px[i - 1] - px[i], py[i - 1] - py[i])
            continue
        before = states[i - 2] if i > 1 else start
        ccw = actions[i - 1] is Action.ROTATE_CCW
        stored = lattice.roll_samples(ccw, before) if lattice is not None and lattice.model == model else None
        if stored is None:
            if phi is None:
                phi = np.linspace(0.0, math.pi / 2.0, roll.ROLL_SAMPLES)  # as roll_path samples it
            sol = roll.roll_chain(hand, obj, ccw, before.d_left_m, before.d_right_m, before.quarter_turns, phi)
            stored = RollSamples(sol.x.tolist(), sol.y.tolist(), float(sol.theta_left[-1]),
                                 float(sol.theta_right[-1]), float(sol.yaw[-1]))
        rxs, rys = stored.xs, stored.ys
        configs[i] = _configuration(
            states[i - 1], Mode.ROTATE, stored.theta_left_end, stored.theta_right_end,
            _pose(rxs[-1], rys[-1], stored.yaw_end),
        )
        # the object's path along the four-bar, summed as the roll path's poses were
        hops = [math.hypot(px[i - 1] - rxs[0], py[i - 1] - rys[0])]
        hops += [math.hypot(rxs[m] - rxs[m + 1], rys[m] - rys[m + 1]) for m in range(len(rxs) - 1)]
        length += sum(hops)
        px[i], py[i] = rxs[-1], rys[-1]
    metrics = PlanMetrics(
        path_length_m=length,
        switches=count_switches(tuple(actions)),
        actions=n,
        rotations=sum(rolls),
    )
    waypoints = [_waypoint(None, configs[0])]
    waypoints += [_waypoint(a, c) for a, c in zip(actions, configs[1:])]
    return tuple(waypoints), metrics
