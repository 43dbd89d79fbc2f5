"""Controllers that wait for what they cannot see: slow friction switches, and slides under slip."""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest
from standin_perception import no_render, truth

import vfopt
from vfopt.backends import Command, Drive, Finger
from vfopt.control.hybrid import Hybrid
from vfopt.control.motion import Motion, MotionSettings, advance, begin
from vfopt.control.orientation import RollStaging
from vfopt.control.servo_params import IbvsParams
from vfopt.control.servo_state import Measurement, Phase, ServoState, learn_slip
from vfopt.control.slides import chains_at, clamp_to_travel, creep_clear, slide_ends
from vfopt.control.slip import PRIOR_KAPPA, SlipEstimate
from vfopt.execution import RunStatus, run
from vfopt.model import FingerState, KinematicModel, Mode
from vfopt.model.state import Friction, ObjectPose
from vfopt.problem import load_problem, load_problems
from vfopt.sim import CameraSettings, Faults, SimHand

FIG5 = load_problem("problems/fig5.toml")
MODEL = KinematicModel()
SLOW = Faults(switch_delay_s=0.3, switch_jitter_s=0.0)
"""Every friction surface finishes switching 0.3 s after the hand reports it (0.8 s after the command)."""
TODAYS_DWELL = MotionSettings(switch_max_s=0.6)
"""The rule before: move 0.1 s after the report (the report comes 0.5 s after the command)."""


def _first_drive(settings: MotionSettings, motion: Motion, seat: Mode, start: tuple[Friction, Friction],
                 faults: Faults) -> tuple[float, tuple[Friction, Friction], tuple[Friction, Friction]]:
    """Run ``motion`` on the simulator until its driver is first commanded: (when, the friction in force
    during that period, the motion's)."""
    with SimHand(FIG5, faults) as hand:
        obs = hand.reset(0)
        progress = begin(motion, obs.friction, seat)
        if start != obs.friction:  # put the hand in the starting friction first (through {high, high})
            for step in ((Friction.HIGH, Friction.HIGH), start):
                while hand.true_state().friction != step:
                    obs = hand.step(Command(*step), 1 / 30)
            progress = begin(motion, start, seat)
        for _ in range(200):
            command, progress = advance(progress, obs, FIG5.model.hand, settings)
            driven = command.left.drive is Drive.POSITION or command.right.drive is Drive.POSITION
            obs = hand.step(command, 1 / 30)
            if driven:  # the friction the finger moved under in that first period
                return obs.t_s, hand.true_state().friction, motion.friction
    raise AssertionError("the driver was never commanded")


@pytest.mark.parametrize(("motion", "seat", "start"), [
    (Motion(Mode.SLIDE_RIGHT, Finger.LEFT, delta_rad=0.05), Mode.SLIDE_RIGHT, (Friction.HIGH, Friction.HIGH)),
    (Motion(Mode.SLIDE_LEFT, Finger.RIGHT, delta_rad=-0.05), Mode.SLIDE_RIGHT, (Friction.HIGH, Friction.LOW)),
    (Motion(Mode.ROTATE, Finger.RIGHT, delta_rad=-0.5, seat=Mode.SLIDE_RIGHT), Mode.SLIDE_RIGHT,
     (Friction.HIGH, Friction.LOW)),
])
def test_no_finger_is_driven_before_a_slow_switch_is_done(motion: Motion, seat: Mode,
                                                          start: tuple[Friction, Friction]) -> None:
    """Switches as slow as the hand's slowest (0.8 s from the command, 0.3 s after the report): the driver
    waits until the surfaces really switched. With today's 0.1 s dwell after the report it drove early."""
    _, in_force, wanted = _first_drive(MotionSettings(), motion, seat, start, SLOW)
    assert in_force == wanted
    _, in_force, wanted = _first_drive(TODAYS_DWELL, motion, seat, start, SLOW)
    assert in_force != wanted  # the old rule: the finger moves under the old friction


def test_a_re_seat_is_confirmed_as_soon_as_the_encoders_show_it() -> None:
    """A switch onto the other pad re-seats the object: it need not wait for the slowest switch."""
    fast = Faults(switch_delay_s=0.0, switch_jitter_s=0.0)
    motion = Motion(Mode.SLIDE_LEFT, Finger.RIGHT, delta_rad=-0.05)
    t_reseat, in_force, wanted = _first_drive(MotionSettings(), motion, Mode.SLIDE_RIGHT,
                                              (Friction.HIGH, Friction.LOW), fast)
    t_same, _, _ = _first_drive(MotionSettings(), Motion(Mode.SLIDE_LEFT, Finger.RIGHT, delta_rad=-0.05),
                                Mode.SLIDE_LEFT, (Friction.HIGH, Friction.LOW), fast)
    assert in_force == wanted and t_reseat < t_same


