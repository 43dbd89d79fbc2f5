""":func:`vfopt.model.kinematics.slide_right_chain` skips the bottom corner where the top one touches everywhere.

Where every state of an array has the top corner touching (its chain closes and converges), the corner
choice picks the top in every state, so the bottom corner's chain is not solved. The reference below is
the function as it was (both corners always solved, then chosen state by state); every field must be the
same double with the same shape, or closed-loop runs would change.
"""

from __future__ import annotations

import numpy as np
import pytest

from vfopt.model import kinematics
from vfopt.model.geometry import REFERENCE_HAND, HandGeometry, Rectangle
from vfopt.model.kinematics import HALF_PI, ChainArrays, _centre, on_right_pad
from vfopt.model.state import Mode

FIELDS = ("theta_left", "theta_right", "x", "y", "yaw", "cos_arg", "palm_corner")
OBJECTS = (Rectangle(0.025, 0.025), Rectangle(0.020, 0.020), Rectangle(0.030, 0.018))


def _reference(hand: HandGeometry, obj: Rectangle, d_left: np.ndarray, d_right: np.ndarray, k: int) -> ChainArrays:
    f_w = hand.finger_width_m
    (top_sigma, top_tau), (bottom_sigma, bottom_tau) = obj.far_vertices(k)
    tl_top, tr_top, cos_top, c_top, s_top = on_right_pad(d_left + top_sigma, -(f_w + top_tau),
                                                          d_right + top_sigma, hand)
    tl_bot, tr_bot, cos_bot, c_bot, s_bot = on_right_pad(d_left + bottom_sigma, -(f_w + bottom_tau),
                                                          d_right + bottom_sigma, hand)
    top_closes = np.abs(cos_top) <= 1.0
    use_top = (top_closes & (tr_top >= tl_top)) | ~(top_closes | (np.abs(cos_bot) <= 1.0))
    theta_left = np.where(use_top, tl_top, tl_bot)
    theta_right = np.where(use_top, tr_top, tr_bot)
    cos_arg = np.where(use_top, cos_top, cos_bot)
    inconsistent = ~use_top & (tr_bot > tl_bot + 1e-12)
    cos_arg = np.where(inconsistent, np.inf, cos_arg)
    x, y = _centre(hand, obj, d_left, np.where(use_top, c_top, c_bot), np.where(use_top, s_top, s_bot), k)
    yaw = theta_left - HALF_PI + k * HALF_PI
    return ChainArrays(theta_left, theta_right, x, y, yaw, cos_arg, ~use_top)


def _assert_same(got: ChainArrays, want: ChainArrays) -> None:
    for name in FIELDS:
        a, b = np.asarray(getattr(got, name)), np.asarray(getattr(want, name))
        assert a.shape == b.shape and a.dtype == b.dtype, name
        assert np.array_equal(a, b, equal_nan=a.dtype != bool), name


@pytest.mark.parametrize("obj", OBJECTS, ids=("cube", "small", "rect"))
def test_the_top_corner_shortcut_gives_the_doubles_of_both_corners(obj: Rectangle) -> None:
    rng = np.random.default_rng(17)
    shortcut = mixed = 0
    for _ in range(400):
        n = int(rng.integers(kinematics.SMALL_CHAIN + 1, 300))
        centre, spread = rng.uniform(0.06, 0.14, 2), rng.choice([0.001, 0.01, 0.05])
        d_left = centre[0] + rng.uniform(-spread, spread, n)
        d_right = centre[1] + rng.uniform(-spread, spread, n)
        k = int(rng.integers(-2, 5))
        want = _reference(REFERENCE_HAND, obj, d_left, d_right, k)
        if (~want.palm_corner & want.closes).all():
            shortcut += 1
        else:
            mixed += 1
        for mode in (Mode.SLIDE_RIGHT, Mode.SLIDE_LEFT):
            if mode is Mode.SLIDE_RIGHT:
                _assert_same(kinematics.chain(REFERENCE_HAND, obj, mode, d_left, d_right, k), want)
            else:  # the mirror runs the same function on the mirrored hand
                got = kinematics.slide_right_chain(REFERENCE_HAND.mirrored(), obj, d_left, d_right, k)
                _assert_same(got, _reference(REFERENCE_HAND.mirrored(), obj, d_left, d_right, k))
    assert shortcut > 40 and mixed > 40  # both ways through were compared


@pytest.mark.parametrize("shapes", (((), (30,)), ((30,), ()), ((2, 15), (15,)), ((0,), (0,))))
def test_the_shortcut_keeps_broadcast_shapes(shapes: tuple[tuple[int, ...], tuple[int, ...]]) -> None:
    rng = np.random.default_rng(5)
    d_left, d_right = rng.uniform(0.095, 0.105, shapes[0]), rng.uniform(0.095, 0.105, shapes[1])
    got = kinematics.chain(REFERENCE_HAND, OBJECTS[0], Mode.SLIDE_RIGHT, d_left, d_right, 1)
    _assert_same(got, _reference(REFERENCE_HAND, OBJECTS[0], d_left, d_right, 1))
