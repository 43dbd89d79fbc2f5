"""A manipulation problem: hand, object, start, goal and tolerances, and its loader.

Problem files are TOML in the paper's units (cm, degrees), with the unit in every key
(``d_left_cm``, ``alpha_deg``); :func:`load_problem` converts them once to SI. The schema,
its defaults (the reference hand of REFERENCE.md) and the problem-set files are
documented in ``problems/README.md``. Every bad input raises :class:`ConfigError` (an
unknown key :class:`UnknownNameError`, with a suggestion) whose one-line message names
the file and the dotted key and says what was expected and what was found. A start or
goal outside finger travel or joint limits is not a load error: it loads, and a planner
reports ``invalid_start`` / ``invalid_goal``.
"""

from __future__ import annotations

import enum
import math
import os
from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any

from vfopt.errors import ConfigError, InfeasibleStateError
from vfopt.lazy import lazy_module
from vfopt.model import (
    REFERENCE_HAND,
    REFERENCE_OBJECT,
    SLIDING_MODES,
    AngleRange,
    FingerState,
    HandGeometry,
    KinematicModel,
    Mode,
    Rectangle,
)
from vfopt.model.limits import MotionLimits
from vfopt.model.state import quarter_turns_from_deg
from vfopt.problem_sets import DEFAULT_STEP_M, GENERATOR_FUNCTIONS, GENERATORS, Orientation
from vfopt.tomlio import TomlTable, read_toml
from vfopt.tomlio import describe_value as _found

if TYPE_CHECKING:
    import numpy as np
else:
    np = lazy_module("numpy")


@dataclass(frozen=True, slots=True)
class Tolerances:
    """How close execution must come to the goal (planning itself lands on the lattice)."""

    position_m: float = 0.001
    orientation_rad: float = math.radians(10.0)


@dataclass(frozen=True, slots=True)
class Problem:
    """Move the object from ``start`` to ``goal``.

    ``true_model`` is the hand and object as they are (what a simulator uses); ``model``
    is what planners and controllers believe, equal to ``true_model`` unless the problem
    file has a ``[model]`` section. Start and goal are finger states of ``model``.
    ``source`` is the file the problem came from (None when built in code) and
    ``description`` its free-text description.
    """

    start: FingerState
    goal: FingerState
    model: KinematicModel = field(default_factory=KinematicModel)
    true_model: KinematicModel = field(default_factory=KinematicModel)
    tolerances: Tolerances = field(default_factory=Tolerances)
    limits: MotionLimits = field(default_factory=MotionLimits)
    name: str = "problem"
    source: str | None = None
    description: str = ""


# ---------------------------------------------------------------------------------------
# Public loaders
# ---------------------------------------------------------------------------------------


def load_problem(path: str | os.PathLike[str]) -> Problem:
    """Read one problem from a TOML file (cm and degrees) into SI units.

    Parameters
    ----------
    path
        A problem file with ``[start]`` and ``[goal]`` (schema: ``problems/README.md``).

    Raises
    ------
    ConfigError
        For a missing or malformed file, an unknown key (:class:`UnknownNameError`), a
        value of the wrong type or range, or a problem-set file (use :func:`load_problems`).
    """
    source = str(path)
    return problem_from_dict(read_toml(path, "a problem file (TOML)"), source)


def load_problems(path: str | os.PathLike[str]) -> list[Problem]:
    """Read a single-problem file (returns ``[problem]``) or a problem-set file.

    A set file has a ``[set]`` section instead of ``[start]`` and ``[goal]``; it expands,
    deterministically from its seed, into problems named ``<name>-1``, ``<name>-2``, ...
    (see :func:`vfopt.problem_sets.random_feasible_pairs`).
    """
    source = str(path)
    return problems_from_dict(read_toml(path, "a problem file (TOML)"), source)


def problem_from_dict(data: Mapping[str, Any], source: str = "<api>") -> Problem:
    """Build one :class:`Problem` from parsed TOML data (cm and degrees).

    ``source`` names the data in error messages (a file path, or ``"<api>"``); a path's
    stem is also the default problem name.
    """
    top = _top_table(data, source)
    if "set" in top.data:
        raise top.error(
            "set", "expected a single problem with [start] and [goal], found a problem set; use load_problems"
        )
    return _single_problem(top, _common(top))


