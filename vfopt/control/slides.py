"""The slides the believed model offers at a measured finger state (paper section V-A).

At the state estimated from the measured pose, each sliding chain that closes there
(:func:`chains_at`) has a Jacobian, a d theta / d d, and a re-seat jump from the chain
the object sits on; re-seating onto it is allowed only where the fingers stay inside their
joint limits with a margin for the believed model's error. :func:`select_slide` picks
the slide whose predicted object velocity is closest to the IBVS velocity reference
(:func:`velocity_reference`), and sizes it. The margins slides keep from the joint limits
and the ends of the travel are here too. Pure functions of the model: no servo state.
"""

from __future__ import annotations

import functools
import math
from collections.abc import Mapping
from dataclasses import dataclass, field
from types import MappingProxyType

import numpy as np

from vfopt.backends import Finger
from vfopt.control.motion import driver_of, slide_action
from vfopt.model import (
    SLIDING_MODES,
    Action,
    FingerState,
    HandGeometry,
    KinematicModel,
    Mode,
    Rectangle,
    kinematics,
)
from vfopt.model.kinematics import ChainArrays

HALF_PI = math.pi / 2.0
FD_STEP_M = 1e-5
"""Finite-difference step of d theta / d d along a sliding chain."""


def velocity_reference(interaction: np.ndarray, error: np.ndarray, gain: float) -> np.ndarray:
    """v_ref = -lambda pinv(L) e: the object's (vx, vy, omega) per iteration (eq. 13)."""
    return np.asarray(-gain * (np.linalg.pinv(interaction) @ error))


@dataclass(frozen=True, slots=True)
class SlideChoice:
    """The slide an IBVS step takes, and what the believed model predicts of it."""

    mode: Mode
    action: Action
    estimate: FingerState
    target: FingerState
    theta_dot_rad: float  # change of the sticking finger's angle
    delta_driver_rad: float  # change of the position finger's angle
    predicted_velocity: np.ndarray  # (vx, vy) the object would move by, re-seat included
    residual: float  # |predicted - v_ref| / |v_ref|, plus any switch penalty
    jump: np.ndarray = field(default_factory=lambda: np.zeros(2))  # the re-seat's part of it
    wanted_d_m: float = 0.0  # the slide the law asked for, before clipping and halving

    @property
    def driver(self) -> Finger:
        return driver_of(self.action)


def sliding_d(state: FingerState, mode: Mode) -> float:
    return state.d_right_m if mode is Mode.SLIDE_RIGHT else state.d_left_m


@dataclass(frozen=True, slots=True)
class ChainAt:
    """One sliding chain at the estimate: its Jacobian, d theta/d d, the re-seat jump.

    ``jump`` is where re-seating onto this chain moves the object (zero on the seat's);
    ``theta_*`` are the finger angles the believed model gives on this chain, and
    ``offset_*`` how much re-seating changes them.
    """

    mode: Mode
    jacobian: np.ndarray  # (2,): (dx, dy) per rad of the sticking finger
    dtheta_dd: float
    jump: np.ndarray
    theta_left_rad: float
    theta_right_rad: float
    reachable: bool = True  # False: re-seating onto it here would risk a joint limit
    gradients: tuple[float, float] = (0.0, 0.0)  # |d theta / d (d_L, d_R)| of each finger on it (rad/m)


