"""Motion primitives shared by the controllers: set the friction, then drive one finger.

Every action of the VF hand is one :class:`Motion`: put the friction surfaces in the
configuration of a mode (through {high, high} when the held finger changes, REFERENCE.md
section 7), then drive the position finger to a target while the other one squeezes.
Which finger drives follows REFERENCE.md section 3 (:func:`driver_of`): it is always the
one that opens.

:func:`advance` is the pure state machine that turns a motion's progress and an
observation into a command: no finger moves while a surface is switching (the hand
reports the friction in force), and a move is over when the driver stops, at its target
or short of it (blocked: the end of a roll, or a chain that goes no further).
"""

from __future__ import annotations

import enum
import math
from dataclasses import dataclass

import numpy as np

from vfopt.backends import Command, Finger, FingerCommand, Observation
from vfopt.frozen import replace
from vfopt.model import SLIDING_MODES, Action, HandGeometry, Mode
from vfopt.model.state import Friction

_SLIDE_DRIVER = {
    Action.RIGHT_SLIDE_UP: Finger.LEFT,  # d_R + : open the left finger
    Action.RIGHT_SLIDE_DOWN: Finger.RIGHT,  # d_R - : open the right finger
    Action.LEFT_SLIDE_UP: Finger.RIGHT,  # d_L + : open the right finger
    Action.LEFT_SLIDE_DOWN: Finger.LEFT,  # d_L - : open the left finger
    Action.ROTATE_CCW: Finger.RIGHT,  # +90 deg: open the right finger
    Action.ROTATE_CW: Finger.LEFT,  # -90 deg: open the left finger
}


def driver_of(action: Action) -> Finger:
    """The position finger of ``action`` (REFERENCE.md sections 3 and 4)."""
    return _SLIDE_DRIVER[action]


def slide_action(mode: Mode, delta_d_m: float) -> Action:
    """The slide of ``mode`` that changes its sliding coordinate by ``delta_d_m``'s sign."""
    if mode is Mode.SLIDE_RIGHT:
        return Action.RIGHT_SLIDE_UP if delta_d_m > 0 else Action.RIGHT_SLIDE_DOWN
    if mode is Mode.SLIDE_LEFT:
        return Action.LEFT_SLIDE_UP if delta_d_m > 0 else Action.LEFT_SLIDE_DOWN
    raise ValueError(f"expected a sliding mode, found {mode}")


def roll_seat(ccw: bool) -> Mode:
    """The chain a roll starts from: a CCW roll flush on the left pad (slide-on-right chain)."""
    return Mode.SLIDE_RIGHT if ccw else Mode.SLIDE_LEFT


def opening_sign(finger: Finger) -> float:
    """+1 if opening ``finger`` increases its angle (the left one), -1 otherwise."""
    return 1.0 if finger is Finger.LEFT else -1.0


@dataclass(frozen=True, slots=True)
class MotionSettings:
    """How motions are executed.

    Parameters
    ----------
    arrive_rad
        A driver this close to its target has arrived.
    still_s
        A driver not moving for this long short of its target is blocked: the move is over.
    joint_margin_rad
        Targets are kept this far inside the (believed) joint limits.
    speed_rad_s
        Profile velocity of position moves; None: the hand's limit.
    switch_max_s
        The slowest friction switch, from its command to the surface really switched
        (the friction servos take 0.3 to 0.8 s; the hand reports a fixed time after the
        command, so a surface may switch after the report). No switch is taken as done,
        and no finger is driven after it, before the hand reports it and either this
        much time has passed or the encoders show the re-seat the switch was to make.
    reseat_evidence_rad
        A switch that changes the pad the object sits flush on re-seats it, and the
        fingers jump to the other chain's angles with no finger driven: a change of
        either encoder by this much while holding confirms that the switch is done.
    """

    arrive_rad: float = math.radians(0.15)
    still_s: float = 0.15
    joint_margin_rad: float = math.radians(0.5)
    speed_rad_s: float | None = None
    switch_max_s: float = 0.8
    reseat_evidence_rad: float = math.radians(0.4)


class Stage(enum.Enum):
    SEAT = "seat"  # sitting the object on the roll's pad first
    FRICTION = "friction"  # switching to the motion's friction
    MOVE = "move"
    DONE = "done"


class Origin(enum.Enum):
    """Why a controller made a motion: what counts of a run's moves come from."""

    LAW = "law"  # the servo law's own choice (or a plan's segment)
    ROUTE = "route"  # a safe order of slides out of a dead end (:mod:`vfopt.control.recovery`)
    ESCAPE = "escape"  # along the current chain to where the other one is safe (:mod:`vfopt.control.recovery`)


