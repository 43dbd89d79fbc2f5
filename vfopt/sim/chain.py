r"""The closed chain driven by one finger: what the plant solves at every step.

The model's closed forms (:mod:`vfopt.model.kinematics`) map a finger state
(d_L, d_R) to finger angles. The plant needs the other direction: in a sliding mode the
position finger's angle is given and the sticking contact is fixed, and the sliding
contact follows. Both cases have closed forms too (no root finder).

Slide on right ({high, low}): the object is flush on the left pad with the far face's
vertices q = (d_L + sigma, -(f_w + tau)) in the left finger's frame
(:meth:`Rectangle.far_vertices`), so its pose follows from theta_L alone. A vertex V
touches the right pad where (V - P) . n(theta_R) = -f_w, n(t) = (sin t, -cos t).

- The left finger drives: V = R(theta_L) q is known, and the right finger, closing
  (theta_R increasing) onto the object, stops at the first vertex it meets:
  :math:`\theta_R = \min_V [\angle(V - P) - \operatorname{atan2}(f_w, s_V)]`,
  :math:`s_V = \sqrt{|V - P|^2 - f_w^2}` its pad coordinate.
- The right finger drives: :math:`|q| \sin(\theta_R - \theta_L - \angle q) = w_p \sin\theta_R - f_w`
  gives each vertex's theta_L on the branch where closing the left finger (theta_L
  decreasing) moves the vertex into the pad, and the left finger stops at the first one:
  :math:`\theta_L = \max_V [\theta_R - \angle q - \arcsin((w_p \sin\theta_R - f_w)/|q|)]`.

Either way d_R = s_V - sigma_V of the touching vertex (d to the far edge, as in
:class:`FingerState`). Slide on left is the mirror image, computed through
:meth:`HandGeometry.mirrored` as the model does.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from vfopt.backends import Finger
from vfopt.model import roll
from vfopt.model.geometry import HandGeometry, Rectangle
from vfopt.model.kinematics import HALF_PI
from vfopt.model.state import FingerState, Mode, ObjectPose


@dataclass(frozen=True, slots=True)
class Driven:
    """One solution of a chain driven by one finger."""

    theta_left_rad: float
    theta_right_rad: float
    state: FingerState
    pose: ObjectPose


def drive_slide(
    hand: HandGeometry, obj: Rectangle, mode: Mode, state: FingerState, driver: Finger, theta_rad: float
) -> Driven | None:
    """The sliding chain of ``mode`` with ``driver`` at ``theta_rad`` and the sticking contact of ``state``.

    Returns None where no vertex of the object can touch the other pad.
    """
    if mode is Mode.SLIDE_RIGHT:
        return _slide_right(hand, obj, state.d_left_m, state.quarter_turns, driver, theta_rad)
    if mode is not Mode.SLIDE_LEFT:
        raise ValueError(f"expected a sliding mode, found {mode}")
    image = _slide_right(
        hand.mirrored(), obj, state.d_right_m, -state.quarter_turns, driver.other, math.pi - theta_rad
    )
    if image is None:
        return None
    return Driven(
        theta_left_rad=math.pi - image.theta_right_rad,
        theta_right_rad=math.pi - image.theta_left_rad,
        state=FingerState(image.state.d_right_m, image.state.d_left_m, state.quarter_turns % 4),
        pose=ObjectPose(hand.palm_width_m - image.pose.x_m, image.pose.y_m, -image.pose.yaw_rad),
    )


def _slide_right(
    hand: HandGeometry, obj: Rectangle, d_left: float, quarter_turns: int, driver: Finger, theta_rad: float
) -> Driven | None:
    w_p, f_w = hand.palm_width_m, hand.finger_width_m
    vertices = [(sigma, d_left + sigma, -(f_w + tau)) for sigma, tau in obj.far_vertices(quarter_turns)]
    if driver is Finger.LEFT:
        theta_left = theta_rad
        c, s = math.cos(theta_left), math.sin(theta_left)
        best: tuple[float, float, float] | None = None  # (theta_right, pad coordinate, sigma)
        for sigma, qa, qb in vertices:
            px, py = c * qa - s * qb - w_p, s * qa + c * qb
            pad_sq = px * px + py * py - f_w * f_w
            if pad_sq <= 0.0:
                continue
            pad = math.sqrt(pad_sq)
            theta_right = math.atan2(py, px) - math.atan2(f_w, pad)
            if best is None or theta_right < best[0]:
                best = (theta_right, pad, sigma)
        if best is None:
            return None
        theta_right, pad, sigma = best
    else:
        theta_right = theta_rad
        rhs = w_p * math.sin(theta_right) - f_w
        chosen: tuple[float, float, float, float] | None = None  # (theta_left, qa, qb, sigma)
        for sigma, qa, qb in vertices:
            norm = math.hypot(qa, qb)
            ratio = rhs / norm
            if abs(ratio) > 1.0:
                continue
            theta_left = theta_right - math.atan2(qb, qa) - math.asin(ratio)
            if chosen is None or theta_left > chosen[0]:
                chosen = (theta_left, qa, qb, sigma)
        if chosen is None:
            return None
        theta_left, qa, qb, sigma = chosen
        c, s = math.cos(theta_left), math.sin(theta_left)
        px, py = c * qa - s * qb - w_p, s * qa + c * qb
        pad = px * math.cos(theta_right) + py * math.sin(theta_right)
    along, across = obj.extents(quarter_turns)
    a, b = d_left - along / 2.0, -(f_w + across / 2.0)
    c, s = math.cos(theta_left), math.sin(theta_left)
    pose = ObjectPose(c * a - s * b, s * a + c * b, theta_left - HALF_PI + quarter_turns * HALF_PI)
    return Driven(theta_left, theta_right, FingerState(d_left, pad - sigma, quarter_turns % 4), pose)


# ---------------------------------------------------------------------------------------
# The roll
# ---------------------------------------------------------------------------------------

ROLL_TABLE_SAMPLES = 181
"""Samples of the roll angle phi on [0, 90 deg] in a :class:`RollTable` (0.5 deg apart)."""


@dataclass(frozen=True, slots=True, eq=False)
class RollTable:
    """The four-bar of one roll, tabulated once when it starts (:mod:`vfopt.model.roll`).

    ``driver`` is the finger that drives it (the right one for a CCW roll, the left for
    CW); ``usable`` is the number of leading samples where the chain closes within the
    joint limits; beyond them the roll cannot go on. The driver's angle is monotonic
    over the roll (it opens throughout), so phi is found from it by interpolation.
    """

    ccw: bool
    start: FingerState
    phi: np.ndarray
    theta_left: np.ndarray
    theta_right: np.ndarray
    usable: int
    blocked_by_limit: bool

    @property
    def driver(self) -> Finger:
        return Finger.RIGHT if self.ccw else Finger.LEFT

    def driver_angles(self) -> np.ndarray:
        return self.theta_right if self.ccw else self.theta_left

    def phi_for(self, theta_driver: float) -> float:
        """The roll angle where the driver is at ``theta_driver`` (clamped to the usable part)."""
        angles = self.driver_angles()[: self.usable]
        phis = self.phi[: self.usable]
        if len(angles) < 2:
            return 0.0
        if angles[-1] < angles[0]:
            angles, phis = angles[::-1], phis[::-1]
        return float(np.interp(theta_driver, angles, phis))

    @property
    def end_driver_rad(self) -> float:
        return float(self.driver_angles()[self.usable - 1])

    @property
    def complete(self) -> bool:
        return self.usable == len(self.phi)


def roll_table(hand: HandGeometry, obj: Rectangle, state: FingerState, ccw: bool) -> RollTable:
    """Tabulate the roll from ``state`` (CCW starts flush on the left pad, CW on the right)."""
    phi = np.linspace(0.0, HALF_PI, ROLL_TABLE_SAMPLES)
    sol = roll.roll_chain(hand, obj, ccw, state.d_left_m, state.d_right_m, state.quarter_turns, phi)
    closes = np.abs(sol.cos_arg) <= 1.0
    left, right = hand.left_range, hand.right_range
    tl, tr = sol.theta_left, sol.theta_right
    in_limits = (tl >= left.min_rad) & (tl <= left.max_rad) & (tr >= right.min_rad) & (tr <= right.max_rad)
    ok = closes & in_limits
    driver = tr if ccw else tl
    # the driver must keep opening; a reversal would make phi ambiguous
    steps = np.diff(driver)
    opening = steps <= 0.0 if ccw else steps >= 0.0
    ok[1:] &= np.cumprod(opening).astype(bool)
    usable = int(np.argmin(ok)) if not ok.all() else len(phi)
    blocked_by_limit = usable < len(phi) and bool(closes[usable]) and not bool(in_limits[usable])
    return RollTable(ccw, state, phi, np.asarray(tl), np.asarray(tr), usable, blocked_by_limit)


def roll_pose(hand: HandGeometry, obj: Rectangle, table: RollTable, phi: float) -> Driven:
    """The roll's configuration at ``phi`` (the state is the roll's start until it completes)."""
    start = table.start
    sol = roll.roll_chain(hand, obj, table.ccw, start.d_left_m, start.d_right_m, start.quarter_turns, phi)
    pose = ObjectPose(float(sol.x), float(sol.y), float(sol.yaw))
    return Driven(float(sol.theta_left), float(sol.theta_right), start, pose)
