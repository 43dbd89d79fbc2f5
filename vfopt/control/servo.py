"""The visual servo as one narrow interface: what IBVS, hybrid and replan are built on.

:class:`Servo` is the loop of paper section V-A and the moves a controller may ask of it.
A controller built on it is a ``decide(state, measurement) -> Decision`` function: the
servo runs the motion under way, waits for a frame exposed after it settled, measures the
marker (:meth:`Servo.poll`), and makes the motion the controller decided
(:meth:`Servo.act`); :meth:`Servo.tick` is the three in one. What ``decide`` may ask:

- :meth:`Servo.toward`: one step of the position law toward a target (:mod:`vfopt.control.law`);
- :meth:`Servo.fix_label`: one step of the orientation strategy (:mod:`vfopt.control.orientation`);
- :meth:`Servo.slide_to`, :meth:`Servo.escape`, :meth:`Servo.roll`: single moves (a planned
  slide the whole way, the escape of :mod:`vfopt.control.recovery`, a roll);
- :meth:`Servo.at_goal`, :meth:`Servo.count`, :meth:`Servo.track`: the goal test, the iteration
  cap and the stall window.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass
from typing import TYPE_CHECKING

from vfopt.backends import Finger, Observation
from vfopt.control.base import ControlOutput, Feedback, StepNote, Verdict
from vfopt.control.estimate import SizeEstimate
from vfopt.control.finish import finish_step
from vfopt.control.law import position_step
from vfopt.control.motion import Motion, MotionProgress, MotionSettings, advance, begin, hold
from vfopt.control.orientation import RollStaging, orientation_step
from vfopt.control.recovery import escape_motion
from vfopt.control.servo_core import ServoCore, make_core
from vfopt.control.servo_params import IbvsParams
from vfopt.control.servo_state import (
    Decision,
    Measurement,
    Phase,
    Seen,
    ServoState,
    Target,
    count_iteration,
    initial_state,
    learn_jump,
    learn_reseat,
    learn_slip,
    track_progress,
)
from vfopt.control.slides import JOINT_EDGE_RAD, RESEAT_LANDING_SIGMAS, SlideChoice, chains_at, clamp_to_travel
from vfopt.errors import InfeasibleStateError
from vfopt.frozen import replace
from vfopt.model import SLIDING_MODES, FingerState, HandGeometry, KinematicModel, Mode
from vfopt.model.state import ObjectPose

if TYPE_CHECKING:
    from vfopt.problem import Problem
    from vfopt.vision.camera import Camera
    from vfopt.vision.detect import MarkerObservation
    from vfopt.vision.markers import MarkerLayout

Decide = Callable[[ServoState, Measurement], Decision]
"""A servo controller's choice once a fresh measurement is in."""


@dataclass(frozen=True, slots=True)
class Fresh:
    """:meth:`Servo.poll`'s answer when a fresh measurement is in: decide on it, then :meth:`Servo.act`."""

    state: ServoState
    measurement: Measurement
    observation: Observation
    marker: MarkerObservation | None = None  # what it was measured from (None: predicted)


