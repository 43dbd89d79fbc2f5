"""The CasADi refiner: residuals, limits, goal accuracy, not worse than the plan, reuse, fallback, bad input."""

from __future__ import annotations

import math
import re
from dataclasses import replace

import numpy as np
import pytest

pytest.importorskip("casadi")

from vfopt.errors import ConfigError
from vfopt.model import AngleRange, FingerState, HandGeometry, KinematicModel, Mode
from vfopt.model import kinematics as kin
from vfopt.model.contact import pad_gaps
from vfopt.optimize.checks import trajectory_violations
from vfopt.optimize.objective import Objective, ObjectiveKind
from vfopt.optimize.refine import CasadiRefiner, Refiner, RefineStatus, SequenceGuess
from vfopt.optimize.segments import SegmentKind
from vfopt.optimize.timing import time_parametrize
from vfopt.planning.base import PlanResult, PlanStatus
from vfopt.planning.registry import REGISTRY
from vfopt.problem import Problem, load_problems

FIG4 = Problem(FingerState(0.070, 0.075, 3), FingerState(0.12, 0.12, 0), name="fig4")


@pytest.fixture(scope="module")
def plan() -> PlanResult:
    return REGISTRY.create("wastar-smooth").solve(FIG4)


@pytest.fixture(scope="module")
def refiner() -> CasadiRefiner:
    return CasadiRefiner()


@pytest.fixture(scope="module")
def refined(refiner: CasadiRefiner, plan: PlanResult):  # type: ignore[no-untyped-def]
    return refiner.refine(FIG4, plan)


def test_fig4_reaches_the_goal_on_its_chains_within_limits(refined) -> None:  # type: ignore[no-untyped-def]
    assert isinstance(CasadiRefiner(), Refiner)
    assert refined.status is RefineStatus.SOLVED, refined.message
    samples = refined.trajectory.samples
    model = FIG4.model
    goal = model.configuration(FIG4.goal, Mode.SLIDE_LEFT).object
    assert samples[-1].object.distance_to(goal) <= 1e-4  # within 0.1 mm (in fact ~1e-12)
    assert refined.metrics.goal_error_m < 1e-9 and refined.metrics.goal_reached
    assert samples[0].state == FIG4.start
    # Every knot on its mode's closed chain, checked here independently of the refiner's own checks.
    for s in samples:
        g = pad_gaps(model.hand, model.obj, s.theta_left_rad, s.theta_right_rad, s.object.x_m, s.object.y_m,
                     s.object.yaw_rad)
        if s.mode is Mode.SLIDE_RIGHT:
            assert float(g.residual("left")) <= 1e-6
        elif s.mode is Mode.SLIDE_LEFT:
            assert float(g.residual("right")) <= 1e-6
        else:  # a roll: one corner on each pad, none inside
            assert abs(g.left.min()) <= 1e-6 and abs(g.right.min()) <= 1e-6
            assert min(g.left.min(), g.right.min()) >= -1e-6
        assert model.hand.left_range.min_rad <= s.theta_left_rad <= model.hand.left_range.max_rad
        assert model.hand.right_range.min_rad <= s.theta_right_rad <= model.hand.right_range.max_rad
        assert model.hand.travel_min_m <= min(s.state.d_left_m, s.state.d_right_m)
        assert max(s.state.d_left_m, s.state.d_right_m) <= model.hand.travel_max_m
    speed = FIG4.limits.max_finger_speed_rad_s
    for a, b in zip(samples, samples[1:]):
        move = max(abs(b.theta_left_rad - a.theta_left_rad), abs(b.theta_right_rad - a.theta_right_rad))
        assert move <= speed * (b.t_s - a.t_s) * (1 + 1e-6) + 1e-12
    assert trajectory_violations(refined.trajectory, FIG4) == []
    assert refined.metrics.max_violation_m <= 1e-6


def test_fig4_is_not_worse_than_the_time_parametrised_plan(refined, plan) -> None:  # type: ignore[no-untyped-def]
    baseline = refined.baseline
    assert baseline is not None
    lattice = time_parametrize(FIG4, plan)
    assert baseline.duration_s == pytest.approx(lattice.duration_s)
    assert refined.metrics.duration_s <= baseline.duration_s
    assert refined.metrics.path_length_m <= baseline.path_length_m
    assert refined.metrics.switches <= baseline.switches == plan.metrics.switches == 3
    # Measured: 7.96 s against 8.15 s, 24.73 cm against 25.21 cm (the roll moves to d_R ~ 10 cm).
    assert refined.metrics.duration_s < baseline.duration_s - 0.1
    assert refined.sequence == (
        SegmentKind.SLIDE_RIGHT, SegmentKind.ROLL_CCW, SegmentKind.SLIDE_RIGHT, SegmentKind.SLIDE_LEFT
    )


