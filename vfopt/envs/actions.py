"""The environment's actions: the paper's primitives, each one :class:`~vfopt.control.motion.Motion`.

An action is what the paper's controllers choose at each iteration (section V-A): a slide
along one finger by some amount, or a 90 deg roll. Every action becomes one motion of
:mod:`vfopt.control.motion`, the layer the controllers use, so its rules hold for any
policy: the friction surfaces change through {high, high}, no finger moves while a
surface switches, the position finger is the one that opens (REFERENCE.md section 3), and
targets stay inside the joint limits.

============  =============================================================================
kind          what it does
============  =============================================================================
measure       nothing moves; the hand holds and a fresh frame is taken
reseat        the friction of a sliding mode, no finger driven: the object re-seats flush
              on that mode's sticking pad (a few mm), and nothing else moves
slide         the friction of the action's mode, then its position finger opens by
              ``step_rad`` (the other one squeezing): the object slides along one finger
roll          both surfaces high, seated on the roll's pad first; the position finger opens
              until the object wedges at 90 deg (a roll is only stable whole: the plant
              lets one left below 45 deg fall back, and completes one past it)
============  =============================================================================

Step sizes are angles of the position finger, the motor's own unit: on the reference hand
1 deg slides the object by about 0.9 mm along the finger (0.4 mm near the ends of travel).
"""

from __future__ import annotations

import enum
import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from vfopt.control.motion import Motion, driver_of, opening_sign, roll_seat, slide_action
from vfopt.errors import ConfigError
from vfopt.model import SLIDING_MODES, Action, Mode

DEFAULT_STEP_SIZES_DEG = (0.25, 0.5, 1.0, 2.0, 4.0, 8.0, 16.0, 32.0)
"""The discrete slides' sizes, each twice the last: from a last correction well inside the 1 mm
tolerance to most of a long slide; a controller's slide maps to one within a factor of sqrt(2).
Measured with the motion-capture stand-in (``perception="mocap"``) on seeded
:class:`~vfopt.envs.problems.RandomProblems` (15 or 30, seed 77):
with (0.5, 2, 8, 24) IBVS and hybrid reached 11 and 9 of 15 problems that their own motions
(:func:`vfopt.execution.run`) reach 15 and 15; with these sizes 28 and 27 of 30: the servo's
routes (several slides in a row) need steps this fine."""
MAX_STEP_DEG = 60.0
"""Largest step size accepted: 60 deg of the position finger is most of the finger's 6.5 cm travel."""
MAX_STEP_SIZES = 8
"""At most this many step sizes (each adds four discrete actions)."""
ROLL_OPENING_RAD = math.radians(60.0)
"""How far a roll's position finger is told to open: beyond any roll's end (the object wedges
there and the move ends blocked); the motion layer keeps the target inside the joint limits."""
CONTINUOUS_MIN_STEP_RAD = math.radians(0.05)
"""A continuous slide shorter than this is a re-seat (the motors' resolution is 0.088 deg)."""
SLIDE_ORDER = (Action.RIGHT_SLIDE_UP, Action.RIGHT_SLIDE_DOWN, Action.LEFT_SLIDE_UP, Action.LEFT_SLIDE_DOWN)
"""The order of the slides in the discrete table."""


class Kind(enum.Enum):
    MEASURE = "measure"
    RESEAT = "reseat"
    SLIDE = "slide"
    ROLL = "roll"


@dataclass(frozen=True, slots=True)
class HandAction:
    """One action of the environment.

    ``action`` is the paper's action (slides and rolls), ``mode`` the chain a re-seat
    puts the object on, ``step_rad`` how far a slide's position finger opens (> 0).
    """

    kind: Kind
    action: Action | None = None
    mode: Mode | None = None
    step_rad: float = 0.0

    @property
    def label(self) -> str:
        if self.kind is Kind.SLIDE:
            assert self.action is not None
            return f"{self.action.value} {math.degrees(self.step_rad):g} deg"
        if self.kind is Kind.RESEAT:
            assert self.mode is not None
            return f"reseat {self.mode.value}"
        if self.kind is Kind.ROLL:
            assert self.action is not None
            return self.action.value
        return "measure"

    def motion(self) -> Motion | None:
        """The motion that executes this action (None: measure, nothing moves)."""
        if self.kind is Kind.MEASURE:
            return None
        if self.kind is Kind.RESEAT:
            assert self.mode is not None
            return Motion(self.mode, None)
        assert self.action is not None
        driver = driver_of(self.action)
        if self.kind is Kind.ROLL:
            seat = roll_seat(self.action is Action.ROTATE_CCW)
            return Motion(Mode.ROTATE, driver, delta_rad=opening_sign(driver) * ROLL_OPENING_RAD, seat=seat)
        return Motion(self.action.mode, driver, delta_rad=opening_sign(driver) * self.step_rad)


MEASURE = HandAction(Kind.MEASURE)


