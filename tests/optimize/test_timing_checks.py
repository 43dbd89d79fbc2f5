"""The lattice plan's time-parametrisation (the fallback), and the trajectory checks catching faults."""

from __future__ import annotations

import math
from dataclasses import replace

import pytest

from vfopt.model import FingerState, Mode
from vfopt.optimize.checks import TrajectoryColumns, chain_residuals, trajectory_metrics, trajectory_violations
from vfopt.optimize.segments import SegmentKind, kinds_of, segments_from_plan
from vfopt.optimize.timing import time_parametrize
from vfopt.planning.registry import REGISTRY
from vfopt.problem import Problem
from vfopt.trajectory import Trajectory

FIG4 = Problem(FingerState(0.070, 0.075, 3), FingerState(0.12, 0.12, 0), name="fig4")
FIG5 = Problem(FingerState(0.07, 0.07, 0), FingerState(0.12, 0.12, 0), name="fig5")


@pytest.fixture(scope="module")
def plans():  # type: ignore[no-untyped-def]
    planner = REGISTRY.create("wastar-smooth")
    return {p.name: (p, planner.solve(p)) for p in (FIG4, FIG5)}


@pytest.mark.parametrize("name", ["fig4", "fig5"])
def test_time_parametrised_plan_is_valid_and_at_full_speed(plans, name: str) -> None:  # type: ignore[no-untyped-def]
    problem, plan = plans[name]
    trajectory = time_parametrize(problem, plan)
    assert trajectory_violations(trajectory, problem) == []
    metrics = trajectory_metrics(trajectory, problem)
    assert metrics.max_finger_speed_rad_s == pytest.approx(problem.limits.max_finger_speed_rad_s, rel=1e-9)
    assert metrics.switches == plan.metrics.switches
    assert metrics.goal_reached and metrics.goal_error_m < 1e-12
    # Least time: every step at full speed of its slower finger, plus the switches.
    speed, switch = problem.limits.max_finger_speed_rad_s, problem.limits.friction_switch_s
    moves = sum(
        max(abs(b.theta_left_rad - a.theta_left_rad), abs(b.theta_right_rad - a.theta_right_rad))
        for a, b in zip(trajectory.samples, trajectory.samples[1:])
    )
    assert metrics.duration_s == pytest.approx(moves / speed + switch * metrics.switches, rel=1e-12)


def test_a_mode_change_inserts_the_reseat_onto_the_new_chain(plans) -> None:  # type: ignore[no-untyped-def]
    problem, plan = plans["fig4"]
    trajectory = time_parametrize(problem, plan)
    samples = trajectory.samples
    changes = [i for i in range(1, len(samples)) if
               {samples[i - 1].mode, samples[i].mode} == {Mode.SLIDE_RIGHT, Mode.SLIDE_LEFT}]
    assert len(changes) == 1
    i = changes[0]
    assert samples[i].state == samples[i - 1].state  # same finger state, the other chain
    assert samples[i].t_s - samples[i - 1].t_s >= problem.limits.friction_switch_s
    # The plan's own metric measures the corner cut; the re-seat path is longer.
    assert trajectory.path_length_m > plan.metrics.path_length_m


def test_segments_of_the_fig4_plan(plans) -> None:  # type: ignore[no-untyped-def]
    problem, plan = plans["fig4"]
    segments = segments_from_plan(problem, plan)
    assert kinds_of(segments) == (
        SegmentKind.SLIDE_RIGHT, SegmentKind.ROLL_CCW, SegmentKind.SLIDE_RIGHT, SegmentKind.SLIDE_LEFT
    )
    roll_start, roll_end = segments[1].start, segments[1].end
    assert roll_end.d_left_m == pytest.approx(roll_start.d_left_m + 0.025, abs=1e-12)
    assert roll_end.d_right_m == pytest.approx(roll_start.d_right_m - 0.025, abs=1e-12)
    assert roll_end.quarter_turns == 0
    assert segments[-1].end == plan.waypoints[-1].configuration.state


