"""The visual servo's parameters (:class:`IbvsParams`), shared by IBVS, hybrid and replan."""

from __future__ import annotations

import enum
import math
from dataclasses import dataclass

from vfopt.errors import ConfigError


class ServoKind(enum.Enum):
    """Which servo: vfopt's, or the paper's alone (``vfopt run --servo``).

    ``FULL``: the law, the slide selection and the orientation strategy, with what vfopt
    adds: routes and escapes out of dead ends (:mod:`vfopt.control.recovery`), rolling at
    the nearest fit where the extreme position proves out of reach (and, on the way to it,
    where the roll fits and the object is as far out as it, or the approach has stopped
    getting closer), the learnt re-seat jump, and the pose predicted from the encoders
    while the marker is hidden. ``PAPER``:
    the law, the slide selection and the paper's orientation rule only (section V-A), the
    baseline the paper's "visual servoing" row is.
    """

    FULL = "full"
    PAPER = "paper"


ROLL_RULES = ("extreme", "first-fit", "nearest")
"""Where IBVS rolls to fix a label error (:attr:`IbvsParams.roll_at`)."""


@dataclass(frozen=True, slots=True)
class IbvsParams:
    """The servo's parameters.

    Parameters
    ----------
    gain
        lambda, per iteration.
    tolerance_m
        Stop when the measured position is this close (None: half the problem's position
        tolerance, leaving the other half for the measurement's own error).
    max_iterations, max_time_s
        Caps: iterations (measure, move) and hand time. 240 iterations: under
        ``--faults hardware`` the last approach's re-seats land 2 mm off at random and a
        try succeeds about one time in five, so a run still making its tries ran into 120
        (set F, session 6: replan pairs 3, 6 and 22 ended at 120 iterations 0.2 to 0.7 cm
        away, and reached with 240 after 159 to 209); the stall window still ends a run
        that stopped getting closer.
    stall_iterations, stall_progress_m
        Stalled when the error toward the current target has not dropped by
        ``stall_progress_m`` over ``stall_iterations`` iterations.
    max_step_m, min_step_m
        Bounds of one slide along the sliding finger.
    settle_s
        A measurement frame must be exposed this long after a move ended.
    max_missed_frames
        Consecutive frames without the marker that end the run (lost_marker), counted once
        the prediction (``predict_s``) has run out: 10 s at 30 frames/s. The hand holds still
        meanwhile, so waiting costs only time; occlusions come in overlapping bursts (with
        1 s events at 1 Hz, set F of session 6 lost the marker for more than 3 s in 4 of
        60 runs, each of which ended lost_marker at 90 frames).
    frame_timeout_s
        Time without any new frame that ends the run (lost_marker).
    switch_penalty
        Added to the residual |J theta_dot - v_ref| / |v_ref| of a slide that needs a
        friction switch (0: the paper's plain choice).
    near_m, near_switch_penalty
        Within ``near_m`` of the target the switch penalty is ``near_switch_penalty`` and
        the step rule is ``"decompose"``: each re-seat moves the object by an amount the
        believed model predicts only roughly, and near the goal that error, and the
        paper rule's full-speed steps across the goal, would keep the servo switching
        back and forth.
    roll_margin_rad
        How far past the believed end of a roll its driver is commanded (the hand stops
        it where the object wedges).
    roll_clearance_m
        A roll starts only where the believed model finds it feasible also this far away
        in d_L and d_R; the staging target lies twice as deep inside the feasible region.
    max_roll_attempts
        Rolls that may fail to change the label before giving up (not_reached).
    step_rule
        How far a slide goes: ``"paper"`` (the default: as far as v_ref asks, along the
        chosen slide, section V-A) or ``"decompose"`` (the chosen slide's share of the
        two slides that together give v_ref: fewer iterations and switches).
    roll_at
        Where an orientation step rolls. ``"extreme"`` (the default, the paper's rule,
        section V-A): move to the extreme position where the roll fits (the leftmost for
        CCW, the rightmost for CW), then roll. ``"first-fit"``: head the same way, but roll
        as soon as the roll fits on the way (shorter paths, fewer switches).
        ``"nearest"``: head for the nearest state where the roll fits.
    servo
        :class:`ServoKind` (or its value): vfopt's servo, or the paper's alone.
    predict_s
        While the object marker is not seen, the servo decides on the pose predicted from
        the encoders through its model for up to this long after it was last seen
        (0: never; the paper's servo never does); after that, missed frames count
        toward ``max_missed_frames``.
    finish_m, finish_fraction
        Within ``finish_m`` of the goal (with its label) the last approach decides
        (:mod:`vfopt.control.finish`): it slides onto the goal pose once the sticking
        contact is within ``finish_fraction`` of the tolerance of the goal's, else re-seats.
    extreme_tolerance_m
        With ``"extreme"``, the roll starts within this distance of the extreme position.
        Where the approach stalls short of it, the servo rolls if the roll fits there,
        else heads for the nearest state where it fits and rolls there (the extreme is
        out of reach from here: Fig. 4 stalls 2.2 cm short of it). vfopt's servo also rolls where
        the object is at least as far out that way as the extreme position, less this tolerance
        (:meth:`~vfopt.control.orientation.RollStaging.as_extreme`).
    extreme_patience
        With ``"extreme"``, vfopt's servo also rolls where the roll fits once the approach to the
        extreme position has made no progress for this many iterations (the stall window's
        ``stall_iterations`` end it; by then the object may have left every place the roll fits).
    approach_restarts
        vfopt's IBVS starts its approach to the goal, or to a roll's staging position, afresh (a
        fresh stall window, the law before any route) this many times per run where it stalls,
        as hybrid and replan plan again where following their plan stalls (0: the first stall
        ends the run). Near a goal a few degrees from a joint limit re-seats are safe only
        centimetres back, and each of the route's returns lands the sticking contact millimetres
        off at random (the re-seat's landing spread): a return is a try, and one stall window
        holds two or three of them; toward a staging state at such a place the law and the
        escapes take the object to and fro (session 10, the six tuning sets: 11 of 13 stalls
        toward the goal, and 2 of 3 toward a staging position, then reached).
    """

    gain: float = 0.7
    tolerance_m: float | None = None
    max_iterations: int = 240
    max_time_s: float = 400.0
    stall_iterations: int = 12
    stall_progress_m: float = 0.0003
    max_step_m: float = 0.02
    min_step_m: float = 0.0002
    settle_s: float = 0.1
    max_missed_frames: int = 300
    frame_timeout_s: float = 2.0
    switch_penalty: float = 0.0
    near_m: float = 0.003
    near_switch_penalty: float = 0.5
    roll_margin_rad: float = math.radians(12.0)
    roll_clearance_m: float = 0.0015
    max_roll_attempts: int = 3
    roll_at: str = "extreme"
    extreme_tolerance_m: float = 0.002
    extreme_patience: int = 6
    approach_restarts: int = 8
    step_rule: str = "paper"
    servo: ServoKind = ServoKind.FULL
    predict_s: float = 1.0
    finish_m: float = 0.008
    finish_fraction: float = 1.0

    def __post_init__(self) -> None:
        if not isinstance(self.servo, ServoKind):
            try:
                object.__setattr__(self, "servo", ServoKind(self.servo))
            except ValueError:
                names = ", ".join(k.value for k in ServoKind)
                raise ConfigError(f"expected servo among {names}, found {self.servo!r}", key="ibvs.servo") from None
        if self.step_rule not in ("paper", "decompose"):
            raise ConfigError(f"expected step_rule 'paper' or 'decompose', found {self.step_rule!r}",
                              key="ibvs.step_rule")
        if self.roll_at not in ROLL_RULES:
            raise ConfigError(f"expected roll_at among {', '.join(ROLL_RULES)}, found {self.roll_at!r}",
                              key="ibvs.roll_at")
        positive = ("gain", "max_time_s", "stall_progress_m", "max_step_m", "min_step_m", "frame_timeout_s",
                    "extreme_tolerance_m")
        for name in positive:
            value = getattr(self, name)
            if not (math.isfinite(value) and value > 0):
                raise ConfigError(f"expected a number > 0, found {value!r}", key=f"ibvs.{name}")
        for name in ("settle_s", "switch_penalty", "near_m", "near_switch_penalty", "roll_margin_rad",
                     "roll_clearance_m", "predict_s", "finish_m", "finish_fraction"):
            value = getattr(self, name)
            if not (math.isfinite(value) and value >= 0):
                raise ConfigError(f"expected a number >= 0, found {value!r}", key=f"ibvs.{name}")
        counts = ("max_iterations", "stall_iterations", "max_missed_frames", "max_roll_attempts", "extreme_patience")
        for name in counts:
            if getattr(self, name) < 1:
                raise ConfigError(f"expected an integer >= 1, found {getattr(self, name)!r}", key=f"ibvs.{name}")
        if self.approach_restarts < 0:
            raise ConfigError(f"expected an integer >= 0, found {self.approach_restarts!r}",
                              key="ibvs.approach_restarts")
        if self.gain > 2.0:
            raise ConfigError(f"expected a gain <= 2 (per iteration), found {self.gain!r}", key="ibvs.gain")
        if self.min_step_m >= self.max_step_m:
            raise ConfigError(f"expected min_step_m < max_step_m, found {self.min_step_m} >= {self.max_step_m}",
                              key="ibvs.min_step_m")
        if self.tolerance_m is not None and not (math.isfinite(self.tolerance_m) and self.tolerance_m > 0):
            raise ConfigError(f"expected a tolerance > 0 m or None, found {self.tolerance_m!r}", key="ibvs.tolerance_m")

    @property
    def paper(self) -> bool:
        """Whether this is the paper's servo alone (no recoveries, no learnt jump, no prediction)."""
        return self.servo is ServoKind.PAPER
