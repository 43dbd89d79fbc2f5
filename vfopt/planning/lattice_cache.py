"""Lattices shared by every planner of the process, keyed by what they depend on: (model, grid).

A lattice (:class:`~vfopt.planning.lattice.Lattice`) is a pure function of the kinematic
model and the grid its nodes lie on (:class:`~vfopt.planning.lattice.Grid`: step, first
node and node count per finger), and building one is the dearest part of a plan (tens of
milliseconds, mostly roll checks). So lattices live here, not in the planners:
:data:`SHARED` holds the most recently used ones for the whole process, and every lattice
planner (the A* family, the OMPL adapter, the optimization planners) asks it through a
:class:`LatticeCache`, so ``vfopt.plan(problem, ...)`` called again does not build again.
Below the memory, a disk cache (:mod:`vfopt.planning.lattice_disk`) keeps lattices across
processes.

Decisions, for callers that plan in a loop (a replanning controller):

- **The key is exact.** (model, grid) with the model's floats compared exactly: a model
  whose object width changed by 0.1 mm is another model and gets its own lattice. Rounding
  the width (or any length) in the key would hand a planner the feasibility tables of a
  different object, silently: a roll that fits a 20.0 mm cube may not fit a 20.1 mm one.
  A caller that adapts its model online decides itself how finely the estimate moves (for
  example in 0.1 mm steps); each distinct model costs one build, and the store keeps at
  most ``size`` lattices (least recently used dropped), so a drifting model cannot grow
  the memory without bound (about 3 MB per lattice of the reference workspace).
- **The grid goes through the start** (every planner's default): the start is exactly a
  node, as before, and the grid is computed from it as before (d0 = d - i * step), so a
  plan is bit-identical to one on a lattice built for it alone. Starts on one grid share
  its lattice: every start of a problem set (d = travel_min + i * step) computes the same
  grid to the last bit, and so do 63 of the 66 whole-millimetre values of d on the
  reference hand (Fig. 4 and Fig. 5 share one entry); the other 3 give a first node one
  unit in the last place lower, a grid, and an entry, of their own. A start off the grid
  (a measured state) gets a grid of its own: a miss, a build (tens of ms) or a disk read.
- **Snapping, for measured starts** (``snap_start=True`` on the A* family): a start off
  the fixed grid d = travel_min + i * step is moved to its nearest node of that grid (at
  most half a step in d_L and in d_R), when that node is feasible in a sliding mode, and
  the plan starts there; the result's message says how far it moved. Every replan of one
  model then hits the same lattice. A start on the grid is never moved, so its plan is
  the one ``snap_start=False`` gives, bit for bit; a start whose nearest node is
  infeasible is planned on its own grid, as without snapping.

The store also keeps the last :data:`HEURISTIC_TABLES` heuristic tables, by (model, grid,
goal node, heuristic, gamma_rotate): a replan toward the same goal (the common case of a
controller, and every repeated call) searches without recomputing one.

:data:`SHARED` is module-level state on purpose: a bounded memo of a pure function (like
:func:`functools.lru_cache`), whose contents change only how fast a plan comes, never what
it is. Tests and benchmarks make their own :class:`LatticeStore` or call ``clear()``.
"""

from __future__ import annotations

import logging
import math
import threading
from collections import OrderedDict
from dataclasses import dataclass
from typing import TYPE_CHECKING

from vfopt.model import FingerState, KinematicModel
from vfopt.planning.base import PlanStatus
from vfopt.planning.heuristics import heuristic_table
from vfopt.planning.lattice import Grid, Lattice
from vfopt.planning.lattice_disk import DiskCache
from vfopt.planning.validate import endpoint_problem

if TYPE_CHECKING:
    from vfopt.problem import Problem

log = logging.getLogger(__name__)

DEFAULT_SIZE = 8
"""Lattices :data:`SHARED` keeps in memory (about 3 MB each for the reference workspace at 1 mm, and
0.2 MB per chain table its plans have read: :meth:`~vfopt.planning.lattice.Lattice.repeated_chains`)."""

