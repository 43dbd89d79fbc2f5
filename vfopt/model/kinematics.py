r"""Closed-form kinematics of the two sliding modes (REFERENCE.md section 3).

In slide-on-right mode (friction {high, low}) the object is flush on the LEFT pad with
the fingertip-side end of its flush face at d_L; one vertex (sigma, tau) of its far side
(in the left pad's frame, see :meth:`Rectangle.far_vertices`) touches the right pad at
pad coordinate s = d_R + sigma. With R(t) the rotation by t, the left pad point at
coordinate s is R(theta_L) (s, -f_w) and the right pad point P + R(theta_R) (s, f_w), so
the closure is

.. math::

    R(\theta_L)\,q = P + R(\theta_R)\,(s, f_w), \qquad q = (d_L + \sigma, -(f_w + \tau)).

Taking norms gives the law of cosines
:math:`\cos(\theta_L + \angle q) = (|q|^2 + w_p^2 - s^2 - f_w^2) / (2 w_p |q|)`, and
:math:`\theta_R = \angle(R(\theta_L) q - P) - \operatorname{atan2}(f_w, s)`. No root finder.

The touching vertex is the one that leaves the other vertices outside the right pad:
for a rectangle the top corner where the fingers converge toward their tips
(theta_R >= theta_L), the bottom corner where they diverge.

Slide-on-left mode is the mirror image (x -> w_p - x, theta -> pi - theta, left and
right swapped) and is computed that way, so the two cannot drift apart.

Every function here takes numpy arrays (or scalars) and broadcasts, so the feasibility
of a whole lattice is one call. :func:`chain_angles` is the same closed form for one
state in plain ``math`` (about 20 times faster than numpy on scalars), for checks of a
single state; the two agree to a few units in the last place. :func:`chain` of one state, and
:func:`chain_floats`, run the array path's operations in ``math`` in the same order: the same
doubles (tests/model/test_kinematics_scalar.py), which the servo's decisions rely on.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

from vfopt.lazy import lazy_module
from vfopt.model.geometry import HandGeometry, Rectangle
from vfopt.model.state import Mode

if TYPE_CHECKING:
    import numpy as np
    from numpy.typing import ArrayLike, NDArray
    FloatArray = NDArray[np.float64]
    BoolArray = NDArray[np.bool_]
else:
    np = lazy_module("numpy")

HALF_PI = math.pi / 2.0


@dataclass(frozen=True, slots=True)
class ChainArrays:
    """Closed-chain solutions over an array of states (all fields broadcast alike).

    ``cos_arg`` is the law-of-cosines argument: the chain closes where |cos_arg| <= 1.
    ``palm_corner`` is True where the palm-side far corner is the one touching.
    """

    theta_left: FloatArray
    theta_right: FloatArray
    x: FloatArray
    y: FloatArray
    yaw: FloatArray
    cos_arg: FloatArray
    palm_corner: BoolArray

    @property
    def closes(self) -> BoolArray:
        return np.abs(self.cos_arg) <= 1.0

    def mirrored(self, palm_width_m: float) -> ChainArrays:
        """The chain seen in the mirror x -> w_p - x: left and right finger swap."""
        return ChainArrays(
            theta_left=np.pi - self.theta_right,
            theta_right=np.pi - self.theta_left,
            x=palm_width_m - self.x,
            y=self.y,
            yaw=-self.yaw,
            cos_arg=self.cos_arg,
            palm_corner=self.palm_corner,
        )


def rotation(t: ArrayLike) -> tuple[FloatArray, FloatArray]:
    """(cos t, sin t), the two entries of R(t)."""
    t = np.asarray(t, dtype=float)
    return np.cos(t), np.sin(t)


def point_on_right_pad(
    qa: ArrayLike, qb: ArrayLike, s: ArrayLike, hand: HandGeometry
) -> tuple[FloatArray, FloatArray, FloatArray]:
    """Solve R(theta_L) q = P + R(theta_R) (s, f_w) for (theta_L, theta_R).

    Returns (theta_L, theta_R, cos_arg); where |cos_arg| > 1 the chain does not close
    and the angles are those of the clipped argument (meaningless, but finite).
    """
    theta_left, theta_right, cos_arg, _, _ = on_right_pad(qa, qb, s, hand)
    return theta_left, theta_right, cos_arg


def on_right_pad(
    qa: ArrayLike, qb: ArrayLike, s: ArrayLike, hand: HandGeometry
) -> tuple[FloatArray, FloatArray, FloatArray, FloatArray, FloatArray]:
    """:func:`point_on_right_pad`, and (cos theta_L, sin theta_L), which the object's centre needs too."""
    qa = np.asarray(qa, dtype=float)
    qb = np.asarray(qb, dtype=float)
    s = np.asarray(s, dtype=float)
    w_p = hand.palm_width_m
    f_w = hand.finger_width_m
    q_sq = qa * qa + qb * qb
    q_norm = np.sqrt(q_sq)
    cos_arg = (q_sq + w_p * w_p - s * s - f_w * f_w) / (2.0 * w_p * q_norm)
    # np.minimum(np.maximum(.)) is np.clip (nan stays nan) without its Python wrapper
    theta_left = np.arccos(np.minimum(np.maximum(cos_arg, -1.0), 1.0)) - np.arctan2(qb, qa)
    c, sn = rotation(theta_left)
    corner_x = c * qa - sn * qb
    corner_y = sn * qa + c * qb
    theta_right = np.arctan2(corner_y, corner_x - w_p) - np.arctan2(f_w, s)
    return theta_left, theta_right, cos_arg, c, sn


