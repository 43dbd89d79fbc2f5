"""The orientation strategy: where the servo rolls to fix a label error (paper section V-A).

"First move the system towards an extreme position (the leftmost for an anti-clockwise
rotation, the rightmost for a clockwise one), then rotate." :class:`RollStaging` knows
where rolls fit in the believed model (the states deep inside its roll-feasible region,
computed once) and makes a roll's motion; :func:`orientation_step` picks the roll's
direction for a label error and either rolls, where ``IbvsParams.roll_at`` lets it start,
or makes one move toward where it should (a slide toward the staging state, through the
same slide selection as the position law).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from vfopt.backends import Finger
from vfopt.control.base import Verdict
from vfopt.control.motion import Motion, driver_of, opening_sign, roll_seat
from vfopt.control.recovery import dead_end, escape_motion, sliding_back
from vfopt.control.servo_core import ServoCore
from vfopt.control.servo_params import IbvsParams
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
from vfopt.control.slides import (
    RESEAT_LANDING_SIGMAS,
    RESEAT_TRAVEL_SLACK_M,
    clamp_to_travel,
    landing_margins,
    reseat_safe,
    slides_reach,
)
from vfopt.frozen import replace
from vfopt.model import Action, FingerState, KinematicModel, Mode, kinematics
from vfopt.model.roll import roll_feasible, roll_feasible_everywhere

STAGING_STEP_M = 0.002
"""Grid step of the precomputed roll-staging states."""
CLEARANCE_FALLBACKS = ((1.0, STAGING_STEP_M), (1.0, 0.001), (0.5, 0.001), (0.25, 0.001))
"""(fraction of ``IbvsParams.roll_clearance_m``, grid step) tried in turn for the staging grid."""
ROLL_LANDING_SIGMAS = 1.5
"""A roll that starts on the other pad first re-seats the object onto the roll's seat, and that
re-seat lands the contacts a couple of millimetres off at random. It is made only where both
fingers, on the roll's seat, keep the margin of a slide's re-seat
(:func:`~vfopt.control.slides.reseat_safe`) from their joint limits, with this many landing
sigmas (the learnt landing spread times :func:`~vfopt.control.slides.landing_gradients`)
instead of :data:`~vfopt.control.slides.RESEAT_LANDING_SIGMAS`. Set F (session 6):
hybrid rolled from plan roll starts 6.7 deg (1.45 landing sigmas) from the left finger's limit,
and 3 of 30 runs ended there at the joint limit; the staging grid of a 2.5 cm cube keeps
8.7 deg (1.9 sigmas), so a slide re-seat's 2 sigmas would leave no roll at all."""


