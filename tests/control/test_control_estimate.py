"""The object's size from the camera, the encoders and the closed chain (vfopt/control/estimate.py), and the
model switch that takes it (vfopt/control/adapt.py)."""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np
import pytest

from vfopt.backends import Friction, Observation
from vfopt.control.adapt import ModelSwitch
from vfopt.control.estimate import SizeEstimate, flush_seat, pad_residuals, size_sample, told_pad
from vfopt.control.servo import Fresh
from vfopt.control.servo_params import IbvsParams
from vfopt.control.servo_state import Measurement, Phase, ServoState
from vfopt.model import FingerState, KinematicModel, Mode, Rectangle
from vfopt.problem import Problem, load_problems

TRUE = KinematicModel(obj=Rectangle.square(0.025))
BELIEVED = Rectangle.square(0.020)
STATES = [FingerState(0.09, 0.10, 0), FingerState(0.11, 0.085, 1), FingerState(0.10, 0.10, 2),
          FingerState(0.08, 0.11, 3), FingerState(0.12, 0.10, 0)]


@pytest.mark.parametrize("seat", [Mode.SLIDE_RIGHT, Mode.SLIDE_LEFT])
def test_each_frame_gives_the_true_scale_from_the_camera_and_through_the_chain(seat: Mode) -> None:
    for state in STATES:
        if not TRUE.is_feasible(state, seat):
            continue
        c = TRUE.configuration(state, seat)
        o = c.object
        sample = size_sample(TRUE.hand, BELIEVED, seat, o.x_m, o.y_m, o.yaw_rad, state.quarter_turns,
                             c.theta_left_rad, c.theta_right_rad, (0.0, 0.0))
        assert sample.camera == pytest.approx(1.25, abs=1e-9)
        assert sample.chain == pytest.approx(1.25, abs=1e-9)
        assert flush_seat(o.yaw_rad, c.theta_left_rad, c.theta_right_rad, believed=seat) == (seat, state.quarter_turns)


def test_the_prior_holds_with_no_data() -> None:
    estimate = SizeEstimate(BELIEVED)
    assert estimate.width_m == pytest.approx(0.020) and estimate.scale == 1.0
    assert estimate.width_std_m == pytest.approx(0.25 * 0.020, rel=0.05)
    mid_roll = estimate.update(TRUE.hand, Mode.SLIDE_RIGHT, 0.0, 0.1, 0.5, 0, 1.2, 1.9)  # the yaw fits no pad
    assert mid_roll.width_m == estimate.width_m and mid_roll.width_std_m == estimate.width_std_m