RESEAT_MARGIN_RAD = math.radians(1.5)
"""Re-seat onto another chain only where the fingers then stay this far inside their joint limits ..."""
RESEAT_UNCERTAINTY = 2.5
"""... plus this many times the believed change of each finger's angle. A wrong object size can
make the true change several times the believed one near the ends of the workspace: in Table II
task 3 (2.0 cm believed, 2.5 cm true, pair 2) a re-seat near the extreme position turned the
left finger 7.6 deg where the believed model said 1.9 deg, so 1.5 x (a 4.3 deg margin) let it
run into the joint limit; 2.5 x (6.2 deg) refuses it."""
RESEAT_SPREAD_SIGMAS = 1.5
"""... plus this many times the spread of the re-seats seen so far about their prediction (the
contacts settle differently each time; :attr:`vfopt.control.servo_state.ServoState.reseat_spread_rad`) ..."""
RESEAT_LANDING_SIGMAS = 2.0
"""... plus this many times the angle the landing spread of the contacts
(:attr:`vfopt.control.servo_state.ServoState.reseat_landing_m`) turns each finger by on the new chain
(:func:`landing_gradients`): a re-seat lands the contacts a couple of millimetres off at random, and near
the ends of the workspace the chain turns a finger by several degrees per millimetre (Table II task 3
under ``--faults hardware``: a re-seat believed to turn the left finger 1.7 deg turned it 13.7 deg)."""
JOINT_MARGIN_RAD = math.radians(1.0)
"""A slide's end must leave both fingers this far inside their joint limits ..."""
JOINT_EDGE_RAD = math.radians(0.25)
"""... or this far, for a slide that ends on its goal (a goal may lie closer to a limit than
:data:`JOINT_MARGIN_RAD`: random100-15 puts the right finger 0.87 deg from it)."""
TRAVEL_MARGIN_M = 0.001
"""A slide's end stays this far inside the finger travel ..."""
TRAVEL_EDGE_M = 0.0002
"""... or this far, for a slide that ends on its goal (a goal may sit at the end: random100-21)."""
STEP_BUDGET = 0.15
"""The slip budget (:func:`creep_clear`) lets a move overshoot its commanded angle by this fraction."""
BUDGET_TRAVEL_SLACK_M = 0.002
"""The slip budget's worst case may end this far beyond the modelled finger travel (the pads are longer) ..."""
RESEAT_TRAVEL_SLACK_M = 0.002
"""... and no re-seat or roll starts from a contact measured further than this beyond it (the re-seat
lands there, give or take its spread; :func:`vfopt.control.recovery.creep_back_motion` brings such a
contact back). A budget of 1 mm, to leave a slip worse than its worst case room before re-seats are
refused, did worse on set F (session 6: replan 27 -> 23, IBVS 21 -> 17 of 30): goals near the ends
of the travel need the slides it refuses."""
BUDGET_MAX_FACTOR, BUDGET_FACTORS = 4.0, 41
"""The slip budget follows the worst slide out to this many times its predicted length, in these many states."""
_BUDGET_FACTORS = np.linspace(0.0, BUDGET_MAX_FACTOR, BUDGET_FACTORS)
"""Those states' factors of the predicted slide (built once, read-only)."""
_BUDGET_FACTORS.setflags(write=False)
_HALVINGS = 2.0 ** np.arange(6)
""":func:`select_slide`'s step and its halvings: the step divided by these (built once, read-only)."""
_HALVINGS.setflags(write=False)
_BUDGET_STEPS = np.arange(BUDGET_FACTORS)[None, None, :]
"""The states' indices along the way, (1, 1, F) (built once, read-only)."""
_BUDGET_STEPS.setflags(write=False)


def sticking_d(state: FingerState, mode: Mode) -> float:
    """The sticking contact's coordinate of a slide of ``mode`` (d_L for slide-on-right)."""
    return state.d_left_m if mode is Mode.SLIDE_RIGHT else state.d_right_m


def with_sliding_d(state: FingerState, mode: Mode, d: float, creep: float = 0.0) -> FingerState:
    """``state`` slid along ``mode`` to sliding coordinate ``d``, the sticking contact crept by
    ``creep`` times the slide (see :mod:`vfopt.control.slip`)."""
    moved = creep * (d - sliding_d(state, mode))
    if mode is Mode.SLIDE_RIGHT:
        return FingerState(state.d_left_m + moved, d, state.quarter_turns)
    return FingerState(d, state.d_right_m + moved, state.quarter_turns)


def slide_ends(model: KinematicModel, estimate: FingerState, mode: Mode, d: np.ndarray,
               creep: float | np.ndarray = 0.0) -> tuple[ChainArrays, np.ndarray, np.ndarray]:
    """The believed chain of ``mode`` where slides from ``estimate`` to sliding coordinates ``d`` end,
    the sticking contact crept by ``creep`` times each slide (one kappa, or one per slide); and the
    (d_L, d_R) there."""
    stick = sticking_d(estimate, mode) + creep * (d - sliding_d(estimate, mode))
    dl, dr = (stick, d) if mode is Mode.SLIDE_RIGHT else (d, stick)
    return kinematics.chain(model.hand, model.obj, mode, dl, dr, estimate.quarter_turns), dl, dr


