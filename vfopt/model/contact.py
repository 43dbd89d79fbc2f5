"""Independent contact check: how far each object vertex is from each pad.

This does not use the closure equations, only the finger angles and the object pose,
so it can verify any configuration (a planned waypoint, a refined knot, a simulated
state): in a sliding mode the object lies flush on the sticking pad (two vertices at
gap 0), touches the other pad (one vertex at gap 0) and penetrates neither (no gap < 0).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from typing import TYPE_CHECKING, Protocol

from vfopt.lazy import lazy_module
from vfopt.model.geometry import HandGeometry, Rectangle
from vfopt.model.kinematics import rotation
from vfopt.model.state import ObjectPose

if TYPE_CHECKING:
    import numpy as np
    from numpy.typing import ArrayLike

    from vfopt.model.kinematics import FloatArray
else:
    np = lazy_module("numpy")


@dataclass(frozen=True, slots=True)
class PadGaps:
    """Signed distance (m) of each object vertex to each pad; negative = penetration.

    Arrays of shape (..., 4), vertices in the object frame's CCW order.
    """

    left: FloatArray
    right: FloatArray

    def residual(self, sticking: str) -> FloatArray:
        """Worst violation of 'flush on ``sticking`` pad, touching the other' (m, >= 0)."""
        stick, other = (self.left, self.right) if sticking == "left" else (self.right, self.left)
        stick_sorted = np.sort(stick, axis=-1)
        flush = np.abs(stick_sorted[..., :2]).max(axis=-1)
        touch = np.abs(other.min(axis=-1))
        penetration = np.maximum(0.0, -np.minimum(stick.min(axis=-1), other.min(axis=-1)))
        return np.asarray(np.maximum(np.maximum(flush, touch), penetration))


def object_vertices(obj: Rectangle, x: ArrayLike, y: ArrayLike, yaw: ArrayLike) -> tuple[FloatArray, FloatArray]:
    """World coordinates of the rectangle's corners, each of shape (..., 4)."""
    hw, hh = obj.width_m / 2.0, obj.height_m / 2.0
    local = np.array([[hw, hh], [-hw, hh], [-hw, -hh], [hw, -hh]])
    c, s = rotation(np.asarray(yaw, dtype=float)[..., None])
    vx = np.asarray(x, dtype=float)[..., None] + c * local[:, 0] - s * local[:, 1]
    vy = np.asarray(y, dtype=float)[..., None] + s * local[:, 0] + c * local[:, 1]
    return vx, vy


def pad_gaps(
    hand: HandGeometry,
    obj: Rectangle,
    theta_left: ArrayLike,
    theta_right: ArrayLike,
    x: ArrayLike,
    y: ArrayLike,
    yaw: ArrayLike,
) -> PadGaps:
    """Gaps of the object's vertices to the left pad and to the right pad."""
    vx, vy = object_vertices(obj, x, y, yaw)
    cl, sl = rotation(np.asarray(theta_left, dtype=float)[..., None])
    cr, sr = rotation(np.asarray(theta_right, dtype=float)[..., None])
    f_w = hand.finger_width_m
    # n(t) = (sin t, -cos t) points from the left pad toward the object.
    left = vx * sl - vy * cl - f_w
    right = -((vx - hand.palm_width_m) * sr - vy * cr) - f_w
    return PadGaps(left=np.asarray(left), right=np.asarray(right))


def worst_pad_gap(
    hand: HandGeometry,
    obj: Rectangle,
    theta_left: ArrayLike,
    theta_right: ArrayLike,
    x: ArrayLike,
    y: ArrayLike,
    yaw: ArrayLike,
) -> FloatArray:
    """The smallest of :func:`pad_gaps`' eight gaps (four vertices, two pads), of the broadcast shape.

    The same doubles (each gap made by the same operations in the same order; a minimum rounds nothing), with the
    vertices on a leading axis: :func:`pad_gaps`' arrays end in an axis of four, where numpy's loops run four
    elements at a time (a roll's check of 80 states by 30 samples: 0.57 against 0.27 ms; of 5 by 30, 72 against
    50 us).
    """
    c, s = rotation(np.asarray(yaw, dtype=float))
    cl, sl = rotation(np.asarray(theta_left, dtype=float))
    cr, sr = rotation(np.asarray(theta_right, dtype=float))
    f_w, w_p = hand.finger_width_m, hand.palm_width_m
    hw, hh = obj.width_m / 2.0, obj.height_m / 2.0
    vertex = (4,) + (1,) * c.ndim  # object_vertices' order, on the leading axis
    lx, ly = np.array([hw, -hw, -hw, hw]).reshape(vertex), np.array([hh, hh, -hh, -hh]).reshape(vertex)
    vx = np.asarray(x, dtype=float) + c * lx - s * ly
    vy = np.asarray(y, dtype=float) + s * lx + c * ly
    left = vx * sl - vy * cl - f_w
    right = -((vx - w_p) * sr - vy * cr) - f_w
    return np.asarray(np.minimum(left.min(axis=0), right.min(axis=0)))


class _Placed(Protocol):
    """Anything with finger angles and an object pose (a Configuration, a trajectory sample)."""

    @property
    def theta_left_rad(self) -> float: ...

    @property
    def theta_right_rad(self) -> float: ...

    @property
    def object(self) -> ObjectPose: ...


def pad_gaps_of(hand: HandGeometry, obj: Rectangle, placed: Sequence[_Placed]) -> PadGaps:
    """:func:`pad_gaps` of many configurations at once (arrays of shape (len(placed), 4))."""
    return pad_gaps(
        hand,
        obj,
        np.array([c.theta_left_rad for c in placed]),
        np.array([c.theta_right_rad for c in placed]),
        np.array([c.object.x_m for c in placed]),
        np.array([c.object.y_m for c in placed]),
        np.array([c.object.yaw_rad for c in placed]),
    )
