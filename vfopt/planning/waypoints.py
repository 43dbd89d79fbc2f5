"""Turn a sequence of actions and finger states into waypoints and the paper's metrics.

Shared by every planner that produces a discrete action sequence, so that all plans
carry the same configurations and are measured the same way.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np

from vfopt.model import Action, Configuration, FingerState, KinematicModel, Mode, ObjectPose, kinematics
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

    The sliding configurations are computed in one vectorised call per (mode, parity);
    raises :class:`~vfopt.errors.InfeasibleStateError` if a step leaves its chain.
    """
    first = steps[0][0] if steps else None
    configs: list[Configuration | None] = [start_configuration(model, start, first)]
    configs += [None] * len(steps)
    groups: dict[tuple[Mode, int], list[int]] = {}
    for i, (action, state) in enumerate(steps, start=1):
        if not action.is_rotation:
            groups.setdefault((action.mode, state.quarter_turns % 2), []).append(i)
    for (mode, _), indices in groups.items():
        states = [steps[i - 1][1] for i in indices]
        d_left = np.array([s.d_left_m for s in states])
        d_right = np.array([s.d_right_m for s in states])
        sol = kinematics.chain(model.hand, model.obj, mode, d_left, d_right, states[0].quarter_turns)
        ok = kinematics.feasible(model.hand, sol, d_left, d_right)
        for j, (i, state) in enumerate(zip(indices, states)):
            if not ok[j]:
                model.configuration(state, mode)  # raises, naming the violated limits
            pose = ObjectPose(float(sol.x[j]), float(sol.y[j]), float(sol.yaw[j]))
            # yaw of a k and a k + 2 state differ by pi; the chain used the first state's k
            turn = (state.quarter_turns - states[0].quarter_turns) * math.pi / 2
            pose = ObjectPose(pose.x_m, pose.y_m, pose.yaw_rad + turn)
            configs[i] = Configuration(state, mode, float(sol.theta_left[j]), float(sol.theta_right[j]), pose)
    length = 0.0
    for i, (action, state) in enumerate(steps, start=1):
        previous = configs[i - 1]
        assert previous is not None
        if action.is_rotation:
            path = model.roll_path(previous.state, ccw=action is Action.ROTATE_CCW)
            end = path[-1]
            configs[i] = Configuration(state, Mode.ROTATE, end.theta_left_rad, end.theta_right_rad, end.object)
            points = [previous.object, *(c.object for c in path)]
        else:
            current = configs[i]
            assert current is not None
            points = [previous.object, current.object]
        length += sum(a.distance_to(b) for a, b in zip(points, points[1:]))
    actions = tuple(a for a, _ in steps)
    metrics = PlanMetrics(
        path_length_m=length,
        switches=count_switches(actions),
        actions=len(actions),
        rotations=sum(1 for a in actions if a.is_rotation),
    )
    waypoints = tuple(
        Waypoint(None if i == 0 else steps[i - 1][0], c) for i, c in enumerate(configs) if c is not None
    )
    return waypoints, metrics
