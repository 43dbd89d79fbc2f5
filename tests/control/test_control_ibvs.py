"""IBVS (vfopt/control/ibvs.py): the law, the slide selection, the servo's endings."""

from __future__ import annotations

import math

import numpy as np
import pytest
from standin_perception import no_render, truth

from vfopt.backends import Command, Finger, Observation
from vfopt.control.base import ControlOutput, Feedback, Verdict
from vfopt.control.ibvs import Ibvs, IbvsParams
from vfopt.control.motion import Motion, Origin
from vfopt.control.orientation import RollStaging, staging_states
from vfopt.control.recovery import route_motion
from vfopt.control.servo import Servo
from vfopt.control.servo_state import Measurement, Phase, ServoState, Target
from vfopt.control.slides import quarter_turns_from, select_slide, velocity_reference
from vfopt.errors import ConfigError
from vfopt.execution import RunStatus, run
from vfopt.model import Action, FingerState, KinematicModel, Mode, ObjectPose, kinematics
from vfopt.model.roll import roll_feasible
from vfopt.problem import load_problem, load_problems
from vfopt.sim import CameraSettings, Faults, SimHand
from vfopt.vision import Camera, interaction_matrix

MODEL = KinematicModel()
FIG5 = load_problem("problems/fig5.toml")
STATE = FingerState(0.09, 0.10, 0)


def test_velocity_reference_is_minus_lambda_pinv_l_e() -> None:
    camera = Camera()
    L = interaction_matrix(camera)
    e = np.array([12.0, -7.0, 0.05])
    v = velocity_reference(L, e, 0.5)
    assert np.allclose(v, -0.5 * np.linalg.pinv(L) @ e)
    assert np.allclose(L @ v, -0.5 * e)  # the features move back along the error


def sliding_velocity(mode: Mode, state: FingerState, delta: float) -> np.ndarray:
    """(dx, dy) of the object for a slide of ``delta`` on ``mode`` (finite difference of the chain)."""
    if mode is Mode.SLIDE_RIGHT:
        moved = FingerState(state.d_left_m, state.d_right_m + delta, state.quarter_turns)
    else:
        moved = FingerState(state.d_left_m + delta, state.d_right_m, state.quarter_turns)
    a, b = MODEL.configuration(state, mode).object, MODEL.configuration(moved, mode).object
    return np.array([b.x_m - a.x_m, b.y_m - a.y_m])


@pytest.mark.parametrize(("mode", "sign", "action"), [
    (Mode.SLIDE_RIGHT, 1, Action.RIGHT_SLIDE_UP), (Mode.SLIDE_RIGHT, -1, Action.RIGHT_SLIDE_DOWN),
    (Mode.SLIDE_LEFT, 1, Action.LEFT_SLIDE_UP), (Mode.SLIDE_LEFT, -1, Action.LEFT_SLIDE_DOWN),
])
def test_the_slide_whose_predicted_velocity_is_closest_to_v_ref_wins(mode: Mode, sign: int, action: Action) -> None:
    """``v_ref`` is what the slide itself must do (the servo takes the re-seat jump out first)."""
    seat = Mode.SLIDE_RIGHT
    v_ref = sliding_velocity(mode, STATE, sign * 0.001)  # exactly what that slide does
    for rule in ("paper", "decompose"):
        choice = select_slide(MODEL, STATE, seat, v_ref, rule=rule)
        assert choice is not None and choice.mode is mode and choice.action is action
        assert choice.driver is {Action.RIGHT_SLIDE_UP: Finger.LEFT, Action.RIGHT_SLIDE_DOWN: Finger.RIGHT,
                                 Action.LEFT_SLIDE_UP: Finger.RIGHT, Action.LEFT_SLIDE_DOWN: Finger.LEFT}[action]
        sliding = choice.predicted_velocity - choice.jump
        assert np.allclose(sliding, v_ref, rtol=0.05, atol=2e-5)  # a linearised prediction of a 1 mm slide
        d = choice.target.d_right_m - STATE.d_right_m if mode is Mode.SLIDE_RIGHT else (
            choice.target.d_left_m - STATE.d_left_m)
        assert d == pytest.approx(sign * 0.001, rel=0.05)


