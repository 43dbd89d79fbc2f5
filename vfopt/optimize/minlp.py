r"""The whole task as one mixed-integer NLP over a horizon of slides, for CasADi's bonmin.

Horizon: H slide slots, a roll slot after each slide but the last. Slot h either slides on
the right finger (binary :math:`y_h = 1`: d_R moves by :math:`u_h`) or on the left
(:math:`y_h = 0`: d_L moves by :math:`v_h`), linked linearly:
:math:`|u_h| \le M y_h`, :math:`|v_h| \le M (1 - y_h)`; a slot may stay empty. After
slot h a counter-clockwise (:math:`\rho^+_h`) or clockwise (:math:`\rho^-_h`) roll may
follow, shifting the state by its fixed amount; the rolls add up to the fewest quarter
turns that reach the goal's orientation (an integer z absorbs full turns). The state after
the last slot equals the goal.

Feasibility is enforced where a mode is chosen, by big-M: each slot's chain (of the mode
:math:`y_h` picks) closes within joint limits at a few fractions of the slide; each roll's
four-bar closes within limits without a corner in a pad at a few roll angles. The chains
of both modes are evaluated everywhere, so they use the clipped (``safe``) closed forms.

Objective: slide length (cm) plus ``switch_cost_cm`` per change of friction configuration.

Starting point. The NLP relaxations are nonconvex (the chains are), so when IPOPT stops at
a point of local infeasibility of the root relaxation, bonmin reports the whole problem
INFEASIBLE with 0 nodes: no proof of anything. From the fixed guess that used to start
every solve (slots alternating right, left, right; nothing moving) that happened on about
a third of random position-only problems whose goal is feasible in one sliding mode only
(issue 11: the same problems solve from any other guess, or with one more slot). So a solve
may start from a :class:`MinlpSeed`, a mode sequence the lattice has shown to reach the
goal (:func:`seed_values` lays it out on the slots), and the planner starts every solve
from one (:class:`vfopt.optimize.planners.MinlpPlanner`).

This is a coarse model on purpose (few samples): its solution fixes the mode sequence and
seeds the refinement NLP (:mod:`vfopt.optimize.nlp`), which has every constraint exactly,
and the result is checked again like every other trajectory.

Imports CasADi.
"""

from __future__ import annotations

import contextlib
import io
import logging
import math
import re
import time
from dataclasses import dataclass
from typing import Any

import casadi as ca
import numpy as np

from vfopt.model import FingerState, KinematicModel, Mode
from vfopt.optimize import casadi_model as cm
from vfopt.optimize.interrupt import interrupts_kept
from vfopt.optimize.segments import SegmentKind
from vfopt.optimize.sequences import allowed_rolls

log = logging.getLogger(__name__)

BIG_ANGLE = 10.0  # rad: more than any angle or law-of-cosines argument over the travel box
BIG_GAP = 1.0  # m
EMPTY_SLIDE_M = 1e-5
"""A slot that moves less than this is empty."""

_NODES = re.compile(r"(?:took|after)\s+\d+\s+iterations\s+and\s+(\d+)\s+nodes", re.IGNORECASE)
_NLPS = re.compile(r"^NLP0014I", re.MULTILINE)


@dataclass(frozen=True, slots=True)
class MinlpOptions:
    horizon: int = 4
    slide_samples: int = 4
    roll_samples: int = 7
    switch_cost_cm: float = 1.0
    time_limit_s: float = 30.0
    node_limit: int | None = None


@dataclass(frozen=True, slots=True)
class MinlpSeed:
    """A mode sequence known to reach the goal and where each of its slides ends (the moving d)."""

    kinds: tuple[SegmentKind, ...]
    slide_ends: tuple[float, ...]


@dataclass(frozen=True, slots=True)
class _Slot:
    kind: SegmentKind | None  # the slot's slide, None when it is empty
    end: float  # where the moving d ends (for an empty slot: unused)
    roll: SegmentKind | None = None  # the roll after the slot