def creep_clear(model: KinematicModel, estimate: FingerState, mode: Mode, d: np.ndarray, creep: float,
                budget: float, encoder: tuple[float, float] | None, seat_chain: ChainAt | None,
                joint_margin_rad: float = JOINT_EDGE_RAD) -> np.ndarray:
    r"""Where slides to sliding coordinates ``d`` stay clear of the limits whatever the slip: the slip budget.

    A slide is commanded as the driver's angle at its predicted end (the sticking contact
    crept by ``creep`` kappa times the slide). If the contact creeps more, kappa + ``budget``,
    the same driver angle takes the object further (with kappa = 0.3 a slide goes about
    1.4 times as far as with a firm grip); if it lags more, kappa - ``budget``, the
    sticking contact is dragged further back (toward its end of the travel); and a move
    may overshoot its angle by :data:`STEP_BUDGET`. Both worst cases are checked: every
    state the object passes on the way to the worst end must
    close, lie within the finger travel (give or take :data:`BUDGET_TRAVEL_SLACK_M`, or no further
    outside it than ``estimate``, a contact measured beyond it: a slide that brings it back is
    offered, one that drags it further out is not) and
    (the fingers predicted as the ``encoder`` angles plus the believed change) keep
    ``joint_margin_rad`` from the joint limits.
    """
    d = np.asarray(d, dtype=float)
    d0 = sliding_d(estimate, mode)
    delta = d - d0
    if len(d) == 0 or not delta.any():
        return np.ones(len(d), dtype=bool)
    hand = model.hand
    driver = driver_of(slide_action(mode, float(delta[delta.nonzero()[0][0]])))  # the first moving slide's
    here = kinematics.chain_floats(hand, model.obj, mode, estimate.d_left_m, estimate.d_right_m,
                                   estimate.quarter_turns)
    start = here[0] if driver is Finger.LEFT else here[1]
    factors = _BUDGET_FACTORS
    n, f = len(d), len(factors)
    wide = (d0 + np.multiply.outer(delta, factors)).ravel()  # (n F): the way there, and beyond (np.outer's products)
    # the nominal ends and both worst cases (further along the slide, or the sticking contact dragged further
    # back) in one chain: each state's doubles are those of a chain of its own
    along = np.concatenate((d, wide, wide))
    creeps = np.array([creep, creep + budget, creep - budget]).repeat((n, n * f, n * f))
    stick = sticking_d(estimate, mode) + creeps * (along - d0)  # slide_ends', without the object's pose
    dl, dr = (stick, along) if mode is Mode.SLIDE_RIGHT else (along, stick)
    theta_left, theta_right, cos_arg = kinematics.chain_angles_arrays(hand, model.obj, mode, dl, dr,
                                                                      estimate.quarter_turns)
    moved = np.abs((theta_left if driver is Finger.LEFT else theta_right) - start)
    commanded, turned = moved[:n], moved[n:].reshape(2, n, f)
    outside_left = _beyond_travel_one(hand, estimate.d_left_m)
    outside_right = _beyond_travel_one(hand, estimate.d_right_m)
    ok = ((np.abs(cos_arg[n:]) <= 1.0)
          & _within_slack(hand, dl[n:], max(BUDGET_TRAVEL_SLACK_M, outside_left) + 1e-12)
          & _within_slack(hand, dr[n:], max(BUDGET_TRAVEL_SLACK_M, outside_right) + 1e-12))
    if encoder is not None and seat_chain is not None:
        after_l = encoder[0] + theta_left[n:] - seat_chain.theta_left_rad
        after_r = encoder[1] + theta_right[n:] - seat_chain.theta_right_rad
        ok &= inside_limits(hand, after_l, after_r, joint_margin_rad, joint_margin_rad)
    # the driver's angle grows along the way: the states up to the first beyond the worst end are passed
    # (all of them, if the driver turns too little to get there within the widest factor)
    beyond = np.add.reduce(turned <= (commanded * (1.0 + STEP_BUDGET))[None, :, None], axis=2)  # (2, n), np.sum
    passed = beyond[..., None] >= _BUDGET_STEPS
    # ok or not passed (>= on booleans: one call, not two); np.all, without its wrapper
    clear: np.ndarray = np.logical_and.reduce(ok.reshape(2, n, f) >= passed, axis=(0, 2))
    return clear


LAZY_BUDGET = True
""":func:`first_creep_clear` checks the first candidate alone before the rest (False: all at once, the same answer)."""


def first_creep_clear(model: KinematicModel, estimate: FingerState, mode: Mode, d: np.ndarray,
                      candidates: np.ndarray, creep: float, budget: float, encoder: tuple[float, float] | None,
                      seat_chain: ChainAt | None, joint_margin_rad: float = JOINT_EDGE_RAD) -> int | None:
    """The first of ``candidates`` (ascending indices into ``d``) whose slide passes :func:`creep_clear`, or None.

    :func:`creep_clear` judges each slide on its own (the driver is the first moving slide's,
    the same for all where they all go one way), so where they do, the first candidate is
    checked alone (41 states a worst case, not 41 per slide) and the rest only if it fails
    (a lone candidate alone, not every slide of ``d``): the same index as :func:`creep_clear`
    over all of ``d``.
    """
    d = np.asarray(d, dtype=float)
    if len(candidates) == 0:
        return None
    delta = d - sliding_d(estimate, mode)
    one_way = bool((delta >= 0.0).all()) or bool((delta <= 0.0).all())  # (ndarray.all: np.all's wrapper costs)
    if LAZY_BUDGET and one_way and bool((delta[candidates] != 0.0).all()):
        groups = [candidates[:1], candidates[1:]] if len(candidates) > 1 else [candidates]  # (one: itself alone)
    else:
        groups = [np.arange(len(d))]
    wanted = set(candidates.tolist())
    for rows in groups:
        clear = creep_clear(model, estimate, mode, d[rows], creep, budget, encoder, seat_chain, joint_margin_rad)
        passing = [row for row, ok in zip(rows.tolist(), clear.tolist()) if ok and row in wanted]
        if passing:
            return passing[0]
    return None


def budget_rows_apart(d0: float, d: np.ndarray) -> bool:
    """Whether the slip budget judges every slide from sliding coordinate ``d0`` to ``d`` on its own: all
    of them move, and the same way (so :func:`creep_clear`'s driver, the first moving slide's, is each
    one's). Then the first of any candidates that passes it is the first that passes alone
    (:func:`first_alone`)."""
    delta = d - d0
    moving = bool((delta != 0.0).all())  # (ndarray.all: np.all's wrapper costs)
    return moving and (bool((delta > 0.0).all()) or bool((delta < 0.0).all()))