@dataclass(frozen=True, slots=True)
class RollStaging:
    """Where rolls fit in the believed ``model``, and the roll's motion.

    ``grids`` holds, per (ccw, label parity), the states deep inside the believed
    roll-feasible region (:func:`staging_states`, twice ``params.roll_clearance_m``
    deep) that slides can reach (1 mm inside the travel), computed on first use (:meth:`grid`). A larger
    object has a smaller region (a 2.5 cm cube's is a dozen states of that grid, a
    2.56 cm one's none): where the grid is empty, it is taken on a finer grid and with
    less clearance (:data:`CLEARANCE_FALLBACKS`), and ``clearances`` says what each key
    got; :meth:`roll_robust` asks a roll start for that clearance.
    """

    model: KinematicModel
    params: IbvsParams
    grids: dict[tuple[bool, int], np.ndarray] = field(init=False, repr=False)
    clearances: dict[tuple[bool, int], float] = field(init=False, repr=False)
    _memo: dict[tuple[object, ...], FingerState | None] = field(init=False, repr=False, compare=False)

    def __post_init__(self) -> None:
        object.__setattr__(self, "grids", {})
        object.__setattr__(self, "clearances", {})
        object.__setattr__(self, "_memo", {})

    def grid(self, ccw: bool, quarter_turns: int) -> np.ndarray:
        """The staging states of (``ccw``, the label's parity), computed on first use and kept.

        Lazily: a servo is made anew for every adapted model (:mod:`vfopt.control.adapt`), and
        all four grids took 42-68 ms, inside a decision step, where most runs use one or two.
        """
        key = (ccw, quarter_turns % 2)
        if key not in self.grids:
            hand = self.model.hand
            for fraction, step in CLEARANCE_FALLBACKS:
                clearance = fraction * self.params.roll_clearance_m
                grid = staging_states(self.model, ccw, key[1], 2.0 * clearance, step)
                grid = grid[np.all(slides_reach(hand, grid), axis=1)]
                if len(grid):
                    break
            self.grids[key], self.clearances[key] = grid, clearance
        return self.grids[key]

    def clearance(self, ccw: bool, quarter_turns: int) -> float:
        """The clearance the grid of (``ccw``, the label's parity) got (see :data:`CLEARANCE_FALLBACKS`)."""
        self.grid(ccw, quarter_turns)
        return self.clearances[(ccw, quarter_turns % 2)]

    def _remember(self, key: tuple[object, ...], value: FingerState | None) -> None:
        if len(self._memo) > 4096:
            self._memo.clear()
        self._memo[key] = value

    def roll_ready(self, m: Measurement, ccw: bool) -> bool:
        """Whether the believed model lets the roll start here, with the clearance around, and no contact is
        measured beyond the finger travel by more than RESEAT_TRAVEL_SLACK_M (the roll's end re-seats the
        object there: set E1's pair 22 rolled from d_R = 13.33 cm and fell off the right pad)."""
        return (m.estimate is not None and m.beyond_travel_m <= RESEAT_TRAVEL_SLACK_M
                and self.roll_robust(m.estimate, ccw) and self.reseat_fits(m, ccw))

    def reseat_fits(self, m: Measurement, ccw: bool, at: FingerState | None = None) -> bool:
        """Whether the roll's re-seat onto its seat keeps the fingers inside their joint limits
        (:data:`ROLL_LANDING_SIGMAS`), made from ``at`` (default: here); True where the object
        already sits on the roll's seat. The angles after it are predicted as the encoders plus
        the believed change (as for a slide's re-seat, :func:`~vfopt.control.slides.chains_at`)."""
        if m.seat is roll_seat(ccw) or m.estimate is None:
            return m.estimate is not None
        here = at or clamp_to_travel(self.model.hand, m.estimate)[0]
        return bool(self._reseat_fit(np.array([[here.d_left_m, here.d_right_m]]), m, ccw)[0])

    def _reseat_fit(self, d: np.ndarray, m: Measurement, ccw: bool) -> np.ndarray:
        """Per row (d_L, d_R) of ``d``: whether the roll's re-seat fits there (see :meth:`reseat_fits`), the
        fingers predicted as the believed angles on the roll's seat plus the offset of the encoders from the
        believed angles on ``m``'s seat, at ``m``'s estimate (clipped into the travel)."""
        assert m.estimate is not None
        hand, obj, seat = self.model.hand, self.model.obj, roll_seat(ccw)
        estimate, _ = clamp_to_travel(hand, m.estimate)
        offset = m.encoder_offset(self.model.chain(estimate, m.seat))
        dl, dr, k = d[:, 0], d[:, 1], estimate.quarter_turns
        on_seat = kinematics.chain(hand, obj, seat, dl, dr, k)
        # the slide re-seat's rule (slides.reseat_safe), with the roll's landing sigmas, and no believed
        # change to be unsure of (the margin is on the roll seat's own angles: from and to are the same)
        landing = landing_margins(self.model, seat, dl, dr, k,
                                  ROLL_LANDING_SIGMAS / RESEAT_LANDING_SIGMAS * m.reseat_landing_m)
        return on_seat.closes & reseat_safe(hand, on_seat.theta_left, on_seat.theta_right, on_seat.theta_left,
                                            on_seat.theta_right, offset, m.reseat_spread_rad, landing)

    def roll_motion(self, m: Measurement, ccw: bool) -> Motion:
        """The roll: its driver opened past the believed end angle, relative to where it is now."""
        seat = roll_seat(ccw)
        assert m.estimate is not None
        # roll_robust judged the estimate clipped into the finger travel (a measured state can
        # lie a little beyond it); plan the roll from that same clipped state.
        estimate, _ = clamp_to_travel(self.model.hand, m.estimate)
        action = Action.ROTATE_CCW if ccw else Action.ROTATE_CW
        driver = driver_of(action)
        start = self.model.configuration(estimate, seat)
        end = self.model.roll_path(estimate, ccw)[-1]
        begin_rad = start.theta_left_rad if driver is Finger.LEFT else start.theta_right_rad
        end_rad = end.theta_left_rad if driver is Finger.LEFT else end.theta_right_rad
        delta = end_rad - begin_rad + opening_sign(driver) * self.params.roll_margin_rad
        return Motion(Mode.ROTATE, driver, delta_rad=delta, seat=seat, action=action)

    def staging(self, m: Measurement, ccw: bool) -> FingerState | None:
        """Where IBVS stages a roll: the paper's extreme position (section V-A).

        "First move the system towards an extreme position (the leftmost for an
        anti-clockwise rotation, the rightmost for a clockwise one), then rotate": the
        leftmost (for CCW, in the gripper frame) or rightmost (CW) object position among
        the states deep inside the believed roll-feasible region (see
        :func:`staging_states`). With ``IbvsParams.roll_at`` = ``"nearest"`` it is the
        nearest such state instead.
        """
        if m.estimate is None:
            return None
        state = replace(m.estimate, quarter_turns=m.quarter_turns)
        if self.params.roll_at == "nearest":
            return self.staging_near(state, ccw)
        key = ("extreme", ccw, state.quarter_turns % 4)
        if key not in self._memo:
            grid = self.grid(ccw, state.quarter_turns)
            found = None
            if len(grid):
                seat = roll_seat(ccw)
                sol = kinematics.chain(self.model.hand, self.model.obj, seat, grid[:, 0], grid[:, 1],
                                       state.quarter_turns)
                i = int(np.argmin(sol.x) if ccw else np.argmax(sol.x))
                found = FingerState(float(grid[i, 0]), float(grid[i, 1]), state.quarter_turns)
            self._remember(key, found)
        return self._memo[key]

    def staging_near(self, state: FingerState, ccw: bool) -> FingerState | None:
        """The staging state (see :meth:`staging`) nearest to ``state`` in |dd_L| + |dd_R|."""
        grid = self.grid(ccw, state.quarter_turns)
        if len(grid) == 0:
            return None
        return _nearest(grid, state)

    def robust_roll_start(self, state: FingerState, ccw: bool, m: Measurement | None = None) -> FingerState | None:
        """``state`` if a roll starts robustly there (:meth:`roll_robust`) and slides can take the
        object there, else the nearest staging state. With the measurement ``m`` of an object on the
        other pad, the roll's re-seat must also fit there (:meth:`reseat_fits`), else the nearest
        staging state where it does (the nearest of all where none does).

        Memoised without ``m``: hybrid asks it for the plan's roll start at every step of the approach.
        """
        key = ("robust start", state, ccw)
        if key not in self._memo:
            d = np.array([state.d_left_m, state.d_right_m])
            robust = bool(np.all(slides_reach(self.model.hand, d))) and self.roll_robust(state, ccw)
            self._remember(key, state if robust else self.staging_near(state, ccw))
        start = self._memo[key]
        if m is None or start is None or m.seat is roll_seat(ccw) or self.reseat_fits(m, ccw, start):
            return start
        grid = self.grid(ccw, state.quarter_turns)
        fits = grid[self._reseat_fit(grid, m, ccw)] if len(grid) else grid
        if len(fits) == 0:
            return start
        return _nearest(fits, state)

    def as_extreme(self, m: Measurement, staging: FingerState, ccw: bool) -> bool:
        """Whether the object is at least as far left (CCW) or right (CW) as the ``staging`` state, less
        ``IbvsParams.extreme_tolerance_m``: both poses on the roll's seat (believed model), where the roll
        starts (a roll from the other pad re-seats the object onto it first).

        The paper's extreme position is the leftmost (rightmost) place where the roll fits, and the
        staging state is only the extreme of a grid deep inside the believed roll-feasible region: an
        object as far out that way, away from that state across the grasp, is at the extreme too (set F
        pair 12, session 9: the roll fitted 9 mm from that state with the object as far right as it, and
        the approach went on toward it until it stalled 2.3 cm away).
        """
        if m.estimate is None:
            return False
        seat = roll_seat(ccw)
        here = self.model.chain(clamp_to_travel(self.model.hand, m.estimate)[0], seat)
        there = self.model.chain(staging, seat)
        if not (bool(here.closes) and bool(there.closes)):
            return False
        tolerance = self.params.extreme_tolerance_m
        return bool(here.x <= there.x + tolerance) if ccw else bool(here.x >= there.x - tolerance)

    def roll_robust(self, state: FingerState, ccw: bool) -> bool:
        """Whether the believed model lets a roll start at ``state`` and within the clearance around it.

        The clearance is checked only within the finger travel (no state beyond it is ever a start).
        """
        c = self.clearance(ccw, state.quarter_turns)
        hand = self.model.hand
        dl = np.clip(state.d_left_m + np.array([0.0, c, -c, 0.0, 0.0]), hand.travel_min_m, hand.travel_max_m)
        dr = np.clip(state.d_right_m + np.array([0.0, 0.0, 0.0, c, -c]), hand.travel_min_m, hand.travel_max_m)
        return roll_feasible_everywhere(hand, self.model.obj, ccw, dl, dr, state.quarter_turns)



