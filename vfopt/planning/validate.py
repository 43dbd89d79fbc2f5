"""Independent checks of a plan: what every planner's output must satisfy.

Uses only the contact geometry (:mod:`vfopt.model.contact`), the limits and the action
table, not the planner's own bookkeeping, so it can vet any planner (A*, OMPL,
optimization) the same way.
"""

from __future__ import annotations

import math
from collections.abc import Iterable
from typing import TYPE_CHECKING

from vfopt.lazy import lazy_module
from vfopt.model import Action, FingerState, KinematicModel, Mode
from vfopt.model.contact import pad_gaps_of
from vfopt.model.roll import roll_shift
from vfopt.planning.base import PlanResult, PlanStatus, count_switches

if TYPE_CHECKING:
    import numpy as np
else:
    np = lazy_module("numpy")

if TYPE_CHECKING:
    from vfopt.problem import Problem

CHAIN_TOL_M = 1e-9
ANGLE_TOL_RAD = 1e-9


def plan_violations(result: PlanResult, model: KinematicModel, step_m: float | None = None) -> list[str]:
    """Everything wrong with ``result``'s waypoints; an empty list for a valid plan.

    Checks each waypoint's configuration against the closed chain of its mode (flush on
    the sticking pad, touching the other, penetrating neither), joint limits and finger
    travel; that each slide moves one d by ``step_m`` (when given) in the right
    direction and each roll shifts by the roll's fixed amount from a state where the roll
    fits; and that the metrics agree with the actions.
    """
    residuals = _chain_residuals(result, model)
    # The per-waypoint checks on arrays first: a waypoint they pass adds no message, so only
    # the others (and every roll, whose step is checked one by one) are walked for messages.
    problems = _waypoint_violations(result, model, step_m, residuals, _suspects(result, model, step_m, residuals))
    actions = result.actions
    if result.metrics.actions != len(actions):
        problems.append(f"metrics.actions is {result.metrics.actions}, the plan has {len(actions)}")
    if result.metrics.switches != count_switches(actions):
        problems.append(f"metrics.switches is {result.metrics.switches}, the actions give {count_switches(actions)}")
    return problems


def _waypoint_violations(
    result: PlanResult, model: KinematicModel, step_m: float | None, residuals: list[float], indices: Iterable[int]
) -> list[str]:
    """The messages of waypoints ``indices`` (in that order), each checked on its own."""
    problems: list[str] = []
    hand = model.hand
    for i in indices:
        wp = result.waypoints[i]
        c = wp.configuration
        label = f"waypoint {i} ({wp.action.value if wp.action else 'start'})"
        if not (hand.left_range.min_rad - ANGLE_TOL_RAD <= c.theta_left_rad <= hand.left_range.max_rad + ANGLE_TOL_RAD):
            problems.append(f"{label}: theta_left {math.degrees(c.theta_left_rad):.3f} deg outside its range")
        if not (
            hand.right_range.min_rad - ANGLE_TOL_RAD <= c.theta_right_rad <= hand.right_range.max_rad + ANGLE_TOL_RAD
        ):
            problems.append(f"{label}: theta_right {math.degrees(c.theta_right_rad):.3f} deg outside its range")
        for name, d in (("d_left", c.state.d_left_m), ("d_right", c.state.d_right_m)):
            if not (hand.travel_min_m - 1e-9 <= d <= hand.travel_max_m + 1e-9):
                problems.append(f"{label}: {name} {d * 100:.3f} cm outside finger travel")
        residual = residuals[i]
        if residual > CHAIN_TOL_M:
            problems.append(f"{label}: off its closed chain by {residual:.2e} m")
        if i == 0:
            continue
        prev = result.waypoints[i - 1].configuration.state
        problems += _step_violations(label, wp.action, prev, c.state, model, step_m)
    return problems


def _suspects(result: PlanResult, model: KinematicModel, step_m: float | None, residuals: list[float]) -> list[int]:
    """Indices of the waypoints that may fail a check of :func:`plan_violations` (the same
    comparisons, vectorised; NaN fails them): those off a limit or their chain, every roll,
    and every step that is not a clean slide."""
    waypoints = result.waypoints
    if not waypoints:
        return []
    hand = model.hand
    values = np.array(
        [
            (c.theta_left_rad, c.theta_right_rad, c.state.d_left_m, c.state.d_right_m, c.state.quarter_turns)
            for c in (wp.configuration for wp in waypoints)
        ],
        dtype=float,
    )
    left, right, d = values[:, 0], values[:, 1], values[:, 2:4]
    ok = (
        (hand.left_range.min_rad - ANGLE_TOL_RAD <= left)
        & (left <= hand.left_range.max_rad + ANGLE_TOL_RAD)
        & (hand.right_range.min_rad - ANGLE_TOL_RAD <= right)
        & (right <= hand.right_range.max_rad + ANGLE_TOL_RAD)
        & np.all((hand.travel_min_m - 1e-9 <= d) & (d <= hand.travel_max_m + 1e-9), axis=1)
        & ~(np.asarray(residuals, dtype=float) > CHAIN_TOL_M)
    )
    step = np.diff(values, axis=0)
    table = [_SLIDES.get(wp.action) if wp.action is not None else None for wp in waypoints[1:]]
    known = np.array([t is not None for t in table], dtype=bool)
    moved_left = np.array([t is not None and t[0] for t in table], dtype=bool)
    sign = np.array([t[1] if t is not None else 0.0 for t in table], dtype=float)
    along = np.where(moved_left, step[:, 2], step[:, 3])
    other = np.where(moved_left, step[:, 3], step[:, 2])
    clean = known & (step[:, 4] == 0) & ~(np.abs(other) > 1e-12) & ~(along * sign <= 0)
    if step_m is not None:
        clean &= ~(np.abs(np.abs(along) - step_m) > 1e-9)
    ok[1:] &= clean
    return np.flatnonzero(~ok).tolist()


