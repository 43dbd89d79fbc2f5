r"""Time-parametrise a lattice plan under the hand's motion limits: the refiner's fallback.

The plan's waypoints are kept as they are (every one is on its closed chain), each roll
expanded into its four-bar samples (:meth:`KinematicModel.roll_path`, phi = 3 deg apart;
the phi = 0 sample is left out: where the fingers converge at the roll's start it is not
the configuration the hand is in but the one the squeeze re-seats the object towards, see
:mod:`vfopt.model.roll`). Where the plan changes from one sliding chain to the other, a
sample of the previous finger state on the new chain is inserted: the two chains put the
object in different places at the same (d_L, d_R) (d is measured to the flush face's end
on the sticking finger, to the touching corner on the other), so after the friction switch
the hand re-seats the object onto the new chain before it slides on. The refiner models
the same re-seat. Between consecutive samples a and b the hand waits for the
friction servos when the friction configuration changes, then moves both fingers at once,
the slower one at full speed:

.. math::

    t_b - t_a = [\text{friction}(a) \ne \text{friction}(b)]\, t_\text{switch}
                + \max(|\Delta\theta_L|, |\Delta\theta_R|) / \omega_\text{max}.

This is the least time along the plan's path for a hand with a speed limit and no
acceleration limit; the refiner uses the same model, so the two durations compare.

Pure numpy.
"""

from __future__ import annotations

import numpy as np

from vfopt.model import Action, Configuration, Mode
from vfopt.model.direct import direct_constructor
from vfopt.optimize.checks import friction_changes
from vfopt.planning.base import PlanResult
from vfopt.problem import Problem
from vfopt.trajectory import Trajectory, TrajectorySample

_sample = direct_constructor(TrajectorySample)


def time_parametrize(problem: Problem, plan: PlanResult) -> Trajectory:
    """The plan's waypoints (rolls sampled along their four-bar) at the least times the limits allow.

    The first sample gets the first action's mode when that is a slide (the start
    configuration is on that chain), :attr:`Mode.NONE` otherwise. An empty plan gives an
    empty trajectory.
    """
    model = problem.model
    speed = problem.limits.max_finger_speed_rad_s
    switch_s = problem.limits.friction_switch_s
    waypoints = plan.waypoints
    if not waypoints:
        return Trajectory(())
    first_action = waypoints[1].action if len(waypoints) > 1 else None
    first_mode = first_action.mode if first_action is not None and not first_action.is_rotation else Mode.NONE
    modes: list[Mode] = [first_mode]
    configs: list[Configuration] = [waypoints[0].configuration]
    for waypoint in waypoints[1:]:
        action = waypoint.action
        assert action is not None
        previous_mode, previous = modes[-1], configs[-1]
        if action.is_rotation:
            path = model.roll_path(previous.state, ccw=action is Action.ROTATE_CCW)
            # The roll's end is the waypoint (its state relabelled by the roll).
            configs += path[1:-1]
            configs.append(waypoint.configuration)
            modes += [Mode.ROTATE] * (len(path) - 1)
        else:
            mode = action.mode
            if previous_mode is not mode:
                reseat = model.configuration(previous.state, mode)
                if _moved(previous, reseat):
                    configs.append(reseat)
                    modes.append(mode)
            configs.append(waypoint.configuration)
            modes.append(mode)
    # t_b = t_a + step(a, b), accumulated in order (np.cumsum adds one step at a time).
    left = np.array([c.theta_left_rad for c in configs], dtype=float)
    right = np.array([c.theta_right_rad for c in configs], dtype=float)
    move = np.maximum(np.abs(np.diff(left)), np.abs(np.diff(right)))
    switches = np.array(
        [a is not b and friction_changes(a, b) for a, b in zip(modes, modes[1:])], dtype=bool
    ).reshape(-1)
    times = np.cumsum(np.concatenate(([0.0], np.where(switches, switch_s, 0.0) + move / speed))).tolist()
    return Trajectory(tuple(
        _sample(t, mode, c.theta_left_rad, c.theta_right_rad, c.state, c.object)
        for t, mode, c in zip(times, modes, configs)
    ))


def _moved(a: Configuration, b: Configuration) -> bool:
    return max(abs(a.theta_left_rad - b.theta_left_rad), abs(a.theta_right_rad - b.theta_right_rad)) > 1e-12
