"""What the servo loop carries from one decision to the next, and what a decision is.

The servo controllers (IBVS, hybrid, replan) share one loop (:mod:`vfopt.control.servo`):
measure in a fresh frame, decide, make the motion, measure again. This module holds the
values that loop passes around: the :class:`Target` approached, the :class:`Measurement`
of one frame, the loop's :class:`ServoState` and the :class:`Decision` taken on a
measurement; and the pure bookkeeping on them: the stall window, the iteration cap and
the learnt correction of the re-seat jump.
"""

from __future__ import annotations

import enum
import math
from dataclasses import dataclass, field
from typing import TYPE_CHECKING

import numpy as np

from vfopt.control.base import Verdict
from vfopt.control.estimate import SizeEstimate
from vfopt.control.motion import Motion, MotionProgress
from vfopt.control.servo_params import IbvsParams
from vfopt.control.slip import SlipEstimate
from vfopt.errors import ConfigError
from vfopt.frozen import replace
from vfopt.model import SLIDING_MODES, FingerState, Mode
from vfopt.model.state import Friction, ObjectPose

if TYPE_CHECKING:
    from vfopt.control.base import Feedback
    from vfopt.control.slides import SlideChoice
    from vfopt.model.kinematics import ChainArrays

@dataclass(frozen=True, slots=True)
class Target:
    """Where the servo goes: a finger state of the believed model.

    A finger state has one object pose on each sliding chain. The servo compares the
    object with the target's pose on the chain the object sits on (so re-seating the
    object moves the target with it), and the target is reached on ``chain`` (None: on
    either). ``modes`` are the slides it may use.
    """

    state: FingerState
    chain: Mode | None
    tolerance_m: float
    label: str = "goal"
    modes: tuple[Mode, ...] = SLIDING_MODES


@dataclass(frozen=True, slots=True)
class Measurement:
    """One usable frame: the measured pose and features, the label, and the finger state on the seat's chain.

    ``creep`` is the servo's learnt slip (kappa, :mod:`vfopt.control.slip`) when it was taken:
    what every slide decided on this measurement predicts; slides stay clear of the limits
    also with kappa up to ``creep + creep_budget``. ``predicted``: no marker was seen in the
    frame, and the pose is the one the encoders give through the model
    (:meth:`vfopt.control.servo.Servo.poll`).
    """

    t_s: float
    pose: ObjectPose
    features: np.ndarray
    quarter_turns: int
    seat: Mode
    estimate: FingerState | None
    theta_left_rad: float
    theta_right_rad: float
    creep: float = 0.0
    creep_budget: float = 0.0
    predicted: bool = False  # the marker was not seen: the pose is predicted from the encoders
    reseat_spread_rad: float = 0.0  # how far re-seats have turned the fingers from their prediction (rms)
    reseat_landing_m: float = 0.0  # how far re-seats land the contacts from where the model says (rms)
    unclamped: FingerState | None = None  # the estimate before clamping to the travel (None: the same)

    @property
    def contacts(self) -> FingerState | None:
        """Where the contacts are by the measurement, also beyond the modelled travel.

        ``estimate`` counts a contact a little beyond the travel as at its end, so that slides
        back into the travel are offered; the slip is learnt from, and the slip budget checked
        on, the contacts as measured: a sticking contact dragged past the end must show.
        """
        return self.estimate if self.unclamped is None else self.unclamped

    @property
    def beyond_travel_m(self) -> float:
        """How far the farthest contact lies outside the finger travel by the measurement (0 inside)."""
        if self.unclamped is None or self.estimate is None:
            return 0.0
        return max(abs(self.unclamped.d_left_m - self.estimate.d_left_m),
                   abs(self.unclamped.d_right_m - self.estimate.d_right_m))

    def encoder_offset(self, believed: ChainArrays) -> tuple[float, float]:
        """The encoders less the ``believed`` chain's angles here: what predicts the fingers elsewhere
        as the believed angles there plus this (it stays close where the believed model is off)."""
        return (self.theta_left_rad - float(believed.theta_left), self.theta_right_rad - float(believed.theta_right))


class Phase(enum.Enum):
    MEASURE = "measure"
    MOVE = "move"


RESEAT_SPREAD_PRIOR_RAD = math.radians(0.3)
"""The spread of re-seats about their prediction before one was seen (rms, per finger) ..."""
RESEAT_SPREAD_RATE = 0.3
"""... and the weight of each re-seat seen in it (an exponential average of the squares; also of
:data:`RESEAT_LANDING_PRIOR_M`)."""
RESEAT_LANDING_PRIOR_M = 0.002
"""How far a re-seat lands the contacts from where the model says (rms, per coordinate) before one was
seen: on the paper's hand a couple of millimetres (the contacts settle anew). Each re-seat seen gives
one sample, its finger changes less the belief over the chain's gradients
(:func:`vfopt.control.slides.landing_gradients`); a hand whose re-seats land where the model says
loses the margin within a few re-seats."""


@dataclass(frozen=True, slots=True)
class Seen:
    """The last frame the marker was seen in: when, the measured pose and label, the seat, the encoders then."""

    t_s: float
    pose: ObjectPose
    quarter_turns: int
    seat: Mode
    theta_left_rad: float
    theta_right_rad: float


