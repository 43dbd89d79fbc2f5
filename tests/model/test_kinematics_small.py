"""The few-state path of :func:`vfopt.model.kinematics.slide_right_chain` gives the numpy path's doubles.

Arrays of up to :data:`~vfopt.model.kinematics.SMALL_CHAIN` states run one state at a time in
``math`` (the servo's finite differences and halvings); larger ones in numpy. Every field must be
the same double with the same shape, or closed-loop runs would change with the size of a call.
"""

from __future__ import annotations

import numpy as np
import pytest

from vfopt.model import kinematics
from vfopt.model.geometry import REFERENCE_HAND, Rectangle
from vfopt.model.state import Mode

FIELDS = ("theta_left", "theta_right", "x", "y", "yaw", "cos_arg", "palm_corner")
OBJECTS = (Rectangle(0.025, 0.025), Rectangle(0.020, 0.020), Rectangle(0.030, 0.018))


def _through_numpy(monkeypatch: pytest.MonkeyPatch, *args: object) -> kinematics.ChainArrays:
    with monkeypatch.context() as m:
        m.setattr(kinematics, "SMALL_CHAIN", -1)
        return kinematics.chain(*args)  # type: ignore[arg-type]


def _assert_same(small: kinematics.ChainArrays, big: kinematics.ChainArrays) -> None:
    for name in FIELDS:
        a, b = np.asarray(getattr(small, name)), np.asarray(getattr(big, name))
        assert a.shape == b.shape and a.dtype == b.dtype, name
        assert np.array_equal(a, b, equal_nan=a.dtype != bool), name


@pytest.mark.parametrize("mode", (Mode.SLIDE_RIGHT, Mode.SLIDE_LEFT))
@pytest.mark.parametrize("obj", OBJECTS, ids=("cube", "small", "rect"))
def test_few_states_are_bit_identical_to_the_numpy_path(monkeypatch: pytest.MonkeyPatch, mode: Mode,
                                                         obj: Rectangle) -> None:
    rng = np.random.default_rng(11)
    closes = 0
    for trial in range(300):
        n = 1 + trial % kinematics.SMALL_CHAIN
        # beyond the travel on both sides too: states that do not close, and both corner choices
        d_left, d_right = rng.uniform(0.04, 0.16, n), rng.uniform(0.04, 0.16, n)
        k = int(rng.integers(-2, 5))
        small = kinematics.chain(REFERENCE_HAND, obj, mode, d_left, d_right, k)
        _assert_same(small, _through_numpy(monkeypatch, REFERENCE_HAND, obj, mode, d_left, d_right, k))
        closes += int(np.sum(small.closes))
    assert 0 < closes < sum(1 + t % kinematics.SMALL_CHAIN for t in range(300))  # both sides compared


@pytest.mark.parametrize("shapes", (((), (3,)), ((3,), ()), ((1,), (4,)), ((2, 3), (3,)), ((0,), (0,))))
def test_broadcast_shapes_and_empty_arrays_match(monkeypatch: pytest.MonkeyPatch,
                                                 shapes: tuple[tuple[int, ...], tuple[int, ...]]) -> None:
    rng = np.random.default_rng(3)
    d_left, d_right = rng.uniform(0.06, 0.14, shapes[0]), rng.uniform(0.06, 0.14, shapes[1])
    for mode in (Mode.SLIDE_RIGHT, Mode.SLIDE_LEFT):
        small = kinematics.chain(REFERENCE_HAND, OBJECTS[0], mode, d_left, d_right, 1)
        _assert_same(small, _through_numpy(monkeypatch, REFERENCE_HAND, OBJECTS[0], mode, d_left, d_right, 1))


def test_states_that_are_not_finite_match(monkeypatch: pytest.MonkeyPatch) -> None:
    d_left, d_right = np.array([0.09, np.inf, np.nan]), np.array([0.10, 0.10, 0.10])
    with np.errstate(invalid="ignore"):
        small = kinematics.chain(REFERENCE_HAND, OBJECTS[0], Mode.SLIDE_RIGHT, d_left, d_right, 1)
        big = _through_numpy(monkeypatch, REFERENCE_HAND, OBJECTS[0], Mode.SLIDE_RIGHT, d_left, d_right, 1)
    _assert_same(small, big)
    assert bool(small.closes[0]) and not bool(np.any(small.closes[1:]))