def test_hybrid_confirms_slow_switches_too(monkeypatch: pytest.MonkeyPatch) -> None:
    no_render(monkeypatch)
    plan = vfopt.plan(FIG5, epsilon=2.0, beta=0.1)
    hand = SimHand(FIG5, SLOW, CameraSettings())
    result = run(Hybrid.from_plan(plan, FIG5), hand, FIG5, seed=2, perceive=truth(hand))
    assert result.status is RunStatus.REACHED, result.message


def test_kappa_is_learnt_from_measured_slides_and_stays_at_the_prior_without_them() -> None:
    slip = SlipEstimate()
    assert slip.kappa == pytest.approx(PRIOR_KAPPA) and slip.budget > 0.3
    rng = np.random.default_rng(0)
    state = FingerState(0.09, 0.09, 0)
    for _ in range(8):
        ds = float(rng.uniform(0.004, 0.02))
        after = FingerState(state.d_left_m - 0.2 * ds + float(rng.normal(0, 2e-4)), state.d_right_m + ds, 0)
        slip = slip.learn(state, after, Mode.SLIDE_RIGHT)  # sliding d_R, d_L lags by 0.2 of it
        state = after
    assert slip.kappa == pytest.approx(-0.2, abs=0.03)
    assert slip.budget < SlipEstimate().budget
    unchanged = slip.learn(state, FingerState(state.d_left_m + 0.001, state.d_right_m + 0.0005, 0), Mode.SLIDE_RIGHT)
    assert unchanged == slip  # a slide too short to tell teaches nothing


def test_the_slip_budget_stops_a_slide_short_of_the_end_of_the_travel() -> None:
    """Sliding d_R up to 12.6 cm: fine if the grip holds; with kappa 0.3 more the same driver angle takes the
    contact past the end of the pad. The budget refuses it where the nominal check lets it through."""
    start = FingerState(0.10, 0.10, 0)
    d = np.array([0.126, 0.115, 0.105])
    ends, _, _ = slide_ends(MODEL, start, Mode.SLIDE_RIGHT, d, 0.0)
    assert bool(np.all(ends.closes))
    chains = chains_at(MODEL, start, Mode.SLIDE_RIGHT)
    seat = chains[Mode.SLIDE_RIGHT]
    firm = creep_clear(MODEL, start, Mode.SLIDE_RIGHT, d, 0.0, 0.0, None, seat)
    budgeted = creep_clear(MODEL, start, Mode.SLIDE_RIGHT, d, 0.0, 0.3, None, seat)
    assert firm.tolist() == [True, True, True]
    assert budgeted.tolist() == [False, True, True]


_OFF_THE_FINGER = pytest.mark.xfail(strict=True, reason=(
    "since the plant sizes the creep on the slide it really makes (session 8), slip +0.30 creeps 0.30 "
    "per unit of slide, where it had crept about 0.23: seed 0 ended off the left finger (d = 5.97 cm), a gap "
    "in hybrid's creep budget for creep of that size along the slide; with +0.23 both seeds reached. Since "
    "the seat guess asks the yaw first (session 9) seed 0 no longer probes its seat, takes another path and "
    "reaches; seed 3 ends off the left finger (d = 5.99 cm), of seeds 0-7; open"))


@pytest.mark.parametrize("seed", [0, 1, pytest.param(3, marks=_OFF_THE_FINGER)])
def test_hybrid_slides_under_hardware_like_slip_do_not_run_off_the_fingers(seed: int,
                                                                           monkeypatch: pytest.MonkeyPatch) -> None:
    """The issue's case: slip 0.30 +- 0.20 of the slide; hybrid's whole-way slides ended on travel limits."""
    no_render(monkeypatch)
    faults = Faults(slip_bias=0.30, slip_std=0.20)
    problem = load_problems("problems/table2_task1.toml")[1]
    plan = vfopt.plan(problem, epsilon=2.0, beta=0.1)
    hand = SimHand(problem, faults, CameraSettings())
    result = run(Hybrid.from_plan(plan, problem), hand, problem, seed=seed, perceive=truth(hand))
    assert result.status is not RunStatus.LIMIT, result.message
    assert result.status is RunStatus.REACHED, result.message


BEYOND = FingerState(0.1325, 0.12, 0)
"""A sticking contact (d_L, slide on right) measured 2.5 mm past the end of the left pad's travel (13 cm):
dragged there by slip, as set E1's pair 10 was (session 5), 2.5 mm from where the plant drops the object."""