def _slots(kinds: tuple[SegmentKind, ...], slide_ends: tuple[float, ...]) -> list[_Slot]:
    """``kinds`` on the MINLP's slots: a slide per slot, a roll after a slot; an empty slot
    before a roll from the start, between two rolls, and after a final roll."""
    slots: list[_Slot] = []
    ends = iter(slide_ends)
    for kind in kinds:
        if kind.is_roll:
            if not slots or slots[-1].roll is not None:
                slots.append(_Slot(None, math.nan))
            slots[-1] = _Slot(slots[-1].kind, slots[-1].end, kind)
        else:
            slots.append(_Slot(kind, next(ends)))
    if not slots or slots[-1].roll is not None:
        slots.append(_Slot(None, math.nan))
    return slots


def slots_needed(kinds: tuple[SegmentKind, ...]) -> int:
    """The horizon (slide slots) a mode sequence needs in the MINLP."""
    return len(_slots(kinds, tuple(0.0 for k in kinds if not k.is_roll)))


def seed_values(seed: MinlpSeed, horizon: int, model: KinematicModel, start: FingerState) -> dict[str, float]:
    """The MINLP's variables (by name) that realise ``seed`` on ``horizon`` slots.

    Empty slots (to fill the horizon, or around rolls) take the mode of the slide next to
    them where that chain closes at their state, so that they add no friction switch.
    """
    slots = _slots(seed.kinds, seed.slide_ends)
    if len(slots) > horizon:
        raise ValueError(f"the seed needs {len(slots)} slots, the horizon has {horizon}")
    slots += [_Slot(None, math.nan)] * (horizon - len(slots))
    values: dict[str, float] = {}
    state = start
    modes: list[float] = []
    for h, slot in enumerate(slots):
        du = dv = 0.0
        if slot.kind is SegmentKind.SLIDE_RIGHT:
            du = slot.end - state.d_right_m
            state = FingerState(state.d_left_m, slot.end, state.quarter_turns)
            modes.append(1.0)
        elif slot.kind is SegmentKind.SLIDE_LEFT:
            dv = slot.end - state.d_left_m
            state = FingerState(slot.end, state.d_right_m, state.quarter_turns)
            modes.append(0.0)
        else:
            wanted = [slot.roll.chain_mode] if slot.roll is not None else []
            wanted += [k.mode for k in (s.kind for s in slots[h + 1 :]) if k is not None][:1]
            wanted += [Mode.SLIDE_RIGHT if m == 1.0 else Mode.SLIDE_LEFT for m in modes[-1:]]
            wanted += [Mode.SLIDE_RIGHT, Mode.SLIDE_LEFT]
            mode = next((m for m in wanted if model.is_feasible(state, m)), wanted[0])
            modes.append(1.0 if mode is Mode.SLIDE_RIGHT else 0.0)
        values[f"y{h}"], values[f"u{h}"], values[f"v{h}"], values[f"a{h}"] = modes[-1], du, dv, abs(du) + abs(dv)
        if h < horizon - 1:
            values[f"rp{h}"] = float(slot.roll is SegmentKind.ROLL_CCW)
            values[f"rm{h}"] = float(slot.roll is SegmentKind.ROLL_CW)
            if slot.roll is not None:
                state = model.roll_end(state, ccw=slot.roll is SegmentKind.ROLL_CCW)
    for h in range(horizon - 1):
        rho = values[f"rp{h}"] + values[f"rm{h}"]
        values[f"sw{h}"] = max(0.0, abs(modes[h + 1] - modes[h]) - rho)
    return values


@dataclass(frozen=True, slots=True)
class MinlpOutcome:
    """What bonmin found: the mode sequence and switch points (when ``feasible``)."""

    feasible: bool
    status: str
    message: str
    kinds: tuple[SegmentKind, ...]
    slide_ends: tuple[float, ...]
    objective: float
    nodes: int
    nlps: int
    node_limit_hit: bool
    time_s: float
    build_time_s: float


