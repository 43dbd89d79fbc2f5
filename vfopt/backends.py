"""The one interface every hand backend implements: the simulator, an emulated and a real hand.

What a backend takes is what the hardware takes (REFERENCE.md section 7), so nothing
here is specific to the simulator:

- the friction surface of each finger, high or low (two hobby servos on a
  microcontroller on the real hand);
- for each finger a :class:`FingerCommand`: drive it to a position target (the
  "position" finger, current-based position mode with a higher current limit), squeeze
  the object with a current (the "torque" finger keeping contact: a goal beyond contact
  and a squeeze current), or hold where it is.

What a backend returns is an :class:`Observation`: the encoder angles, the friction state
in force, whether each motor is still moving, a camera frame (or None) with the time it
was captured, a time stamp, and a :class:`Fault` if one happened.

Like Gymnasium's environments, a backend is a context manager (``open``/``close``) with
``reset(seed)`` and ``step(command, duration_s)``; :func:`check_hand` is the conformance
check every backend must pass (tests run it on each).

Rules every backend enforces, because breaking them drops the object on the real hand:
changing which finger is held goes through both surfaces high (REFERENCE.md section 7),
so a command that swaps {high, low} for {low, high} directly, or {low, high} for
{high, low}, or asks for {low, low}, is refused with :class:`~vfopt.errors.ConfigError`.
"""

from __future__ import annotations

import enum
import math
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from types import TracebackType
from typing import Protocol, runtime_checkable

import numpy as np

from vfopt.errors import ConfigError, VfoptError
from vfopt.model.state import Friction, Mode, ObjectPose

SQUEEZE_CURRENT_A = 0.48
"""Squeeze current of the torque finger: 0.15 x 1193 units x 2.69 mA (REFERENCE.md section 7)."""
HOLD_CURRENT_A = 0.32
"""Current limit of a finger holding its place: 0.10 x 1193 units x 2.69 mA."""
POSITION_CURRENT_A = 1.0
"""Current limit of the position finger (above the squeeze, so it wins the closed chain)."""


class Finger(enum.Enum):
    LEFT = "left"
    RIGHT = "right"

    @property
    def other(self) -> Finger:
        return Finger.RIGHT if self is Finger.LEFT else Finger.LEFT


class Drive(enum.Enum):
    """How a finger's motor is driven.

    ``POSITION``: go to ``target_rad`` (at most ``speed_rad_s``), current-limited by
    ``current_a``. ``SQUEEZE``: press toward the object with ``current_a`` and follow it.
    ``HOLD``: stay at the present angle (torque on, hold current): not driven.
    """

    POSITION = "position"
    SQUEEZE = "squeeze"
    HOLD = "hold"


class Fault(enum.Enum):
    """Why a backend stopped moving on its own."""

    JOINT_LIMIT = "joint_limit"  # a finger reached its joint limit and stopped there
    TRAVEL_LIMIT = "travel_limit"  # the object reached the end of a finger's travel
    OBJECT_LOST = "object_lost"  # the grasp broke: no closed chain, or both surfaces low
    OVERLOAD = "overload"  # a motor reported a hardware error (overload, overheating)
    COMMUNICATION = "communication"  # a device did not answer

    @property
    def is_limit(self) -> bool:
        return self in (Fault.JOINT_LIMIT, Fault.TRAVEL_LIMIT)


@dataclass(frozen=True, slots=True)
class FingerCommand:
    """What one finger's motor is told.

    Parameters
    ----------
    drive
        :class:`Drive`.
    target_rad
        Goal finger angle (``POSITION`` only; NaN otherwise).
    current_a
        Squeeze current (``SQUEEZE``) or current limit (``POSITION``, ``HOLD``), A.
    speed_rad_s
        Profile velocity of a ``POSITION`` move; None: the backend's limit.
    """

    drive: Drive
    target_rad: float = math.nan
    current_a: float = HOLD_CURRENT_A
    speed_rad_s: float | None = None

    def __post_init__(self) -> None:
        if self.drive is Drive.POSITION and not math.isfinite(self.target_rad):
            raise ConfigError(f"expected a finite target angle for a position drive, found {self.target_rad!r}")
        if not (math.isfinite(self.current_a) and self.current_a >= 0):
            raise ConfigError(f"expected a current >= 0 A, found {self.current_a!r}")
        if self.speed_rad_s is not None and not (math.isfinite(self.speed_rad_s) and self.speed_rad_s > 0):
            raise ConfigError(f"expected a speed > 0 rad/s or None, found {self.speed_rad_s!r}")

    @classmethod
    def position(cls, target_rad: float, speed_rad_s: float | None = None) -> FingerCommand:
        return cls(Drive.POSITION, float(target_rad), POSITION_CURRENT_A, speed_rad_s)

    @classmethod
    def squeeze(cls, current_a: float = SQUEEZE_CURRENT_A) -> FingerCommand:
        return cls(Drive.SQUEEZE, math.nan, current_a)

    @classmethod
    def hold(cls) -> FingerCommand:
        return cls(Drive.HOLD, math.nan, HOLD_CURRENT_A)


