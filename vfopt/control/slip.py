r"""Slip, learnt: how far the sticking contact creeps while the object slides.

The model has the sticking contact fixed while the other finger's contact slides. A real
grip is not that firm: the sticking pad creeps along the slide, roughly in proportion to
it (the friction force is what the squeeze gives; REFERENCE.md section 4). With the
sliding coordinate changing by delta s, the sticking one changes by

.. math::

    \Delta t = \kappa \, \Delta s,

and :class:`SlipEstimate` learns kappa from the measured slides: after a slide along
the chain the object sits on (no re-seat), the finger states measured before and after
give one sample (delta s, delta t), and kappa is the least-squares slope through the
origin over the recent samples (older ones forgotten geometrically), with a prior:

.. math::

    \hat\kappa = \frac{w_0 \kappa_0 + \sum_i \lambda^{n-i} \Delta s_i \Delta t_i}
                      {w_0 + \sum_i \lambda^{n-i} \Delta s_i^2}.

The servo predicts every slide's end with it (the sticking contact at t + kappa delta s),
and budgets for more (:attr:`SlipEstimate.budget`, two standard deviations) where a slide
must stay clear of the ends of the travel and the joint limits
(:func:`vfopt.control.slides.creep_clear`): before the first slide is measured that is
a short first slide, after it most of the way.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from vfopt.control.slides import sliding_d, sticking_d
from vfopt.model import FingerState, Mode

PRIOR_KAPPA = 0.1
"""kappa before any slide was measured: a little creep (the model assumes none)."""
PRIOR_WEIGHT_M2 = 0.003**2
"""The prior counts as much as one measured slide of 3 mm."""
FORGETTING = 0.85
"""Each new sample weighs the older ones down by this factor (the grip varies along the workspace)."""
MIN_SLIDE_M = 0.002
"""A slide shorter than this teaches nothing (the measurement noise would dominate)."""
KAPPA_BOUNDS = (-0.9, 0.9)
"""A learnt kappa is kept within these (a wild sample must not turn the predictions around). Symmetric:
the sign of the creep is the hand's, not the servo's to assume. Under ``--faults hardware`` the measured
slides' kappa has median -0.26 and 5th percentile -0.49 (-0.55 near the ends of the travel; 89 slides of
hybrid, session 6), and a lower bound of -0.3 cut 38 % of them."""
PRIOR_STD = 0.2
"""How uncertain kappa is before any slide was measured."""
SPREAD_RELATIVE, SPREAD_MIN = 0.25, 0.02
"""How much kappa varies from slide to slide (the grip varies with the contacts and from move to move):
this fraction of it, and at least this much."""


@dataclass(frozen=True, slots=True)
class SlipEstimate:
    """The learnt creep of the sticking contact per unit slide (see the module docstring)."""

    sum_st: float = 0.0
    sum_ss: float = 0.0
    samples: int = 0

    @property
    def std(self) -> float:
        """The uncertainty of the next slide's kappa: the prior's share, and the spread between slides."""
        spread = max(SPREAD_RELATIVE * abs(self.kappa), SPREAD_MIN)
        return math.sqrt(PRIOR_STD**2 * PRIOR_WEIGHT_M2 / (PRIOR_WEIGHT_M2 + self.sum_ss) + spread**2)

    @property
    def budget(self) -> float:
        """How much more than :attr:`kappa` a slide must be safe for (two standard deviations)."""
        return 2.0 * self.std

    @property
    def kappa(self) -> float:
        value = (PRIOR_WEIGHT_M2 * PRIOR_KAPPA + self.sum_st) / (PRIOR_WEIGHT_M2 + self.sum_ss)
        return min(max(value, KAPPA_BOUNDS[0]), KAPPA_BOUNDS[1])

    def learn(self, before: FingerState, after: FingerState, chain: Mode) -> SlipEstimate:
        """With the sample of a slide along ``chain`` measured from ``before`` to ``after``."""
        ds = sliding_d(after, chain) - sliding_d(before, chain)
        dt = sticking_d(after, chain) - sticking_d(before, chain)
        if abs(ds) < MIN_SLIDE_M or before.quarter_turns % 4 != after.quarter_turns % 4:
            return self
        return SlipEstimate(FORGETTING * self.sum_st + ds * dt, FORGETTING * self.sum_ss + ds * ds, self.samples + 1)