def slide_right_chain(
    hand: HandGeometry, obj: Rectangle, d_left: ArrayLike, d_right: ArrayLike, quarter_turns: int
) -> ChainArrays:
    """Object flush on the left pad, sliding along the right finger ({high, low})."""
    d_left = np.asarray(d_left, dtype=float)
    d_right = np.asarray(d_right, dtype=float)
    if d_left.size <= SMALL_CHAIN and d_right.size <= SMALL_CHAIN:
        left, right = np.broadcast_arrays(d_left, d_right)
        small = _small_slide_right(hand, obj, left, right, quarter_turns)
        if small is not None:
            return small
    theta_left, theta_right, cos_arg, use_top, top, bottom = _right_corner_arrays(hand, obj, d_left, d_right,
                                                                                  quarter_turns)
    # the rotation of the chosen corner's theta_L is already at hand
    c, s = top if bottom is None else (np.where(use_top, top[0], bottom[0]), np.where(use_top, top[1], bottom[1]))
    x, y = _centre(hand, obj, d_left, c, s, quarter_turns)
    yaw = theta_left - HALF_PI + quarter_turns * HALF_PI
    return ChainArrays(theta_left, theta_right, x, y, yaw, cos_arg, ~use_top)


def _right_corner_arrays(
    hand: HandGeometry, obj: Rectangle, d_left: FloatArray, d_right: FloatArray, quarter_turns: int
) -> tuple[FloatArray, FloatArray, FloatArray, BoolArray, tuple[FloatArray, FloatArray],
           tuple[FloatArray, FloatArray] | None]:
    """:func:`slide_right_chain`'s corner choice on arrays: (theta_L, theta_R, cos_arg, where the top corner is
    used, (cos, sin) of the top corner's theta_L, the bottom corner's (None where the top is used everywhere))."""
    f_w = hand.finger_width_m
    (top_sigma, top_tau), (bottom_sigma, bottom_tau) = obj.far_vertices(quarter_turns)
    tl_top, tr_top, cos_top, c_top, s_top = on_right_pad(
        d_left + top_sigma, -(f_w + top_tau), d_right + top_sigma, hand
    )
    top_touches = (np.abs(cos_top) <= 1.0) & (tr_top >= tl_top)
    if top_touches.all():  # the top corner everywhere: what follows would pick it in every state
        return tl_top, tr_top, cos_top, top_touches, (c_top, s_top), None
    tl_bot, tr_bot, cos_bot, c_bot, s_bot = on_right_pad(
        d_left + bottom_sigma, -(f_w + bottom_tau), d_right + bottom_sigma, hand
    )
    # The top corner touches where the fingers converge toward their tips; there the
    # bottom corner is outside the right pad by along * sin(theta_R - theta_L) >= 0.
    # A diverging top-corner solution puts the bottom corner into the right pad, so it
    # is never a fallback; the top is reported only where neither chain closes.
    top_closes = np.abs(cos_top) <= 1.0
    use_top = (top_closes & (tr_top >= tl_top)) | ~(top_closes | (np.abs(cos_bot) <= 1.0))
    theta_left = np.where(use_top, tl_top, tl_bot)
    theta_right = np.where(use_top, tr_top, tr_bot)
    cos_arg = np.where(use_top, cos_top, cos_bot)
    # A bottom-corner solution must itself be diverging, or neither corner is consistent.
    inconsistent = ~use_top & (tr_bot > tl_bot + 1e-12)
    cos_arg = np.where(inconsistent, np.inf, cos_arg)
    return theta_left, theta_right, cos_arg, use_top, (c_top, s_top), (c_bot, s_bot)


