"""The servo's narrow interface (vfopt/control/servo.py), its Decision, and what it does without the marker."""

from __future__ import annotations

import ast
import math
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest
from standin_perception import no_render, truth

from vfopt.backends import Command, Observation
from vfopt.control.base import Feedback, Verdict
from vfopt.control.estimate import SizeEstimate
from vfopt.control.finish import finish_step, goal_on
from vfopt.control.hybrid import Hybrid
from vfopt.control.ibvs import Ibvs, IbvsParams
from vfopt.control.law import position_step
from vfopt.control.motion import Motion, Origin
from vfopt.control.servo import Fresh, Servo, state_from_angles
from vfopt.control.servo_params import ServoKind
from vfopt.control.servo_state import Decision, Measurement, Phase, ServoState
from vfopt.errors import ConfigError
from vfopt.execution import RunStatus, run
from vfopt.model import FingerState, KinematicModel, Mode
from vfopt.model.state import Friction, ObjectPose
from vfopt.problem import load_problem, load_problems
from vfopt.run_serialize import run_to_json
from vfopt.sim import CameraSettings, Faults, SimHand
from vfopt.vision import MarkerObservation

FIG5 = load_problem("problems/fig5.toml")
ROOT = Path(__file__).resolve().parents[2]


def _first_fresh(monkeypatch: pytest.MonkeyPatch) -> tuple[Servo, ServoState, Fresh]:
    no_render(monkeypatch)
    servo = Servo.for_problem(FIG5)
    with SimHand(FIG5, Faults.none(), CameraSettings(drop_rate=0.0)) as hand:
        obs = hand.reset(0)
        obs = hand.step(Command(capture=True), 0.2)
        feedback = Feedback(obs, truth(hand, 0.0)(obs))
    state = servo.start(feedback)
    fresh = servo.poll(state, feedback)
    assert isinstance(fresh, Fresh)
    return servo, state, fresh


def test_a_decision_is_a_motion_or_a_verdict(monkeypatch: pytest.MonkeyPatch) -> None:
    _, state, _ = _first_fresh(monkeypatch)
    motion = Motion(Mode.SLIDE_LEFT, None)
    assert Decision.move(state, motion).motion is motion and Decision.move(state, motion).verdict is None
    ended = Decision.end(Verdict.STALLED, state, "why")
    assert ended.verdict is Verdict.STALLED and ended.motion is None and ended.message == "why"
    with pytest.raises(ConfigError, match="a motion or a verdict"):
        Decision(state)
    with pytest.raises(ConfigError, match="a motion or a verdict"):
        Decision(state, motion=motion, verdict=Verdict.REACHED)


def test_tick_is_poll_decide_act(monkeypatch: pytest.MonkeyPatch) -> None:
    """A controller on the servo is a decide function: tick = poll, decide, act (and pure)."""
    servo, state, fresh = _first_fresh(monkeypatch)
    seen: list[int] = []

    def decide(s: ServoState, m: object) -> Decision:
        seen.append(1)
        return servo.toward(s, fresh.measurement, servo.goal)

    feedback = Feedback(fresh.observation, fresh.marker)
    ticked = servo.tick(state, feedback, decide)
    acted = servo.act(servo.toward(fresh.state, fresh.measurement, servo.goal), fresh)
    assert seen == [1]
    assert ticked.command == acted.command and ticked.state == acted.state
    assert ticked.state.last_motion is not None and ticked.state.last_motion.origin is Origin.LAW


def test_hybrid_and_the_servo_controllers_import_only_the_narrow_interface() -> None:
    """hybrid.py used to import fourteen names from ibvs.py; now it sees the servo through a few types."""
    for name in ("hybrid.py", "replan.py", "ibvs.py"):
        tree = ast.parse((ROOT / "vfopt" / "control" / name).read_text())
        imported = {alias.name for node in ast.walk(tree) if isinstance(node, ast.ImportFrom)
                    and node.module in ("vfopt.control.servo", "vfopt.control.servo_state",
                                        "vfopt.control.servo_core", "vfopt.control.law",
                                        "vfopt.control.orientation", "vfopt.control.recovery")
                    for alias in node.names}
        assert imported <= {"Servo", "Fresh", "Decision", "Measurement", "ServoState", "Target", "ServoCore"}, name
    hybrid = Hybrid.from_plan(__import__("vfopt").plan(FIG5, epsilon=2.0, beta=0.1), FIG5)
    assert isinstance(hybrid.servo, Servo)


