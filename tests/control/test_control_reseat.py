"""Re-seats that land off: the landing spread's margins, learning it, re-seating alone, and the start's seat."""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np
import pytest
from standin_perception import no_render, truth
from task3_pairs import later_pair, set_a_pair

from vfopt.backends import Command, Finger, Friction, Observation
from vfopt.control import estimate
from vfopt.control.base import ControlOutput, Feedback
from vfopt.control.estimate import pad_residuals
from vfopt.control.ibvs import Ibvs
from vfopt.control.motion import Motion, Origin, begin, roll_seat
from vfopt.control.orientation import ROLL_LANDING_SIGMAS, RollStaging
from vfopt.control.recovery import creep_back_motion, escape_motion
from vfopt.control.servo import _probed_seat, _reseat_first
from vfopt.control.servo_params import IbvsParams
from vfopt.control.servo_state import (
    RESEAT_LANDING_PRIOR_M,
    RESEAT_SPREAD_RATE,
    Measurement,
    Phase,
    ServoState,
    learn_reseat,
)
from vfopt.control.slides import (
    RESEAT_LANDING_SIGMAS,
    RESEAT_MARGIN_RAD,
    RESEAT_UNCERTAINTY,
    chains_at,
    landing_gradients,
)
from vfopt.execution import RunStatus, run
from vfopt.model import Action, FingerState, KinematicModel, Mode
from vfopt.problem import Problem, load_problems
from vfopt.sim import CameraSettings, Faults, SimHand

MODEL = KinematicModel()
NEAR_END = FingerState(0.1256, 0.0954, 1)
"""Near the end of the left finger's travel, where the slide-on-right chain turns the left finger by
over a degree per millimetre of either contact (Table II task 3, set A pair 12, under hardware faults)."""


def test_the_landing_gradients_are_the_chains_finite_differences() -> None:
    h = 1e-4
    grad_l, grad_r = landing_gradients(MODEL, Mode.SLIDE_RIGHT, np.array([NEAR_END.d_left_m]),
                                       np.array([NEAR_END.d_right_m]), 1)
    here = MODEL.chain(NEAR_END, Mode.SLIDE_RIGHT)
    along_l = MODEL.chain(replace(NEAR_END, d_left_m=NEAR_END.d_left_m + h), Mode.SLIDE_RIGHT)
    along_r = MODEL.chain(replace(NEAR_END, d_right_m=NEAR_END.d_right_m + h), Mode.SLIDE_RIGHT)
    expected_l = math.hypot(float(along_l.theta_left - here.theta_left), float(along_r.theta_left - here.theta_left))
    assert grad_l[0] == pytest.approx(expected_l / h, rel=0.02)
    assert grad_l[0] > math.radians(1.0) / 0.001 and grad_r[0] > 0.0  # over a degree per millimetre


def test_a_reseat_that_a_landing_off_could_take_into_a_joint_limit_is_refused() -> None:
    """The margin grows by RESEAT_LANDING_SIGMAS times the landing spread times the chain's gradient."""
    seat, other = Mode.SLIDE_LEFT, Mode.SLIDE_RIGHT
    here, there = MODEL.chain(NEAR_END, seat), MODEL.chain(NEAR_END, other)
    grad_l, _ = landing_gradients(MODEL, other, np.array([NEAR_END.d_left_m]), np.array([NEAR_END.d_right_m]), 1)
    change = abs(float(there.theta_left - here.theta_left))
    without = RESEAT_MARGIN_RAD + RESEAT_UNCERTAINTY * change
    extra = RESEAT_LANDING_SIGMAS * RESEAT_LANDING_PRIOR_M * float(grad_l[0])
    # put the left finger, after the re-seat, between the margin without the landing spread and the one with it
    after = MODEL.hand.left_range.min_rad + without + 0.5 * extra
    encoder = (after - float(there.theta_left - here.theta_left), float(here.theta_right))
    assert chains_at(MODEL, NEAR_END, seat, encoder, landing_m=0.0)[other].reachable
    assert not chains_at(MODEL, NEAR_END, seat, encoder, landing_m=RESEAT_LANDING_PRIOR_M)[other].reachable