def test_the_prediction_uses_the_models_jacobian() -> None:
    """J theta_dot of the chosen slide agrees with the chain's finite difference (object_jacobian)."""
    for mode in (Mode.SLIDE_RIGHT, Mode.SLIDE_LEFT):
        sol = MODEL.chain(STATE, mode)
        jac = kinematics.object_jacobian(MODEL.hand, MODEL.obj, mode, sol, STATE.d_left_m, STATE.d_right_m, 0)[:2]
        h = 1e-6
        stick = (lambda s: float(s.theta_left)) if mode is Mode.SLIDE_RIGHT else (lambda s: float(s.theta_right))
        moved = (FingerState(STATE.d_left_m, STATE.d_right_m + h, 0) if mode is Mode.SLIDE_RIGHT
                 else FingerState(STATE.d_left_m + h, STATE.d_right_m, 0))
        dtheta = stick(MODEL.chain(moved, mode)) - stick(sol)
        assert np.allclose(jac * dtheta, sliding_velocity(mode, STATE, h), atol=1e-10)


def test_a_slide_never_leaves_the_believed_workspace() -> None:
    edge = FingerState(0.09, 0.1295, 0)
    choice = select_slide(MODEL, edge, Mode.SLIDE_RIGHT, np.array([-0.02, 0.02]), modes=(Mode.SLIDE_RIGHT,))
    if choice is not None:
        assert MODEL.is_feasible(choice.target, Mode.SLIDE_RIGHT)
        assert choice.target.d_right_m <= MODEL.hand.travel_max_m


def test_the_label_comes_from_the_yaw_relative_to_the_sticking_finger() -> None:
    for k in range(4):
        config = MODEL.configuration(FingerState(0.09, 0.10, k), Mode.SLIDE_RIGHT)
        assert quarter_turns_from(config.object.yaw_rad, config.theta_left_rad) == k


def test_staging_states_are_deep_inside_the_roll_region() -> None:
    states = staging_states(MODEL, True, 0, 0.003, 0.002)
    assert len(states) > 0
    assert roll_feasible(MODEL.hand, MODEL.obj, True, states[:, 0], states[:, 1], 0).all()
    assert roll_feasible(MODEL.hand, MODEL.obj, True, states[:, 0] + 0.003, states[:, 1], 0).all()
    assert (states[:, 1] - states[:, 0]).min() > 0.02  # a CCW roll fits where the fingers lean far left


def test_a_step_is_pure(monkeypatch: pytest.MonkeyPatch) -> None:
    no_render(monkeypatch)
    ibvs = Ibvs.for_problem(FIG5)
    with SimHand(FIG5, Faults.none(), CameraSettings(drop_rate=0.0)) as hand:
        obs = hand.reset(0)
        obs = hand.step(Command(capture=True), 0.2)
        feedback = Feedback(obs, truth(hand, 0.0)(obs))
        state = ibvs.start(feedback)
        first = ibvs.step(state, feedback)
        second = ibvs.step(state, feedback)
    assert first.command == second.command and first.state == second.state
    assert state.phase is Phase.MEASURE and first.state.phase is Phase.MOVE


@pytest.mark.parametrize(("path", "case"), [("problems/fig5.toml", 0), ("problems/table2_task3.toml", 2)])
def test_ibvs_reaches_the_goal_on_the_simulator(path: str, case: int, monkeypatch: pytest.MonkeyPatch) -> None:
    no_render(monkeypatch)
    problem = load_problems(path)[case]
    hand = SimHand(problem, Faults(), CameraSettings())
    result = run(Ibvs.for_problem(problem), hand, problem, seed=1, perceive=truth(hand))
    assert result.status is RunStatus.REACHED, result.message
    assert result.metrics.position_error_m <= 0.001
    assert result.metrics.switches >= 1


def test_no_marker_ends_the_run_as_lost_marker(monkeypatch: pytest.MonkeyPatch) -> None:
    no_render(monkeypatch)
    hand = SimHand(FIG5, Faults(), CameraSettings())
    result = run(Ibvs.for_problem(FIG5), hand, FIG5, perceive=lambda obs: None)
    assert result.status is RunStatus.LOST_MARKER
    frames = IbvsParams().max_missed_frames
    assert f"no marker in {frames} consecutive frames" in result.message
    assert frames / 30.0 <= result.metrics.time_s < frames / 30.0 + 2.0 and len(result.samples) > 10


def test_no_frames_at_all_end_the_run_as_lost_marker() -> None:
    hand = SimHand(FIG5, Faults())  # no camera
    result = run(Ibvs.for_problem(FIG5), hand, FIG5, perceive=lambda obs: None)
    assert result.status is RunStatus.LOST_MARKER and "no camera frame for 2 s" in result.message