def test_an_unknown_servo_kind_is_refused() -> None:
    assert IbvsParams(servo="paper").servo is ServoKind.PAPER and IbvsParams(servo="paper").paper
    with pytest.raises(ConfigError, match=r"ibvs\.servo"):
        IbvsParams(servo="mine")


def test_the_encoders_locate_a_slide_through_the_model() -> None:
    """The angles alone cannot say where the object is along near-parallel pads; a slide along one chain can."""
    model = KinematicModel()
    start = FingerState(0.09, 0.10, 0)
    for chain in (Mode.SLIDE_RIGHT, Mode.SLIDE_LEFT):
        for creep in (0.0, -0.2):
            moved = (FingerState(0.09 + creep * 0.012, 0.112, 0) if chain is Mode.SLIDE_RIGHT
                     else FingerState(0.102, 0.10 + creep * 0.012, 0))
            c = model.configuration(moved, chain)
            found = state_from_angles(model, chain, start, (c.theta_left_rad, c.theta_right_rad), creep)
            assert found is not None
            assert found.d_left_m == pytest.approx(moved.d_left_m, abs=1e-6)
            assert found.d_right_m == pytest.approx(moved.d_right_m, abs=1e-6)


def _hidden(hand: SimHand, hide_from_s: float, hide_to_s: float):  # type: ignore[no-untyped-def]
    """The truth stand-in, blind between two times."""
    see = truth(hand, 0.0002)

    def perceive(obs: Observation) -> MarkerObservation | None:
        return None if hide_from_s <= obs.t_s < hide_to_s else see(obs)

    return perceive


def test_a_hidden_marker_is_predicted_for_at_most_a_second_and_the_samples_say_so(
        monkeypatch: pytest.MonkeyPatch) -> None:
    no_render(monkeypatch)
    problem = load_problems("problems/table2_task1.toml")[2]
    hand = SimHand(problem, Faults(), CameraSettings(drop_rate=0.0))
    result = run(Ibvs.for_problem(problem), hand, problem, seed=3, perceive=_hidden(hand, 1.0, 4.0))
    assert result.status is RunStatus.REACHED, result.message
    predicted = [s for s in result.samples if s.note is not None and s.note.object_predicted is not None]
    assert predicted, "the servo decided on predictions while the marker was hidden"
    first_wanted = min(s.t_s for s in predicted)
    assert all(1.0 <= s.t_s < 4.0 for s in predicted)
    assert max(s.t_s for s in predicted) - first_wanted <= IbvsParams().predict_s + 1e-9
    for s in predicted:  # the prediction is the model's pose at the encoders: close to the truth
        assert s.object_true is not None and s.note is not None and s.note.object_predicted is not None
        assert s.note.object_predicted.distance_to(s.object_true) < 0.004
    data = run_to_json(result, problem.name)
    marked = [s for s in data["samples"] if s["object_predicted"] is not None]
    assert len(marked) == len(predicted) and all(s["object_measured"] is None for s in marked)


def test_the_papers_servo_never_predicts_and_gives_up_on_a_hidden_marker(monkeypatch: pytest.MonkeyPatch) -> None:
    no_render(monkeypatch)
    problem = load_problems("problems/table2_task1.toml")[2]
    hand = SimHand(problem, Faults(), CameraSettings(drop_rate=0.0))
    params = IbvsParams(servo="paper", max_missed_frames=15)
    result = run(Ibvs.for_problem(problem, params), hand, problem, seed=3, perceive=_hidden(hand, 1.0, 4.0))
    assert not any(s.note is not None and s.note.object_predicted is not None for s in result.samples)
    assert result.status is RunStatus.LOST_MARKER and math.isfinite(result.metrics.time_s)
    assert np.isfinite(result.samples[-1].theta_left_rad)


