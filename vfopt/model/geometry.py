"""Hand and object geometry: the fixed parameters of the kinematic model.

Frame (REFERENCE.md section 1): origin at the left finger pivot O, +x toward the right
pivot P = (w_p, 0), +y along the fingers away from the palm, rotations CCW-positive.
Finger angles are measured from +x; about pi/2 when a finger stands upright.
"""

from __future__ import annotations

import functools
import math
from dataclasses import dataclass, field

from vfopt.errors import ConfigError


def _require_positive(name: str, value: float) -> None:
    if not math.isfinite(value) or value <= 0.0:
        raise ConfigError(f"expected a finite number > 0, found {value!r}", key=name)


@dataclass(frozen=True, slots=True)
class AngleRange:
    """A closed interval of finger angles [min_rad, max_rad]."""

    min_rad: float
    max_rad: float

    def __post_init__(self) -> None:
        if not (math.isfinite(self.min_rad) and math.isfinite(self.max_rad)):
            raise ConfigError(f"expected finite angles, found {self}")
        if self.min_rad >= self.max_rad:
            raise ConfigError(f"expected min < max, found {self}")

    @classmethod
    def from_degrees(cls, low_deg: float, high_deg: float) -> AngleRange:
        return cls(math.radians(low_deg), math.radians(high_deg))

    def mirrored(self) -> AngleRange:
        """The range seen in the mirror x -> w_p - x, where an angle t becomes pi - t."""
        return AngleRange(math.pi - self.max_rad, math.pi - self.min_rad)


@dataclass(frozen=True, slots=True)
class HandGeometry:
    """The two-finger VF gripper.

    Parameters
    ----------
    palm_width_m
        w_p, pivot to pivot.
    finger_width_m
        f_w, from the line through a finger's pivot to its pad.
    travel_min_m, travel_max_m
        Range of d (pivot to the object's far edge, along a finger), both fingers.
    left_range, right_range
        Joint-angle ranges of the left and right finger.
    """

    palm_width_m: float = 0.05
    finger_width_m: float = 0.01
    travel_min_m: float = 0.065
    travel_max_m: float = 0.13
    left_range: AngleRange = field(default_factory=lambda: AngleRange.from_degrees(42.5, 142.5))
    right_range: AngleRange = field(default_factory=lambda: AngleRange.from_degrees(37.5, 137.5))

    def __post_init__(self) -> None:
        _require_positive("palm_width", self.palm_width_m)
        _require_positive("finger_width", self.finger_width_m)
        _require_positive("travel_min", self.travel_min_m)
        _require_positive("travel_max", self.travel_max_m)
        if self.travel_min_m >= self.travel_max_m:
            raise ConfigError(
                f"expected travel_min < travel_max, found {self.travel_min_m} >= {self.travel_max_m}",
                key="travel",
            )

    def mirrored(self) -> HandGeometry:
        """The same hand seen in the mirror x -> w_p - x: left and right swap roles."""
        return _mirrored_hand(self)


@dataclass(frozen=True, slots=True)
class Rectangle:
    """A rectangular object (a square when width == height).

    ``width_m`` is the object-frame x extent: across the fingers when the orientation
    label alpha is 0 or 180 deg; ``height_m`` lies along the fingers then.

    The kinematics ask a shape two things for each orientation label (``quarter_turns``):
    its extent along the sticking pad and across the grasp (:meth:`extents`), and the
    vertices of its far side that may touch the other pad (:meth:`far_vertices`). A
    convex polygon answers the same two questions; only the 90 deg roll is specific
    to rectangles.
    """

    width_m: float
    height_m: float

    def __post_init__(self) -> None:
        _require_positive("object.width", self.width_m)
        _require_positive("object.height", self.height_m)

    @classmethod
    def square(cls, side_m: float) -> Rectangle:
        return cls(side_m, side_m)

    @property
    def is_square(self) -> bool:
        return self.width_m == self.height_m

    def extents(self, quarter_turns: int) -> tuple[float, float]:
        """(along the sticking pad, across the grasp) for orientation label k."""
        if quarter_turns % 2 == 0:
            return self.height_m, self.width_m
        return self.width_m, self.height_m

    def far_vertices(self, quarter_turns: int) -> tuple[tuple[float, float], ...]:
        """Candidate contact vertices (sigma, tau) in the sticking pad's frame.

        sigma is along the pad measured from the flush face's fingertip-side end (<= 0),
        tau the distance from the pad (>= 0). First the fingertip-side (top) corner,
        then the palm-side (bottom) corner of the far face.
        """
        along, across = self.extents(quarter_turns)
        return ((0.0, across), (-along, across))

    def outline(self, quarter_turns: int) -> tuple[tuple[float, float], ...]:
        """All four vertices (sigma, tau) in the sticking pad's frame, CCW in that frame."""
        along, across = self.extents(quarter_turns)
        return ((0.0, 0.0), (0.0, across), (-along, across), (-along, 0.0))


REFERENCE_HAND = HandGeometry()
REFERENCE_OBJECT = Rectangle.square(0.025)


@functools.lru_cache(maxsize=16)
def _mirrored_hand(hand: HandGeometry) -> HandGeometry:
    """Built once per hand: every slide-left chain evaluation mirrors the hand (hundreds a second in the servo)."""
    return HandGeometry(
        palm_width_m=hand.palm_width_m,
        finger_width_m=hand.finger_width_m,
        travel_min_m=hand.travel_min_m,
        travel_max_m=hand.travel_max_m,
        left_range=hand.right_range.mirrored(),
        right_range=hand.left_range.mirrored(),
    )