def test_a_goal_out_of_reach_within_the_caps_is_not_reached(monkeypatch: pytest.MonkeyPatch) -> None:
    no_render(monkeypatch)
    hand = SimHand(FIG5, Faults(), CameraSettings())
    ibvs = Ibvs.for_problem(FIG5, IbvsParams(max_iterations=3))
    result = run(ibvs, hand, FIG5, perceive=truth(hand))
    assert result.status is RunStatus.NOT_REACHED and "iteration cap of 3" in result.message


class _StuckHand:
    """A simulated hand whose motors ignore every command (they only hold): nothing ever moves."""

    def __init__(self, hand: SimHand) -> None:
        self.hand, self.name, self.deterministic = hand, "stuck", True

    def open(self) -> None:
        self.hand.open()

    def close(self) -> None:
        self.hand.close()

    def __enter__(self) -> _StuckHand:
        self.hand.open()
        return self

    def __exit__(self, *exc: object) -> None:
        self.hand.close()

    def reset(self, seed: int | None = None) -> Observation:
        return self.hand.reset(seed)

    def step(self, command: Command, duration_s: float) -> Observation:
        return self.hand.step(Command(*command.friction, capture=command.capture), duration_s)

    def true_pose(self) -> ObjectPose:
        return self.hand.true_pose()


def test_no_progress_ends_the_run_as_stalled(monkeypatch: pytest.MonkeyPatch) -> None:
    no_render(monkeypatch)
    sim = SimHand(FIG5, Faults(), CameraSettings())
    ibvs = Ibvs.for_problem(FIG5, IbvsParams(stall_iterations=4))
    result = run(ibvs, _StuckHand(sim), FIG5, perceive=truth(sim))
    assert result.status is RunStatus.STALLED and "no progress toward the goal over 4 iterations" in result.message
    assert result.samples[-1].theta_left_rad == pytest.approx(result.samples[0].theta_left_rad, abs=0.1)


def test_verdicts_say_whether_they_end_the_run() -> None:
    assert not Verdict.CONTINUE.final and Verdict.REACHED.final and Verdict.LOST_MARKER.final
    assert math.isfinite(IbvsParams().gain)


_ROLL_MOTION = RollStaging.roll_motion


def _roll_starts(monkeypatch: pytest.MonkeyPatch) -> list[tuple[float, float, bool]]:
    """Record, for every roll the servo commands, its distance to the extreme staging pose, the time, and
    whether the object was at least as far out as that pose (:meth:`RollStaging.as_extreme`)."""
    starts: list[tuple[float, float, bool]] = []
    original = _ROLL_MOTION  # not the last test's recorder: each run records into its own list only

    def recording(self: RollStaging, m: Measurement, ccw: bool) -> Motion:
        extreme = self.staging(m, ccw)
        assert extreme is not None
        here = self.model.configuration(extreme, m.seat).object if self.model.is_feasible(extreme, m.seat) else None
        distance = math.inf if here is None else m.pose.distance_to(here)
        starts.append((distance, m.t_s, self.as_extreme(m, extreme, ccw)))
        return original(self, m, ccw)

    monkeypatch.setattr(RollStaging, "roll_motion", recording)
    return starts


@pytest.mark.parametrize("case", [1, 3])
def test_the_papers_rule_rolls_at_the_extreme_and_first_fit_rolls_sooner(
        case: int, monkeypatch: pytest.MonkeyPatch) -> None:
    """Table II task 3 (2.0 cm believed, 2.5 cm true): pairs that ended at a joint limit with the
    paper's rule before re-seats allowed for 2.5 x the believed angle change. The servo stays on the
    believed model (the rule is under test, not the size adaptation: on the 2.5 cm model these pairs'
    extreme staging states lie by the travel's end, where the approach stalls and rolls nearer)."""
    no_render(monkeypatch)
    problem = load_problems("problems/table2_task3.toml")[case]
    results = {}
    for rule in ("extreme", "first-fit"):
        starts = _roll_starts(monkeypatch)
        hand = SimHand(problem, Faults(), CameraSettings())
        believed = Ibvs(Servo.for_problem(problem, IbvsParams(roll_at=rule)))
        result = run(believed, hand, problem, seed=7, perceive=truth(hand))
        assert result.status is RunStatus.REACHED, (rule, result.message)
        assert starts, rule
        results[rule] = (result, starts)
    extreme_starts = results["extreme"][1]
    # at the extreme staging state, or at least as far out that way as it (set F pair 12, session 9: the
    # roll fitted 9 mm from that state, the object as far right, and the approach went on until it stalled)
    distance, _, as_far_out = extreme_starts[0]
    assert distance <= IbvsParams().extreme_tolerance_m or as_far_out
    first_fit_starts = results["first-fit"][1]
    assert first_fit_starts[0][1] < extreme_starts[0][1]  # it rolled sooner
    assert results["first-fit"][0].metrics.path_length_m < results["extreme"][0].metrics.path_length_m


