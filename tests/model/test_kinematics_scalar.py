"""The one-state path of :func:`vfopt.model.kinematics.chain` gives the array path's doubles.

``chain`` with two scalar coordinates runs in ``math`` (the servo's single states); with
arrays in numpy (lattices, grids). Every field must be the same double, or closed-loop runs
would change with the way a caller happens to pass a state.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from vfopt.model import kinematics
from vfopt.model.geometry import REFERENCE_HAND, Rectangle
from vfopt.model.state import Mode

FIELDS = ("theta_left", "theta_right", "x", "y", "yaw", "cos_arg", "palm_corner")
OBJECTS = (Rectangle(0.025, 0.025), Rectangle(0.020, 0.020), Rectangle(0.030, 0.018))


def _same(a: float, b: float) -> bool:
    return bool(a == b) or (math.isnan(a) and math.isnan(b))


@pytest.mark.parametrize("mode", (Mode.SLIDE_RIGHT, Mode.SLIDE_LEFT))
@pytest.mark.parametrize("obj", OBJECTS, ids=("cube", "small", "rect"))
def test_one_state_is_bit_identical_to_the_array_path(mode: Mode, obj: Rectangle) -> None:
    rng = np.random.default_rng(7)
    # beyond the travel on both sides too: states that do not close, and both corner choices
    d_left, d_right = rng.uniform(0.04, 0.16, 400), rng.uniform(0.04, 0.16, 400)
    for k in range(-2, 5):
        arrays = kinematics.chain(REFERENCE_HAND, obj, mode, d_left, d_right, k)
        closes = 0
        for i in range(len(d_left)):
            one = kinematics.chain(REFERENCE_HAND, obj, mode, float(d_left[i]), float(d_right[i]), k)
            for name in FIELDS:
                assert _same(float(getattr(one, name)), float(getattr(arrays, name)[i])), (name, k, i)
            closes += bool(one.closes)
        assert 0 < closes < len(d_left)  # both sides of the closure boundary were compared


def test_numpy_scalars_take_the_one_state_path_and_arrays_do_not() -> None:
    obj = OBJECTS[0]
    one = kinematics.chain(REFERENCE_HAND, obj, Mode.SLIDE_LEFT, np.float64(0.09), np.float64(0.10), 1)
    zero_d = kinematics.chain(REFERENCE_HAND, obj, Mode.SLIDE_LEFT, np.array(0.09), np.array(0.10), 1)
    assert isinstance(one.theta_left, np.float64) and not isinstance(one.theta_left, np.ndarray)
    for name in FIELDS:
        assert _same(float(getattr(one, name)), float(getattr(zero_d, name)))


def test_one_state_rejects_a_rolling_mode() -> None:
    with pytest.raises(ValueError, match="expected a sliding mode"):
        kinematics.chain(REFERENCE_HAND, OBJECTS[0], Mode.ROTATE, 0.09, 0.10, 0)


@pytest.mark.parametrize("mode", (Mode.SLIDE_RIGHT, Mode.SLIDE_LEFT))
def test_feasible_one_is_feasible_of_one_state(mode: Mode) -> None:
    """Inside and beyond the travel and the joint limits, chains that close and not, and states on the limits
    themselves (tol 0): :func:`feasible_one` on a state's floats says what :func:`feasible` says of it."""
    rng = np.random.default_rng(3)
    hand, obj = REFERENCE_HAND, OBJECTS[0]
    d_left, d_right = rng.uniform(0.055, 0.14, 600), rng.uniform(0.055, 0.14, 600)
    d_left[:5] = hand.travel_min_m, hand.travel_max_m, hand.travel_max_m + 1e-9, 0.1, 0.1
    sol = kinematics.chain(hand, obj, mode, d_left, d_right, 0)
    for tol in (1e-9, 0.0):
        want = kinematics.feasible(hand, sol, d_left, d_right) if tol else (
            sol.closes & kinematics.within_limits(hand, sol.theta_left, sol.theta_right, d_left, d_right, tol=0.0))
        got = [kinematics.feasible_one(hand, float(sol.theta_left[i]), float(sol.theta_right[i]),
                                       float(sol.cos_arg[i]), float(d_left[i]), float(d_right[i]), tol)
               for i in range(len(d_left))]
        assert got == want.tolist(), tol
        assert 50 < sum(got) < len(got) - 50  # feasible states and infeasible ones
    # a joint angle exactly on its limit is inside; a hair beyond it is not
    limit = hand.left_range.max_rad
    assert kinematics.feasible_one(hand, limit, 1.0, 0.5, 0.1, 0.1, 0.0)
    assert not kinematics.feasible_one(hand, math.nextafter(limit, 4.0), 1.0, 0.5, 0.1, 0.1, 0.0)
    assert not kinematics.feasible_one(hand, 1.5, 1.0, math.inf, 0.1, 0.1)
    assert not kinematics.feasible_one(hand, math.nan, 1.0, 0.5, 0.1, 0.1)