def problems_from_dict(data: Mapping[str, Any], source: str = "<api>") -> list[Problem]:
    """Like :func:`problem_from_dict`, but also expands a problem set (``[set]``)."""
    top = _top_table(data, source)
    if "set" not in top.data:
        return [_single_problem(top, _common(top))]
    both = [name for name in ("start", "goal") if name in top.data]
    if both:
        raise top.error(
            "set", f"expected either [set] or [start] and [goal], found [set] and [{'] and ['.join(both)}]"
        )
    return _expand_set(top, _common(top))


# ---------------------------------------------------------------------------------------
# Schema
# ---------------------------------------------------------------------------------------

_HAND_KEYS = (
    "palm_width_cm",
    "finger_width_cm",
    "travel_min_cm",
    "travel_max_cm",
    "left_angle_deg",
    "right_angle_deg",
)
_OBJECT_KEYS = ("shape", "side_cm", "width_cm", "height_cm")
_FINGER_KEYS = ("d_left_cm", "d_right_cm", "alpha_deg")
_CARTESIAN_KEYS = ("x_cm", "y_cm", "yaw_deg", "mode")
_TOLERANCE_KEYS = ("position_cm", "orientation_deg")
_MODEL_KEYS = ("hand", "object")
_SET_KEYS = ("generator", "count", "seed", "orientation", "step_cm")
_LIMIT_KEYS = ("max_finger_speed_deg_s", "max_finger_accel_deg_s2", "friction_switch_s")
_TOP_KEYS = ("name", "description", "hand", "object", "model", "tolerance", "limits", "start", "goal", "set")
_MAX_SET_COUNT = 10_000


class _Shape(enum.Enum):
    SQUARE = "square"
    RECTANGLE = "rectangle"


@dataclass(frozen=True, slots=True)
class _Common:
    """What a single problem and every problem of a set share."""

    name: str
    description: str
    model: KinematicModel
    true_model: KinematicModel
    tolerances: Tolerances
    limits: MotionLimits


# ---------------------------------------------------------------------------------------
# Reading and checking values
# ---------------------------------------------------------------------------------------

def _fmt(x: float) -> str:
    return f"{x:g}"


@dataclass(frozen=True, slots=True)
class _Table(TomlTable):
    """One table of a problem file, with the problem's own reads (cm and degree ranges)."""

    def length_m(self, name: str, default_m: float, *, positive: bool = True) -> float:
        """A length in cm converted to m, or ``default_m`` (already SI) when absent."""
        value = self.number(name, "cm", positive=positive)
        return default_m if value is None else value / 100.0

    def angle_range(self, name: str, default: AngleRange) -> AngleRange:
        """``[min_deg, max_deg]`` converted to an :class:`AngleRange`, or ``default``."""
        pair = self.interval(name, "deg")
        return default if pair is None else AngleRange.from_degrees(*pair)


# ---------------------------------------------------------------------------------------
# Sections
# ---------------------------------------------------------------------------------------


def _top_table(data: Mapping[str, Any], source: str) -> _Table:
    if not isinstance(data, Mapping):
        raise ConfigError(f"expected a table of problem data, found {_found(data)}", source=source)
    top = _Table(source, "", data)
    top.check_keys(_TOP_KEYS)
    return top


def _common(top: _Table) -> _Common:
    name = top.string("name")
    if name is None:
        name = "problem" if top.source.startswith("<") else Path(top.source).stem
    elif not name.strip():
        raise top.error("name", "expected a non-empty string, found an empty one")
    description = top.string("description") or ""

    true_hand = _hand(top.table("hand"), REFERENCE_HAND)
    true_shape, true_obj = _object(top.table("object"), _Shape.SQUARE, REFERENCE_OBJECT)
    true_model = KinematicModel(true_hand, true_obj)
    model = true_model
    believed = top.table("model")
    if believed is not None:
        believed.check_keys(_MODEL_KEYS)
        _, obj = _object(believed.table("object"), true_shape, true_obj)
        model = KinematicModel(_hand(believed.table("hand"), true_hand), obj)
        if model == true_model:
            model = true_model
    return _Common(
        name, description, model, true_model, _tolerances(top.table("tolerance")), _limits(top.table("limits"))
    )