def test_an_unknown_roll_rule_is_refused() -> None:
    with pytest.raises(ConfigError, match="roll_at"):
        IbvsParams(roll_at="soonest")
    with pytest.raises(ConfigError, match="extreme_tolerance_m"):
        IbvsParams(extreme_tolerance_m=0.0)


@pytest.mark.parametrize(("path", "case"), [("problems/table2_task1.toml", 4), ("problems/table2_task2.toml", 4)])
def test_a_goal_near_the_joint_limits_is_reached_by_a_route(path: str, case: int,
                                                            monkeypatch: pytest.MonkeyPatch) -> None:
    """Goals where the greedy law swung between escapes until it stalled (Table II tasks 1 and 2, pair 5):
    past the dead end the servo follows the safe order of slides (route_motion) to the goal.

    Three seeds, two of which must reach by a route: one seeded run is one path through the
    faults, and any change to the loop's timing (one more frame waited) draws another (with the
    goal confirmed on a second frame, seeds 100-111 reach 11/12 and 10/12, as without)."""
    no_render(monkeypatch)
    problem = load_problems(path)[case]
    origins: list[Origin] = []
    original = Ibvs.step

    def recording(self: Ibvs, state: ServoState, feedback: Feedback) -> ControlOutput[ServoState]:
        out = original(self, state, feedback)
        if out.state.progress is not None and out.state.progress is not state.progress:
            origins.append(out.state.progress.motion.origin)
        return out

    monkeypatch.setattr(Ibvs, "step", recording)
    law_to_the_end = IbvsParams(finish_m=0.0)  # (the last approach would take over near the goal)
    by_route = []
    for seed in (101 + case, 102 + case, 103 + case):
        origins.clear()
        hand = SimHand(problem, Faults(), CameraSettings())
        result = run(Ibvs.for_problem(problem, law_to_the_end), hand, problem, seed=seed, perceive=truth(hand))
        by_route.append(result.status is RunStatus.REACHED and Origin.ROUTE in origins)
    assert sum(by_route) >= 2, by_route


def test_no_route_to_a_state_with_another_label() -> None:
    core = Ibvs.for_problem(FIG5).core
    pose = MODEL.configuration(STATE, Mode.SLIDE_RIGHT)
    m = Measurement(0.0, pose.object, np.zeros(3), 0, Mode.SLIDE_RIGHT, STATE, pose.theta_left_rad,
                    pose.theta_right_rad)
    other_label = Target(FingerState(0.10, 0.10, 1), None, 0.001)
    assert route_motion(core, m, other_label) is None
    same_label = Target(FingerState(0.10, 0.11, 0), None, 0.001)
    move = route_motion(core, m, same_label)
    assert move is not None and move.origin is Origin.ROUTE and move.label.endswith("-route")


@pytest.mark.parametrize("patience", [IbvsParams().stall_iterations, IbvsParams().extreme_patience])
def test_when_the_extreme_position_is_out_of_reach_the_servo_rolls_where_it_fits(
        patience: int, monkeypatch: pytest.MonkeyPatch) -> None:
    """Fig. 4 with the paper's rule: the approach to the extreme stalls 2 cm short, where the roll
    does not fit; the servo then rolls at the nearest place where it does, not end the run. With
    the default patience (``IbvsParams.extreme_patience``, shorter than the stall window) it rolls
    before that, at the first place where the roll fits once the approach has stopped getting closer
    (since session 9), and gives nothing up."""
    no_render(monkeypatch)
    problem = load_problem("problems/fig4.toml")
    abandoned: list[tuple[bool, int]] = []
    original = Ibvs.step

    def recording(self: Ibvs, state: ServoState, feedback: Feedback) -> ControlOutput[ServoState]:
        out = original(self, state, feedback)
        if out.state.extreme_abandoned is not None:
            abandoned.append(out.state.extreme_abandoned)
        return out

    monkeypatch.setattr(Ibvs, "step", recording)
    hand = SimHand(problem, Faults(), CameraSettings())
    params = IbvsParams(extreme_patience=patience)
    result = run(Ibvs.for_problem(problem, params), hand, problem, seed=0, perceive=truth(hand))
    assert result.status is RunStatus.REACHED, result.message
    assert bool(abandoned) is (patience >= params.stall_iterations)