def test_the_goal_is_reached_on_two_frames_that_agree_not_on_one() -> None:
    """Under occlusion one stray detection can be millimetres off (set E1, pair 17, with 1 Hz / 1 s / 10 %
    occlusion: 3.1 mm off, 0.15 mm from the goal, and replan ended 2.3 mm away); the servo waits for the
    next frame, and a predicted pose never says the goal is reached."""
    problem = load_problem("problems/fig5.toml")
    servo = Servo.for_problem(problem, IbvsParams())
    goal = servo.core.final_pose(servo.goal, servo.goal.chain or Mode.SLIDE_RIGHT)
    assert goal is not None

    def frame(dx_m: float, predicted: bool = False) -> Measurement:
        pose = ObjectPose(goal.x_m + dx_m, goal.y_m, goal.yaw_rad)
        return Measurement(0.0, pose, servo.core.features_of(pose),
                           servo.goal.state.quarter_turns % 4, servo.goal.chain or Mode.SLIDE_RIGHT,
                           servo.goal.state, 0.0, 0.0, predicted=predicted)

    state = ServoState(Phase.MEASURE, (Friction.HIGH, Friction.LOW), Mode.SLIDE_RIGHT, 0.0)
    state, confirmed = servo._confirm_goal(state, frame(0.0002))
    assert not confirmed and state.goal_check is not None
    moved, confirmed = servo._confirm_goal(state, frame(-0.0002))  # 0.4 mm from the first: a new first
    assert not confirmed and moved.goal_check is not None and moved.goal_check != state.goal_check
    state, confirmed = servo._confirm_goal(moved, frame(-0.0001))
    assert confirmed and state.goal_check is None
    away, confirmed = servo._confirm_goal(replace(state, goal_check=(goal.x_m, goal.y_m)), frame(0.003))
    assert confirmed and away.goal_check is None  # not at the goal: decided on as before
    assert servo.at_goal(frame(0.0, predicted=True)) is None
    on_a_prediction = position_step(servo.core, state, frame(0.0, predicted=True), servo.goal)
    assert on_a_prediction.verdict is not Verdict.REACHED
    assert position_step(servo.core, state, frame(0.0), servo.goal).verdict is Verdict.REACHED


def test_a_last_approach_re_seat_is_a_fresh_try_for_the_stall_window() -> None:
    """Each re-seat of the last approach lands anew (about one in five within the window under the
    hardware faults); the stall window ended hybrid's runs between tries, 1 to 2 cm from the goal after
    an escape, where set F (pair seed 99848) lost 13 of 30. A try now counts as progress."""
    problem = load_problem("problems/fig5.toml")
    servo = Servo.for_problem(problem, IbvsParams())
    core = servo.core
    g_x, g_y = goal_on(core, Mode.SLIDE_RIGHT), goal_on(core, Mode.SLIDE_LEFT)
    assert g_x is not None and g_y is not None
    here = FingerState(g_x.d_left_m + 0.003, g_y.d_right_m, g_x.quarter_turns)  # set up to re-seat onto y
    pose = core.model.configuration(here, Mode.SLIDE_RIGHT).object
    chain = core.model.chain(here, Mode.SLIDE_RIGHT)
    m = Measurement(0.0, pose, core.features_of(pose), here.quarter_turns % 4, Mode.SLIDE_RIGHT, here,
                    float(chain.theta_left), float(chain.theta_right))
    state = ServoState(Phase.MEASURE, (Friction.HIGH, Friction.LOW), Mode.SLIDE_RIGHT, 0.0, iteration=30,
                       best_iteration=10, size=SizeEstimate(core.model.obj))
    decision = finish_step(core, state, m)
    assert decision is not None and decision.motion is not None
    assert decision.motion.mode is Mode.SLIDE_LEFT and decision.motion.driver is None  # the re-seat itself
    assert decision.state.finish_tries == 1 and decision.state.best_iteration == 30
