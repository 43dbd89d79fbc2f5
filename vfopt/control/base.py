"""What every controller shares: the protocol, its input and its output.

A controller is pure: ``step(state, feedback)`` returns the command to send, its next
state and a verdict, and changes nothing else. Its state is an immutable value of the
controller's own type, so a run can be replayed, a state inspected or a step tested
alone. The run loop (:mod:`vfopt.execution`) owns the backend and the detector and calls
``start`` once with the first feedback, then ``step`` once per control period.
"""

from __future__ import annotations

import enum
from dataclasses import dataclass
from typing import TYPE_CHECKING, Generic, Protocol, TypeVar, runtime_checkable

from vfopt.backends import Command, Observation
from vfopt.model import Configuration
from vfopt.model.state import ObjectPose

if TYPE_CHECKING:
    from vfopt.problem import Problem
    from vfopt.vision.detect import MarkerObservation

S = TypeVar("S")


class Verdict(enum.Enum):
    """What a controller says after a step."""

    CONTINUE = "continue"
    DONE = "done"  # its program is finished (feedforward); the run loop judges the result
    REACHED = "reached"  # measured within its tolerance of the goal
    NOT_REACHED = "not_reached"  # gave up at an iteration or time cap
    STALLED = "stalled"  # no progress over its stall window
    LOST_MARKER = "lost_marker"  # no marker detection for too long

    @property
    def final(self) -> bool:
        return self is not Verdict.CONTINUE


@dataclass(frozen=True, slots=True)
class Feedback:
    """One control period's input: the backend's observation and the marker seen in its frame.

    ``marker`` is None when there was no frame, or the frame showed no marker.
    """

    observation: Observation
    marker: MarkerObservation | None = None

    @property
    def t_s(self) -> float:
        return self.observation.t_s

    @property
    def measured(self) -> ObjectPose | None:
        return None if self.marker is None else self.marker.pose


class EventKind(enum.Enum):
    """What a controller reports having done at a step (a sample event in ``vfopt.run/1``)."""

    REPLAN = "replan"  # planned again from the measured state (vfopt.control.replan)


@dataclass(frozen=True, slots=True)
class ControlEvent:
    """Something a controller did at a step: its kind, a message, and named values (SI units)."""

    kind: EventKind
    message: str = ""
    values: tuple[tuple[str, float | int | str | None], ...] = ()


@dataclass(frozen=True, slots=True)
class StepNote:
    """What a controller adds to the run's sample of the step it decided on (docs/formats.md).

    ``object_predicted``: the pose it used in place of a marker it did not see (predicted
    from the encoders through its model); ``object_width_m`` and ``object_width_std_m``:
    its online estimate of the object's size, where it makes one.
    """

    events: tuple[ControlEvent, ...] = ()
    object_predicted: ObjectPose | None = None
    object_width_m: float | None = None
    object_width_std_m: float | None = None


@dataclass(frozen=True, slots=True)
class ControlOutput(Generic[S]):
    """A controller's answer: the command, its next state, whether it is finished, and a note for the sample."""

    command: Command
    state: S
    verdict: Verdict = Verdict.CONTINUE
    message: str = ""
    note: StepNote | None = None


def goal_configuration(problem: Problem) -> Configuration:
    """The goal as a configuration of the believed model: what every controller aims at
    (:meth:`~vfopt.model.KinematicModel.goal_configuration`)."""
    return problem.model.goal_configuration(problem.goal)


@runtime_checkable
class Controller(Protocol[S]):
    """A controller of the VF hand (feedforward, IBVS, hybrid)."""

    @property
    def name(self) -> str: ...

    def start(self, feedback: Feedback) -> S:
        """The state to begin with, given the first feedback after ``reset``."""
        ...

    def step(self, state: S, feedback: Feedback) -> ControlOutput[S]:
        """The command for this period and the next state; pure."""
        ...
