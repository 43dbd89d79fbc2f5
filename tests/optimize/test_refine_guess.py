"""The refiner's initial guess at the fastest switch points, and its cache of checked plans."""

from __future__ import annotations

import math
from dataclasses import replace

import pytest

pytest.importorskip("casadi")

from vfopt.errors import ConfigError
from vfopt.model import FingerState
from vfopt.optimize import refine as refine_module
from vfopt.optimize.refine import CasadiRefiner
from vfopt.optimize.segments import Segment, SegmentKind, kinds_of, segments_from_plan
from vfopt.optimize.sequences import fastest_ends, step_times, timed_walk
from vfopt.planning.base import PlanResult
from vfopt.planning.lattice import Lattice
from vfopt.planning.lattice_cache import LatticeCache
from vfopt.planning.registry import REGISTRY
from vfopt.problem import Problem

FIG4 = Problem(FingerState(0.070, 0.075, 3), FingerState(0.12, 0.12, 0), name="fig4")


@pytest.fixture(scope="module")
def plan() -> PlanResult:
    return REGISTRY.create("wastar-smooth").solve(FIG4)


def _slide_time(lattice: Lattice, kind: SegmentKind, k: int, fixed: int, a: int, b: int, speed: float) -> float:
    """The time of one slide from grid index a to b of the moving finger, the other at ``fixed``."""
    edges = step_times(lattice, kind, k, speed)
    line = edges[:, fixed] if kind.moves_left else edges[fixed, :]
    low, high = min(a, b), max(a, b)
    return float(line[low:high].sum())


def test_the_fastest_switch_points_are_those_of_a_brute_force_search(plan: PlanResult) -> None:
    """Fig. 4's sequence has one free switch point (the first slide's end; the goal fixes the
    others): every grid value of it, timed slide by slide, is no faster than the walk's choice."""
    kinds = kinds_of(segments_from_plan(FIG4, plan))
    assert kinds == (SegmentKind.SLIDE_RIGHT, SegmentKind.ROLL_CCW, SegmentKind.SLIDE_RIGHT, SegmentKind.SLIDE_LEFT)
    speed = FIG4.limits.max_finger_speed_rad_s
    lattice = LatticeCache(0.001).get(FIG4.model, FIG4.start)
    start, goal = lattice.nearest_key(FIG4.start), lattice.nearest_key(FIG4.goal)
    assert start is not None and goal is not None and max(start[1], goal[1]) < 1e-12
    node = timed_walk(lattice, start[0], kinds, speed)
    assert node is not None
    ends = fastest_ends(lattice, node, goal[0], speed)
    assert ends is not None and len(ends) == 3
    i_left, i_right, k = lattice.unpack(start[0])
    g_left, g_right, _ = lattice.unpack(goal[0])
    ccw = lattice.roll_steps[True][k]
    best = math.inf
    best_e1 = -1
    for e1 in range(lattice.n_right):
        if not (lattice.slide_ok[kinds[0].mode][k, i_left, min(i_right, e1) : max(i_right, e1) + 1].all()
                and lattice.roll_ok[True][k, i_left, e1]):
            continue
        r_left, r_right, k2 = i_left + ccw[0], e1 + ccw[1], (k + 1) % 4
        runs = (
            lattice.slide_ok[kinds[2].mode][k2, r_left, min(r_right, g_right) : max(r_right, g_right) + 1].all()
            and lattice.slide_ok[kinds[3].mode][k2, min(r_left, g_left) : max(r_left, g_left) + 1, g_right].all()
        )
        if not runs:
            continue
        total = (
            _slide_time(lattice, kinds[0], k, i_left, i_right, e1, speed)
            + _slide_time(lattice, kinds[2], k2, r_left, r_right, g_right, speed)
            + _slide_time(lattice, kinds[3], k2, g_right, r_left, g_left, speed)
        )
        if total < best:
            best, best_e1 = total, e1
    assert node.cost[g_left, g_right] == pytest.approx(best, rel=1e-12)
    assert ends[0] == pytest.approx(lattice.d0_right_m + best_e1 * lattice.step_m, abs=1e-12)
    # The plan's own first switch point (the planner's cost, not time) is elsewhere.
    assert abs(ends[0] - segments_from_plan(FIG4, plan)[0].end.d_right_m) > 0.005