def step_sizes_rad(sizes_deg: Sequence[float]) -> tuple[float, ...]:
    """Validated step sizes (deg) in radians, ascending.

    Raises :class:`ConfigError` (a ``ValueError``) unless they are 1 to
    :data:`MAX_STEP_SIZES` distinct numbers in (0, :data:`MAX_STEP_DEG`] deg.
    """
    try:
        values = [float(s) for s in sizes_deg]
    except (TypeError, ValueError):
        raise ConfigError(f"expected a sequence of numbers (deg), found {sizes_deg!r}", key="step_sizes_deg") from None
    if not 1 <= len(values) <= MAX_STEP_SIZES:
        raise ConfigError(f"expected 1 to {MAX_STEP_SIZES} step sizes, found {len(values)}", key="step_sizes_deg")
    for value in values:
        if not (math.isfinite(value) and 0.0 < value <= MAX_STEP_DEG):
            raise ConfigError(f"expected step sizes in (0, {MAX_STEP_DEG:g}] deg, found {value!r}",
                              key="step_sizes_deg")
    if len(set(values)) != len(values):
        raise ConfigError(f"expected distinct step sizes, found {sorted(values)}", key="step_sizes_deg")
    return tuple(math.radians(v) for v in sorted(values))


def discrete_actions(sizes_rad: Sequence[float]) -> tuple[HandAction, ...]:
    """The discrete table: measure; each slide of :data:`SLIDE_ORDER` by each size; the two
    re-seats (slide-on-right chain, slide-on-left chain); roll CCW, roll CW."""
    table = [MEASURE]
    table += [HandAction(Kind.SLIDE, action, action.mode, step) for action in SLIDE_ORDER for step in sizes_rad]
    table += [HandAction(Kind.RESEAT, mode=mode) for mode in (Mode.SLIDE_RIGHT, Mode.SLIDE_LEFT)]
    table += [HandAction(Kind.ROLL, action, Mode.ROTATE) for action in (Action.ROTATE_CCW, Action.ROTATE_CW)]
    return tuple(table)


def continuous_action(a: np.ndarray, max_step_rad: float) -> HandAction:
    """The action of a continuous command a in [-1, 1]^2 (values beyond are clipped).

    a[0] picks the mode: below -1/3 a slide along the left finger, above 1/3 along the
    right finger, between them a roll. a[1] is the slide's signed size, a[1] x
    ``max_step_rad`` of the position finger, positive along the finger's "up" (d
    increasing); below :data:`CONTINUOUS_MIN_STEP_RAD` a re-seat. For a roll its sign
    picks the direction (>= 0: CCW).
    """
    x = np.clip(np.asarray(a, dtype=float), -1.0, 1.0)
    selector, size = float(x[0]), float(x[1])
    if -1.0 / 3.0 <= selector <= 1.0 / 3.0:
        roll = Action.ROTATE_CCW if size >= 0.0 else Action.ROTATE_CW
        return HandAction(Kind.ROLL, roll, Mode.ROTATE)
    mode = Mode.SLIDE_RIGHT if selector > 0.0 else Mode.SLIDE_LEFT
    step = abs(size) * max_step_rad
    if step < CONTINUOUS_MIN_STEP_RAD:
        return HandAction(Kind.RESEAT, mode=mode)
    action = slide_action(mode, size)
    return HandAction(Kind.SLIDE, action, mode, step)


def nearest_action(table: Sequence[HandAction], motion: Motion | None, driver_angle_rad: float) -> int:
    """The index in ``table`` of the action closest to ``motion`` (a controller's choice).

    ``driver_angle_rad`` is the motion's driver's present angle (for an absolute target).
    Slides take the size nearest in ratio (the table's largest for a longer one); a
    slide whose driver would not open is a re-seat; a motion without a driver is a
    re-seat on its chain (or measure); rolls map to the roll of the same driver.
    """
    def index(entry: HandAction) -> int:
        return list(table).index(entry)

    if motion is None:
        return index(MEASURE)
    if motion.mode is Mode.ROTATE:
        if motion.driver is None:
            return index(MEASURE)
        ccw = motion.driver is driver_of(Action.ROTATE_CCW)
        return index(HandAction(Kind.ROLL, Action.ROTATE_CCW if ccw else Action.ROTATE_CW, Mode.ROTATE))
    if motion.mode not in SLIDING_MODES:
        return index(MEASURE)
    reseat = HandAction(Kind.RESEAT, mode=motion.mode)
    driver = motion.driver
    if driver is None:
        return index(reseat)
    if math.isfinite(motion.delta_rad):
        delta = motion.delta_rad
    elif math.isfinite(motion.target_rad):
        delta = motion.target_rad - driver_angle_rad
    else:  # a timed profile: its end
        delta = motion.via[-1][1] - driver_angle_rad if motion.via else 0.0
    opening = opening_sign(driver) * delta
    slides = [(i, e) for i, e in enumerate(table) if e.kind is Kind.SLIDE and e.action is not None
              and e.action.mode is motion.mode and driver_of(e.action) is driver]
    if opening <= 0.0 or not slides:
        return index(reseat)
    best, _ = min(slides, key=lambda item: abs(math.log(item[1].step_rad / opening)))
    return best