def chain_angles_arrays(hand: HandGeometry, obj: Rectangle, mode: Mode, d_left: ArrayLike, d_right: ArrayLike,
                        quarter_turns: int) -> tuple[FloatArray, FloatArray, FloatArray]:
    """(theta_L, theta_R, cos_arg) of :func:`chain` over arrays of states: the same doubles, without the
    object's pose (some ten numpy calls fewer, for callers that check the fingers only: the slip budget)."""
    d_left = np.asarray(d_left, dtype=float)
    d_right = np.asarray(d_right, dtype=float)
    if d_left.size <= SMALL_CHAIN and d_right.size <= SMALL_CHAIN:  # chain's loop in math
        sol = chain(hand, obj, mode, d_left, d_right, quarter_turns)
        return sol.theta_left, sol.theta_right, sol.cos_arg
    if mode is Mode.SLIDE_RIGHT:
        theta_left, theta_right, cos_arg, *_ = _right_corner_arrays(hand, obj, d_left, d_right, quarter_turns)
        return theta_left, theta_right, cos_arg
    if mode is Mode.SLIDE_LEFT:  # the mirror, as slide_left_chain, with the hand itself (see chain_floats)
        theta_left, theta_right, cos_arg, *_ = _right_corner_arrays(hand, obj, d_right, d_left, -quarter_turns)
        return np.pi - theta_right, np.pi - theta_left, cos_arg
    raise ValueError(f"expected a sliding mode, found {mode}")


def slide_left_chain(
    hand: HandGeometry, obj: Rectangle, d_left: ArrayLike, d_right: ArrayLike, quarter_turns: int
) -> ChainArrays:
    """Object flush on the right pad, sliding along the left finger ({low, high})."""
    mirrored = slide_right_chain(hand.mirrored(), obj, d_right, d_left, -quarter_turns)
    return mirrored.mirrored(hand.palm_width_m)


def chain(
    hand: HandGeometry,
    obj: Rectangle,
    mode: Mode,
    d_left: ArrayLike,
    d_right: ArrayLike,
    quarter_turns: int,
) -> ChainArrays:
    """The sliding-mode chain for ``mode`` (SLIDE_LEFT or SLIDE_RIGHT).

    For one state (both coordinates Python or numpy scalars) the same equations run in
    ``math`` (:func:`_scalar_chain`), bit for bit the numpy result on this platform's libm
    (tests/model/test_kinematics_scalar.py) at about a tenth of the time: the servo solves
    single states hundreds of times a decision.
    """
    if isinstance(d_left, float) and isinstance(d_right, float):
        return _scalar_chain(hand, obj, mode, d_left, d_right, quarter_turns)
    if mode is Mode.SLIDE_RIGHT:
        return slide_right_chain(hand, obj, d_left, d_right, quarter_turns)
    if mode is Mode.SLIDE_LEFT:
        return slide_left_chain(hand, obj, d_left, d_right, quarter_turns)
    raise ValueError(f"expected a sliding mode, found {mode}")


def _scalar_chain(hand: HandGeometry, obj: Rectangle, mode: Mode, d_left: float, d_right: float,
                  quarter_turns: int) -> ChainArrays:
    """:func:`chain` of one state, in ``math``: the operations of :func:`slide_right_chain` in the same
    order (and its mirror for slide-on-left), so the results are the same doubles."""
    if mode is Mode.SLIDE_RIGHT:
        return _scalar_slide_right(hand, obj, d_left, d_right, quarter_turns)
    if mode is Mode.SLIDE_LEFT:
        m = _scalar_slide_right(hand, obj, d_right, d_left, -quarter_turns)  # (the hand: see chain_floats)
        w_p = hand.palm_width_m
        return ChainArrays(np.pi - m.theta_right, np.pi - m.theta_left, w_p - m.x, m.y, -m.yaw, m.cos_arg,
                           m.palm_corner)
    raise ValueError(f"expected a sliding mode, found {mode}")