def test_the_second_solve_reuses_the_built_nlp_and_warm_starts(refiner, plan, refined) -> None:  # type: ignore[no-untyped-def]
    builds = refiner.builds
    again = refiner.refine(FIG4, plan)
    assert refiner.builds == builds  # not rebuilt
    assert again.stats.reused and again.stats.build_time_s == 0.0
    assert again.objective == pytest.approx(refined.objective, rel=1e-9)
    nearby = replace(FIG4, goal=FingerState(0.1205, 0.1195, 0))
    nearby_plan = REGISTRY.create("wastar-smooth").solve(nearby)
    cold = refiner.refine(nearby, nearby_plan)
    warm = refiner.refine(nearby, nearby_plan, warm_start=refined)
    assert refiner.builds == builds
    assert cold.success and warm.success and warm.stats.warm_started and not cold.stats.warm_started
    assert warm.objective == pytest.approx(cold.objective, rel=1e-6)
    assert warm.stats.iterations < cold.stats.iterations
    # The goal is off the lattice (the plan ends 0.5 mm away): the refined trajectory reaches it exactly.
    assert warm.metrics.goal_reached and warm.metrics.goal_error_m < 1e-9
    assert nearby_plan.waypoints[-1].configuration.state != nearby.goal


def test_a_failed_nlp_falls_back_to_the_valid_time_parametrised_plan(plan) -> None:  # type: ignore[no-untyped-def]
    # One iteration: from the fastest switch points (timed_guess) the second is already feasible.
    result = CasadiRefiner(max_iterations=1).refine(FIG4, plan)
    assert result.status is RefineStatus.FALLBACK and not result.success
    assert "did not converge" in result.message and "Maximum_Iterations_Exceeded" in result.message
    # which constraint family did not converge, with how many constraints and by how much
    assert re.search(r"not converged: (chain closure|joint limits|finger speed limits|the goal|touching corner|"
                     r"roll clearance \(corners clear of the pads\)|finger travel|no slower than the plan|"
                     r"no longer than the plan) \(\d+ violated, worst by [0-9.e+-]+\)", result.message), result.message
    assert result.message.endswith("the trajectory is the plan, time-parametrised")
    assert result.trajectory == time_parametrize(FIG4, plan)
    assert trajectory_violations(result.trajectory, FIG4) == []
    assert math.isnan(result.objective)


def test_a_sequence_that_cannot_reach_the_goal_exactly_falls_back_before_solving(refiner) -> None:  # type: ignore[no-untyped-def]
    # Only d_R slides; the goal's d_L differs from the start's by 0.3 mm, which no switch point changes.
    problem = Problem(FingerState(0.09, 0.09, 0), FingerState(0.0903, 0.11, 0))
    plan = REGISTRY.create("astar").solve(problem)
    assert plan.status is PlanStatus.EXACT and {w.mode for w in plan.waypoints[1:]} == {Mode.SLIDE_RIGHT}
    result = refiner.refine(problem, plan)
    assert result.status is RefineStatus.FALLBACK
    assert "the final d_left equals the goal's" in result.message and "whatever the switch points" in result.message
    assert result.stats.iterations == 0


def test_the_precheck_answers_again_only_for_the_same_parameters_it_depends_on() -> None:
    """The constants' answer is kept by the parameters they depend on: here the goal's d_L (whether
    the start's d_L is it), not its d_R. Alternating goals must give each its own answer (without the
    not-worse bounds, which differ from plan to plan, so that only the parameters tell them apart)."""
    refiner = CasadiRefiner(not_worse=False)
    start = FingerState(0.09, 0.09, 0)
    planner = REGISTRY.create("astar")
    cases = [(FingerState(0.0903, 0.11, 0), False), (FingerState(0.09, 0.11, 0), True),
             (FingerState(0.09, 0.105, 0), True), (FingerState(0.0903, 0.105, 0), False),
             (FingerState(0.0903, 0.11, 0), False), (FingerState(0.09, 0.11, 0), True)]
    for goal, reachable in cases:
        problem = Problem(start, goal)
        result = refiner.refine(problem, planner.solve(problem))
        assert result.success is reachable, goal
        assert ("whatever the switch points" in result.message) is not reachable
    built, _ = refiner.nlp_for((SegmentKind.SLIDE_RIGHT,))
    assert built._precheck_memo is not None
    assert set(built._const_p.tolist()) >= {built._p_index["goal"][0], built._p_index["start"][0]}


