"""Motion primitives (vfopt/control/motion.py): friction sequencing, drivers, move completion."""

from __future__ import annotations

import math

import pytest

from vfopt.backends import Drive, Finger, Observation
from vfopt.control.motion import Motion, MotionSettings, Stage, advance, begin, driver_of, friction_step, slide_action
from vfopt.model import Action, HandGeometry, Mode
from vfopt.model.state import Friction

HL, LH, HH = (Friction.HIGH, Friction.LOW), (Friction.LOW, Friction.HIGH), (Friction.HIGH, Friction.HIGH)
HAND = HandGeometry()
SETTINGS = MotionSettings()


def obs(t: float, friction: tuple[Friction, Friction], left: float = 1.5, right: float = 1.6,
        moving_left: bool = False, moving_right: bool = False) -> Observation:
    return Observation(t, left, right, friction[0], friction[1], moving_left, moving_right)


def test_each_action_is_driven_by_the_finger_that_opens() -> None:
    assert driver_of(Action.RIGHT_SLIDE_UP) is Finger.LEFT
    assert driver_of(Action.RIGHT_SLIDE_DOWN) is Finger.RIGHT
    assert driver_of(Action.LEFT_SLIDE_UP) is Finger.RIGHT
    assert driver_of(Action.LEFT_SLIDE_DOWN) is Finger.LEFT
    assert driver_of(Action.ROTATE_CCW) is Finger.RIGHT
    assert driver_of(Action.ROTATE_CW) is Finger.LEFT
    assert slide_action(Mode.SLIDE_RIGHT, 0.01) is Action.RIGHT_SLIDE_UP
    assert slide_action(Mode.SLIDE_LEFT, -0.01) is Action.LEFT_SLIDE_DOWN


def test_changing_the_held_finger_goes_through_high_high() -> None:
    assert friction_step(HL, LH) == HH
    assert friction_step(HH, LH) == LH
    assert friction_step(HL, HH) == HH
    slowest = SETTINGS.switch_max_s
    progress = begin(Motion(Mode.SLIDE_LEFT, Finger.RIGHT, delta_rad=-0.1), HL)
    command, progress = advance(progress, obs(0.0, HL), HAND, SETTINGS)
    assert command.friction == HH and command.left.drive is Drive.HOLD and command.right.drive is Drive.HOLD
    command, progress = advance(progress, obs(0.1, HL), HAND, SETTINGS)  # still switching: wait
    assert command.friction == HH
    command, progress = advance(progress, obs(0.5, HH), HAND, SETTINGS)  # reported, but maybe not done
    assert command.friction == HH
    command, progress = advance(progress, obs(slowest, HH), HAND, SETTINGS)  # the slowest switch is over
    assert command.friction == LH and progress.stage is Stage.FRICTION
    command, progress = advance(progress, obs(slowest + 0.5, LH), HAND, SETTINGS)  # reported: not confirmed
    assert command.right.drive is Drive.HOLD
    command, progress = advance(progress, obs(2 * slowest - 0.01, LH), HAND, SETTINGS)
    assert command.right.drive is Drive.HOLD
    command, progress = advance(progress, obs(2 * slowest, LH, right=1.6), HAND, SETTINGS)
    assert progress.stage is Stage.MOVE
    assert command.right.drive is Drive.POSITION and command.right.target_rad == pytest.approx(1.5)
    assert command.left.drive is Drive.SQUEEZE


def test_a_switch_onto_the_other_pad_is_confirmed_by_the_re_seat_the_encoders_show() -> None:
    """Flush on the left pad (slide-on-right chain): the switch to {low, high} re-seats the object onto the
    right pad, and the fingers jump with no finger driven. That jump confirms the switch before the slowest
    switch time; an encoder change below the evidence threshold (noise) does not."""
    slowest = SETTINGS.switch_max_s
    progress = begin(Motion(Mode.SLIDE_LEFT, Finger.RIGHT, delta_rad=-0.1), HH, seat=Mode.SLIDE_RIGHT)
    command, progress = advance(progress, obs(0.0, HH), HAND, SETTINGS)
    assert command.friction == LH
    noise = SETTINGS.reseat_evidence_rad / 2
    command, progress = advance(progress, obs(0.5, LH, left=1.5 + noise), HAND, SETTINGS)
    assert command.right.drive is Drive.HOLD  # reported, the encoders still where they were
    command, progress = advance(progress, obs(0.6, LH, left=1.5 + math.radians(3.0)), HAND, SETTINGS)
    assert progress.stage is Stage.MOVE and command.right.drive is Drive.POSITION
    assert slowest > 0.6
    # the same switch with the object already on the right pad: no re-seat to see, the slowest time
    progress = begin(Motion(Mode.SLIDE_LEFT, Finger.RIGHT, delta_rad=-0.1), HH, seat=Mode.SLIDE_LEFT)
    command, progress = advance(progress, obs(0.0, HH), HAND, SETTINGS)
    command, progress = advance(progress, obs(0.6, LH, left=1.5 + math.radians(3.0)), HAND, SETTINGS)
    assert command.right.drive is Drive.HOLD


