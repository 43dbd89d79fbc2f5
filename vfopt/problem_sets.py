"""Problem sets: random feasible start/goal pairs on the planning lattice.

The paper's Table II evaluates each method on "5 randomly chosen sets of feasible start
and goal states" per task. :func:`random_feasible_pairs` draws such pairs reproducibly
from a :class:`numpy.random.Generator`; problem-set files (``[set]`` in
``problems/*.toml``), the tests and the experiments all use it, so they agree on what
"feasible" means:

- start and goal are nodes of the lattice with step ``step_m`` anchored at the lower end
  of finger travel, d = travel_min + i * step (lattice indices are drawn, not floats);
- each is feasible in a sliding mode of ``model`` and, when given, of ``true_model``; and
  the true object fits at the goal's pose (:func:`goal_pose_fits`: with a model error the
  same pose needs other contact distances, which may lie beyond travel);
- the goal is reachable from the start on :meth:`Lattice.build` ``(model, step_m, start)``
  (:meth:`Lattice.reachable`);
- they differ by at least ``min_separation_m`` in |dd_L| + |dd_R|;
- the orientation rule holds (:class:`Orientation`).
"""

from __future__ import annotations

import enum
import math
from collections.abc import Callable
from typing import TYPE_CHECKING

from vfopt.errors import ConfigError, InfeasibleStateError, UnknownNameError
from vfopt.lazy import lazy_module
from vfopt.model import SLIDING_MODES, FingerState, KinematicModel, kinematics
from vfopt.names import suggestion
from vfopt.planning.lattice import Grid, Lattice
from vfopt.planning.lattice_cache import SHARED

if TYPE_CHECKING:
    import numpy as np
else:
    np = lazy_module("numpy")

DEFAULT_STEP_M = 0.001
"""The paper's 1 mm discretisation of d_L and d_R."""

MIN_SEPARATION_M = 0.01
"""Least |dd_L| + |dd_R| between a start and its goal."""

GENERATORS = ("random_feasible", "hard", "one_roll")
"""Names accepted by ``[set] generator`` (:data:`GENERATOR_FUNCTIONS` maps them to functions)."""

HARD_MARGIN_M = 0.01
"""``hard`` sets: start and goal each have a d within this of an end of finger travel."""

_ATTEMPTS_PER_PAIR = 50
_ATTEMPTS_MIN = 200


class Orientation(enum.Enum):
    """How a goal's orientation label relates to its start's.

    ``SAME``: goal alpha = start alpha (a position-only task, Table II task 1).
    ``DIFFERENT``: goal alpha != start alpha (position and orientation, tasks 2 and 3).
    """

    SAME = "same"
    DIFFERENT = "different"

    @classmethod
    def parse(cls, value: Orientation | str) -> Orientation:
        """``value`` as an :class:`Orientation`; an unknown name raises :class:`UnknownNameError`."""
        if isinstance(value, Orientation):
            return value
        names = [o.value for o in cls]
        if value in names:
            return cls(value)
        hint = suggestion(str(value), names)
        raise UnknownNameError(
            f"expected one of {', '.join(map(repr, names))}, found {value!r}{hint}", key="orientation"
        )


