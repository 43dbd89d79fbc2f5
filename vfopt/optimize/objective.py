r"""What the refiner minimises: a weighted sum of time, path length and smoothness.

.. math::

    J = w_t \, \frac{T}{1\,\mathrm{s}} + w_l \, \frac{L}{1\,\mathrm{cm}}
        + w_s \, \frac{S}{1\,\mathrm{rad^2/s^3}},

with T the time the fingers move (the friction switches add a constant), L the object
path length (polyline through the knots) and S the integral of the squared finger angular
accelerations (second differences over the knots). Each preset puts its weight on one
term and small ones on the others, which makes the optimum unique (time alone leaves the
knots of a segment free; length or smoothness alone would leave the durations free).
"""

from __future__ import annotations

import enum
import math
from collections.abc import Mapping
from dataclasses import dataclass

from vfopt.errors import ConfigError


class ObjectiveKind(enum.Enum):
    TIME = "time"
    LENGTH = "length"
    SMOOTH = "smooth"


@dataclass(frozen=True, slots=True)
class Objective:
    """Weights of time, path length and smoothness; each finite and >= 0, not all 0."""

    time: float = 1.0
    length: float = 0.0
    smooth: float = 1e-4

    def __post_init__(self) -> None:
        for name in ("time", "length", "smooth"):
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, int | float) or not math.isfinite(value) or value < 0:
                raise ConfigError(f"expected a finite weight >= 0, found {value!r}", key=f"objective.{name}")
        if self.time == 0 and self.length == 0 and self.smooth == 0:
            raise ConfigError("expected at least one weight > 0, found all three 0", key="objective")
        if self.time == 0:
            raise ConfigError(
                "expected a time weight > 0 (without it the durations are unbounded: slower is always "
                "smoother), found 0",
                key="objective.time",
            )

    @classmethod
    def preset(cls, kind: ObjectiveKind) -> Objective:
        return _PRESETS[kind]

    @classmethod
    def parse(
        cls, kind: str | ObjectiveKind = ObjectiveKind.TIME, weights: Mapping[str, object] | None = None
    ) -> Objective:
        """A preset, with some weights overridden (``{"length": 0.5}``); names and values are checked."""
        if not isinstance(kind, ObjectiveKind):
            try:
                kind = ObjectiveKind(kind)
            except ValueError:
                names = ", ".join(k.value for k in ObjectiveKind)
                raise ConfigError(f"expected one of {names}, found {kind!r}", key="objective") from None
        base = cls.preset(kind)
        values: dict[str, object] = {"time": base.time, "length": base.length, "smooth": base.smooth}
        for name, value in (weights or {}).items():
            if name not in values:
                raise ConfigError(
                    f"expected a weight named time, length or smooth, found {name!r}", key="objective"
                )
            if isinstance(value, str):
                try:
                    value = float(value)
                except ValueError:
                    raise ConfigError(f"expected a number, found {value!r}", key=f"objective.{name}") from None
            values[name] = value
        return cls(**values)  # type: ignore[arg-type]

    @property
    def kind(self) -> ObjectiveKind:
        """The preset term with the largest weight (for reports)."""
        terms = {ObjectiveKind.TIME: self.time, ObjectiveKind.LENGTH: self.length, ObjectiveKind.SMOOTH: self.smooth}
        return max(terms, key=lambda k: terms[k])


_PRESETS = {
    ObjectiveKind.TIME: Objective(time=1.0, length=0.0, smooth=1e-4),
    ObjectiveKind.LENGTH: Objective(time=1e-3, length=1.0, smooth=1e-4),
    ObjectiveKind.SMOOTH: Objective(time=1e-2, length=0.0, smooth=1.0),
}
