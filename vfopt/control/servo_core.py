"""The servo's view of the hand: the believed model, the camera, the goal; measuring and sizing slides.

:class:`ServoCore` turns one detected marker into a :class:`~vfopt.control.servo_state.Measurement`
(the finger state the measured pose gives on the chain the object sits on, believed model),
puts targets where the object will be compared with them, and sizes the slides the law
and the recoveries ask for: :meth:`ServoCore.slide_toward` (one IBVS step, eq. 13 and the
slide selection of :mod:`vfopt.control.slides`) and :meth:`ServoCore.slide_to` (the whole
way to a sliding coordinate along one chain). Pure: memoised results of its fixed data
only.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, TypeVar

import numpy as np

from vfopt.backends import Finger, Observation
from vfopt.control.base import goal_configuration
from vfopt.control.estimate import pad_residuals, told_pad
from vfopt.control.motion import Motion, MotionSettings, driver_of, opening_sign, slide_action
from vfopt.control.servo_params import IbvsParams
from vfopt.control.servo_state import RESEAT_LANDING_PRIOR_M, Measurement, Target, bias_between
from vfopt.control.slides import (
    JOINT_EDGE_RAD,
    JOINT_MARGIN_RAD,
    TRAVEL_EDGE_M,
    TRAVEL_MARGIN_M,
    ChainAt,
    SlideChoice,
    chains_at,
    clamp_to_travel,
    first_alone,
    first_creep_clear,
    inside_limits,
    quarter_turns_from,
    select_slide,
    slide_ends,
    sliding_d,
)
from vfopt.errors import InfeasibleStateError
from vfopt.model import SLIDING_MODES, Configuration, FingerState, KinematicModel, Mode, kinematics
from vfopt.model.state import ObjectPose

if TYPE_CHECKING:
    from vfopt.model.kinematics import ChainArrays
    from vfopt.problem import Problem
    from vfopt.vision.camera import Camera
    from vfopt.vision.detect import MarkerObservation
    from vfopt.vision.markers import MarkerLayout

PROBE_RAD = math.radians(2.0)
"""How far :meth:`ServoCore.seat_probe` opens a finger to tell which pad the object is flush on."""
SEAT_EVIDENCE_RAD = math.radians(0.5)
"""At the start the object is judged flush on the right pad (the slide-on-left chain) only if that
chain fits the encoders this much better than the other (:meth:`ServoCore.infer_seat`)."""
_FRACTIONS = np.linspace(1.0, 0.05, 20)
""":meth:`ServoCore.slide_to`'s tries: the whole way, then shorter (built once, read-only)."""
_FRACTIONS.setflags(write=False)
_T = TypeVar("_T")


