"""A manipulation problem: hand, object, start, goal and tolerances, and its loader."""

from __future__ import annotations

import math
from dataclasses import dataclass, field

from vfopt.model import FingerState, KinematicModel


@dataclass(frozen=True, slots=True)
class Tolerances:
    """How close execution must come to the goal (planning itself lands on the lattice)."""

    position_m: float = 0.001
    orientation_rad: float = math.radians(10.0)


@dataclass(frozen=True, slots=True)
class Problem:
    """Move the object from ``start`` to ``goal``.

    ``true_model`` is the hand and object as they are (what a simulator uses); ``model``
    is what planners and controllers believe, equal to ``true_model`` unless the problem
    file has a ``[model]`` section. Start and goal are finger states of ``model``.
    """

    start: FingerState
    goal: FingerState
    model: KinematicModel = field(default_factory=KinematicModel)
    true_model: KinematicModel = field(default_factory=KinematicModel)
    tolerances: Tolerances = field(default_factory=Tolerances)
    name: str = "problem"
    source: str | None = None


# ---------------------------------------------------------------------------------------
# Loading problems from TOML (the schema is documented in problems/README.md)
# ---------------------------------------------------------------------------------------