def first_alone(model: KinematicModel, estimate: FingerState, budget_from: FingerState, mode: Mode, d: np.ndarray,
                creep: float, budget: float, encoder: tuple[float, float] | None, seat_chain: ChainAt | None,
                margin_rad: float, budget_margin_rad: float = JOINT_EDGE_RAD) -> tuple[float, float, bool] | None:
    """The believed (theta_L, theta_R) where the first of the slides of ``mode`` from ``estimate`` to ``d``
    ends, and whether that slide is the one candidates over all of ``d`` would give (its slip budget
    passes; where not, it is no candidate); None where its end is not ok, or the caller must look at all.

    The first slide's end, the sticking contact crept by ``creep``, must be feasible and (with
    ``encoder`` angles and ``seat_chain``) the encoders plus the believed change ``margin_rad`` inside the
    joint limits, in floats (:func:`~vfopt.model.kinematics.chain_floats`,
    :func:`~vfopt.model.kinematics.feasible_one`: the doubles and comparisons of :func:`slide_ends`,
    :func:`~vfopt.model.kinematics.feasible` and :func:`inside_limits` on the arrays), and pass the slip
    budget checked from ``budget_from`` alone. Where :func:`budget_rows_apart` holds, that is what
    :func:`first_creep_clear` over the candidates among all of ``d`` would pick (it judges each slide on
    its own), so the callers (:meth:`vfopt.control.servo_core.ServoCore.slide_to`, :func:`select_slide`:
    the first slide is the one they take 9 times in 10) need not look at the others. None also where
    ``math`` refuses the state (numpy would give inf or nan there): the caller looks at all of ``d``.
    """
    if not FIRST_ALONE or len(d) == 0 or not budget_rows_apart(sliding_d(budget_from, mode), d):
        return None
    hand = model.hand
    first = float(d[0])
    stick = sticking_d(estimate, mode) + creep * (first - sliding_d(estimate, mode))
    dl, dr = (stick, first) if mode is Mode.SLIDE_RIGHT else (first, stick)
    try:
        tl, tr, _, _, _, cos_arg, _ = kinematics.chain_floats(hand, model.obj, mode, dl, dr, estimate.quarter_turns)
    except (ValueError, ZeroDivisionError, OverflowError):
        return None
    if not kinematics.feasible_one(hand, tl, tr, cos_arg, dl, dr):
        return None
    if encoder is not None and seat_chain is not None:
        after_l = encoder[0] + tl - seat_chain.theta_left_rad
        after_r = encoder[1] + tr - seat_chain.theta_right_rad
        if not (hand.left_range.min_rad + margin_rad <= after_l <= hand.left_range.max_rad - margin_rad
                and hand.right_range.min_rad + margin_rad <= after_r <= hand.right_range.max_rad - margin_rad):
            return None
    clear = bool(creep_clear(model, budget_from, mode, d[:1], creep, budget, encoder, seat_chain,
                             budget_margin_rad)[0])
    return tl, tr, clear


FIRST_ALONE = True
""":func:`first_alone` looks at the first slide alone (False: never, the callers look at all of them; the
same answer)."""


def clamp_to_travel(hand: HandGeometry, state: FingerState) -> tuple[FingerState, FingerState | None]:
    """``state`` with each contact clamped to the finger travel, and ``state`` itself where that moved
    it (else None): a measured contact a little beyond the travel (the pads are longer) counts as at
    its end for the slides offered, but the slip budget looks at where it is
    (:attr:`~vfopt.control.servo_state.Measurement.contacts`)."""
    low, high = hand.travel_min_m, hand.travel_max_m
    clamped = FingerState(min(max(state.d_left_m, low), high), min(max(state.d_right_m, low), high),
                          state.quarter_turns)
    return clamped, (None if clamped == state else state)


def _beyond_travel(hand: HandGeometry, d: np.ndarray) -> np.ndarray:
    """How far contacts ``d`` lie outside the finger travel (0 inside)."""
    return np.maximum(np.maximum(hand.travel_min_m - d, d - hand.travel_max_m), 0.0)


def _within_slack(hand: HandGeometry, d: np.ndarray, slack: float) -> np.ndarray:
    """``_beyond_travel(hand, d) <= slack`` for a ``slack`` > 0: the same booleans with one call fewer (with
    slack > 0, max(x, 0) <= slack where x <= slack, and a nan x passes neither)."""
    return np.asarray(np.maximum(hand.travel_min_m - d, d - hand.travel_max_m) <= slack)


def _beyond_travel_one(hand: HandGeometry, d: float) -> float:
    """:func:`_beyond_travel` of one finite contact, in floats."""
    return max(hand.travel_min_m - d, d - hand.travel_max_m, 0.0)


def slides_reach(hand: HandGeometry, d: np.ndarray) -> np.ndarray:
    """Where slides can take a contact: :data:`TRAVEL_MARGIN_M` inside the finger travel."""
    return (d >= hand.travel_min_m + TRAVEL_MARGIN_M - 1e-9) & (d <= hand.travel_max_m - TRAVEL_MARGIN_M + 1e-9)


def clear_measurement_caches() -> None:
    """Forget what is memoised per measurement (:func:`chains_at`): for timing cold steps."""
    chains_at.cache_clear()