@dataclass(frozen=True, slots=True)
class ServoCore:
    """The believed model, the camera, the goal and the parameters; pure helpers."""

    model: KinematicModel
    goal: Configuration
    camera: Camera
    layout: MarkerLayout
    params: IbvsParams
    settings: MotionSettings
    tolerance_m: float
    interaction: np.ndarray = field(init=False, repr=False)
    interaction_pinv: np.ndarray = field(init=False, repr=False)
    _memo: dict[tuple[object, ...], object] = field(init=False, repr=False, compare=False)
    goal_target: Target = field(init=False, repr=False, compare=False)
    """The goal as a target: its state, on its chain, within ``tolerance_m`` (made once: a decision asks
    for it some five times)."""

    def __post_init__(self) -> None:
        from vfopt.vision.features import interaction_matrix

        interaction = interaction_matrix(self.camera)
        object.__setattr__(self, "interaction", interaction)
        object.__setattr__(self, "interaction_pinv", np.linalg.pinv(interaction))
        object.__setattr__(self, "_memo", {})
        object.__setattr__(self, "goal_target", Target(self.goal.state, self.goal.mode, self.tolerance_m))

    # -- measuring -------------------------------------------------------------------
    def features_of(self, pose: ObjectPose) -> np.ndarray:
        """The features the marker shows with the object at ``pose`` (memoised: targets recur)."""
        key = ("features", pose)
        found = self._memo.get(key)
        if found is None:
            from vfopt.vision.features import desired_features

            found = desired_features(self.camera, self.layout, pose)
            self._remember(key, found)
        assert isinstance(found, np.ndarray)
        return found

    def memoised(self, key: tuple[object, ...], compute: Callable[[], _T]) -> _T:
        """``compute()``, memoised under ``key``: for a pure function of the core's fixed data (its model and
        goal), as :meth:`features_of` and :meth:`pose_on` are."""
        if key in self._memo:
            return self._memo[key]  # type: ignore[return-value]
        value = compute()
        self._remember(key, value)
        return value

    def _remember(self, key: tuple[object, ...], value: object) -> None:
        """Memoise a pure function of the core's fixed data (bounded: cleared when large)."""
        if len(self._memo) > 4096:
            self._memo.clear()
        self._memo[key] = value

    def measure(self, marker: MarkerObservation, obs: Observation, seat: Mode) -> Measurement:
        pose = marker.pose
        sticking = obs.theta_left_rad if seat is Mode.SLIDE_RIGHT else obs.theta_right_rad
        k = quarter_turns_from(pose.yaw_rad, sticking)
        estimate: FingerState | None
        try:
            estimate = self.model.state_from_position(pose.x_m, pose.y_m, k, seat, within_travel=False)
        except InfeasibleStateError:
            estimate = None
        unclamped = None
        if estimate is not None:  # a contact a little beyond the modelled travel (the pads are longer)
            estimate, unclamped = clamp_to_travel(self.model.hand, estimate)  # counts as at its end
        return Measurement(obs.t_s, pose, np.asarray(marker.features, dtype=float), k, seat, estimate,
                           obs.theta_left_rad, obs.theta_right_rad, unclamped=unclamped)

    def infer_seat(self, marker: MarkerObservation, obs: Observation) -> Mode:
        """The chain the object sits on, judged from one frame (see :meth:`seat_guess`)."""
        return self.seat_guess(marker, obs)[0]

    def seat_probe(self, m: Measurement) -> Motion | None:
        """A move that tells which pad the object is flush on, where the angles did not tell and a wrong
        guess would re-seat it into a limit (see :meth:`seat_guess`); None where none is safe.

        With both surfaces high, opening the right finger rolls the object CCW if it is
        flush on the left pad (the slide-on-right chain) and is blocked otherwise; opening
        the left one rolls it CW if flush on the right pad. The probe opens a finger by
        :data:`PROBE_RAD` where the believed model lets that roll start at the state the
        pose gives on its chain (and the finger stays inside its joint limit); whether the
        finger moved says the seat (:meth:`~vfopt.control.servo.Servo.poll`). The roll of a
        couple of degrees falls back at the next friction switch.
        """
        from vfopt.model.roll import roll_feasible

        hand = self.model.hand
        for driver in (Finger.RIGHT, Finger.LEFT):
            ccw = driver is Finger.RIGHT
            chain = Mode.SLIDE_RIGHT if ccw else Mode.SLIDE_LEFT
            limits = hand.left_range if driver is Finger.LEFT else hand.right_range
            theta = m.theta_left_rad if driver is Finger.LEFT else m.theta_right_rad
            opened = theta + opening_sign(driver) * PROBE_RAD
            if not limits.min_rad + JOINT_MARGIN_RAD <= opened <= limits.max_rad - JOINT_MARGIN_RAD:
                continue
            pose = m.pose
            try:
                state = self.model.state_from_position(pose.x_m, pose.y_m, m.quarter_turns, chain, within_travel=False)
            except InfeasibleStateError:
                continue
            if bool(np.all(roll_feasible(hand, self.model.obj, ccw, np.array([state.d_left_m]),
                                         np.array([state.d_right_m]), state.quarter_turns))):
                return Motion(Mode.ROTATE, driver, delta_rad=opening_sign(driver) * PROBE_RAD)
        return None

    def seat_guess(self, marker: MarkerObservation, obs: Observation) -> tuple[Mode, bool]:
        """The chain the object sits on, judged from one frame, and whether a wrong guess is harmless.

        First the yaw, which needs no model: flush on a pad, it is that finger's angle - 90 deg
        + k 90 deg (:func:`~vfopt.control.estimate.pad_residuals`). Where it fits one pad's finger
        and not the other's (:func:`~vfopt.control.estimate.told_pad`), that is the seat, sure.
        Set N's pair 28 (case 27, 0-based; session 8) started flush on the right pad, the yaw
        0.3 deg from the right finger's angle and 6.8 deg from the left's; with the believed 2.0 cm object (2.5 cm
        true) the chains' angles did not tell, no probe was safe, and the usual guess re-seated
        the object into the right finger's joint limit at the first friction command, for every
        servo controller (the paper's servo too: it guesses the seat the same way).

        Else the slide-on-left chain (flush on the right pad) if its finger angles, at the state
        the measured pose gives on it (believed model), fit the encoders :data:`SEAT_EVIDENCE_RAD` better than the
        slide-on-right chain's; else the slide-on-right chain.

        The two chains put the same pose at angles a re-seat apart (a few degrees); the
        servo cannot know where a hand was left, and guessing wrong re-seats the object at
        the first friction command (random100-83 ran into a joint limit that way). Where the
        angles do not tell, the guess is the chain a wrong guess re-seats the object onto
        safely (:func:`chains_at` from the other chain, with the prior landing spread, else
        without it), where only one is; else the slide-on-right chain (Table II task 3 pair 6
        of set A under ``--faults hardware`` started flush on the right pad, and the
        left-pad guess re-seated it into a joint limit). The guess is sure where the angles
        tell and a wrong guess would be harmless, where only one guess is harmless, or where
        both are; elsewhere the servo probes (:meth:`seat_probe`).
        """
        told = told_pad(pad_residuals(marker.pose.yaw_rad, obs.theta_left_rad, obs.theta_right_rad))
        if told is not None:
            return told, True  # the yaw tells, whatever the object's size
        gaps, harmless = {}, {}
        encoder = (obs.theta_left_rad, obs.theta_right_rad)
        for chain in SLIDING_MODES:
            estimate = self.measure(marker, obs, chain).estimate
            if estimate is None:  # (a measured state may lie a little beyond the travel: still a candidate)
                continue
            believed = self.model.chain(estimate, chain)
            gaps[chain] = max(abs(obs.theta_left_rad - float(believed.theta_left)),
                              abs(obs.theta_right_rad - float(believed.theta_right)))
            # were the object on this chain, guessing the other one would re-seat it there at the first command
            other = Mode.SLIDE_LEFT if chain is Mode.SLIDE_RIGHT else Mode.SLIDE_RIGHT
            for landing in (RESEAT_LANDING_PRIOR_M, 0.0):  # with the landing spread, and without
                chains = chains_at(self.model, estimate, chain, encoder, landing_m=landing)
                harmless[(other, landing)] = other in chains and chains[other].reachable
        right, left = gaps.get(Mode.SLIDE_RIGHT, math.inf), gaps.get(Mode.SLIDE_LEFT, math.inf)
        # the angles tell; sure where being wrong would still be harmless (set E1 pair 27, session 6: the
        # angles said the right pad through a wrong object size, and the first command re-seated the
        # object from the left pad, 0.3 deg inside the left finger's limit, 8 deg beyond it)
        if left < right - SEAT_EVIDENCE_RAD:
            return Mode.SLIDE_LEFT, harmless.get((Mode.SLIDE_LEFT, 0.0), False)
        if right < left - SEAT_EVIDENCE_RAD:
            return Mode.SLIDE_RIGHT, harmless.get((Mode.SLIDE_RIGHT, 0.0), False)
        # the angles do not tell (a wrong object size blurs them by degrees): the guess whose being wrong is
        # harmless, where only one is; else the usual one (flush on the left pad)
        for landing in (RESEAT_LANDING_PRIOR_M, 0.0):  # (the first that tells them apart)
            safe_left = harmless.get((Mode.SLIDE_LEFT, landing), False)
            if safe_left != harmless.get((Mode.SLIDE_RIGHT, landing), False):
                return (Mode.SLIDE_LEFT if safe_left else Mode.SLIDE_RIGHT), True
        # either guess is harmless (sure enough), or neither is (then a probe tells: seat_probe)
        return Mode.SLIDE_RIGHT, bool(harmless.get((Mode.SLIDE_RIGHT, 0.0), False))

    def pose_on(self, state: FingerState, chain: Mode) -> ObjectPose | None:
        """The object's pose at ``state`` on ``chain`` (None where that chain is infeasible; memoised)."""
        key = ("pose", state, chain)
        if key in self._memo:
            return self._memo[key]  # type: ignore[return-value]
        pose = None
        if self.model.is_feasible(state, chain):
            pose = self.model.configuration(state, chain).object
        self._remember(key, pose)
        return pose

    def target_pose(
        self, target: Target, seat: Mode, jump_bias: tuple[float, float] = (0.0, 0.0)
    ) -> ObjectPose | None:
        """The target's pose to compare with an object sitting on ``seat``'s chain.

        For a target to be reached on another chain, the pose from which re-seating
        lands on it: the believed pose on ``seat``'s chain, less the learnt jump bias.
        """
        pose = self.pose_on(target.state, seat)
        if pose is None:
            if target.chain is None or target.chain is seat:
                return None
            return self.pose_on(target.state, target.chain)
        if target.chain is not None and target.chain is not seat:
            bx, by = bias_between(seat, target.chain, jump_bias)
            pose = ObjectPose(pose.x_m - bx, pose.y_m - by, pose.yaw_rad)
        return pose

    def final_pose(self, target: Target, seat: Mode) -> ObjectPose | None:
        """The target's pose on the chain it must be reached on."""
        return self.target_pose(target, target.chain or seat)

    # -- steps -----------------------------------------------------------------------
    def slide_toward(
        self,
        m: Measurement,
        target: Target,
        gain: float | None = None,
        switch_penalty: float | None = None,
        jump_bias: tuple[float, float] = (0.0, 0.0),
        rule: str | None = None,
    ) -> SlideChoice | None:
        """The IBVS position step toward ``target`` (eq. 13 and the slide selection).

        For each chain c the error is taken against the target's pose on c, with the
        object where re-seating onto c would put it (its measured features plus L times
        the believed re-seat jump): e_c = s + L jump_c - s*(target on c), and
        v_c = -lambda L^+ e_c.
        """
        if m.estimate is None:
            return None
        from vfopt.vision.features import feature_error

        gain = self.params.gain if gain is None else gain
        encoder = (m.theta_left_rad, m.theta_right_rad)
        chains = chains_at(self.model, m.estimate, m.seat, encoder, jump_bias, m.creep, m.reseat_spread_rad,
                           m.reseat_landing_m, m.beyond_travel_m)
        v_ref: dict[Mode, np.ndarray] = {}
        for mode, chain in chains.items():
            goal = self.target_pose(target, mode, jump_bias)
            if goal is None:
                continue
            error = feature_error(m.features, self.features_of(goal))
            error = error + self.interaction @ np.array([chain.jump[0], chain.jump[1], 0.0])
            v_ref[mode] = -gain * (self.interaction_pinv @ error)
        modes = tuple(mode for mode in target.modes if mode in v_ref)
        p = self.params
        penalty = p.switch_penalty if switch_penalty is None else switch_penalty
        return select_slide(self.model, m.estimate, m.seat, v_ref, modes=modes, switch_penalty=penalty,
                            max_step_m=p.max_step_m, min_step_m=p.min_step_m, chains=chains, encoder=encoder,
                            rule=p.step_rule if rule is None else rule, creep=m.creep,
                            creep_budget=m.creep_budget, contacts=m.contacts)

    def slide_motion(self, choice: SlideChoice) -> Motion:
        return Motion(choice.mode, choice.driver, delta_rad=choice.delta_driver_rad, action=choice.action)

    def _slide_ends_ok(self, m: Measurement, estimate: FingerState, mode: Mode, d: np.ndarray,
                       seat_chain: ChainAt, on_goal: bool) -> tuple[ChainArrays, np.ndarray]:
        """The believed chain where slides of ``mode`` from ``estimate`` to ``d`` end, and where those ends are
        feasible with the encoders plus the believed change :data:`JOINT_MARGIN_RAD` inside the joint limits
        (the first end, with ``on_goal``, :data:`JOINT_EDGE_RAD`)."""
        hand = self.model.hand
        ends, dl, dr = slide_ends(self.model, estimate, mode, d, m.creep)
        after_l = m.theta_left_rad + ends.theta_left - seat_chain.theta_left_rad
        after_r = m.theta_right_rad + ends.theta_right - seat_chain.theta_right_rad
        margin = np.full_like(d, JOINT_MARGIN_RAD)
        if on_goal:
            margin[0] = JOINT_EDGE_RAD
        return ends, kinematics.feasible(hand, ends, dl, dr) & inside_limits(hand, after_l, after_r, margin, margin)

    def slide_to(self, m: Measurement, state: FingerState, mode: Mode,
                 goal: bool = False) -> tuple[Motion, float] | None:
        """The slide of ``mode`` that takes the estimated finger state to ``state``'s sliding coordinate.

        The whole way in one move, through the believed model's chain (no linearisation:
        a planned slide can sweep a long arc), or as far toward it as the believed model
        and the encoders allow (1 deg inside the joint limits, 1 mm inside the travel),
        the sticking contact predicted to creep by the learnt slip (``m.creep``) and the
        end kept clear of the limits also with more (:func:`creep_clear`).
        With ``goal``, ``state`` is where the object must end, and the slide may end there
        even inside those margins (down to :data:`JOINT_EDGE_RAD` and
        :data:`TRAVEL_EDGE_M`). Returns (motion, the slide's length along the finger), or
        None where no part of it is possible (or the re-seat is out of reach, see
        :func:`chains_at`).
        """
        estimate = m.estimate
        if estimate is None:
            return None
        encoder = (m.theta_left_rad, m.theta_right_rad)
        chains = chains_at(self.model, estimate, m.seat, encoder, (0.0, 0.0), m.creep, m.reseat_spread_rad,
                           m.reseat_landing_m, m.beyond_travel_m)
        chain, seat_chain = chains.get(mode), chains.get(m.seat)
        if chain is None or not chain.reachable or seat_chain is None:
            return None
        hand = self.model.hand
        wanted = sliding_d(state, mode)
        low, high = hand.travel_min_m + TRAVEL_MARGIN_M, hand.travel_max_m - TRAVEL_MARGIN_M
        if goal:
            low = min(low, max(wanted, hand.travel_min_m + TRAVEL_EDGE_M))
            high = max(high, min(wanted, hand.travel_max_m - TRAVEL_EDGE_M))
        d0 = sliding_d(estimate, mode)
        whole = min(max(wanted, low), high) - d0
        if whole == 0.0:
            return None
        # the whole way if the believed model allows it, else as far as it does
        d = d0 + whole * _FRACTIONS
        on_goal = goal and d0 + whole == wanted  # the whole way ends on the goal itself
        budget_from = m.contacts or estimate
        # the slip budget; a slide onto the goal may end at the joint limit itself in the worst case
        budget = (m.creep, m.creep_budget, encoder, seat_chain, 0.0 if goal else JOINT_EDGE_RAD)
        # the whole way alone first (9 in 10 of these slides take it): where it passes, the twenty would give it
        alone = first_alone(self.model, estimate, budget_from, mode, d, m.creep, m.creep_budget, encoder,
                            seat_chain, JOINT_EDGE_RAD if on_goal else JOINT_MARGIN_RAD, budget[-1])
        if alone is not None and alone[2]:
            i = 0
            end = (alone[0], alone[1])
        else:
            ends, ok = self._slide_ends_ok(m, estimate, mode, d, seat_chain, on_goal)
            candidates = np.flatnonzero(ok)
            if alone is not None:  # the whole way's end is ok, its slip budget refused it: no need to look again
                candidates = candidates[candidates != 0]
            first = first_creep_clear(self.model, budget_from, mode, d, candidates, *budget)
            if first is None:
                return None
            i = first
            end = (float(ends.theta_left[i]), float(ends.theta_right[i]))
        delta_d = float(d[i]) - d0
        action = slide_action(mode, delta_d)
        driver = driver_of(action)
        begin_rad = chain.theta_left_rad if driver is Finger.LEFT else chain.theta_right_rad
        end_rad = end[0] if driver is Finger.LEFT else end[1]
        return Motion(mode, driver, delta_rad=end_rad - begin_rad, action=action), delta_d


def make_core(
    problem: Problem,
    params: IbvsParams | None = None,
    camera: Camera | None = None,
    layout: MarkerLayout | None = None,
    settings: MotionSettings | None = None,
) -> ServoCore:
    """A :class:`ServoCore` for ``problem``: its believed model and goal, the vision defaults."""
    from vfopt.vision.camera import Camera
    from vfopt.vision.markers import MarkerLayout

    params = params or IbvsParams()
    tolerance = params.tolerance_m if params.tolerance_m is not None else 0.5 * problem.tolerances.position_m
    return ServoCore(
        problem.model, goal_configuration(problem), camera or Camera(), layout or MarkerLayout(), params,
        settings or MotionSettings(), tolerance,
    )

