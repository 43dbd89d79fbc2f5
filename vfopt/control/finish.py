"""The last approach: onto the goal pose on whichever chain the object sits on.

Near the goal the servo's greedy law (:mod:`vfopt.control.law`) trades a slide on one chain
against a re-seat onto the other, and each re-seat lands a little off (the contacts settle
anew: on the paper's hand a couple of millimetres, at random). What a slide cannot remove is
the error of the sticking contact (the pose then misses the goal by about as much, whatever
the slide does). So the last approach makes every re-seat a try, on either chain:

- the goal pose has a finger state G_x on each chain x that closes there
  (:func:`goal_on`; where the object sits on x, the measured state is compared with G_x in
  the same model, so the comparison holds even with a wrong object size);
- if a slide along x, its sticking contact creeping by the learnt kappa on the way
  (:mod:`vfopt.control.slip`), ends within ``IbvsParams.finish_fraction`` of the servo's
  tolerance of the goal pose (:func:`nearest_end`), slide there;
- else (or where that slide is shorter than the smallest step) slide along x so that a
  re-seat onto the other chain y lands y's sticking coordinate (x's sliding one) on G_y's,
  less the creep the slide to G_y will add, and re-seat (where that re-seat would not be
  safe, at the nearest of :data:`AIM_OFFSETS_M` from there where it would);
- where the goal has no state on y (only x reaches it), re-seat onto y where the object is,
  and from y aim the re-seat back onto x as above: a try of two re-seats.

It takes over within ``IbvsParams.finish_m`` of the goal with the goal's label
(:data:`AFTER_TRY` times that after its first re-seat), while the model's object is the one
the frames show (:data:`TRUSTED_SIZE_M`), for up to :data:`FINISH_TRIES` re-seats, each of
which restarts the servo's stall window (a try is progress); elsewhere, or where the re-seat
is not available, the law decides. Not the paper's
(``IbvsParams.servo = "paper"`` turns it off).
"""

from __future__ import annotations

import numpy as np

from vfopt.control.motion import Motion
from vfopt.control.servo_core import ServoCore
from vfopt.control.servo_state import Decision, Measurement, ServoState
from vfopt.control.slides import chains_at, slide_ends, sliding_d, sticking_d, with_sliding_d
from vfopt.errors import InfeasibleStateError
from vfopt.frozen import replace
from vfopt.model import FingerState, Mode, kinematics
from vfopt.model.state import ObjectPose

TRUSTED_SIZE_M = 0.002
"""The last approach trusts the model's re-seats only while the object's size the frames show
(:mod:`vfopt.control.estimate`) is this close to the model's: with a wrong size the measured states on
the two chains disagree by millimetres, and the law, which learns that correction, does better."""
FINISH_TRIES = 30
"""Re-seats the last approach may try before it leaves the rest to the law."""
AFTER_TRY = 2.0
"""After its first re-seat the last approach keeps deciding this many times ``IbvsParams.finish_m``
from the goal: a re-seat onto the other chain lands the object where that chain's slide, not this
one's, reaches the goal, often further than ``finish_m`` (and the law, deciding there, spent the try)."""
AIM_OFFSETS_M = (0.0, -0.0005, 0.0005, -0.001, 0.001, -0.0015, 0.0015, -0.002, 0.002)
"""Where the re-seat that should land y's sticking contact on the goal's is not safe, the nearest of
these offsets from that aim where it is. With the landing's 2 mm spread a try aimed 1 mm off lands
within 0.5 mm of the goal's 0.88 times as often as one on it, 2 mm off 0.61 times; the law, which
decided there before, re-seats unaimed (near the goal, 147 of 308 decisions of set F's first 15
replan runs had found the aimed re-seat unsafe)."""
NEAREST_SPAN_M = 0.005
NEAREST_STEP_M = 0.0001
_OFFSETS = np.arange(-NEAREST_SPAN_M, NEAREST_SPAN_M + NEAREST_STEP_M / 2, NEAREST_STEP_M)


def finish_step(core: ServoCore, state: ServoState, m: Measurement) -> Decision | None:
    """The last approach's move from ``m`` (see the module docstring), or None where the law should decide."""
    p = core.params
    goal = core.goal_target
    e = m.estimate
    if p.paper or e is None or m.quarter_turns != goal.state.quarter_turns % 4:
        return None
    size = state.size
    trusted = size is not None and abs(size.width_m - core.model.obj.width_m) <= TRUSTED_SIZE_M
    if not trusted or state.finish_tries >= FINISH_TRIES:
        return None  # the model's object is not the one the frames show, or the tries are used up: the law
    pose = goal_pose(core)
    reach = p.finish_m if state.finish_tries == 0 else AFTER_TRY * p.finish_m
    if m.pose.distance_to(pose) > reach:
        return None
    x = m.seat
    y = Mode.SLIDE_LEFT if x is Mode.SLIDE_RIGHT else Mode.SLIDE_RIGHT
    g_x, g_y = goal_on(core, x), goal_on(core, y)
    if g_x is None and g_y is None:
        return None
    end = None if g_x is None else nearest_end(core, e, x, m.creep, pose, g_x)
    if end is not None and end[1] <= p.finish_fraction * goal.tolerance_m:
        step = core.slide_to(m, end[0], x, goal=True)
        if step is None:
            return None  # no part of the slide is possible: the law (and its routes) decide
        if abs(step[1]) >= p.min_step_m:
            return Decision.move(replace(state, prediction=None), step[0])
        # as near as a slide along x comes, and the goal not confirmed: a fresh try is the way on
    if g_y is None:
        # the goal is on this chain only: a try is a re-seat onto the other chain, here, and back
        # (from there, the branch below aims the re-seat back onto the goal's sticking coordinate)
        if not _reseat_ok(core, state, m, e, y):
            return None
        return _try(state, y)
    # y's sticking coordinate is x's sliding one; the slide along y to G_y will creep it by kappa
    best = sticking_d(g_y, y) - m.creep * (sliding_d(g_y, y) - sliding_d(e, y))
    here = _angles(core, e, x)  # (the same for every aim tried)
    safe = (d for d in (best + off for off in AIM_OFFSETS_M)
            if _reseat_ok(core, state, m, with_sliding_d(e, x, d, m.creep), y, here))
    aim = next(safe, None)
    if aim is None:
        return None  # no re-seat near where it should happen would be safe: the law (and its routes) decide
    if abs(sliding_d(e, x) - aim) >= p.min_step_m:
        step = core.slide_to(m, with_sliding_d(e, x, aim), x, goal=True)
        if step is None:
            return None
        return Decision.move(replace(state, prediction=None), step[0])
    return _try(state, y)