@dataclass(frozen=True, slots=True)
class Motion:
    """One primitive: friction of ``mode``, then ``driver`` to a target with the other finger squeezing.

    The target is ``target_rad`` (absolute), or ``delta_rad`` from the driver's angle when
    the move begins (after the friction switch, which may re-seat the object), or a timed
    profile ``via`` of (seconds from the move's start, absolute angle). ``driver`` None
    only switches the friction (a re-seat). ``seat`` (rolls) first switches to that
    sliding mode so that the object sits flush on the pad the roll starts from.
    ``action`` is the action the motion makes (None: a re-seat), ``origin`` why.
    """

    mode: Mode
    driver: Finger | None
    target_rad: float = math.nan
    delta_rad: float = math.nan
    via: tuple[tuple[float, float], ...] = ()
    seat: Mode | None = None
    action: Action | None = None
    origin: Origin = Origin.LAW

    @property
    def friction(self) -> tuple[Friction, Friction]:
        return self.mode.friction

    @property
    def is_roll(self) -> bool:
        return self.action is not None and self.action.is_rotation

    @property
    def label(self) -> str:
        """For people: the action's name (``reseat`` for none), and the origin unless the law's."""
        name = "reseat" if self.action is None else self.action.value
        return name if self.origin is Origin.LAW else f"{name}-{self.origin.value}"


@dataclass(frozen=True, slots=True)
class MotionProgress:
    """Where a motion is: its stage, the friction last commanded, and the move's timing."""

    motion: Motion
    stage: Stage
    commanded: tuple[Friction, Friction]
    move_start_s: float = math.nan
    target_rad: float = math.nan
    still_since_s: float | None = None
    blocked: bool = False
    done_s: float = math.nan
    seat: Mode | None = None  # the chain the object sits on, when known
    pending_s: float | None = None  # when the friction switch under way was commanded (None: none)
    pending_encoders: tuple[float, float] = (math.nan, math.nan)  # the encoders then
    reseat_jump: tuple[float, float] | None = None  # the encoders' change at this motion's re-seat

    @property
    def done(self) -> bool:
        return self.stage is Stage.DONE


def begin(motion: Motion, commanded: tuple[Friction, Friction], seat: Mode | None = None) -> MotionProgress:
    """Start ``motion``; ``commanded`` is the friction last sent to the hand (and confirmed).

    ``seat`` is the chain the object sits on now (None: unknown); a switch onto another
    chain is confirmed by the re-seat it makes (see :class:`MotionSettings`).
    """
    first = Stage.SEAT if motion.seat is not None else Stage.FRICTION
    return MotionProgress(motion, first, commanded, seat=seat)


def hold(friction: tuple[Friction, Friction], capture: bool = False) -> Command:
    """Both fingers holding, the surfaces left as they are."""
    return Command(friction[0], friction[1], capture=capture)


def friction_step(observed: tuple[Friction, Friction], wanted: tuple[Friction, Friction]) -> tuple[Friction, Friction]:
    """The friction to command next on the way from ``observed`` to ``wanted``."""
    right, left = Mode.SLIDE_RIGHT.friction, Mode.SLIDE_LEFT.friction
    # {observed, wanted} == {right, left}, without hashing the enums (an enum's hash is Python code)
    swap = (observed == right and wanted == left) or (observed == left and wanted == right)
    return Mode.ROTATE.friction if swap else wanted


