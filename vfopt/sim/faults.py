"""What goes wrong on the simulated hand, each fault configurable and seeded by the hand's generator."""

from __future__ import annotations

import math
from dataclasses import dataclass, fields

from vfopt.errors import ConfigError

MOTOR_TICK_RAD = 2.0 * math.pi / 4096.0
"""One Dynamixel position tick (4096 per revolution, REFERENCE.md section 7)."""


@dataclass(frozen=True, slots=True)
class Faults:
    """The simulated hand's imperfections.

    Parameters
    ----------
    slip_bias, slip_std
        Slip: while the object slides, its sticking contact creeps along the sticking
        pad, in the direction of the slide, by (slip_bias + slip_std * N(0, 1)) times the
        slide's length at each step.
    roll_slip_std_m
        Each contact coordinate shifts by N(0, std) when a roll completes.
    step_scale_std
        A position move falls short or overshoots: it travels g times the commanded
        distance, g ~ N(1, step_scale_std) drawn per move.
    position_noise_rad
        Where a position move settles: its target plus N(0, std) (actuator noise).
    encoder_noise_rad
        Noise of each encoder reading, N(0, std).
    quantum_rad
        Motor resolution: targets and readings are rounded to it (0: none).
    grip_min
        The weakest squeeze, as a fraction of the nominal ``SQUEEZE_CURRENT_A``, that holds
        the object while the other finger moves; weaker drops it (slip also grows as
        nominal / commanded squeeze).
    switch_delay_s, switch_jitter_s
        A friction surface finishes switching switch_delay_s + U(0, switch_jitter_s) after
        the nominal switching time (``MotionLimits.friction_switch_s``), which is when the
        hand reports the new state: a finger moved right after the report still moves
        under the old friction.
    """

    slip_bias: float = 0.06
    slip_std: float = 0.04
    roll_slip_std_m: float = 0.0005
    step_scale_std: float = 0.03
    position_noise_rad: float = math.radians(0.1)
    encoder_noise_rad: float = math.radians(0.02)
    quantum_rad: float = MOTOR_TICK_RAD
    switch_delay_s: float = 0.0
    switch_jitter_s: float = 0.05
    grip_min: float = 0.3

    def __post_init__(self) -> None:
        for f in fields(self):
            value = getattr(self, f.name)
            if not (isinstance(value, int | float) and math.isfinite(value)):
                raise ConfigError(f"expected a finite number, found {value!r}", key=f"faults.{f.name}")
            if f.name != "slip_bias" and value < 0:
                raise ConfigError(f"expected a number >= 0, found {value!r}", key=f"faults.{f.name}")
        if self.step_scale_std > 0.5:
            raise ConfigError(f"expected a number <= 0.5, found {self.step_scale_std!r}", key="faults.step_scale_std")

    @classmethod
    def none(cls) -> Faults:
        """An ideal hand: no slip, exact moves, exact encoders, friction switches on time."""
        return cls(0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, grip_min=0.0)
