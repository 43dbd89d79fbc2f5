"""The decision's fast forms give the doubles of the array forms they replaced.

:func:`vfopt.control.slides.chains_at` works one state at a time in ``math``
(:func:`vfopt.model.kinematics.chain_floats`) and :func:`~vfopt.control.slides.creep_clear`
evaluates its nominal ends and both worst cases in one chain. A decision compares these
numbers with margins and picks the smallest residual, so a difference in the last place
could change a motion: every field must be the same double (or the same bool) as the array
form's, which is kept here, as it was, as the reference.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from types import MappingProxyType

import numpy as np
import pytest

from vfopt.backends import Finger
from vfopt.control import slides
from vfopt.control.motion import driver_of, slide_action
from vfopt.control.slides import ChainAt, chains_at, creep_clear, slide_ends, sliding_d
from vfopt.model import SLIDING_MODES, FingerState, KinematicModel, Mode, kinematics
from vfopt.model.geometry import Rectangle

MODELS = (KinematicModel(), KinematicModel(obj=Rectangle(0.020, 0.020)), KinematicModel(obj=Rectangle(0.03, 0.018)))


def _chains_at_arrays(model: KinematicModel, estimate: FingerState, seat: Mode,
                      encoder: tuple[float, float] | None = None, jump_bias: tuple[float, float] = (0.0, 0.0),
                      creep: float = 0.0, reseat_spread_rad: float = 0.0, landing_m: float = 0.0,
                      beyond_travel_m: float = 0.0) -> Mapping[Mode, ChainAt]:
    """chains_at as it was: three-state chains through :func:`kinematics.chain`, the Jacobian by
    :func:`kinematics.object_jacobian`, the landing gradients by :func:`slides.landing_gradients`."""
    hand, obj = model.hand, model.obj
    k = estimate.quarter_turns
    dl, dr = estimate.d_left_m, estimate.d_right_m
    h = slides.FD_STEP_M
    here = model.chain(estimate, seat)
    chains: dict[Mode, ChainAt] = {}
    c = creep * h
    for mode in SLIDING_MODES:
        if mode is Mode.SLIDE_RIGHT:
            sol = kinematics.chain(hand, obj, mode, np.array([dl, dl - c, dl + c]), np.array([dr, dr - h, dr + h]), k)
            stick = sol.theta_left
        else:
            sol = kinematics.chain(hand, obj, mode, np.array([dl, dl - h, dl + h]), np.array([dr, dr - c, dr + c]), k)
            stick = sol.theta_right
        if not bool(np.all(sol.closes)):
            continue
        dtheta_dd = float(stick[2] - stick[1]) / (2.0 * h)
        if creep == 0.0:
            jac = kinematics.object_jacobian(hand, obj, mode, sol, dl, dr, k)[0, :2]
        else:
            turn = float(stick[2] - stick[1])
            jac = np.array([float(sol.x[2] - sol.x[1]), float(sol.y[2] - sol.y[1])]) / turn if turn else np.zeros(2)
        if float(jac @ jac) == 0.0 or dtheta_dd == 0.0:
            continue
        tl, tr = float(sol.theta_left[0]), float(sol.theta_right[0])
        jump = np.zeros(2)
        if mode is not seat:
            offset = (0.0, 0.0) if encoder is None else (encoder[0] - float(here.theta_left),
                                                          encoder[1] - float(here.theta_right))
            grad_l, grad_r = slides.landing_gradients(model, mode, np.array([dl]), np.array([dr]), k)
            sigmas = slides.RESEAT_LANDING_SIGMAS
            landing = (sigmas * landing_m * grad_l, sigmas * landing_m * grad_r)
            reachable = beyond_travel_m <= slides.RESEAT_TRAVEL_SLACK_M and bool(
                slides.reseat_safe(hand, np.array([float(here.theta_left)]), np.array([float(here.theta_right)]),
                                   np.array([tl]), np.array([tr]), offset, reseat_spread_rad, landing)[0])
            sign = 1.0 if mode is Mode.SLIDE_LEFT else -1.0
            jump = np.array([float(sol.x[0] - here.x) + sign * jump_bias[0],
                             float(sol.y[0] - here.y) + sign * jump_bias[1]])
            chains[mode] = ChainAt(mode, np.asarray(jac), dtheta_dd, jump, tl, tr, reachable,
                                   (float(grad_l[0]), float(grad_r[0])))
            continue
        chains[mode] = ChainAt(mode, np.asarray(jac), dtheta_dd, jump, tl, tr)
    return MappingProxyType(chains)


def _creep_clear_per_case(model: KinematicModel, estimate: FingerState, mode: Mode, d: np.ndarray, creep: float,
                          budget: float, encoder: tuple[float, float] | None, seat_chain: ChainAt | None,
                          joint_margin_rad: float = slides.JOINT_EDGE_RAD) -> np.ndarray:
    """creep_clear as it was: the nominal ends, then each worst case, each a chain of its own."""
    d = np.asarray(d, dtype=float)
    d0 = sliding_d(estimate, mode)
    delta = d - d0
    if len(d) == 0 or not np.any(delta):
        return np.ones(len(d), dtype=bool)
    hand = model.hand
    driver = driver_of(slide_action(mode, float(delta[np.flatnonzero(delta)[0]])))
    here = model.chain(estimate, mode)
    start = float(here.theta_left if driver is Finger.LEFT else here.theta_right)
    nominal, _, _ = slide_ends(model, estimate, mode, d, creep)
    commanded = np.abs((nominal.theta_left if driver is Finger.LEFT else nominal.theta_right) - start)
    factors = np.linspace(0.0, slides.BUDGET_MAX_FACTOR, slides.BUDGET_FACTORS)
    wide = d0 + np.outer(delta, factors)
    clear = np.ones(len(d), dtype=bool)
    beyond_travel = slides._beyond_travel
    slack = slides.BUDGET_TRAVEL_SLACK_M
    outside_left = float(beyond_travel(hand, np.asarray(estimate.d_left_m)))
    outside_right = float(beyond_travel(hand, np.asarray(estimate.d_right_m)))
    for worst_creep in (creep + budget, creep - budget):
        worst, dl, dr = slide_ends(model, estimate, mode, wide.ravel(), worst_creep)
        turned = np.abs((worst.theta_left if driver is Finger.LEFT else worst.theta_right) - start)
        ok = (worst.closes
              & (beyond_travel(hand, dl) <= max(slack, outside_left) + 1e-12)
              & (beyond_travel(hand, dr) <= max(slack, outside_right) + 1e-12)).reshape(wide.shape)
        if encoder is not None and seat_chain is not None:
            after_l = encoder[0] + worst.theta_left - seat_chain.theta_left_rad
            after_r = encoder[1] + worst.theta_right - seat_chain.theta_right_rad
            ok &= slides.inside_limits(hand, after_l, after_r, joint_margin_rad, joint_margin_rad).reshape(wide.shape)
        beyond = np.sum(turned.reshape(wide.shape) <= (commanded * (1.0 + slides.STEP_BUDGET))[:, None], axis=1)
        passed = np.arange(len(factors))[None, :] <= beyond[:, None]
        clear &= np.all(ok | ~passed, axis=1)
    return clear


def _bits(value: object) -> object:
    """A value as what must match exactly: floats by their bits (nan equal to nan), arrays element by element."""
    if isinstance(value, np.ndarray):
        return tuple(_bits(float(v)) for v in value.ravel()), value.shape
    if isinstance(value, tuple):
        return tuple(_bits(v) for v in value)
    if isinstance(value, (float, np.floating)):
        return "nan" if math.isnan(value) else float(value).hex()
    return value


def _fields(chain: ChainAt) -> tuple[object, ...]:
    return tuple(_bits(getattr(chain, name)) for name in ChainAt.__slots__)


def _random_case(rng: np.random.Generator) -> dict[str, object]:
    return {
        "estimate": FingerState(float(rng.uniform(0.045, 0.145)), float(rng.uniform(0.045, 0.145)),
                                int(rng.integers(0, 4))),
        "seat": SLIDING_MODES[int(rng.integers(0, 2))],
        "encoder": None if rng.random() < 0.3 else (float(rng.uniform(0.6, 2.5)), float(rng.uniform(0.6, 2.5))),
        "jump_bias": (0.0, 0.0) if rng.random() < 0.5 else (float(rng.normal(0, 1e-3)), float(rng.normal(0, 1e-3))),
        "creep": 0.0 if rng.random() < 0.3 else float(rng.uniform(-0.9, 0.9)),
        "reseat_spread_rad": 0.0 if rng.random() < 0.5 else float(rng.uniform(0, 0.05)),
        "landing_m": 0.0 if rng.random() < 0.3 else float(rng.uniform(0, 0.004)),
        "beyond_travel_m": 0.0 if rng.random() < 0.7 else float(rng.uniform(0, 0.004)),
    }


@pytest.mark.parametrize("model", MODELS, ids=("cube", "small", "rect"))
def test_chains_at_gives_the_array_forms_doubles(model: KinematicModel) -> None:
    rng = np.random.default_rng(11)
    closed = reachable = unreachable = 0
    for _ in range(300):
        case = _random_case(rng)
        chains_at.cache_clear()
        fast = chains_at(model, **case)  # type: ignore[arg-type]
        slow = _chains_at_arrays(model, **case)  # type: ignore[arg-type]
        assert fast.keys() == slow.keys(), case
        for mode in fast:
            assert _fields(fast[mode]) == _fields(slow[mode]), (case, mode)
            closed += 1
            reachable += mode is not case["seat"] and fast[mode].reachable
            unreachable += mode is not case["seat"] and not fast[mode].reachable
    assert closed > 200 and reachable > 20 and unreachable > 20  # both sides of every test were compared


@pytest.mark.parametrize("model", MODELS[:2], ids=("cube", "small"))
def test_creep_clear_gives_the_per_case_forms_answer(model: KinematicModel) -> None:
    rng = np.random.default_rng(12)
    passes = refusals = 0
    for trial in range(200):
        case = _random_case(rng)
        mode = SLIDING_MODES[trial % 2]
        estimate = case["estimate"]
        assert isinstance(estimate, FingerState)
        seat = chains_at(model, estimate, mode).get(mode)
        n = int(rng.integers(1, 8))
        d = sliding_d(estimate, mode) + rng.uniform(-0.03, 0.03) / 2.0 ** np.arange(n)
        encoder = case["encoder"] if seat is not None else None
        args = (model, estimate, mode, d, float(rng.uniform(-0.5, 0.5)), float(rng.uniform(0.0, 0.5)), encoder, seat)
        fast = creep_clear(*args)  # type: ignore[arg-type]
        assert fast.tolist() == _creep_clear_per_case(*args).tolist(), (trial, case)  # type: ignore[arg-type]
        passes += int(fast.sum())
        refusals += int((~fast).sum())
    assert passes > 50 and refusals > 50


def test_the_one_state_helpers_match_their_array_functions() -> None:
    rng = np.random.default_rng(13)
    model = MODELS[0]
    for _ in range(200):
        dl, dr, k = float(rng.uniform(0.04, 0.16)), float(rng.uniform(0.04, 0.16)), int(rng.integers(-1, 5))
        for mode in SLIDING_MODES:
            one = kinematics.chain_floats(model.hand, model.obj, mode, dl, dr, k)
            arrays = kinematics.chain(model.hand, model.obj, mode, np.array([dl]), np.array([dr]), k)
            assert _bits(one) == tuple(_bits(float(getattr(arrays, f)[0])) if f != "palm_corner"
                                       else bool(arrays.palm_corner[0]) for f in
                                       ("theta_left", "theta_right", "x", "y", "yaw", "cos_arg", "palm_corner"))
            grads = slides._landing_gradients_one(model.hand, model.obj, mode, dl, dr, k)
            grad_l, grad_r = slides.landing_gradients(model, mode, np.array([dl]), np.array([dr]), k)
            assert _bits(grads) == (_bits(float(grad_l[0])), _bits(float(grad_r[0])))
            sol = kinematics.chain(model.hand, model.obj, mode, np.array([dl]), np.array([dr]), k)
            theta = float((sol.theta_left if mode is Mode.SLIDE_RIGHT else sol.theta_right)[0])
            jac = slides._object_jacobian_one(model.hand, model.obj, mode, theta, dl, dr, k)
            ref = kinematics.object_jacobian(model.hand, model.obj, mode, sol, dl, dr, k)[0, :2]
            assert _bits(jac) == _bits(ref)


def test_the_one_state_reseat_check_in_floats_is_the_array_forms() -> None:
    """chains_at's re-seat check of one state (slides._reseat_safe_one) against reseat_safe as chains_at called it
    (on floats, through numpy), with the fingers drawn onto their limits' margins give or take a few doubles:
    both answers, decided at the margin's last places."""
    hand = KinematicModel().hand
    rng = np.random.default_rng(17)
    agree = safe = 0
    for _ in range(6000):
        spread = float(rng.choice([0.0, 0.01, 0.03]))
        landing = (float(rng.uniform(0.0, 0.05)), float(rng.uniform(0.0, 0.05)))
        offset = (float(rng.normal(0.0, 0.02)), float(rng.normal(0.0, 0.02)))
        frm = [float(rng.uniform(0.3, 2.8)), float(rng.uniform(0.3, 2.8))]
        to = [f + float(rng.normal(0.0, 0.05)) for f in frm]
        for j, limits in enumerate((hand.left_range, hand.right_range)):
            if rng.random() < 0.7:  # onto the margin at either limit, give or take a few doubles
                margin = (slides.RESEAT_MARGIN_RAD + slides.RESEAT_UNCERTAINTY * abs(to[j] - frm[j])
                          + slides.RESEAT_SPREAD_SIGMAS * spread + landing[j])
                edge = (limits.min_rad + margin if rng.random() < 0.5 else limits.max_rad - margin) - offset[j]
                to[j] = float(edge + int(rng.integers(-3, 4)) * np.spacing(edge))
        want = bool(slides.reseat_safe(hand, frm[0], frm[1], to[0], to[1], offset, spread, landing))
        got = slides._reseat_safe_one(hand, frm[0], frm[1], to[0], to[1], offset, spread, landing)
        assert got == want, (frm, to, offset, spread, landing)
        agree += 1
        safe += want
    assert 100 < safe < agree - 100, (safe, agree)  # both answers


def test_within_slack_is_beyond_travel_below_the_slack() -> None:
    """The slip budget's travel check, one call fewer: the booleans of ``_beyond_travel(d) <= slack`` for every
    slack it is asked with (> 0), inside, at and beyond both ends, and for nan."""
    hand = KinematicModel().hand
    rng = np.random.default_rng(4)
    d = np.concatenate([rng.uniform(0.05, 0.15, 2000), [hand.travel_min_m, hand.travel_max_m, np.nan, -np.inf,
                                                           hand.travel_max_m + 0.002, hand.travel_min_m - 0.002]])
    for slack in (0.002 + 1e-12, 1e-12, 0.0035, 0.01):
        want = slides._beyond_travel(hand, d) <= slack
        assert slides._within_slack(hand, d, slack).tolist() == want.tolist(), slack
        assert 100 < int(want.sum()) < len(d) - 100