def _servo_state(**changes: object) -> ServoState:
    state = ServoState(Phase.MEASURE, Mode.ROTATE.friction, Mode.SLIDE_RIGHT, 0.0)
    return replace(state, **changes)  # type: ignore[arg-type]


def test_the_landing_spread_is_learnt_from_each_reseat_over_the_chains_gradients() -> None:
    g = math.radians(2.0) / 0.001  # 2 deg per mm
    state = _servo_state(reseat_expected=(0.01, -0.02), reseat_gradients=(g, g))
    off = 0.003 * g  # both fingers 3 mm worth off the prediction
    learnt = learn_reseat(state, (0.01 + off, -0.02 - off))
    expected = math.sqrt((1.0 - RESEAT_SPREAD_RATE) * RESEAT_LANDING_PRIOR_M**2 + RESEAT_SPREAD_RATE * 0.003**2)
    assert learnt.reseat_landing_m == pytest.approx(expected)
    assert learnt.reseat_gradients is None and learnt.reseat_expected is None
    exact = learn_reseat(state, (0.01, -0.02))  # a hand whose re-seats land where the model says
    assert exact.reseat_landing_m == pytest.approx(math.sqrt(1.0 - RESEAT_SPREAD_RATE) * RESEAT_LANDING_PRIOR_M)
    assert learn_reseat(replace(state, reseat_gradients=None), (0.5, 0.5)).reseat_landing_m == RESEAT_LANDING_PRIOR_M


def _measurement(theta_left: float, theta_right: float, landing_m: float) -> Measurement:
    pose = MODEL.configuration(NEAR_END, Mode.SLIDE_RIGHT).object
    return Measurement(0.0, pose, np.zeros(3), 1, Mode.SLIDE_RIGHT, NEAR_END, theta_left, theta_right,
                       reseat_landing_m=landing_m)


def test_a_slide_whose_driver_a_reseat_landing_off_could_carry_to_its_limit_reseats_alone_first() -> None:
    """The driver's target is relative to its angle after the re-seat (Table II task 3 set A pair 22: a
    re-seat turned the left finger 9.5 deg instead of 1.1, and the slide after it hit the joint limit)."""
    hand = MODEL.hand
    g = math.radians(3.0) / 0.001
    slide = Motion(Mode.SLIDE_LEFT, Finger.LEFT, delta_rad=math.radians(10.0))
    start = hand.left_range.max_rad - math.radians(20.0)  # 10 deg short of the limit after the slide
    expected = (math.radians(1.0), 0.0)
    m = _measurement(start, math.radians(90.0), 0.002)
    assert _reseat_first(hand, slide, m, expected, (g, g))  # 2 x 2 mm x 3 deg/mm = 12 deg > the 9 deg left
    assert not _reseat_first(hand, slide, replace(m, reseat_landing_m=0.0005), expected, (g, g))
    assert not _reseat_first(hand, Motion(Mode.SLIDE_LEFT, None), m, expected, (g, g))  # a re-seat alone already


def _obs(theta_left: float, theta_right: float, t_s: float = 1.0) -> Observation:
    return Observation(t_s, theta_left, theta_right, Friction.HIGH, Friction.HIGH)


@pytest.mark.parametrize(("driver", "moved", "seat"), [
    (Finger.RIGHT, True, Mode.SLIDE_RIGHT), (Finger.RIGHT, False, Mode.SLIDE_LEFT),
    (Finger.LEFT, True, Mode.SLIDE_LEFT), (Finger.LEFT, False, Mode.SLIDE_RIGHT)])
def test_the_probe_says_the_pad_by_whether_the_opened_finger_moved(driver: Finger, moved: bool, seat: Mode) -> None:
    """Opening the right finger rolls the object only if it is flush on the left pad (slide-on-right)."""
    delta = math.radians(2.0) * (1.0 if driver is Finger.LEFT else -1.0)
    probe = Motion(Mode.ROTATE, driver, delta_rad=delta)
    progress = replace(begin(probe, Mode.ROTATE.friction), target_rad=1.0 + delta)
    theta = 1.0 + (0.9 * delta if moved else 0.02 * delta)
    obs = _obs(theta, 1.5) if driver is Finger.LEFT else _obs(1.5, theta)
    assert _probed_seat(progress, obs) is seat


