"""What every planner shares: the protocol, the budget and the result."""

from __future__ import annotations

import enum
import math
from collections.abc import Callable, Iterator, Mapping
from dataclasses import dataclass, field
from functools import partial
from typing import TYPE_CHECKING, Any, Protocol, runtime_checkable

from vfopt.errors import ConfigError
from vfopt.lazy import lazy_module
from vfopt.model import Action, Configuration, Mode

if TYPE_CHECKING:
    import numpy as np

    from vfopt.problem import Problem
else:
    np = lazy_module("numpy")


class PlanStatus(enum.Enum):
    EXACT = "exact"  # reached the goal (on a lattice: its nearest node)
    APPROXIMATE = "approximate"  # ended near the goal, not at it
    TIMEOUT = "timeout"  # the budget ran out first
    INFEASIBLE = "infeasible"  # the goal cannot be reached from the start
    INVALID_START = "invalid_start"
    INVALID_GOAL = "invalid_goal"

    @property
    def success(self) -> bool:
        return self in (PlanStatus.EXACT, PlanStatus.APPROXIMATE)


@dataclass(frozen=True, slots=True)
class Budget:
    """When to give up: wall time and/or node expansions (None = unlimited)."""

    time_s: float | None = 10.0
    max_expansions: int | None = None

    def __post_init__(self) -> None:
        if self.time_s is not None and not (math.isfinite(self.time_s) and self.time_s > 0):
            raise ConfigError(f"expected a finite time budget > 0 s, found {self.time_s!r}", key="time_s")
        if self.max_expansions is not None and self.max_expansions <= 0:
            raise ConfigError(f"expected max_expansions > 0, found {self.max_expansions!r}", key="max_expansions")


@dataclass(frozen=True, slots=True)
class Waypoint:
    """One step of a plan: the action that led here (None at the start) and where it led."""

    action: Action | None
    configuration: Configuration

    @property
    def mode(self) -> Mode:
        return self.configuration.mode


@dataclass(frozen=True, slots=True)
class SearchStats:
    expansions: int = 0
    generated: int = 0
    reopened: int = 0
    time_s: float = 0.0


@dataclass(frozen=True, slots=True)
class PlanMetrics:
    """The paper's measures of a plan.

    ``path_length_m``: distance travelled by the object's centre (rolls sampled along
    the four-bar). ``switches``: changes of friction configuration between consecutive
    actions. ``actions``: number of actions; ``rotations``: how many are rolls.
    """

    path_length_m: float
    switches: int
    actions: int
    rotations: int


@dataclass(frozen=True, slots=True)
class Solution:
    """One plan an anytime search published: when (s since the solve began), its cost, the
    bound proven for it (cost <= bound x optimal; None when none is), expansions so far."""

    time_s: float
    cost: float
    bound: float | None
    expansions: int


class StateRows:
    """(d_L, d_R, k) rows, shape (n, 3), made by ``make()`` when first read (``PlanResult.expanded``).

    A lattice planner keeps its expanded nodes as keys and makes the array only for a reader
    (a plot, a test): ``vfopt plan`` printing a summary makes none, and need not import numpy.
    Reads as the array does where the readers use it: ``np.asarray(rows)``, ``len``,
    ``shape``, indexing, iteration.
    """

    __slots__ = ("_array", "_make")

    def __init__(self, make: Callable[[], np.ndarray]) -> None:
        self._make = make
        self._array: np.ndarray | None = None

    @property
    def array(self) -> np.ndarray:
        if self._array is None:
            self._array = self._make()
        return self._array

    def __array__(self, dtype: Any = None, copy: bool | None = None) -> np.ndarray:
        return self.array if dtype is None else self.array.astype(dtype)

    @property
    def shape(self) -> tuple[int, ...]:
        return tuple(self.array.shape)

    def __len__(self) -> int:
        return len(self.array)

    def __getitem__(self, index: Any) -> Any:
        return self.array[index]

    def __iter__(self) -> Iterator[Any]:
        return iter(self.array)

    def __repr__(self) -> str:
        return f"StateRows({self.array!r})"

    def __reduce__(self) -> tuple[Any, ...]:  # pickled as the array (not the lattice it is made from)
        return StateRows, (partial(_given, self.array),)


def _given(array: np.ndarray) -> np.ndarray:
    return array


def no_states() -> np.ndarray:
    return np.zeros((0, 3))


@dataclass(frozen=True, slots=True)
class PlanResult:
    """The outcome of ``Planner.solve``; a failed search is a status, not an exception.

    ``suboptimality_bound`` is the guaranteed factor over the optimal lattice cost
    (1.0 = optimal), or None when nothing is guaranteed. ``expanded`` holds the
    (d_L, d_R, k) of every expanded node, in order, for plots (may be empty).
    ``waypoints`` is empty unless a plan (possibly partial, on timeout) exists.
    ``improvements`` holds every plan an anytime planner published, in order (ARA*: falling
    cost or bound); :attr:`solutions` is what reports read.
    """

    status: PlanStatus
    message: str
    solver: str
    params: Mapping[str, object]
    waypoints: tuple[Waypoint, ...] = ()
    cost: float = math.nan
    suboptimality_bound: float | None = None
    stats: SearchStats = field(default_factory=SearchStats)
    metrics: PlanMetrics = field(default_factory=lambda: PlanMetrics(0.0, 0, 0, 0))
    expanded: np.ndarray | StateRows = field(default_factory=lambda: StateRows(no_states))
    improvements: tuple[Solution, ...] = ()

    @property
    def success(self) -> bool:
        return self.status.success

    @property
    def solutions(self) -> tuple[Solution, ...]:
        """The plans over time: an anytime planner's ``improvements``, else the one plan of a
        successful result (at the end of its solve), else none."""
        if self.improvements:
            return self.improvements
        if self.success and self.waypoints:
            return (Solution(self.stats.time_s, self.cost, self.suboptimality_bound, self.stats.expansions),)
        return ()

    @property
    def actions(self) -> tuple[Action, ...]:
        return tuple(w.action for w in self.waypoints if w.action is not None)


@runtime_checkable
class Planner(Protocol):
    """A planner is configured when created (see the registry) and then solves problems."""

    name: str

    @property
    def params(self) -> Mapping[str, object]: ...

    def solve(self, problem: Problem, budget: Budget | None = None) -> PlanResult: ...


def count_switches(actions: tuple[Action, ...]) -> int:
    """Changes of friction configuration along a sequence of actions."""
    frictions = [_FRICTION[a] for a in actions]
    return sum(1 for before, after in zip(frictions, frictions[1:]) if before != after)


_FRICTION = {a: a.mode.friction for a in Action}  # each action's friction configuration, read once
