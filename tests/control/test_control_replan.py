"""Replanning (vfopt/control/replan.py): the planner in the loop, on a model adapted online."""

from __future__ import annotations

from dataclasses import replace
from typing import Any

import numpy as np
import pytest
from standin_perception import no_render, truth

import vfopt
from vfopt.backends import SAFE_FRICTION, Observation
from vfopt.control import make_controller
from vfopt.control.replan import Replan, ReplanParams, switches_from
from vfopt.control.segments import plan_segments
from vfopt.control.servo_state import Measurement
from vfopt.errors import ConfigError
from vfopt.execution import RunStatus, run
from vfopt.model import FingerState, Mode
from vfopt.problem import load_problems
from vfopt.run_serialize import run_to_json
from vfopt.sim import CameraSettings, Faults, SimHand
from vfopt.sim.faults import fault_preset
from vfopt.vision import MarkerObservation

TASK3 = load_problems("problems/table2_task3.toml")


def test_replan_adapts_the_model_and_reaches_the_goal_with_the_wrong_object_size(
        monkeypatch: pytest.MonkeyPatch) -> None:
    """Task 3: the planner believes a 2.0 cm cube, the hand holds a 2.5 cm one."""
    no_render(monkeypatch)
    problem = TASK3[2]
    plan = vfopt.plan(problem, epsilon=2.0, beta=0.1)
    hand = SimHand(problem, Faults(), CameraSettings())
    controller = make_controller("replan", problem, plan=plan)
    assert isinstance(controller, Replan)
    result = run(controller, hand, problem, seed=2, perceive=truth(hand))
    assert result.status is RunStatus.REACHED, result.message
    data = run_to_json(result, problem.name)
    assert abs(data["estimate"]["object_width_m"] - 0.025) < 0.001
    assert data["estimate"]["object_width_std_m"] < 0.001
    events = [e for s in data["samples"] for e in s.get("events", [])]
    assert events and all(e["kind"] == "replan" and e["planning_time_s"] > 0 for e in events)
    assert events[0]["reason"] == "model" and events[0]["object_width_m"] == pytest.approx(0.025, abs=0.001)
    assert {e["reason"] for e in events} <= {"model", "segment", "tube", "stuck"}
    widths = [s["object_width_m"] for s in data["samples"] if "object_width_m" in s]
    assert widths and all(abs(w - 0.025) < 0.001 for w in widths)  # from the first decided frame on


def test_a_replan_after_a_segment_keeps_the_plan_in_force_unless_the_new_one_adds_no_switch(
        monkeypatch: pytest.MonkeyPatch) -> None:
    """Hardware faults: some segment ends find a plan with more switches than the rest of the one in force."""
    no_render(monkeypatch)
    problem = TASK3[1]
    plan = vfopt.plan(problem, epsilon=2.0, beta=0.1)
    hand = SimHand(problem, fault_preset("hardware"), CameraSettings())
    result = run(make_controller("replan", problem, plan=plan), hand, problem, seed=1, perceive=truth(hand))
    assert result.status is RunStatus.REACHED, result.message
    events = [e for s in run_to_json(result, problem.name)["samples"] for e in s.get("events", [])]
    kept = [e for e in events if e["kept_switches"] is not None]
    assert kept and all(e["reason"] == "segment" for e in kept)
    refused = [e for e in kept if not e["adopted"]]
    assert refused and all(e["switches_from_seat"] > e["kept_switches"] for e in refused)
    for e in events:  # a tube, model or stuck replan (or one where the plan in force no longer held) adopts
        found = e["switches_from_seat"] is not None
        assert e["adopted"] == (found and (e["kept_switches"] is None or e["switches_from_seat"] <= e["kept_switches"]))


def test_switches_from_a_seat_count_each_change_of_chain_as_the_plan_does() -> None:
    for problem in TASK3[:3]:
        plan = vfopt.plan(problem, epsilon=2.0, beta=0.1)
        segments = plan_segments(plan, problem.model)
        first = segments[0].seat if segments[0].is_roll else segments[0].mode
        other = Mode.SLIDE_LEFT if first is Mode.SLIDE_RIGHT else Mode.SLIDE_RIGHT
        assert switches_from(first, segments) == plan.metrics.switches
        assert switches_from(other, segments) == plan.metrics.switches + 1  # a re-seat first
        assert switches_from(first, segments[-1:]) == int(segments[-1].mode is not first)
    assert switches_from(Mode.SLIDE_LEFT, ()) == 0


def test_replans_that_keep_failing_end_the_run_stalled_with_the_planner_status(
        monkeypatch: pytest.MonkeyPatch) -> None:
    no_render(monkeypatch)
    problem = TASK3[0]
    plan = vfopt.plan(problem, epsilon=2.0, beta=0.1)
    real = vfopt.plan
    calls: list[int] = []

    def failing(p: Any, *args: Any, **kwargs: Any) -> Any:  # every replan aims at a goal off the fingers
        calls.append(1)
        return real(replace(p, goal=FingerState(0.20, 0.20, 0)), *args, **kwargs)

    monkeypatch.setattr(vfopt, "plan", failing)
    hand = SimHand(problem, Faults(), CameraSettings())
    result = run(Replan.from_plan(plan, problem, replan=ReplanParams(max_failures=2)), hand, problem, seed=0,
                 perceive=truth(hand))
    assert result.status is RunStatus.STALLED
    assert "2 replans in a row found no plan" in result.message and "invalid_goal" in result.message
    assert len(calls) == 4  # two replans, each inside the travel margin first, then on the whole travel
    assert (result.samples[-1].friction_left, result.samples[-1].friction_right) == SAFE_FRICTION
    assert len(result.samples) > 2


