"""Hand and object geometry: validation, mirror images, extents."""

from __future__ import annotations

import math

import pytest

from vfopt.errors import ConfigError
from vfopt.model.geometry import REFERENCE_HAND, REFERENCE_OBJECT, AngleRange, HandGeometry, Rectangle

BAD = [0.0, -0.01, math.nan, math.inf, -math.inf]


@pytest.mark.parametrize("value", BAD)
@pytest.mark.parametrize(
    ("field", "key"),
    [("palm_width_m", "palm_width"), ("finger_width_m", "finger_width"),
     ("travel_min_m", "travel_min"), ("travel_max_m", "travel_max")],
)
def test_hand_rejects_bad_sizes(field, key, value):
    with pytest.raises(ConfigError, match=r"expected a finite number > 0, found") as info:
        HandGeometry(**{field: value})
    assert info.value.key == key
    assert str(info.value).startswith(f"{key}: ")
    assert isinstance(info.value, ValueError)


@pytest.mark.parametrize("value", BAD)
def test_rectangle_rejects_bad_sizes(value):
    with pytest.raises(ConfigError, match=r"object\.width: expected a finite number > 0"):
        Rectangle(value, 0.02)
    with pytest.raises(ConfigError, match=r"object\.height: expected a finite number > 0"):
        Rectangle(0.02, value)
    with pytest.raises(ConfigError):
        Rectangle.square(value)


def test_travel_must_be_an_interval():
    with pytest.raises(ConfigError, match=r"travel: expected travel_min < travel_max, found 0\.13 >= 0\.065"):
        HandGeometry(travel_min_m=0.13, travel_max_m=0.065)
    with pytest.raises(ConfigError, match="travel_min < travel_max"):
        HandGeometry(travel_min_m=0.1, travel_max_m=0.1)


@pytest.mark.parametrize(("low", "high"), [(1.0, 1.0), (2.0, 1.0), (math.nan, 1.0), (0.0, math.inf)])
def test_angle_range_rejects_empty_or_nonfinite(low, high):
    with pytest.raises(ConfigError, match=r"expected (min < max|finite angles)"):
        AngleRange(low, high)


def test_angle_range_from_degrees_and_mirror():
    r = AngleRange.from_degrees(42.5, 142.5)
    assert r.min_rad == pytest.approx(math.radians(42.5)) and r.max_rad == pytest.approx(math.radians(142.5))
    m = r.mirrored()
    assert m.min_rad == pytest.approx(math.radians(37.5), abs=1e-15)
    assert m.max_rad == pytest.approx(math.radians(137.5), abs=1e-15)
    back = m.mirrored()
    assert back.min_rad == pytest.approx(r.min_rad, abs=1e-15)
    assert back.max_rad == pytest.approx(r.max_rad, abs=1e-15)


def _hands_close(a: HandGeometry, b: HandGeometry) -> bool:
    def close(x, y):
        return math.isclose(x, y, rel_tol=0.0, abs_tol=1e-15)

    return (
        a.palm_width_m == b.palm_width_m
        and a.finger_width_m == b.finger_width_m
        and a.travel_min_m == b.travel_min_m
        and a.travel_max_m == b.travel_max_m
        and close(a.left_range.min_rad, b.left_range.min_rad)
        and close(a.left_range.max_rad, b.left_range.max_rad)
        and close(a.right_range.min_rad, b.right_range.min_rad)
        and close(a.right_range.max_rad, b.right_range.max_rad)
    )


def test_hand_mirror_twice_is_identity_and_swaps_fingers():
    hand = HandGeometry(
        palm_width_m=0.06, finger_width_m=0.008, travel_min_m=0.05, travel_max_m=0.12,
        left_range=AngleRange.from_degrees(30, 150), right_range=AngleRange.from_degrees(60, 100),
    )
    m = hand.mirrored()
    assert m.left_range.min_rad == pytest.approx(math.radians(80))
    assert m.left_range.max_rad == pytest.approx(math.radians(120))
    assert m.right_range.min_rad == pytest.approx(math.radians(30))
    assert m.right_range.max_rad == pytest.approx(math.radians(150))
    assert not _hands_close(m, hand)
    assert _hands_close(m.mirrored(), hand)
    # The reference ranges are mirror images of each other.
    assert _hands_close(REFERENCE_HAND.mirrored(), REFERENCE_HAND)


def test_reference_values():
    assert REFERENCE_HAND.palm_width_m == 0.05 and REFERENCE_HAND.finger_width_m == 0.01
    assert (REFERENCE_HAND.travel_min_m, REFERENCE_HAND.travel_max_m) == (0.065, 0.13)
    assert REFERENCE_OBJECT.is_square and REFERENCE_OBJECT.width_m == 0.025


def test_rectangle_extents_and_vertices():
    r = Rectangle(0.02, 0.03)
    assert not r.is_square
    assert r.extents(0) == r.extents(2) == r.extents(-2) == (0.03, 0.02)
    assert r.extents(1) == r.extents(3) == r.extents(-1) == (0.02, 0.03)
    assert r.far_vertices(0) == ((0.0, 0.02), (-0.03, 0.02))
    assert r.far_vertices(1) == ((0.0, 0.03), (-0.02, 0.03))
    assert r.outline(1) == ((0.0, 0.0), (0.0, 0.03), (-0.02, 0.03), (-0.02, 0.0))
