"""Replanning: the planner in the loop, on a model adapted online (the paper's future work, section VII).

Hybrid (:mod:`vfopt.control.hybrid`) follows the offline plan's segments with the visual
servo; its plan was made once, on the believed model, before the hand moved. ``replan``
plans again, from the measured state, with the fast lattice planner (through the same
:func:`vfopt.plan` a user calls: its lattices are cached per model and grid for the whole
process, so a replan costs milliseconds), whenever what it planned no longer holds:

- after each segment (the next one starts from where the object really went), but for one
  before a roll (the servo stages the roll where it fits; a plan from the roll's doorstep,
  where the planner's roll may no longer fit after a millimetre of slip, can roll elsewhere
  entirely); while the measured state is still in the tube of the rest of the plan in
  force, the new plan replaces it only if it needs no more friction switches from the
  object's chain (:func:`switches_from`): a replan does not add switches unless it has to;
- when the measured state leaves a tube around the plan's prediction (the segment under
  way, in finger space: :attr:`ReplanParams.tube_m`), or shows another label;
- when the model changes: the object's size is estimated online from where the camera,
  the encoders and the closed chain disagree (:mod:`vfopt.control.estimate`), and once
  the estimate is sure enough (:attr:`ReplanParams.adapt_std_m`) the servo, its
  measurements and the planner use the object as estimated (widths rounded to
  :attr:`ReplanParams.width_step_m`, each one lattice).

A plan starts from where the object is seen: on a pose predicted from the encoders (the
marker hidden) the plan in force goes on, and a re-seat or a roll the servo holds back
until the marker is seen again leaves the model and the plan as they were, so the same
replan is not made, dropped and made again on every hidden frame.

Between replans it follows the current plan's segments exactly as hybrid does
(:func:`vfopt.control.hybrid.follow_segments`). Every replan is a sample event (its
reason, the planner's status, its planning time, the model's width); every decided
sample carries the size estimate and its uncertainty. A replan that fails (no plan from
here) leaves the current plan in force; :attr:`ReplanParams.max_failures` failures in a
row end the run as stalled, with the last planner status in the message.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import TYPE_CHECKING

from vfopt.control.adapt import AdaptParams, ModelSwitch
from vfopt.control.base import ControlEvent, ControlOutput, Feedback, StepNote, Verdict
from vfopt.control.hybrid import HYBRID_SERVO, HybridParams, follow_segments
from vfopt.control.motion import MotionProgress, MotionSettings, Origin
from vfopt.control.replans import Planned, Reason, ReplanParams, plan_from, replan_event
from vfopt.control.segments import Segment
from vfopt.control.servo import Fresh, Servo
from vfopt.control.servo_params import IbvsParams
from vfopt.control.servo_state import Decision, Measurement, ServoState
from vfopt.frozen import replace
from vfopt.model import FingerState, Mode
from vfopt.planning.base import PlanResult

__all__ = ["REPLAN_SERVO", "Planned", "Reason", "Replan", "ReplanParams", "ReplanState", "switches_from"]

if TYPE_CHECKING:
    from vfopt.problem import Problem
    from vfopt.vision.camera import Camera
    from vfopt.vision.markers import MarkerLayout


REPLAN_SERVO = replace(HYBRID_SERVO, roll_clearance_m=0.0005)
"""Replan's servo: hybrid's, but a roll may start with 0.5 mm of clearance, not 1.5 mm. The margin is
for a model that may be wrong; replan's is the adapted one, and a roll the planner put where the
servo's larger margin refuses it sent the servo to another staging state, off the plan, and the next
plan back to the same roll."""


@dataclass(frozen=True, slots=True)
class ReplanState:
    """The servo's state (with the size estimate), the plan in force, the model's width, the replanning record."""

    servo: ServoState
    plan: Planned
    failures: int = 0
    last_status: str = ""
    replans: int = 0
    stuck: int = 0  # replans in a row because following the plan stalled
    pending: tuple[ControlEvent, ...] = ()  # events of the start, for the first decided sample

    @property
    def progress(self) -> MotionProgress | None:
        """The motion under way (the servo's)."""
        return self.servo.progress

    @property
    def iteration(self) -> int:
        """The servo's iterations (fresh measurements decided on) so far, as IBVS's state has them."""
        return self.servo.iteration


@dataclass(frozen=True, slots=True)
class Replan:
    """The planner in the loop (build with :meth:`from_plan`)."""

    problem: Problem
    initial: PlanResult
    params: IbvsParams = field(default_factory=lambda: REPLAN_SERVO)
    replan: ReplanParams = field(default_factory=ReplanParams)
    hybrid: HybridParams = field(default_factory=HybridParams)
    camera: Camera | None = None
    layout: MarkerLayout | None = None
    settings: MotionSettings | None = None
    name: str = "replan"
    _models: dict[int, ModelSwitch] = field(default_factory=dict, init=False, repr=False, compare=False)

    @classmethod
    def from_plan(
        cls,
        plan: PlanResult,
        problem: Problem,
        params: IbvsParams | None = None,
        replan: ReplanParams | None = None,
        hybrid: HybridParams | None = None,
        camera: Camera | None = None,
        layout: MarkerLayout | None = None,
        settings: MotionSettings | None = None,
    ) -> Replan:
        """Start from the offline ``plan`` (made on ``problem.model``) and plan again as the run goes."""
        return cls(problem, plan, params or REPLAN_SERVO, replan or ReplanParams(), hybrid or HybridParams(),
                   camera, layout, settings)

    @property
    def models(self) -> ModelSwitch:
        """The servo per estimated object width (:mod:`vfopt.control.adapt`)."""
        found = self._models.get(0)
        if found is None:
            adapt = AdaptParams(self.replan.adapt_std_m, self.replan.width_step_m)
            found = ModelSwitch(self.problem, self.params, adapt, self.camera, self.layout, self.settings)
            self._models[0] = found
        return found

    # -- the controller --------------------------------------------------------------
    def start(self, feedback: Feedback) -> ReplanState:
        """The offline plan in force; with the marker in the first frame, already the model it shows and a plan on it.

        Adapting here, before the loop's first period, keeps the costly first build of a
        model (its lattice, its roll-staging grids) out of the 30 frames/s loop.
        """
        believed = self.problem.model.obj
        servo = self.models.servo_for(believed.width_m)
        plan = Planned.of(self.initial, self.problem.model, believed.width_m)
        state = ReplanState(servo.start(feedback), plan)
        marker, obs = feedback.marker, feedback.observation
        if marker is None:
            return state
        seat = servo.core.infer_seat(marker, obs)
        m = servo.core.measure(marker, obs, seat)
        first = Fresh(replace(state.servo, seat=seat, size=servo.learn_size(None, m)), m, obs, marker)
        state, _, _, events = self._update(replace(state, servo=first.state), first)
        return replace(state, pending=events)

    def step(self, state: ReplanState, feedback: Feedback) -> ControlOutput[ReplanState]:
        servo = self.models.servo_for(self.models.width_of(state.servo))
        polled = servo.poll(state.servo, feedback)
        if isinstance(polled, ControlOutput):
            return ControlOutput(polled.command, replace(state, servo=polled.state), polled.verdict, polled.message)
        early, state = state.pending, replace(state, pending=())
        state, servo, m, events = self._update(replace(state, servo=polled.state), polled)
        updated = state
        events = early + events
        decision, state, more = self._decide(state, servo, m)
        out = servo.act(decision, replace(polled, state=updated.servo, measurement=m))
        if out.verdict is Verdict.CONTINUE and out.state.progress is None:
            # the servo began no motion (a re-seat or a roll decided on a predicted pose waits for the marker):
            # the decision is dropped, and with it what it changed; the model and its plan stay as updated
            state = updated
        estimate = state.servo.size
        predicted = None if out.note is None else out.note.object_predicted
        note = StepNote(events + more, predicted, None if estimate is None else estimate.width_m,
                        None if estimate is None else estimate.width_std_m)
        return ControlOutput(out.command, replace(state, servo=out.state), out.verdict, out.message, note)

    def _update(self, state: ReplanState, fresh: Fresh) -> tuple[ReplanState, Servo, Measurement,
                                                                tuple[ControlEvent, ...]]:
        """The model the size estimate allows, the frame measured through it, and a replan if it moved."""
        servo, fresh, moved = self.models.follow(fresh)
        state = replace(state, servo=fresh.state)
        m = fresh.measurement
        if not moved:
            return state, servo, m, ()
        state, event = self._plan(state, servo, m, Reason.MODEL)
        return state, servo, m, (event,)

    def _decide(self, state: ReplanState, servo: Servo,
                m: Measurement) -> tuple[Decision, ReplanState, tuple[ControlEvent, ...]]:
        ss = state.servo
        distance = servo.at_goal(m)
        if distance is not None:
            why = (f"measured {distance * 100:.3f} cm from the goal after {ss.iteration} iterations "
                   f"and {state.replans} replans")
            return Decision.end(Verdict.REACHED, ss, why), state, ()
        ss, capped = servo.count(ss)
        if capped is not None:
            return capped, state, ()
        state = replace(state, servo=ss)
        events: tuple[ControlEvent, ...] = ()
        finish = servo.finish(ss, m)  # near the goal: the last approach, no more plans
        if finish is not None:
            return finish, replace(state, servo=finish.state), events
        # a plan starts from where the object is seen: on a predicted pose (the marker hidden) the plan in force
        # goes on (only a stall plans again from there)
        seen = not m.predicted
        if seen and not self._failed(state) and self._off_plan(state, m):  # (a model replan may have failed already)
            state, event = self._plan(state, servo, m, Reason.TUBE)
            events += (event,)
        if self._failed(state):
            return self._stalled(state), state, events
        decision = follow_segments(servo, self.hybrid, state.plan.segments, state.servo, m)
        passed = decision.state.goal_index > state.servo.goal_index
        if passed and decision.state.goal_index < len(state.plan.segments):
            # at a roll's doorstep the servo stages the roll itself: a plan from here may roll elsewhere
            passed = not state.plan.segments[decision.state.goal_index].is_roll
        if decision.verdict is None and passed and seen:
            # a segment was passed: plan the rest from here, and follow the new plan if it is no worse
            ahead = replace(state, servo=decision.state)
            keep = None if self._off_plan(ahead, m) else state.plan.segments[decision.state.goal_index:]
            before = replace(state, servo=replace(decision.state, goal_index=state.servo.goal_index))
            state, event = self._plan(before, servo, m, Reason.SEGMENT, keep)
            events += (event,)
            if self._failed(state):
                return self._stalled(state), state, events
            if dict(event.values)["adopted"]:
                decision = follow_segments(servo, self.hybrid, state.plan.segments, state.servo, m)
        if decision.verdict in (Verdict.STALLED, Verdict.NOT_REACHED) and state.stuck < self.replan.max_failures:
            # the plan leads nowhere from here (a roll start out of reach, a stall): plan again, a fresh window
            fresh = replace(state, stuck=state.stuck + 1, servo=replace(decision.state, target_key=()))
            state, event = self._plan(fresh, servo, m, Reason.STUCK)
            events += (event,)
            if self._failed(state):
                return self._stalled(state), state, events
            decision = follow_segments(servo, self.hybrid, state.plan.segments, state.servo, m)
        elif decision.verdict is None:
            state = replace(state, stuck=0)
        return decision, replace(state, servo=decision.state), events

    def _failed(self, state: ReplanState) -> bool:
        """Whether the replans failed :attr:`ReplanParams.max_failures` times in a row (checked after every replan)."""
        return state.failures >= self.replan.max_failures

    def _stalled(self, state: ReplanState) -> Decision:
        return Decision.end(Verdict.STALLED, state.servo, (
            f"{state.failures} replans in a row found no plan from the measured state; "
            f"last planner status: {state.last_status}"))

    def _off_plan(self, state: ReplanState, m: Measurement) -> bool:
        """Whether the measured state left the tube around the segment under way (or has another label)."""
        segments = state.plan.segments
        index = state.servo.goal_index
        if m.estimate is None or index >= len(segments):
            return False
        last = state.servo.last_motion
        if last is not None and last.origin is not Origin.LAW:
            return False  # an escape or a route leaves the plan's path on purpose, to follow it from where it leads
        segment = segments[index]
        start, end = segment.start.state, segment.end.state
        if segment.is_roll:
            return m.quarter_turns not in (start.quarter_turns % 4, end.quarter_turns % 4)
        if m.quarter_turns != end.quarter_turns % 4:
            return True
        return _distance_to_segment(m.estimate, start, end) > self.replan.tube_m

    def _plan(self, state: ReplanState, servo: Servo, m: Measurement,
              reason: Reason, keep: tuple[Segment, ...] | None = None) -> tuple[ReplanState, ControlEvent]:
        """Plan from the measured state on the servo's model: the new plan in force, or a failure counted.

        ``keep``: the rest of the plan in force, where it still holds (after a segment, the
        measured state in the tube of the next one). The new plan then replaces it only if it
        needs no more friction switches from the measured seat (:func:`switches_from`): a
        replan does not add switches unless the plan in force no longer holds. Either way
        the replan is a sample event (``adopted`` says whether the new plan is in force).
        """
        width = self.models.width_of(state.servo)
        replanned = plan_from(self.models.problem_for(width), servo, m, self.replan)
        adopted = False
        kept = None if keep is None else switches_from(m.seat, keep)
        needs = None
        if replanned.success:
            assert replanned.result is not None
            plan = Planned.of(replanned.result, servo.model, width)
            needs = switches_from(m.seat, plan.segments)
            adopted = kept is None or needs <= kept
            if adopted:
                state = replace(state, plan=plan, servo=replace(state.servo, goal_index=0, goal_iterations=0,
                                                                roll_attempts=0))
            failures = 0
        else:
            failures = state.failures + 1
        state = replace(state, failures=failures, last_status=f"{replanned.status}: {replanned.message}",
                        replans=state.replans + 1)
        event = replan_event(reason, replanned, width, len(state.plan.segments),
                             ("switches_from_seat", needs),  # the new plan's, from the measured seat
                             ("kept_switches", kept),  # the rest of the plan in force's (None: it no longer held)
                             ("adopted", adopted))
        return state, event


def switches_from(seat: Mode, segments: tuple[Segment, ...]) -> int:
    """The friction switches following ``segments`` takes with the object on ``seat``'s chain now.

    One per change of the chain a segment runs on (a roll runs on its own: it counts as a
    change, and the slide after it as another), the first segment's against ``seat``.
    """
    count, chain = 0, seat
    for segment in segments:
        runs_on = Mode.ROTATE if segment.is_roll else segment.mode
        count += runs_on is not chain
        chain = runs_on
    return count


def _distance_to_segment(state: FingerState, start: FingerState, end: FingerState) -> float:
    """|dd_L| + |dd_R| from ``state`` to the nearest point of the straight segment ``start``-``end`` (finger space)."""
    ax, ay = start.d_left_m, start.d_right_m
    bx, by = end.d_left_m, end.d_right_m
    px, py = state.d_left_m, state.d_right_m
    dx, dy = bx - ax, by - ay
    length = dx * dx + dy * dy
    t = 0.0 if length == 0.0 else min(max(((px - ax) * dx + (py - ay) * dy) / length, 0.0), 1.0)
    return abs(px - (ax + t * dx)) + abs(py - (ay + t * dy))
