""":func:`vfopt.frozen.replace` makes the object :func:`dataclasses.replace` makes, and refuses what it refuses."""

from __future__ import annotations

import dataclasses
import math

import pytest

from vfopt import frozen
from vfopt.control.servo_state import Phase, ServoState
from vfopt.model import FingerState, Mode
from vfopt.model.state import Friction


@dataclasses.dataclass(frozen=True, slots=True)
class Checked:
    value: float

    def __post_init__(self) -> None:
        if self.value < 0:
            raise ValueError(f"expected a value >= 0, found {self.value}")


@dataclasses.dataclass(frozen=True, slots=True)
class Derived:
    value: float
    double: float = dataclasses.field(init=False, default=0.0)


def _state() -> ServoState:
    return ServoState(Phase.MEASURE, (Friction.HIGH, Friction.LOW), Mode.SLIDE_RIGHT, 0.0)


@pytest.mark.parametrize("changes", (
    {}, {"iteration": 3}, {"phase": Phase.MOVE, "missed": 2, "seen_frame_s": 1.5},
    {"last_k": 2, "jump_bias": (0.001, -0.002), "slide_from": (FingerState(0.09, 0.1, 1), Mode.SLIDE_LEFT)},
    {"best_error_m": math.nan},
))
def test_a_servo_state_is_the_same_object_dataclasses_makes(changes: dict[str, object]) -> None:
    state = dataclasses.replace(_state(), goal_index=4, best_error_m=0.01)
    fast, slow = frozen.replace(state, **changes), dataclasses.replace(state, **changes)
    assert type(fast) is ServoState and fast is not state
    for field in dataclasses.fields(ServoState):
        assert getattr(fast, field.name) is getattr(slow, field.name), field.name
    with pytest.raises(dataclasses.FrozenInstanceError):
        fast.iteration = 9  # type: ignore[misc]


def test_what_dataclasses_refuses_or_checks_goes_to_it() -> None:
    with pytest.raises(TypeError, match="unexpected keyword argument 'no_such_field'"):
        frozen.replace(_state(), no_such_field=1)
    with pytest.raises(ValueError, match="expected a value >= 0, found -1"):
        frozen.replace(Checked(1.0), value=-1.0)  # __post_init__ runs
    assert frozen.replace(Derived(2.0), value=3.0) == Derived(3.0)
    with pytest.raises(ValueError, match="init=False"):
        frozen.replace(Derived(2.0), double=1.0)
