"""Hybrid control: the plan's intermediate goals, each reached by IBVS (paper section V-B).

The offline plan (or its refinement) says which slides and rolls to make and in which
order; its segments (:mod:`vfopt.control.segments`) end at intermediate goals. Hybrid
feeds them to the visual servo one by one:

- a slide segment's goal is its end state, on its chain; the servo uses only the
  segment's slide: each iteration estimates the finger state from the measured pose
  (believed model) and slides the whole remaining way to the goal's sliding coordinate
  through the believed chain (a planned slide sweeps a long arc, which a linearised
  step would cut short). The goal is passed when the measured
  object is within ``intermediate_tolerance_m`` of it, when what is left along the
  segment's slide is below the servo's smallest step (the rest is the next segments'
  job), or after ``segment_iterations`` iterations. Where the segment's pad is out of
  reach (re-seating onto it would risk a joint limit), the object first moves along its
  current pad to where it is safe (:meth:`~vfopt.control.servo.Servo.escape`);
- a roll is made where the plan puts it: the servo first brings the object to the roll's
  start (any slide) until the believed model lets the roll start there, then rolls, and
  checks the label afterwards (retrying a roll that did not turn the object);
- the last goal is the problem's goal, reached like pure IBVS (any slide) within the
  servo's tolerance once the last segment's own slide has done what it can.

So the friction switches are the plan's, plus the few the final corrections need.

Where following the plan stalls (no progress over the servo's stall window, a roll start
out of reach, a roll that does not turn the object), vfopt's servo plans again from the
measured state (with the marker hidden, the pose predicted from the encoders, as replan
does on a stall), on the object size it has taken (:func:`vfopt.control.replans.plan_from`),
and follows the new plan's segments: at most ``stuck_replans`` times a run, each one a
sample event. A run that reaches without stalling is the same as without them. Replan
(:mod:`vfopt.control.replan`) plans again on every segment; hybrid keeps the offline
plan while it leads somewhere. The paper's servo never plans again.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import TYPE_CHECKING

from vfopt.control.adapt import ModelSwitch
from vfopt.control.base import ControlEvent, ControlOutput, Feedback, StepNote, Verdict
from vfopt.control.motion import MotionProgress, MotionSettings
from vfopt.control.replans import PAPER_REPLAN, Planned, Reason, ReplanParams, plan_from, replan_event
from vfopt.control.segments import Segment, plan_segments, trajectory_segments
from vfopt.control.servo import Servo
from vfopt.control.servo_params import IbvsParams
from vfopt.control.servo_state import Decision, Measurement, ServoState, Target
from vfopt.control.slides import sliding_d
from vfopt.errors import ConfigError
from vfopt.frozen import replace
from vfopt.model import SLIDING_MODES
from vfopt.planning.base import PlanResult
from vfopt.trajectory import Trajectory

if TYPE_CHECKING:
    from vfopt.problem import Problem
    from vfopt.vision.camera import Camera
    from vfopt.vision.markers import MarkerLayout


@dataclass(frozen=True, slots=True)
class HybridParams:
    """How the plan's goals are handed to the servo.

    Parameters
    ----------
    intermediate_tolerance_m
        An intermediate goal is passed within this distance.
    segment_iterations
        Most servo iterations spent on one intermediate goal.
    roll_approach_iterations
        Most iterations spent bringing the object to a roll's start.
    stuck_replans
        Plans made again from the measured state in a run where following the plan stalls
        (vfopt's servo; 0: never, as the paper's hybrid). Hybrid's own: replan plans again
        by its own rules (:class:`~vfopt.control.replans.ReplanParams`).
    """

    intermediate_tolerance_m: float = 0.002
    segment_iterations: int = 4
    roll_approach_iterations: int = 8
    stuck_replans: int = 3

    def __post_init__(self) -> None:
        if self.stuck_replans < 0:
            raise ConfigError(f"expected an integer >= 0, found {self.stuck_replans!r}", key="hybrid.stuck_replans")


ESCAPE_FOR_M = 0.005
"""A slide segment whose pad is out of reach (re-seating there would risk a joint limit) is
escaped for, along the current pad, only with more than this left along its slide; a
shorter rest is left to the next segments and the final servo (escaping for a few mm near
the limits makes the servo swing back and forth)."""

HYBRID_SERVO = IbvsParams(step_rule="decompose", roll_at="first-fit")
"""The servo hybrid uses by default: the classic IBVS joint velocities for its corrections
(the paper's full-speed rule zigzags, which the plan is there to avoid); a label error left
after the plan's rolls is fixed as soon as a roll fits (the plan chose where to roll)."""


@dataclass(frozen=True, slots=True)
class HybridState:
    """The servo's state, and the plan made where following the offline one stalled (None: the offline plan)."""

    servo: ServoState
    replanned: Planned | None = None
    replans: int = 0  # plans made again, found or not

    @property
    def progress(self) -> MotionProgress | None:
        """The motion under way (the servo's)."""
        return self.servo.progress

    @property
    def iteration(self) -> int:
        """The servo's iterations (fresh measurements decided on) so far, as IBVS's state has them."""
        return self.servo.iteration


@dataclass(frozen=True, slots=True)
class Hybrid:
    """The plan's segments fed to IBVS (build with :meth:`from_plan` or :meth:`from_trajectory`).

    With ``models`` (vfopt's servo) the servo moves onto the object size the frames show
    (:mod:`vfopt.control.adapt`) and the segments' ends with it (the same poses); with None
    (the paper's servo) everything stays on the believed model, and no plan is made again.
    ``replan`` holds the planner's settings for the plans made where following the plan stalls.
    """

    servo: Servo
    segments: tuple[Segment, ...]
    hybrid: HybridParams = field(default_factory=HybridParams)
    models: ModelSwitch | None = None
    name: str = "hybrid"
    replan: ReplanParams = PAPER_REPLAN

    @classmethod
    def from_plan(
        cls,
        plan: PlanResult,
        problem: Problem,
        params: IbvsParams | None = None,
        hybrid: HybridParams | None = None,
        camera: Camera | None = None,
        layout: MarkerLayout | None = None,
        settings: MotionSettings | None = None,
    ) -> Hybrid:
        servo, models = _servos(problem, params or HYBRID_SERVO, camera, layout, settings)
        return cls(servo, plan_segments(plan, problem.model), hybrid or HybridParams(), models)

    @classmethod
    def from_trajectory(
        cls,
        trajectory: Trajectory,
        problem: Problem,
        params: IbvsParams | None = None,
        hybrid: HybridParams | None = None,
        camera: Camera | None = None,
        layout: MarkerLayout | None = None,
        settings: MotionSettings | None = None,
    ) -> Hybrid:
        servo, models = _servos(problem, params or HYBRID_SERVO, camera, layout, settings)
        return cls(servo, trajectory_segments(trajectory, problem.model), hybrid or HybridParams(), models)

    def start(self, feedback: Feedback) -> HybridState:
        return HybridState(self.servo.start(feedback))

    def step(self, state: HybridState, feedback: Feedback) -> ControlOutput[HybridState]:
        models = self.models
        if models is None:
            ticked = self.servo.tick(state.servo, feedback,
                                     lambda s, m: self._decide(self.servo, self.segments, s, m))
            return _carrying(ticked, state)
        servo = models.servo_for(models.width_of(state.servo))
        polled = servo.poll(state.servo, feedback)
        if isinstance(polled, ControlOutput):
            return _carrying(polled, state)
        servo, polled, _ = models.follow(polled)
        m = polled.measurement
        width = models.width_of(polled.state)
        if state.replanned is None:
            segments = models.segments_for(self.segments, width)
        else:
            segments = models.segments_for(state.replanned.segments, width, state.replanned.width_m)
        decision = self._decide(servo, segments, polled.state, m)
        events: tuple[ControlEvent, ...] = ()
        if decision.verdict in (Verdict.STALLED, Verdict.NOT_REACHED) and state.replans < self.hybrid.stuck_replans:
            # (also on a pose predicted with the marker hidden, as replan does: a stall ends the run otherwise)
            state, decision, event = self._unstick(state, servo, models, width, segments, decision, m)
            events = (event,)
        acted = servo.act(decision, polled)
        if not events:
            return _carrying(acted, state)
        if acted.verdict is Verdict.CONTINUE and acted.state.progress is None:
            # the servo holds the new plan's first move back (a re-seat or a roll on a predicted pose):
            # the plan stays in force, from its first segment, with a fresh stall window
            acted = replace(acted, state=replace(acted.state, goal_index=0, goal_iterations=0, roll_attempts=0,
                                                 target_key=()))
        out = _carrying(acted, state)
        note = out.note or StepNote()
        return replace(out, note=replace(note, events=events + note.events))

    def _unstick(self, state: HybridState, servo: Servo, models: ModelSwitch, width: float,
                 segments: tuple[Segment, ...], stuck: Decision,
                 m: Measurement) -> tuple[HybridState, Decision, ControlEvent]:
        """Plan again from the measured state and follow the new plan, where following this one stalled."""
        replanned = plan_from(models.problem_for(width), servo, m, self.replan)
        state = replace(state, replans=state.replans + 1)
        if not replanned.success:
            event = replan_event(Reason.STUCK, replanned, width, len(segments), ("adopted", False))
            return state, replace(stuck, message=(f"{stuck.message}; no plan from here either "
                                                  f"({replanned.status}: {replanned.message})")), event
        assert replanned.result is not None
        plan = Planned.of(replanned.result, servo.model, width)
        event = replan_event(Reason.STUCK, replanned, width, len(plan.segments), ("adopted", True))
        afresh = replace(stuck.state, target_key=(), goal_index=0, goal_iterations=0, roll_attempts=0)
        return (replace(state, replanned=plan), follow_segments(servo, self.hybrid, plan.segments, afresh, m),
                event)

    # -- the goals -------------------------------------------------------------------
    def _decide(self, servo: Servo, segments: tuple[Segment, ...], state: ServoState, m: Measurement) -> Decision:
        distance = servo.at_goal(m)
        if distance is not None:
            return Decision.end(Verdict.REACHED, state, (
                f"measured {distance * 100:.3f} cm from the goal after {state.iteration} iterations "
                f"({state.goal_index} of {len(segments)} segments passed)"
            ))
        state, capped = servo.count(state)
        if capped is not None:
            return capped
        return follow_segments(servo, self.hybrid, segments, state, m)


def _carrying(out: ControlOutput[ServoState], state: HybridState) -> ControlOutput[HybridState]:
    """The servo's answer, with hybrid's state around its next servo state."""
    return ControlOutput(out.command, replace(state, servo=out.state), out.verdict, out.message, out.note)


def _servos(problem: Problem, params: IbvsParams, camera: Camera | None, layout: MarkerLayout | None,
            settings: MotionSettings | None) -> tuple[Servo, ModelSwitch | None]:
    """The believed model's servo, and the model switch of vfopt's servo (None for the paper's)."""
    if params.paper:
        return Servo.for_problem(problem, params, camera, layout, settings), None
    models = ModelSwitch(problem, params, camera=camera, layout=layout, settings=settings)
    return models.servo_for(models.believed_width_m), models


def follow_segments(servo: Servo, hp: HybridParams, segments: tuple[Segment, ...], state: ServoState,
                    m: Measurement) -> Decision:
    """The decision toward the first segment not yet passed (``state.goal_index``), then the goal.

    Shared by hybrid (the offline plan's segments) and replan (the latest plan's).
    """
    while state.goal_index < len(segments):
        segment = segments[state.goal_index]
        decision = (_roll(servo, hp, state, m, segment) if segment.is_roll
                    else _slide(servo, hp, state, m, segment, last=state.goal_index == len(segments) - 1))
        if decision is not None:
            return decision
        state = replace(state, goal_index=state.goal_index + 1, goal_iterations=1, roll_attempts=0)
    # every segment passed: the last approach, or pure IBVS to the goal
    goal = servo.goal
    k_error = (goal.state.quarter_turns - m.quarter_turns) % 4
    if k_error != 0:
        return servo.fix_label(state, m, k_error)
    return servo.finish(state, m) or servo.toward(state, m, goal)


def _slide(servo: Servo, hp: HybridParams, state: ServoState, m: Measurement, segment: Segment,
           last: bool) -> Decision | None:
    """The servo toward a slide segment's end; None when it is passed."""
    p = servo.params
    end = segment.end.state
    if m.quarter_turns != end.quarter_turns % 4:
        k_error = (end.quarter_turns - m.quarter_turns) % 4
        return servo.fix_label(state, m, k_error)
    tolerance = servo.goal.tolerance_m if last else hp.intermediate_tolerance_m
    target = Target(end, segment.mode, tolerance, f"segment {state.goal_index + 1} end", (segment.mode,))
    here = servo.target_pose(target, m.seat, state.jump_bias)
    if here is None or m.estimate is None:
        return None
    error = m.pose.distance_to(here)
    if not last and (error <= tolerance or state.goal_iterations > hp.segment_iterations):
        return None
    if last and state.goal_iterations > hp.segment_iterations:
        return None
    step = servo.slide_to(m, end, segment.mode, goal=last)
    remaining = abs(sliding_d(end, segment.mode) - sliding_d(m.estimate, segment.mode))
    if step is None and segment.mode is not m.seat and remaining > ESCAPE_FOR_M and not p.paper:
        # the segment's pad is out of reach here (re-seating would risk a joint limit):
        # move along the current pad to where it is safe rather than drop the segment
        escape = servo.escape(m)
        if escape is not None:
            return Decision.move(replace(state, prediction=None), escape)
    if step is None or abs(step[1]) < p.min_step_m:
        return None
    if last:
        state = servo.track(state, ("segment", state.goal_index), error)
    return Decision.move(replace(state, prediction=None), step[0])


def _roll(servo: Servo, hp: HybridParams, state: ServoState, m: Measurement, segment: Segment) -> Decision | None:
    """Bring the object to the roll's start, roll, and check; None when the roll is done."""
    p = servo.params
    start, end = segment.start.state, segment.end.state
    if m.quarter_turns == end.quarter_turns % 4:
        return None  # rolled (or the label was already there)
    if m.quarter_turns != start.quarter_turns % 4:
        k_error = (end.quarter_turns - m.quarter_turns) % 4
        return servo.fix_label(state, m, k_error)
    if state.rolled_last:
        state = replace(state, roll_attempts=state.roll_attempts + 1)
        if state.roll_attempts >= p.max_roll_attempts:
            return Decision.end(Verdict.NOT_REACHED, state, f"{state.roll_attempts} rolls did not change the label")
    if servo.roll_ready(m, segment.ccw):
        return Decision.move(replace(state, rolls=state.rolls + 1), servo.roll(m, segment.ccw))
    # the plan may roll at the edge of the feasible region: aim inside it
    staging = servo.roll_start(start, segment.ccw, m)
    if staging is None:
        return Decision.end(Verdict.NOT_REACHED, state, f"no state near the plan's roll {state.goal_index + 1} fits it")
    target = Target(staging, None, p.roll_clearance_m, f"roll {state.goal_index + 1} start", SLIDING_MODES)
    here = servo.target_pose(target, m.seat)
    error = math.inf if here is None else m.pose.distance_to(here)
    state = servo.track(state, ("roll", state.goal_index), error)
    motion = None if state.goal_iterations > hp.roll_approach_iterations else servo.slide_toward(
        m, target, jump_bias=state.jump_bias)
    if motion is not None:
        return Decision.move(state, motion)
    if not p.paper:
        # the plan's roll start is out of reach from here (it was planned on the believed model, and the
        # object is elsewhere): the label error is the servo's, as IBVS fixes it (its staging, routes, escapes)
        return servo.fix_label(state, m, (end.quarter_turns - m.quarter_turns) % 4)
    if state.goal_iterations > hp.roll_approach_iterations:
        return Decision.end(Verdict.STALLED, state, (
            f"the object is still not where the roll fits after {hp.roll_approach_iterations} iterations "
            f"({error * 100:.3f} cm from the {target.label})"
        ))
    return Decision.end(Verdict.STALLED, state, f"no slide moves the object toward the {target.label}")