@pytest.mark.parametrize(("case", "where"), [
    pytest.param(20, "at the end of the left finger's travel"),
    pytest.param(14, "0.87 deg from the right finger's joint limit")])
def test_a_goal_inside_the_servos_margins_is_still_reached(case: int, where: str,
                                                           monkeypatch: pytest.MonkeyPatch) -> None:
    """random100-21 and -15 put the goal closer to the travel's end or a joint limit than the
    margins slides keep; the greedy law stalled 1 mm short, a route ends on the goal. random100-15 stalled
    again (1.48 cm short) once the plant sized the creep on the slide it really makes (session 8), and
    reaches on all four seeds since IBVS starts a stalled approach afresh (``IbvsParams.approach_restarts``)."""
    no_render(monkeypatch)
    problem = load_problems("problems/random100.toml")[case]
    for seed in range(4):
        hand = SimHand(problem, Faults(), CameraSettings())
        result = run(Ibvs.for_problem(problem, IbvsParams(roll_at="first-fit")), hand, problem, seed=seed,
                     perceive=truth(hand, seed=seed))
        assert result.status is RunStatus.REACHED, (where, seed, result.message)


@pytest.mark.parametrize(("path", "case", "seat"), [("problems/random100.toml", 82, Mode.SLIDE_LEFT),
                                                    ("problems/fig5.toml", 0, Mode.SLIDE_RIGHT),
                                                    ("problems/table2_task3.toml", 3, Mode.SLIDE_RIGHT)])
def test_the_servo_finds_the_pad_the_object_starts_flush_on(path: str, case: int, seat: Mode,
                                                            monkeypatch: pytest.MonkeyPatch) -> None:
    """random100-83 starts flush on the right pad (slide-on-left chain); guessing the left pad made the
    first friction command re-seat the object into a joint limit. Task 3 has the wrong object size."""
    no_render(monkeypatch)
    problem = load_problems(path)[case]
    with SimHand(problem, Faults(), CameraSettings(drop_rate=0.0)) as hand:
        hand.reset(0)
        obs = hand.step(Command(capture=True), 0.2)
        marker = truth(hand, 0.0)(obs)
    assert marker is not None
    assert Ibvs.for_problem(problem).core.infer_seat(marker, obs) is seat
    hand = SimHand(problem, Faults(), CameraSettings())
    servo = Ibvs.for_problem(problem, IbvsParams(roll_at="first-fit"))
    result = run(servo, hand, problem, seed=1, perceive=truth(hand))
    assert result.status is RunStatus.REACHED, result.message


@pytest.mark.parametrize(("path", "case"), [("problems/table2_task1.toml", 4), ("problems/table2_task2.toml", 4),
                                           ("problems/fig4.toml", 0)])
def test_the_papers_servo_makes_no_route_or_escape_moves(path: str, case: int,
                                                         monkeypatch: pytest.MonkeyPatch) -> None:
    """``--servo paper``: the law, the slide selection and the paper's orientation rule only. On the goals
    where vfopt's servo follows routes (tasks 1 and 2, pair 5: see the route test above) or rolls at the
    nearest fit, the paper's makes none of those moves, whatever its ending."""
    no_render(monkeypatch)
    problem = load_problems(path)[case]
    origins: list[Origin] = []
    abandoned: list[object] = []
    original = Ibvs.step

    def recording(self: Ibvs, state: ServoState, feedback: Feedback) -> ControlOutput[ServoState]:
        out = original(self, state, feedback)
        if out.state.progress is not None and out.state.progress is not state.progress:
            origins.append(out.state.progress.motion.origin)
        if out.state.extreme_abandoned is not None:
            abandoned.append(out.state.extreme_abandoned)
        return out

    monkeypatch.setattr(Ibvs, "step", recording)
    hand = SimHand(problem, Faults(), CameraSettings())
    run(Ibvs.for_problem(problem, IbvsParams(servo="paper")), hand, problem, seed=101 + case, perceive=truth(hand))
    assert origins and set(origins) == {Origin.LAW} and not abandoned