def test_where_only_one_seat_guess_is_harmless_the_servo_takes_it() -> None:
    """Set A pair 6 starts flush on the right pad and the angles do not tell; re-seating onto the left pad
    would take a finger into its limit, re-seating onto the right one would not."""
    assert _first_frame_guess(set_a_pair(5)) == ((Mode.SLIDE_LEFT, True), Mode.SLIDE_LEFT)


def _first_frame_guess(problem: Problem) -> tuple[tuple[Mode, bool], Mode]:
    """(the servo's seat guess from the first frame, the seat the object truly has)."""
    core = Ibvs.for_problem(problem).core
    with SimHand(problem, Faults(), CameraSettings(drop_rate=0.0)) as hand:
        hand.reset(0)
        obs = hand.step(Command(capture=True), 0.2)
        marker = truth(hand, 0.0)(obs)
        seat = hand.true_state().seat
    assert marker is not None
    return core.seat_guess(marker, obs), seat


@pytest.mark.parametrize("quarter_turns", [0, 1, 2, 3])
def test_the_pad_residuals_are_the_yaw_off_each_pad_finger_modulo_a_quarter_turn(quarter_turns: int) -> None:
    theta_left, theta_right = math.radians(100.0), math.radians(73.0)
    yaw = theta_right - math.pi / 2.0 + quarter_turns * math.pi / 2.0 + math.radians(0.4)
    residuals = pad_residuals(yaw, theta_left, theta_right)
    assert residuals[Mode.SLIDE_LEFT] == (pytest.approx(math.radians(0.4), abs=1e-12), quarter_turns)
    assert residuals[Mode.SLIDE_RIGHT][0] == pytest.approx(math.radians(26.6), abs=1e-12)  # 27 deg less the 0.4
    offset = pad_residuals(yaw, theta_left, theta_right, (None, math.radians(-0.4)))  # the right encoder 0.4 deg low
    assert offset[Mode.SLIDE_LEFT][0] == pytest.approx(0.0, abs=1e-12)


def test_where_the_yaw_fits_one_pad_only_the_seat_guess_is_that_pad_whatever_the_object_size() -> None:
    """Set N pair 28 starts flush on the right pad: the yaw 0.3 deg from the right finger's angle and
    6.8 deg from the left's. With the believed 2.0 cm object (2.5 cm true) the chains' angles did not tell,
    no probe was safe, and the usual guess (the left pad) re-seated the object into the right finger's
    joint limit at the first friction command, ending every servo controller's run at 0.5 s."""
    assert _first_frame_guess(later_pair("N", 27)) == ((Mode.SLIDE_LEFT, True), Mode.SLIDE_LEFT)


def test_where_neither_guess_is_harmless_a_probe_finds_the_pad_before_any_friction_switch(
        monkeypatch: pytest.MonkeyPatch) -> None:
    """Set A pair 3 starts flush on the right pad, where re-seating either way risks a joint limit: the
    usual guess (the left pad) ended the run at the first friction command. Its yaw tells the pad (the
    first test below); where it would not (here: the yaw test switched off), a probe tells."""
    no_render(monkeypatch)
    monkeypatch.setattr(estimate, "YAW_SEAT_MARGIN_RAD", math.inf)
    problem = set_a_pair(2)
    first: list[Motion] = []
    seats: list[Mode] = []
    original = Ibvs.step

    def recording(self: Ibvs, state: ServoState, feedback: Feedback) -> ControlOutput[ServoState]:
        out = original(self, state, feedback)
        progress = out.state.progress
        if progress is not None and not first:
            first.append(progress.motion)
        if first and not out.state.seat_unsure and not seats:
            seats.append(out.state.seat)
        return out

    monkeypatch.setattr(Ibvs, "step", recording)
    hand = SimHand(problem, Faults(), CameraSettings())
    result = run(Ibvs.for_problem(problem), hand, problem, seed=0, perceive=truth(hand))
    assert first and first[0].mode is Mode.ROTATE and first[0].action is None, first
    assert seats == [Mode.SLIDE_LEFT]
    assert result.status is not RunStatus.LIMIT, result.message