def _nearest(grid: np.ndarray, state: FingerState) -> FingerState:
    """The row (d_L, d_R) of ``grid`` nearest to ``state`` in |dd_L| + |dd_R|, with ``state``'s label."""
    cost = np.abs(grid[:, 0] - state.d_left_m) + np.abs(grid[:, 1] - state.d_right_m)
    best = grid[int(np.argmin(cost))]
    return FingerState(float(best[0]), float(best[1]), state.quarter_turns)


def staging_states(model: KinematicModel, ccw: bool, quarter_turns: int, clearance_m: float,
                   step_m: float = 0.001) -> np.ndarray:
    """(n, 2) finger states (d_L, d_R) on a grid where a roll is feasible also ``clearance_m`` around."""
    hand = model.hand
    d = np.arange(hand.travel_min_m, hand.travel_max_m + 1e-9, step_m)
    grid_l, grid_r = np.meshgrid(d, d, indexing="ij")
    ok = roll_feasible(hand, model.obj, ccw, grid_l, grid_r, quarter_turns)
    if ok.any():  # the seat's chain only where the roll fits (a tenth of the grid; state by state the same doubles)
        sol = kinematics.chain(hand, model.obj, roll_seat(ccw), grid_l[ok], grid_r[ok], quarter_turns)
        ok[ok] = kinematics.feasible(hand, sol, grid_l[ok], grid_r[ok])
    return cleared_states(ok, d, clearance_m, step_m)


