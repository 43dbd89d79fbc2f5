"""A time-stamped trajectory of the hand: what refiners produce and controllers execute."""

from __future__ import annotations

from collections.abc import Iterator
from dataclasses import dataclass

from vfopt.model import FingerState, Mode, ObjectPose


@dataclass(frozen=True, slots=True)
class TrajectorySample:
    """The hand and object at time ``t_s``; ``mode`` is the friction mode in force."""

    t_s: float
    mode: Mode
    theta_left_rad: float
    theta_right_rad: float
    state: FingerState
    object: ObjectPose


@dataclass(frozen=True, slots=True)
class Trajectory:
    """Samples in time order. Consecutive samples of one mode form a segment."""

    samples: tuple[TrajectorySample, ...]

    def __post_init__(self) -> None:
        times = [s.t_s for s in self.samples]
        if any(b < a for a, b in zip(times, times[1:])):
            raise ValueError("trajectory samples must be in time order")

    @property
    def duration_s(self) -> float:
        return self.samples[-1].t_s - self.samples[0].t_s if self.samples else 0.0

    @property
    def path_length_m(self) -> float:
        return sum(a.object.distance_to(b.object) for a, b in zip(self.samples, self.samples[1:]))

    def segments(self) -> Iterator[tuple[Mode, tuple[TrajectorySample, ...]]]:
        """(mode, samples) of each maximal run of one mode."""
        start = 0
        for i in range(1, len(self.samples) + 1):
            if i == len(self.samples) or self.samples[i].mode is not self.samples[start].mode:
                yield self.samples[start].mode, self.samples[start:i]
                start = i

    @property
    def switches(self) -> int:
        """Changes of friction configuration between consecutive segments."""
        frictions = [mode.friction for mode, _ in self.segments() if mode is not Mode.NONE]
        return sum(1 for a, b in zip(frictions, frictions[1:]) if a != b)
