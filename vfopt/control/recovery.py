"""Recovery routes: what the servo does where the greedy law is at a dead end.

The law (:mod:`vfopt.control.law`) picks the slide that best follows v_ref here and now.
Near the joint limits that can lead nowhere: re-seating onto the other chain would risk a
joint limit (:func:`vfopt.control.slides.chains_at`), and the seat's chain alone does not
reach the target. :func:`dead_end` tells that case; :func:`route_motion` then follows the
shortest order of at most three slides in which every re-seat is safe, and
:func:`escape_motion` moves along the current chain to where the other one is safe. Neither
is the paper's (``IbvsParams.servo = "paper"`` turns them off); on Table II they are a
quarter of IBVS's moves.
"""

from __future__ import annotations

import numpy as np

from vfopt.backends import Finger
from vfopt.control.motion import Motion, Origin, driver_of, slide_action
from vfopt.control.servo_core import ServoCore
from vfopt.control.servo_state import Measurement, Target
from vfopt.control.slides import (
    JOINT_EDGE_RAD,
    JOINT_MARGIN_RAD,
    RESEAT_TRAVEL_SLACK_M,
    TRAVEL_MARGIN_M,
    SlideChoice,
    chains_at,
    inside_limits,
    landing_margins,
    reseat_safe,
    sliding_d,
    sticking_d,
    with_sliding_d,
)
from vfopt.frozen import replace
from vfopt.model import SLIDING_MODES, HandGeometry, Mode, kinematics
from vfopt.model.kinematics import ChainArrays

ESCAPE_STEP_M = 0.001
ESCAPE_RANGE_M = 0.04
CREEP_BACK_MIN = 0.02
"""The least learnt creep |kappa| with which a slide is worth making to bring a sticking contact back."""
ESCAPE_RESIDUAL = 0.5
"""Escape when the best slide leaves more than this fraction of v_ref for a chain out of reach."""
ESCAPE_BLOCK = 8
"""How many of the escape's candidate states get their landing margins at a time (nearest first): in the runs
of Table II task 3 the first safe state was among the first six of 30 to 43 candidates."""


def escape_motion(core: ServoCore, m: Measurement) -> Motion | None:
    """A slide along the seat's chain to the nearest state where the other chain can be used.

    Where re-seating onto the other chain would take a finger too close to its joint
    limit (:func:`chains_at`), the slides of the seat's chain alone may not reach the
    target: the servo is at a dead end, which a local law cannot see. This moves the
    object along its chain (only its sliding contact changes) to the nearest state,
    within 4 cm, where the re-seat is safe by the same rule, predicting the fingers there
    as the encoders plus the believed change since here.
    """
    estimate = m.estimate
    if estimate is None:
        return None
    if m.beyond_travel_m > RESEAT_TRAVEL_SLACK_M:
        return creep_back_motion(core, m)
    model, hand = core.model, core.model.hand
    seat = m.seat
    other = Mode.SLIDE_LEFT if seat is Mode.SLIDE_RIGHT else Mode.SLIDE_RIGHT
    here = model.chain(estimate, seat)
    steps = np.arange(ESCAPE_STEP_M, ESCAPE_RANGE_M + 1e-12, ESCAPE_STEP_M)
    deltas = np.ravel(np.column_stack([steps, -steps]))  # nearest first
    d = sliding_d(estimate, seat) + deltas
    fixed = np.full_like(d, estimate.d_left_m if seat is Mode.SLIDE_RIGHT else estimate.d_right_m)
    dl, dr = (fixed, d) if seat is Mode.SLIDE_RIGHT else (d, fixed)
    k = estimate.quarter_turns
    seat_left, seat_right, seat_cos = kinematics.chain_angles_arrays(hand, model.obj, seat, dl, dr, k)
    other_left, other_right, other_cos = kinematics.chain_angles_arrays(hand, model.obj, other, dl, dr, k)
    offset = m.encoder_offset(here)
    # every check but the re-seat's landing margins (kinematics.feasible on the angles): those margins
    # (>= 0) only add to the others, so the states they leave are among these; they are computed for
    # these alone, nearest first, ESCAPE_BLOCK at a time, up to the first block with a state they leave
    # (landing_gradients' chain of three times the states was 40 % of the escape's time)
    maybe = (_feasible(hand, seat_left, seat_right, seat_cos, dl, dr)
             & _feasible(hand, other_left, other_right, other_cos, dl, dr)
             & reseat_safe(hand, seat_left, seat_right, other_left, other_right, offset, m.reseat_spread_rad))
    candidates = np.flatnonzero(maybe)
    for start in range(0, len(candidates), ESCAPE_BLOCK):
        at = candidates[start:start + ESCAPE_BLOCK]
        landing = landing_margins(model, other, dl[at], dr[at], k, m.reseat_landing_m)
        hits = at[reseat_safe(hand, seat_left[at], seat_right[at], other_left[at], other_right[at], offset,
                              m.reseat_spread_rad, landing)]
        if len(hits):
            i = int(hits[0])
            return _escape_along(seat, here, seat_left[i], seat_right[i], float(deltas[i]))
    return None