def _hand(t: _Table | None, base: HandGeometry) -> HandGeometry:
    """[hand] (or [model.hand]): each key defaults to ``base``."""
    if t is None:
        return base
    t.check_keys(_HAND_KEYS)
    travel_min = t.length_m("travel_min_cm", base.travel_min_m)
    travel_max = t.length_m("travel_max_cm", base.travel_max_m)
    if travel_min >= travel_max:
        key = "travel_max_cm" if "travel_max_cm" in t.data else "travel_min_cm"
        raise t.error(
            key,
            "expected travel_min_cm < travel_max_cm, "
            f"found {_fmt(travel_min * 100)} >= {_fmt(travel_max * 100)}",
        )
    palm_width = t.length_m("palm_width_cm", base.palm_width_m)
    finger_width = t.length_m("finger_width_cm", base.finger_width_m)
    left_range = t.angle_range("left_angle_deg", base.left_range)
    right_range = t.angle_range("right_angle_deg", base.right_range)
    try:
        return HandGeometry(palm_width, finger_width, travel_min, travel_max, left_range, right_range)
    except ConfigError as exc:  # every value is checked above; this keeps the source if not
        raise t.error(None, str(exc)) from exc


def _object(t: _Table | None, base_shape: _Shape, base: Rectangle) -> tuple[_Shape, Rectangle]:
    """[object] (or [model.object]): each key defaults to ``base``."""
    if t is None:
        return base_shape, base
    t.check_keys(_OBJECT_KEYS)
    name = t.choice("shape", [s.value for s in _Shape])
    shape = base_shape if name is None else _Shape(name)
    if shape is _Shape.SQUARE:
        for key in ("width_cm", "height_cm"):
            if key in t.data:
                raise t.error(key, "expected side_cm for shape = 'square', found width_cm/height_cm "
                              "(set shape = 'rectangle' for a rectangle)")
        side = t.number("side_cm", "cm", positive=True, required=not base.is_square)
        return shape, Rectangle.square(base.width_m if side is None else side / 100.0)
    if "side_cm" in t.data:
        raise t.error("side_cm", "expected width_cm and height_cm for shape = 'rectangle', found side_cm")
    return shape, Rectangle(t.length_m("width_cm", base.width_m), t.length_m("height_cm", base.height_m))


def _tolerances(t: _Table | None) -> Tolerances:
    default = Tolerances()
    if t is None:
        return default
    t.check_keys(_TOLERANCE_KEYS)
    orientation = t.number("orientation_deg", "deg", positive=True)
    if orientation is not None and orientation > 180.0:
        raise t.error("orientation_deg", f"expected a number > 0 and <= 180 (deg), found {_fmt(orientation)}")
    return Tolerances(
        position_m=t.length_m("position_cm", default.position_m),
        orientation_rad=default.orientation_rad if orientation is None else math.radians(orientation),
    )


def _limits(t: _Table | None) -> MotionLimits:
    default = MotionLimits()
    if t is None:
        return default
    t.check_keys(_LIMIT_KEYS)
    speed = t.number("max_finger_speed_deg_s", "deg/s", positive=True)
    accel = t.number("max_finger_accel_deg_s2", "deg/s^2", positive=True)
    switch = t.number("friction_switch_s", "s")
    if switch is not None and switch < 0:
        raise t.error("friction_switch_s", f"expected a number >= 0 (s), found {_fmt(switch)}")
    return MotionLimits(
        max_finger_speed_rad_s=default.max_finger_speed_rad_s if speed is None else math.radians(speed),
        max_finger_accel_rad_s2=default.max_finger_accel_rad_s2 if accel is None else math.radians(accel),
        friction_switch_s=default.friction_switch_s if switch is None else switch,
    )


def _single_problem(top: _Table, common: _Common) -> Problem:
    start = _pose(top, "start", common)
    goal = _pose(top, "goal", common)
    return Problem(
        start=start,
        goal=goal,
        model=common.model,
        true_model=common.true_model,
        tolerances=common.tolerances,
        limits=common.limits,
        name=common.name,
        source=top.source,
        description=common.description,
    )


_POSE_EXPECTED = (
    f"finger-space keys ({', '.join(_FINGER_KEYS)}) or Cartesian keys ({', '.join(_CARTESIAN_KEYS)})"
)


