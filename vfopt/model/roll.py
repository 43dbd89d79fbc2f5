r"""The 90 deg roll ({high, high}) as the closed chain it is (REFERENCE.md section 4).

A counter-clockwise roll starts from the slide-on-right chain: the object is flush on
the left pad. Sticking friction pins two corners: A, the fingertip-side corner of the
flush face (left pad coordinate d_L), and D, the palm-side corner of the far face (right
pad coordinate s = d_R - h, h the extent along the pad). O-A-D-P is a four-bar linkage
whose coupler is the object's diagonal; its one degree of freedom is phi, the object's
rotation relative to the left finger, 0 to 90 deg. In the left pad's frame

.. math::

    q(\varphi) = (d_L, -f_w) + R(\varphi)\,(-h, -a), \qquad
    R(\theta_L)\,q(\varphi) = P + R(\theta_R)\,(s, f_w),

the same closure as a sliding mode, so :func:`~vfopt.model.kinematics.point_on_right_pad` solves it in closed
form. At phi = 0 it is the slide-on-right chain with the palm-side corner touching; at
phi = 90 deg it is the slide-on-right chain of (d_L + a, d_R - h, alpha + 90 deg) with the
fingertip-side corner touching: a square moves by (+w, -w). Mid-roll the diagonal spans
the pads, so the fingers must open: the roll is feasible only if the chain closes and
both joints stay within limits at every phi, and no other corner is pushed into a pad
(where the fingers diverge at the end state the palm-side corner would hit the right
pad before the roll completes); :func:`roll_feasible` checks all three on a grid of phi.

A clockwise roll is the mirror image, starting from the slide-on-left chain:
(d_L - h, d_R + a, alpha - 90 deg).
"""

from __future__ import annotations

from typing import TYPE_CHECKING

from vfopt.lazy import lazy_module
from vfopt.model.contact import worst_pad_gap
from vfopt.model.geometry import HandGeometry, Rectangle
from vfopt.model.kinematics import (
    HALF_PI,
    ChainArrays,
    on_right_pad,
    rotation,
    within_limits,
    within_travel,
)

if TYPE_CHECKING:
    import numpy as np
    from numpy.typing import ArrayLike

    from vfopt.model.kinematics import BoolArray
else:
    np = lazy_module("numpy")

PENETRATION_TOL_M = 1e-7
"""Numerical slack of the roll's non-penetration check."""

ROLL_SAMPLES = 31
"""Samples of phi on [0, 90 deg] at which roll limits are checked (3 deg apart)."""

PROBE_STATES = 64
"""Above this many states (a staging grid: :func:`vfopt.control.orientation.staging_states`), :func:`roll_feasible`
looks at four samples of each roll first: the chain at the roll's start, the sample after, its middle and its end
(about 40 % of a grid's states fail there), and the pads at the sample after the squeeze and at the end (about
55 % of the rest push a corner in there). A state refused there is refused (every check must hold at every
sample); the others are checked at every sample, as all states are below it: the same answer (the samples
are the same doubles, each computed as in the whole array: ``tests/model/test_roll.py`` compares the two)
for about half the work."""


def roll_ccw_chain(
    hand: HandGeometry,
    obj: Rectangle,
    d_left: ArrayLike,
    d_right: ArrayLike,
    quarter_turns: int,
    phi: ArrayLike,
) -> ChainArrays:
    """The four-bar of a counter-clockwise roll at roll angle ``phi`` (rad, broadcasts)."""
    d_left = np.asarray(d_left, dtype=float)
    d_right = np.asarray(d_right, dtype=float)
    phi = np.asarray(phi, dtype=float)
    along, across = obj.extents(quarter_turns)
    f_w = hand.finger_width_m
    c, s = rotation(phi)
    qa = d_left - along * c + across * s
    qb = -f_w - along * s - across * c
    # (cos, sin) of theta_L come with the solve, which computed them: not again below
    theta_left, theta_right, cos_arg, cl, sl = on_right_pad(qa, qb, d_right - along, hand)
    # Centre: A + R(phi) (-h/2, -a/2) in the left pad's frame, then R(theta_L).
    ca = d_left - 0.5 * (along * c - across * s)
    cb = -f_w - 0.5 * (along * s + across * c)
    x = cl * ca - sl * cb
    y = sl * ca + cl * cb
    yaw = theta_left - HALF_PI + quarter_turns * HALF_PI + phi
    return ChainArrays(theta_left, theta_right, x, y, yaw, cos_arg, np.zeros_like(cos_arg, dtype=bool))


def roll_cw_chain(
    hand: HandGeometry,
    obj: Rectangle,
    d_left: ArrayLike,
    d_right: ArrayLike,
    quarter_turns: int,
    phi: ArrayLike,
) -> ChainArrays:
    """The four-bar of a clockwise roll: the mirror image of :func:`roll_ccw_chain`."""
    mirrored = roll_ccw_chain(hand.mirrored(), obj, d_right, d_left, -quarter_turns, phi)
    return mirrored.mirrored(hand.palm_width_m)


def roll_chain(
    hand: HandGeometry,
    obj: Rectangle,
    ccw: bool,
    d_left: ArrayLike,
    d_right: ArrayLike,
    quarter_turns: int,
    phi: ArrayLike,
) -> ChainArrays:
    if ccw:
        return roll_ccw_chain(hand, obj, d_left, d_right, quarter_turns, phi)
    return roll_cw_chain(hand, obj, d_left, d_right, quarter_turns, phi)