HEURISTIC_TABLES = 8
"""Heuristic tables (one per lattice, goal and heuristic) a store keeps (about 0.6 MB each)."""

ON_GRID_M = 1e-9
"""A start this close to a node of the fixed grid is on it (snapping leaves it where it is)."""


@dataclass(frozen=True, slots=True)
class StoreStats:
    """How a store answered: from memory, from disk, or by building."""

    hits: int = 0
    disk_hits: int = 0
    builds: int = 0


class LatticeStore:
    """Lattices by (model, grid): the ``size`` most recently used in memory, then the disk.

    Parameters
    ----------
    size
        Lattices kept in memory, >= 1; least recently used dropped beyond it.
    disk
        The cache across processes, or None for none. The default reads its directory
        (and whether it is on) from the environment at each use
        (:func:`vfopt.planning.lattice_disk.cache_directory`).
    """

    def __init__(self, size: int = DEFAULT_SIZE, disk: DiskCache | None = None) -> None:
        if size < 1:
            raise ValueError(f"expected a store size >= 1, found {size!r}")
        self.size = size
        self.disk = disk
        self._lattices: OrderedDict[tuple[KinematicModel, Grid], Lattice] = OrderedDict()
        self._heuristics: OrderedDict[tuple[object, ...], list[float]] = OrderedDict()
        self._lock = threading.Lock()
        self._hits = self._disk_hits = self._builds = 0

    @property
    def stats(self) -> StoreStats:
        return StoreStats(self._hits, self._disk_hits, self._builds)

    def __len__(self) -> int:
        return len(self._lattices)

    def clear(self) -> None:
        """Forget every lattice in memory (the disk cache stays) and the counters."""
        with self._lock:
            self._lattices.clear()
            self._heuristics.clear()
            self._hits = self._disk_hits = self._builds = 0

    def get(self, model: KinematicModel, grid: Grid) -> Lattice:
        """The lattice of ``model`` on ``grid``: from memory, else from disk, else built."""
        key = (model, grid)
        with self._lock:
            lattice = self._lattices.get(key)
            if lattice is not None:
                self._lattices.move_to_end(key)
                self._hits += 1
                return lattice
        lattice = self.disk.load(model, grid) if self.disk is not None else None
        if lattice is not None:
            self._disk_hits += 1
        else:
            lattice = Lattice.on_grid(model, grid)
            self._builds += 1
            if self.disk is not None:
                self.disk.save(lattice)
        with self._lock:
            self._lattices[key] = lattice
            self._lattices.move_to_end(key)
            while len(self._lattices) > self.size:
                self._lattices.popitem(last=False)
        return lattice


    def heuristic(self, lattice: Lattice, goal_key: int, name: str, gamma_rotate_m: float) -> list[float]:
        """:func:`~vfopt.planning.heuristics.heuristic_table` of ``lattice`` toward ``goal_key``,
        kept for the next plan to the same goal (a replan, a repeated call): the table is a
        function of the model, the grid, the goal, the heuristic and gamma_rotate only."""
        key = (lattice.model, lattice.grid, goal_key, name, gamma_rotate_m)
        with self._lock:
            table = self._heuristics.get(key)
            if table is not None:
                self._heuristics.move_to_end(key)
                return table
        table = heuristic_table(lattice, goal_key, name, gamma_rotate_m)
        with self._lock:
            self._heuristics[key] = table
            while len(self._heuristics) > HEURISTIC_TABLES:
                self._heuristics.popitem(last=False)
        return table


SHARED = LatticeStore(DEFAULT_SIZE, DiskCache())
"""The process's lattices, shared by every planner (see the module docstring)."""


