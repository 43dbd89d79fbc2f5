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

from vfopt.model import Action, Configuration, Mode
from vfopt.optimize.checks import sample, step_time
from vfopt.planning.base import PlanResult
from vfopt.problem import Problem
from vfopt.trajectory import Trajectory, TrajectorySample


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
    samples: list[TrajectorySample] = [sample(0.0, first_mode, waypoints[0].configuration)]
    for waypoint in waypoints[1:]:
        action = waypoint.action
        assert action is not None
        previous = samples[-1]
        if action.is_rotation:
            path = model.roll_path(previous.state, ccw=action is Action.ROTATE_CCW)
            # The roll's end is the waypoint (its state relabelled by the roll).
            configs = [*path[1:-1], waypoint.configuration]
            mode = Mode.ROTATE
        else:
            mode = action.mode
            configs = [waypoint.configuration]
            if previous.mode is not mode:
                reseat = model.configuration(previous.state, mode)
                if _moved(previous, reseat):
                    configs.insert(0, reseat)
        for config in configs:
            previous = samples[-1]
            candidate = sample(previous.t_s, mode, config)
            candidate = sample(previous.t_s + step_time(speed, switch_s, previous, candidate), mode, config)
            samples.append(candidate)
    return Trajectory(tuple(samples))


def _moved(a: TrajectorySample, b: Configuration) -> bool:
    return max(abs(a.theta_left_rad - b.theta_left_rad), abs(a.theta_right_rad - b.theta_right_rad)) > 1e-12