def _feasible(hand: HandGeometry, theta_left: np.ndarray, theta_right: np.ndarray, cos_arg: np.ndarray,
              d_left: np.ndarray, d_right: np.ndarray) -> np.ndarray:
    """:func:`kinematics.feasible` from a chain's angles and ``cos_arg`` alone
    (:func:`~vfopt.model.kinematics.chain_angles_arrays`)."""
    return (np.abs(cos_arg) <= 1.0) & kinematics.within_limits(hand, theta_left, theta_right, d_left, d_right)


def _escape_along(seat: Mode, here: ChainArrays, end_left: float, end_right: float, delta_m: float) -> Motion:
    """The escape along the seat's chain from ``here`` to the state whose angles are ``end_*``, ``delta_m``
    of slide away."""
    action = slide_action(seat, delta_m)
    driver = driver_of(action)
    begin_rad = float(here.theta_left if driver is Finger.LEFT else here.theta_right)
    end_rad = float(end_left if driver is Finger.LEFT else end_right)
    return Motion(seat, driver, delta_rad=end_rad - begin_rad, action=action, origin=Origin.ESCAPE)


def creep_back_motion(core: ServoCore, m: Measurement) -> Motion | None:
    """A slide along the seat's chain whose creep brings a sticking contact from beyond the travel back.

    No re-seat starts from a contact measured more than
    :data:`~vfopt.control.slides.RESEAT_TRAVEL_SLACK_M` beyond the finger travel, and sliding
    along the seat's chain moves the sliding contact, not the sticking one, except by the
    creep the servo has learnt (kappa, :mod:`vfopt.control.slip`): the sticking contact moves
    kappa times the slide. This slides the way that creep brings it back inside the travel,
    far enough for kappa to cover the excess (at most :data:`ESCAPE_RANGE_M`), through states
    where the chain closes, the sliding contact stays in the travel and the fingers keep
    :data:`~vfopt.control.slides.JOINT_MARGIN_RAD` from their limits. None where the sticking
    contact is inside, the creep is too small to help (:data:`CREEP_BACK_MIN`) or no such slide
    is feasible. Set F (session 6), IBVS pairs 8 and 25: a re-seat landed the left pad's contact
    2.3 mm below the travel and the servo dithered in 1 mm escapes until it stalled.
    """
    contacts, estimate = m.contacts, m.estimate
    kappa = m.creep
    if contacts is None or estimate is None or abs(kappa) < CREEP_BACK_MIN:
        return None
    model, hand, seat = core.model, core.model.hand, m.seat
    stick = sticking_d(contacts, seat)
    inside = min(max(stick, hand.travel_min_m), hand.travel_max_m)
    excess = inside - stick  # the sticking contact's way back (signed)
    if abs(excess) <= RESEAT_TRAVEL_SLACK_M:
        return None  # the sliding contact is the one outside: the law's slides bring it back
    need = (abs(excess) - RESEAT_TRAVEL_SLACK_M / 2.0) / abs(kappa)
    sign = 1.0 if excess * kappa > 0 else -1.0
    steps = np.arange(ESCAPE_STEP_M, min(need, ESCAPE_RANGE_M) + ESCAPE_STEP_M, ESCAPE_STEP_M)
    d = sliding_d(estimate, seat) + sign * steps
    fixed = np.full_like(d, sticking_d(estimate, seat))
    dl, dr = (fixed, d) if seat is Mode.SLIDE_RIGHT else (d, fixed)
    here = model.chain(estimate, seat)
    sol = kinematics.chain(hand, model.obj, seat, dl, dr, estimate.quarter_turns)
    offset = m.encoder_offset(here)
    ok = (sol.closes & (d >= hand.travel_min_m + TRAVEL_MARGIN_M) & (d <= hand.travel_max_m - TRAVEL_MARGIN_M)
          & inside_limits(hand, sol.theta_left + offset[0], sol.theta_right + offset[1],
                          JOINT_MARGIN_RAD, JOINT_MARGIN_RAD))
    passable = int(np.argmin(ok)) if not bool(np.all(ok)) else len(ok)  # the way is passable up to the first miss
    if passable == 0:
        return None
    return _escape_along(seat, here, sol.theta_left[passable - 1], sol.theta_right[passable - 1], sign)