@dataclass(frozen=True, slots=True)
class ServoState:
    """The servo loop's state (shared by IBVS, hybrid and replan).

    ``goal_index`` counts the targets (hybrid: the plan's intermediate goals);
    ``target_key`` changes whenever the thing approached changes, which restarts the
    stall window.

    ``jump_bias`` is what the servo has learnt about the believed model's error in the
    re-seat jump (slide-on-right -> slide-on-left; the other way is its negative): after
    a move that re-seats the object with little sliding (``prediction`` is where the
    believed model put it), the difference between the measured and the predicted pose
    updates it by :data:`JUMP_LEARNING_RATE`. With an exact model it stays near zero;
    with the wrong object size (Table II task 3) it is the millimetres by which a re-seat
    would otherwise land off the goal.
    """

    phase: Phase
    commanded: tuple[Friction, Friction]
    seat: Mode
    started_s: float
    progress: MotionProgress | None = None
    fresh_after_s: float = 0.0
    seen_frame_s: float = -math.inf
    last_frame_s: float = 0.0
    missed: int = 0
    iteration: int = 0
    target_key: tuple[object, ...] = ()
    best_error_m: float = math.inf
    best_iteration: int = 0
    goal_index: int = 0
    goal_iterations: int = 0
    roll_attempts: int = 0
    rolls: int = 0
    last_k: int | None = None
    last_motion: Motion | None = None  # the motion made last (None: nothing moved yet)
    jump_bias: tuple[float, float] = (0.0, 0.0)
    prediction: tuple[float, float, float] | None = None  # (x, y, +1 R->L / -1 L->R) after a re-seating move
    next_mode: Mode | None = None  # after an escape: the chain the next slide uses
    routed: tuple[object, ...] | None = None  # the target whose dead end made the servo follow routes to it
    extreme_abandoned: tuple[bool, int] | None = None  # (ccw, label) whose extreme position proved out of reach
    slip: SlipEstimate = field(default_factory=SlipEstimate)  # the learnt creep of the sticking contact
    slide_from: tuple[FingerState, Mode] | None = None  # where the slide under way started, on its chain
    seen: Seen | None = None  # the last frame the marker was seen in
    goal_check: tuple[float, float] | None = None  # (x, y) of a frame that put the object at the goal, unconfirmed
    missing_since_s: float | None = None  # the first frame the servo wanted and found no marker in, since
    reseat_expected: tuple[float, float] | None = None  # the believed finger change of the re-seat under way
    reseat_spread_rad: float = RESEAT_SPREAD_PRIOR_RAD  # rms of re-seats' finger change less the belief
    reseat_gradients: tuple[float, float] | None = None  # the new chain's gradients of the re-seat under way
    reseat_landing_m: float = RESEAT_LANDING_PRIOR_M  # rms of where re-seats landed the contacts, less the belief
    finish_tries: int = 0  # re-seats the last approach made (vfopt.control.finish)
    size: SizeEstimate | None = None  # the object's size as the frames show it (vfopt.control.estimate)
    model_width_m: float | None = None  # the object width the servo's model has (None: the believed one)
    seat_unsure: bool = False  # the start's seat guess could re-seat the object into a limit: probe first
    seat_probed: bool = False  # the seat was judged at the start (by the frame, or by the probe)


    @property
    def rolled_last(self) -> bool:
        """Whether the last motion was a roll (the label is checked after it)."""
        return self.last_motion is not None and self.last_motion.is_roll


@dataclass(frozen=True, slots=True)
class Decision:
    """What the servo does on a fresh measurement: make ``motion``, or end the run with ``verdict``.

    Build with :meth:`move` or :meth:`end`; ``state`` is the servo's next state either way.
    """

    state: ServoState
    motion: Motion | None = None
    verdict: Verdict | None = None
    message: str = ""

    def __post_init__(self) -> None:
        if (self.motion is None) == (self.verdict is None):
            raise ConfigError(f"expected a decision with a motion or a verdict, found motion {self.motion!r} and "
                              f"verdict {self.verdict!r}")

    @classmethod
    def move(cls, state: ServoState, motion: Motion) -> Decision:
        return cls(state, motion=motion)

    @classmethod
    def end(cls, verdict: Verdict, state: ServoState, message: str) -> Decision:
        return cls(state, verdict=verdict, message=message)


# -- the stall window and the caps ----------------------------------------------------


def track_progress(state: ServoState, key: tuple[object, ...], error_m: float, params: IbvsParams) -> ServoState:
    """Update the stall window for the target ``key`` at ``error_m``."""
    if key != state.target_key:
        return replace(state, target_key=key, best_error_m=error_m, best_iteration=state.iteration)
    if error_m < state.best_error_m - params.stall_progress_m:
        return replace(state, best_error_m=error_m, best_iteration=state.iteration)
    return state


def stalled(state: ServoState, params: IbvsParams) -> bool:
    return state.iteration - state.best_iteration >= params.stall_iterations