def test_noisy_frames_converge_to_the_truth_and_the_uncertainty_shrinks() -> None:
    """Camera noise 0.1 mm and 0.05 deg, encoders off by 0.5 deg (learnt from the yaw): within a millimetre."""
    rng = np.random.default_rng(1)
    estimate = SizeEstimate(BELIEVED)
    offsets = (math.radians(0.5), math.radians(-0.4))
    stds = [estimate.width_std_m]
    for i in range(24):
        state, seat = STATES[i % len(STATES)], (Mode.SLIDE_RIGHT, Mode.SLIDE_LEFT)[(i // 3) % 2]
        if not TRUE.is_feasible(state, seat):
            continue
        c = TRUE.configuration(state, seat)
        o = c.object
        estimate = estimate.update(TRUE.hand, seat, o.x_m + 1e-4 * rng.standard_normal(),
                                   o.y_m + 1e-4 * rng.standard_normal(),
                                   o.yaw_rad + math.radians(0.05) * rng.standard_normal(), state.quarter_turns,
                                   c.theta_left_rad + offsets[0], c.theta_right_rad + offsets[1], seat_known=True)
        stds.append(estimate.width_std_m)
    assert abs(estimate.width_m - 0.025) < 0.0005
    assert stds[-1] < 0.1 * stds[0] and stds[-1] < stds[1]
    assert estimate.offsets[0] == pytest.approx(offsets[0], abs=math.radians(0.15))
    assert estimate.offsets[1] == pytest.approx(offsets[1], abs=math.radians(0.15))


def test_the_flush_pad_comes_from_the_yaw_not_the_controllers_guess() -> None:
    state = FingerState(0.09, 0.10, 0)
    c = TRUE.configuration(state, Mode.SLIDE_LEFT)
    o = c.object
    assert flush_seat(o.yaw_rad, c.theta_left_rad, c.theta_right_rad) == (Mode.SLIDE_LEFT, 0)
    right = SizeEstimate(BELIEVED).update(TRUE.hand, Mode.SLIDE_RIGHT, o.x_m, o.y_m, o.yaw_rad, 0,
                                          c.theta_left_rad, c.theta_right_rad)  # told the wrong pad
    assert right.width_m == pytest.approx(0.025, abs=0.0005)


def _fresh_with_size(problem: Problem, width_m: float, quarter_turns: int) -> Fresh:
    """A fresh measurement at the start state (with ``quarter_turns``) whose size estimate is sure of ``width_m``."""
    scale = width_m / problem.model.obj.width_m
    size = SizeEstimate(problem.model.obj, sum_w=1e8, sum_wx=1e8 * scale)
    state = replace(ServoState(Phase.MEASURE, Mode.ROTATE.friction, Mode.SLIDE_RIGHT, 0.0), size=size)
    start = replace(problem.start, quarter_turns=quarter_turns)
    pose = problem.model.configuration(problem.start, Mode.SLIDE_RIGHT).object
    m = Measurement(0.0, pose, np.zeros(3), quarter_turns, Mode.SLIDE_RIGHT, start, 1.0, 1.0)
    return Fresh(state, m, Observation(0.0, 1.0, 1.0, Friction.HIGH, Friction.HIGH))


def test_the_model_never_takes_a_size_on_which_no_roll_the_goal_still_needs_fits() -> None:
    """Set E1 pair 6 (session 6): the first frames said 2.93 cm for the 2.5 cm cube; no roll fits a cube that
    wide, and IBVS ended at once. The switch stays on its model then, and takes the size once no roll is needed."""
    problem = load_problems("problems/table2_task3.toml")[0]  # believed 2.0 cm, a label to change
    assert problem.start.quarter_turns % 4 != problem.goal.quarter_turns % 4
    models = ModelSwitch(problem, IbvsParams())
    _, fresh, moved = models.follow(_fresh_with_size(problem, 0.025, problem.start.quarter_turns))
    assert moved and fresh.state.model_width_m == pytest.approx(0.025)  # a cube that rolls: taken
    _, fresh, moved = models.follow(_fresh_with_size(problem, 0.0293, problem.start.quarter_turns))
    assert not moved and fresh.state.model_width_m is None  # too wide to roll while a roll is needed
    _, fresh, moved = models.follow(_fresh_with_size(problem, 0.0293, problem.goal.quarter_turns))
    assert moved and fresh.state.model_width_m == pytest.approx(0.0292)  # the label is made: taken (0.2 mm steps)


def test_where_the_yaw_does_not_tell_the_pad_the_frame_is_on_the_servos_seat() -> None:
    """Set F pair 3 (replan, session 10): flush on the left pad, the fingers 1.2 deg from parallel and the left
    encoder 0.8 deg high. The yaw fit the right finger's encoder better, the frame was taken as flush on the
    right pad, and the estimate after the first slide said 23.0 mm for the 25 mm cube. The servo knew the pad
    (its first slide had made the left one the sticking one)."""
    state = FingerState(0.1255, 0.1005, 3)
    c = TRUE.configuration(state, Mode.SLIDE_RIGHT)  # flush on the left pad
    o = c.object
    left, right = c.theta_left_rad + math.radians(0.8), c.theta_left_rad  # the right encoder reads the yaw's angle
    assert abs(c.theta_left_rad - c.theta_right_rad) < math.radians(1.5)
    assert told_pad(pad_residuals(o.yaw_rad, left, right)) is None
    assert flush_seat(o.yaw_rad, left, right) == (Mode.SLIDE_LEFT, 3)  # the smaller residual: the wrong pad
    assert flush_seat(o.yaw_rad, left, right, believed=Mode.SLIDE_RIGHT) == (Mode.SLIDE_RIGHT, 3)
    wrong = size_sample(TRUE.hand, BELIEVED, Mode.SLIDE_LEFT, o.x_m, o.y_m, o.yaw_rad, 3, left, right)
    assert wrong.camera is not None and abs(wrong.camera * 0.020 - 0.025) > 0.001  # what the wrong pad teaches
    estimate = SizeEstimate(BELIEVED).update(TRUE.hand, Mode.SLIDE_RIGHT, o.x_m, o.y_m, o.yaw_rad, 3, left, right,
                                             seat_known=True)
    guess = SizeEstimate(BELIEVED).update(TRUE.hand, Mode.SLIDE_RIGHT, o.x_m, o.y_m, o.yaw_rad, 3, left, right)
    assert abs(guess.width_m - 0.025) > 0.001  # the start's seat is a guess: the smaller residual, here wrong
    assert estimate.width_m == pytest.approx(0.025, abs=0.0003)


def test_where_the_yaw_tells_the_pad_it_overrules_the_servos_seat() -> None:
    state = FingerState(0.09, 0.10, 0)
    c = TRUE.configuration(state, Mode.SLIDE_LEFT)
    o = c.object
    residuals = pad_residuals(o.yaw_rad, c.theta_left_rad, c.theta_right_rad)
    assert told_pad(residuals) is Mode.SLIDE_LEFT
    assert flush_seat(o.yaw_rad, c.theta_left_rad, c.theta_right_rad, believed=Mode.SLIDE_RIGHT) == (Mode.SLIDE_LEFT, 0)


def test_frames_taught_on_a_guessed_pad_give_way_to_the_first_whose_pad_is_known() -> None:
    """Set E1 pair 6 (replan, session 11): the start's frames took the wrong pad (29.3 mm for the 25 mm cube),
    and after the first slide the estimate had only come down to 27.5 mm, averaging the guesses with the frames
    the servo knew the pad of. The guesses are now provisional: the first frame on a known pad replaces them."""
    state = FingerState(0.1255, 0.1005, 3)  # as above: the yaw does not tell, the smaller residual is wrong
    c = TRUE.configuration(state, Mode.SLIDE_RIGHT)
    o = c.object
    left, right = c.theta_left_rad + math.radians(0.8), c.theta_left_rad
    guess = SizeEstimate(BELIEVED)
    for _ in range(5):
        guess = guess.update(TRUE.hand, Mode.SLIDE_RIGHT, o.x_m, o.y_m, o.yaw_rad, 3, left, right)
    assert guess.provisional and abs(guess.width_m - 0.025) > 0.001
    known = guess.update(TRUE.hand, Mode.SLIDE_RIGHT, o.x_m, o.y_m, o.yaw_rad, 3, left, right, seat_known=True)
    assert not known.provisional and known.width_m == pytest.approx(0.025, abs=0.0003)
    again = known.update(TRUE.hand, Mode.SLIDE_RIGHT, o.x_m, o.y_m, o.yaw_rad, 3, left, right)  # (no more guesses)
    assert not again.provisional and again.width_m != guess.width_m