def test_a_motion_begun_while_another_switch_is_under_way_calls_it_back_and_dwells() -> None:
    """The hand still reports {low, high} but {high, high} was commanded (a swap interrupted)."""
    progress = begin(Motion(Mode.SLIDE_LEFT, Finger.RIGHT, delta_rad=-0.1), HH)
    command, progress = advance(progress, obs(0.0, LH), HAND, SETTINGS)
    assert command.friction == LH and command.right.drive is Drive.HOLD and command.left.drive is Drive.HOLD
    command, progress = advance(progress, obs(1 / 30, LH), HAND, SETTINGS)  # reported as commanded: confirm
    assert command.right.drive is Drive.HOLD and progress.stage is Stage.FRICTION
    command, progress = advance(progress, obs(SETTINGS.switch_max_s - 0.05, LH), HAND, SETTINGS)
    assert command.right.drive is Drive.HOLD  # the callback is a switch too: the slowest one's time
    command, progress = advance(progress, obs(SETTINGS.switch_max_s, LH), HAND, SETTINGS)
    assert progress.stage is Stage.MOVE and command.right.drive is Drive.POSITION and command.friction == LH


def test_a_move_ends_at_its_target_or_when_the_driver_stops_short() -> None:
    motion = Motion(Mode.SLIDE_RIGHT, Finger.LEFT, target_rad=1.7)
    progress = begin(motion, HL)
    _, progress = advance(progress, obs(0.0, HL), HAND, SETTINGS)
    assert progress.stage is Stage.MOVE  # no switch needed, no dwell
    _, progress = advance(progress, obs(0.1, HL, left=1.6, moving_left=True), HAND, SETTINGS)
    assert not progress.done
    _, progress = advance(progress, obs(0.2, HL, left=1.7), HAND, SETTINGS)
    assert progress.done and not progress.blocked
    blocked = begin(motion, HL)
    _, blocked = advance(blocked, obs(0.0, HL), HAND, SETTINGS)
    _, blocked = advance(blocked, obs(0.1, HL, left=1.6), HAND, SETTINGS)
    assert not blocked.done
    _, blocked = advance(blocked, obs(0.1 + SETTINGS.still_s, HL, left=1.6), HAND, SETTINGS)
    assert blocked.done and blocked.blocked


def test_targets_stay_inside_the_joint_limits() -> None:
    progress = begin(Motion(Mode.SLIDE_RIGHT, Finger.LEFT, target_rad=math.pi), HL)
    command, _ = advance(progress, obs(0.0, HL), HAND, SETTINGS)
    assert command.left.target_rad == pytest.approx(HAND.left_range.max_rad - SETTINGS.joint_margin_rad)


def test_a_roll_first_seats_the_object_on_its_pad() -> None:
    slowest = SETTINGS.switch_max_s
    progress = begin(Motion(Mode.ROTATE, Finger.RIGHT, delta_rad=-1.0, seat=Mode.SLIDE_RIGHT), LH)
    command, progress = advance(progress, obs(0.0, LH), HAND, SETTINGS)
    assert command.friction == HH and progress.stage is Stage.SEAT
    command, progress = advance(progress, obs(0.5, HH), HAND, SETTINGS)
    assert command.friction == HH  # reported; the slowest switch is not over
    command, progress = advance(progress, obs(slowest, HH), HAND, SETTINGS)
    assert command.friction == HL
    command, progress = advance(progress, obs(slowest + 0.5, HL), HAND, SETTINGS)
    assert command.friction == HL and progress.stage is Stage.SEAT
    command, progress = advance(progress, obs(2 * slowest, HL), HAND, SETTINGS)
    assert command.friction == HH and progress.stage is Stage.FRICTION  # now the roll's own friction
    command, progress = advance(progress, obs(2 * slowest + 0.5, HH), HAND, SETTINGS)
    assert command.right.drive is Drive.HOLD
    command, progress = advance(progress, obs(3 * slowest, HH), HAND, SETTINGS)
    assert progress.stage is Stage.MOVE and command.right.drive is Drive.POSITION


def test_friction_step_is_the_set_rule_on_every_pair() -> None:
    """Through high-high exactly where {observed, wanted} is the two sliding frictions (the rule as sets), for
    every pair of the four frictions; the squeezing finger's command is the squeeze's."""
    from itertools import product

    from vfopt.backends import FingerCommand
    from vfopt.model.state import Friction

    frictions = list(product((Friction.HIGH, Friction.LOW), repeat=2))
    sliding = {Mode.SLIDE_RIGHT.friction, Mode.SLIDE_LEFT.friction}
    for observed, wanted in product(frictions, repeat=2):
        want = Mode.ROTATE.friction if {observed, wanted} == sliding else wanted
        assert friction_step(observed, wanted) == want, (observed, wanted)
    progress = begin(Motion(Mode.SLIDE_RIGHT, Finger.RIGHT, delta_rad=0.1), HL)
    command, _ = advance(progress, obs(0.0, HL), HAND, SETTINGS)
    assert command.left == FingerCommand.squeeze() and command.right.drive is Drive.POSITION