def random_feasible_pairs(
    model: KinematicModel,
    count: int,
    rng: np.random.Generator,
    orientation: Orientation | str,
    *,
    true_model: KinematicModel | None = None,
    step_m: float = DEFAULT_STEP_M,
    min_separation_m: float = MIN_SEPARATION_M,
    node_filter: Callable[[Lattice], np.ndarray] | None = None,
    quarter_turns: int | tuple[int, ...] | None = None,
) -> list[tuple[FingerState, FingerState]]:
    """Draw ``count`` distinct feasible (start, goal) pairs, reproducibly.

    Parameters
    ----------
    model
        What the planner believes; start and goal are finger states of this model and
        the goal must be reachable from the start on its lattice.
    count
        Number of pairs, >= 1.
    rng
        The only source of randomness: the same generator state gives the same pairs.
    orientation
        :class:`Orientation` (or its value): goal label equal to, or different from,
        the start's.
    true_model
        The hand and object as they are (Table II task 3: the model believes a 2.0 cm
        cube, the true one is 2.5 cm); start and goal must also be feasible in it, and the
        goal's pose must be one the true object can take (:func:`goal_pose_fits`).
    step_m
        Lattice step gamma_slide (m).
    min_separation_m
        Least |d_L' - d_L| + |d_R' - d_R| between start and goal (m).
    node_filter
        Optional further rule on start and goal: a (4, n_left, n_right) bool mask of the
        lattice's nodes (as :func:`hard_pairs` uses).
    quarter_turns
        Optional: the goal's label is the start's plus this many quarter turns (mod 4), or
        plus one of these many.

    Returns
    -------
    list of (FingerState, FingerState)
        Pairs in the order drawn. Each d is travel_min + i * step_m for an integer i.

    Raises
    ------
    ConfigError
        For a bad count, step or orientation, or when too few pairs satisfy the rules
        (for example a true model in which no lattice node is feasible).

    Notes
    -----
    A start is drawn uniformly among the lattice nodes feasible in both models, then a
    goal uniformly among the nodes reachable from it that are feasible in both models,
    far enough away and of the right orientation; a start without such a goal, or a
    pair drawn before, is redrawn. The lattice is built once (or taken from the
    process's lattice store, :mod:`vfopt.planning.lattice_cache`): every start lies on
    the same grid, so the lattice through any start is this one.
    """
    if isinstance(count, bool) or not isinstance(count, int) or count < 1:
        raise ConfigError(f"expected an integer count >= 1, found {count!r}", key="count")
    if not (isinstance(step_m, (int, float)) and math.isfinite(step_m) and step_m > 0.0):
        raise ConfigError(f"expected a lattice step > 0 (m), found {step_m!r}", key="step")
    if not (math.isfinite(min_separation_m) and min_separation_m >= 0.0):
        raise ConfigError(f"expected a separation >= 0 (m), found {min_separation_m!r}", key="min_separation")
    rule = Orientation.parse(orientation)
    if true_model == model:
        true_model = None

    hand = model.hand
    anchor = FingerState(hand.travel_min_m, hand.travel_min_m, 0)
    lattice = SHARED.get(model, Grid.through(hand, step_m, anchor))
    shape = (4, lattice.n_left, lattice.n_right)
    node_ok = (lattice.slide_ok[SLIDING_MODES[0]] | lattice.slide_ok[SLIDING_MODES[1]]).ravel()
    if true_model is not None:
        node_ok &= _grid_feasible(true_model, lattice).ravel()
    if node_filter is not None:
        node_ok &= node_filter(lattice).ravel()
    candidates = np.flatnonzero(node_ok)
    if candidates.size == 0:
        raise ConfigError(
            "expected lattice nodes feasible in a sliding mode of "
            + ("both the model and the true model" if true_model is not None else "the model")
            + ", found none"
        )
    k_of, i_left_of, i_right_of = (a.ravel() for a in np.indices(shape))
    min_steps = min_separation_m / step_m - 1e-9

    pairs: list[tuple[FingerState, FingerState]] = []
    seen: set[tuple[int, int]] = set()
    attempts = max(_ATTEMPTS_MIN, _ATTEMPTS_PER_PAIR * count)
    for _ in range(attempts):
        if len(pairs) == count:
            break
        start_key = int(candidates[rng.integers(candidates.size)])
        k0, il0, ir0 = int(k_of[start_key]), int(i_left_of[start_key]), int(i_right_of[start_key])
        goal_ok = lattice.reachable(start_key) & node_ok
        goal_ok &= (np.abs(i_left_of - il0) + np.abs(i_right_of - ir0)) >= min_steps
        goal_ok &= (k_of == k0) if rule is Orientation.SAME else (k_of != k0)
        if quarter_turns is not None:
            offsets = (quarter_turns,) if isinstance(quarter_turns, int) else quarter_turns
            goal_ok &= np.isin((k_of - k0) % 4, [q % 4 for q in offsets])
        goals = np.flatnonzero(goal_ok)
        if goals.size == 0:
            continue
        goal_key = int(goals[rng.integers(goals.size)])
        start, goal = lattice.state(start_key), lattice.state(goal_key)
        # The planner checks endpoints with the scalar API: agree with it exactly.
        if (start_key, goal_key) in seen or not all(
            m.feasible_modes(s) for m in (model, true_model) if m is not None for s in (start, goal)
        ):
            continue
        if true_model is not None and not goal_pose_fits(model, true_model, goal):
            continue
        seen.add((start_key, goal_key))
        pairs.append((start, goal))
    if len(pairs) < count:
        raise ConfigError(
            f"expected {count} feasible start/goal pairs (orientation {rule.value!r}), "
            f"found only {len(pairs)} in {attempts} draws"
        )
    return pairs


def goal_pose_fits(model: KinematicModel, true_model: KinematicModel, goal: FingerState) -> bool:
    """Whether the true object can be put at the pose ``goal`` stands for in ``model``.

    The controllers aim at the goal's pose (:meth:`KinematicModel.goal_configuration` of the
    believed model), not its finger state: on a larger true object that pose needs other
    contact distances, which can lie beyond a finger's travel or a joint limit. Such a goal
    cannot be reached by any controller, so a pair set with a model error leaves it out.
    The pose must have a feasible finger state of ``true_model`` on the same chain.
    """
    aim = model.goal_configuration(goal)
    try:
        state = true_model.state_from_position(aim.object.x_m, aim.object.y_m, goal.quarter_turns, aim.mode)
    except InfeasibleStateError:
        return False
    return true_model.is_feasible(state, aim.mode)


