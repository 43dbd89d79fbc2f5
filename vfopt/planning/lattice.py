"""The planning lattice: integer keys over finger space and its feasible edges.

States are s = (d_L, d_R, k) with d = d0 + i * step (i an integer, the lattice anchored at
the start state so that the start is exactly a node) and k the orientation label in
quarter turns modulo 4. A node's key is the integer ((k * n_left) + i_left) * n_right +
i_right. All feasibility is computed once, vectorised, when the lattice is built:

- a slide edge of mode m from a to b exists when both a and b close in mode m within
  limits (a 1 mm step of a continuous chain; the refiner checks in between);
- a roll edge exists when the whole roll closes within limits without penetration
  (:func:`vfopt.model.roll.roll_feasible`) and its end lies on the lattice.

A lattice depends on the model and its :class:`Grid` only; planners take theirs from the
process's store (:mod:`vfopt.planning.lattice_cache`), which also says how a start off the
grid is treated.
"""

from __future__ import annotations

import array
import math
import sys
from collections.abc import Callable, Iterator, Mapping, Sequence
from dataclasses import dataclass, field
from functools import partial
from typing import TYPE_CHECKING, Generic, TypeVar

from vfopt.lazy import lazy_module
from vfopt.model import Action, FingerState, KinematicModel, Mode, kinematics, roll
from vfopt.model.direct import direct_constructor
from vfopt.model.geometry import HandGeometry
from vfopt.model.roll import roll_feasible, roll_shift

if TYPE_CHECKING:
    import numpy as np
else:
    np = lazy_module("numpy")

ACTIONS = tuple(Action)
_finger_state = direct_constructor(FingerState)


@dataclass(frozen=True, slots=True)
class Grid:
    """Where the lattice's nodes are: d_L = d0_left + i * step for i < n_left, d_R alike.

    Everything :meth:`Lattice.build` computes is a function of the model and the grid, so
    (model, grid) is what a lattice cache is keyed by (:mod:`vfopt.planning.lattice_cache`).
    """

    step_m: float
    d0_left_m: float
    d0_right_m: float
    n_left: int
    n_right: int

    @classmethod
    def through(cls, hand: HandGeometry, step_m: float, anchor: FingerState) -> Grid:
        """The grid of step ``step_m`` with ``anchor`` on a node, spanning the finger travel."""
        if not (math.isfinite(step_m) and step_m > 0.0):
            raise ValueError(f"expected a lattice step > 0, found {step_m!r}")

        def axis(anchor_d: float) -> tuple[float, int]:
            below = math.floor((anchor_d - hand.travel_min_m) / step_m + 1e-9)
            above = math.floor((hand.travel_max_m - anchor_d) / step_m + 1e-9)
            below, above = max(below, 0), max(above, 0)
            return anchor_d - below * step_m, below + above + 1

        d0_left, n_left = axis(anchor.d_left_m)
        d0_right, n_right = axis(anchor.d_right_m)
        return cls(step_m, d0_left, d0_right, n_left, n_right)