def cleared_states(ok: np.ndarray, d: np.ndarray, clearance_m: float, step_m: float) -> np.ndarray:
    """(n, 2) states (d_L, d_R) of the square grid ``d`` x ``d`` where ``ok`` holds, and within ``clearance_m``
    of them along each axis (``ok`` eroded by that many ``step_m`` cells; beyond the grid counts as not ok)."""
    r = max(1, math.ceil(clearance_m / step_m - 1e-9))
    eroded = ok.copy()
    for shift in range(1, r + 1):
        for axis in (0, 1):
            for sign in (1, -1):
                moved = np.roll(ok, sign * shift, axis=axis)
                edge = [slice(None), slice(None)]
                edge[axis] = slice(0, shift) if sign > 0 else slice(-shift, None)
                moved[tuple(edge)] = False
                eroded &= moved
    idx = np.argwhere(eroded)
    return np.stack([d[idx[:, 0]], d[idx[:, 1]]], axis=-1) if len(idx) else np.zeros((0, 2))


def orientation_step(core: ServoCore, rolls: RollStaging, state: ServoState, m: Measurement, k_error: int) -> Decision:
    """Fix a label error: toward the extreme position where the roll fits, then roll (section V-A)."""
    p = core.params
    if k_error == 2:
        distances = {}
        for ccw in (True, False):
            staging = rolls.staging(m, ccw)
            if staging is not None and m.estimate is not None:
                distances[ccw] = abs(staging.d_left_m - m.estimate.d_left_m) + abs(
                    staging.d_right_m - m.estimate.d_right_m)
        ccw = min(distances, key=distances.__getitem__) if distances else True
    else:
        ccw = k_error == 1
    if state.last_k == m.quarter_turns and state.rolled_last:
        state = replace(state, roll_attempts=state.roll_attempts + 1)
        if state.roll_attempts >= p.max_roll_attempts:
            return Decision.end(Verdict.NOT_REACHED, state, f"{state.roll_attempts} rolls did not change the label")
    return _toward_roll(core, rolls, replace(state, last_k=m.quarter_turns), m, ccw)


