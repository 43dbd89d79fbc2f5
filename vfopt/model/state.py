"""Finger-space states, object poses, friction modes and actions."""

from __future__ import annotations

import enum
import math
from dataclasses import dataclass


class Friction(enum.Enum):
    HIGH = "high"
    LOW = "low"

    __hash__ = object.__hash__  # (see Mode)


class Mode(enum.Enum):
    """Friction configuration of the two pads and what it makes the object do.

    ``SLIDE_RIGHT`` is {high, low}: the object sticks to the left pad and slides along
    the right finger (REFERENCE.md calls it R-mode). ``SLIDE_LEFT`` is {low, high}.
    ``ROTATE`` is {high, high}: the object rolls 90 deg about its corners.
    """

    SLIDE_LEFT = "slide_left"
    SLIDE_RIGHT = "slide_right"
    ROTATE = "rotate"
    NONE = "none"

    _friction: tuple[Friction, Friction]  # set once per member below: no dict lookup in hot loops

    # An enum's own hash (of its name) is Python code, some 40 of them a servo decision (dict and cache keys);
    # members are singletons compared by identity, so the identity hash is as good a hash, and C code.
    __hash__ = object.__hash__

    @property
    def friction(self) -> tuple[Friction, Friction]:
        """(left pad, right pad)."""
        return self._friction


_FRICTION = {
    Mode.SLIDE_LEFT: (Friction.LOW, Friction.HIGH),
    Mode.SLIDE_RIGHT: (Friction.HIGH, Friction.LOW),
    Mode.ROTATE: (Friction.HIGH, Friction.HIGH),
    Mode.NONE: (Friction.HIGH, Friction.HIGH),
}


class Action(enum.Enum):
    """The six actions of the paper's Table I, rotations named in the gripper frame.

    ``ROTATE_CCW`` rolls the object +90 deg about +z: (d_L + w, d_R - w, alpha + 90);
    ``ROTATE_CW`` the opposite. (The paper's table calls the first one clockwise
    because it looks from the camera.)
    """

    LEFT_SLIDE_UP = "left_slide_up"
    LEFT_SLIDE_DOWN = "left_slide_down"
    RIGHT_SLIDE_UP = "right_slide_up"
    RIGHT_SLIDE_DOWN = "right_slide_down"
    ROTATE_CCW = "rotate_ccw"
    ROTATE_CW = "rotate_cw"

    __hash__ = object.__hash__  # (see Mode)

    # Set once per member below. An enum's hash is Python code, so a dict lookup per call
    # (or a tuple search) cost more than the rest of a step of a plan's waypoints.
    _mode: Mode
    _is_rotation: bool

    @property
    def mode(self) -> Mode:
        return self._mode

    @property
    def is_rotation(self) -> bool:
        return self._is_rotation


_ACTION_MODE = {
    Action.LEFT_SLIDE_UP: Mode.SLIDE_LEFT,
    Action.LEFT_SLIDE_DOWN: Mode.SLIDE_LEFT,
    Action.RIGHT_SLIDE_UP: Mode.SLIDE_RIGHT,
    Action.RIGHT_SLIDE_DOWN: Mode.SLIDE_RIGHT,
    Action.ROTATE_CCW: Mode.ROTATE,
    Action.ROTATE_CW: Mode.ROTATE,
}

for _mode in Mode:
    _mode._friction = _FRICTION[_mode]
for _action in Action:
    _action._mode = _ACTION_MODE[_action]
    _action._is_rotation = _action in (Action.ROTATE_CCW, Action.ROTATE_CW)
del _mode, _action

SLIDE_ACTIONS = (
    Action.LEFT_SLIDE_UP,
    Action.LEFT_SLIDE_DOWN,
    Action.RIGHT_SLIDE_UP,
    Action.RIGHT_SLIDE_DOWN,
)


def normalize_quarter_turns(k: int) -> int:
    """Orientation labels repeat every full turn: k in {0, 1, 2, 3}."""
    return k % 4


def alpha_deg(k: int) -> float:
    """The orientation label in degrees, in (-180, 180]."""
    return {0: 0.0, 1: 90.0, 2: 180.0, 3: -90.0}[k % 4]


def quarter_turns_from_deg(alpha: float) -> int:
    """The quarter-turn label nearest to ``alpha`` degrees, normalised to 0..3."""
    return normalize_quarter_turns(round(alpha / 90.0))


@dataclass(frozen=True, slots=True)
class FingerState:
    """s = (d_L, d_R, alpha): where the object sits along each finger, and its label.

    d is measured from a finger's pivot to the object's far (fingertip-side) edge along
    that finger (REFERENCE.md section 2). On the finger the object slides on, d is the
    coordinate of the touching far-face corner, plus the flush length when the touching
    corner is the palm-side one, so that d stays continuous when the corner changes.
    """

    d_left_m: float
    d_right_m: float
    quarter_turns: int = 0

    @property
    def alpha_deg(self) -> float:
        return alpha_deg(self.quarter_turns)


@dataclass(frozen=True, slots=True)
class ObjectPose:
    """Planar object pose in the gripper frame."""

    x_m: float
    y_m: float
    yaw_rad: float

    def distance_to(self, other: ObjectPose) -> float:
        return math.hypot(self.x_m - other.x_m, self.y_m - other.y_m)


@dataclass(frozen=True, slots=True)
class Configuration:
    """One solution of the closed chain: finger angles and the object pose."""

    state: FingerState
    mode: Mode
    theta_left_rad: float
    theta_right_rad: float
    object: ObjectPose