def solve_minlp(
    model: KinematicModel, start: FingerState, goal: FingerState, options: MinlpOptions, seed: MinlpSeed | None = None
) -> MinlpOutcome:
    """Formulate and solve the MINLP, from ``seed`` when given (else from a fixed guess:
    slots alternating right, left, nothing moving); never raises for a problem bonmin cannot solve."""
    started = time.perf_counter()
    hand, obj = model.hand, model.obj
    horizon = options.horizon
    roll_kinds, roll_count = allowed_rolls(goal.quarter_turns - start.quarter_turns)
    need = (goal.quarter_turns - start.quarter_turns) % 4
    signed_need = need - 4 if need == 3 else need
    k0 = start.quarter_turns

    x_parts: list[Any] = []
    lbx: list[float] = []
    ubx: list[float] = []
    x0: list[float] = []
    discrete: list[bool] = []

    def var(name: str, low: float, high: float, guess: float, integer: bool = False) -> Any:
        sym = ca.SX.sym(name)
        x_parts.append(sym)
        lbx.append(low)
        ubx.append(high)
        x0.append(guess)
        discrete.append(integer)
        return sym

    g: list[Any] = []
    lbg: list[float] = []
    ubg: list[float] = []

    def between(expr: Any, low: float, high: float) -> None:
        g.append(expr)
        lbg.append(low)
        ubg.append(high)

    span = hand.travel_max_m - hand.travel_min_m
    y = [var(f"y{h}", 0, 1, float(h % 2 == 0), True) for h in range(horizon)]
    u = [var(f"u{h}", -span, span, 0.0) for h in range(horizon)]
    v = [var(f"v{h}", -span, span, 0.0) for h in range(horizon)]
    a = [var(f"a{h}", 0.0, 2 * span, 0.0) for h in range(horizon)]
    ccw_on = SegmentKind.ROLL_CCW in roll_kinds
    cw_on = SegmentKind.ROLL_CW in roll_kinds
    rho_p = [var(f"rp{h}", 0, 1 if ccw_on else 0, 0.0, True) for h in range(horizon - 1)]
    rho_m = [var(f"rm{h}", 0, 1 if cw_on else 0, 0.0, True) for h in range(horizon - 1)]
    z = var("z", -1, 1, 0.0, True)
    switch = [var(f"sw{h}", 0.0, 2.0, 0.0) for h in range(horizon - 1)]

    # Rolls: the fewest quarter turns, an integer number of full turns aside.
    if horizon > 1:
        between(ca.sum1(ca.vertcat(*rho_p, *rho_m)), roll_count, roll_count)
        between(ca.sum1(ca.vertcat(*rho_p)) - ca.sum1(ca.vertcat(*rho_m)) - 4 * z, signed_need, signed_need)
        for h in range(horizon - 1):
            between(rho_p[h] + rho_m[h], 0, 1)
    elif roll_count:
        return _no_solution("the horizon of one slide leaves no room for a roll", started, 0.0)

    mx = span
    w_p, f_w = hand.palm_width_m, hand.finger_width_m
    along0, across0 = obj.extents(k0)
    d_left: Any = start.d_left_m
    d_right: Any = start.d_right_m
    rolls_so_far: Any = 0
    left_r, right_r = hand.left_range, hand.right_range

    def conditional_chain(chain: cm.Chain, on: Any) -> None:
        off = 1 - on
        between(chain.cos_arg + BIG_ANGLE * off, -1.0, math.inf)
        between(chain.cos_arg - BIG_ANGLE * off, -math.inf, 1.0)
        between(chain.theta_left + BIG_ANGLE * off, left_r.min_rad, math.inf)
        between(chain.theta_left - BIG_ANGLE * off, -math.inf, left_r.max_rad)
        between(chain.theta_right + BIG_ANGLE * off, right_r.min_rad, math.inf)
        between(chain.theta_right - BIG_ANGLE * off, -math.inf, right_r.max_rad)

    for h in range(horizon):
        # Extents during slot h: those of k0, swapped after an odd number of rolls (at most two).
        flip = rolls_so_far * (2 - rolls_so_far) if roll_count == 2 else rolls_so_far
        along = along0 + (across0 - along0) * flip
        across = across0 + (along0 - across0) * flip
        geometry = cm.Geometry(w_p, f_w, along, across)
        between(u[h] - mx * y[h], -math.inf, 0.0)
        between(-u[h] - mx * y[h], -math.inf, 0.0)
        between(v[h] - mx * (1 - y[h]), -math.inf, 0.0)
        between(-v[h] - mx * (1 - y[h]), -math.inf, 0.0)
        between(a[h] - (u[h] + v[h]), 0.0, math.inf)
        between(a[h] + (u[h] + v[h]), 0.0, math.inf)
        turns = k0  # yaw only; not needed for feasibility
        for f in np.linspace(0.0, 1.0, options.slide_samples):
            sl, sr = d_left + f * v[h], d_right + f * u[h]
            right_chain = cm.slide(geometry, False, sl, sr, turns, None, safe=True)
            left_chain = cm.slide(geometry, True, sl, sr, turns, None, safe=True)
            conditional_chain(right_chain, y[h])
            conditional_chain(left_chain, 1 - y[h])
        d_left, d_right = d_left + v[h], d_right + u[h]
        for d in (d_left, d_right):
            between(d, hand.travel_min_m, hand.travel_max_m)
        if h == horizon - 1:
            break
        for ccw, on in ((True, rho_p[h]), (False, rho_m[h])):
            if (ccw and not ccw_on) or (not ccw and not cw_on):
                continue
            for j, phi in enumerate(np.linspace(0.0, math.pi / 2.0, options.roll_samples)):
                point = cm.roll(geometry, ccw, d_left, d_right, turns, float(phi), safe=True)
                conditional_chain(point.chain, on)
                if j > 0:
                    for gap in point.gaps:
                        between(gap + BIG_GAP * (1 - on), 0.0, math.inf)
        shift_p = cm.roll_shift(geometry, True)
        shift_m = cm.roll_shift(geometry, False)
        d_left = d_left + rho_p[h] * shift_p[0] + rho_m[h] * shift_m[0]
        d_right = d_right + rho_p[h] * shift_p[1] + rho_m[h] * shift_m[1]
        for d in (d_left, d_right):
            between(d, hand.travel_min_m, hand.travel_max_m)
        rolls_so_far = rolls_so_far + rho_p[h] + rho_m[h]
        rho = rho_p[h] + rho_m[h]
        between(switch[h] - (y[h + 1] - y[h]) + rho, 0.0, math.inf)
        between(switch[h] + (y[h + 1] - y[h]) + rho, 0.0, math.inf)
    between(d_left - goal.d_left_m, 0.0, 0.0)
    between(d_right - goal.d_right_m, 0.0, 0.0)

    cost = ca.sum1(ca.vertcat(*a)) / 0.01
    if horizon > 1:
        cost = cost + options.switch_cost_cm * (ca.sum1(ca.vertcat(*switch)) + 2 * ca.sum1(ca.vertcat(*rho_p, *rho_m)))
    if seed is not None:
        names = {str(part): i for i, part in enumerate(x_parts)}
        seeded = seed_values(seed, horizon, model, start)
        seeded["z"] = (sum(seeded.get(f"rp{h}", 0.0) - seeded.get(f"rm{h}", 0.0) for h in range(horizon - 1))
                       - signed_need) / 4
        for name, value in seeded.items():
            i = names[name]
            x0[i] = min(max(value, lbx[i]), ubx[i])
    x = ca.vertcat(*x_parts)
    bonmin_options: dict[str, Any] = {
        "print_level": 0,
        "sb": "yes",
        "bb_log_level": 1,
        "nlp_log_level": 1,
        "time_limit": float(options.time_limit_s),
        "algorithm": "B-BB",
        "max_iter": 300,
        "max_cpu_time": float(options.time_limit_s),
    }
    if options.node_limit is not None:
        bonmin_options["node_limit"] = int(options.node_limit)
    buffer = io.StringIO()
    try:
        with interrupts_kept(), contextlib.redirect_stdout(buffer), contextlib.redirect_stderr(buffer):
            solver = ca.nlpsol(
                "minlp", "bonmin", {"x": x, "f": cost, "g": ca.vertcat(*g)},
                {"discrete": discrete, "print_time": False, "bonmin": bonmin_options},
            )
            build_time = time.perf_counter() - started
            result = solver(x0=x0, lbx=lbx, ubx=ubx, lbg=lbg, ubg=ubg)
    except RuntimeError as exc:
        text = str(exc).strip().splitlines()
        return _no_solution(f"bonmin raised: {text[-1] if text else type(exc).__name__}", started, 0.0)
    log_text = buffer.getvalue()
    log.debug("bonmin output: %s", log_text[-3000:])
    stats = solver.stats()
    status = str(stats.get("return_status", "unknown"))
    if status == "USER_INTERRUPT":  # Ctrl-C reached bonmin's own SIGINT handler (its B&B), not Python's
        raise KeyboardInterrupt
    nodes_found = [int(n) for n in _NODES.findall(log_text)]
    nodes = nodes_found[-1] if nodes_found else 0
    nlps = len(_NLPS.findall(log_text))
    limit_hit = options.node_limit is not None and (
        "Partial search" in log_text or status in ("LIMIT_EXCEEDED",) or nodes >= options.node_limit
    )
    elapsed = time.perf_counter() - started
    values = np.asarray(result["x"], dtype=float).ravel()
    if not bool(stats.get("success", False)) or not np.all(np.isfinite(values)):
        return MinlpOutcome(
            False, status, f"bonmin: {status}", (), (), math.nan, nodes, nlps, limit_hit, elapsed, build_time
        )
    kinds, ends = _sequence(values, horizon, model, start, x_parts)
    return MinlpOutcome(
        True, status, f"bonmin: {status}", kinds, ends, float(np.asarray(result["f"]).ravel()[0]), nodes, nlps,
        limit_hit, elapsed, build_time,
    )


