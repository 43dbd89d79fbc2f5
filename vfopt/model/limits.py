"""Motion limits of the hand: how fast fingers turn and friction surfaces switch."""

from __future__ import annotations

import math
from dataclasses import dataclass

from vfopt.errors import ConfigError


@dataclass(frozen=True, slots=True)
class MotionLimits:
    """Speed limits that give "time taken" a meaning.

    Parameters
    ----------
    max_finger_speed_rad_s
        Largest finger angular speed (both fingers).
    max_finger_accel_rad_s2
        Largest finger angular acceleration.
    friction_switch_s
        Time for the friction servos to change a surface (about 0.5 s on the real hand).
    """

    max_finger_speed_rad_s: float = 0.5
    max_finger_accel_rad_s2: float = 2.0
    friction_switch_s: float = 0.5

    def __post_init__(self) -> None:
        for name in ("max_finger_speed_rad_s", "max_finger_accel_rad_s2"):
            value = getattr(self, name)
            if not (math.isfinite(value) and value > 0):
                raise ConfigError(f"expected a finite number > 0, found {value!r}", key=name)
        if not (math.isfinite(self.friction_switch_s) and self.friction_switch_s >= 0):
            raise ConfigError(
                f"expected a finite number >= 0, found {self.friction_switch_s!r}", key="friction_switch_s"
            )