HOLD = FingerCommand.hold()


@dataclass(frozen=True, slots=True)
class Command:
    """One command to the hand: both friction surfaces and both motors.

    ``capture``: whether the caller needs a camera frame with the next observation (a
    backend may skip grabbing, or rendering, one otherwise).
    """

    friction_left: Friction = Friction.HIGH
    friction_right: Friction = Friction.HIGH
    left: FingerCommand = HOLD
    right: FingerCommand = HOLD
    capture: bool = False

    @property
    def friction(self) -> tuple[Friction, Friction]:
        return self.friction_left, self.friction_right

    def finger(self, which: Finger) -> FingerCommand:
        return self.left if which is Finger.LEFT else self.right

    @property
    def is_safe(self) -> bool:
        """Both surfaces high and no finger driven."""
        return self.friction == SAFE_FRICTION and self.left.drive is Drive.HOLD and self.right.drive is Drive.HOLD


SAFE_FRICTION = (Friction.HIGH, Friction.HIGH)
SAFE = Command()
"""Both surfaces high, both fingers holding where they are: how every run leaves the hand."""


def friction_mode(friction: tuple[Friction, Friction]) -> Mode | None:
    """The mode a friction configuration makes: {high, low} slides on the right finger, ...

    None for {low, low} (nothing holds the object).
    """
    for mode in (Mode.SLIDE_RIGHT, Mode.SLIDE_LEFT, Mode.ROTATE):
        if mode.friction == friction:
            return mode
    return None


def check_friction_change(before: tuple[Friction, Friction], after: tuple[Friction, Friction]) -> None:
    """Refuse a friction change that would drop the object (REFERENCE.md section 7).

    Raises :class:`ConfigError` for {low, low} and for swapping the held finger directly.
    """
    if after == (Friction.LOW, Friction.LOW):
        raise ConfigError("expected at least one friction surface high, found {low, low} (the object would fall)")
    swapped = {before, after} == {Mode.SLIDE_RIGHT.friction, Mode.SLIDE_LEFT.friction}
    if swapped:
        raise ConfigError(
            f"expected a change of the held finger to go through {{high, high}}, found "
            f"{{{before[0].value}, {before[1].value}}} -> {{{after[0].value}, {after[1].value}}}"
        )


@dataclass(frozen=True, slots=True, eq=False)
class Observation:
    """What the hand reports after a step.

    Parameters
    ----------
    t_s
        Time since ``reset``.
    theta_left_rad, theta_right_rad
        Encoder finger angles.
    friction_left, friction_right
        The friction state in force (after the servos' switching time).
    moving_left, moving_right
        Whether each motor is still moving.
    frame
        A camera frame (H, W) uint8, or None (no frame asked for, none captured, or dropped).
    frame_t_s
        When ``frame`` was captured (<= ``t_s``; latency makes it earlier).
    fault
        A :class:`Fault`, or None.
    message
        What the fault was, in words.
    """

    t_s: float
    theta_left_rad: float
    theta_right_rad: float
    friction_left: Friction
    friction_right: Friction
    moving_left: bool = False
    moving_right: bool = False
    frame: np.ndarray | None = field(default=None, repr=False)
    frame_t_s: float | None = None
    fault: Fault | None = None
    message: str = ""

    @property
    def friction(self) -> tuple[Friction, Friction]:
        return self.friction_left, self.friction_right

    def theta(self, which: Finger) -> float:
        return self.theta_left_rad if which is Finger.LEFT else self.theta_right_rad

    def moving(self, which: Finger) -> bool:
        return self.moving_left if which is Finger.LEFT else self.moving_right


