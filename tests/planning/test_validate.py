"""plan_violations: the vectorised pass finds every waypoint the walk of all of them would report."""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np
import pytest

from vfopt.model import Action, FingerState, KinematicModel
from vfopt.planning.base import PlanResult
from vfopt.planning.registry import REGISTRY
from vfopt.planning.validate import _chain_residuals, _waypoint_violations, plan_violations
from vfopt.problem import Problem

FIG4 = Problem(FingerState(0.070, 0.075, 3), FingerState(0.12, 0.12, 0), name="fig4")
MODEL = KinematicModel()


def _walked(plan: PlanResult, step_m: float | None) -> list[str]:
    """Every waypoint checked on its own (what plan_violations reported before its array pass)."""
    residuals = _chain_residuals(plan, MODEL)
    found = _waypoint_violations(plan, MODEL, step_m, residuals, range(len(plan.waypoints)))
    return found + _metric_messages(plan)


def _metric_messages(plan: PlanResult) -> list[str]:
    """The checks of the plan's metrics (not per waypoint, unchanged by the array pass)."""
    everything = plan_violations(plan, MODEL)
    return [m for m in everything if m.startswith("metrics.")]


@pytest.fixture(scope="module")
def plan() -> PlanResult:
    found = REGISTRY.create("wastar-smooth").solve(FIG4)
    assert found.success and any(w.action is not None and w.action.is_rotation for w in found.waypoints)
    return found


def _fault(plan: PlanResult, rng: np.random.Generator) -> PlanResult:
    waypoints = list(plan.waypoints)
    for _ in range(int(rng.integers(1, 4))):
        i = int(rng.integers(0, len(waypoints)))
        wp = waypoints[i]
        c = wp.configuration
        which = int(rng.integers(0, 6))
        if which == 0:
            c = replace(c, theta_left_rad=c.theta_left_rad + float(rng.choice([1e-10, 1e-3, 3.0, math.nan])))
        elif which == 1:
            c = replace(c, theta_right_rad=c.theta_right_rad - float(rng.choice([1e-10, 1e-3, 3.0])))
        elif which == 2:
            c = replace(c, state=replace(c.state, d_left_m=c.state.d_left_m + float(rng.choice([1e-13, 1e-5, 0.5]))))
        elif which == 3:
            c = replace(c, state=replace(c.state, d_right_m=float(rng.choice([-0.1, math.nan, c.state.d_right_m]))))
        elif which == 4:
            c = replace(c, state=replace(c.state, quarter_turns=(c.state.quarter_turns + 1) % 4))
        else:
            wp = replace(wp, action=Action(rng.choice([a.value for a in Action])) if i else None)
        waypoints[i] = replace(wp, configuration=c)
    return replace(plan, waypoints=tuple(waypoints))


def test_a_valid_plan_has_no_violations(plan: PlanResult) -> None:
    assert plan_violations(plan, MODEL, 0.001) == [] == _walked(plan, 0.001)


@pytest.mark.parametrize("step_m", [None, 0.001, 0.002])
def test_the_array_pass_misses_nothing_the_walk_reports(plan: PlanResult, step_m: float | None) -> None:
    rng = np.random.default_rng(11)
    reported = 0
    for _ in range(150):
        faulty = _fault(plan, rng)
        found = plan_violations(faulty, MODEL, step_m)
        assert found == _walked(faulty, step_m)
        reported += bool(found)
    assert reported > 100  # the faults are real: most plans are reported