def test_a_measurement_clamps_contacts_into_the_travel_but_keeps_where_they_are() -> None:
    clamped, unclamped = clamp_to_travel(MODEL.hand, BEYOND)
    assert clamped == FingerState(0.13, 0.12, 0) and unclamped == BEYOND
    assert clamp_to_travel(MODEL.hand, clamped) == (clamped, None)
    m = Measurement(0.0, ObjectPose(0.0, 0.0, 0.0), np.zeros(8), 0, Mode.SLIDE_RIGHT, clamped, 0.0, 0.0,
                    unclamped=unclamped)
    assert m.contacts == BEYOND
    assert replace(m, unclamped=None).contacts == clamped


def test_the_slip_budget_does_not_drag_a_contact_beyond_the_travel_further_out() -> None:
    """With kappa -0.3 (the hardware faults' median), sliding d_R down drags d_L up, further out; up
    brings it back. From the clamped estimate the outward slide looked safe, and the servo made it,
    step after step, until the object fell off the pad."""
    down, up = np.array([0.116]), np.array([0.124])
    seat = chains_at(MODEL, FingerState(0.13, 0.12, 0), Mode.SLIDE_RIGHT)[Mode.SLIDE_RIGHT]
    clamped = FingerState(0.13, 0.12, 0)
    assert creep_clear(MODEL, clamped, Mode.SLIDE_RIGHT, down, -0.3, 0.1, None, seat).tolist() == [True]
    assert creep_clear(MODEL, BEYOND, Mode.SLIDE_RIGHT, down, -0.3, 0.1, None, seat).tolist() == [False]
    assert creep_clear(MODEL, BEYOND, Mode.SLIDE_RIGHT, up, -0.3, 0.1, None, seat).tolist() == [True]


def test_slip_is_learnt_from_the_contacts_as_measured_not_as_clamped() -> None:
    before = FingerState(0.129, 0.127, 0)
    clamped, unclamped = clamp_to_travel(MODEL.hand, BEYOND)
    m = Measurement(0.0, ObjectPose(0.0, 0.0, 0.0), np.zeros(8), 0, Mode.SLIDE_RIGHT, clamped, 0.0, 0.0,
                    unclamped=unclamped)
    state = ServoState(Phase.MEASURE, (Friction.HIGH, Friction.LOW), Mode.SLIDE_RIGHT, 0.0,
                       slide_from=(before, Mode.SLIDE_RIGHT))
    learnt = learn_slip(state, m).slip
    assert learnt.samples == 1
    assert learnt.kappa == pytest.approx(SlipEstimate().learn(before, BEYOND, Mode.SLIDE_RIGHT).kappa)
    assert learnt.kappa < SlipEstimate().learn(before, clamped, Mode.SLIDE_RIGHT).kappa - 0.1


def test_no_re_seat_or_roll_from_a_contact_measured_beyond_the_travel() -> None:
    """A re-seat (and the re-seat at a roll's end) lands the object at the contacts it has, give or take
    its spread: from d_R = 13.33 cm, 3.3 mm past the pad's modelled end, set E1's pair 22 re-seated and
    rolled off the right pad. Within the slip budget's slack (2 mm) both are still offered."""
    start = FingerState(0.104, 0.128, 0)
    near = chains_at(MODEL, start, Mode.SLIDE_LEFT)
    assert near[Mode.SLIDE_RIGHT].reachable
    far = chains_at(MODEL, start, Mode.SLIDE_LEFT, beyond_travel_m=0.0033)
    assert not far[Mode.SLIDE_RIGHT].reachable
    assert chains_at(MODEL, start, Mode.SLIDE_LEFT, beyond_travel_m=0.0015)[Mode.SLIDE_RIGHT].reachable
    staging = RollStaging(MODEL, IbvsParams())
    grid = (FingerState(dl / 1000, dr / 1000, 0) for dl in range(70, 130, 2) for dr in range(70, 130, 2))
    ready = next(s for s in grid if staging.roll_robust(s, ccw=True))
    seen = Measurement(0.0, ObjectPose(0.0, 0.0, 0.0), np.zeros(8), 0, Mode.SLIDE_RIGHT, ready, 0.0, 0.0)
    assert staging.roll_ready(seen, ccw=True)
    past = replace(ready, d_left_m=MODEL.hand.travel_min_m - 0.003)
    assert not staging.roll_ready(replace(seen, unclamped=past), ccw=True)
    clamped, unclamped = clamp_to_travel(MODEL.hand, BEYOND)
    assert replace(seen, estimate=clamped, unclamped=unclamped).beyond_travel_m == pytest.approx(0.0025)