@dataclass(frozen=True, slots=True)
class Servo:
    """The servo loop and the moves it offers (build with :meth:`for_problem`)."""

    core: ServoCore
    rolls: RollStaging

    @classmethod
    def for_problem(
        cls,
        problem: Problem,
        params: IbvsParams | None = None,
        camera: Camera | None = None,
        layout: MarkerLayout | None = None,
        settings: MotionSettings | None = None,
    ) -> Servo:
        """The servo for ``problem``'s believed model and goal (vision defaults unless given)."""
        core = make_core(problem, params, camera, layout, settings)
        return cls(core, RollStaging(core.model, core.params))

    @property
    def params(self) -> IbvsParams:
        return self.core.params

    @property
    def model(self) -> KinematicModel:
        return self.core.model

    @property
    def goal(self) -> Target:
        """The problem's goal, on its chain, within the servo's tolerance."""
        return self.core.goal_target

    # -- the loop --------------------------------------------------------------------
    def start(self, feedback: Feedback) -> ServoState:
        return initial_state(feedback)

    def tick(self, state: ServoState, feedback: Feedback, decide: Decide) -> ControlOutput[ServoState]:
        """One period of the loop: run the move, or wait for a fresh frame, decide and act."""
        polled = self.poll(state, feedback)
        if isinstance(polled, ControlOutput):
            return polled
        return self.act(decide(polled.state, polled.measurement), polled)

    def poll(self, state: ServoState, feedback: Feedback) -> ControlOutput[ServoState] | Fresh:
        """Run the motion under way, or wait for a frame exposed after it settled and measure it.

        A :class:`ControlOutput` to send while there is nothing to decide (or a verdict:
        the time cap, no frame or no marker for too long); :class:`Fresh` when there is.
        """
        core = self.core
        obs = feedback.observation
        p = core.params
        if state.phase is Phase.MOVE:
            assert state.progress is not None
            command, progress = advance(state.progress, obs, core.model.hand, core.settings)
            if not progress.done:
                return ControlOutput(command, replace(state, progress=progress, commanded=progress.commanded))
            motion = progress.motion
            seat = state.seat
            if motion.mode in SLIDING_MODES:
                seat = motion.mode
            elif motion.seat is not None:
                seat = motion.seat  # a roll ends flush on the pad it started on
            if state.seat_unsure and motion.mode is Mode.ROTATE and motion.action is None:
                seat = _probed_seat(progress, obs)  # the probe's answer; it is no roll
                state = replace(state, seat_unsure=False, last_motion=None)
            state = replace(state, phase=Phase.MEASURE, progress=None, commanded=progress.commanded, seat=seat,
                            fresh_after_s=obs.t_s + p.settle_s, missed=0, last_frame_s=obs.t_s)
            state = learn_reseat(state, progress.reseat_jump)
            return ControlOutput(hold(state.commanded, capture=True), state)
        waiting = hold(state.commanded, capture=True)
        if obs.t_s - state.started_s > p.max_time_s:
            return ControlOutput(waiting, state, Verdict.NOT_REACHED,
                                 f"time cap of {p.max_time_s:g} s reached after {state.iteration} iterations")
        frame_t = obs.frame_t_s
        if frame_t is None or frame_t == state.seen_frame_s or frame_t < state.fresh_after_s:
            if obs.t_s - state.last_frame_s > p.frame_timeout_s:
                return ControlOutput(waiting, state, Verdict.LOST_MARKER,
                                     f"no camera frame for {p.frame_timeout_s:g} s")
            return ControlOutput(waiting, state)
        # (the fields of a frame seen in one copy of the state: a copy is some 4 us, a decision makes 5 to 10)
        if feedback.marker is None:
            missing = obs.t_s if state.missing_since_s is None else state.missing_since_s
            state = replace(state, seen_frame_s=frame_t, last_frame_s=obs.t_s, missing_since_s=missing)
            predicted = self.predict(state, obs)
            if predicted is not None:  # the next prediction starts from this one (one motion at a time)
                return Fresh(self._seen(state, predicted, obs), predicted, obs, None)
            state = replace(state, missed=state.missed + 1)
            if state.missed >= p.max_missed_frames:
                why = "the frame was lost" if obs.frame is None else "the marker was not detected"
                return ControlOutput(waiting, state, Verdict.LOST_MARKER,
                                     f"no marker in {state.missed} consecutive frames (last: {why})")
            return ControlOutput(waiting, state)
        state = replace(state, seen_frame_s=frame_t, last_frame_s=obs.t_s, missed=0, missing_since_s=None)
        if state.iteration == 0 and state.last_motion is None and not state.seat_probed:
            # nothing moved yet: which pad is the object on?
            seat, sure = core.seat_guess(feedback.marker, obs)
            state = replace(state, seat=seat, seat_unsure=not sure and not p.paper, seat_probed=True)
        measurement = core.measure(feedback.marker, obs, state.seat)
        if not p.paper:
            state, confirmed = self._confirm_goal(state, measurement)
            if not confirmed:  # wait for the next frame before believing this one (nor learning from it)
                return ControlOutput(waiting, state)
        size = state.size
        if not p.paper:  # what vfopt's servo learns: the re-seat jump's error, the slip, the re-seats' spread
            state = learn_slip(learn_jump(state, measurement), measurement)
            size = self.learn_size(state.size, measurement, state.last_motion is not None)
            measurement = replace(measurement, creep=state.slip.kappa, creep_budget=state.slip.budget,
                                  reseat_spread_rad=_quantized(state.reseat_spread_rad),
                                  reseat_landing_m=_quantized_m(state.reseat_landing_m))
        return Fresh(self._seen(state, measurement, obs, size=size), measurement, obs, feedback.marker)

    def _confirm_goal(self, state: ServoState, m: Measurement) -> tuple[ServoState, bool]:
        """Whether a frame that puts the object at the goal is confirmed by the one after it.

        The goal is reached on two fresh frames in a row within :data:`GOAL_CONFIRM_M` of each
        other, not on one: under occlusion a single frame can be millimetres off (set E1 with
        the 1 Hz / 1 s / 10 % occlusion, pair 17: one detection in 3.4 s of a hidden marker,
        3.1 mm and 3.8 deg off, said 0.15 mm from the goal, and replan ended there, 2.3 mm
        away). A frame that does not put it at the goal is decided on as before.
        """
        if self.at_goal(m) is None:
            return (state if state.goal_check is None else replace(state, goal_check=None)), True
        here = (m.pose.x_m, m.pose.y_m)
        first = state.goal_check
        if first is not None and math.hypot(here[0] - first[0], here[1] - first[1]) <= GOAL_CONFIRM_M:
            return replace(state, goal_check=None), True
        return replace(state, goal_check=here), False

    def _seen(self, state: ServoState, m: Measurement, obs: Observation, size: SizeEstimate | None = None
              ) -> ServoState:
        """``state`` with ``m`` as the last frame the marker was seen in (and the ``size`` estimate, if one)."""
        seen = Seen(obs.t_s, m.pose, m.quarter_turns, m.seat, obs.theta_left_rad, obs.theta_right_rad)
        return replace(state, seen=seen, size=state.size if size is None else size)

    def learn_size(self, size: SizeEstimate | None, m: Measurement, seat_known: bool = False) -> SizeEstimate:
        """``size`` (a fresh estimate of this servo's object, if None) with the frame ``m`` was measured in;
        ``seat_known``: ``m.seat`` is where a motion put the object, not the start's guess."""
        size = SizeEstimate(self.model.obj) if size is None else size
        pose = m.pose
        return size.update(self.model.hand, m.seat, pose.x_m, pose.y_m, pose.yaw_rad, m.quarter_turns,
                           m.theta_left_rad, m.theta_right_rad, seat_known)

    def predict(self, state: ServoState, obs: Observation) -> Measurement | None:
        """The measurement the encoders give while the marker is hidden, or None where there is none.

        For ``IbvsParams.predict_s`` from the first frame the servo wanted and found no
        marker in (and with no roll since the last frame it was seen in: a roll's end is
        the model's least certain prediction), the finger
        state is the one slid along the object's chain from the last frame's (seen, or
        predicted: one motion at a time) whose model angles, plus the encoder offsets of
        that frame (encoders minus the model's angles at the state its pose gave), best
        match the encoders now (:func:`state_from_angles`).
        """
        p = self.params
        seen = state.seen
        missing = state.missing_since_s
        if (p.paper or seen is None or missing is None or obs.t_s - missing > p.predict_s + 1e-9
                or state.rolled_last):
            return None
        model = self.core.model
        try:
            then = model.state_from_position(seen.pose.x_m, seen.pose.y_m, seen.quarter_turns, seen.seat,
                                          within_travel=False)  # as before travel was checked there
        except InfeasibleStateError:
            return None
        believed = model.chain(then, seen.seat)
        wanted = (obs.theta_left_rad - (seen.theta_left_rad - float(believed.theta_left)),
                  obs.theta_right_rad - (seen.theta_right_rad - float(believed.theta_right)))
        estimate = state_from_angles(model, state.seat, then, wanted, state.slip.kappa)
        if estimate is None:
            return None
        sol = model.chain(estimate, state.seat)  # (a state a little beyond the travel still has a pose)
        pose = ObjectPose(float(sol.x), float(sol.y), float(sol.yaw))
        estimate, unclamped = clamp_to_travel(model.hand, estimate)
        return Measurement(obs.t_s, pose, self.core.features_of(pose), estimate.quarter_turns % 4, state.seat,
                           estimate, obs.theta_left_rad, obs.theta_right_rad, state.slip.kappa, state.slip.budget,
                           predicted=True, reseat_spread_rad=_quantized(state.reseat_spread_rad),
                           reseat_landing_m=_quantized_m(state.reseat_landing_m), unclamped=unclamped)

    def act(self, decision: Decision, fresh: Fresh) -> ControlOutput[ServoState]:
        """Carry out ``decision`` taken on ``fresh``: end the run with its verdict, or begin its motion."""
        state = decision.state
        if decision.verdict is not None:
            note = StepNote(object_predicted=fresh.measurement.pose) if fresh.measurement.predicted else None
            return ControlOutput(hold(state.commanded), state, decision.verdict, decision.message, note)
        motion = decision.motion
        assert motion is not None
        m = fresh.measurement
        if m.predicted and (motion.is_roll or motion.mode is not state.seat):
            # on a prediction the servo only slides along the chain it sits on: a re-seat's or a roll's
            # safety rests on where the object is, and that waits for the marker
            return ControlOutput(hold(fresh.state.commanded, capture=True), fresh.state,
                                 note=StepNote(object_predicted=m.pose))
        if state.seat_unsure:  # the first move, where a wrong seat guess would re-seat into a limit
            probe = self.core.seat_probe(m)
            if probe is None:
                state = replace(state, seat_unsure=False)
            else:
                motion, state = probe, replace(state, prediction=None)
        expected, gradients = None, None
        if motion.mode in SLIDING_MODES and motion.mode is not state.seat and m.estimate is not None:
            chains = chains_at(self.model, m.estimate, m.seat, (m.theta_left_rad, m.theta_right_rad), state.jump_bias,
                               m.creep, m.reseat_spread_rad, m.reseat_landing_m, m.beyond_travel_m)
            here, there = chains.get(m.seat), chains.get(motion.mode)
            if here is not None and there is not None:  # what the re-seat should do to the fingers
                expected = (there.theta_left_rad - here.theta_left_rad, there.theta_right_rad - here.theta_right_rad)
                gradients = there.gradients
                if not self.params.paper and _reseat_first(self.model.hand, motion, m, expected, gradients):
                    motion = Motion(motion.mode, None, origin=motion.origin)
        progress = begin(motion, state.commanded, state.seat)
        slide_from = None
        if (motion.driver is not None and not motion.is_roll and motion.mode is state.seat and m.contacts is not None
                and not m.predicted):
            slide_from = (m.contacts, motion.mode)  # a slide on the seat's chain: it will teach the slip
        command, progress = advance(progress, fresh.observation, self.core.model.hand, self.core.settings)
        state = replace(state, phase=Phase.MOVE, progress=progress, commanded=progress.commanded, last_motion=motion,
                        slide_from=slide_from, reseat_expected=expected, reseat_gradients=gradients)
        note = StepNote(object_predicted=m.pose) if m.predicted else None
        return ControlOutput(command, state, note=note)

    def remeasure(self, fresh: Fresh) -> Measurement:
        """``fresh``'s frame measured through this servo's model (another servo measured it), slip kept."""
        m = fresh.measurement
        if fresh.marker is None:
            return m
        again = self.core.measure(fresh.marker, fresh.observation, m.seat)
        return replace(again, creep=m.creep, creep_budget=m.creep_budget, reseat_spread_rad=m.reseat_spread_rad,
                       reseat_landing_m=m.reseat_landing_m)

    # -- what a decision may ask ----------------------------------------------------
    def at_goal(self, m: Measurement) -> float | None:
        """The measured distance to the goal when it is within the servo's tolerance with the goal's label."""
        goal = self.goal
        final = self.core.final_pose(goal, m.seat)
        if goal.state.quarter_turns % 4 != m.quarter_turns % 4 or final is None or m.predicted:
            return None  # (a predicted pose never says the goal is reached)
        distance = m.pose.distance_to(final)
        return distance if distance <= goal.tolerance_m else None

    def count(self, state: ServoState) -> tuple[ServoState, Decision | None]:
        """One more iteration; the decision to give up at the iteration cap."""
        return count_iteration(state, self.params)

    def track(self, state: ServoState, key: tuple[object, ...], error_m: float) -> ServoState:
        """The stall window toward the thing ``key`` names, ``error_m`` away."""
        return track_progress(state, key, error_m, self.params)

    def toward(self, state: ServoState, m: Measurement, target: Target, gain: float | None = None) -> Decision:
        """One step of the position law toward ``target`` (same label)."""
        return position_step(self.core, state, m, target, gain)

    def finish(self, state: ServoState, m: Measurement) -> Decision | None:
        """The last approach near the goal (:mod:`vfopt.control.finish`), or None where the law should decide."""
        return finish_step(self.core, state, m)

    def fix_label(self, state: ServoState, m: Measurement, k_error: int) -> Decision:
        """One step of the orientation strategy for a label error of ``k_error`` quarter turns."""
        return orientation_step(self.core, self.rolls, state, m, k_error)

    def target_pose(self, target: Target, seat: Mode, jump_bias: tuple[float, float] = (0.0, 0.0)) -> ObjectPose | None:
        return self.core.target_pose(target, seat, jump_bias)

    def slide_to(self, m: Measurement, state: FingerState, mode: Mode,
                 goal: bool = False) -> tuple[Motion, float] | None:
        """A slide of ``mode`` the whole way to ``state``'s sliding coordinate (see :meth:`ServoCore.slide_to`)."""
        return self.core.slide_to(m, state, mode, goal)

    def slide_toward(self, m: Measurement, target: Target,
                     jump_bias: tuple[float, float] = (0.0, 0.0)) -> Motion | None:
        """One IBVS slide toward ``target`` (any of its modes), None where none moves toward it."""
        choice: SlideChoice | None = self.core.slide_toward(m, target, jump_bias=jump_bias)
        return None if choice is None else self.core.slide_motion(choice)

    def escape(self, m: Measurement) -> Motion | None:
        """Along the current chain to the nearest state where re-seating is safe (:mod:`vfopt.control.recovery`)."""
        return escape_motion(self.core, m)

    def can_reseat(self, m: Measurement, chain: Mode) -> bool:
        """Whether re-seating onto ``chain`` here keeps the fingers inside their limits (see :func:`chains_at`)."""
        if m.estimate is None:
            return False
        chains = chains_at(self.model, m.estimate, m.seat, (m.theta_left_rad, m.theta_right_rad), (0.0, 0.0),
                           m.creep, m.reseat_spread_rad, m.reseat_landing_m, m.beyond_travel_m)
        return chain in chains and chains[chain].reachable

    def roll_ready(self, m: Measurement, ccw: bool) -> bool:
        return self.rolls.roll_ready(m, ccw)

    def roll(self, m: Measurement, ccw: bool) -> Motion:
        return self.rolls.roll_motion(m, ccw)

    def roll_start(self, state: FingerState, ccw: bool, m: Measurement | None = None) -> FingerState | None:
        """``state`` if a roll starts robustly there (and, measured ``m``, its re-seat fits), else the nearest
        state where it does."""
        return self.rolls.robust_roll_start(state, ccw, m)