@functools.lru_cache(maxsize=32)
def chains_at(
    model: KinematicModel,
    estimate: FingerState,
    seat: Mode,
    encoder: tuple[float, float] | None = None,
    jump_bias: tuple[float, float] = (0.0, 0.0),
    creep: float = 0.0,
    reseat_spread_rad: float = 0.0,
    landing_m: float = 0.0,
    beyond_travel_m: float = 0.0,
) -> Mapping[Mode, ChainAt]:
    """Each sliding chain that closes at ``estimate`` (the object sitting on ``seat``'s chain).

    With ``creep`` kappa (:mod:`vfopt.control.slip`) a slide moves the sticking contact by
    kappa times the sliding one: the Jacobian and d theta / d d are then along that
    direction (finite differences of the chain), not at a fixed sticking contact.

    Memoised (a decision asks for the same measurement's chains up to four times), so the
    mapping is read-only.

    The other chain is ``reachable`` where re-seating leaves the fingers inside their joint
    limits: the angles after it are predicted as the ``encoder`` angles (when given)
    plus the believed change, which stays close even where the believed model's angles
    are off. ``jump_bias`` is added to the believed jump of a slide-on-right ->
    slide-on-left re-seat (and subtracted for the other way): what the servo has learnt
    about the model's error (see :class:`ServoState`). ``landing_m`` is the spread of where a
    re-seat lands the contacts (:data:`RESEAT_LANDING_SIGMAS`). Nor is it reachable where a contact
    is measured ``beyond_travel_m`` outside the finger travel, more than :data:`RESEAT_TRAVEL_SLACK_M`
    (``estimate`` is then clamped to the end): the re-seat lands there, give or take its spread, and
    set E1's pair 22 (session 5) re-seated from d_R = 13.33 cm off the right pad.
    """
    hand, obj = model.hand, model.obj
    k = estimate.quarter_turns
    dl, dr = estimate.d_left_m, estimate.d_right_m
    h = FD_STEP_M
    # one state at a time in ``math`` (kinematics.chain_floats): the doubles of the three-state arrays it
    # replaced (tests/control/test_slides_fast_forms.py holds it to them)
    at = {mode: kinematics.chain_floats(hand, obj, mode, dl, dr, k) for mode in SLIDING_MODES}  # each chain here
    here = at[seat]
    chains: dict[Mode, ChainAt] = {}
    c = creep * h
    for mode in SLIDING_MODES:
        if mode is Mode.SLIDE_RIGHT:
            states = ((dl - c, dr - h), (dl + c, dr + h))
        else:
            states = ((dl - h, dr - c), (dl + h, dr + c))
        sol = [at[mode], *(kinematics.chain_floats(hand, obj, mode, a, b, k) for a, b in states)]
        if not all(abs(s[5]) <= 1.0 for s in sol):
            continue
        stick = 0 if mode is Mode.SLIDE_RIGHT else 1  # theta_L, or theta_R
        turn = sol[2][stick] - sol[1][stick]
        dtheta_dd = turn / (2.0 * h)
        if creep == 0.0:
            jac = _object_jacobian_one(hand, obj, mode, sol[0][stick], dl, dr, k)
        else:  # along the crept direction: (dx, dy) per rad of the sticking finger
            jac = np.array([sol[2][2] - sol[1][2], sol[2][3] - sol[1][3]]) / turn if turn else np.zeros(2)
        if float(jac @ jac) == 0.0 or dtheta_dd == 0.0:
            continue
        tl, tr = sol[0][0], sol[0][1]
        jump = np.zeros(2)
        if mode is not seat:
            offset = (0.0, 0.0) if encoder is None else (encoder[0] - here[0], encoder[1] - here[1])
            grad_l, grad_r = _landing_gradients_one(hand, obj, mode, dl, dr, k, at[mode])
            landing = (RESEAT_LANDING_SIGMAS * landing_m * grad_l, RESEAT_LANDING_SIGMAS * landing_m * grad_r)
            reachable = beyond_travel_m <= RESEAT_TRAVEL_SLACK_M and _reseat_safe_one(
                hand, here[0], here[1], tl, tr, offset, reseat_spread_rad, landing)
            sign = 1.0 if mode is Mode.SLIDE_LEFT else -1.0
            jump = np.array([sol[0][2] - here[2] + sign * jump_bias[0], sol[0][3] - here[3] + sign * jump_bias[1]])
            chains[mode] = ChainAt(mode, jac, dtheta_dd, jump, tl, tr, reachable, (grad_l, grad_r))
            continue
        chains[mode] = ChainAt(mode, jac, dtheta_dd, jump, tl, tr)
    return MappingProxyType(chains)