def sliding_back(m: Measurement) -> Measurement | None:
    """``m`` with its contacts taken at the ends of the travel, where the seat's sliding contact alone is
    measured beyond it; None elsewhere.

    The slide selection checks the slip budget from the contacts as measured, but predicts the
    fingers there from the encoders and the believed change since the estimate clamped into the
    travel: from a sliding contact measured millimetres beyond its end, every slide back looks as
    if it started that far out, at angles past the joint limit (set F pair 9, session 9: the left
    contact 4.5 mm below the travel, the left finger read 140 deg and was predicted at 151, beyond
    its 142.5 deg limit, so no slide was offered and the run stalled). A slide of the sliding
    contact moves it back into the travel; the sticking one (:func:`creep_back_motion`'s) is inside.
    """
    estimate, contacts = m.estimate, m.unclamped
    if estimate is None or contacts is None:
        return None
    if sticking_d(contacts, m.seat) != sticking_d(estimate, m.seat):
        return None
    return replace(m, unclamped=None)


ROUTE_RANGE_M = 0.04
"""How far along the first chain a route may go before its middle slide (see :func:`route_motion`)."""
DIRECT_FRACTION = 0.6
"""A route slides straight along the seat's chain, without a middle slide on the other one, where
the other chain's coordinate is already this fraction of the target's tolerance from the target's."""


def route_motion(core: ServoCore, m: Measurement, target: Target) -> Motion | None:
    """The first move of the shortest safe route to ``target`` (:func:`_route`), aiming the middle slide
    short by the creep the last one will make; where no such route is safe, one that does not."""
    route = _route(core, m, target, m.creep)
    if route is None and m.creep != 0.0:
        route = _route(core, m, target, 0.0)
    return route


