r"""Finger angle <-> motor ticks: one linear map per finger, fitted from measured poses.

The fingers are tendon driven (REFERENCE.md section 7): a motor's position and its
finger's angle are related by a line that drifts with the thread's tension, so it is
measured, stored in ``hardware/vf_hand.toml`` (:mod:`vfopt.hardware.config`) and refitted
by ``vfopt hw calibrate``:

.. math::

    n(\theta) = n_0 + k\,\theta, \qquad \theta(n) = \frac{n - n_0}{k},

with :math:`n` the motor's position in ticks (4096 per revolution), :math:`n_0`
(``offset_ticks``) the ticks at :math:`\theta = 0` and :math:`k` (``ticks_per_rad``) signed:
its sign says which way the motor turns as the finger's angle grows. The left finger
opens as :math:`\theta_L` grows, the right one as :math:`\theta_R` shrinks (REFERENCE.md
section 1), so on a mirror-symmetric hand the two signs differ.

The fit (:meth:`FingerCalibration.fit`) takes the encoder as exact and the measured
angle as noisy (a protractor or the camera reads a finger to a fraction of a degree, the
encoder to 0.09 deg of motor), so it regresses the angle on the ticks,

.. math::

    \min_{a, b} \sum_i (\theta_i - a - b\,n_i)^2, \qquad k = 1/b, \quad n_0 = -a/b,

and reports the rms of :math:`\theta_i - \theta(n_i)` in radians.
"""

from __future__ import annotations

import math
import numbers
from collections.abc import Sequence
from dataclasses import dataclass, replace

import numpy as np

from vfopt.backends import Finger
from vfopt.errors import ConfigError


def _finite(value: object) -> bool:
    return isinstance(value, numbers.Real) and not isinstance(value, bool) and math.isfinite(float(value))


@dataclass(frozen=True, slots=True)
class FingerCalibration:
    """One finger's map n = offset_ticks + ticks_per_rad * theta (see the module docstring).

    Parameters
    ----------
    offset_ticks
        Motor ticks at theta = 0.
    ticks_per_rad
        Signed slope: the sign says which way the motor turns as theta grows.
    """

    offset_ticks: float
    ticks_per_rad: float

    def __post_init__(self) -> None:
        if not _finite(self.offset_ticks):
            raise ConfigError(f"expected a finite number of ticks, found {self.offset_ticks!r}", key="offset_ticks")
        if not (_finite(self.ticks_per_rad) and self.ticks_per_rad != 0.0):
            raise ConfigError(f"expected a finite, non-zero slope, found {self.ticks_per_rad!r}", key="ticks_per_rad")

    @classmethod
    def from_degrees(cls, offset_ticks: float, ticks_per_deg: float) -> FingerCalibration:
        """From the file's units: ticks at 0 deg and ticks per degree."""
        return cls(float(offset_ticks), float(ticks_per_deg) * 180.0 / math.pi)

    @property
    def ticks_per_deg(self) -> float:
        return self.ticks_per_rad * math.pi / 180.0

    def ticks_exact(self, theta_rad: float) -> float:
        """n(theta), unrounded."""
        return self.offset_ticks + self.ticks_per_rad * theta_rad

    def ticks(self, theta_rad: float) -> int:
        """n(theta) rounded to the nearest tick: a goal position the motor takes."""
        return round(self.ticks_exact(theta_rad))

    def theta_rad(self, ticks: float) -> float:
        """theta(n) = (n - offset_ticks) / ticks_per_rad."""
        return (ticks - self.offset_ticks) / self.ticks_per_rad

    @classmethod
    def fit(cls, theta_rad: Sequence[float], ticks: Sequence[float]) -> tuple[FingerCalibration, float]:
        """Least-squares calibration from >= 2 measured poses, and its rms residual in rad.

        Parameters
        ----------
        theta_rad
            The finger angle measured at each pose.
        ticks
            The motor's present position at each pose.

        Returns
        -------
        (calibration, rms_rad)
            The map minimising the squared angle residuals theta_i - theta(n_i) (module
            docstring), and their root mean square (0 for two poses).

        Raises
        ------
        ConfigError
            Fewer than two poses, lengths that differ, non-finite values, or poses that
            do not determine a line (all at one angle, or all at one motor position).
        """
        theta = np.asarray(theta_rad, dtype=float).ravel()
        n = np.asarray(ticks, dtype=float).ravel()
        if theta.size != n.size:
            raise ConfigError(f"expected as many angles as positions, found {theta.size} and {n.size}")
        if theta.size < 2:
            raise ConfigError(f"expected at least 2 measured poses, found {theta.size}")
        if not (np.isfinite(theta).all() and np.isfinite(n).all()):
            raise ConfigError("expected finite angles and positions, found NaN or infinity")
        n_spread = float(np.ptp(n))
        if n_spread < 1.0:
            raise ConfigError(
                f"expected poses at different motor positions, found all within {n_spread:g} ticks "
                "(did the motor move between poses?)"
            )
        if float(np.ptp(theta)) < 1e-6:
            raise ConfigError(
                f"expected poses at different finger angles, found all at {math.degrees(float(theta[0])):g} deg"
            )
        n_mean, theta_mean = float(n.mean()), float(theta.mean())
        dn = n - n_mean
        slope = float(dn @ (theta - theta_mean)) / float(dn @ dn)  # b: rad per tick
        if abs(slope) < 1e-12:
            raise ConfigError("expected the finger angle to change with the motor position, found no correlation")
        intercept = theta_mean - slope * n_mean  # a
        calibration = cls(offset_ticks=-intercept / slope, ticks_per_rad=1.0 / slope)
        residual = theta - (intercept + slope * n)
        return calibration, float(math.sqrt(float(np.mean(residual**2))))


@dataclass(frozen=True, slots=True)
class HandCalibration:
    """Both fingers' calibrations."""

    left: FingerCalibration
    right: FingerCalibration

    def finger(self, which: Finger) -> FingerCalibration:
        return self.left if which is Finger.LEFT else self.right

    def with_finger(self, which: Finger, calibration: FingerCalibration) -> HandCalibration:
        """A copy with ``which`` finger's calibration replaced (what ``vfopt hw calibrate`` writes)."""
        return replace(self, left=calibration) if which is Finger.LEFT else replace(self, right=calibration)


NOMINAL_TICKS_PER_DEG = 9.1
"""About 1.25 deg of finger per motor degree (4096 / 360 / 1.25 = 9.10 ticks/deg): 0.01 rev
of motor is then 4.5 deg of finger, as REFERENCE.md section 7 reports for the original's
step size."""

DEFAULT_CALIBRATION = HandCalibration(
    left=FingerCalibration.from_degrees(1229.0, NOMINAL_TICKS_PER_DEG),
    right=FingerCalibration.from_degrees(2867.0, -NOMINAL_TICKS_PER_DEG),
)
"""A plausible nominal hand: each motor at mid-turn (2048 ticks = 1229 + 90 x 9.1) with its
finger upright (90 deg), the motors mirrored (the left one's ticks grow as its finger opens, the right
one's as its finger opens too, i.e. as theta_R shrinks). The emulator uses it; a real hand
must be calibrated (``vfopt hw calibrate``)."""
