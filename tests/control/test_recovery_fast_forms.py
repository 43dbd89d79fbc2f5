"""The escape's fast form against the all-at-once form it replaced: the same motion, to the last bit."""

from __future__ import annotations

import numpy as np

from vfopt.control.ibvs import Ibvs
from vfopt.control.motion import Motion
from vfopt.control.recovery import ESCAPE_BLOCK, ESCAPE_RANGE_M, ESCAPE_STEP_M, _escape_along, escape_motion
from vfopt.control.servo_core import ServoCore
from vfopt.control.servo_state import Measurement
from vfopt.control.slides import FD_STEP_M, landing_gradients, landing_margins, reseat_safe, sliding_d
from vfopt.model import FingerState, KinematicModel, Mode, kinematics
from vfopt.problem import load_problems

MODEL = KinematicModel()


def _escape_at_once(core: ServoCore, m: Measurement) -> Motion | None:
    """:func:`escape_motion` (inside the travel) as it was: both chains, every state's landing margins, one mask."""
    estimate = m.estimate
    assert estimate is not None
    model, hand, seat = core.model, core.model.hand, m.seat
    other = Mode.SLIDE_LEFT if seat is Mode.SLIDE_RIGHT else Mode.SLIDE_RIGHT
    here = model.chain(estimate, seat)
    steps = np.arange(ESCAPE_STEP_M, ESCAPE_RANGE_M + 1e-12, ESCAPE_STEP_M)
    deltas = np.ravel(np.column_stack([steps, -steps]))
    d = sliding_d(estimate, seat) + deltas
    fixed = np.full_like(d, estimate.d_left_m if seat is Mode.SLIDE_RIGHT else estimate.d_right_m)
    dl, dr = (fixed, d) if seat is Mode.SLIDE_RIGHT else (d, fixed)
    k = estimate.quarter_turns
    on_seat = kinematics.chain(hand, model.obj, seat, dl, dr, k)
    on_other = kinematics.chain(hand, model.obj, other, dl, dr, k)
    ok = (kinematics.feasible(hand, on_seat, dl, dr) & kinematics.feasible(hand, on_other, dl, dr)
          & reseat_safe(hand, on_seat.theta_left, on_seat.theta_right, on_other.theta_left, on_other.theta_right,
                        m.encoder_offset(here), m.reseat_spread_rad,
                        landing_margins(model, other, dl, dr, k, m.reseat_landing_m)))
    hits = np.flatnonzero(ok)
    if len(hits) == 0:
        return None
    i = int(hits[0])
    return _escape_along(seat, here, on_seat.theta_left[i], on_seat.theta_right[i], float(deltas[i]))


def _measurements(n: int, seed: int) -> list[Measurement]:
    """Seeded measurements across the workspace, both seats, encoders a few degrees off the model, landing
    spreads from none to 3 cm (where no re-seat within reach may be safe): near the joint limits many re-seats
    are unsafe, so escapes go far or fail."""
    rng = np.random.default_rng(seed)
    hand = MODEL.hand
    out = []
    while len(out) < n:
        state = FingerState(float(rng.uniform(hand.travel_min_m, hand.travel_max_m)),
                            float(rng.uniform(hand.travel_min_m, hand.travel_max_m)), int(rng.integers(4)))
        seat = (Mode.SLIDE_RIGHT, Mode.SLIDE_LEFT)[int(rng.integers(2))]
        if not MODEL.is_feasible(state, seat):
            continue
        c = MODEL.configuration(state, seat)
        off = rng.normal(0.0, np.radians(3.0), 2)
        landing_m = float(rng.choice([0.0, rng.uniform(0.0, 0.004), rng.uniform(0.0, 0.03)]))
        out.append(Measurement(0.0, c.object, np.zeros(3), state.quarter_turns, seat, state,
                               c.theta_left_rad + float(off[0]), c.theta_right_rad + float(off[1]),
                               reseat_spread_rad=float(rng.uniform(0.0, np.radians(2.0))),
                               reseat_landing_m=landing_m))
    return out