@dataclass(frozen=True, slots=True)
class Lattice:
    """Feasibility tables of one model on one grid; build with :meth:`build`.

    ``successors[a][key]`` is the key reached from ``key`` by action ``ACTIONS[a]``, or -1
    where that action is infeasible: flat Python lists, fast to index in a search loop.
    """

    model: KinematicModel
    step_m: float
    d0_left_m: float
    d0_right_m: float
    n_left: int
    n_right: int
    slide_ok: FlagTables[Mode]  # (4, n_left, n_right) bool, node feasible in the mode
    roll_ok: FlagTables[bool]  # ccw -> (4, n_left, n_right) bool
    roll_steps: dict[bool, tuple[tuple[int, int], ...]]  # ccw -> per k: (di_left, di_right)
    roll_rounding_m: float  # largest |roll shift - lattice shift|
    successors: tuple[list[int], ...]  # per action in ACTIONS: successor key, or -1
    # Memo of node_chains (a pure function of the fields above), filled on first use; None:
    # asked once by repeated_chains.
    _chains: dict[int, NodeChains | None] = field(default_factory=dict, compare=False, repr=False)
    # The chains and roll paths a disk cache file holds (computed when it was written), or None.
    stored: StoredPaths | None = field(default=None, compare=False, repr=False)

    @classmethod
    def build(cls, model: KinematicModel, step_m: float, anchor: FingerState) -> Lattice:
        """The lattice of ``model`` with step ``step_m`` and ``anchor`` on a node."""
        return cls.on_grid(model, Grid.through(model.hand, step_m, anchor))

    @classmethod
    def on_grid(cls, model: KinematicModel, grid: Grid) -> Lattice:
        """The lattice of ``model`` on ``grid``: every feasibility check, vectorised."""
        hand = model.hand
        step_m = grid.step_m
        d0_left, n_left, d0_right, n_right = grid.d0_left_m, grid.n_left, grid.d0_right_m, grid.n_right
        d_left = d0_left + step_m * np.arange(n_left)
        d_right = d0_right + step_m * np.arange(n_right)
        grid_left, grid_right = np.meshgrid(d_left, d_right, indexing="ij")

        slide_ok: dict[Mode, np.ndarray] = {}
        for mode in (Mode.SLIDE_LEFT, Mode.SLIDE_RIGHT):
            by_parity = _per_parity(model, partial(_slide_feasible, model, mode, grid_left, grid_right))
            slide_ok[mode] = np.stack([by_parity[k % 2] for k in range(4)])

        roll_ok: dict[bool, np.ndarray] = {}
        roll_steps: dict[bool, tuple[tuple[int, int], ...]] = {}
        rounding = 0.0
        for ccw in (True, False):
            by_parity = _per_parity(model, partial(roll_feasible, hand, model.obj, ccw, grid_left, grid_right))
            roll_ok[ccw] = np.stack([by_parity[k % 2] for k in range(4)])
            steps = []
            for k in range(4):
                dl, dr, _ = roll_shift(model.obj, ccw, k)
                il, ir = round(dl / step_m), round(dr / step_m)
                rounding = max(rounding, abs(dl - il * step_m), abs(dr - ir * step_m))
                steps.append((il, ir))
            roll_steps[ccw] = tuple(steps)
        successors = _successor_tables(n_left, n_right, slide_ok, roll_ok, roll_steps)
        return cls(
            model,
            step_m,
            d0_left,
            d0_right,
            n_left,
            n_right,
            FlagTables.of_arrays(slide_ok),
            FlagTables.of_arrays(roll_ok),
            roll_steps,
            rounding,
            successors,
        )

    # -- keys ------------------------------------------------------------------------
    @property
    def grid(self) -> Grid:
        return Grid(self.step_m, self.d0_left_m, self.d0_right_m, self.n_left, self.n_right)

    @property
    def size(self) -> int:
        return 4 * self.n_left * self.n_right

    def key(self, i_left: int, i_right: int, k: int) -> int:
        return ((k % 4) * self.n_left + i_left) * self.n_right + i_right

    def unpack(self, key: int) -> tuple[int, int, int]:
        rest, i_right = divmod(key, self.n_right)
        k, i_left = divmod(rest, self.n_left)
        return i_left, i_right, k

    def state(self, key: int) -> FingerState:
        i_left, i_right, k = self.unpack(key)
        return FingerState(self.d0_left_m + i_left * self.step_m, self.d0_right_m + i_right * self.step_m, k)

    def states(self, keys: Sequence[int]) -> list[FingerState]:
        """``[self.state(key) for key in keys]``, in a quarter of the time (a plan's every step)."""
        n_left, n_right, step = self.n_left, self.n_right, self.step_m
        d0_left, d0_right = self.d0_left_m, self.d0_right_m
        out = []
        for key in keys:
            rest, i_right = divmod(key, n_right)
            k, i_left = divmod(rest, n_left)
            out.append(_finger_state(d0_left + i_left * step, d0_right + i_right * step, k))
        return out

    def nearest_key(self, state: FingerState) -> tuple[int, float] | None:
        """The key of the lattice node nearest to ``state`` and its distance (max norm, m)."""
        i_left = round((state.d_left_m - self.d0_left_m) / self.step_m)
        i_right = round((state.d_right_m - self.d0_right_m) / self.step_m)
        if not (0 <= i_left < self.n_left and 0 <= i_right < self.n_right):
            return None
        node = self.state(self.key(i_left, i_right, state.quarter_turns))
        error = max(abs(node.d_left_m - state.d_left_m), abs(node.d_right_m - state.d_right_m))
        return self.key(i_left, i_right, state.quarter_turns), error

    def clamped_key(self, state: FingerState) -> int:
        """The key of the lattice node nearest ``state``, clamped onto the grid."""
        i_left = min(max(round((state.d_left_m - self.d0_left_m) / self.step_m), 0), self.n_left - 1)
        i_right = min(max(round((state.d_right_m - self.d0_right_m) / self.step_m), 0), self.n_right - 1)
        return self.key(i_left, i_right, state.quarter_turns)

    def node_feasible(self, key: int) -> bool:
        return self.slide_ok.flag(Mode.SLIDE_LEFT, key) or self.slide_ok.flag(Mode.SLIDE_RIGHT, key)

    def node_chains(self, mode: Mode, quarter_turns: int) -> NodeChains:
        """The closed chain of every node of label ``quarter_turns`` in sliding ``mode``, computed
        on first use (one vectorised call over the grid, about 0.3 ms) and kept with the lattice.

        A plan's waypoints on this lattice read their configurations here
        (:func:`~vfopt.planning.waypoints.build_waypoints`) instead of solving the chain again
        per plan. numpy computes each element of a ufunc alike whatever else the array holds,
        so the values are bit for bit those of :func:`~vfopt.model.kinematics.chain` called
        on the node alone (``tests/planning/test_waypoints.py`` checks it on random plans).
        """
        slot = chain_slot(mode, quarter_turns)
        chains = self._chains.get(slot)
        if chains is None:  # never asked, or asked once by repeated_chains
            d_left = [self.d0_left_m + self.step_m * i for i in range(self.n_left)]  # np.arange's values
            d_right = [self.d0_right_m + self.step_m * i for i in range(self.n_right)]
            source: np.ndarray | tuple[Sequence[float], ...]
            if self.stored is not None:
                source = self.stored.chain_rows(slot)
            else:
                source = chain_table(self.model, self.grid, mode, quarter_turns)
            chains = NodeChains(d_left, d_right, self.step_m, source)
            self._chains[slot] = chains  # a race computes the same table twice, harmlessly
        return chains

    def repeated_chains(self, mode: Mode, quarter_turns: int) -> NodeChains | None:
        """:meth:`node_chains`, from the second time a plan asks for it; None the first time.

        A process that plans once (``vfopt plan``) solves its few states directly instead of
        the whole grid; a second plan on the lattice (a repeated call, a replan) builds the table.
        """
        slot = chain_slot(mode, quarter_turns)
        if slot not in self._chains and self.stored is None:
            self._chains[slot] = None
            return None
        return self.node_chains(mode, quarter_turns)

    def roll_samples(self, ccw: bool, state: FingerState) -> RollSamples | None:
        """The four-bar of the roll from ``state``, as the disk cache file holds it, or None where
        it holds none (a lattice built in this process, a state that is not exactly a node, no
        roll edge there); :func:`roll_tables` says what the values are."""
        if self.stored is None:
            return None
        i_left = round((state.d_left_m - self.d0_left_m) / self.step_m)
        i_right = round((state.d_right_m - self.d0_right_m) / self.step_m)
        if not (0 <= i_left < self.n_left and 0 <= i_right < self.n_right):
            return None
        key = self.key(i_left, i_right, state.quarter_turns)
        if self.state(key) != state:
            return None
        return self.stored.roll(ccw, key)

    # -- edges -----------------------------------------------------------------------
    def roll_cost_m(self, gamma_rotate_m: float) -> float:
        """Eq. (6): 2 l + gamma_rotate, with 2 l = a + h (the Manhattan shift of a roll)."""
        along, across = self.model.obj.extents(0)
        return along + across + gamma_rotate_m

    def reachable(self, start_key: int) -> np.ndarray:
        """Keys reachable from ``start_key`` (bool array over keys), by breadth-first search."""
        tables = self.successors
        seen = np.zeros(self.size, dtype=bool)
        seen[start_key] = True
        frontier = [start_key]
        while frontier:
            nxt = []
            for key in frontier:
                for table in tables:
                    succ = table[key]
                    if succ >= 0 and not seen[succ]:
                        seen[succ] = True
                        nxt.append(succ)
            frontier = nxt
        return seen