@pytest.mark.parametrize(("solver", "option"), [("sqpmethod", "calc_lam_p"), ("ipopt", "casadi.calc_lam_p")])
def test_the_parameters_multipliers_left_out_change_no_double(plan, solver: str, option: str) -> None:  # type: ignore[no-untyped-def]
    """calc_lam_p is off by default (nlp.default_options): with it on, the same solves."""
    near = replace(FIG4, goal=FingerState(0.12075, 0.11925, 0))
    near_plan = REGISTRY.create("wastar-smooth").solve(near)
    runs = []
    for options in (None, {option: True}):
        refiner = CasadiRefiner(solver, solver_options=options)
        cold = refiner.refine(FIG4, plan)
        warm = refiner.refine(near, near_plan, warm_start=cold)
        assert cold.success and warm.success and warm.stats.warm_started
        runs.append([(r.objective, r.solution.x.tobytes(), r.solution.lam_x.tobytes(), r.solution.lam_g.tobytes())
                     for r in (cold, warm) if r.solution is not None])
    assert len(runs[0]) == 2 and runs[0] == runs[1]


def test_objectives_trade_time_for_length(refiner, plan, refined) -> None:  # type: ignore[no-untyped-def]
    shortest = refiner.refine(FIG4, plan, Objective.preset(ObjectiveKind.LENGTH))
    assert shortest.success
    assert shortest.metrics.path_length_m <= refined.metrics.path_length_m + 1e-9
    assert refined.metrics.duration_s <= shortest.metrics.duration_s + 1e-9
    smooth = refiner.refine(FIG4, plan, Objective.preset(ObjectiveKind.SMOOTH))
    assert smooth.success and smooth.objective_kind is ObjectiveKind.SMOOTH
    assert _squared_acceleration(smooth) < _squared_acceleration(refined)


def _squared_acceleration(result) -> float:  # type: ignore[no-untyped-def]
    """Sum over slide segments of (second difference of the angles)^2 / dt^3."""
    total = 0.0
    for mode, samples in result.trajectory.segments():
        if mode not in (Mode.SLIDE_LEFT, Mode.SLIDE_RIGHT) or len(samples) < 3:
            continue
        t = np.array([s.t_s for s in samples])
        dt = np.diff(t).mean()
        for name in ("theta_left_rad", "theta_right_rad"):
            theta = np.array([getattr(s, name) for s in samples])
            total += float(np.sum(np.diff(theta, 2) ** 2) / dt**3)
    return total


# Fingers that lean further right than the reference hand's (from 5 and -15 deg instead of
# 42.5 and 37.5). With the reference ranges the joint-limit rows refuse every state whose chain
# does not close (the law-of-cosines argument of a feasible state stays below 0.98), so the
# closure row never decides anything; here, where d_L exceeds d_R by 4 cm or more, the
# slide-on-right chain stops closing with both angles still within limits, and the clipped
# closed form the sqpmethod NLP evaluates gives those states finite, in-limit angles: only the
# closure row keeps the knots on the chain. To go from d_R = 7 to 10 cm at d_L = 12.5 cm, the
# object slides down the left finger, up the right one where that chain closes, and back.
LEAN = KinematicModel(HandGeometry(left_range=AngleRange.from_degrees(5.0, 142.5),
                                   right_range=AngleRange.from_degrees(-15.0, 137.5)))
LEAN_TASK = Problem(FingerState(0.125, 0.070, 0), FingerState(0.125, 0.100, 0), model=LEAN, true_model=LEAN)
DOWN_UP_BACK = (SegmentKind.SLIDE_LEFT, SegmentKind.SLIDE_RIGHT, SegmentKind.SLIDE_LEFT)


