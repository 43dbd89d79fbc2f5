"""Turn a sequence of actions and finger states into waypoints and the paper's metrics.

Shared by every planner that produces a discrete action sequence, so that all plans
carry the same configurations and are measured the same way.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np

from vfopt.model import Action, Configuration, FingerState, KinematicModel, Mode, ObjectPose, kinematics, roll
from vfopt.planning.base import PlanMetrics, Waypoint, count_switches


def start_configuration(model: KinematicModel, start: FingerState, first: Action | None) -> Configuration:
    """The start on the chain the first action begins from (slide-on-right if free)."""
    preferred: list[Mode] = []
    if first is not None:
        if first.is_rotation:
            preferred.append(Mode.SLIDE_RIGHT if first is Action.ROTATE_CCW else Mode.SLIDE_LEFT)
        else:
            preferred.append(first.mode)
    preferred += [Mode.SLIDE_RIGHT, Mode.SLIDE_LEFT]
    for mode in preferred:
        if model.is_feasible(start, mode):
            config = model.configuration(start, mode)
            return Configuration(start, Mode.NONE, config.theta_left_rad, config.theta_right_rad, config.object)
    return model.configuration(start, preferred[0])  # raises with the violated limits


def build_waypoints(
    model: KinematicModel, start: FingerState, steps: Sequence[tuple[Action, FingerState]]
) -> tuple[tuple[Waypoint, ...], PlanMetrics]:
    """Waypoints for ``start`` followed by (action, resulting state) ``steps``.

    The sliding configurations are computed in one vectorised call per (mode, parity),
    each roll's four-bar in one call over its samples; raises
    :class:`~vfopt.errors.InfeasibleStateError` if a step leaves its chain.
    """
    hand, obj = model.hand, model.obj
    first = steps[0][0] if steps else None
    configs: list[Configuration | None] = [start_configuration(model, start, first)]
    configs += [None] * len(steps)
    rolls = [action is Action.ROTATE_CCW or action is Action.ROTATE_CW for action, _ in steps]
    groups: dict[tuple[Mode, int], list[int]] = {}
    for i, ((action, state), is_roll) in enumerate(zip(steps, rolls), start=1):
        if not is_roll:
            groups.setdefault((action.mode, state.quarter_turns % 2), []).append(i)
    for (mode, _), indices in groups.items():
        states = [steps[i - 1][1] for i in indices]
        d_left = np.array([s.d_left_m for s in states])
        d_right = np.array([s.d_right_m for s in states])
        k0 = states[0].quarter_turns
        sol = kinematics.chain(hand, obj, mode, d_left, d_right, k0)
        ok = kinematics.feasible(hand, sol, d_left, d_right).tolist()
        xs, ys, yaws = sol.x.tolist(), sol.y.tolist(), sol.yaw.tolist()
        lefts, rights = sol.theta_left.tolist(), sol.theta_right.tolist()
        for j, (i, state) in enumerate(zip(indices, states)):
            if not ok[j]:
                model.configuration(state, mode)  # raises, naming the violated limits
            # yaw of a k and a k + 2 state differ by pi; the chain used the first state's k
            turn = (state.quarter_turns - k0) * math.pi / 2
            configs[i] = Configuration(state, mode, lefts[j], rights[j], ObjectPose(xs[j], ys[j], yaws[j] + turn))
    phi = np.linspace(0.0, math.pi / 2.0, roll.ROLL_SAMPLES)  # as KinematicModel.roll_path samples it
    length = 0.0
    previous = configs[0]
    for i, ((action, state), is_roll) in enumerate(zip(steps, rolls), start=1):
        assert previous is not None
        here = previous.object
        if is_roll:
            before = previous.state
            sol = roll.roll_chain(
                hand, obj, action is Action.ROTATE_CCW, before.d_left_m, before.d_right_m, before.quarter_turns, phi
            )
            xs, ys = sol.x.tolist(), sol.y.tolist()
            configs[i] = Configuration(
                state, Mode.ROTATE, float(sol.theta_left[-1]), float(sol.theta_right[-1]),
                ObjectPose(xs[-1], ys[-1], float(sol.yaw[-1])),
            )
            # the object's path along the four-bar, summed as the roll path's poses were
            hops = [math.hypot(here.x_m - xs[0], here.y_m - ys[0])]
            hops += [math.hypot(xs[n] - xs[n + 1], ys[n] - ys[n + 1]) for n in range(len(xs) - 1)]
            length += sum(hops)
        else:
            there = configs[i]
            assert there is not None
            length += math.hypot(here.x_m - there.object.x_m, here.y_m - there.object.y_m)
        previous = configs[i]
    actions = tuple(a for a, _ in steps)
    metrics = PlanMetrics(
        path_length_m=length,
        switches=count_switches(actions),
        actions=len(actions),
        rotations=sum(rolls),
    )
    done = [c for c in configs if c is not None]
    assert len(done) == len(configs)
    waypoints = (Waypoint(None, done[0]), *(Waypoint(a, c) for a, c in zip(actions, done[1:])))
    return waypoints, metrics
