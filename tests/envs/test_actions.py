"""The environment's actions: the table, their motions, the continuous decoding, the nearest action."""

from __future__ import annotations

import math

import numpy as np
import pytest

from vfopt.control.motion import Motion, driver_of, opening_sign, roll_seat
from vfopt.envs.actions import (
    MEASURE,
    ROLL_OPENING_RAD,
    Kind,
    continuous_action,
    discrete_actions,
    nearest_action,
    step_sizes_rad,
)
from vfopt.model import Action, Mode

SIZES = step_sizes_rad((0.5, 2.0, 8.0, 24.0))
TABLE = discrete_actions(SIZES)


def test_the_table_holds_measure_every_slide_by_every_size_two_reseats_and_two_rolls() -> None:
    assert len(TABLE) == 1 + 4 * len(SIZES) + 2 + 2 and TABLE[0] == MEASURE
    slides = {(a.action, a.step_rad) for a in TABLE if a.kind is Kind.SLIDE}
    assert slides == {(action, s) for action in Action if not action.is_rotation for s in SIZES}
    assert {a.mode for a in TABLE if a.kind is Kind.RESEAT} == {Mode.SLIDE_LEFT, Mode.SLIDE_RIGHT}
    assert {a.action for a in TABLE if a.kind is Kind.ROLL} == {Action.ROTATE_CCW, Action.ROTATE_CW}
    assert len({a.label for a in TABLE}) == len(TABLE)


def test_every_motion_opens_the_paper_driver_in_the_actions_mode() -> None:
    assert MEASURE.motion() is None
    for entry in TABLE[1:]:
        motion = entry.motion()
        assert motion is not None
        if entry.kind is Kind.RESEAT:
            assert motion.driver is None and motion.mode is entry.mode
            continue
        assert entry.action is not None
        assert motion.mode is entry.action.mode and motion.driver is driver_of(entry.action)
        assert motion.driver is not None
        opening = opening_sign(motion.driver) * motion.delta_rad
        if entry.kind is Kind.ROLL:
            assert motion.seat is roll_seat(entry.action is Action.ROTATE_CCW) and opening == ROLL_OPENING_RAD
        else:
            assert motion.seat is None and opening == pytest.approx(entry.step_rad)


def test_each_actions_own_motion_maps_back_to_it() -> None:
    for i, entry in enumerate(TABLE):
        assert nearest_action(TABLE, entry.motion(), 1.5) == i


def test_a_controllers_motion_takes_the_size_nearest_in_ratio() -> None:
    up = Action.RIGHT_SLIDE_UP
    driver = driver_of(up)

    def slide(opening_deg: float) -> Motion:
        return Motion(up.mode, driver, delta_rad=opening_sign(driver) * math.radians(opening_deg))

    def size(i: int) -> float:
        return round(math.degrees(TABLE[i].step_rad), 3)

    assert [size(nearest_action(TABLE, slide(x), 1.5)) for x in (0.3, 1.2, 3.0, 5.0, 12.0, 45.0)] == [
        0.5, 2.0, 2.0, 8.0, 8.0, 24.0]
    absolute = Motion(up.mode, driver, target_rad=1.5 + opening_sign(driver) * math.radians(8.0))
    assert size(nearest_action(TABLE, absolute, 1.5)) == 8.0
    closing = slide(-3.0)  # a driver never closes: the nearest is the re-seat on that chain
    assert TABLE[nearest_action(TABLE, closing, 1.5)].kind is Kind.RESEAT


@pytest.mark.parametrize(
    ("a", "expected"),
    [
        ((0.9, 0.5), ("slide", Action.RIGHT_SLIDE_UP, 12.0)),
        ((0.9, -1.0), ("slide", Action.RIGHT_SLIDE_DOWN, 24.0)),
        ((-0.9, 0.25), ("slide", Action.LEFT_SLIDE_UP, 6.0)),
        ((-3.0, -7.0), ("slide", Action.LEFT_SLIDE_DOWN, 24.0)),  # clipped to [-1, 1]
        ((0.0, 0.3), ("roll", Action.ROTATE_CCW, 0.0)),
        ((0.2, -0.3), ("roll", Action.ROTATE_CW, 0.0)),
        ((0.9, 0.001), ("reseat", None, 0.0)),
    ],
)
def test_the_continuous_command_decodes_to_its_mode_direction_and_size(
    a: tuple[float, float], expected: tuple[str, Action | None, float]
) -> None:
    chosen = continuous_action(np.array(a), math.radians(24.0))
    assert (chosen.kind.value, chosen.action, round(math.degrees(chosen.step_rad), 6)) == expected


def test_step_sizes_are_sorted_and_bad_ones_are_refused_in_one_line() -> None:
    assert step_sizes_rad([8, 0.5]) == (math.radians(0.5), math.radians(8.0))
    for bad, message in (([], "expected 1 to 8 step sizes, found 0"), ([1, 1], "expected distinct step sizes"),
                         ([math.nan], "found nan"), (["x"], "expected a sequence of numbers")):
        with pytest.raises(ValueError, match=message.replace("(", r"\(")):
            step_sizes_rad(bad)