def _route(core: ServoCore, m: Measurement, target: Target, creep: float) -> Motion | None:
    """The first move of the shortest safe route to ``target``'s finger state, in at most three slides.

    Where the greedy law is at a dead end near the joint limits, the order of the slides
    decides whether the target can be reached at all: every re-seat on the way must pass
    the rule of :func:`chains_at`. A route ends on chain c (the target's, or either): along
    c to some r, along the other chain o to the target's o-coordinate, then along c to the
    target's c-coordinate. Over both c and every r within :data:`ROUTE_RANGE_M` (1 mm
    apart; only r = here when the object sits on o), this keeps the routes whose states
    are feasible, whose fingers stay inside their joint limits and whose two re-seats are
    safe (the fingers predicted as the encoders plus the believed change since here),
    and takes the one with the least finger travel. Planned again at every decision
    (receding horizon), so its later moves start from where the object really went.
    None when no route passes, or the target's state has another label.
    """
    estimate, goal = m.estimate, target.state
    if estimate is None or goal.quarter_turns % 4 != estimate.quarter_turns % 4:
        return None
    model, hand, seat = core.model, core.model.hand, m.seat
    k = estimate.quarter_turns
    here = model.chain(estimate, seat)
    offset = m.encoder_offset(here)
    low, high = hand.travel_min_m + TRAVEL_MARGIN_M, hand.travel_max_m - TRAVEL_MARGIN_M

    def solve(mode: Mode, dl: np.ndarray, dr: np.ndarray, margin: np.ndarray) -> tuple[ChainArrays, np.ndarray]:
        """The believed chain, and where it is feasible with the fingers (predicted) inside their limits."""
        sol = kinematics.chain(hand, model.obj, mode, dl, dr, k)
        ok = kinematics.feasible(hand, sol, dl, dr) & inside_limits(
            hand, sol.theta_left + offset[0], sol.theta_right + offset[1], margin, margin)
        return sol, ok

    def reseat_ok(frm: ChainArrays, to: ChainArrays, mode: Mode, dl: np.ndarray, dr: np.ndarray,
                  at: slice) -> np.ndarray:
        """Where re-seating from chain ``frm`` onto ``to`` (of ``mode``) is safe, at the states ``at`` of both."""
        landing = landing_margins(model, mode, dl[at], dr[at], k, m.reseat_landing_m)
        return reseat_safe(hand, frm.theta_left[at], frm.theta_right[at], to.theta_left[at], to.theta_right[at],
                           offset, m.reseat_spread_rad, landing)

    best: tuple[float, Motion] | None = None
    for last in (target.chain,) if target.chain in SLIDING_MODES else SLIDING_MODES:
        other = Mode.SLIDE_LEFT if last is Mode.SLIDE_RIGHT else Mode.SLIDE_RIGHT
        e_c, e_o = sliding_d(estimate, last), sliding_d(estimate, other)
        g_c, g_o = sliding_d(goal, last), sliding_d(goal, other)
        if seat is last:
            steps = np.arange(-ROUTE_RANGE_M, ROUTE_RANGE_M + 1e-12, 0.001)
            r = np.clip(np.concatenate([[0.0], steps]) + e_c, low, high)
        else:
            r = np.array([e_c])
        n = len(r)
        # the last slide creeps the o-coordinate by kappa (g_c - r) (vfopt.control.slip): aim short of g_o
        g_o_r = np.clip(g_o - creep * (g_c - r), hand.travel_min_m, hand.travel_max_m)
        # the states where the route turns, (e_o, r) -> (g_o', r) -> (g_o, g_c), each chain in one call:
        # [0, n) at (g_o', r), [n, 2n) at (e_o, r), and (on the last chain) the goal itself at 2n
        o_coord = np.concatenate([g_o_r, np.full(n, e_o), [g_o]])
        c_coord = np.concatenate([r, r, [g_c]])
        dl, dr = (o_coord, c_coord) if other is Mode.SLIDE_LEFT else (c_coord, o_coord)
        margin = np.full(2 * n + 1, JOINT_MARGIN_RAD)
        margin[-1] = JOINT_EDGE_RAD  # the last slide ends on the goal (see slide_to)
        on_last, ok_last = solve(last, dl, dr, margin)
        on_other, ok_other = solve(other, dl[:-1], dr[:-1], margin[:-1])
        turn2, turn1 = slice(0, n), slice(n, 2 * n)
        ok = ok_other[turn2] & ok_last[turn2] & ok_last[-1] & reseat_ok(on_other, on_last, last, dl, dr, turn2)
        if seat is last:  # first along the seat to r, then onto the other chain there
            ok &= ok_last[turn1] & ok_other[turn1] & reseat_ok(on_last, on_other, other, dl, dr, turn1)
        min_step = core.params.min_step_m
        direct = abs(float(g_o_r[0]) - e_o) < max(min_step, DIRECT_FRACTION * target.tolerance_m)
        if seat is last and direct and bool(ok_last[-1]):
            ok[0] = True  # the target lies along the seat's chain (r = here): no re-seat on the way
        hits = np.flatnonzero(ok)
        if len(hits) == 0:
            continue
        travel = np.abs(r - e_c) + np.abs(g_o_r - e_o) + np.abs(g_c - r)
        i = int(hits[np.argmin(travel[hits])])
        if seat is last and abs(float(r[i]) - e_c) >= min_step:
            move = core.slide_to(m, with_sliding_d(estimate, last, float(r[i])), last)
        elif abs(float(g_o_r[i]) - e_o) >= min_step and not (seat is last and direct and i == 0):
            # the goal's coordinate (less the creep to come), final from here
            move = core.slide_to(m, with_sliding_d(goal, other, float(g_o_r[i])), other, goal=True)
        else:
            move = core.slide_to(m, goal, last, goal=True)
        if move is not None and (best is None or float(travel[i]) < best[0]):
            best = (float(travel[i]), replace(move[0], origin=Origin.ROUTE))
    return None if best is None else best[1]


def dead_end(core: ServoCore, m: Measurement, choice: SlideChoice | None, jump_bias: tuple[float, float]) -> bool:
    """The best slide stays on the seat's chain, leaving much undone for a chain out of reach."""
    if m.estimate is None or (choice is not None and (choice.mode is not m.seat or choice.residual <= ESCAPE_RESIDUAL)):
        return False
    chains = chains_at(core.model, m.estimate, m.seat, (m.theta_left_rad, m.theta_right_rad), jump_bias, m.creep,
                       m.reseat_spread_rad, m.reseat_landing_m, m.beyond_travel_m)
    return any(not c.reachable for c in chains.values())