def _reseat_first(hand: HandGeometry, motion: Motion, m: Measurement, expected: tuple[float, float],
                  gradients: tuple[float, float]) -> bool:
    """Whether a slide that starts with a re-seat should re-seat alone first (and be decided again).

    The driver's target is relative to its angle after the re-seat, so a re-seat that lands
    the contacts off (:data:`~vfopt.control.slides.RESEAT_LANDING_SIGMAS` times the learnt
    landing spread, through the new chain's gradient) carries the driver that much further:
    where that could take it within :data:`~vfopt.control.slides.JOINT_EDGE_RAD` of its joint
    limit, the slide is planned again from where the re-seat really landed.
    """
    if motion.driver is None or motion.is_roll or math.isnan(motion.delta_rad):
        return False
    left = motion.driver is Finger.LEFT
    limits = hand.left_range if left else hand.right_range
    end = (m.theta_left_rad if left else m.theta_right_rad) + expected[0 if left else 1] + motion.delta_rad
    spread = JOINT_EDGE_RAD + RESEAT_LANDING_SIGMAS * m.reseat_landing_m * gradients[0 if left else 1]
    return not limits.min_rad + spread <= end <= limits.max_rad - spread


def _probed_seat(progress: MotionProgress, obs: Observation) -> Mode:
    """The seat :meth:`ServoCore.seat_probe` found: the roll's pad if the opened finger moved (half the
    probe or more), else the other one (the finger was blocked)."""
    motion = progress.motion
    driver = motion.driver
    assert driver is not None
    moved = abs(obs.theta(driver) - (progress.target_rad - motion.delta_rad))
    rolls_on = Mode.SLIDE_RIGHT if driver is Finger.RIGHT else Mode.SLIDE_LEFT
    if moved >= 0.5 * abs(motion.delta_rad):
        return rolls_on
    return Mode.SLIDE_LEFT if rolls_on is Mode.SLIDE_RIGHT else Mode.SLIDE_RIGHT


