r"""The closed-form chains of :mod:`vfopt.model` as CasADi expressions (same formulas).

These mirror :func:`vfopt.model.kinematics.point_on_right_pad`,
:func:`~vfopt.model.kinematics.slide_right_chain` (and its mirror image, slide-on-left) and
:func:`vfopt.model.roll.roll_ccw_chain` (and the clockwise mirror), so a knot's finger
angles and object pose are differentiable functions of its finger state. The one
discrete choice of a sliding chain, which far corner touches the other pad, is made as
the numpy closed form makes it (``palm=None``: an ``if_else``, continuous where the corner
changes since both corners touch there, with a kink in the derivative), or fixed by an
input ``palm`` (0: the fingertip-side corner, 1: the palm-side one). ``tests/optimize``
checks every function against the numpy closed forms.

With ``safe=True`` the law-of-cosines argument is clipped before ``acos`` so that the
expressions stay finite off the chain (the MINLP evaluates the chains of modes it may not
choose); the NLP uses ``safe=False`` and bounds the argument by a constraint instead.

Imports CasADi: import this module only where CasADi is needed.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import casadi as ca

HALF_PI = ca.pi / 2.0
CLIP = 1.0 - 1e-9

Expr = Any  # casadi.SX or casadi.MX


@dataclass(frozen=True, slots=True)
class Geometry:
    """The model's lengths as expressions (parameters of an NLP, or numbers)."""

    palm_width: Expr
    finger_width: Expr
    along: Expr  # object extent along the sticking pad, for the segment's orientation label
    across: Expr  # object extent across the grasp


@dataclass(frozen=True, slots=True)
class Chain:
    """One configuration as expressions: finger angles, object centre and yaw, and the
    law-of-cosines argument (the chain closes where it is within [-1, 1]) and, for a slide
    whose corner is chosen automatically, ``consistent`` (>= 0 where the chosen corner is
    the touching one: the palm-side corner only where the fingers diverge)."""

    theta_left: Expr
    theta_right: Expr
    x: Expr
    y: Expr
    yaw: Expr
    cos_arg: Expr
    consistent: Expr = 1.0  # >= 0 where the chosen corner is the one that touches

    def mirrored(self, palm_width: Expr) -> Chain:
        return Chain(
            ca.pi - self.theta_right,
            ca.pi - self.theta_left,
            palm_width - self.x,
            self.y,
            -self.yaw,
            self.cos_arg,
            self.consistent,
        )


def point_on_right_pad(qa: Expr, qb: Expr, s: Expr, palm_width: Expr, finger_width: Expr,
                       safe: bool = False) -> tuple[Expr, Expr, Expr]:
    """Solve R(theta_L) q = P + R(theta_R) (s, f_w); see the numpy version."""
    q_sq = qa * qa + qb * qb
    q_norm = ca.sqrt(q_sq)
    cos_arg = (q_sq + palm_width * palm_width - s * s - finger_width * finger_width) / (2.0 * palm_width * q_norm)
    arg = ca.fmin(ca.fmax(cos_arg, -CLIP), CLIP) if safe else cos_arg
    theta_left = ca.acos(arg) - ca.atan2(qb, qa)
    c, sn = ca.cos(theta_left), ca.sin(theta_left)
    corner_x = c * qa - sn * qb
    corner_y = sn * qa + c * qb
    theta_right = ca.atan2(corner_y, corner_x - palm_width) - ca.atan2(finger_width, s)
    return theta_left, theta_right, cos_arg


def slide_right(g: Geometry, d_left: Expr, d_right: Expr, quarter_turns: Expr, palm: Expr | None,
                safe: bool = False) -> Chain:
    """Object flush on the left pad, its far corner (``palm`` selects which) on the right pad.

    With ``palm=None`` the corner is chosen as the numpy closed form does: the fingertip
    corner where its solution closes and the fingers converge, else the palm-side one
    (``if_else``: continuous, with a kink in the derivative where the corner changes).
    """
    f_w = g.finger_width
    if palm is None:
        top = point_on_right_pad(d_left, -(f_w + g.across), d_right, g.palm_width, f_w, safe)
        bottom = point_on_right_pad(
            d_left - g.along, -(f_w + g.across), d_right - g.along, g.palm_width, f_w, safe
        )
        use_top = ca.logic_and(top[1] >= top[0], ca.fabs(top[2]) <= 1.0)
        theta_left = ca.if_else(use_top, top[0], bottom[0])
        theta_right = ca.if_else(use_top, top[1], bottom[1])
        cos_arg = ca.if_else(use_top, top[2], bottom[2])
        consistent = ca.if_else(use_top, 1.0, bottom[0] - bottom[1])
    else:
        sigma = -palm * g.along
        theta_left, theta_right, cos_arg = point_on_right_pad(
            d_left + sigma, -(f_w + g.across), d_right + sigma, g.palm_width, f_w, safe
        )
        consistent = (1.0 - 2.0 * palm) * (theta_right - theta_left)
    a = d_left - g.along / 2.0
    b = -(f_w + g.across / 2.0)
    c, s = ca.cos(theta_left), ca.sin(theta_left)
    yaw = theta_left - HALF_PI + quarter_turns * HALF_PI
    return Chain(theta_left, theta_right, c * a - s * b, s * a + c * b, yaw, cos_arg, consistent)