@runtime_checkable
class Hand(Protocol):
    """A hand backend: the simulator, an emulated hand or the real one.

    Use as a context manager (``with SimHand(...) as hand:``), which opens the devices
    and always closes them; ``reset`` begins an episode, ``step`` applies a command for
    ``duration_s`` and returns what the hand reports then.

    ``deterministic`` is True when ``reset(seed)`` with the same seed and the same
    commands gives the same observations (a simulator; never a real hand).
    """

    name: str
    deterministic: bool

    def open(self) -> None: ...

    def close(self) -> None: ...

    def __enter__(self) -> Hand: ...

    def __exit__(
        self, exc_type: type[BaseException] | None, exc: BaseException | None, tb: TracebackType | None
    ) -> None: ...

    def reset(self, seed: int | None = None) -> Observation:
        """Begin an episode: the clock at 0, both surfaces high, no finger driven."""
        ...

    def step(self, command: Command, duration_s: float) -> Observation:
        """Apply ``command`` for ``duration_s`` (> 0) and report.

        Raises :class:`ConfigError` for a command that would drop the object (see the
        module docstring) and :class:`VfoptError` when not open or not reset.
        """
        ...


@runtime_checkable
class GroundTruth(Protocol):
    """A backend that knows where the object really is (a simulator)."""

    def true_pose(self) -> ObjectPose: ...


@runtime_checkable
class Counting(Protocol):
    """A backend that counts its device traffic (packets, retries, timeouts), for the run's stats."""

    def counters(self) -> Mapping[str, int]: ...


class HandStateError(VfoptError, RuntimeError):
    """A backend used out of order: stepped before ``reset`` or after ``close``."""


# ---------------------------------------------------------------------------------------
# Conformance
# ---------------------------------------------------------------------------------------

CHECK_STEP_S = 1.0 / 30.0
CHECK_MOVE_RAD = math.radians(3.0)


def check_hand(make_hand: Callable[[], Hand], seed: int = 0) -> list[str]:
    """Run the conformance checks on a backend; return what failed (empty: conformant).

    ``make_hand`` builds a fresh, unopened backend (called up to three times). Checked:

    1. it is a :class:`Hand`; stepping before ``open``/``reset`` raises :class:`VfoptError`;
       a second ``open`` does nothing (``vfopt run`` opens a backend before planning, then
       the run loop enters it);
    2. ``reset`` returns an :class:`Observation` at t = 0 with both surfaces high, finite
       angles, no fault; a frame, if any, is a 2-D uint8 array captured no later than t;
    3. a safe step advances the clock by at least ``duration_s`` and moves no finger;
    4. a direct {high, low} -> {low, high} change and {low, low} raise :class:`ConfigError`;
    5. after a friction change to {high, low} (observed within 5 s), a position command
       opening the left finger by 3 deg, the right squeezing, moves the left finger that
       way, and the observed friction is {high, low};
    6. back at {high, high} (observed within 5 s), a change to {low, high} is accepted and
       a direct {low, high} -> {high, low} change then raises :class:`ConfigError` (the
       swap is refused both ways);
    7. stepping after ``close`` raises :class:`VfoptError`;
    8. for a ``deterministic`` backend, two resets with the same seed and the same commands
       give the same observations.
    """
    failures: list[str] = []
    hand = make_hand()
    if not isinstance(hand, Hand):
        return [f"{type(hand).__name__} does not implement the Hand protocol"]
    try:
        hand.step(SAFE, CHECK_STEP_S)
        failures.append("step before open/reset did not raise VfoptError")
    except VfoptError:
        pass
    first: list[tuple[float, float, float]] = []
    with hand:
        try:
            hand.open()
        except Exception as exc:
            failures.append(f"a second open raised {type(exc).__name__}: {exc}")
        failures += _check_episode(hand, seed, first)
    try:
        hand.step(SAFE, CHECK_STEP_S)
        failures.append("step after close did not raise VfoptError")
    except VfoptError:
        pass
    if hand.deterministic and not failures:
        second: list[tuple[float, float, float]] = []
        again = make_hand()
        with again:
            _check_episode(again, seed, second)
        if first != second:
            failures.append("a deterministic backend gave different observations for the same seed")
    return failures


