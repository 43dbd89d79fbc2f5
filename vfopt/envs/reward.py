r"""The environment's reward: progress toward the goal, costs of switching and of time, the ending.

Per step,

.. math::

    r_t = w_p \, (e_{t-1} - e_t) - c_s \, \Delta n_{switch} - c_t \, \Delta t
          + b \, [\text{reached}] - f \, [\text{fault}],

    e = \lVert p - p^* \rVert + \ell_q \, \frac{|\psi - \psi^*|}{\pi / 2},

with p, psi the object's TRUE centre and yaw (the simulator's; the policy sees only the
measured pose), p*, psi* the goal's (:func:`vfopt.execution.goal_pose`), ell_q the length
a quarter turn of orientation error counts as, Delta n_switch the friction switches made
during the step (counted as :func:`vfopt.execution.count_switches` counts them, so the
episode's reward charges exactly the paper's switching metric) and Delta t its hand time.
With the defaults one cm of progress earns 1, a switch costs 0.1 (a tenth of a cm), a
second 0.01, reaching the goal earns 10 and a fault (a joint limit, the end of a finger's
travel, the object lost) costs 10.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, fields

from vfopt.errors import ConfigError
from vfopt.model.state import ObjectPose


@dataclass(frozen=True, slots=True)
class RewardWeights:
    """The reward's weights (see the module docstring for the formula).

    Parameters
    ----------
    progress_per_m
        w_p: reward per metre of progress.
    quarter_turn_m
        ell_q: the distance a quarter turn of orientation error counts as.
    switch
        c_s: cost of one friction switch.
    per_second
        c_t: cost of one second of hand time.
    reached
        b: bonus when the goal is reached.
    fault
        f: penalty when the episode ends in a fault.
    """

    progress_per_m: float = 100.0
    quarter_turn_m: float = 0.02
    switch: float = 0.1
    per_second: float = 0.01
    reached: float = 10.0
    fault: float = 10.0

    def __post_init__(self) -> None:
        for f in fields(self):
            value = getattr(self, f.name)
            if isinstance(value, bool) or not (isinstance(value, (int, float)) and math.isfinite(value)
                                               and value >= 0):
                raise ConfigError(f"expected a finite number >= 0, found {value!r}", key=f"reward.{f.name}")

    def distance(self, pose: ObjectPose, goal: ObjectPose) -> float:
        """e: position error plus ell_q per quarter turn of orientation error."""
        yaw_error = abs(math.remainder(pose.yaw_rad - goal.yaw_rad, 2.0 * math.pi))
        return pose.distance_to(goal) + self.quarter_turn_m * yaw_error / (math.pi / 2.0)

    def step(self, before: float, after: float, switches: int, duration_s: float, reached: bool,
             fault: bool) -> float:
        """r_t for a step from distance ``before`` to ``after``."""
        return (self.progress_per_m * (before - after) - self.switch * switches - self.per_second * duration_s
                + (self.reached if reached else 0.0) - (self.fault if fault else 0.0))