@pytest.mark.parametrize("obj", OBJECTS, ids=("cube", "small", "rect"))
def test_the_one_state_slide_left_needs_only_the_widths_the_mirror_keeps(obj: Rectangle) -> None:
    """The one-state forms run slide-on-right's closed form on the mirrored state with the hand itself: it
    must read nothing the mirror changes (the joint ranges), so the hand and its mirror give the same
    doubles, and slide-on-left's one-state chain is still the array path's (which mirrors the hand)."""
    rng = np.random.default_rng(13)
    hand = REFERENCE_HAND
    # a hand whose ranges are far from symmetric, so that a look at them would show
    lopsided = type(hand)(left_range=type(hand.left_range).from_degrees(20.0, 170.0),
                          right_range=type(hand.right_range).from_degrees(60.0, 100.0))
    d_left, d_right = rng.uniform(0.04, 0.16, 200), rng.uniform(0.04, 0.16, 200)
    for h in (hand, lopsided):
        for k in range(4):
            arrays = kinematics.chain(h, obj, Mode.SLIDE_LEFT, d_left, d_right, k)
            for i in range(len(d_left)):
                dl, dr = float(d_left[i]), float(d_right[i])
                plain = kinematics._slide_right_floats(h, obj, dr, dl, -k)
                assert all(map(_same, plain, kinematics._slide_right_floats(h.mirrored(), obj, dr, dl, -k)))
                floats = kinematics.chain_floats(h, obj, Mode.SLIDE_LEFT, dl, dr, k)
                for name, value in zip(FIELDS, floats):
                    assert _same(float(value), float(getattr(arrays, name)[i])), (name, k, i)
                angles = kinematics.chain_angles(h, obj, Mode.SLIDE_LEFT, dl, dr, k)
                assert all(map(_same, angles, (floats[5], floats[0], floats[1])))


@pytest.mark.parametrize("mode", (Mode.SLIDE_RIGHT, Mode.SLIDE_LEFT))
@pytest.mark.parametrize("obj", OBJECTS, ids=("cube", "small", "rect"))
def test_chain_angles_arrays_are_the_chains_angles(mode: Mode, obj: Rectangle) -> None:
    """The fingers' part of :func:`chain` over arrays, without the object's pose: theta_L, theta_R and cos_arg
    the same doubles as chain's, for a few states (chain's loop in math) and many (numpy), where the top
    corner touches everywhere and where the bottom corner or no chain is the answer somewhere; slide-on-left
    on the hand itself, not its mirror (the closed form reads only the widths): on a lopsided hand too."""
    rng = np.random.default_rng(29)
    both = top_only = 0
    hand = REFERENCE_HAND
    lopsided = type(hand)(left_range=type(hand.left_range).from_degrees(20.0, 170.0),
                          right_range=type(hand.right_range).from_degrees(60.0, 100.0))
    for trial in range(120):
        h = (hand, lopsided)[trial % 2]
        n = int(rng.choice([1, 5, 8, 9, 83, 400]))
        centre = rng.uniform(0.07, 0.12, 2)
        spread = float(rng.choice([0.0005, 0.004, 0.06]))  # near one state (one corner) or all over
        d_left, d_right = (centre[i] + rng.uniform(-spread, spread, n) for i in range(2))
        k = int(rng.integers(-1, 5))
        want = kinematics.chain(h, obj, mode, d_left, d_right, k)
        got = kinematics.chain_angles_arrays(h, obj, mode, d_left, d_right, k)
        for name, value in zip(("theta_left", "theta_right", "cos_arg"), got):
            assert np.array_equal(value, getattr(want, name), equal_nan=True), (name, trial)
        both += bool(want.palm_corner.any()) and n > kinematics.SMALL_CHAIN
        top_only += not bool(want.palm_corner.any()) and n > kinematics.SMALL_CHAIN
    assert both > 3 and top_only > 3
    with pytest.raises(ValueError, match="sliding mode"):
        kinematics.chain_angles_arrays(REFERENCE_HAND, obj, Mode.ROTATE, np.ones(20) * 0.1, np.ones(20) * 0.1, 0)


def test_slide_left_state_from_position_is_the_mirrored_models() -> None:
    """Slide-on-left's inverse solves the mirror image on the model itself: the same doubles as on a mirrored
    model of its own (the old form), on a hand whose joint ranges are far from symmetric."""
    from vfopt.errors import InfeasibleStateError
    from vfopt.model import FingerState, KinematicModel

    hand = REFERENCE_HAND
    lopsided = type(hand)(left_range=type(hand.left_range).from_degrees(20.0, 170.0),
                          right_range=type(hand.right_range).from_degrees(60.0, 100.0))
    rng = np.random.default_rng(31)
    solved = 0
    for obj in OBJECTS:
        model = KinematicModel(lopsided, obj)
        mirrored = KinematicModel(lopsided.mirrored(), obj)
        for _ in range(200):
            x, y, k = float(rng.uniform(-0.01, 0.06)), float(rng.uniform(0.04, 0.16)), int(rng.integers(-1, 5))
            try:
                image = mirrored.state_from_position(hand.palm_width_m - x, y, -k, Mode.SLIDE_RIGHT,
                                                     within_travel=False)
            except InfeasibleStateError as err:  # the same refusal, message and all
                with pytest.raises(InfeasibleStateError) as refused:
                    model.state_from_position(x, y, k, Mode.SLIDE_LEFT, within_travel=False)
                assert str(refused.value) == str(err)
                continue
            want = FingerState(image.d_right_m, image.d_left_m, k % 4)
            assert model.state_from_position(x, y, k, Mode.SLIDE_LEFT, within_travel=False) == want
            solved += 1
    assert solved > 300