def select_slide(
    model: KinematicModel,
    estimate: FingerState,
    seat: Mode,
    v_ref: np.ndarray | dict[Mode, np.ndarray],
    *,
    modes: tuple[Mode, ...] = SLIDING_MODES,
    switch_penalty: float = 0.0,
    max_step_m: float = 0.02,
    min_step_m: float = 0.0002,
    chains: Mapping[Mode, ChainAt] | None = None,
    encoder: tuple[float, float] | None = None,
    rule: str = "decompose",
    creep: float = 0.0,
    creep_budget: float = 0.0,
    contacts: FingerState | None = None,
) -> SlideChoice | None:
    r"""The slide whose predicted object velocity is closest to ``v_ref`` (paper section V-A).

    ``estimate`` is the finger state, ``seat`` the chain the object sits on; J_m is the
    model's Jacobian of chain m ((x, y) rows, per rad of its sticking finger).
    ``v_ref`` is the (vx, vy) wanted of a slide on each chain (a dict by mode; one array
    for all): a target may sit at a different pose on each chain, and changing the
    sticking pad re-seats the object (:class:`ServoCore` accounts for both). Each
    candidate's theta_dot:

    - ``rule="paper"`` (with both chains allowed): the paper's rule, the object moving as
      fast as v_m asks along the slide, theta_dot = sign(J . v) |v| / |J|;
    - ``rule="decompose"`` (with both chains allowed): the classic IBVS joint velocities: (theta_m, theta_o) =
      [J_m J_o]^-1 v_m, the two slides that together give v_m (m's part is what m does
      now; the other chain's is left for later iterations), even when the other chain
      cannot be used here;
    - with one chain allowed (a hybrid segment), or where the other chain does not
      close, the least-squares theta_dot = J . v / |J|^2: the closest point along the
      slide.

    The predicted velocity J_m theta_dot closest to v_m wins (the residual |v_m - J_m
    theta_dot| / |v_m|, plus ``switch_penalty`` off ``seat``). The step becomes
    delta_d = theta_dot / (d theta / d d), clipped to [min_step_m, max_step_m] in size and
    halved until the believed model finds the target state feasible (and, with
    ``encoder`` angles, until the encoder angles plus the believed change stay inside the
    joint limits). With ``creep`` kappa the sticking contact is predicted to creep by kappa
    times the slide (:mod:`vfopt.control.slip`; ``chains`` must be computed with it), and a
    step must also pass the slip budget (:func:`creep_clear`, kappa up to ``creep +
    creep_budget``), checked from ``contacts``, the contacts as measured where they lie beyond
    the travel ``estimate`` is clamped to. None if no chain gives a feasible step.
    """
    if chains is None:
        chains = chains_at(model, estimate, seat, encoder, creep=creep)
    seat_chain = chains.get(seat)
    wanted_steps: list[_WantedStep] = []
    for mode in modes:
        chain = chains.get(mode)
        if chain is None or not chain.reachable:
            continue
        v = np.asarray(v_ref[mode] if isinstance(v_ref, dict) else v_ref, dtype=float)[:2]
        speed = float(np.hypot(v[0], v[1]))
        if speed == 0.0:
            continue
        jac = chain.jacobian
        other = chains.get(Mode.SLIDE_LEFT if mode is Mode.SLIDE_RIGHT else Mode.SLIDE_RIGHT)
        theta_dot = float(jac @ v) / float(jac @ jac)
        if len(modes) > 1 and rule == "paper":
            theta_dot = math.copysign(speed / math.sqrt(float(jac @ jac)), theta_dot)
        elif len(modes) > 1 and other is not None:
            basis = np.column_stack([jac, other.jacobian])
            if abs(float(np.linalg.det(basis))) > 1e-12:
                theta_dot = float(np.linalg.solve(basis, v)[0])
        predicted = jac * theta_dot
        residual = float(np.hypot(*(predicted - v))) / speed
        predicted = predicted + chain.jump
        if mode is not seat:
            residual += switch_penalty
        delta_d = wanted = theta_dot / chain.dtheta_dd
        size = min(max(abs(delta_d), min_step_m), max_step_m)
        delta_d = math.copysign(size, delta_d)
        d0 = sliding_d(estimate, mode)
        low, high = model.hand.travel_min_m + TRAVEL_MARGIN_M, model.hand.travel_max_m - TRAVEL_MARGIN_M
        if low < high and not low <= d0 + delta_d <= high:
            delta_d = min(max(d0 + delta_d, low), high) - d0
        # the step and its halvings, checked in one vectorised call
        deltas = delta_d / _HALVINGS
        deltas = deltas[np.abs(deltas) >= min_step_m / 4.0]
        if len(deltas) == 0:
            continue
        wanted_steps.append(_WantedStep(mode, chain, theta_dot, predicted, residual, wanted, d0, deltas))

    def sized(step: _WantedStep) -> SlideChoice | None:
        """``step``'s slide, halved until the believed model, the encoders and the slip budget allow it."""
        mode, chain, deltas = step.mode, step.chain, step.deltas
        d = step.d0 + deltas
        budget_from = contacts or estimate
        alone = first_alone(model, estimate, budget_from, mode, d, creep, creep_budget, encoder, seat_chain,
                            JOINT_MARGIN_RAD)
        if alone is not None and alone[2]:  # the whole step, as the candidates of all of d would give
            i = 0
            end_left, end_right = alone[0], alone[1]
        else:
            ends, dl, dr = slide_ends(model, estimate, mode, d, creep)
            ok = kinematics.feasible(model.hand, ends, dl, dr)
            if encoder is not None and seat_chain is not None:
                hand = model.hand
                after_l = encoder[0] + ends.theta_left - seat_chain.theta_left_rad
                after_r = encoder[1] + ends.theta_right - seat_chain.theta_right_rad
                ok &= inside_limits(hand, after_l, after_r, JOINT_MARGIN_RAD, JOINT_MARGIN_RAD)
            candidates = np.flatnonzero(ok)
            if alone is not None:  # the whole step's end is ok, its slip budget refused it: no need to look again
                candidates = candidates[candidates != 0]
            first = first_creep_clear(model, budget_from, mode, d, candidates, creep, creep_budget,
                                      encoder, seat_chain)  # and the slip budget
            if first is None:
                return None
            i = first
            end_left, end_right = float(ends.theta_left[i]), float(ends.theta_right[i])
        delta_d = float(deltas[i])
        target = with_sliding_d(estimate, mode, float(d[i]), creep)
        action = slide_action(mode, delta_d)
        driver = driver_of(action)
        begin_rad = chain.theta_left_rad if driver is Finger.LEFT else chain.theta_right_rad
        end_rad = end_left if driver is Finger.LEFT else end_right
        return SlideChoice(mode, action, estimate, target, step.theta_dot, end_rad - begin_rad, step.predicted,
                           step.residual, chain.jump, step.wanted)

    def rank(step: _WantedStep) -> tuple[float, bool]:
        return step.residual, step.mode is not seat

    if LAZY_MODES and all(math.isfinite(step.residual) for step in wanted_steps):
        # the smallest (residual, off the seat) first: the first that can be sized is the one the min over
        # all of them would pick (sorted is stable: ties in the order of ``modes``, as min keeps)
        for step in sorted(wanted_steps, key=rank):
            choice = sized(step)
            if choice is not None:
                return choice
        return None
    choices = [choice for choice in map(sized, wanted_steps) if choice is not None]
    if not choices:
        return None
    return min(choices, key=lambda c: (c.residual, c.mode is not seat))