def initial_state(feedback: Feedback) -> ServoState:
    obs = feedback.observation
    return ServoState(Phase.MEASURE, obs.friction, Mode.SLIDE_RIGHT, obs.t_s, last_frame_s=obs.t_s)


def count_iteration(state: ServoState, p: IbvsParams) -> tuple[ServoState, Decision | None]:
    """One more iteration; the decision to give up at the iteration cap."""
    state = replace(state, iteration=state.iteration + 1, goal_iterations=state.goal_iterations + 1)
    if state.iteration > p.max_iterations:
        return state, Decision.end(Verdict.NOT_REACHED, state, f"iteration cap of {p.max_iterations} reached")
    return state, None


def stall_decision(state: ServoState, error: float, what: str = "the goal") -> Decision:
    return Decision.end(Verdict.STALLED, state, (
        f"no progress toward {what} over {state.iteration - state.best_iteration} iterations "
        f"({error * 100:.3f} cm away)"
    ))



# -- the re-seat jump, learnt -----------------------------------------------------------

JUMP_LEARNING_RATE = 0.6
"""Fraction of a re-seat's prediction error taken into the jump bias."""
JUMP_LEARN_MAX_SLIDE_M = 0.003
"""Only moves that slide less than this (besides re-seating) teach the jump bias."""
JUMP_BIAS_MAX_M = 0.005
"""Bound of each component of the jump bias."""


def bias_between(frm: Mode, to: Mode, jump_bias: tuple[float, float]) -> tuple[float, float]:
    """The learnt correction of the jump of a re-seat from chain ``frm`` onto chain ``to``."""
    if frm is to:
        return 0.0, 0.0
    sign = 1.0 if to is Mode.SLIDE_LEFT else -1.0
    return sign * jump_bias[0], sign * jump_bias[1]


def learn_jump(state: ServoState, m: Measurement) -> ServoState:
    """Fold the last re-seating move's prediction error into the jump bias."""
    if state.prediction is None:
        return state
    x, y, sign = state.prediction
    dx, dy = m.pose.x_m - x, m.pose.y_m - y
    limit = JUMP_BIAS_MAX_M
    bx = min(max(state.jump_bias[0] + JUMP_LEARNING_RATE * sign * dx, -limit), limit)
    by = min(max(state.jump_bias[1] + JUMP_LEARNING_RATE * sign * dy, -limit), limit)
    return replace(state, jump_bias=(bx, by), prediction=None)


def expect(state: ServoState, m: Measurement, choice: SlideChoice | None = None,
           reseat: tuple[Mode, np.ndarray] | None = None) -> ServoState:
    """Remember where a re-seating move should put the object, to learn the jump from.

    ``choice``: a slide (it teaches only if it changes the chain and slides little);
    ``reseat``: (chain, believed jump) of a re-seat without sliding.
    """
    if choice is not None and choice.mode is not m.seat:
        sliding = choice.predicted_velocity - choice.jump
        if float(np.hypot(sliding[0], sliding[1])) <= JUMP_LEARN_MAX_SLIDE_M:
            sign = 1.0 if choice.mode is Mode.SLIDE_LEFT else -1.0
            px, py = choice.predicted_velocity
            return replace(state, prediction=(m.pose.x_m + float(px), m.pose.y_m + float(py), sign))
    elif reseat is not None:
        mode, jump = reseat
        sign = 1.0 if mode is Mode.SLIDE_LEFT else -1.0
        return replace(state, prediction=(m.pose.x_m + float(jump[0]), m.pose.y_m + float(jump[1]), sign))
    return replace(state, prediction=None)


def learn_slip(state: ServoState, m: Measurement) -> ServoState:
    """Fold the slide just made (along the chain the object sat on) into the slip estimate."""
    if state.slide_from is None:
        return state
    before, chain = state.slide_from
    slip = state.slip
    if m.contacts is not None and m.seat is chain:
        slip = slip.learn(before, m.contacts, chain)
    return replace(state, slip=slip, slide_from=None)


def learn_reseat(state: ServoState, jump: tuple[float, float] | None) -> ServoState:
    """Fold how far the re-seat just made turned the fingers from its prediction into the spread."""
    expected = state.reseat_expected
    if jump is None or expected is None:
        return replace(state, reseat_expected=None, reseat_gradients=None)
    error = max(abs(jump[0] - expected[0]), abs(jump[1] - expected[1]))
    spread2 = (1.0 - RESEAT_SPREAD_RATE) * state.reseat_spread_rad**2 + RESEAT_SPREAD_RATE * error**2
    landing = state.reseat_landing_m
    gradients = state.reseat_gradients
    if gradients is not None and min(gradients) > 0.0:
        # each finger's error over its gradient is one coordinate's landing error (rms of the two)
        sample2 = 0.5 * (((jump[0] - expected[0]) / gradients[0]) ** 2 + ((jump[1] - expected[1]) / gradients[1]) ** 2)
        landing = math.sqrt((1.0 - RESEAT_SPREAD_RATE) * landing**2 + RESEAT_SPREAD_RATE * sample2)
    return replace(state, reseat_spread_rad=math.sqrt(spread2), reseat_expected=None, reseat_gradients=None,
                   reseat_landing_m=landing)