def slide_left(g: Geometry, d_left: Expr, d_right: Expr, quarter_turns: Expr, palm: Expr | None,
               safe: bool = False) -> Chain:
    """Object flush on the right pad: the mirror image of :func:`slide_right`."""
    return slide_right(g, d_right, d_left, -quarter_turns, palm, safe).mirrored(g.palm_width)


def slide(g: Geometry, left_moves: bool, d_left: Expr, d_right: Expr, quarter_turns: Expr, palm: Expr | None,
          safe: bool = False) -> Chain:
    """The chain of slide-on-left (``left_moves``) or slide-on-right."""
    if left_moves:
        return slide_left(g, d_left, d_right, quarter_turns, palm, safe)
    return slide_right(g, d_left, d_right, quarter_turns, palm, safe)


@dataclass(frozen=True, slots=True)
class RollPoint:
    """The four-bar of a roll at one phi: the chain and the gaps (m) of the three corners
    that are not pinned to the pad the roll pushes against (each must stay >= 0)."""

    chain: Chain
    gaps: tuple[Expr, Expr, Expr]


def roll_ccw(g: Geometry, d_left: Expr, d_right: Expr, quarter_turns: Expr, phi: Expr,
             safe: bool = False) -> RollPoint:
    """A counter-clockwise roll at roll angle ``phi``, see :func:`vfopt.model.roll.roll_ccw_chain`.

    The gaps are those of corners A (pinned on the left pad), B and C to the right pad,
    whose pinned corner is D; against the left pad B, C and D are never inside
    (gaps h sin phi, a cos phi and their sum).
    """
    h, a, f_w = g.along, g.across, g.finger_width
    c, s = ca.cos(phi), ca.sin(phi)
    qa = d_left - h * c + a * s
    qb = -f_w - h * s - a * c
    theta_left, theta_right, cos_arg = point_on_right_pad(qa, qb, d_right - h, g.palm_width, f_w, safe)
    ca_ = d_left - 0.5 * (h * c - a * s)
    cb = -f_w - 0.5 * (h * s + a * c)
    cl, sl = ca.cos(theta_left), ca.sin(theta_left)
    yaw = theta_left - HALF_PI + quarter_turns * HALF_PI + phi
    chain = Chain(theta_left, theta_right, cl * ca_ - sl * cb, sl * ca_ + cl * cb, yaw, cos_arg)
    cr, sr = ca.cos(theta_right), ca.sin(theta_right)
    # Corners in the left pad's frame: A = (d_L, -f_w), B = A + R(phi)(-h, 0), C = A + R(phi)(0, -a).
    corners = ((d_left, -f_w), (d_left - h * c, -f_w - h * s), (d_left + a * s, -f_w - a * c))
    gaps = []
    for pa, pb in corners:
        vx = cl * pa - sl * pb
        vy = sl * pa + cl * pb
        gaps.append(-((vx - g.palm_width) * sr - vy * cr) - f_w)
    return RollPoint(chain, (gaps[0], gaps[1], gaps[2]))


def roll(g: Geometry, ccw: bool, d_left: Expr, d_right: Expr, quarter_turns: Expr, phi: Expr,
         safe: bool = False) -> RollPoint:
    """A roll either way; the clockwise one is the mirror image (its gaps are to the left pad)."""
    if ccw:
        return roll_ccw(g, d_left, d_right, quarter_turns, phi, safe)
    point = roll_ccw(g, d_right, d_left, -quarter_turns, phi, safe)
    return RollPoint(point.chain.mirrored(g.palm_width), point.gaps)


def roll_shift(g: Geometry, ccw: bool) -> tuple[Expr, Expr]:
    """(delta d_L, delta d_R) of a completed roll, as :func:`vfopt.model.roll.roll_shift`."""
    if ccw:
        return g.across, -g.along
    return -g.along, g.across