@dataclass(frozen=True, slots=True)
class _WantedStep:
    """What :func:`select_slide` wants of one chain before sizing it: the law's slide and its halvings."""

    mode: Mode
    chain: ChainAt
    theta_dot: float
    predicted: np.ndarray
    residual: float
    wanted: float
    d0: float
    deltas: np.ndarray


LAZY_MODES = True
""":func:`select_slide` sizes the chains' slides best residual first and stops at the first that fits
(False: sizes every chain's and takes the best, the same choice)."""


def quarter_turns_from(yaw_rad: float, theta_sticking_rad: float) -> int:
    """The orientation label of an object at ``yaw_rad`` flush on a finger at ``theta_sticking_rad``.

    Flush on a pad, yaw = theta - 90 deg + k 90 deg exactly (the chain's yaw), so k is
    the nearest integer of (yaw - theta + 90 deg) / 90 deg, modulo 4.
    """
    return round((yaw_rad - theta_sticking_rad + HALF_PI) / HALF_PI) % 4


def inside_limits(hand: HandGeometry, theta_left: np.ndarray | float, theta_right: np.ndarray | float,
          margin_left: float | np.ndarray, margin_right: float | np.ndarray) -> np.ndarray:
    """Where the angles stay their margins inside the joint limits (0-d for float angles)."""
    return np.asarray((theta_left >= hand.left_range.min_rad + margin_left)
                      & (theta_left <= hand.left_range.max_rad - margin_left)
                      & (theta_right >= hand.right_range.min_rad + margin_right)
                      & (theta_right <= hand.right_range.max_rad - margin_right))


def reseat_safe(hand: HandGeometry, from_left: np.ndarray | float, from_right: np.ndarray | float,
                to_left: np.ndarray | float, to_right: np.ndarray | float, offset: tuple[float, float],
                spread_rad: float = 0.0,
                landing: tuple[np.ndarray | float, np.ndarray | float] = (0.0, 0.0)) -> np.ndarray:
    """Where re-seating from the believed angles ``from_*`` to ``to_*`` keeps the fingers inside their
    joint limits by RESEAT_MARGIN_RAD plus RESEAT_UNCERTAINTY times each finger's believed change plus
    RESEAT_SPREAD_SIGMAS times the ``spread_rad`` the servo has seen between re-seats and their
    prediction plus the ``landing`` margin of each finger (:func:`landing_margins`), the fingers after it
    predicted as ``to_*`` plus ``offset`` (encoders minus believed, here)."""
    spread = RESEAT_SPREAD_SIGMAS * spread_rad
    margin_l = RESEAT_MARGIN_RAD + RESEAT_UNCERTAINTY * np.abs(to_left - from_left) + spread + landing[0]
    margin_r = RESEAT_MARGIN_RAD + RESEAT_UNCERTAINTY * np.abs(to_right - from_right) + spread + landing[1]
    return inside_limits(hand, to_left + offset[0], to_right + offset[1], margin_l, margin_r)


