"""Where the servo rolls (vfopt/control/orientation.py) and the slides back into the travel
(vfopt/control/recovery.py), decided on measurements built from the model (no run)."""

from __future__ import annotations

import math

import pytest

import vfopt.control.law as law
import vfopt.control.orientation as orientation
from vfopt.control.ibvs import Ibvs, IbvsParams
from vfopt.control.motion import roll_seat
from vfopt.control.recovery import sliding_back
from vfopt.control.servo import Servo
from vfopt.control.servo_params import ServoKind
from vfopt.control.servo_state import Decision, Measurement, Phase, ServoState, Target
from vfopt.model import Action, FingerState, Mode
from vfopt.model.state import Friction, ObjectPose
from vfopt.problem import load_problem

FIG5 = load_problem("problems/fig5.toml")  # the 2.5 cm cube, its model exact
CCW = True  # a label error of one quarter turn: a ccw roll, staged at the leftmost place where it fits


def _servo(params: IbvsParams | None = None) -> Servo:
    return Ibvs.for_problem(FIG5, params).servo


def _measured(servo: Servo, state: FingerState, seat: Mode, contacts: FingerState | None = None) -> Measurement:
    """The measurement of an object at ``contacts`` (default ``state``) on ``seat``'s chain, ``state`` the
    estimate clamped into the travel, the encoders at the model's angles there."""
    model = servo.model
    at = model.chain(contacts or state, seat)
    clamped = model.chain(state, seat)
    pose = ObjectPose(float(at.x), float(at.y), float(at.yaw))
    return Measurement(0.0, pose, servo.core.features_of(pose), state.quarter_turns % 4, seat, state,
                       float(clamped.theta_left), float(clamped.theta_right), unclamped=contacts)


def _idle(seat: Mode) -> ServoState:
    return ServoState(Phase.MEASURE, (Friction.HIGH, Friction.HIGH), seat, 0.0)


def _rolls(decision: Decision) -> bool:
    return decision.motion is not None and decision.motion.is_roll


AS_FAR_LEFT = FingerState(0.0855, 0.1225, 0)
"""A state where the ccw roll fits (with the clearance), 2 mm further left than the extreme staging
state (0.091, 0.125) but 7.5 mm from it across the grasp."""


def test_the_extreme_rule_rolls_where_the_object_is_as_far_out_as_the_extreme_position() -> None:
    servo = _servo()
    seat = roll_seat(CCW)
    m = _measured(servo, AS_FAR_LEFT, seat)
    staging = servo.rolls.staging(m, CCW)
    assert staging is not None and staging != AS_FAR_LEFT
    extreme = servo.core.pose_on(staging, seat)
    assert extreme is not None and m.pose.distance_to(extreme) > 3 * IbvsParams().extreme_tolerance_m
    assert m.pose.x_m <= extreme.x_m + 1e-9 and servo.rolls.roll_ready(m, CCW)
    assert servo.rolls.as_extreme(m, staging, CCW)
    assert _rolls(servo.fix_label(_idle(seat), m, 1))  # before: a slide on toward the staging state
    # the paper's servo keeps the paper's rule: to within the tolerance of the extreme position
    paper = _servo(IbvsParams(servo=ServoKind.PAPER))
    assert not _rolls(paper.fix_label(_idle(seat), _measured(paper, AS_FAR_LEFT, seat), 1))


RIGHT = FingerState(0.069, 0.103, 0)
"""A state of the staging grid, 1.5 cm right of its leftmost state."""


def test_a_roll_ready_state_to_the_right_of_the_extreme_is_not_as_extreme(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setattr(orientation, "dead_end", lambda *args: False)  # (a way on to the extreme)
    servo = _servo()
    seat = roll_seat(CCW)
    m = _measured(servo, RIGHT, seat)
    staging = servo.rolls.staging(m, CCW)
    assert staging is not None and servo.rolls.roll_ready(m, CCW)
    assert not servo.rolls.as_extreme(m, staging, CCW)
    assert not _rolls(servo.fix_label(_idle(seat), m, 1))  # it heads on for the extreme


def test_after_the_patience_without_progress_the_extreme_rule_rolls_where_the_roll_fits(
        monkeypatch: pytest.MonkeyPatch) -> None:
    """Set E1 pair 8 (session 9): the approach to the extreme was at a place where the roll fits 8
    iterations after its last progress, swung between slides and escapes for 4 more, and stalled
    where it did not fit; it reaches when it rolls there."""
    monkeypatch.setattr(orientation, "dead_end", lambda *args: False)  # (a way on to the extreme)
    servo = _servo()
    seat = roll_seat(CCW)
    m = _measured(servo, RIGHT, seat)
    patience = IbvsParams().extreme_patience
    key = ("staging", CCW, 0, False)

    def waited(iterations: int) -> ServoState:
        return ServoState(Phase.MEASURE, (Friction.HIGH, Friction.HIGH), seat, 0.0, iteration=20, target_key=key,
                          best_error_m=0.001, best_iteration=20 - iterations)

    assert not _rolls(servo.fix_label(waited(patience - 1), m, 1))
    assert _rolls(servo.fix_label(waited(patience), m, 1))
    paper = _servo(IbvsParams(servo=ServoKind.PAPER))
    assert not _rolls(paper.fix_label(waited(patience), _measured(paper, RIGHT, seat), 1))


def test_patience_is_a_positive_count() -> None:
    from vfopt.errors import ConfigError

    with pytest.raises(ConfigError, match="extreme_patience"):
        IbvsParams(extreme_patience=0)


def test_a_sliding_contact_measured_beyond_the_travel_is_slid_back() -> None:
    """Set F pair 9 (session 9): the left contact measured 4.5 mm below the travel on the slide-on-left
    chain. The slip budget was checked from there with the fingers predicted from the estimate
    clamped to the travel's end, so every slide back looked as if it began past the left finger's
    joint limit: "no slide ... moves the object toward" the target, and the run stalled."""
    servo = _servo()
    seat = Mode.SLIDE_LEFT
    estimate = FingerState(0.065, 0.096, 0)  # the travel's end
    contacts = FingerState(0.0605, 0.096, 0)
    theta_there = math.degrees(float(servo.model.chain(contacts, seat).theta_left))
    assert theta_there > math.degrees(servo.model.hand.left_range.max_rad)  # where the old check put it
    m = _measured(servo, estimate, seat, contacts)
    assert m.beyond_travel_m == pytest.approx(0.0045)
    inside = sliding_back(m)
    assert inside is not None and inside.unclamped is None and inside.estimate == estimate
    target = Target(FingerState(0.075, 0.096, 0), None, 0.001)
    decision = law.position_step(servo.core, _idle(seat), m, target)
    assert decision.motion is not None, decision.message  # before: stalled, no slide offered
    assert decision.motion.mode is seat and decision.motion.action is Action.LEFT_SLIDE_UP  # back inside


def test_a_sticking_contact_beyond_the_travel_is_left_to_the_creep_back() -> None:
    servo = _servo()
    seat = Mode.SLIDE_RIGHT  # the left contact sticks
    m = _measured(servo, FingerState(0.065, 0.096, 0), seat, FingerState(0.0605, 0.096, 0))
    assert sliding_back(m) is None
    assert sliding_back(_measured(servo, FingerState(0.07, 0.096, 0), seat)) is None  # nothing beyond