def _closure_residual_m(model: KinematicModel, sample) -> float:  # type: ignore[no-untyped-def]
    """|R(theta_L) q - P - R(theta_R) (s, f_w)| (REFERENCE.md section 3) at a slide sample's finger
    state and angles, with the touching corner the model's closed form picks; slide-on-left by
    the mirror image. Infinite where the model's chain does not close."""
    state = sample.state
    sol = kin.chain(model.hand, model.obj, sample.mode, state.d_left_m, state.d_right_m, state.quarter_turns)
    if not bool(sol.closes):
        return math.inf
    hand, d_stick, d_other = model.hand, state.d_left_m, state.d_right_m
    theta_stick, theta_other, k = sample.theta_left_rad, sample.theta_right_rad, state.quarter_turns
    if sample.mode is Mode.SLIDE_LEFT:
        hand, d_stick, d_other = hand.mirrored(), d_other, d_stick
        theta_stick, theta_other, k = math.pi - theta_other, math.pi - theta_stick, -k
    sigma, tau = model.obj.far_vertices(k)[1 if bool(sol.palm_corner) else 0]
    f_w = hand.finger_width_m
    qa, qb = d_stick + sigma, -(f_w + tau)
    sa, sb = d_other + sigma, f_w
    cl, sl, cr, sr = math.cos(theta_stick), math.sin(theta_stick), math.cos(theta_other), math.sin(theta_other)
    gap_x = cl * qa - sl * qb - hand.palm_width_m - (cr * sa - sr * sb)
    gap_y = sl * qa + cl * qb - (sr * sa + cr * sb)
    return math.hypot(gap_x, gap_y)


@pytest.mark.parametrize("guess_d_left", [0.105, 0.120], ids=["guess-on-the-chain", "guess-off-the-chain"])
def test_where_only_the_closure_row_holds_the_chain_the_refinement_stays_on_it(guess_d_left: float) -> None:
    off = kin.chain(LEAN.hand, LEAN.obj, Mode.SLIDE_RIGHT, 0.120, 0.070, 0)  # where the second guess slides
    assert not bool(off.closes)  # law-of-cosines argument 1.05
    assert bool(kin.within_limits(LEAN.hand, off.theta_left, off.theta_right))  # (clipped) angles in limits
    guess = SequenceGuess(DOWN_UP_BACK, (guess_d_left, LEAN_TASK.goal.d_right_m, LEAN_TASK.goal.d_left_m))
    outcome = CasadiRefiner("sqpmethod").solve_sequence(LEAN_TASK, guess, Objective.preset(ObjectiveKind.TIME))
    assert outcome.ok, outcome.message
    assert outcome.trajectory is not None
    residuals = [_closure_residual_m(LEAN, s) for s in outcome.trajectory.samples if s.mode is not Mode.NONE]
    assert len(residuals) > 30 and max(residuals) < 1e-9
    # From either guess the same optimum: the right slide where its chain closes (measured d_L = 10.67 cm).
    assert outcome.slide_ends[0] < 0.115


def test_sqpmethod_also_solves_fig4(plan, refined) -> None:  # type: ignore[no-untyped-def]
    result = CasadiRefiner("sqpmethod").refine(FIG4, plan)
    assert result.status is RefineStatus.SOLVED, result.message
    assert result.stats.solver == "sqpmethod"
    assert trajectory_violations(result.trajectory, FIG4) == []
    assert result.metrics.duration_s <= result.baseline.duration_s


@pytest.mark.parametrize(
    ("kwargs", "message"),
    [
        ({"solver": "fatrop"}, "fatrop solves optimal-control problems in stage structure"),
        ({"solver": "snopt"}, "expected an NLP solver among ipopt, sqpmethod, sqpmethod+ipopt, fatrop, found 'snopt'"),
        ({"solver_options": {"max_itr": 5}}, "No such IPOPT option: max_itr"),
        ({"solver_options": {"max_iter": "many"}}, "expected options that ipopt accepts"),
        ({"slide_knots": 1}, "expected an integer from 2 to 200, found 1"),
        ({"time_limit_s": 0}, "expected a time limit > 0 s, found 0"),
    ],
)
def test_bad_refiner_settings_raise_config_errors(kwargs, message: str) -> None:  # type: ignore[no-untyped-def]
    solver = kwargs.pop("solver", "ipopt")
    with pytest.raises(ConfigError, match=re.escape(message)):
        CasadiRefiner(solver, **kwargs)


@pytest.mark.parametrize(
    ("weights", "message"),
    [
        ({"time": -1.0}, "objective.time: expected a finite weight >= 0, found -1.0"),
        ({"length": math.nan}, "objective.length: expected a finite weight >= 0, found nan"),
        ({"time": 0.0}, "expected a time weight > 0"),
        ({"speed": 1.0}, "expected a weight named time, length or smooth, found 'speed'"),
    ],
)
def test_bad_objective_weights_raise(weights, message: str) -> None:  # type: ignore[no-untyped-def]
    with pytest.raises(ConfigError, match=message):
        Objective.parse("time", weights)