def roll_shift(obj: Rectangle, ccw: bool, quarter_turns: int) -> tuple[float, float, int]:
    """(delta d_L, delta d_R, delta k) of a completed roll."""
    along, across = obj.extents(quarter_turns)
    if ccw:
        return across, -along, 1
    return -along, across, -1


def roll_feasible(
    hand: HandGeometry,
    obj: Rectangle,
    ccw: bool,
    d_left: ArrayLike,
    d_right: ArrayLike,
    quarter_turns: int,
    samples: int = ROLL_SAMPLES,
) -> BoolArray:
    """Where a roll from (d_L, d_R, k) closes and stays within limits all the way.

    Also requires the start and end states within finger travel. Broadcasts over d.
    """
    d_left, d_right, shape, ok = _roll_states(hand, obj, ccw, d_left, d_right, quarter_turns)
    # Evaluate the four-bar only where the travel allows the roll at all.
    idx = np.flatnonzero(ok)
    if len(idx) == 0:  # (the roll leaves the travel from every state: a servo's start often does)
        return np.asarray(ok, dtype=bool).reshape(shape)
    phi = np.linspace(0.0, HALF_PI, samples)
    probe = len(idx) > PROBE_STATES and samples > 3
    if probe:  # a first look at a few samples: a state refused there is refused (every check must hold)
        # the chain at the roll's start, middle and end, and the pads just after the squeeze and at the end
        first = roll_chain(hand, obj, ccw, d_left[idx, None], d_right[idx, None], quarter_turns,
                           phi[[0, 1, samples // 2, samples - 1]])
        at = np.flatnonzero((first.closes & within_limits(hand, first.theta_left, first.theta_right)).all(axis=-1))
        clear = _clear_of_pads(hand, obj, *(a[at][:, 1::2] for a in (first.theta_left, first.theta_right, first.x,
                                                                      first.y, first.yaw)))  # samples 1 and end
        idx = idx[at[clear]]
    sol = roll_chain(hand, obj, ccw, d_left[idx, None], d_right[idx, None], quarter_turns, phi)
    fits = np.asarray((sol.closes & within_limits(hand, sol.theta_left, sol.theta_right)).all(axis=-1))
    # The pinned corners hold only while no other corner is pushed into a pad. At
    # phi = 0 the squeeze re-seats the object from its fingertip corner onto D, so the
    # check starts at the first sample after it. Checked only where all else holds.
    sub = np.flatnonzero(fits)
    if len(sub):
        fits[sub] = _clear_of_pads(hand, obj, sol.theta_left[sub, 1:], sol.theta_right[sub, 1:], sol.x[sub, 1:],
                                   sol.y[sub, 1:], sol.yaw[sub, 1:])
    if probe:
        ok[:] = False  # the states the first look refused; the rest are set below
    ok[idx] = fits
    return np.asarray(ok, dtype=bool).reshape(shape)


def roll_feasible_everywhere(hand: HandGeometry, obj: Rectangle, ccw: bool, d_left: ArrayLike, d_right: ArrayLike,
                             quarter_turns: int, samples: int = ROLL_SAMPLES) -> bool:
    """Whether a roll is feasible from every state (d_L, d_R, k): ``np.all`` of :func:`roll_feasible`, its checks
    made in turn on all the states at once (the travel, then the chain and the joint limits at every sample,
    then the pads), stopping at the first one some state fails.

    The same answer (the same doubles: each state's samples computed as :func:`roll_feasible` computes them)
    for a few states, where numpy's cost per call is the cost: a servo asks it of a roll start and the four
    states around it at every decision toward a roll, and most are refused by the travel or the chain.
    """
    d_left, d_right, _, ok = _roll_states(hand, obj, ccw, d_left, d_right, quarter_turns)
    if not bool(ok.all()):
        return False
    phi = np.linspace(0.0, HALF_PI, samples)
    sol = roll_chain(hand, obj, ccw, d_left[:, None], d_right[:, None], quarter_turns, phi)
    if not bool((sol.closes & within_limits(hand, sol.theta_left, sol.theta_right)).all()):
        return False
    return bool(_clear_of_pads(hand, obj, sol.theta_left[:, 1:], sol.theta_right[:, 1:], sol.x[:, 1:], sol.y[:, 1:],
                               sol.yaw[:, 1:]).all())


def _roll_states(hand: HandGeometry, obj: Rectangle, ccw: bool, d_left: ArrayLike, d_right: ArrayLike,
                 quarter_turns: int) -> tuple[np.ndarray, np.ndarray, tuple[int, ...], np.ndarray]:
    """The states (d_L, d_R) broadcast and flattened, their shape, and where a roll from them starts and ends
    within the finger travel."""
    d_left, d_right = np.broadcast_arrays(np.asarray(d_left, dtype=float), np.asarray(d_right, dtype=float))
    shape = d_left.shape
    d_left, d_right = d_left.ravel(), d_right.ravel()
    dl, dr, _ = roll_shift(obj, ccw, quarter_turns)
    return d_left, d_right, shape, within_travel(hand, d_left, d_right) & within_travel(hand, d_left + dl, d_right + dr)


def _clear_of_pads(hand: HandGeometry, obj: Rectangle, theta_left: np.ndarray, theta_right: np.ndarray,
                   x: np.ndarray, y: np.ndarray, yaw: np.ndarray) -> np.ndarray:
    """Per row (a state's samples of its roll): whether no corner of the object enters either pad
    by more than :data:`PENETRATION_TOL_M` at any of them."""
    return np.asarray((worst_pad_gap(hand, obj, theta_left, theta_right, x, y, yaw) >= -PENETRATION_TOL_M).all(axis=-1))