@dataclass(frozen=True, slots=True)
class NodeChains:
    """One (mode, label) layer of a lattice's sliding chains (:meth:`Lattice.node_chains`).

    ``table[:, i_left * n_right + i_right]`` is (theta_L, theta_R, x, y, yaw, feasible as
    1.0 / 0.0) of the node at (d_left[i_left], d_right[i_right]).
    """

    d_left: list[float]
    d_right: list[float]
    step_m: float
    source: np.ndarray | tuple[Sequence[float], ...]  # the (6, n) table built here, or a file's six rows

    @property
    def table(self) -> np.ndarray:
        """The (6, n_left * n_right) array."""
        if isinstance(self.source, tuple):
            return np.array(self.source, dtype=float)
        return self.source

    @property
    def rows(self) -> tuple[Sequence[float], ...]:
        """The six rows of :attr:`table`, as plain floats."""
        return self.source if isinstance(self.source, tuple) else tuple(self.source.tolist())

    def values(self, columns: Sequence[int]) -> list[list[float]]:
        """The six rows at ``columns``: ``table[:, columns].tolist()``."""
        if isinstance(self.source, tuple):  # a file's rows: read without numpy
            return [[row[c] for c in columns] for row in self.source]
        values: list[list[float]] = self.source[:, np.asarray(columns, dtype=np.intp)].tolist()
        return values

    def column(self, state: FingerState) -> int | None:
        """The table column of ``state``, or None unless its d are exactly those of a node."""
        found = self.columns([state])
        return None if found is None else found[0]

    def columns(self, states: Sequence[FingerState]) -> list[int] | None:
        """The table columns of ``states``, or None unless every one's d are exactly those of a node."""
        d_left, d_right, step = self.d_left, self.d_right, self.step_m
        left0, right0, n_left, n_right = d_left[0], d_right[0], len(d_left), len(d_right)
        out = []
        for state in states:
            dl, dr = state.d_left_m, state.d_right_m
            i_left, i_right = round((dl - left0) / step), round((dr - right0) / step)
            on_grid = 0 <= i_left < n_left and 0 <= i_right < n_right
            if not (on_grid and d_left[i_left] == dl and d_right[i_right] == dr):
                return None
            out.append(i_left * n_right + i_right)
        return out