def test_the_escape_is_the_one_the_all_at_once_form_gives_to_the_last_bit() -> None:
    core = Ibvs.for_problem(load_problems("problems/table2_task3.toml")[0]).core
    far = none = 0
    for m in _measurements(300, 11):
        fast, slow = escape_motion(core, m), _escape_at_once(core, m)
        assert (fast is None) == (slow is None), m
        if fast is None or slow is None:
            none += 1
            continue
        assert (fast.mode, fast.driver, fast.action, fast.origin) == (slow.mode, slow.driver, slow.action, slow.origin)
        assert fast.delta_rad.hex() == slow.delta_rad.hex(), m
        far += abs(fast.delta_rad) > 0.0 and _first_hit_beyond_a_block(core, m)
    assert none > 0 and far > 0  # the set has escapes that fail, and ones found past the first block of candidates


def _first_hit_beyond_a_block(core: ServoCore, m: Measurement) -> bool:
    """Whether the escape's state is not among its first :data:`ESCAPE_BLOCK` candidates (the landing margins
    of a second block were needed)."""
    estimate = m.estimate
    assert estimate is not None
    seat = m.seat
    other = Mode.SLIDE_LEFT if seat is Mode.SLIDE_RIGHT else Mode.SLIDE_RIGHT
    steps = np.arange(ESCAPE_STEP_M, ESCAPE_RANGE_M + 1e-12, ESCAPE_STEP_M)
    d = sliding_d(estimate, seat) + np.ravel(np.column_stack([steps, -steps]))
    fixed = np.full_like(d, estimate.d_left_m if seat is Mode.SLIDE_RIGHT else estimate.d_right_m)
    dl, dr = (fixed, d) if seat is Mode.SLIDE_RIGHT else (d, fixed)
    hand, k = core.model.hand, estimate.quarter_turns
    on_seat = kinematics.chain(hand, core.model.obj, seat, dl, dr, k)
    on_other = kinematics.chain(hand, core.model.obj, other, dl, dr, k)
    offset = m.encoder_offset(core.model.chain(estimate, seat))
    maybe = (kinematics.feasible(hand, on_seat, dl, dr) & kinematics.feasible(hand, on_other, dl, dr)
             & reseat_safe(hand, on_seat.theta_left, on_seat.theta_right, on_other.theta_left,
                           on_other.theta_right, offset, m.reseat_spread_rad))
    ok = maybe & reseat_safe(hand, on_seat.theta_left, on_seat.theta_right, on_other.theta_left, on_other.theta_right,
                             offset, m.reseat_spread_rad, landing_margins(core.model, other, dl, dr, k,
                                                                          m.reseat_landing_m))
    return int(np.flatnonzero(ok)[0]) not in np.flatnonzero(maybe)[:ESCAPE_BLOCK]


def test_the_landing_gradients_are_those_of_the_whole_chain_to_the_last_bit() -> None:
    """:func:`landing_gradients` reads the angles alone (``chain_angles_arrays``): the doubles of the chain's."""
    rng = np.random.default_rng(5)
    hand, h = MODEL.hand, FD_STEP_M
    for mode in (Mode.SLIDE_RIGHT, Mode.SLIDE_LEFT):
        for n in (1, 2, 3, 40):  # the one-state loop in math (3 n <= 8) and the arrays
            dl = rng.uniform(hand.travel_min_m, hand.travel_max_m, n)
            dr = rng.uniform(hand.travel_min_m, hand.travel_max_m, n)
            k = int(rng.integers(4))
            sol = kinematics.chain(hand, MODEL.obj, mode, np.concatenate([dl, dl + h, dl]),
                                   np.concatenate([dr, dr, dr + h]), k)
            tl, tr = np.reshape(sol.theta_left, (3, n)), np.reshape(sol.theta_right, (3, n))
            want_l = np.nan_to_num(np.hypot(tl[1] - tl[0], tl[2] - tl[0]) / h)
            want_r = np.nan_to_num(np.hypot(tr[1] - tr[0], tr[2] - tr[0]) / h)
            grad_l, grad_r = landing_gradients(MODEL, mode, dl, dr, k)
            assert grad_l.tobytes() == want_l.tobytes() and grad_r.tobytes() == want_r.tobytes()
