"""Feedforward: execute the planned (or refined) trajectory open loop (paper section IV, Table II "offline").

Each segment becomes one :class:`~vfopt.control.motion.Motion`: the friction of its mode,
then its position finger driven to the planned angle at the segment's end (a plan), or
along the segment's timed profile (a trajectory). A roll drives its finger past the
planned end angle by ``roll_margin_rad``: the roll ends where the object wedges
(the hand stops the finger there), so a model error in the roll's end angle does not
leave it unfinished. Nothing is measured: the controller reports DONE when the last
segment is over, and the run loop judges where the object ended up.

The goal is a pose on one sliding chain (:func:`~vfopt.control.base.goal_configuration`);
a plan that ends on the other chain is finished by re-seating the object (one friction
change, no finger motion), which puts it on the goal's chain at the same finger state.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, replace
from typing import TYPE_CHECKING

from vfopt.backends import Command
from vfopt.control.base import ControlOutput, Feedback, Verdict, goal_configuration
from vfopt.control.motion import Motion, MotionProgress, MotionSettings, advance, begin, hold, opening_sign
from vfopt.control.segments import Segment, plan_segments, trajectory_segments
from vfopt.model import KinematicModel, Mode
from vfopt.model.state import Friction
from vfopt.planning.base import PlanResult
from vfopt.trajectory import Trajectory

if TYPE_CHECKING:
    from vfopt.problem import Problem

ROLL_MARGIN_RAD = math.radians(12.0)
"""How far past the believed end of a roll its driver is commanded."""


@dataclass(frozen=True, slots=True)
class FeedforwardState:
    index: int
    progress: MotionProgress | None
    commanded: tuple[Friction, Friction]
    seat: Mode | None = None  # the chain the last motion left the object on (None: not known yet)


@dataclass(frozen=True, slots=True)
class Feedforward:
    """Open-loop execution of ``segments`` (build with :meth:`from_plan` or :meth:`from_trajectory`).

    ``goal_seat``: the chain the goal pose is on; None: wherever the last segment leaves it.
    """

    model: KinematicModel
    segments: tuple[Segment, ...]
    goal_seat: Mode | None = None
    settings: MotionSettings = field(default_factory=MotionSettings)
    roll_margin_rad: float = ROLL_MARGIN_RAD
    max_time_s: float = 600.0
    name: str = "feedforward"
    program: tuple[Motion, ...] = field(init=False, repr=False)

    def __post_init__(self) -> None:
        object.__setattr__(self, "program", self.motions())

    @classmethod
    def from_plan(cls, plan: PlanResult, problem: Problem, **options: object) -> Feedforward:
        """Execute ``plan`` (its waypoints are ``problem.model``'s)."""
        segments = plan_segments(plan, problem.model)
        return cls(problem.model, segments, goal_configuration(problem).mode, **options)  # type: ignore[arg-type]

    @classmethod
    def from_trajectory(cls, trajectory: Trajectory, problem: Problem, **options: object) -> Feedforward:
        """Execute a time-parametrised (e.g. refined) ``trajectory`` with its timing."""
        segments = trajectory_segments(trajectory, problem.model)
        return cls(problem.model, segments, goal_configuration(problem).mode, **options)  # type: ignore[arg-type]

    def motions(self) -> tuple[Motion, ...]:
        """Every motion, in order: one per segment, and the final re-seat if needed."""
        motions = [self.motion(s) for s in self.segments]
        if self.segments and self.goal_seat is not None:
            last = self.segments[-1]
            if last.seat is not self.goal_seat:  # a roll ends flush on the pad it started on
                motions.append(Motion(self.goal_seat, None))
        return tuple(motions)

    def motion(self, segment: Segment) -> Motion:
        driver = segment.driver
        end = segment.driver_angle(segment.end)
        if segment.is_roll:
            target = end + opening_sign(driver) * self.roll_margin_rad
            return Motion(segment.mode, driver, target_rad=target, seat=segment.seat, action=segment.action)
        if segment.via:
            column = 1 if driver.value == "left" else 2
            via = tuple((p[0], p[column]) for p in segment.via)
            return Motion(segment.mode, driver, via=via, action=segment.action)
        return Motion(segment.mode, driver, target_rad=end, action=segment.action)

    def start(self, feedback: Feedback) -> FeedforwardState:
        return FeedforwardState(0, None, feedback.observation.friction)

    def step(self, state: FeedforwardState, feedback: Feedback) -> ControlOutput[FeedforwardState]:
        obs = feedback.observation
        if obs.t_s > self.max_time_s:
            return ControlOutput(hold(state.commanded), state, Verdict.NOT_REACHED,
                                 f"time cap of {self.max_time_s:g} s reached at segment {state.index + 1}")
        progress = state.progress
        index = state.index
        motions = self.program
        seat = state.seat
        if progress is not None and progress.done:
            index += 1
            seat = progress.seat
            progress = None
        if index >= len(motions):
            done = replace(state, index=index, progress=None, seat=seat)
            return ControlOutput(hold(state.commanded), done, Verdict.DONE,
                                 f"executed {len(self.segments)} segments open loop")
        if progress is None:
            progress = begin(motions[index], state.commanded, seat)
        command: Command
        command, progress = advance(progress, obs, self.model.hand, self.settings)
        return ControlOutput(command, FeedforwardState(index, progress, progress.commanded, seat))