def advance(
    progress: MotionProgress,
    obs: Observation,
    hand: HandGeometry,
    settings: MotionSettings,
    capture: bool = False,
) -> tuple[Command, MotionProgress]:
    """The command for this period and the motion's next progress (pure)."""
    motion = progress.motion
    if progress.stage in (Stage.SEAT, Stage.FRICTION):
        seat_stage = progress.stage is Stage.SEAT and motion.seat is not None
        wanted_mode = motion.seat if seat_stage and motion.seat is not None else motion.mode
        wanted = wanted_mode.friction
        if progress.pending_s is not None:
            if not switch_confirmed(progress, obs, settings, wanted_mode):
                return hold(progress.commanded, capture), progress
            if _reseats(progress, wanted_mode):  # what the re-seat did to the fingers, no finger driven
                jump = (obs.theta_left_rad - progress.pending_encoders[0],
                        obs.theta_right_rad - progress.pending_encoders[1])
                progress = replace(progress, reseat_jump=jump)
            progress = replace(progress, pending_s=None)
        if obs.friction == wanted:
            if progress.commanded != wanted:
                # begun while a switch elsewhere was under way (the hand still at ``wanted``, another
                # friction commanded): call it back, and confirm that as any switch before driving
                progress = replace(progress, commanded=wanted, pending_s=obs.t_s,
                                   pending_encoders=(obs.theta_left_rad, obs.theta_right_rad))
                return hold(wanted, capture), progress
            if wanted_mode in SLIDING_MODES:
                progress = replace(progress, seat=wanted_mode)
            if progress.stage is Stage.SEAT:
                progress = replace(progress, stage=Stage.FRICTION)
                return advance(progress, obs, hand, settings, capture)
            if motion.driver is None:
                done = replace(progress, stage=Stage.DONE, done_s=obs.t_s)
                return hold(progress.commanded, capture), done
            target = _initial_target(motion, obs, hand, settings)
            progress = replace(progress, stage=Stage.MOVE, move_start_s=obs.t_s, target_rad=target)
            return _drive(progress, target, capture, settings), progress  # the hand has not seen the target yet
        else:
            step = friction_step(obs.friction, wanted)
            if step != progress.commanded and obs.friction != progress.commanded:
                step = progress.commanded  # let the switch under way finish first
            if step != progress.commanded:
                progress = replace(progress, commanded=step, pending_s=obs.t_s,
                                   pending_encoders=(obs.theta_left_rad, obs.theta_right_rad))
            return hold(step, capture), progress
    if progress.stage is Stage.DONE:
        return hold(progress.commanded, capture), progress
    driver = motion.driver
    assert driver is not None
    target = progress.target_rad
    if motion.via:
        target = _clamp(_profile_at(motion.via, obs.t_s - progress.move_start_s), driver, hand, settings)
        progress = replace(progress, target_rad=target)
    theta = obs.theta(driver)
    profile_over = not motion.via or obs.t_s - progress.move_start_s >= motion.via[-1][0]
    if not obs.moving(driver):
        arrived = abs(theta - target) <= settings.arrive_rad
        since = obs.t_s if progress.still_since_s is None else progress.still_since_s
        if profile_over and (arrived or obs.t_s - since >= settings.still_s):
            done = replace(progress, stage=Stage.DONE, done_s=obs.t_s, blocked=not arrived, still_since_s=since)
            return hold(progress.commanded, capture), done
        if progress.still_since_s is None:  # (no replace that would change nothing: one less a period)
            progress = replace(progress, still_since_s=since)
    elif progress.still_since_s is not None:
        progress = replace(progress, still_since_s=None)
    return _drive(progress, target, capture, settings), progress


def switch_confirmed(progress: MotionProgress, obs: Observation, settings: MotionSettings, wanted: Mode) -> bool:
    """Whether the friction switch under way (commanded at ``progress.pending_s``) is surely done.

    Done when the hand reports the commanded friction and either ``switch_max_s`` has
    passed since the command, or the switch is the last one toward ``wanted``, a sliding
    mode on another chain than the object's known seat, and an encoder has jumped by
    ``reseat_evidence_rad`` since the command (the re-seat it makes: no finger is driven
    while a surface switches).
    """
    assert progress.pending_s is not None
    if obs.friction != progress.commanded:
        return False
    if obs.t_s - progress.pending_s >= settings.switch_max_s - 1e-9:
        return True
    if not _reseats(progress, wanted):
        return False
    jump = max(abs(obs.theta_left_rad - progress.pending_encoders[0]),
               abs(obs.theta_right_rad - progress.pending_encoders[1]))
    return jump >= settings.reseat_evidence_rad


def _reseats(progress: MotionProgress, wanted: Mode) -> bool:
    """Whether the switch under way is the last one toward ``wanted`` and moves the object onto another pad."""
    return (progress.commanded == wanted.friction and wanted in SLIDING_MODES
            and progress.seat is not None and progress.seat is not wanted)


def _drive(progress: MotionProgress, target: float, capture: bool, settings: MotionSettings) -> Command:
    """The driver to ``target``, the other finger squeezing, the surfaces as commanded."""
    driver = progress.motion.driver
    position = FingerCommand.position(target, settings.speed_rad_s)
    left, right = (position, _SQUEEZE) if driver is Finger.LEFT else (_SQUEEZE, position)
    return Command(progress.commanded[0], progress.commanded[1], left, right, capture=capture)


_SQUEEZE = FingerCommand.squeeze()
"""The squeezing finger's command (frozen: one for every period that drives the other)."""


def _initial_target(motion: Motion, obs: Observation, hand: HandGeometry, settings: MotionSettings) -> float:
    driver = motion.driver
    assert driver is not None
    if motion.via:
        target = _profile_at(motion.via, 0.0)
    elif math.isfinite(motion.delta_rad):
        target = obs.theta(driver) + motion.delta_rad
    else:
        target = motion.target_rad
    return _clamp(target, driver, hand, settings)


def _clamp(target: float, driver: Finger, hand: HandGeometry, settings: MotionSettings) -> float:
    limits = hand.left_range if driver is Finger.LEFT else hand.right_range
    margin = settings.joint_margin_rad
    return min(max(target, limits.min_rad + margin), limits.max_rad - margin)


def _profile_at(via: tuple[tuple[float, float], ...], t: float) -> float:
    times = np.array([p[0] for p in via])
    angles = np.array([p[1] for p in via])
    return float(np.interp(t, times, angles))
