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
  current pad to where it is safe (:func:`~vfopt.control.ibvs.escape_motion`);
- a roll is made where the plan puts it: the servo first brings the object to the roll's
  start (any slide) until the believed model lets the roll start there, then rolls, and
  checks the label afterwards (retrying a roll that did not turn the object);
- the last goal is the problem's goal, reached like pure IBVS (any slide) within the
  servo's tolerance once the last segment's own slide has done what it can.

So the friction switches are the plan's, plus the few the final corrections need.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, replace
from typing import TYPE_CHECKING

from vfopt.control.base import ControlOutput, Feedback, Verdict
from vfopt.control.ibvs import (
    Decision,
    IbvsParams,
    Measurement,
    ServoCore,
    ServoState,
    Target,
    count_iteration,
    escape_motion,
    initial_state,
    make_core,
    orientation_step,
    position_step,
    servo_tick,
    track_progress,
)
from vfopt.control.motion import MotionSettings
from vfopt.control.segments import Segment, plan_segments, trajectory_segments
from vfopt.control.slides import sliding_d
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
    """

    intermediate_tolerance_m: float = 0.002
    segment_iterations: int = 4
    roll_approach_iterations: int = 8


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
class Hybrid:
    """The plan's segments fed to IBVS (build with :meth:`from_plan` or :meth:`from_trajectory`)."""

    core: ServoCore
    segments: tuple[Segment, ...]
    hybrid: HybridParams = field(default_factory=HybridParams)
    name: str = "hybrid"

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
        core = make_core(problem, params or HYBRID_SERVO, camera, layout, settings)
        return cls(core, plan_segments(plan, problem.model), hybrid or HybridParams())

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
        core = make_core(problem, params or HYBRID_SERVO, camera, layout, settings)
        return cls(core, trajectory_segments(trajectory, problem.model), hybrid or HybridParams())

    def start(self, feedback: Feedback) -> ServoState:
        return initial_state(feedback)

    def step(self, state: ServoState, feedback: Feedback) -> ControlOutput[ServoState]:
        return servo_tick(self.core, state, feedback, self._decide)

    # -- the goals -------------------------------------------------------------------
    def _decide(self, state: ServoState, m: Measurement) -> Decision:
        core = self.core
        goal = core.goal_target
        final = core.final_pose(goal, m.seat)
        if (goal.state.quarter_turns == m.quarter_turns and final is not None
                and m.pose.distance_to(final) <= goal.tolerance_m):
            distance = m.pose.distance_to(final) * 100
            return Verdict.REACHED, None, state, (
                f"measured {distance:.3f} cm from the goal after {state.iteration} iterations "
                f"({state.goal_index} of {len(self.segments)} segments passed)"
            )
        state, capped = count_iteration(state, core.params)
        if capped is not None:
            return capped
        while state.goal_index < len(self.segments):
            segment = self.segments[state.goal_index]
            decision = (self._roll(state, m, segment) if segment.is_roll
                        else self._slide(state, m, segment, last=state.goal_index == len(self.segments) - 1))
            if decision is not None:
                return decision
            state = replace(state, goal_index=state.goal_index + 1, goal_iterations=1, roll_attempts=0)
        # every segment passed: pure IBVS to the goal
        k_error = (goal.state.quarter_turns - m.quarter_turns) % 4
        if k_error != 0:
            return orientation_step(core, state, m, k_error)
        return position_step(core, state, m, goal)

    def _slide(self, state: ServoState, m: Measurement, segment: Segment, last: bool) -> Decision | None:
        """The servo toward a slide segment's end; None when it is passed."""
        core, hp = self.core, self.hybrid
        end = segment.end.state
        if m.quarter_turns != end.quarter_turns % 4:
            k_error = (end.quarter_turns - m.quarter_turns) % 4
            return orientation_step(core, state, m, k_error)
        tolerance = core.tolerance_m if last else hp.intermediate_tolerance_m
        target = Target(end, segment.mode, tolerance, f"segment {state.goal_index + 1} end", (segment.mode,))
        here = core.target_pose(target, m.seat, state.jump_bias)
        if here is None or m.estimate is None:
            return None
        error = m.pose.distance_to(here)
        if not last and (error <= tolerance or state.goal_iterations > hp.segment_iterations):
            return None
        if last and state.goal_iterations > hp.segment_iterations:
            return None
        step = core.slide_to(m, end, segment.mode, goal=last)
        remaining = abs(sliding_d(end, segment.mode) - sliding_d(m.estimate, segment.mode))
        if step is None and segment.mode is not m.seat and remaining > ESCAPE_FOR_M:
            # the segment's pad is out of reach here (re-seating would risk a joint limit):
            # move along the current pad to where it is safe rather than drop the segment
            escape = escape_motion(core, m)
            if escape is not None:
                return None, escape, replace(state, prediction=None), ""
        if step is None or abs(step[1]) < core.params.min_step_m:
            return None
        if last:
            state = track_progress(state, ("segment", state.goal_index), error, core.params)
        return None, step[0], replace(state, prediction=None), ""

    def _roll(self, state: ServoState, m: Measurement, segment: Segment) -> Decision | None:
        """Bring the object to the roll's start, roll, and check; None when the roll is done."""
        core, hp = self.core, self.hybrid
        start, end = segment.start.state, segment.end.state
        if m.quarter_turns == end.quarter_turns % 4:
            return None  # rolled (or the label was already there)
        if m.quarter_turns != start.quarter_turns % 4:
            k_error = (end.quarter_turns - m.quarter_turns) % 4
            return orientation_step(core, state, m, k_error)
        if state.last_action.startswith("rotate"):
            state = replace(state, roll_attempts=state.roll_attempts + 1)
            if state.roll_attempts >= core.params.max_roll_attempts:
                return Verdict.NOT_REACHED, None, state, f"{state.roll_attempts} rolls did not change the label"
        if core.roll_ready(m, segment.ccw):
            return None, core.roll_motion(m, segment.ccw), replace(state, rolls=state.rolls + 1), ""
        # the plan may roll at the edge of the feasible region: aim inside it
        staging = core.robust_roll_start(start, segment.ccw)
        if staging is None:
            return Verdict.NOT_REACHED, None, state, f"no state near the plan's roll {state.goal_index + 1} fits it"
        target = Target(staging, None, core.params.roll_clearance_m, f"roll {state.goal_index + 1} start",
                        SLIDING_MODES)
        here = core.target_pose(target, m.seat)
        error = math.inf if here is None else m.pose.distance_to(here)
        state = track_progress(state, ("roll", state.goal_index), error, core.params)
        if state.goal_iterations > hp.roll_approach_iterations:
            return Verdict.STALLED, None, state, (
                f"the object is still not where the roll fits after {hp.roll_approach_iterations} iterations "
                f"({error * 100:.3f} cm from the {target.label})"
            )
        choice = core.slide_toward(m, target, jump_bias=state.jump_bias)
        if choice is None:
            return Verdict.STALLED, None, state, f"no slide moves the object toward the {target.label}"
        return None, core.slide_motion(choice), state, ""