def chain_floats(hand: HandGeometry, obj: Rectangle, mode: Mode, d_left: float, d_right: float,
                 quarter_turns: int) -> tuple[float, float, float, float, float, float, bool]:
    """:func:`chain` of one state as Python floats: (theta_L, theta_R, x, y, yaw, cos_arg, palm_corner).

    The doubles of :func:`_scalar_chain` (and so of the array path), without the numpy scalars: for
    callers that go on computing with them in ``math``. Slide-on-left is slide-on-right's closed form on
    the mirrored state, here (and in the other one-state forms) with the hand itself rather than
    ``hand.mirrored()``: the closed form reads only the palm and finger widths, which the mirror keeps
    (the joint ranges it swaps are not looked at), and the mirror's cache lookup hashes the whole hand,
    a fifth of a one-state chain (tests/model/test_kinematics_scalar.py holds both to the same doubles).
    """
    if mode is Mode.SLIDE_RIGHT:
        return _slide_right_floats(hand, obj, d_left, d_right, quarter_turns)
    if mode is Mode.SLIDE_LEFT:
        # the hand, not hand.mirrored(): the closed form reads only the widths, which the mirror keeps
        tl, tr, x, y, yaw, cos_arg, palm = _slide_right_floats(hand, obj, d_right, d_left, -quarter_turns)
        return math.pi - tr, math.pi - tl, hand.palm_width_m - x, y, -yaw, cos_arg, palm
    raise ValueError(f"expected a sliding mode, found {mode}")


def _f64(value: float) -> FloatArray:
    """A double as the numpy scalar the array functions return for one state."""
    return np.float64(value)


def _scalar_slide_right(hand: HandGeometry, obj: Rectangle, d_left: float, d_right: float,
                        quarter_turns: int) -> ChainArrays:
    theta_left, theta_right, x, y, yaw, cos_arg, palm = _slide_right_floats(hand, obj, d_left, d_right, quarter_turns)
    return ChainArrays(_f64(theta_left), _f64(theta_right), _f64(x), _f64(y), _f64(yaw), _f64(cos_arg),
                       np.bool_(palm))  # type: ignore[arg-type]


def _slide_right_floats(hand: HandGeometry, obj: Rectangle, d_left: float, d_right: float,
                        quarter_turns: int) -> tuple[float, float, float, float, float, float, bool]:
    """:func:`slide_right_chain` of one state as Python floats: (theta_L, theta_R, x, y, yaw, cos_arg, palm_corner)."""
    cos_arg, theta_left, theta_right, palm_corner, c, sn = _slide_right_corner(hand, obj, d_left, d_right,
                                                                               quarter_turns)
    x, y = _centre(hand, obj, d_left, c, sn, quarter_turns)  # (the rotation of the chosen theta_L is at hand)
    yaw = theta_left - HALF_PI + quarter_turns * HALF_PI
    return theta_left, theta_right, x, y, yaw, cos_arg, palm_corner


SMALL_CHAIN = 8
"""Arrays of at most this many states take :func:`_small_slide_right` (a loop in ``math``): below it
numpy's cost per call, some 40 calls a chain, outweighs its cost per state."""


def _small_slide_right(hand: HandGeometry, obj: Rectangle, d_left: FloatArray, d_right: FloatArray,
                       quarter_turns: int) -> ChainArrays | None:
    """:func:`slide_right_chain` of a few states (broadcast alike), one state at a time in ``math``: the
    same doubles (tests/model/test_kinematics_small.py). None where ``math`` refuses a state (a value
    numpy would make inf or nan), for the caller to take the numpy path."""
    shape = d_left.shape
    try:
        rows = [_slide_right_floats(hand, obj, dl, dr, quarter_turns)
                for dl, dr in zip(d_left.ravel().tolist(), d_right.ravel().tolist())]
    except (ValueError, ZeroDivisionError, OverflowError):
        return None
    columns = list(zip(*rows)) if rows else [()] * 7
    tl, tr, x, y, yaw, cos_arg = (np.array(col, dtype=float).reshape(shape) for col in columns[:6])
    return ChainArrays(tl, tr, x, y, yaw, cos_arg, np.array(columns[6], dtype=bool).reshape(shape))


