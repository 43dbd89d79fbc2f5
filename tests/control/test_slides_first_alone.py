"""The first slide alone (:func:`vfopt.control.slides.first_alone`) before all of them.

:meth:`~vfopt.control.servo_core.ServoCore.slide_to` (the whole way, then nineteen shorter slides) and
:func:`~vfopt.control.slides.select_slide` (a step and its halvings) take their first slide nine times in
ten. Looking at it alone, in floats, with one slip budget, must give the same motion, to the last bit, as
looking at every slide and taking the first candidate :func:`first_creep_clear` passes, or closed-loop
runs would change.
"""

from __future__ import annotations

import numpy as np
import pytest
from slide_fields import choice_fields

from vfopt.control import slides
from vfopt.control.ibvs import IbvsParams
from vfopt.control.servo import Servo
from vfopt.control.servo_state import Measurement
from vfopt.control.slides import budget_rows_apart, chains_at, first_alone, first_creep_clear, inside_limits, slide_ends
from vfopt.model import FingerState, KinematicModel, Mode, kinematics
from vfopt.model.geometry import Rectangle
from vfopt.problem import load_problem

FIG5 = load_problem("problems/fig5.toml")
MODELS = (KinematicModel(), KinematicModel(obj=Rectangle(0.020, 0.020)))


def test_budget_rows_apart_wants_every_slide_moving_one_way() -> None:
    assert budget_rows_apart(0.10, np.array([0.12, 0.11, 0.101]))
    assert budget_rows_apart(0.10, np.array([0.08, 0.09, 0.0999]))
    assert not budget_rows_apart(0.10, np.array([0.12, 0.10]))  # one does not move
    assert not budget_rows_apart(0.10, np.array([0.12, 0.09]))  # both ways
    assert not budget_rows_apart(0.10, np.array([0.12, np.nan]))


@pytest.mark.parametrize("model", MODELS, ids=("cube", "small"))
def test_first_alone_is_the_first_candidates_answer(model: KinematicModel) -> None:
    """Against the array form: the ends of all of ``d`` checked in numpy, and first_creep_clear over the ones
    that pass. first_alone gives the first end's angles where it is ok, clear exactly where that picks the
    first slide; None where the first end is not ok, and where the slides do not all move one way (the
    caller looks at all of them)."""
    rng = np.random.default_rng(17)
    seen = {"first": 0, "first refused by the budget": 0, "a later one": 0, "none": 0, "both ways": 0}
    for trial in range(400):
        mode = (Mode.SLIDE_RIGHT, Mode.SLIDE_LEFT)[trial % 2]
        state = FingerState(float(rng.uniform(0.062, 0.133)), float(rng.uniform(0.062, 0.133)), int(rng.integers(4)))
        creep, budget = float(rng.uniform(-0.3, 0.4)), float(rng.uniform(0.0, 0.3))
        seat = chains_at(model, state, mode, creep=creep).get(mode)
        if seat is None:
            continue
        d0 = slides.sliding_d(state, mode)
        n = int(rng.integers(1, 21))
        d = d0 + float(rng.uniform(-0.05, 0.05)) * np.linspace(1.0, 0.05, n)
        if trial % 7 == 0:
            d = d0 + rng.uniform(-0.02, 0.02, n)
        encoder = None if trial % 5 == 0 else (seat.theta_left_rad + float(rng.normal(0, 0.03)),
                                               seat.theta_right_rad + float(rng.normal(0, 0.03)))
        budget_from = state if trial % 3 else FingerState(state.d_left_m + float(rng.uniform(-0.002, 0.002)),
                                                          state.d_right_m, state.quarter_turns)
        margin = float(rng.choice([slides.JOINT_MARGIN_RAD, slides.JOINT_EDGE_RAD]))
        got = first_alone(model, state, budget_from, mode, d, creep, budget, encoder, seat, margin)
        ends, dl, dr = slide_ends(model, state, mode, d, creep)
        ok = kinematics.feasible(model.hand, ends, dl, dr)
        if encoder is not None:
            ok &= inside_limits(model.hand, encoder[0] + ends.theta_left - seat.theta_left_rad,
                                encoder[1] + ends.theta_right - seat.theta_right_rad, margin, margin)
        want = first_creep_clear(model, budget_from, mode, d, np.flatnonzero(ok), creep, budget, encoder, seat)
        if not budget_rows_apart(slides.sliding_d(budget_from, mode), d):
            assert got is None, trial
            seen["both ways"] += 1
            continue
        if ok[0]:  # the first end's angles, and whether its slip budget passes (then it is the answer)
            assert got == (float(ends.theta_left[0]), float(ends.theta_right[0]), want == 0), trial
            seen["first" if want == 0 else "first refused by the budget"] += 1
        else:
            assert got is None, trial
            seen["none" if want is None else "a later one"] += 1
    assert min(seen.values()) > 5, seen


def _motion_fields(step: tuple[object, float] | None) -> tuple[object, ...] | None:
    if step is None:
        return None
    motion, delta = step
    return (motion.mode, motion.driver, motion.delta_rad, motion.action, delta)  # type: ignore[attr-defined]