def _toward_roll(core: ServoCore, rolls: RollStaging, state: ServoState, m: Measurement, ccw: bool) -> Decision:
    """Roll if it may start here (by ``roll_at``), else one move toward where it should."""
    p = core.params
    abandoned = state.extreme_abandoned == (ccw, m.quarter_turns)
    staging = rolls.staging(m, ccw)
    if abandoned and m.estimate is not None:
        staging = rolls.staging_near(replace(m.estimate, quarter_turns=m.quarter_turns), ccw)
    if staging is None:
        if rolls.roll_ready(m, ccw):
            return Decision.move(replace(state, rolls=state.rolls + 1), rolls.roll_motion(m, ccw))
        return Decision.end(Verdict.NOT_REACHED, state,
                            f"no state where a {'ccw' if ccw else 'cw'} roll fits at label {m.quarter_turns}")
    target = Target(staging, None, p.roll_clearance_m, f"{'ccw' if ccw else 'cw'} roll's staging position")
    here = core.target_pose(target, m.seat)
    error = math.inf if here is None else m.pose.distance_to(here)
    state = track_progress(state, ("staging", ccw, m.quarter_turns, abandoned), error, p)
    # the paper rolls at the extreme position; "first-fit" and "nearest" as soon as the roll fits
    arrived = (p.roll_at != "extreme" or abandoned or error <= p.extreme_tolerance_m
               or (not p.paper and (state.iteration - state.best_iteration >= p.extreme_patience
                                    or rolls.as_extreme(m, staging, ccw))))
    if (arrived or stalled(state, p)) and rolls.roll_ready(m, ccw):
        return Decision.move(replace(state, rolls=state.rolls + 1), rolls.roll_motion(m, ccw))
    if stalled(state, p):
        if p.roll_at == "extreme" and not abandoned and not p.paper:
            # the extreme position is out of reach from here (the approach stalled where the
            # roll does not fit): roll at the nearest place where it fits instead
            return _toward_roll(core, rolls, replace(state, extreme_abandoned=(ccw, m.quarter_turns)), m, ccw)
        return stall_decision(state, error, target.label)
    choice = None
    if state.next_mode is not None:
        choice = core.slide_toward(m, replace(target, modes=(state.next_mode,)), jump_bias=state.jump_bias)
    state = replace(state, next_mode=None)
    if choice is None:
        choice = core.slide_toward(m, target, jump_bias=state.jump_bias)
    inside = None if choice is not None or p.paper else sliding_back(m)
    if inside is not None:  # a sliding contact measured beyond the travel: from its end
        choice = core.slide_toward(inside, target, jump_bias=state.jump_bias)
    if not p.paper and dead_end(core, m, choice, state.jump_bias):
        escape = escape_motion(core, m)
        if escape is not None:
            other = Mode.SLIDE_LEFT if m.seat is Mode.SLIDE_RIGHT else Mode.SLIDE_RIGHT
            return Decision.move(replace(state, prediction=None, next_mode=other), escape)
    if choice is None:
        if p.roll_at == "extreme" and not abandoned and not p.paper:
            # no slide leads to the extreme position from here: roll at the nearest place where it fits,
            # as where the approach stalls
            return _toward_roll(core, rolls, replace(state, extreme_abandoned=(ccw, m.quarter_turns)), m, ccw)
        return Decision.end(Verdict.STALLED, state, f"no slide moves the object toward the {target.label}")
    return Decision.move(expect(state, m, choice), core.slide_motion(choice))