GOAL_CONFIRM_M = 0.0003
"""Two frames that put the object at the goal confirm each other within this (a frame's noise is
about 0.05 mm; an occluded marker's stray detection, millimetres)."""
PREDICT_STEP_M = 1e-5
"""Finite-difference step of :func:`state_from_angles`."""


def state_from_angles(model: KinematicModel, chain: Mode, start: FingerState, angles: tuple[float, float],
                      creep: float = 0.0, iterations: int = 8) -> FingerState | None:
    r"""The finger state slid along ``chain`` from ``start`` whose believed angles best match ``angles``.

    The angles alone do not locate the object (with the fingers near parallel, the object
    slides along both pads without turning either), but a motion slides one contact: the
    state is start + delta (e_slide + kappa e_stick), kappa the learnt ``creep``
    (:mod:`vfopt.control.slip`), and delta minimises |theta(delta) - angles|^2 (Gauss-Newton
    on the closed chain, derivatives by central differences). None if the chain does not
    close on the way or the angles are not matched to 0.05 deg.
    """
    import numpy as np

    from vfopt.model import kinematics

    h = PREDICT_STEP_M
    if chain is Mode.SLIDE_RIGHT:
        direction = np.array([creep, 1.0])
    else:
        direction = np.array([1.0, creep])
    origin = np.array([start.d_left_m, start.d_right_m])
    target = np.array(angles)
    delta = 0.0
    for _ in range(iterations):
        d = origin[:, None] + direction[:, None] * (delta + np.array([0.0, h, -h]))[None, :]
        sol = kinematics.chain(model.hand, model.obj, chain, d[0], d[1], start.quarter_turns)
        if not bool(np.all(sol.closes)):
            return None
        theta = np.stack([sol.theta_left, sol.theta_right])  # (2, 3)
        error = theta[:, 0] - target
        slope = (theta[:, 1] - theta[:, 2]) / (2 * h)
        norm = float(slope @ slope)
        if norm < 1e-12:
            return None
        step = float(slope @ error) / norm
        delta -= step
        if abs(step) < 1e-7:
            break
    d = origin + direction * delta
    sol = kinematics.chain(model.hand, model.obj, chain, d[0], d[1], start.quarter_turns)
    theta = np.array([float(sol.theta_left), float(sol.theta_right)])
    if not bool(sol.closes) or float(np.max(np.abs(theta - target))) > math.radians(0.05):
        return None
    return FingerState(float(d[0]), float(d[1]), start.quarter_turns)


def _quantized_m(landing_m: float) -> float:
    """The landing spread in steps of 0.1 mm (it keys the memo of :func:`chains_at`)."""
    step = 1e-4
    return round(landing_m / step) * step


def _quantized(spread_rad: float) -> float:
    """The re-seat spread in steps of 0.1 deg (it keys the memo of :func:`chains_at`)."""
    step = math.radians(0.1)
    return round(spread_rad / step) * step