def _slide_feasible(
    model: KinematicModel, mode: Mode, grid_left: np.ndarray, grid_right: np.ndarray, k: int
) -> np.ndarray:
    sol = kinematics.chain(model.hand, model.obj, mode, grid_left, grid_right, k)
    return kinematics.feasible(model.hand, sol, grid_left, grid_right)


def _per_parity(model: KinematicModel, compute: Callable[[int], np.ndarray]) -> list[np.ndarray]:
    """``compute(k)`` for k = 0 and 1; once only when the object looks the same both ways."""
    even = compute(0)
    return [even, even if model.obj.is_square else compute(1)]


def _successor_tables(
    n_left: int,
    n_right: int,
    slide_ok: dict[Mode, np.ndarray],
    roll_ok: dict[bool, np.ndarray],
    roll_steps: dict[bool, tuple[tuple[int, int], ...]],
) -> tuple[list[int], ...]:
    keys = np.arange(4 * n_left * n_right).reshape(4, n_left, n_right)
    tables: list[list[int]] = []
    for action in ACTIONS:
        if action.is_rotation:
            ccw = action is Action.ROTATE_CCW
            succ = np.full((4, n_left, n_right), -1, dtype=np.int64)
            for k in range(4):
                di_left, di_right = roll_steps[ccw][k]
                k_next = (k + (1 if ccw else -1)) % 4
                dst = _shifted(keys[k_next], di_left, di_right)
                # The end must be a node where the hand can go on (feasible in a slide mode).
                end_ok = (
                    _shifted(
                        (slide_ok[Mode.SLIDE_LEFT][k_next] | slide_ok[Mode.SLIDE_RIGHT][k_next]).astype(np.int64),
                        di_left,
                        di_right,
                    )
                    == 1
                )
                succ[k] = np.where(roll_ok[ccw][k] & end_ok & (dst >= 0), dst, -1)
        else:
            ok = slide_ok[action.mode]
            di_left, di_right = _SLIDE_STEP[action]
            dst = _shifted(keys, di_left, di_right)
            dst_ok = _shifted(ok.astype(np.int64), di_left, di_right) == 1
            succ = np.where(ok & dst_ok & (dst >= 0), dst, -1)
        tables.append(succ.ravel().tolist())
    return tuple(tables)