def _watching(answered: list[bool]) -> object:
    """slides.first_alone, noting in ``answered`` whether each call answered with the first slide alone."""
    real = slides.first_alone

    def watching(*args: object) -> object:
        out = real(*args)  # type: ignore[arg-type]
        answered.append(out is not None and out[2])  # type: ignore[index]
        return out

    return watching


def test_slide_to_gives_the_twenty_candidates_motion(monkeypatch: pytest.MonkeyPatch) -> None:
    """Random measurements (either seat, either chain, encoders off the model, creep and a slip budget, contacts
    beyond the travel, slides onto the goal and not): the same motion with the first slide alone and without."""
    core = Servo.for_problem(FIG5, IbvsParams()).core
    model = core.model
    rng = np.random.default_rng(11)
    outcomes = {"the whole way alone": 0, "the twenty": 0, "none": 0}
    answered: list[bool] = []
    watching = _watching(answered)
    monkeypatch.setattr("vfopt.control.servo_core.first_alone", watching)
    for trial in range(300):
        seat = (Mode.SLIDE_RIGHT, Mode.SLIDE_LEFT)[trial % 2]
        mode = seat if trial % 3 else (Mode.SLIDE_LEFT if seat is Mode.SLIDE_RIGHT else Mode.SLIDE_RIGHT)
        here = FingerState(float(rng.uniform(0.066, 0.129)), float(rng.uniform(0.066, 0.129)), int(rng.integers(4)))
        if not model.is_feasible(here, seat):
            continue
        chain = model.chain(here, seat)
        unclamped = None
        if trial % 5 == 0:  # a contact measured beyond the travel, or short of where the estimate has it
            unclamped = FingerState(here.d_left_m + float(rng.uniform(-0.002, 0.002)),
                                    here.d_right_m + float(rng.uniform(-0.002, 0.002)), here.quarter_turns)
        m = Measurement(0.0, model.configuration(here, seat).object, np.zeros(3), here.quarter_turns, seat, here,
                        float(chain.theta_left) + float(rng.normal(0.0, 0.03)),
                        float(chain.theta_right) + float(rng.normal(0.0, 0.03)),
                        creep=float(rng.uniform(-0.3, 0.4)), creep_budget=float(rng.uniform(0.0, 0.3)),
                        unclamped=unclamped)
        target = FingerState(float(rng.uniform(0.06, 0.135)), float(rng.uniform(0.06, 0.135)), here.quarter_turns)
        goal = trial % 4 == 0
        answered.clear()
        got = core.slide_to(m, target, mode, goal=goal)
        alone = answered == [True]
        with monkeypatch.context() as patch:
            patch.setattr(slides, "FIRST_ALONE", False)
            want = core.slide_to(m, target, mode, goal=goal)
        assert _motion_fields(got) == _motion_fields(want), trial
        outcomes["none" if want is None else "the whole way alone" if alone else "the twenty"] += 1
    assert min(outcomes.values()) > 3, outcomes


@pytest.mark.parametrize("model", MODELS, ids=("cube", "small"))
def test_select_slide_gives_the_halvings_choice(model: KinematicModel, monkeypatch: pytest.MonkeyPatch) -> None:
    """select_slide with the whole step alone first and without: the same choice to the last bit (near the
    travel's ends and the joint limits, with a slip budget, with contacts beyond the travel)."""
    rng = np.random.default_rng(23)
    taken = {"alone": 0, "not alone": 0}
    answered: list[bool] = []
    watching = _watching(answered)
    for trial in range(300):
        seat = (Mode.SLIDE_RIGHT, Mode.SLIDE_LEFT)[trial % 2]
        state = FingerState(float(rng.uniform(0.06, 0.135)), float(rng.uniform(0.06, 0.135)), int(rng.integers(4)))
        creep, budget = (0.0, 0.0) if trial % 3 == 0 else (float(rng.uniform(0.0, 0.4)), float(rng.uniform(0.0, 0.3)))
        encoder = None if trial % 4 == 0 else (float(rng.uniform(0.3, 2.8)), float(rng.uniform(0.3, 2.8)))
        chains = chains_at(model, state, seat, encoder, creep=creep)
        if not chains:
            continue
        v_ref = {mode: rng.normal(0.0, 0.004, 2) for mode in (Mode.SLIDE_RIGHT, Mode.SLIDE_LEFT)}
        contacts = None if trial % 5 else FingerState(state.d_left_m + 0.001, state.d_right_m, state.quarter_turns)
        kwargs = dict(switch_penalty=float(rng.choice([0.0, 0.2])), chains=chains, encoder=encoder, creep=creep,
                      creep_budget=budget, contacts=contacts, max_step_m=float(rng.choice([0.005, 0.02, 0.06])))
        answered.clear()
        with monkeypatch.context() as patch:
            patch.setattr(slides, "first_alone", watching)
            got = slides.select_slide(model, state, seat, v_ref, **kwargs)  # type: ignore[arg-type]
        with monkeypatch.context() as patch:
            patch.setattr(slides, "FIRST_ALONE", False)
            want = slides.select_slide(model, state, seat, v_ref, **kwargs)  # type: ignore[arg-type]
        assert choice_fields(got) == choice_fields(want), trial
        if want is not None:
            taken["alone" if answered and answered[-1] else "not alone"] += 1
    assert min(taken.values()) > 5, taken
