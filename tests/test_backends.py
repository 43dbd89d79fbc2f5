"""The rules every hand backend enforces (vfopt/backends.py): no friction change that drops the object."""

from __future__ import annotations

import pytest

from vfopt.backends import check_friction_change
from vfopt.errors import ConfigError
from vfopt.model.state import Friction

HH = (Friction.HIGH, Friction.HIGH)
HL = (Friction.HIGH, Friction.LOW)
LH = (Friction.LOW, Friction.HIGH)
LL = (Friction.LOW, Friction.LOW)
ALL = {"hh": HH, "hl": HL, "lh": LH, "ll": LL}


def _text(friction: tuple[Friction, Friction]) -> str:
    return f"{{{friction[0].value}, {friction[1].value}}}"


@pytest.mark.parametrize(
    ("before", "after"), [(a, b) for a in ALL for b in ALL], ids=[f"{a}-to-{b}" for a in ALL for b in ALL]
)
def test_exactly_the_changes_that_drop_the_object_are_refused(before: str, after: str) -> None:
    """All 16 (before, after) pairs: {low, low} and a direct swap of the held finger, either way."""
    old, new = ALL[before], ALL[after]
    if new == LL:
        with pytest.raises(ConfigError, match=r"expected at least one friction surface high, found \{low, low\}"):
            check_friction_change(old, new)
    elif {old, new} == {HL, LH}:
        message = (
            f"expected a change of the held finger to go through {{high, high}}, "
            f"found {_text(old)} -> {_text(new)}"
        )
        with pytest.raises(ConfigError) as raised:
            check_friction_change(old, new)
        assert str(raised.value) == message
    else:
        check_friction_change(old, new)  # through {high, high}, or no change of the held finger