_SLIDE_STEP = {
    Action.LEFT_SLIDE_UP: (1, 0),
    Action.LEFT_SLIDE_DOWN: (-1, 0),
    Action.RIGHT_SLIDE_UP: (0, 1),
    Action.RIGHT_SLIDE_DOWN: (0, -1),
}


def _shifted(values: np.ndarray, di_left: int, di_right: int) -> np.ndarray:
    """out[..., i, j] = values[..., i + di_left, j + di_right], or -1 off the grid."""
    out = np.full_like(values, -1)
    n_left, n_right = values.shape[-2:]
    src_l = slice(max(di_left, 0), n_left + min(di_left, 0))
    dst_l = slice(max(-di_left, 0), n_left + min(-di_left, 0))
    src_r = slice(max(di_right, 0), n_right + min(di_right, 0))
    dst_r = slice(max(-di_right, 0), n_right + min(-di_right, 0))
    if src_l.start < src_l.stop and src_r.start < src_r.stop:
        out[..., dst_l, dst_r] = values[..., src_l, src_r]
    return out


K = TypeVar("K")


class FlagTables(Mapping[K, "np.ndarray"], Generic[K]):
    """(4, n_left, n_right) bool tables by key (a mode, a roll direction), indexed like keys.

    Kept as the bytes of the C-ordered table (one byte a node, as numpy stores bools), so a
    lattice from the disk cache answers :meth:`flag` without numpy; ``tables[key]`` is the
    numpy array, made on first use and kept.
    """

    __slots__ = ("_arrays", "_raw", "_shape")

    def __init__(self, raw: Mapping[K, bytes], shape: tuple[int, int, int]) -> None:
        self._raw = dict(raw)
        self._shape = shape
        self._arrays: dict[K, np.ndarray] = {}

    @classmethod
    def of_arrays(cls, arrays: Mapping[K, np.ndarray]) -> FlagTables[K]:
        tables = cls({k: np.ascontiguousarray(a, dtype=np.bool_).tobytes() for k, a in arrays.items()},
                     next(iter(arrays.values())).shape)
        tables._arrays.update(arrays)
        return tables

    def raw(self, key: K) -> bytes:
        """The table of ``key`` as bytes, C order."""
        return self._raw[key]

    def flag(self, key: K, index: int) -> bool:
        """``self[key].flat[index]`` (index a lattice key), read from the bytes."""
        return self._raw[key][index] != 0

    def __getitem__(self, key: K) -> np.ndarray:
        array = self._arrays.get(key)
        if array is None:
            array = self._arrays[key] = np.frombuffer(self._raw[key], np.bool_).reshape(self._shape).copy()
        return array

    def __iter__(self) -> Iterator[K]:
        return iter(self._raw)

    def __len__(self) -> int:
        return len(self._raw)


def chain_slot(mode: Mode, quarter_turns: int) -> int:
    """The index (0-7) of a (sliding mode, label) layer of :meth:`Lattice.node_chains`."""
    return 4 * (mode is Mode.SLIDE_RIGHT) + quarter_turns % 4


CHAIN_LAYERS = tuple((mode, k) for mode in (Mode.SLIDE_LEFT, Mode.SLIDE_RIGHT) for k in range(4))
"""The (mode, label) of each chain slot, in slot order."""


def chain_table(model: KinematicModel, grid: Grid, mode: Mode, quarter_turns: int) -> np.ndarray:
    """(theta_L, theta_R, x, y, yaw, feasible) of every node of label ``quarter_turns`` in ``mode``:
    one vectorised call over the grid, shape (6, n_left * n_right)."""
    hand = model.hand
    d_left = grid.d0_left_m + grid.step_m * np.arange(grid.n_left)
    d_right = grid.d0_right_m + grid.step_m * np.arange(grid.n_right)
    grid_left, grid_right = np.meshgrid(d_left, d_right, indexing="ij")
    sol = kinematics.chain(hand, model.obj, mode, grid_left, grid_right, quarter_turns % 4)
    ok = kinematics.feasible(hand, sol, grid_left, grid_right)
    return np.stack([sol.theta_left, sol.theta_right, sol.x, sol.y, sol.yaw, ok]).reshape(6, -1)


@dataclass(frozen=True, slots=True)
class RollSamples:
    """One roll's four-bar as a plan's waypoints use it: the object's centre at the
    :data:`~vfopt.model.roll.ROLL_SAMPLES` samples of phi, and the end's angles and yaw."""

    xs: Sequence[float]
    ys: Sequence[float]
    theta_left_end: float
    theta_right_end: float
    yaw_end: float


