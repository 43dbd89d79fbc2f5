"""A plan as a mode sequence: its segments, switch points and the checks a plan must pass.

A *segment* is a maximal run of one sliding mode, or one 90 deg roll. In a slide-on-right
segment d_L is constant and d_R moves; in slide-on-left d_R is constant and d_L moves; a
roll is fixed by its start state and shifts (d_L, d_R) by :func:`vfopt.model.roll.roll_shift`.
So a plan's mode sequence and its switch points (the segment end states) are all the
refiner needs: the 1 mm steps in between are only the lattice's way of getting there.

Pure numpy: importing this module does not import CasADi.
"""

from __future__ import annotations

import enum
import math
from collections.abc import Sequence
from dataclasses import dataclass

from vfopt.errors import ConfigError
from vfopt.model import Action, FingerState, KinematicModel, Mode
from vfopt.planning.base import PlanResult
from vfopt.planning.validate import plan_violations
from vfopt.problem import Problem

STATE_TOL_M = 1e-9
"""How far a plan's start may be from the problem's start (round-off only)."""


class SegmentKind(enum.Enum):
    """What one segment of a mode sequence does."""

    SLIDE_RIGHT = "slide_right"
    SLIDE_LEFT = "slide_left"
    ROLL_CCW = "rotate_ccw"
    ROLL_CW = "rotate_cw"

    @property
    def is_roll(self) -> bool:
        return self in (SegmentKind.ROLL_CCW, SegmentKind.ROLL_CW)

    @property
    def mode(self) -> Mode:
        """The friction mode in force during the segment."""
        return _KIND_MODE[self]

    @property
    def turns(self) -> int:
        """Quarter turns the segment adds to the orientation label."""
        return {SegmentKind.ROLL_CCW: 1, SegmentKind.ROLL_CW: -1}.get(self, 0)

    @property
    def chain_mode(self) -> Mode:
        """The sliding chain the segment starts from (a CCW roll starts flush on the left pad)."""
        if self is SegmentKind.ROLL_CCW:
            return Mode.SLIDE_RIGHT
        if self is SegmentKind.ROLL_CW:
            return Mode.SLIDE_LEFT
        return self.mode

    @property
    def moves_left(self) -> bool:
        """True for the slide that moves d_L (slide-on-left)."""
        return self is SegmentKind.SLIDE_LEFT

    @classmethod
    def of_action(cls, action: Action) -> SegmentKind:
        if action is Action.ROTATE_CCW:
            return cls.ROLL_CCW
        if action is Action.ROTATE_CW:
            return cls.ROLL_CW
        return cls(action.mode.value)


_KIND_MODE = {
    SegmentKind.SLIDE_RIGHT: Mode.SLIDE_RIGHT,
    SegmentKind.SLIDE_LEFT: Mode.SLIDE_LEFT,
    SegmentKind.ROLL_CCW: Mode.ROTATE,
    SegmentKind.ROLL_CW: Mode.ROTATE,
}


@dataclass(frozen=True, slots=True)
class Segment:
    """One segment of a plan: its kind, where it starts and ends, and the plan's states on it.

    ``states`` are the plan's finger states from ``start`` to ``end`` inclusive (two for a
    roll); an initial guess follows them.
    """

    kind: SegmentKind
    start: FingerState
    end: FingerState
    states: tuple[FingerState, ...]

    @property
    def quarter_turns(self) -> int:
        return self.start.quarter_turns


def segments_from_plan(problem: Problem, plan: PlanResult) -> tuple[Segment, ...]:
    """Split ``plan`` into segments, after checking that it is a plan for ``problem``.

    Raises
    ------
    ConfigError
        If the plan has no waypoints, does not start at the problem's start, or does not
        fit the problem's hand model (a waypoint off its closed chain, outside a limit, a
        step that is not an action): the message names the first thing wrong.
    """
    if not plan.waypoints:
        raise ConfigError(
            f"expected a plan with waypoints, found an empty plan (status {plan.status.value}: {plan.message})"
        )
    first = plan.waypoints[0]
    if first.action is not None:
        raise ConfigError(f"expected the plan's first waypoint to be the start, found action {first.action.value}")
    start = first.configuration.state
    if not same_state(start, problem.start):
        raise ConfigError(
            f"expected the plan to start at the problem's start {describe(problem.start)}, found {describe(start)}"
        )
    problems = plan_violations(plan, problem.model)
    if problems:
        more = f" (and {len(problems) - 1} more)" if len(problems) > 1 else ""
        raise ConfigError(
            "expected a plan consistent with the problem's hand and object model, found: "
            f"{problems[0]}{more}; was the plan made for a different hand geometry?"
        )
    segments: list[Segment] = []
    run: list[FingerState] = [start]
    run_kind: SegmentKind | None = None
    for waypoint in plan.waypoints[1:]:
        assert waypoint.action is not None  # plan_violations checked it
        kind = SegmentKind.of_action(waypoint.action)
        state = waypoint.configuration.state
        if run_kind is not None and (kind is not run_kind or kind.is_roll):
            segments.append(Segment(run_kind, run[0], run[-1], tuple(run)))
            run = [run[-1]]
        run_kind = kind
        run.append(state)
    if run_kind is not None:
        segments.append(Segment(run_kind, run[0], run[-1], tuple(run)))
    return tuple(segments)


def kinds_of(segments: Sequence[Segment]) -> tuple[SegmentKind, ...]:
    return tuple(s.kind for s in segments)


def switch_count(kinds: Sequence[SegmentKind]) -> int:
    """Changes of friction configuration along a mode sequence."""
    frictions = [k.mode.friction for k in kinds]
    return sum(1 for a, b in zip(frictions, frictions[1:]) if a != b)


def end_state(model: KinematicModel, start: FingerState, kinds: Sequence[SegmentKind],
              slide_ends: Sequence[float]) -> FingerState:
    """Where ``kinds`` ends from ``start`` when slide i ends at ``slide_ends[i]``."""
    state = start
    ends = iter(slide_ends)
    for kind in kinds:
        if kind.is_roll:
            state = model.roll_end(state, ccw=kind is SegmentKind.ROLL_CCW)
        elif kind.moves_left:
            state = FingerState(next(ends), state.d_right_m, state.quarter_turns)
        else:
            state = FingerState(state.d_left_m, next(ends), state.quarter_turns)
    return state


def same_state(a: FingerState, b: FingerState, tol: float = STATE_TOL_M) -> bool:
    return (
        a.quarter_turns % 4 == b.quarter_turns % 4
        and abs(a.d_left_m - b.d_left_m) <= tol
        and abs(a.d_right_m - b.d_right_m) <= tol
    )


def describe(state: FingerState) -> str:
    return f"({state.d_left_m * 100:.3f} cm, {state.d_right_m * 100:.3f} cm, {state.alpha_deg:g} deg)"


def state_distance(a: FingerState, b: FingerState) -> float:
    """Max-norm distance in (d_L, d_R), inf when the orientation labels differ."""
    if a.quarter_turns % 4 != b.quarter_turns % 4:
        return math.inf
    return max(abs(a.d_left_m - b.d_left_m), abs(a.d_right_m - b.d_right_m))
