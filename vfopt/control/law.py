r"""The IBVS position law toward a target (paper section V-A, eq. 13).

One decision of :func:`position_step`: done (measured within the target's tolerance on
its chain), a re-seat onto the target's chain (when the object is where re-seating lands
on the target), or one slide: v_ref = -lambda L^+ e for each chain, and the slide whose
predicted velocity is closest (:meth:`~vfopt.control.servo_core.ServoCore.slide_toward`).
Away from the target the step follows ``IbvsParams.step_rule`` with
``switch_penalty``; within ``near_m`` the classic joint velocities with
``near_switch_penalty``. Where the law is stuck (a stall, or a dead end where the chain
it needs is out of reach) it hands over to the recoveries of
:mod:`vfopt.control.recovery`, unless the servo is the paper's (``IbvsParams.servo``).
"""

from __future__ import annotations

from vfopt.control.base import Verdict
from vfopt.control.motion import Motion
from vfopt.control.recovery import dead_end, escape_motion, route_motion, sliding_back
from vfopt.control.servo_core import ServoCore
from vfopt.control.servo_state import (
    Decision,
    Measurement,
    ServoState,
    Target,
    expect,
    stall_decision,
    stalled,
    track_progress,
)
from vfopt.control.slides import chains_at
from vfopt.frozen import replace
from vfopt.model import Mode


def position_step(core: ServoCore, state: ServoState, m: Measurement, target: Target,
                  gain: float | None = None) -> Decision:
    """Servo toward ``target`` (same label): done, re-seat onto its chain, or one slide."""
    p = core.params
    bias = state.jump_bias
    final = core.final_pose(target, m.seat)
    here = core.target_pose(target, m.seat, bias)
    if final is None or here is None:
        return Decision.end(Verdict.NOT_REACHED, state, f"the {target.label} is infeasible in the believed model")
    if m.pose.distance_to(final) <= target.tolerance_m and not m.predicted:  # (never on a prediction)
        distance = m.pose.distance_to(final) * 100
        return Decision.end(Verdict.REACHED, state, f"measured {distance:.3f} cm from the {target.label}")
    error = m.pose.distance_to(here)
    if target.chain is not None and target.chain is not m.seat and error <= target.tolerance_m and m.estimate:
        chains = chains_at(core.model, m.estimate, m.seat, (m.theta_left_rad, m.theta_right_rad), bias, m.creep,
                           m.reseat_spread_rad, m.reseat_landing_m, m.beyond_travel_m)
        if target.chain in chains and chains[target.chain].reachable:
            state = expect(state, m, reseat=(target.chain, chains[target.chain].jump))
            return Decision.move(state, Motion(target.chain, None))
    key = (target.label, state.goal_index)
    state = track_progress(state, (*key, state.routed == key), error, p)
    if stalled(state, p):
        route = None if state.routed == key or p.paper else route_motion(core, m, target)
        if route is None:
            return stall_decision(state, error, f"the {target.label}")
        # the greedy law made no progress: the route's order of slides, with a fresh stall window
        state = track_progress(replace(state, routed=key), (*key, True), error, p)
        return Decision.move(replace(state, prediction=None), route)
    near = error <= p.near_m
    penalty = p.near_switch_penalty if near else p.switch_penalty
    rule = "decompose" if near else p.step_rule
    if state.routed == key:  # once at a dead end, the route's order of slides, to the end
        route = route_motion(core, m, target)
        if route is not None:
            return Decision.move(replace(state, prediction=None), route)
    choice = None
    if state.next_mode is not None and state.next_mode in target.modes:
        choice = core.slide_toward(m, replace(target, modes=(state.next_mode,)), gain, penalty, bias, rule)
    state = replace(state, next_mode=None)
    if choice is None:
        choice = core.slide_toward(m, target, gain, penalty, bias, rule)
    inside = None if choice is not None or p.paper else sliding_back(m)
    if inside is not None:  # a sliding contact measured beyond the travel: from its end
        choice = core.slide_toward(inside, target, gain, penalty, bias, rule)
    if not p.paper and dead_end(core, m, choice, bias):
        route = route_motion(core, m, target)
        if route is not None:
            return Decision.move(replace(state, prediction=None, routed=key), route)
        escape = escape_motion(core, m)
        if escape is not None:
            other = Mode.SLIDE_LEFT if m.seat is Mode.SLIDE_RIGHT else Mode.SLIDE_RIGHT
            return Decision.move(replace(state, prediction=None, next_mode=other), escape)
    if choice is None:
        why = f"no slide of the believed model moves the object toward the {target.label}"
        return Decision.end(Verdict.STALLED, state, why)
    return Decision.move(expect(state, m, choice), core.slide_motion(choice))
