"""The servo on the object as the frames show it: the model adapted to the estimated size.

The servo measures, compares and predicts through a model (:class:`~vfopt.control.servo_core.ServoCore`);
with the wrong object size (Table II task 3: 2.0 cm believed, 2.5 cm true) every re-seat
lands millimetres from where that model says, the finger states it measures on the two
chains disagree, and its safety margins are off. The object's size is estimated from every
frame (:mod:`vfopt.control.estimate`, kept in ``ServoState.size``); :class:`ModelSwitch`
holds one servo per estimated width (the believed object scaled, widths rounded to
:attr:`AdaptParams.width_step_m`) and moves the servo onto the estimate once it is sure
enough, with a margin against flapping between widths. The goal stays the same pose; its
finger state is that pose's in the adapted model. vfopt's IBVS and hybrid servo on the
adapted model; replan also plans on it. The paper's servo never adapts.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import TYPE_CHECKING

from vfopt.control.base import goal_configuration
from vfopt.control.motion import MotionSettings
from vfopt.control.segments import Segment
from vfopt.control.servo import Fresh, Servo
from vfopt.control.servo_params import IbvsParams
from vfopt.control.servo_state import Measurement, ServoState
from vfopt.control.slides import clamp_to_travel
from vfopt.errors import ConfigError, InfeasibleStateError
from vfopt.frozen import replace
from vfopt.model import SLIDING_MODES, Configuration, KinematicModel, Rectangle

if TYPE_CHECKING:
    from vfopt.problem import Problem
    from vfopt.vision.camera import Camera
    from vfopt.vision.markers import MarkerLayout


@dataclass(frozen=True, slots=True)
class AdaptParams:
    """When the servo's model takes the estimated object size.

    Parameters
    ----------
    adapt_std_m
        Once the size estimate's standard deviation is below this, and it is two standard
        deviations (and at least one ``width_step_m``) from the model's width ...
    width_step_m
        ... the model takes it, rounded to this (each width is one servo, and for replan
        one planning lattice).
    """

    adapt_std_m: float = 0.0008
    width_step_m: float = 0.0002

    def __post_init__(self) -> None:
        for name in ("adapt_std_m", "width_step_m"):
            value = getattr(self, name)
            if not (math.isfinite(value) and value > 0):
                raise ConfigError(f"expected a number > 0, found {value!r}", key=f"adapt.{name}")


@dataclass(frozen=True, slots=True)
class ModelSwitch:
    """One servo per estimated object width for ``problem`` (memoised; see the module docstring)."""

    problem: Problem
    params: IbvsParams
    adapt: AdaptParams = field(default_factory=AdaptParams)
    camera: Camera | None = None
    layout: MarkerLayout | None = None
    settings: MotionSettings | None = None
    _servos: dict[float, Servo] = field(default_factory=dict, init=False, repr=False, compare=False)
    _segments: dict[tuple[float, tuple[Segment, ...]], tuple[Segment, ...]] = field(
        default_factory=dict, init=False, repr=False, compare=False)

    @property
    def believed_width_m(self) -> float:
        return self.problem.model.obj.width_m

    def width_of(self, state: ServoState) -> float:
        """The width of the model ``state`` is on (the believed one until it moved)."""
        return self.believed_width_m if state.model_width_m is None else state.model_width_m

    def servo_for(self, width_m: float) -> Servo:
        """The servo on the object ``width_m`` wide (the believed one scaled)."""
        found = self._servos.get(width_m)
        if found is None:
            found = Servo.for_problem(self.problem_for(width_m), self.params, self.camera, self.layout,
                                      self.settings)
            if len(self._servos) > 16:
                self._servos.clear()
            self._servos[width_m] = found
        return found

    def problem_for(self, width_m: float) -> Problem:
        """``problem`` with the object ``width_m`` wide, and the goal pose's finger state in that model."""
        believed = self.problem.model
        if width_m == believed.obj.width_m:
            return self.problem
        model = self.model_for(width_m)
        goal = goal_configuration(self.problem)
        try:
            state = model.state_from_position(goal.object.x_m, goal.object.y_m, goal.state.quarter_turns, goal.mode,
                                          within_travel=False)  # as before travel was checked there
        except InfeasibleStateError:
            state = self.problem.goal
        # a goal at the end of the travel lies a fraction of a millimetre beyond it on a slightly wider object
        state, _ = clamp_to_travel(model.hand, state)
        if not model.is_feasible(state, goal.mode):
            raise InfeasibleStateError(f"the goal pose has no feasible finger state on a {width_m * 100:.2f} cm object")
        return replace(self.problem, model=model, goal=state)

    def model_for(self, width_m: float) -> KinematicModel:
        believed = self.problem.model
        scale = width_m / believed.obj.width_m
        return KinematicModel(believed.hand, Rectangle(believed.obj.width_m * scale, believed.obj.height_m * scale))

    def wanted_width(self, state: ServoState) -> float:
        """The width the model should have now: the size estimate's, once sure and far enough; else the same."""
        width = self.width_of(state)
        size, p = state.size, self.adapt
        if size is None or size.width_std_m > p.adapt_std_m:
            return width
        if abs(size.width_m - width) < max(p.width_step_m, 2.0 * size.width_std_m):
            return width
        return round(size.width_m / p.width_step_m) * p.width_step_m

    def follow(self, fresh: Fresh) -> tuple[Servo, Fresh, bool]:
        """The servo for the model ``fresh`` calls for, ``fresh`` measured through it, and whether it moved.

        A moved model forgets the re-seat jump learnt on the old one (it predicts the jump
        itself) and the last approach's tries.
        """
        state = fresh.state
        width = self.wanted_width(state)
        try:
            servo = self.servo_for(width)
            if not _rolls_fit(servo, fresh.measurement):
                raise InfeasibleStateError(f"no roll the goal still needs fits a {width * 100:.2f} cm object")
        except InfeasibleStateError:  # the goal pose (or its rolls) does not fit that object: stay on the model in use
            width = self.width_of(state)
            servo = self.servo_for(width)
        moved = width != self.width_of(state)
        if moved:
            state = replace(state, model_width_m=width, jump_bias=(0.0, 0.0), prediction=None, finish_tries=0)
        measurement: Measurement = servo.remeasure(fresh) if moved else fresh.measurement
        return servo, replace(fresh, state=state, measurement=measurement), moved

    def segments_for(self, segments: tuple[Segment, ...], width_m: float,
                     made_on_m: float | None = None) -> tuple[Segment, ...]:
        """``segments`` (on the believed model, or the one ``made_on_m`` wide) with their ends on the
        model ``width_m`` wide: the same poses."""
        if width_m == (self.believed_width_m if made_on_m is None else made_on_m):
            return segments
        key = (width_m, segments)
        found = self._segments.get(key)
        if found is None:
            model = self.model_for(width_m)
            found = tuple(replace(s, start=_moved(s.start, model), end=_moved(s.end, model)) for s in segments)
            if len(self._segments) > 16:
                self._segments.clear()
            self._segments[key] = found
        return found


def _rolls_fit(servo: Servo, m: Measurement) -> bool:
    """Whether, with the goal's label still to be made, the servo's model lets some roll start anywhere.

    An object too wide for the gripper to roll has no staging state; a size estimate that says so is
    more likely off than the task impossible (set E1 pair 6, session 6: the first frames said 2.92 and
    2.72 cm for the 2.5 cm cube, and IBVS ended at once, "no state where a ccw roll fits").
    """
    if (servo.goal.state.quarter_turns - m.quarter_turns) % 4 == 0:
        return True
    return any(len(servo.rolls.grid(ccw, m.quarter_turns)) for ccw in (True, False))


def _moved(config: Configuration, model: KinematicModel) -> Configuration:
    """``config``'s pose on its chain in ``model`` (unchanged where it is not a sliding one or does not fit)."""
    if config.mode not in SLIDING_MODES:
        return config
    pose = config.object
    try:
        state = model.state_from_position(pose.x_m, pose.y_m, config.state.quarter_turns, config.mode,
                                          within_travel=False)  # as before travel was checked there
    except InfeasibleStateError:
        return config
    if not model.is_feasible(state, config.mode):
        return config
    return model.configuration(state, config.mode)