def _pose(top: _Table, name: str, common: _Common) -> FingerState:
    """[start] or [goal]: a finger state, or a Cartesian pose converted to one."""
    t = top.table(name)
    if t is None:
        raise top.error(name, f"expected a [{name}] table with {_POSE_EXPECTED}, found no such section")
    t.check_keys(_FINGER_KEYS + _CARTESIAN_KEYS)
    finger = [key for key in _FINGER_KEYS if key in t.data]
    cartesian = [key for key in _CARTESIAN_KEYS if key in t.data]
    if finger and cartesian:
        raise t.error(None, f"expected {_POSE_EXPECTED}, found both ({', '.join(finger + cartesian)})")
    if not cartesian:
        if not finger:
            raise t.error(None, f"expected {_POSE_EXPECTED}, found an empty table")
        d_left = t.number("d_left_cm", "cm", required=True)
        d_right = t.number("d_right_cm", "cm", required=True)
        alpha = t.number("alpha_deg", "deg") or 0.0
        turns = round(alpha / 90.0)
        if abs(alpha - 90.0 * turns) > 1e-9:
            raise t.error("alpha_deg", f"expected a multiple of 90 (deg), found {_fmt(alpha)}")
        assert d_left is not None and d_right is not None
        return FingerState(d_left / 100.0, d_right / 100.0, turns % 4)
    return _state_from_pose(t, common.model, common.tolerances)


def _state_from_pose(t: _Table, model: KinematicModel, tolerances: Tolerances) -> FingerState:
    """x_cm, y_cm, yaw_deg, mode: the finger state of ``model`` that puts the object there.

    The state comes from :meth:`KinematicModel.state_from_position` with the quarter
    turns nearest yaw_deg; the chain then fixes the yaw, which must be within the
    orientation tolerance of yaw_deg.
    """
    x_cm = t.number("x_cm", "cm", required=True)
    y_cm = t.number("y_cm", "cm", required=True)
    assert x_cm is not None and y_cm is not None
    yaw_deg = t.number("yaw_deg", "deg") or 0.0
    mode_name = t.choice("mode", [m.value for m in SLIDING_MODES])
    mode = Mode.SLIDE_RIGHT if mode_name is None else Mode(mode_name)
    x, y = x_cm / 100.0, y_cm / 100.0
    pose = f"the pose ({_fmt(x_cm)} cm, {_fmt(y_cm)} cm, {_fmt(yaw_deg)} deg)"
    try:
        state = model.state_from_position(x, y, quarter_turns_from_deg(yaw_deg), mode, within_travel=False)
    except InfeasibleStateError as exc:
        raise t.error(None, f"expected an object pose with a finger state in {mode.value}, "
                            f"found none for {pose}: {exc}") from None
    sol = model.chain(state, mode)
    if not (bool(sol.closes) and math.hypot(float(sol.x) - x, float(sol.y) - y) <= 1e-9):
        raise t.error(None, f"expected an object pose with a finger state in {mode.value}, "
                            f"found none for {pose}: the closed chain does not reach it")
    yaw = float(sol.yaw)
    off = math.degrees(_wrap(yaw - math.radians(yaw_deg)))
    tolerance_deg = math.degrees(tolerances.orientation_rad)
    if abs(off) > tolerance_deg:
        raise t.error(
            "yaw_deg",
            f"{pose} is not on the closed chain of {mode.value}: with its centre there the object's yaw is "
            f"{math.degrees(_wrap(yaw)):.1f} deg, {abs(off):.1f} deg off yaw_deg, more than the orientation "
            f"tolerance of {tolerance_deg:g} deg",
        )
    return state


def _wrap(angle_rad: float) -> float:
    """``angle_rad`` wrapped to [-pi, pi)."""
    return (angle_rad + math.pi) % (2.0 * math.pi) - math.pi


def _expand_set(top: _Table, common: _Common) -> list[Problem]:
    t = top.table("set")
    assert t is not None
    t.check_keys(_SET_KEYS)
    generate = GENERATOR_FUNCTIONS[t.choice("generator", GENERATORS) or "random_feasible"]
    count = t.integer("count", 1, _MAX_SET_COUNT)
    seed = t.integer("seed", 0)
    orientation = Orientation(t.choice("orientation", [o.value for o in Orientation]) or "same")
    step_m = t.length_m("step_cm", DEFAULT_STEP_M)
    try:
        pairs = generate(
            common.model,
            count,
            np.random.default_rng(seed),
            orientation,
            true_model=common.true_model,
            step_m=step_m,
        )
    except ConfigError as exc:
        raise t.error(None, str(exc)) from exc
    return [
        Problem(
            start=start,
            goal=goal,
            model=common.model,
            true_model=common.true_model,
            tolerances=common.tolerances,
        limits=common.limits,
            name=f"{common.name}-{i}",
            source=top.source,
            description=common.description,
        )
        for i, (start, goal) in enumerate(pairs, start=1)
    ]