_SLIDES = {
    Action.LEFT_SLIDE_UP: (True, 1.0),
    Action.LEFT_SLIDE_DOWN: (True, -1.0),
    Action.RIGHT_SLIDE_UP: (False, 1.0),
    Action.RIGHT_SLIDE_DOWN: (False, -1.0),
}
"""The slides: (whether d_L moves, the sign of its motion)."""


def _chain_residuals(result: PlanResult, model: KinematicModel) -> list[float]:
    """Each waypoint's distance from its closed chain (:meth:`PadGaps.residual`), all in one
    vectorised call: flush on the sticking pad and touching the other; the start on either chain."""
    if not result.waypoints:
        return []
    gaps = pad_gaps_of(model.hand, model.obj, [wp.configuration for wp in result.waypoints])
    left, right = gaps.residual("left").tolist(), gaps.residual("right").tolist()
    out = []
    for wp, on_left, on_right in zip(result.waypoints, left, right):
        sticking = _sticking_pad(wp.action, wp.configuration.mode)
        out.append(min(on_left, on_right) if sticking is None else on_left if sticking == "left" else on_right)
    return out


def endpoint_problem(problem: Problem) -> tuple[PlanStatus, str] | None:
    """(invalid_start or invalid_goal, the violated limits) when an endpoint has no sliding
    chain within limits; None when both are fine. Every planner reports it the same way."""
    model = problem.model
    for status, label, state in (
        (PlanStatus.INVALID_START, "start", problem.start),
        (PlanStatus.INVALID_GOAL, "goal", problem.goal),
    ):
        if model.feasible_modes(state):
            continue
        reasons = {mode: model.violations(state, mode) for mode in (Mode.SLIDE_RIGHT, Mode.SLIDE_LEFT)}
        best = min(reasons, key=lambda m: len(reasons[m]))
        return status, f"{label} is infeasible in every sliding mode ({best.value}: {'; '.join(reasons[best])})"
    return None


def _sticking_pad(action: Action | None, mode: Mode) -> str | None:
    if action is None:
        return None
    if action is Action.ROTATE_CCW or mode is Mode.SLIDE_RIGHT:
        return "left"
    return "right"


def _step_violations(
    label: str,
    action: Action | None,
    prev: FingerState,
    state: FingerState,
    model: KinematicModel,
    step_m: float | None,
) -> list[str]:
    if action is None:
        return [f"{label}: a waypoint after the start has no action"]
    dl = state.d_left_m - prev.d_left_m
    dr = state.d_right_m - prev.d_right_m
    if action.is_rotation:
        ccw = action is Action.ROTATE_CCW
        el, er, dk = roll_shift(model.obj, ccw, prev.quarter_turns)
        out = []
        tol = (step_m or 0.0) / 2 + 1e-9
        if abs(dl - el) > tol or abs(dr - er) > tol or (prev.quarter_turns + dk) % 4 != state.quarter_turns:
            out.append(f"{label}: does not shift the state as a roll does")
        if not model.roll_feasible(prev, ccw):
            out.append(f"{label}: the roll does not fit at its start state")
        return out
    if state.quarter_turns != prev.quarter_turns:
        return [f"{label}: a slide changed the orientation"]
    moved_left = action in (Action.LEFT_SLIDE_UP, Action.LEFT_SLIDE_DOWN)
    along, other = (dl, dr) if moved_left else (dr, dl)
    sign = 1.0 if action in (Action.LEFT_SLIDE_UP, Action.RIGHT_SLIDE_UP) else -1.0
    out = []
    if abs(other) > 1e-12:
        out.append(f"{label}: a slide moved the other finger's contact")
    if along * sign <= 0:
        out.append(f"{label}: slides the wrong way")
    if step_m is not None and abs(abs(along) - step_m) > 1e-9:
        out.append(f"{label}: slide of {abs(along) * 100:.4f} cm, expected the step {step_m * 100:.4f} cm")
    return out
