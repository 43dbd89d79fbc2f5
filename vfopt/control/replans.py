"""One plan made again from the measured state, and the sample event that records it.

Replan (:mod:`vfopt.control.replan`) plans again whenever what it planned no longer holds;
hybrid (:mod:`vfopt.control.hybrid`) only where following its plan stalled. Both plan the
same way, here: from the finger state the frame gives on the object's chain (clamped to
the travel), with the planner of :class:`ReplanParams`, on the model of the object size
the servo has taken (:mod:`vfopt.control.adapt`); and each replan is one
:class:`~vfopt.control.base.ControlEvent` with its reason, the planner's status and its
planning time.
"""

from __future__ import annotations

import enum
import math
import time
from dataclasses import dataclass
from typing import TYPE_CHECKING

from vfopt.control.base import ControlEvent, EventKind
from vfopt.control.segments import plan_segments
from vfopt.control.slides import clamp_to_travel
from vfopt.errors import ConfigError
from vfopt.frozen import replace
from vfopt.planning.base import Budget, PlanResult

if TYPE_CHECKING:
    from vfopt.control.segments import Segment
    from vfopt.control.servo import Servo
    from vfopt.control.servo_state import Measurement
    from vfopt.model import KinematicModel
    from vfopt.problem import Problem


class Reason(enum.Enum):
    """Why the controller planned again."""

    MODEL = "model"  # the object's size estimate moved the model
    SEGMENT = "segment"  # a segment was passed
    TUBE = "tube"  # the measured state left the plan's tube (or showed another label)
    STUCK = "stuck"  # following the plan stalled (a roll start out of reach, no progress)


@dataclass(frozen=True, slots=True)
class ReplanParams:
    """How and when the controller plans again.

    Parameters
    ----------
    solver, solver_params
        The planner (a registered name) and its parameters: A*, optimal on the lattice
        (as fast as the paper's weighted A* here, about 1 ms, and its plans from the
        measured state are shorter: a weighted A* plan that slides back past a roll it
        could make from where the object is sent replan back and forth), the start
        snapped to the lattice (so that every replan on one model shares one lattice).
        Hybrid's stall replans keep the paper's planner (:data:`PAPER_REPLAN`).
    max_expansions
        Node expansions a replan may take (a budget in work, so runs are reproducible).
    tube_m
        A replan when the measured finger state is further than this from the segment
        under way (|dd_L| + |dd_R| to the segment's line in finger space).
    max_failures
        Failed replans in a row that end the run (stalled).
    travel_margin_m
        The plans keep the contacts this far inside the finger travel, except where the goal
        lies closer to its end (:func:`inside_travel`): at the end of the travel a re-seat's
        spread (about 2 mm under ``--faults hardware``) or a slide's creep takes the sticking
        contact beyond it, and a roll planned there may not fit the true object. 0: the whole
        travel.
    adapt_std_m
        The model takes the estimated object size once its standard deviation is below this,
        and moves again when the estimate is two standard deviations (and at least one
        ``width_step_m``) from the model's width ...
    width_step_m
        ... rounded to this (each width is one lattice; the cache keeps the recent ones).

    Hybrid uses only the planner's settings (``solver``, ``solver_params``, ``max_expansions``).
    """

    solver: str = "astar"
    solver_params: tuple[tuple[str, object], ...] = (("snap_start", True),)
    max_expansions: int = 20000
    tube_m: float = 0.004
    max_failures: int = 3
    travel_margin_m: float = 0.005
    adapt_std_m: float = 0.0008
    width_step_m: float = 0.0002

    def __post_init__(self) -> None:
        for name in ("tube_m", "adapt_std_m", "width_step_m"):
            value = getattr(self, name)
            if not (math.isfinite(value) and value > 0):
                raise ConfigError(f"expected a number > 0, found {value!r}", key=f"replan.{name}")
        if not (math.isfinite(self.travel_margin_m) and self.travel_margin_m >= 0):
            raise ConfigError(f"expected a number >= 0, found {self.travel_margin_m!r}", key="replan.travel_margin_m")
        for name in ("max_expansions", "max_failures"):
            if getattr(self, name) < 1:
                raise ConfigError(f"expected an integer >= 1, found {getattr(self, name)!r}", key=f"replan.{name}")