ROLL_VALUES = 2 * roll.ROLL_SAMPLES + 3
"""Floats per roll edge in :func:`roll_tables`: xs, ys, then theta_L, theta_R and yaw at the end."""


def roll_tables(lattice: Lattice) -> dict[bool, np.ndarray]:
    """Per direction, the :class:`RollSamples` values of every roll edge of ``lattice`` (in key
    order), shape (edges, :data:`ROLL_VALUES`).

    One call of :func:`~vfopt.model.roll.roll_chain` over all edges at phi =
    ``linspace(0, pi/2, ROLL_SAMPLES)``, as :func:`~vfopt.planning.waypoints.build_waypoints`
    calls it per roll (numpy computes each element alike whatever else the array holds, so the
    values are those of the call per roll: ``tests/planning/test_waypoints.py`` checks it).
    """
    phi = np.linspace(0.0, math.pi / 2.0, roll.ROLL_SAMPLES)
    out: dict[bool, np.ndarray] = {}
    for ccw in (True, False):
        table = lattice.successors[ACTIONS.index(Action.ROTATE_CCW if ccw else Action.ROTATE_CW)]
        keys = np.flatnonzero(np.asarray(table) >= 0)
        rest, i_right = np.divmod(keys, lattice.n_right)
        k, i_left = np.divmod(rest, lattice.n_left)
        d_left = lattice.d0_left_m + i_left * lattice.step_m
        d_right = lattice.d0_right_m + i_right * lattice.step_m
        values = np.empty((len(keys), ROLL_VALUES))
        for label in range(4):
            rows = np.flatnonzero(k == label)
            sol = roll.roll_chain(
                lattice.model.hand, lattice.model.obj, ccw, d_left[rows, None], d_right[rows, None], label, phi
            )
            values[rows, : roll.ROLL_SAMPLES] = sol.x
            values[rows, roll.ROLL_SAMPLES : 2 * roll.ROLL_SAMPLES] = sol.y
            values[rows, -3] = sol.theta_left[:, -1]
            values[rows, -2] = sol.theta_right[:, -1]
            values[rows, -1] = sol.yaw[:, -1]
        out[ccw] = values
    return out


class StoredPaths:
    """The node chains (:func:`chain_table`, slot order) and roll paths (:func:`roll_tables`) of
    a lattice as a disk cache file holds them: little-endian float64 bytes, turned into
    ``array('d')`` rows as they are first read, so a plan reads them without numpy."""

    __slots__ = ("_chains", "_roll_keys", "_rolls", "_size")

    def __init__(self, chains: memoryview | bytes, rolls: Mapping[bool, tuple[Sequence[int], memoryview | bytes]],
                 size: int) -> None:
        self._chains = chains
        self._rolls = dict(rolls)
        self._roll_keys: dict[bool, dict[int, int]] = {}
        self._size = size

    def __reduce__(self) -> tuple[object, ...]:  # a memoryview does not pickle: its bytes
        rolls = {ccw: (list(keys), bytes(values)) for ccw, (keys, values) in self._rolls.items()}
        return StoredPaths, (bytes(self._chains), rolls, self._size)

    def chain_rows(self, slot: int) -> tuple[Sequence[float], ...]:
        n = self._size
        start = slot * 6 * n
        return tuple(_doubles(self._chains[8 * (start + r * n) : 8 * (start + (r + 1) * n)]) for r in range(6))

    def roll(self, ccw: bool, key: int) -> RollSamples | None:
        keys, values = self._rolls[ccw]
        index = self._roll_keys.get(ccw)
        if index is None:
            index = self._roll_keys[ccw] = {k: i for i, k in enumerate(keys)}
        row = index.get(key)
        if row is None:
            return None
        v = _doubles(values[8 * ROLL_VALUES * row : 8 * ROLL_VALUES * (row + 1)])
        n = roll.ROLL_SAMPLES
        return RollSamples(v[:n], v[n : 2 * n], v[-3], v[-2], v[-1])


def _doubles(data: memoryview | bytes) -> array.array[float]:
    values = array.array("d")
    values.frombytes(data)
    if sys.byteorder == "big":
        values.byteswap()
    return values