def _check_episode(hand: Hand, seed: int, trace: list[tuple[float, float, float]]) -> list[str]:
    failures: list[str] = []
    obs = hand.reset(seed)
    if not isinstance(obs, Observation):
        return [f"reset returned {type(obs).__name__}, expected Observation"]
    trace.append((obs.t_s, obs.theta_left_rad, obs.theta_right_rad))
    if obs.t_s != 0.0:
        failures.append(f"reset: expected t_s = 0, found {obs.t_s}")
    if obs.friction != SAFE_FRICTION:
        failures.append(f"reset: expected both surfaces high, found {obs.friction}")
    if not (math.isfinite(obs.theta_left_rad) and math.isfinite(obs.theta_right_rad)):
        failures.append("reset: finger angles are not finite")
    if obs.fault is not None:
        failures.append(f"reset: unexpected fault {obs.fault}")
    failures += _check_frame(obs, "reset")
    safe = Command(capture=True)
    after = hand.step(safe, CHECK_STEP_S)
    trace.append((after.t_s, after.theta_left_rad, after.theta_right_rad))
    failures += _check_frame(after, "safe step")
    if not after.t_s >= obs.t_s + CHECK_STEP_S - 1e-9:
        failures.append(f"safe step: expected the clock to advance by >= {CHECK_STEP_S:.4f} s, found {after.t_s}")
    if max(abs(after.theta_left_rad - obs.theta_left_rad), abs(after.theta_right_rad - obs.theta_right_rad)) > 0.01:
        failures.append("safe step: a finger moved while both were holding")
    hl = Command(Friction.HIGH, Friction.LOW)
    lh = Command(Friction.LOW, Friction.HIGH)
    try:
        hand.step(Command(Friction.LOW, Friction.LOW), CHECK_STEP_S)
        failures.append("a command with {low, low} did not raise ConfigError")
    except ConfigError:
        pass
    obs = hand.step(hl, CHECK_STEP_S)
    try:
        hand.step(lh, CHECK_STEP_S)
        failures.append("a direct {high, low} -> {low, high} change did not raise ConfigError")
        hand.step(SAFE, CHECK_STEP_S)  # back the way the change should have gone, so the check goes on
    except ConfigError:
        pass
    obs = _await_friction(hand, hl, obs)
    trace.append((obs.t_s, obs.theta_left_rad, obs.theta_right_rad))
    if obs.friction != hl.friction:
        failures.append(f"friction: expected {{high, low}} within 5 s, found {obs.friction}")
        return failures
    start = obs.theta_left_rad
    move = Command(Friction.HIGH, Friction.LOW, FingerCommand.position(start + CHECK_MOVE_RAD), FingerCommand.squeeze())
    for _ in range(30):
        obs = hand.step(move, CHECK_STEP_S)
        trace.append((obs.t_s, obs.theta_left_rad, obs.theta_right_rad))
        if obs.fault is not None:
            failures.append(f"move: unexpected fault {obs.fault}: {obs.message}")
            break
    moved = obs.theta_left_rad - start
    if not moved > 0.5 * CHECK_MOVE_RAD:
        failures.append(f"move: expected the left finger to open by about 3 deg, found {math.degrees(moved):.2f} deg")
    if obs.friction != hl.friction:
        failures.append(f"move: expected the friction to stay {{high, low}}, found {obs.friction}")
    obs = _await_friction(hand, SAFE, hand.step(SAFE, CHECK_STEP_S))
    trace.append((obs.t_s, obs.theta_left_rad, obs.theta_right_rad))
    if obs.friction != SAFE_FRICTION:
        failures.append(f"friction: expected {{high, high}} within 5 s, found {obs.friction}")
        return failures
    try:
        obs = hand.step(lh, CHECK_STEP_S)
    except ConfigError as exc:
        failures.append(f"a {{high, high}} -> {{low, high}} change raised ConfigError: {exc}")
        return failures
    trace.append((obs.t_s, obs.theta_left_rad, obs.theta_right_rad))
    try:
        hand.step(hl, CHECK_STEP_S)
        failures.append("a direct {low, high} -> {high, low} change did not raise ConfigError")
    except ConfigError:
        pass
    obs = hand.step(SAFE, CHECK_STEP_S)
    trace.append((obs.t_s, obs.theta_left_rad, obs.theta_right_rad))
    return failures


def _await_friction(hand: Hand, command: Command, obs: Observation, limit_s: float = 5.0) -> Observation:
    """Step ``command`` until its friction is observed, for at most ``limit_s``; the last observation."""
    waited = 0.0
    while obs.friction != command.friction and waited < limit_s:
        obs = hand.step(command, CHECK_STEP_S)
        waited += CHECK_STEP_S
    return obs


def _check_frame(obs: Observation, where: str) -> list[str]:
    if obs.frame is None:
        return []
    failures = []
    frame = obs.frame
    if not (isinstance(frame, np.ndarray) and frame.ndim == 2 and frame.dtype == np.uint8):
        failures.append(f"{where}: expected a 2-D uint8 frame, found {getattr(frame, 'shape', type(frame))}")
    if obs.frame_t_s is None or obs.frame_t_s > obs.t_s + 1e-9:
        failures.append(f"{where}: expected frame_t_s <= t_s, found {obs.frame_t_s} > {obs.t_s}")
    return failures