def _scalar_on_right_pad(hand: HandGeometry, qa: float, qb: float, s: float) -> tuple[float, float, float]:
    """:func:`point_on_right_pad` for one state: (cos_arg, theta_L, theta_R)."""
    w_p, f_w = hand.palm_width_m, hand.finger_width_m
    q_sq = qa * qa + qb * qb
    cos_arg = (q_sq + w_p * w_p - s * s - f_w * f_w) / (2.0 * w_p * math.sqrt(q_sq))
    theta_left = math.acos(min(max(cos_arg, -1.0), 1.0)) - math.atan2(qb, qa)
    c, sn = math.cos(theta_left), math.sin(theta_left)
    theta_right = math.atan2(sn * qa + c * qb, c * qa - sn * qb - w_p) - math.atan2(f_w, s)
    return cos_arg, theta_left, theta_right


def chain_angles(
    hand: HandGeometry, obj: Rectangle, mode: Mode, d_left: float, d_right: float, quarter_turns: int
) -> tuple[float, float, float]:
    """(cos_arg, theta_L, theta_R) of one state in a sliding mode: :func:`chain` for a scalar.

    The same equations, corner choice and consistency rule as :func:`slide_right_chain`
    (slide-on-left by the mirror), in ``math``; the chain closes where |cos_arg| <= 1.
    """
    if mode is Mode.SLIDE_RIGHT:
        return _slide_right_angles(hand, obj, d_left, d_right, quarter_turns)
    if mode is Mode.SLIDE_LEFT:
        # (the hand, not its mirror: see chain_floats)
        cos_arg, theta_left, theta_right = _slide_right_angles(hand, obj, d_right, d_left, -quarter_turns)
        return cos_arg, math.pi - theta_right, math.pi - theta_left
    raise ValueError(f"expected a sliding mode, found {mode}")


def _slide_right_angles(
    hand: HandGeometry, obj: Rectangle, d_left: float, d_right: float, quarter_turns: int
) -> tuple[float, float, float]:
    cos_arg, theta_left, theta_right, _, _, _ = _slide_right_corner(hand, obj, d_left, d_right, quarter_turns)
    return cos_arg, theta_left, theta_right


def _slide_right_corner(
    hand: HandGeometry, obj: Rectangle, d_left: float, d_right: float, quarter_turns: int
) -> tuple[float, float, float, bool, float, float]:
    """(cos_arg, theta_L, theta_R, palm_corner, cos theta_L, sin theta_L) of one slide-on-right state:
    :func:`slide_right_chain`'s corner choice and consistency rule, with the same operations in the same order
    (no numpy). The top corner's :func:`_scalar_on_right_pad` is inline (the usual state needs no other)."""
    w_p, f_w = hand.palm_width_m, hand.finger_width_m
    (top_sigma, top_tau), (bottom_sigma, bottom_tau) = obj.far_vertices(quarter_turns)
    qa, qb, s = d_left + top_sigma, -(f_w + top_tau), d_right + top_sigma
    q_sq = qa * qa + qb * qb
    cos_arg = (q_sq + w_p * w_p - s * s - f_w * f_w) / (2.0 * w_p * math.sqrt(q_sq))
    theta_left = math.acos(min(max(cos_arg, -1.0), 1.0)) - math.atan2(qb, qa)
    c, sn = math.cos(theta_left), math.sin(theta_left)
    theta_right = math.atan2(sn * qa + c * qb, c * qa - sn * qb - w_p) - math.atan2(f_w, s)
    top_closes = abs(cos_arg) <= 1.0
    if top_closes and theta_right >= theta_left:  # the top corner touches: the bottom one is not looked at
        return cos_arg, theta_left, theta_right, False, c, sn
    bottom = _scalar_on_right_pad(hand, d_left + bottom_sigma, -(f_w + bottom_tau), d_right + bottom_sigma)
    if not (top_closes or abs(bottom[0]) <= 1.0):
        return cos_arg, theta_left, theta_right, False, c, sn
    c, sn = math.cos(bottom[1]), math.sin(bottom[1])
    if bottom[2] > bottom[1] + 1e-12:  # a bottom-corner solution must itself be diverging
        return math.inf, bottom[1], bottom[2], True, c, sn
    return bottom[0], bottom[1], bottom[2], True, c, sn


def object_centre_on_left_pad(
    hand: HandGeometry, obj: Rectangle, d_left: ArrayLike, theta_left: ArrayLike, quarter_turns: int
) -> tuple[FloatArray, FloatArray]:
    """c = R(theta_L) (d_L - along/2, -(f_w + across/2)) for an object flush on the left pad."""
    c, s = rotation(theta_left)
    return _centre(hand, obj, np.asarray(d_left, dtype=float), c, s, quarter_turns)