def _grid_feasible(model: KinematicModel, lattice: Lattice) -> np.ndarray:
    """(4, n_left, n_right) bool: the lattice's nodes feasible in a sliding mode of ``model``."""
    d_left = lattice.d0_left_m + lattice.step_m * np.arange(lattice.n_left)
    d_right = lattice.d0_right_m + lattice.step_m * np.arange(lattice.n_right)
    grid_left, grid_right = np.meshgrid(d_left, d_right, indexing="ij")
    hand = model.hand
    ok = np.zeros((4, lattice.n_left, lattice.n_right), dtype=bool)
    for k in range(4):
        for mode in SLIDING_MODES:
            sol = kinematics.chain(hand, model.obj, mode, grid_left, grid_right, k)
            ok[k] |= kinematics.feasible(hand, sol, grid_left, grid_right)
    return ok


def hard_pairs(
    model: KinematicModel,
    count: int,
    rng: np.random.Generator,
    orientation: Orientation | str,
    *,
    true_model: KinematicModel | None = None,
    step_m: float = DEFAULT_STEP_M,
    margin_m: float = HARD_MARGIN_M,
) -> list[tuple[FingerState, FingerState]]:
    """Like :func:`random_feasible_pairs`, near the ends of finger travel and half a turn apart.

    Start and goal each have d_L or d_R within ``margin_m`` of travel_min or travel_max,
    where a roll (which shifts d_L and d_R by the object's width) often does not fit, and
    the goal's label is the start's plus two quarter turns, so a plan needs at least two
    rolls, mostly made away from where it starts and ends.
    ``orientation`` must be ``"different"`` (the only rule these pairs satisfy).
    """
    _require_different(orientation, "hard", "goals half a turn from the start")
    if not (math.isfinite(margin_m) and margin_m > 0.0):
        raise ConfigError(f"expected a margin > 0 (m), found {margin_m!r}", key="margin")
    hand = model.hand

    def near_travel_ends(lattice: Lattice) -> np.ndarray:
        d_left = lattice.d0_left_m + lattice.step_m * np.arange(lattice.n_left)
        d_right = lattice.d0_right_m + lattice.step_m * np.arange(lattice.n_right)
        near_left = (d_left <= hand.travel_min_m + margin_m + 1e-9) | (d_left >= hand.travel_max_m - margin_m - 1e-9)
        near_right = (d_right <= hand.travel_min_m + margin_m + 1e-9) | (
            d_right >= hand.travel_max_m - margin_m - 1e-9
        )
        near = near_left[:, None] | near_right[None, :]
        return np.broadcast_to(near, (4, lattice.n_left, lattice.n_right))

    return random_feasible_pairs(
        model, count, rng, Orientation.DIFFERENT, true_model=true_model, step_m=step_m,
        node_filter=near_travel_ends, quarter_turns=2,
    )


def _require_different(orientation: Orientation | str, generator: str, why: str) -> None:
    if Orientation.parse(orientation) is not Orientation.DIFFERENT:
        raise ConfigError(
            f"expected orientation 'different' for generator {generator!r} ({why}), "
            f"found {Orientation.parse(orientation).value!r}",
            key="orientation",
        )


def one_roll_pairs(
    model: KinematicModel,
    count: int,
    rng: np.random.Generator,
    orientation: Orientation | str,
    *,
    true_model: KinematicModel | None = None,
    step_m: float = DEFAULT_STEP_M,
) -> list[tuple[FingerState, FingerState]]:
    """Like :func:`random_feasible_pairs`, with the goal's label a quarter turn from the
    start's, either way: every plan rolls once (or three times the other way).
    ``orientation`` must be ``"different"``."""
    _require_different(orientation, "one_roll", "goals a quarter turn from the start")
    return random_feasible_pairs(
        model, count, rng, Orientation.DIFFERENT, true_model=true_model, step_m=step_m, quarter_turns=(1, 3)
    )


GENERATOR_FUNCTIONS: dict[str, Callable[..., list[tuple[FingerState, FingerState]]]] = {
    "random_feasible": random_feasible_pairs,
    "hard": hard_pairs,
    "one_roll": one_roll_pairs,
}
"""``[set] generator`` name -> function(model, count, rng, orientation, *, true_model, step_m)."""