def _sequence(
    values: np.ndarray, horizon: int, model: KinematicModel, start: FingerState, parts: list[Any]
) -> tuple[tuple[SegmentKind, ...], tuple[float, ...]]:
    """The mode sequence of bonmin's solution (empty slots dropped, equal neighbours merged)
    and each slide's end, with the rolls shifting the state as the model says."""
    named = {str(p): float(v) for p, v in zip(parts, values)}
    kinds: list[SegmentKind] = []
    ends: list[float] = []
    state = start
    for h in range(horizon):
        du, dv = named[f"u{h}"], named[f"v{h}"]
        kind: SegmentKind | None = None
        value = 0.0
        if named[f"y{h}"] > 0.5 and abs(du) > EMPTY_SLIDE_M:
            state = FingerState(state.d_left_m, state.d_right_m + du, state.quarter_turns)
            kind, value = SegmentKind.SLIDE_RIGHT, state.d_right_m
        elif named[f"y{h}"] <= 0.5 and abs(dv) > EMPTY_SLIDE_M:
            state = FingerState(state.d_left_m + dv, state.d_right_m, state.quarter_turns)
            kind, value = SegmentKind.SLIDE_LEFT, state.d_left_m
        if kind is not None:
            if kinds and kinds[-1] is kind:
                ends[-1] = value
            else:
                kinds.append(kind)
                ends.append(value)
        if h < horizon - 1:
            for name, roll in ((f"rp{h}", SegmentKind.ROLL_CCW), (f"rm{h}", SegmentKind.ROLL_CW)):
                if named[name] > 0.5:
                    kinds.append(roll)
                    state = model.roll_end(state, ccw=roll is SegmentKind.ROLL_CCW)
    return tuple(kinds), tuple(ends)


def _no_solution(message: str, started: float, build_time: float) -> MinlpOutcome:
    return MinlpOutcome(False, "not_solved", message, (), (), math.nan, 0, 0, False, time.perf_counter() - started,
                        build_time)