def test_bad_replan_parameters_are_refused() -> None:
    with pytest.raises(ConfigError, match=r"replan\.tube_m"):
        ReplanParams(tube_m=0.0)
    with pytest.raises(ConfigError, match=r"replan\.max_failures"):
        ReplanParams(max_failures=0)
    with pytest.raises(ConfigError, match="expected a plan"):
        make_controller("replan", TASK3[0])


def test_with_the_marker_hidden_a_third_of_the_time_replan_plans_only_from_seen_poses(
        monkeypatch: pytest.MonkeyPatch) -> None:
    """The marker hidden 0.5 s of every 1.5 s: a re-seat decided on a predicted pose waits for the marker,
    and the segment and tube replans wait with it (they were made, dropped and made again every frame)."""
    no_render(monkeypatch)
    problem = TASK3[1]
    plan = vfopt.plan(problem, epsilon=2.0, beta=0.1)
    hand = SimHand(problem, fault_preset("hardware"), CameraSettings())
    seen = truth(hand)

    def half_hidden(obs: Observation) -> MarkerObservation | None:
        return None if obs.t_s > 0.5 and obs.t_s % 1.5 < 0.5 else seen(obs)

    result = run(make_controller("replan", problem, plan=plan), hand, problem, seed=1, perceive=half_hidden)
    assert result.status is RunStatus.REACHED, result.message
    samples = run_to_json(result, problem.name)["samples"]
    assert sum(1 for s in samples if s["object_predicted"] is not None) > 10  # the prediction is exercised
    replans = [(s["object_predicted"] is not None, e["reason"]) for s in samples for e in s.get("events", [])]
    assert replans and all(not predicted for predicted, reason in replans if reason in ("segment", "tube"))


def test_replan_plans_from_the_measured_state_with_the_optimal_lattice_planner() -> None:
    """Set F's task 3 pair 1 (--pair-seed 99848) under hardware faults, after the first slide crept the
    sticking contact 7 mm toward the fingertip: from there the paper's weighted A* slid back past the
    roll the object could make where it was (32.9 cm, 6 switches), and replan followed, and went back
    again. A* plans the roll from there (13.7 cm, 3 switches), in about the same time."""
    from vfopt.control.replans import PAPER_REPLAN
    from vfopt.planning.base import Budget

    model = TASK3[0].true_model  # the 2.5 cm cube, as replan's model has it after the first frames
    here = replace(TASK3[0], start=FingerState(0.1145, 0.0908, 1), goal=FingerState(0.106, 0.118, 0),
                   model=model, true_model=model)
    plans = {}
    for params in (ReplanParams(), PAPER_REPLAN):
        budget = Budget(time_s=None, max_expansions=params.max_expansions)
        plans[params.solver] = vfopt.plan(here, params.solver, budget, **dict(params.solver_params))
    replanned, paper = plans["astar"], plans["wastar-smooth"]
    assert replanned.success and paper.success
    assert replanned.metrics.path_length_m < 0.6 * paper.metrics.path_length_m
    assert replanned.metrics.switches < paper.metrics.switches


def test_replans_keep_the_contacts_a_margin_inside_the_travel_unless_the_goal_is_nearer_its_end() -> None:
    """At the end of the travel a re-seat's spread or a slide's creep takes the sticking contact past it
    (set N pair 18: a plan to d_L = 6.5 cm, a re-seat to 6.3 cm, a slide's creep to the pad's end)."""
    from vfopt.control.replans import inside_travel

    problem = replace(TASK3[0], goal=FingerState(0.100, 0.128, 1))
    hand = problem.model.hand
    narrowed = inside_travel(problem, 0.005).model.hand
    assert narrowed.travel_min_m == pytest.approx(hand.travel_min_m + 0.005)
    assert narrowed.travel_max_m == pytest.approx(0.128)  # the goal's contact is 2 mm from the end: 2 mm in
    assert inside_travel(problem, 0.0) is problem
    with pytest.raises(ConfigError, match=r"replan\.travel_margin_m"):
        ReplanParams(travel_margin_m=-0.001)


@pytest.mark.parametrize("margin_m", [0.0, 0.005])
def test_a_replan_from_near_the_end_of_the_travel_plans_inside_the_margin(margin_m: float) -> None:
    from vfopt.control.replans import plan_from

    problem = TASK3[0]
    controller = make_controller("replan", problem, plan=vfopt.plan(problem, epsilon=2.0, beta=0.1))
    assert isinstance(controller, Replan)
    servo = controller.models.servo_for(problem.model.obj.width_m)
    hand = problem.model.hand
    start = FingerState(hand.travel_min_m + 0.001, 0.1, problem.start.quarter_turns)
    chain = Mode.SLIDE_RIGHT if problem.model.is_feasible(start, Mode.SLIDE_RIGHT) else Mode.SLIDE_LEFT
    config = problem.model.configuration(start, chain)
    m = Measurement(0.0, config.object, np.zeros(3), start.quarter_turns, chain, start, config.theta_left_rad,
                    config.theta_right_rad)
    replanned = plan_from(problem, servo, m, ReplanParams(travel_margin_m=margin_m))
    assert replanned.success and replanned.result is not None
    lowest = min(min(w.configuration.state.d_left_m, w.configuration.state.d_right_m)
                 for w in replanned.result.waypoints)
    assert lowest >= hand.travel_min_m + margin_m - 1e-9
    if margin_m == 0.0:
        assert lowest < hand.travel_min_m + 0.005  # without the margin the plan goes near the end
