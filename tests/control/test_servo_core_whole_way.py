""":meth:`vfopt.control.servo_core.ServoCore.slide_to` looks at the whole way alone before the shorter slides.

Nine in ten of its slides are the whole way; checking it alone (one state, and one slip budget) must
give the same motion, to the last bit, as the twenty candidates and :func:`first_creep_clear` over
them, or closed-loop runs would change.
"""

from __future__ import annotations

import numpy as np
import pytest

from vfopt.control import servo_core
from vfopt.control.ibvs import IbvsParams
from vfopt.control.servo import Servo
from vfopt.control.servo_core import budget_rows_apart
from vfopt.control.servo_state import Measurement
from vfopt.model import FingerState, Mode
from vfopt.problem import load_problem

FIG5 = load_problem("problems/fig5.toml")


def test_budget_rows_apart_wants_every_slide_moving_one_way() -> None:
    assert budget_rows_apart(0.10, np.array([0.12, 0.11, 0.101]))
    assert budget_rows_apart(0.10, np.array([0.08, 0.09, 0.0999]))
    assert not budget_rows_apart(0.10, np.array([0.12, 0.10]))  # one does not move
    assert not budget_rows_apart(0.10, np.array([0.12, 0.09]))  # both ways
    assert not budget_rows_apart(0.10, np.array([0.12, np.nan]))


def _motion_fields(step: tuple[object, float] | None) -> tuple[object, ...] | None:
    if step is None:
        return None
    motion, delta = step
    return (motion.mode, motion.driver, motion.delta_rad, motion.action, delta)  # type: ignore[attr-defined]


def test_the_whole_way_first_gives_the_twenty_candidates_motion(monkeypatch: pytest.MonkeyPatch) -> None:
    """Random measurements (either seat, either chain, encoders off the model, creep and a slip budget, contacts
    beyond the travel, slides onto the goal and not): the same motion with the shortcut on and off, where the
    whole way passes alone, where its slip budget refuses it, where its end is not ok or the slides go both ways
    (the twenty at once), and where none is possible."""
    core = Servo.for_problem(FIG5, IbvsParams()).core
    model = core.model
    rng = np.random.default_rng(11)
    looked: list[str] = []  # "alone": the whole way's end passed and its slip budget was checked; "all": the twenty
    real_all, real_alone = servo_core.ServoCore._slide_ends_ok, servo_core.creep_clear

    def all_twenty(*args: object) -> object:
        looked.append("all")
        return real_all(*args)  # type: ignore[arg-type]

    def alone(*args: object) -> np.ndarray:
        looked.append("alone")
        return real_alone(*args)  # type: ignore[arg-type]

    monkeypatch.setattr(servo_core.ServoCore, "_slide_ends_ok", all_twenty)
    monkeypatch.setattr(servo_core, "creep_clear", alone)
    outcomes = {"whole way alone": 0, "refused by the budget": 0, "the twenty": 0, "none": 0}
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
        looked.clear()
        got = core.slide_to(m, target, mode, goal=goal)
        looks = list(looked)
        with monkeypatch.context() as patch:
            patch.setattr(servo_core, "WHOLE_WAY_FIRST", False)
            want = core.slide_to(m, target, mode, goal=goal)
        assert _motion_fields(got) == _motion_fields(want), trial
        if want is None:
            outcomes["none"] += 1
        elif looks == ["alone"]:
            outcomes["whole way alone"] += 1
        elif looks == ["alone", "all"]:
            outcomes["refused by the budget"] += 1
        elif looks == ["all"]:
            outcomes["the twenty"] += 1
    assert min(outcomes.values()) > 3, outcomes