def test_checks_catch_an_off_chain_sample_a_speeding_step_and_a_missed_switch(plans) -> None:  # type: ignore[no-untyped-def]
    problem, plan = plans["fig5"]
    trajectory = time_parametrize(problem, plan)
    samples = list(trajectory.samples)
    bent = samples.copy()
    bent[10] = replace(bent[10], theta_left_rad=bent[10].theta_left_rad + 1e-3)
    found = trajectory_violations(Trajectory(tuple(bent)), problem)
    assert any("sample 10 (slide_right): off its closed chain by" in f for f in found)
    assert any("angles differ from the closed form" in f for f in found)
    assert float(chain_residuals(Trajectory(tuple(bent)), problem.model)[10]) > 1e-5

    fast = [replace(s, t_s=s.t_s * 0.5) for s in samples]
    found = trajectory_violations(Trajectory(tuple(fast)), problem)
    assert any("needed (finger speed limit 0.5000 rad/s" in f for f in found)

    # No standstill for the friction servos: shift every later sample back by the switch time.
    switch = problem.limits.friction_switch_s
    first_change = next(i for i in range(1, len(samples)) if samples[i].mode is not samples[i - 1].mode)
    squeezed = samples[:first_change] + [replace(s, t_s=s.t_s - switch) for s in samples[first_change:]]
    found = trajectory_violations(Trajectory(tuple(squeezed)), problem)
    assert any(f.startswith(f"sample {first_change}:") and "friction switch 0.5 s" in f for f in found)

    elsewhere = Problem(problem.start, FingerState(0.11, 0.12, 0))
    assert any("is not the goal" in f for f in trajectory_violations(trajectory, elsewhere))
    assert not math.isfinite(trajectory_metrics(Trajectory(()), problem).goal_error_m)


def test_columns_hold_each_samples_own_floats_and_the_checks_agree_with_or_without_them(plans) -> None:  # type: ignore[no-untyped-def]
    problem, plan = plans["fig4"]
    samples = list(time_parametrize(problem, plan).samples)
    # A finger beyond its travel and a joint beyond its range: the limit checks must see both.
    samples[5] = replace(samples[5], state=replace(samples[5].state, d_right_m=problem.model.hand.travel_max_m + 1e-3))
    samples[7] = replace(samples[7], theta_left_rad=problem.model.hand.left_range.max_rad + 1e-3)
    trajectory = Trajectory(tuple(samples))
    cols = TrajectoryColumns.of(trajectory)
    for name, read in (
        ("t", lambda s: s.t_s), ("theta_left", lambda s: s.theta_left_rad),
        ("theta_right", lambda s: s.theta_right_rad),
        ("d_left", lambda s: s.state.d_left_m), ("d_right", lambda s: s.state.d_right_m),
        ("x", lambda s: s.object.x_m), ("y", lambda s: s.object.y_m), ("yaw", lambda s: s.object.yaw_rad),
    ):
        column = getattr(cols, name)
        assert column.flags.c_contiguous and column.dtype.kind == "f"
        assert [float(v).hex() for v in column] == [float(read(s)).hex() for s in samples], name
    assert cols.modes == tuple(s.mode for s in samples)
    assert cols.quarter_turns == tuple(s.state.quarter_turns for s in samples)
    found = trajectory_violations(trajectory, problem)
    assert any(f.startswith("sample 5: d_right") and "outside finger travel" in f for f in found)
    assert any(f.startswith("sample 7: theta_left") and "outside its range" in f for f in found)
    assert trajectory_violations(trajectory, problem, columns=cols) == found
    residuals = chain_residuals(trajectory, problem.model)
    assert chain_residuals(trajectory, problem.model, columns=cols).tobytes() == residuals.tobytes()
    assert trajectory_metrics(trajectory, problem, columns=cols) == trajectory_metrics(trajectory, problem)
    assert TrajectoryColumns.of(Trajectory(())).t.size == 0