@dataclass(frozen=True, slots=True)
class LatticeEndpoints:
    """A problem on its lattice: the lattice, the start's and goal's keys, and how far the
    start was moved onto the lattice (0 unless snapped)."""

    lattice: Lattice
    start: int
    goal: int
    snapped_m: float = 0.0

    def snap_note(self) -> str:
        """'; the start was moved ...' when it was snapped, else ''."""
        if self.snapped_m == 0.0:
            return ""
        node = self.lattice.state(self.start)
        return (
            f"; the start was moved {self.snapped_m * 1000:.3g} mm onto the lattice node "
            f"({node.d_left_m * 100:.2f} cm, {node.d_right_m * 100:.2f} cm, {node.alpha_deg:g} deg)"
        )


class LatticeCache:
    """One planner's view of a :class:`LatticeStore`: its step, and where a problem starts
    and ends on its lattice.

    Parameters
    ----------
    step_m
        The planner's lattice step.
    store
        Where lattices are kept; the process's :data:`SHARED` by default.
    """

    def __init__(self, step_m: float, store: LatticeStore | None = None) -> None:
        self.step_m = step_m
        self.store = store if store is not None else SHARED

    def get(self, model: KinematicModel, anchor: FingerState) -> Lattice:
        """The lattice of ``model`` with ``anchor`` on a node."""
        return self.store.get(model, Grid.through(model.hand, self.step_m, anchor))

    def heuristic(self, lattice: Lattice, goal_key: int, name: str, gamma_rotate_m: float) -> list[float]:
        """The heuristic table toward ``goal_key`` (:meth:`LatticeStore.heuristic`)."""
        return self.store.heuristic(lattice, goal_key, name, gamma_rotate_m)

    def endpoints(self, problem: Problem, snap_start: bool = False) -> LatticeEndpoints | tuple[PlanStatus, str]:
        """Where ``problem`` starts and ends on its planning lattice, or the
        (invalid_start / invalid_goal, message) that stops a lattice planner before it searches.

        The lattice goes through the start (or, with ``snap_start``, the start moves to the
        nearest feasible node of the fixed grid; module docstring); the goal is its nearest
        node, which must be feasible too. Every lattice-based planner begins here, so all
        report alike.
        """
        invalid = endpoint_problem(problem)
        if invalid is not None:
            return invalid
        model = problem.model
        found = self._snapped(model, problem.start) if snap_start else None
        if found is None:
            lattice = self.get(model, problem.start)
            start = lattice.nearest_key(problem.start)
            assert start is not None  # a feasible start lies within travel, on its own lattice
            found = (lattice, start[0], 0.0)
        lattice, start_key, snapped = found
        goal = lattice.clamped_key(problem.goal)
        if not lattice.node_feasible(goal):
            return (
                PlanStatus.INVALID_GOAL,
                "the lattice node nearest the goal is infeasible (the goal lies within half a step of a limit)",
            )
        return LatticeEndpoints(lattice, start_key, goal, snapped)

    def _snapped(self, model: KinematicModel, start: FingerState) -> tuple[Lattice, int, float] | None:
        """(the fixed grid's lattice, the start's nearest node, how far away) for a start
        off that grid whose nearest node is feasible; None to plan on the start's own grid."""
        hand = model.hand
        fixed = Grid.through(hand, self.step_m, FingerState(hand.travel_min_m, hand.travel_min_m, 0))
        own = Grid.through(hand, self.step_m, start)
        if (own.n_left, own.n_right) == (fixed.n_left, fixed.n_right) and (
            abs(own.d0_left_m - fixed.d0_left_m) <= ON_GRID_M and abs(own.d0_right_m - fixed.d0_right_m) <= ON_GRID_M
        ):
            return None  # on the grid: its own grid is the fixed one (to the last bit, or within ON_GRID_M)
        lattice = self.store.get(model, fixed)
        nearest = lattice.nearest_key(start)
        if nearest is None or not lattice.node_feasible(nearest[0]):
            return None
        node = lattice.state(nearest[0])
        distance = math.hypot(node.d_left_m - start.d_left_m, node.d_right_m - start.d_right_m)
        return lattice, nearest[0], distance