def _centre(hand: HandGeometry, obj: Rectangle, d_left: Any, cos_left: Any, sin_left: Any,
            quarter_turns: int) -> tuple[Any, Any]:
    """:func:`object_centre_on_left_pad` from cos and sin of theta_L, for arrays or plain floats alike."""
    along, across = obj.extents(quarter_turns)
    a = d_left - along / 2.0
    b = -(hand.finger_width_m + across / 2.0)
    return cos_left * a - sin_left * b, sin_left * a + cos_left * b


def within_limits(
    hand: HandGeometry,
    theta_left: ArrayLike,
    theta_right: ArrayLike,
    d_left: ArrayLike | None = None,
    d_right: ArrayLike | None = None,
    tol: float = 1e-9,
) -> BoolArray:
    """Joint-angle limits, and finger travel when d is given."""
    tl = np.asarray(theta_left)
    tr = np.asarray(theta_right)
    ok = (
        (tl >= hand.left_range.min_rad - tol)
        & (tl <= hand.left_range.max_rad + tol)
        & (tr >= hand.right_range.min_rad - tol)
        & (tr <= hand.right_range.max_rad + tol)
    )
    if d_left is not None and d_right is not None:
        ok = ok & within_travel(hand, d_left, d_right, tol)
    return np.asarray(ok, dtype=bool)


def within_travel(hand: HandGeometry, d_left: ArrayLike, d_right: ArrayLike, tol: float = 1e-9) -> BoolArray:
    """Both d within [travel_min, travel_max]."""
    dl = np.asarray(d_left)
    dr = np.asarray(d_right)
    low = hand.travel_min_m - tol
    high = hand.travel_max_m + tol
    return np.asarray((dl >= low) & (dl <= high) & (dr >= low) & (dr <= high), dtype=bool)


def feasible(hand: HandGeometry, sol: ChainArrays, d_left: ArrayLike, d_right: ArrayLike) -> BoolArray:
    """Where the chain closes, within joint limits and finger travel."""
    return sol.closes & within_limits(hand, sol.theta_left, sol.theta_right, d_left, d_right)


def feasible_one(hand: HandGeometry, theta_left: float, theta_right: float, cos_arg: float, d_left: float,
                 d_right: float, tol: float = 1e-9) -> bool:
    """:func:`feasible` of one state in floats (its chain's angles and ``cos_arg``): the same comparisons on
    the same doubles."""
    low, high = hand.travel_min_m - tol, hand.travel_max_m + tol
    return (abs(cos_arg) <= 1.0
            and hand.left_range.min_rad - tol <= theta_left <= hand.left_range.max_rad + tol
            and hand.right_range.min_rad - tol <= theta_right <= hand.right_range.max_rad + tol
            and low <= d_left <= high and low <= d_right <= high)


def object_jacobian(
    hand: HandGeometry, obj: Rectangle, mode: Mode, sol: ChainArrays, d_left: ArrayLike, d_right: ArrayLike,
    quarter_turns: int,
) -> FloatArray:
    r"""Object velocity per rad of the sticking finger, (dx, dy, dyaw) / dtheta.

    Slide-on-right: :math:`c = R(\theta_L) v` with :math:`v = (d_L - h/2, -(f_w + a/2))`,
    so :math:`\partial c / \partial \theta_L = R(\theta_L + \pi/2)\, v` (the paper's eq. 3,
    with its second-row typo corrected). Slide-on-left: the same about P with
    :math:`v = (d_R - h/2, f_w + a/2)` and theta_R. Returns shape (..., 3).
    """
    along, across = obj.extents(quarter_turns)
    if mode is Mode.SLIDE_RIGHT:
        a = np.asarray(d_left, dtype=float) - along / 2.0
        b = -(hand.finger_width_m + across / 2.0)
        theta = sol.theta_left
    elif mode is Mode.SLIDE_LEFT:
        a = np.asarray(d_right, dtype=float) - along / 2.0
        b = hand.finger_width_m + across / 2.0
        theta = sol.theta_right
    else:
        raise ValueError(f"expected a sliding mode, found {mode}")
    c, s = rotation(theta)
    dx = -s * a - c * b
    dy = c * a - s * b
    return np.stack(np.broadcast_arrays(dx, dy, np.ones_like(dx)), axis=-1)