def _on_pad(state: FingerState, seat: Mode, encoder: tuple[float, float], landing_m: float,
            unclamped: FingerState | None = None, creep: float = 0.0) -> Measurement:
    pose = MODEL.configuration(state, seat).object
    return Measurement(0.0, pose, np.zeros(3), state.quarter_turns, seat, state, encoder[0], encoder[1],
                       creep=creep, reseat_landing_m=landing_m, unclamped=unclamped)


def test_a_roll_from_the_other_pad_waits_where_its_reseat_could_land_a_finger_past_its_limit() -> None:
    """Set F (session 6), hybrid pairs 15 and 21: the pre-roll re-seat onto the roll's pad took the left finger
    beyond 142.5 deg. The margin is ROLL_LANDING_SIGMAS times the landing spread times the chain's gradient."""
    rolls = RollStaging(MODEL, IbvsParams())
    state, ccw = FingerState(0.09, 0.10, 0), True
    seat, pad = Mode.SLIDE_LEFT, roll_seat(True)  # on the right pad; a ccw roll starts on the left one
    here, there = MODEL.chain(state, seat), MODEL.chain(state, pad)
    grad_l, _ = landing_gradients(MODEL, pad, np.array([state.d_left_m]), np.array([state.d_right_m]), 0)
    extra = ROLL_LANDING_SIGMAS * RESEAT_LANDING_PRIOR_M * float(grad_l[0])
    after = MODEL.hand.left_range.max_rad - RESEAT_MARGIN_RAD - 0.5 * extra  # inside without the landing only
    encoder = (after - float(there.theta_left - here.theta_left), float(here.theta_right))
    assert rolls.reseat_fits(_on_pad(state, seat, encoder, 0.0), ccw)
    assert not rolls.reseat_fits(_on_pad(state, seat, encoder, RESEAT_LANDING_PRIOR_M), ccw)
    # on the roll's pad already there is no re-seat to fear
    on_pad = _on_pad(state, pad, (float(there.theta_left), float(there.theta_right)), RESEAT_LANDING_PRIOR_M)
    assert rolls.reseat_fits(on_pad, ccw)


def test_a_sticking_contact_beyond_the_travel_is_crept_back_by_a_slide_the_learnt_slip_makes_useful() -> None:
    """Set F (session 6), IBVS pairs 8 and 25: no re-seat from 2.3 mm below the travel, and 1 mm escapes
    dithered until the run stalled. A slide of the other contact creeps the sticking one kappa times as far."""
    core = Ibvs.for_problem(load_problems("problems/table2_task3.toml")[0]).core
    hand = MODEL.hand
    seat = Mode.SLIDE_RIGHT  # the left pad's contact sticks
    state = FingerState(hand.travel_min_m, 0.095, 0)
    beyond = replace(state, d_left_m=hand.travel_min_m - 0.003)
    here = MODEL.chain(state, seat)
    encoder = (float(here.theta_left), float(here.theta_right))
    kappa = -0.13  # sliding the right contact up creeps the left one down
    m = _on_pad(state, seat, encoder, RESEAT_LANDING_PRIOR_M, unclamped=beyond, creep=kappa)
    motion = escape_motion(core, m)
    assert motion is not None and motion.origin is Origin.ESCAPE and motion.mode is seat
    assert motion.action is Action.RIGHT_SLIDE_DOWN  # the way whose creep brings the left contact up
    # far enough for kappa times the slide to cover the excess beyond the re-seats' slack: further for more
    further = escape_motion(core, replace(m, unclamped=replace(state, d_left_m=hand.travel_min_m - 0.004)))
    assert further is not None and abs(further.delta_rad) > abs(motion.delta_rad) > 0.0
    assert creep_back_motion(core, replace(m, creep=0.0)) is None  # no creep, no use
    assert creep_back_motion(core, replace(m, creep=-kappa)).action is Action.RIGHT_SLIDE_UP  # type: ignore[union-attr]
    assert creep_back_motion(core, replace(m, unclamped=None)) is None  # inside the travel: not its business