def test_empty_inconsistent_and_foreign_plans_are_errors(refiner, plan) -> None:  # type: ignore[no-untyped-def]
    failed = REGISTRY.create("astar").solve(Problem(FIG4.start, FingerState(0.13, 0.07, 0)))
    with pytest.raises(ConfigError, match=r"expected a plan with waypoints, found an empty plan \(status invalid_goal"):
        refiner.refine(FIG4, failed)
    # A waypoint moved off its chain.
    waypoints = list(plan.waypoints)
    c = waypoints[20].configuration
    waypoints[20] = replace(waypoints[20], configuration=replace(c, theta_left_rad=c.theta_left_rad + 0.01))
    with pytest.raises(ConfigError, match=r"waypoint 20 .* off its closed chain"):
        refiner.refine(FIG4, replace(plan, waypoints=tuple(waypoints)))
    # The same plan for a hand with a wider palm.
    wide = KinematicModel(HandGeometry(palm_width_m=0.055))
    with pytest.raises(ConfigError, match="was the plan made for a different hand geometry"):
        refiner.refine(replace(FIG4, model=wide, true_model=wide), plan)
    with pytest.raises(ConfigError, match=r"expected the plan to start at the problem's start \(7.100 cm"):
        refiner.refine(replace(FIG4, start=FingerState(0.071, 0.075, 3)), plan)


def test_a_plan_with_nothing_to_drop_is_refined_as_without_simplifying(refined, plan) -> None:  # type: ignore[no-untyped-def]
    plain = CasadiRefiner(simplify=False).refine(FIG4, plan)
    assert refined.sequence == plain.sequence and refined.objective == plain.objective
    assert refined.trajectory == plain.trajectory
    assert "cheapest realisation" not in refined.message


ONE_ROLL = load_problems("problems/one_roll50.toml")


def test_a_chattering_plan_is_refined_without_the_slides_it_does_not_need(refiner) -> None:  # type: ignore[no-untyped-def]
    problem = ONE_ROLL[11]  # issue 11's kind: wastar-smooth plans 6 segments, 5 switches, 37 cm
    plan = REGISTRY.create("wastar-smooth").solve(problem)
    kinds = tuple(SegmentKind.of_action(a) for a in plan.actions)
    plan_sequence = tuple(k for i, k in enumerate(kinds) if i == 0 or k is not kinds[i - 1] or k.is_roll)
    result = refiner.refine(problem, plan)
    assert result.status is RefineStatus.SOLVED, result.message
    assert len(result.sequence) < len(plan_sequence)
    remaining = iter(plan_sequence)  # a subsequence of the plan's: no mode the plan lacks
    assert all(any(k is kind for k in remaining) for kind in result.sequence)
    assert result.metrics.switches < plan.metrics.switches
    assert "cheapest realisation on the lattice leaves empty (6 -> 4 segments)" in result.message
    assert trajectory_violations(result.trajectory, problem) == []
    kept = CasadiRefiner(simplify=False, max_iterations=1).refine(problem, plan)
    assert kept.sequence == plan_sequence and "cheapest realisation" not in kept.message


def test_a_copy_of_a_chattering_plan_is_simplified_alike_without_tracing_it_again(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    from vfopt.optimize import sequences

    problem = ONE_ROLL[11]
    plan = REGISTRY.create("wastar-smooth").solve(problem)
    calls = []
    real = sequences.simplest_realisation

    def counted(*args, **kwargs):  # type: ignore[no-untyped-def]
        calls.append(args[3])
        return real(*args, **kwargs)

    monkeypatch.setattr(sequences, "simplest_realisation", counted)
    refiner = CasadiRefiner()
    first = refiner.refine(problem, plan)
    copy = refiner.refine(problem, replace(plan))
    assert first.success and copy.success and len(calls) == 1
    # (qpOASES hot-starts the copy's QPs from the first solve's: the same optimum to round-off)
    assert first.sequence == copy.sequence and len(first.sequence) == 4
    assert copy.objective == pytest.approx(first.objective, rel=1e-12)
    note = "; refined the plan's sequence without the 2 segments"
    assert note in first.message and note in copy.message
    other = CasadiRefiner(max_iterations=1).refine(problem, replace(plan))  # another refiner traces it itself
    assert len(calls) == 2 and note in other.message


@pytest.mark.slow
def test_one_roll_plans_refine_on_at_least_95_percent() -> None:
    """Issue 11's target on problems/one_roll50.toml; a generous wall-time limit, so that
    only the iteration cap (500) decides, not the load of the machine."""
    refiner = CasadiRefiner(time_limit_s=120.0)
    planner = REGISTRY.create("wastar-smooth")
    results = [refiner.refine(p, planner.solve(p)) for p in ONE_ROLL]
    solved = sum(r.success for r in results)
    assert solved >= 48, [(p.name, r.message) for p, r in zip(ONE_ROLL, results) if not r.success]