def test_the_timed_guess_needs_fewer_iterations_to_the_same_optimum(plan: PlanResult) -> None:
    timed = CasadiRefiner().refine(FIG4, plan)
    planned = CasadiRefiner(timed_guess=False).refine(FIG4, plan)
    assert timed.success and planned.success
    assert timed.objective == pytest.approx(planned.objective, rel=1e-6)
    assert timed.stats.iterations < planned.stats.iterations / 2


def test_a_plan_object_is_checked_once_and_a_copy_again(plan: PlanResult, monkeypatch: pytest.MonkeyPatch) -> None:
    calls = []
    real = refine_module.segments_from_plan

    def counted(problem: Problem, p: PlanResult) -> tuple[Segment, ...]:
        calls.append(p)
        return real(problem, p)

    monkeypatch.setattr(refine_module, "segments_from_plan", counted)
    refiner = CasadiRefiner()
    first = refiner.refine(FIG4, plan)
    again = refiner.refine(FIG4, plan, warm_start=first)
    assert len(calls) == 1 and again.success
    copy = replace(plan)
    assert refiner.refine(FIG4, copy).success and len(calls) == 2 and calls[-1] is copy
    # Another problem with the same plan object: checked again (and refused: another start).
    elsewhere = replace(FIG4, start=FingerState(0.071, 0.075, 3))
    with pytest.raises(ConfigError, match="start at the problem's start"):
        refiner.refine(elsewhere, plan)
    assert len(calls) == 3


def test_a_bad_plan_is_refused_every_time(plan: PlanResult) -> None:
    waypoints = list(plan.waypoints)
    c = waypoints[5].configuration
    waypoints[5] = replace(waypoints[5], configuration=replace(c, theta_left_rad=c.theta_left_rad + 1e-3))
    bad = replace(plan, waypoints=tuple(waypoints))
    refiner = CasadiRefiner()
    for _ in range(2):
        with pytest.raises(ConfigError, match="waypoint 5"):
            refiner.refine(FIG4, bad)


def test_the_plan_cache_is_bounded(plan: PlanResult) -> None:
    refiner = CasadiRefiner(cache_size=2)
    copies = [replace(plan) for _ in range(4)]
    for p in copies:
        refiner.refine(FIG4, p)
    assert len(refiner._plans) == 2
    assert all(a is b for a, b in zip((e.plan for e in refiner._plans.values()), copies[2:], strict=True))


def test_sqpmethod_then_ipopt_solves_fig4_in_few_iterations(plan: PlanResult) -> None:
    ipopt = CasadiRefiner("ipopt").refine(FIG4, plan)
    both = CasadiRefiner("sqpmethod+ipopt").refine(FIG4, plan)
    assert both.success and both.stats.nlp_solves == 1 and both.message.startswith("sqpmethod: ")
    assert both.stats.iterations < ipopt.stats.iterations
    assert both.objective == pytest.approx(ipopt.objective, rel=1e-6)


def test_ipopt_solves_what_sqpmethod_does_not(plan: PlanResult) -> None:
    refiner = CasadiRefiner("sqpmethod+ipopt")
    refiner._options["max_iter"] = 1  # sqpmethod stops after one iteration, unconverged
    result = refiner.refine(FIG4, plan)
    assert result.success and result.stats.nlp_solves == 2, result.message
    assert result.message.startswith("ipopt: Solve_Succeeded") and "(after sqpmethod: the NLP did not converge" in (
        result.message
    )
    assert refiner.builds_total == 2 and result.stats.iterations > 1
    assert result.objective == pytest.approx(CasadiRefiner().refine(FIG4, plan).objective, rel=1e-6)