def test_where_no_slide_leads_to_the_extreme_roll_position_ibvs_rolls_where_it_fits_nearest() -> None:
    """Set E1's task 3 pair 1 under hardware faults (run seed 6462): after the first slide the object sits at
    the end of the left finger's travel, and no slide moves it toward the extreme position where the paper
    rolls. IBVS ended there ("no slide moves the object toward the ccw roll's staging position"); now it
    rolls at the nearest place where the roll fits, as it does where the approach stalls, and reaches."""
    from dataclasses import replace

    from task3_pairs import later_pair

    import vfopt.control.orientation as orientation
    from vfopt.execution import RunStatus, run
    from vfopt.sim import CameraSettings, SimHand
    from vfopt.sim.faults import fault_preset

    problem = later_pair("E1", 1)
    abandoned = []
    original = orientation._toward_roll

    def recording(core, rolls, state, m, ccw):  # type: ignore[no-untyped-def]
        if state.extreme_abandoned is not None:
            abandoned.append(state.iteration)
        return original(core, rolls, state, m, ccw)

    orientation._toward_roll = recording  # type: ignore[assignment]
    try:
        hand = SimHand(problem, fault_preset("hardware"), CameraSettings())
        result = run(Ibvs.for_problem(problem, replace(IbvsParams(), roll_at="extreme")), hand, problem, seed=6462)
    finally:
        orientation._toward_roll = original  # type: ignore[assignment]
    assert abandoned, "the extreme position was never given up: the case tests nothing"
    assert result.status is RunStatus.REACHED, result.message


@pytest.mark.parametrize(("name", "case", "seed", "toward"), [("K", 18, 49201, "the goal"),
                                                                ("F", 28, 36867, "ccw roll's staging position")])
def test_where_an_approach_stalls_ibvs_starts_it_afresh(name: str, case: int, seed: int, toward: str) -> None:
    """Task 3 pairs under hardware faults. Set K's pair 18: the goal puts the right finger a few degrees
    from its joint limit, re-seats there are refused, and the route's returns (re-seat a centimetre
    back, slide on) land the sticking contact millimetres off; the first stall window ended the run
    1.2 cm from the goal. Set F's pair 28: the nearest states where the second ccw roll fits put the
    left finger near its limit, and the law and the escapes took the object to and fro until the
    approach stalled 1.8 cm from it. With fresh approaches (``IbvsParams.approach_restarts``) both reach."""
    from dataclasses import replace

    from task3_pairs import later_pair

    from vfopt.sim.faults import fault_preset

    problem = later_pair(name, case)
    results = {}
    for restarts in (0, IbvsParams().approach_restarts):
        hand = SimHand(problem, fault_preset("hardware"), CameraSettings())
        params = replace(IbvsParams(), approach_restarts=restarts)
        results[restarts] = run(Ibvs.for_problem(problem, params), hand, problem, seed=seed)
    stalled = results[0]  # the old servo's end: the case tests something
    assert stalled.status is RunStatus.STALLED and f"toward {toward}" in stalled.message, stalled.message
    restarted = results[IbvsParams().approach_restarts]
    assert restarted.status is RunStatus.REACHED, restarted.message


def test_a_negative_number_of_restarts_is_refused() -> None:
    with pytest.raises(ConfigError, match="approach_restarts"):
        IbvsParams(approach_restarts=-1)



def test_a_stalled_approach_is_decided_again_afresh_until_the_restarts_are_used() -> None:
    """``ibvs._afresh`` on its own: a stall is decided again on a fresh stall window and no route, counted
    in ``goal_index``, up to the restarts (the seeded runs above depend on every part of the servo)."""
    from dataclasses import replace

    from vfopt.control.ibvs import _afresh
    from vfopt.control.servo_state import Decision

    problem = load_problems("problems/table2_task3.toml")[0]
    servo = Ibvs.for_problem(problem, replace(IbvsParams(), approach_restarts=2)).servo
    seen: list[ServoState] = []

    def stalls(state: ServoState) -> Decision:
        seen.append(state)
        return Decision.end(Verdict.STALLED, replace(state, target_key=("staging",)), "no progress toward it")

    state = replace(ServoState(Phase.MEASURE, Mode.ROTATE.friction, Mode.SLIDE_RIGHT, 0.0), target_key=("staging",))
    first = _afresh(servo, state, stalls)
    assert first.verdict is Verdict.STALLED and len(seen) == 2  # decided again once, and stalled again
    assert seen[1].goal_index == 1 and seen[1].target_key == () and seen[1].routed is None
    last = _afresh(servo, replace(state, goal_index=2), stalls)
    assert last.verdict is Verdict.STALLED and len(seen) == 3  # the restarts used: the stall ends the run