def _try(state: ServoState, chain: Mode) -> Decision:
    """A re-seat onto ``chain``, a fresh try: progress for the stall window, which the law gets afresh
    after a run of tries."""
    return Decision.move(replace(state, prediction=None, finish_tries=state.finish_tries + 1,
                                 best_iteration=state.iteration), Motion(chain, None))


def nearest_end(core: ServoCore, e: FingerState, chain: Mode, creep: float, pose: ObjectPose,
                near: FingerState) -> tuple[FingerState, float] | None:
    """Where a slide along ``chain`` from ``e`` comes nearest ``pose``, the sticking contact crept by
    ``creep`` times the slide (:mod:`vfopt.control.slip`), and how near: (the end state, the distance).

    The ends searched are within :data:`NEAREST_SPAN_M` of ``near``'s sliding coordinate (the goal
    on ``chain``), every :data:`NEAREST_STEP_M`; None where none of them closes.
    """
    d = sliding_d(near, chain) + _OFFSETS
    ends, dl, dr = slide_ends(core.model, e, chain, d, creep)
    ok = kinematics.feasible(core.model.hand, ends, dl, dr)
    miss = np.hypot(ends.x - pose.x_m, ends.y - pose.y_m)
    best = int(np.where(ok, miss, np.inf).argmin())
    if not ok[best] and not ok.any():  # (where one is feasible, the least is, but for a miss of inf)
        return None
    return FingerState(float(dl[best]), float(dr[best]), e.quarter_turns), float(miss[best])


def _angles(core: ServoCore, state: FingerState, chain: Mode) -> tuple[float, float]:
    """(theta_L, theta_R) of ``chain`` at ``state`` in the core's model: ``core.model.chain``'s doubles, as floats."""
    sol = kinematics.chain_floats(core.model.hand, core.model.obj, chain, state.d_left_m, state.d_right_m,
                                  state.quarter_turns)
    return sol[0], sol[1]


def _reseat_ok(core: ServoCore, state: ServoState, m: Measurement, at: FingerState, chain: Mode,
               here: tuple[float, float] | None = None) -> bool:
    """Whether re-seating onto ``chain`` at finger state ``at`` (on the seat's chain) will be safe, the
    encoders there predicted as now plus the believed change (:func:`vfopt.control.slides.chains_at`);
    ``here``: the seat's chain's (theta_L, theta_R) at the measured state, where the caller has them already."""
    e = m.estimate
    assert e is not None
    if not core.model.is_feasible(at, m.seat):
        return False
    if here is None:
        here = _angles(core, e, m.seat)
    then = _angles(core, at, m.seat)
    encoder = (m.theta_left_rad + then[0] - here[0], m.theta_right_rad + then[1] - here[1])
    chains = chains_at(core.model, at, m.seat, encoder, state.jump_bias, m.creep, m.reseat_spread_rad,
                       m.reseat_landing_m)
    return chain in chains and chains[chain].reachable


def goal_pose(core: ServoCore) -> ObjectPose:
    """The goal pose: the goal state on its chain, in the core's model (memoised in the core)."""
    return core.memoised(("finish goal pose",), lambda: _goal_pose(core))


def _goal_pose(core: ServoCore) -> ObjectPose:
    goal = core.goal_target
    pose = core.final_pose(goal, goal.chain or Mode.SLIDE_RIGHT)
    assert pose is not None
    return pose


def goal_on(core: ServoCore, chain: Mode) -> FingerState | None:
    """The finger state that puts the object at the goal pose on ``chain`` (the core's model), if feasible
    (memoised in the core: the last approach asks for both chains' every decision)."""
    return core.memoised(("finish goal on", chain), lambda: _goal_on(core, chain))


def _goal_on(core: ServoCore, chain: Mode) -> FingerState | None:
    pose = goal_pose(core)
    try:
        state = core.model.state_from_position(pose.x_m, pose.y_m, core.goal_target.state.quarter_turns, chain,
                                          within_travel=False)  # as before travel was checked there
    except InfeasibleStateError:
        return None
    return state if core.model.is_feasible(state, chain) else None
