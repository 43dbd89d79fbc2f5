"""A plan or a trajectory as segments: runs of one action, each with its start and end.

Feedforward executes segments; hybrid feeds their end poses to IBVS one by one (paper
section V-B). A plan's segment is a maximal run of one action (so one position finger
drives it); a trajectory's is a maximal run of one mode, its action read off the
sliding coordinate's change (slides) or the orientation label's (rolls). All
configurations are the believed model's: what the planner or refiner produced.
"""

from __future__ import annotations

from dataclasses import dataclass

from vfopt.backends import Finger
from vfopt.control.motion import driver_of, roll_seat, slide_action
from vfopt.model import Action, Configuration, KinematicModel, Mode
from vfopt.planning.base import PlanResult
from vfopt.trajectory import Trajectory


@dataclass(frozen=True, slots=True)
class Segment:
    """One run of one action.

    ``start`` is the configuration the action starts from, on the chain it runs on (for
    a roll: the sliding chain it starts flush on); ``end`` where it ends. ``via`` is
    the timed profile (seconds from the segment's start, theta_left, theta_right) of a
    trajectory segment, empty for a plan's.
    """

    action: Action
    start: Configuration
    end: Configuration
    via: tuple[tuple[float, float, float], ...] = ()

    @property
    def mode(self) -> Mode:
        return self.action.mode

    @property
    def is_roll(self) -> bool:
        return self.action.is_rotation

    @property
    def ccw(self) -> bool:
        return self.action is Action.ROTATE_CCW

    @property
    def driver(self) -> Finger:
        return driver_of(self.action)

    @property
    def seat(self) -> Mode:
        """The chain the segment runs on (a roll: the chain it starts from)."""
        return roll_seat(self.ccw) if self.is_roll else self.mode

    def driver_angle(self, config: Configuration) -> float:
        return config.theta_left_rad if self.driver is Finger.LEFT else config.theta_right_rad


def plan_segments(plan: PlanResult, model: KinematicModel) -> tuple[Segment, ...]:
    """The segments of ``plan`` (empty if it has no waypoints)."""
    waypoints = plan.waypoints
    segments: list[Segment] = []
    i = 1
    while i < len(waypoints):
        action = waypoints[i].action
        assert action is not None
        j = i
        while j + 1 < len(waypoints) and waypoints[j + 1].action is action:
            j += 1
        before = waypoints[i - 1].configuration
        seat = roll_seat(action is Action.ROTATE_CCW) if action.is_rotation else action.mode
        start = model.configuration(before.state, seat) if model.is_feasible(before.state, seat) else before
        if action.is_rotation:  # each roll is its own segment
            j = i
        segments.append(Segment(action, start, waypoints[j].configuration))
        i = j + 1
    return tuple(segments)


def trajectory_segments(trajectory: Trajectory, model: KinematicModel) -> tuple[Segment, ...]:
    """The segments of a time-parametrised (e.g. refined) trajectory."""
    segments: list[Segment] = []
    previous = None
    for mode, samples in trajectory.segments():
        if mode is Mode.NONE:
            previous = samples[-1]
            continue
        first = previous if previous is not None else samples[0]
        last = samples[-1]
        if mode is Mode.ROTATE:
            turns = (last.state.quarter_turns - first.state.quarter_turns) % 4
            action = Action.ROTATE_CCW if turns == 1 else Action.ROTATE_CW
        else:
            if mode is Mode.SLIDE_RIGHT:
                delta = last.state.d_right_m - first.state.d_right_m
            else:
                delta = last.state.d_left_m - first.state.d_left_m
            action = slide_action(mode, delta)
        seat = roll_seat(action is Action.ROTATE_CCW) if action.is_rotation else mode
        start_config = Configuration(first.state, seat, first.theta_left_rad, first.theta_right_rad, first.object)
        if model.is_feasible(first.state, seat):
            start_config = model.configuration(first.state, seat)
        end_config = Configuration(last.state, mode, last.theta_left_rad, last.theta_right_rad, last.object)
        t0 = samples[0].t_s if previous is None else previous.t_s
        via = tuple((s.t_s - t0, s.theta_left_rad, s.theta_right_rad) for s in samples)
        segments.append(Segment(action, start_config, end_config, via))
        previous = last
    return tuple(segments)