PAPER_REPLAN = ReplanParams(solver="wastar-smooth",
                            solver_params=(("epsilon", 2.0), ("beta", 0.1), ("snap_start", True)),
                            travel_margin_m=0.0)
"""Replans with the paper's planner (weighted A*, epsilon 2, the smoothness term beta 0.1): hybrid's,
whose offline plan is the paper's too. Its stall replans with A* instead reached 80 of 90 runs
against 83 (sets F, E1, H, hardware faults, session 8)."""


@dataclass(frozen=True, slots=True)
class Planned:
    """The plan in force: its segments, the object width it was made for, and how it came."""

    segments: tuple[Segment, ...]
    width_m: float
    path_length_m: float = math.nan
    switches: int = 0

    @classmethod
    def of(cls, plan: PlanResult, model: KinematicModel, width_m: float) -> Planned:
        """``plan`` (made on ``model``, the object ``width_m`` wide) as the plan in force."""
        return cls(plan_segments(plan, model), width_m, plan.metrics.path_length_m, plan.metrics.switches)


@dataclass(frozen=True, slots=True)
class Replanned:
    """What one replan gave: the plan (None if none was made), the planner's status and message, its time."""

    result: PlanResult | None
    status: str
    message: str
    planning_time_s: float

    @property
    def success(self) -> bool:
        return self.result is not None and self.result.success and len(self.result.waypoints) > 0


def plan_from(problem: Problem, servo: Servo, m: Measurement, params: ReplanParams) -> Replanned:
    """A plan of ``problem`` (the servo's model's) from the finger state measured in ``m``.

    The start is ``m``'s finger state on the object's chain, clamped to the travel, with the
    frame's label; without one (the marker gives no state on the chain) no plan is made.
    """
    import vfopt

    started = time.perf_counter()
    if m.estimate is None:
        return Replanned(None, "invalid_start", "the marker gives no finger state on the object's chain",
                         time.perf_counter() - started)
    budget = Budget(time_s=None, max_expansions=params.max_expansions)
    result = None
    for margin in dict.fromkeys((params.travel_margin_m, 0.0)):  # inside the margin if it can, else anywhere
        planning = inside_travel(problem, margin)
        start = replace(clamp_to_travel(planning.model.hand, m.estimate)[0], quarter_turns=m.quarter_turns)
        result = vfopt.plan(replace(planning, start=start, true_model=planning.model), params.solver, budget,
                            **dict(params.solver_params))
        if result.success:
            break
    assert result is not None
    return Replanned(result, result.status.value, result.message, time.perf_counter() - started)


def inside_travel(problem: Problem, margin_m: float) -> Problem:
    """``problem`` on a hand whose travel is ``margin_m`` shorter at each end, or less where the goal is nearer it.

    The goal keeps both contacts inside: an end moves in by ``min(margin_m, gap)``, with gap
    the goal's nearer contact's distance from that end.
    """
    if margin_m == 0.0:
        return problem
    hand, goal = problem.model.hand, problem.goal
    low = hand.travel_min_m + max(0.0, min(margin_m, min(goal.d_left_m, goal.d_right_m) - hand.travel_min_m))
    high = hand.travel_max_m - max(0.0, min(margin_m, hand.travel_max_m - max(goal.d_left_m, goal.d_right_m)))
    if high - low < 2.0 * margin_m:  # (a travel hardly longer than the margins: leave it as it is)
        return problem
    model = replace(problem.model, hand=replace(hand, travel_min_m=low, travel_max_m=high))
    return replace(problem, model=model)


def replan_event(reason: Reason, replanned: Replanned, width_m: float, segments: int,
                 *extra: tuple[str, float | int | str | None]) -> ControlEvent:
    """The sample event of one replan: why, the planner's status, its time, the model's width, the plan's size."""
    result = replanned.result if replanned.result is not None and replanned.result.success else None
    return ControlEvent(EventKind.REPLAN, f"{reason.value}: {replanned.status}", (
        ("reason", reason.value),
        ("status", replanned.status),
        ("planning_time_s", replanned.planning_time_s),
        ("object_width_m", width_m),
        ("segments", segments),
        ("path_length_m", None if result is None else result.metrics.path_length_m),
        ("switches", None if result is None else result.metrics.switches),
        *extra,
    ))