def _reseat_safe_one(hand: HandGeometry, from_left: float, from_right: float, to_left: float, to_right: float,
                     offset: tuple[float, float], spread_rad: float, landing: tuple[float, float]) -> bool:
    """:func:`reseat_safe` of one state, in floats: the same margins and comparisons on the same doubles."""
    spread = RESEAT_SPREAD_SIGMAS * spread_rad
    margin_l = RESEAT_MARGIN_RAD + RESEAT_UNCERTAINTY * abs(to_left - from_left) + spread + landing[0]
    margin_r = RESEAT_MARGIN_RAD + RESEAT_UNCERTAINTY * abs(to_right - from_right) + spread + landing[1]
    left, right = to_left + offset[0], to_right + offset[1]
    return (hand.left_range.min_rad + margin_l <= left <= hand.left_range.max_rad - margin_l
            and hand.right_range.min_rad + margin_r <= right <= hand.right_range.max_rad - margin_r)


def landing_gradients(model: KinematicModel, mode: Mode, d_left: np.ndarray, d_right: np.ndarray,
                      quarter_turns: int) -> tuple[np.ndarray, np.ndarray]:
    r"""How fast each finger's angle on chain ``mode`` changes with where the contacts are, at (d_L, d_R):

    .. math:: g_i = \left| \left( \partial\theta_i / \partial d_L, \partial\theta_i / \partial d_R \right) \right|

    (rad/m, forward differences; 0 where the chain does not close). A re-seat that lands
    the contacts sigma off in each coordinate turns finger i by about sigma g_i more or less
    than the model says.
    """
    h = FD_STEP_M
    d_left, d_right = np.asarray(d_left, dtype=float), np.asarray(d_right, dtype=float)
    n = len(d_left)
    theta_left, theta_right, _ = kinematics.chain_angles_arrays(  # (the angles alone: the chain's doubles)
        model.hand, model.obj, mode, np.concatenate([d_left, d_left + h, d_left]),
        np.concatenate([d_right, d_right, d_right + h]), quarter_turns)
    tl, tr = np.reshape(theta_left, (3, n)), np.reshape(theta_right, (3, n))
    grad_l = np.hypot(tl[1] - tl[0], tl[2] - tl[0]) / h
    grad_r = np.hypot(tr[1] - tr[0], tr[2] - tr[0]) / h
    if bool(np.isfinite(grad_l).all()) and bool(np.isfinite(grad_r).all()):
        return grad_l, grad_r  # what nan_to_num would return, without its copies
    return np.nan_to_num(grad_l), np.nan_to_num(grad_r)


def _landing_gradients_one(hand: HandGeometry, obj: Rectangle, mode: Mode, d_left: float, d_right: float,
                           quarter_turns: int, here: tuple[float, ...] | None = None) -> tuple[float, float]:
    """:func:`landing_gradients` of one state, in ``math`` (the same doubles: np.hypot on the same
    differences, nan_to_num where either is not finite); ``here``, the chain at the state, if at hand."""
    h = FD_STEP_M
    t0 = here or kinematics.chain_floats(hand, obj, mode, d_left, d_right, quarter_turns)
    t1, t2 = (kinematics.chain_floats(hand, obj, mode, a, b, quarter_turns)
              for a, b in ((d_left + h, d_right), (d_left, d_right + h)))
    grad_l = float(np.hypot(t1[0] - t0[0], t2[0] - t0[0])) / h
    grad_r = float(np.hypot(t1[1] - t0[1], t2[1] - t0[1])) / h
    if math.isfinite(grad_l) and math.isfinite(grad_r):
        return grad_l, grad_r
    return float(np.nan_to_num(grad_l)), float(np.nan_to_num(grad_r))


def _object_jacobian_one(hand: HandGeometry, obj: Rectangle, mode: Mode, theta: float, d_left: float,
                         d_right: float, quarter_turns: int) -> np.ndarray:
    """(dx, dy) of :func:`~vfopt.model.kinematics.object_jacobian` of one state, the sticking finger at
    ``theta``: the same operations on floats."""
    along, across = obj.extents(quarter_turns)
    if mode is Mode.SLIDE_RIGHT:
        a, b = d_left - along / 2.0, -(hand.finger_width_m + across / 2.0)
    else:
        a, b = d_right - along / 2.0, hand.finger_width_m + across / 2.0
    c, s = math.cos(theta), math.sin(theta)
    return np.array([-s * a - c * b, c * a - s * b])


def landing_margins(model: KinematicModel, mode: Mode, d_left: np.ndarray, d_right: np.ndarray,
                    quarter_turns: int, landing_m: float) -> tuple[np.ndarray, np.ndarray]:
    """The joint-limit margin of each finger for a re-seat onto ``mode`` landing within ``landing_m``:
    :data:`RESEAT_LANDING_SIGMAS` times ``landing_m`` times :func:`landing_gradients`."""
    if landing_m == 0.0:
        zero = np.zeros(len(np.asarray(d_left)))
        return zero, zero
    grad_l, grad_r = landing_gradients(model, mode, d_left, d_right, quarter_turns)
    return RESEAT_LANDING_SIGMAS * landing_m * grad_l, RESEAT_LANDING_SIGMAS * landing_m * grad_r
