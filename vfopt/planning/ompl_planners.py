r"""OMPL's control planners on the VF hand: the six actions as controls, the lattice as propagator.

The hand is a discrete-time control system on the planning lattice of
:mod:`vfopt.planning.lattice` (d = d0 + i * step, orientation label k):

state space
    ``ompl.base.RealVectorStateSpace(3)`` holding the lattice coordinates (i_L, i_R, k),
    always integer-valued: OMPL's Euclidean distance is then a distance in lattice steps
    (plus quarter turns), and a state maps to a lattice key exactly.
control space
    ``ompl.control.RealVectorControlSpace`` of dimension 1, u in [0, 6): the action
    ``ACTIONS[floor(u)]`` of the paper's Table I (the 2.0.1 bindings have no discrete
    control space, so the index is a real rounded down).
propagation
    one propagation step applies the action once through ``Lattice.successors``: a slide
    of one lattice step along one finger in its mode, or one 90 deg roll. A control held
    for n steps (OMPL samples n in [1, ``max_control_steps``]) is therefore a slide of
    n steps, or n rolls. An action that is infeasible from a state (its chain does not
    close in that mode, or the roll does not fit) propagates to a sentinel state that the
    validity checker rejects, so ``propagateWhileValid`` cuts the control there.
validity
    a node feasible in a sliding mode of the model (``Lattice.node_feasible``). The
    tables are the model's closed-form feasibility (``KinematicModel.is_feasible``,
    ``roll_feasible``) evaluated once for the whole lattice, so that a Python callback
    per propagation step is a list lookup.
goal
    ``GoalStates``: the lattice node nearest the goal and the nodes of its label within
    the problem's position tolerance (at most 2 steps on each finger) from which straight
    slides reach it, each with threshold 0.5 (the node itself). A plan that reaches such a
    node is completed to the goal's node by those slides (``straight_connection``).
projection (KPIECE1, EST)
    ``RealVectorOrthogonalProjectionEvaluator`` onto (i_L, i_R, k) with cells of
    ``cell_steps`` lattice steps on each finger and one per label: the grid these planners
    spread their trees over (KPIECE1 2 steps, EST 4 by default, measured best).

Every plan is rebuilt as lattice steps with :func:`~vfopt.planning.waypoints.build_waypoints`,
so it passes :func:`~vfopt.planning.validate.plan_violations` with the lattice step, as A*
plans do. Costs are those of A* (eqs. 5-6: a slide costs the step, a roll
2 l + gamma_rotate), so the two compare directly.

Status: OMPL's exact solution is ``exact``; when OMPL stops on the budget with an
approximate solution, the plan is ``approximate`` if it ends at the goal's label within the
problem's position tolerance, ``timeout`` otherwise (with the partial plan). A goal that is
not reachable on the lattice is found before OMPL runs (breadth-first search,
``Lattice.reachable``) and reported as ``infeasible``: sampling-based planners cannot prove
that themselves.

Termination: a ``PlannerTerminationCondition`` evaluated once per planner iteration
counts iterations (``stats.expansions``: each iteration extends the tree from one
selected motion) against ``Budget.max_expansions`` and reads the clock against
``Budget.time_s``. ``stats.generated`` counts propagation steps (lattice successors
generated).

Seeds: ``ompl.util.RNG.setSeed(seed + 1)`` (OMPL ignores 0) before any OMPL object of
a solve is created. Every RNG OMPL creates during the solve then draws its own seed from
that sequence, so the same seed, problem and parameters give the same plan, in any
process, whatever ran before (OMPL logs an error when reseeding after its first RNG; it
is silenced, the reseed is deliberate).

Path simplification (``simplify``, default on): OMPL's geometric ``PathSimplifier`` has
no meaning for a control path, so the lattice path is shortened in its own terms: loops
(a node visited twice) are cut, then greedy shortcuts replace a stretch between two nodes
of one label by at most two straight slides (one per finger) whenever those are feasible
edge by edge and cost less.

Optional dependency: the ``ompl`` wheel (``pip install 'vfopt[ompl]'``). ``ompl`` is
imported inside functions only. Each solver's ``available()`` says why it cannot run: the
2.0.1 bindings define no constructor for ``control.SST`` and ``control.PDST``; they are
registered so that ``vfopt solvers`` says so.
"""

from __future__ import annotations

import contextlib
import enum
import logging
import math
import os
import time
from collections.abc import Callable, Iterator, Mapping, Sequence
from dataclasses import dataclass
from functools import partial
from pathlib import Path
from typing import TYPE_CHECKING, Any

from vfopt.lazy import lazy_module
from vfopt.model import Action, FingerState, KinematicModel
from vfopt.planning.base import Budget, PlanResult, PlanStatus, SearchStats
from vfopt.planning.lattice import ACTIONS, Lattice
from vfopt.planning.lattice_cache import LatticeCache, LatticeEndpoints
from vfopt.planning.specs import ParamSpec, SolverSpec
from vfopt.planning.waypoints import build_waypoints

if TYPE_CHECKING:
    import numpy as np
else:
    np = lazy_module("numpy")

if TYPE_CHECKING:
    from vfopt.problem import Problem

logger = logging.getLogger(__name__)

OMPL_INSTALL = "pip install 'vfopt[ompl]' (the ompl wheel, >= 2.0)"
_SENTINEL = -1.0  # i_L of the state an infeasible action propagates to
_GOAL_THRESHOLD = 0.5  # in lattice units: a goal state is satisfied by its own node only
_GOAL_REGION_STEPS = 2  # the goal region reaches at most this many lattice steps from the goal's node


class Algorithm(enum.Enum):
    """The OMPL control planners, by their class name in ``ompl.control``."""

    RRT = "RRT"
    KPIECE1 = "KPIECE1"
    EST = "EST"
    SST = "SST"
    PDST = "PDST"


class OmplStatus(enum.Enum):
    """OMPL's ``PlannerStatus.StatusType``, by name (so that ompl need not be imported to compare)."""

    UNKNOWN = 0
    INVALID_START = 1
    INVALID_GOAL = 2
    UNRECOGNIZED_GOAL_TYPE = 3
    TIMEOUT = 4
    APPROXIMATE_SOLUTION = 5
    EXACT_SOLUTION = 6
    CRASH = 7
    ABORT = 8
    INFEASIBLE = 9


_CELL_STEPS = {Algorithm.KPIECE1: 2.0, Algorithm.EST: 4.0}
"""Default projection cell side (lattice steps): the best of 1, 2, 4, 8 and 16 measured on random sets."""

_SUMMARIES = {
    Algorithm.RRT: "OMPL control RRT: six actions as controls, lattice propagator (no optimality bound)",
    Algorithm.KPIECE1: "OMPL control KPIECE1 on a (d_L, d_R, alpha) projection grid (no optimality bound)",
    Algorithm.EST: "OMPL control EST on a (d_L, d_R, alpha) projection grid (no optimality bound)",
    Algorithm.SST: "OMPL control SST: asymptotically near-optimal",
    Algorithm.PDST: "OMPL control PDST: path-directed subdivision trees",
}


# ---------------------------------------------------------------------------------------
# Availability
# ---------------------------------------------------------------------------------------


def ompl_version() -> str | None:
    """The installed ompl wheel's version, or None without one."""
    try:
        from importlib.metadata import PackageNotFoundError, version

        return version("ompl")
    except PackageNotFoundError:
        return None


def available(algorithm: Algorithm) -> str | None:
    """None when ``algorithm`` can run here, else why not and what to install.

    Imports ompl and constructs the planner on a one-state toy problem: the only way to
    know whether the installed bindings expose its constructor.
    """
    try:
        from ompl import base as ob
        from ompl import control as oc
    except ImportError as exc:
        return f"needs the OMPL Python bindings ({exc}); {OMPL_INSTALL}"
    cls = getattr(oc, algorithm.value, None)
    if cls is None:
        return f"ompl {ompl_version()} has no control.{algorithm.value}"
    space = ob.RealVectorStateSpace(1)
    space.setBounds(0.0, 1.0)
    controls = oc.RealVectorControlSpace(space, 1)
    controls.setBounds(ob.RealVectorBounds(1))
    si = oc.SpaceInformation(space, controls)
    try:
        cls(si)
    except TypeError as exc:
        first = str(exc).splitlines()[0] if str(exc) else type(exc).__name__
        return (
            f"the Python bindings of ompl {ompl_version()} cannot construct control.{algorithm.value} "
            f"({first}); use ompl-rrt, ompl-kpiece1 or ompl-est"
        )
    return None


# ---------------------------------------------------------------------------------------
# The planner
# ---------------------------------------------------------------------------------------


@dataclass(frozen=True, slots=True)
class _Outcome:
    """What one OMPL run gave: its status, the path as lattice keys, counters, the tree."""

    status: OmplStatus
    keys: tuple[int, ...]
    actions: tuple[int, ...]  # per step: index into ACTIONS
    iterations: int
    propagations: int
    tree: np.ndarray  # (n, 3) lattice coordinates of the tree's vertices
    budget_hit: bool


class OmplControlPlanner:
    """An OMPL control planner over the VF hand's lattice (module docstring).

    Parameters are in the units of files and the command line (cm).

    Parameters
    ----------
    name
        The registered solver name.
    algorithm
        Which OMPL control planner.
    seed
        OMPL's random seed is ``seed + 1``; the same seed gives the same plan.
    step_cm
        Lattice step gamma_slide, the length (and cost) of one propagation step of a slide.
    gamma_rotate_cm
        Extra cost of a roll beyond 2 l (eq. 6), as for A*: plans are costed alike.
    max_control_steps
        Longest control: a slide of up to this many lattice steps (or as many rolls).
    goal_bias
        Probability of steering toward the goal (RRT only; the 2.0.1 bindings expose no
        setter for KPIECE1 and EST, which keep OMPL's default 0.05).
    cell_steps
        Side of a projection cell in lattice steps, on d_L and d_R (the label is its own
        coordinate, one cell each): the grid KPIECE1 and EST spread their trees over.
    simplify
        Cut loops and shortcut the lattice path after planning.
    record_expanded
        Keep the tree's vertices (as (d_L, d_R, k)) in ``PlanResult.expanded``, for plots.
    """

    def __init__(
        self,
        name: str,
        *,
        algorithm: Algorithm = Algorithm.RRT,
        seed: int = 0,
        step_cm: float = 0.1,
        gamma_rotate_cm: float = 90.0,
        max_control_steps: int = 30,
        goal_bias: float = 0.05,
        cell_steps: float | None = None,
        simplify: bool = True,
        record_expanded: bool = True,
    ) -> None:
        self.name = name
        self.algorithm = algorithm
        self._params: dict[str, object] = {
            "seed": seed,
            "step_cm": step_cm,
            "gamma_rotate_cm": gamma_rotate_cm,
            "max_control_steps": max_control_steps,
            "simplify": simplify,
            "record_expanded": record_expanded,
        }
        if algorithm is Algorithm.RRT:
            self._params["goal_bias"] = goal_bias
        self.cell_steps = _CELL_STEPS.get(algorithm, 4.0) if cell_steps is None else cell_steps
        if algorithm is not Algorithm.RRT:
            self._params["cell_steps"] = self.cell_steps
        self.seed = seed
        self.step_m = step_cm / 100.0
        self.gamma_rotate_m = gamma_rotate_cm / 100.0
        self.max_control_steps = max_control_steps
        self.goal_bias = goal_bias
        self.simplify = simplify
        self.record_expanded = record_expanded
        self._lattices = LatticeCache(self.step_m)

    @property
    def params(self) -> Mapping[str, object]:
        return dict(self._params)

    def reseeded(self, seed: int) -> OmplControlPlanner:
        """The same planner with another seed, sharing this one's lattice cache."""
        params = {k: v for k, v in self._params.items() if k != "seed"}
        twin = OmplControlPlanner(self.name, algorithm=self.algorithm, seed=seed, **params)  # type: ignore[arg-type]
        twin._lattices = self._lattices
        return twin

    @property
    def max_actions_per_expansion(self) -> int:
        """Most actions one planner iteration adds to a path (one control held for its duration)."""
        return self.max_control_steps

    # -- set-up ------------------------------------------------------------------------
    def lattice(self, model: KinematicModel, anchor: FingerState) -> Lattice:
        """The lattice of ``model`` through ``anchor``, built once per grid and cached."""
        return self._lattices.get(model, anchor)

    # -- solve ---------------------------------------------------------------------------
    def solve(self, problem: Problem, budget: Budget | None = None) -> PlanResult:
        budget = budget or Budget()
        started = time.perf_counter()
        model = problem.model
        found = self._lattices.endpoints(problem)
        if not isinstance(found, LatticeEndpoints):
            return self._result(*found)
        lattice, start, goal = found.lattice, found.start, found.goal
        if not lattice.reachable(start)[goal]:
            return self._result(
                PlanStatus.INFEASIBLE,
                "the goal is not reachable from the start: no sequence of feasible slides and rolls on the "
                "lattice leads there (breadth-first search before planning)",
                stats=SearchStats(time_s=time.perf_counter() - started),
            )
        region = goal_region(lattice, goal, problem.tolerances.position_m)
        outcome = _run_ompl(self, lattice, start, list(region), budget, started)
        keys, actions = list(outcome.keys), list(outcome.actions)
        connected = 0
        if outcome.status is OmplStatus.EXACT_SOLUTION and keys[-1] != goal and keys[-1] in region:
            for action, key in region[keys[-1]]:
                actions.append(action)
                keys.append(key)
                connected += 1
        raw_actions = len(actions)
        if self.simplify and len(actions) > 1:
            keys, actions = simplify_path(lattice, keys, actions, lattice.roll_cost_m(self.gamma_rotate_m))
        end = keys[-1]
        if outcome.status is OmplStatus.EXACT_SOLUTION and end == goal:
            status = PlanStatus.EXACT
            message = f"OMPL {self.algorithm.value} reached the goal's lattice node"
            if connected:
                message += f" (its goal region, then {connected} straight slide step{'s' if connected > 1 else ''})"
        elif outcome.status in (OmplStatus.EXACT_SOLUTION, OmplStatus.APPROXIMATE_SOLUTION, OmplStatus.TIMEOUT):
            near = _within_tolerance(lattice, end, goal, problem.tolerances.position_m)
            status = PlanStatus.APPROXIMATE if near else PlanStatus.TIMEOUT
            reason = (
                f"budget exhausted after {outcome.iterations} iterations"
                if outcome.budget_hit
                else f"OMPL stopped ({outcome.status.name.lower()})"
            )
            where = "within the position tolerance of the goal" if near else "at the node nearest the goal"
            message = f"{reason}; the plan ends {where}"
        elif outcome.status is OmplStatus.INFEASIBLE:
            stats = _stats(outcome, started)
            return self._result(PlanStatus.INFEASIBLE, "OMPL proved the goal not reachable", stats=stats)
        else:
            raise RuntimeError(f"OMPL {self.algorithm.value} ended with status {outcome.status.name}")
        if raw_actions != len(actions):
            message += f" (simplified from {raw_actions} to {len(actions)} actions)"
        steps = [(ACTIONS[a], lattice.state(k)) for a, k in zip(actions, keys[1:])]
        waypoints, metrics = build_waypoints(model, problem.start, steps, lattice)
        cost = sum(lattice.roll_cost_m(self.gamma_rotate_m) if a.is_rotation else lattice.step_m for a, _ in steps)
        expanded = _tree_states(lattice, outcome.tree)
        return PlanResult(
            status=status,
            message=message,
            solver=self.name,
            params=self.params,
            waypoints=waypoints,
            cost=cost,
            suboptimality_bound=None,
            stats=_stats(outcome, started),
            metrics=metrics,
            expanded=expanded,
        )

    def _result(self, status: PlanStatus, message: str, stats: SearchStats | None = None) -> PlanResult:
        return PlanResult(status=status, message=message, solver=self.name, params=self.params,
                          stats=stats or SearchStats())


def _stats(outcome: _Outcome, started: float) -> SearchStats:
    return SearchStats(
        expansions=outcome.iterations,
        generated=outcome.propagations,
        time_s=time.perf_counter() - started,
    )


def goal_region(lattice: Lattice, goal: int, tolerance_m: float) -> dict[int, list[tuple[int, int]]]:
    """Goal nodes for OMPL: ``goal`` (first) and the nodes of its label within ``tolerance_m``
    (at most 2 steps) of it on each finger, each with the straight slides that reach ``goal``."""
    reach = min(_GOAL_REGION_STEPS, math.floor(tolerance_m / lattice.step_m + 1e-9))
    gl, gr, gk = lattice.unpack(goal)
    region: dict[int, list[tuple[int, int]]] = {goal: []}
    for il in range(max(gl - reach, 0), min(gl + reach, lattice.n_left - 1) + 1):
        for ir in range(max(gr - reach, 0), min(gr + reach, lattice.n_right - 1) + 1):
            key = lattice.key(il, ir, gk)
            if key == goal or not lattice.node_feasible(key):
                continue
            steps = straight_connection(lattice, key, goal)
            if steps is not None:
                region[key] = steps
    return region


def _within_tolerance(lattice: Lattice, key: int, goal: int, tolerance_m: float) -> bool:
    il, ir, k = lattice.unpack(key)
    gl, gr, gk = lattice.unpack(goal)
    return k == gk and max(abs(il - gl), abs(ir - gr)) * lattice.step_m <= tolerance_m + 1e-12


def _tree_states(lattice: Lattice, tree: np.ndarray) -> np.ndarray:
    if tree.size == 0:
        return np.zeros((0, 3))
    return np.column_stack(
        [lattice.d0_left_m + tree[:, 0] * lattice.step_m, lattice.d0_right_m + tree[:, 1] * lattice.step_m, tree[:, 2]]
    )


# ---------------------------------------------------------------------------------------
# One OMPL run
# ---------------------------------------------------------------------------------------


_OMPL_PREFIXES = (("Debug:", logging.DEBUG), ("Info:", logging.INFO), ("Warning:", logging.WARNING),
                  ("Error:", logging.ERROR))


@contextlib.contextmanager
def _ompl_messages_to_logging(ou: Any) -> Iterator[None]:
    """OMPL's own messages, while planning, into this module's logger (so onto stderr, never stdout).

    OMPL's default handler prints messages below WARN to stdout, where they would corrupt
    ``vfopt plan --json``. Its Python bindings cannot subclass ``OutputHandler``, so the
    messages go to a temporary file (``OutputHandlerFile``) and are re-logged, each at its
    level, when planning ends.
    """
    import tempfile  # here: every `vfopt plan` imports this module, few run OMPL

    fd, name = tempfile.mkstemp(prefix="vfopt-ompl-", suffix=".log")
    os.close(fd)
    handler = ou.OutputHandlerFile(name)
    ou.useOutputHandler(handler)
    try:
        yield
    finally:
        ou.restorePreviousOutputHandler()
        del handler  # closes the file
        try:
            lines = Path(name).read_text(encoding="utf-8", errors="replace").splitlines()
        finally:
            os.unlink(name)
        for line in lines:
            level = next((lv for prefix, lv in _OMPL_PREFIXES if line.startswith(prefix)), logging.INFO)
            if line.strip():
                logger.log(level, "OMPL %s", " ".join(line.split()))


def _ompl_log_level(ou: Any) -> Any:
    """OMPL's log level matching this module's logger (its messages are routed there)."""
    level = logger.getEffectiveLevel()
    if level <= logging.DEBUG:
        return ou.LOG_DEBUG
    if level <= logging.INFO:
        return ou.LOG_INFO
    if level <= logging.WARNING:
        return ou.LOG_WARN
    return ou.LOG_ERROR


def _run_ompl(
    planner: OmplControlPlanner, lattice: Lattice, start: int, goals: list[int], budget: Budget, started: float
) -> _Outcome:
    from ompl import base as ob
    from ompl import control as oc
    from ompl import util as ou

    previous_level = ou.getLogLevel()
    try:
        ou.setLogLevel(ou.LOG_NONE)  # reseeding after OMPL's first RNG logs an error: deliberate here
        ou.RNG.setSeed(planner.seed % 0xFFFFFFFE + 1)
        ou.setLogLevel(_ompl_log_level(ou))
        with _ompl_messages_to_logging(ou):
            return _plan(ob, oc, planner, lattice, start, goals, budget, started)
    finally:
        ou.setLogLevel(previous_level)


def _plan(
    ob: Any,
    oc: Any,
    planner: OmplControlPlanner,
    lattice: Lattice,
    start: int,
    goals: list[int],
    budget: Budget,
    started: float,
) -> _Outcome:
    n_left, n_right = lattice.n_left, lattice.n_right
    space = ob.RealVectorStateSpace(3)
    bounds = ob.RealVectorBounds(3)
    for dim, high in enumerate((n_left - 1, n_right - 1, 3)):
        bounds.setLow(dim, 0.0)
        bounds.setHigh(dim, float(max(high, 1)))
    space.setBounds(bounds)
    cells = [planner.cell_steps, planner.cell_steps, 1.0]
    space.registerDefaultProjection(ob.RealVectorOrthogonalProjectionEvaluator(space, cells, [0, 1, 2]))
    controls = oc.RealVectorControlSpace(space, 1)
    control_bounds = ob.RealVectorBounds(1)
    control_bounds.setLow(0, 0.0)
    control_bounds.setHigh(0, len(ACTIONS) - 1e-9)
    controls.setBounds(control_bounds)
    si = oc.SpaceInformation(space, controls)

    successors = lattice.successors
    feasible = [lattice.node_feasible(key) for key in range(lattice.size)]
    counters = [0, 0]  # propagations, iterations

    def propagate(state: Any, control: Any, _duration: float, result: Any) -> None:
        counters[0] += 1
        i_left = state[0]
        nxt = -1
        if i_left >= 0.0:
            nxt = successors[int(control[0])][(int(state[2]) * n_left + int(i_left)) * n_right + int(state[1])]
        if nxt < 0:
            result[0], result[1], result[2] = _SENTINEL, 0.0, 0.0
            return
        rest, i_right = divmod(nxt, n_right)
        k, i_l = divmod(rest, n_left)
        result[0], result[1], result[2] = float(i_l), float(i_right), float(k)

    def valid(state: Any) -> bool:
        i_left = state[0]
        return i_left >= 0.0 and feasible[(int(state[2]) * n_left + int(i_left)) * n_right + int(state[1])]

    si.setStatePropagator(propagate)
    si.setStateValidityChecker(valid)
    si.setPropagationStepSize(1.0)
    si.setMinMaxControlDuration(1, planner.max_control_steps)
    si.setup()

    pdef = ob.ProblemDefinition(si)

    def ompl_state(key: int) -> Any:
        state = space.allocState()
        i_l, i_r, k = lattice.unpack(key)
        state[0], state[1], state[2] = float(i_l), float(i_r), float(k)
        return state

    pdef.addStartState(ompl_state(start))
    goal_states = ob.GoalStates(si)
    for key in goals:
        goal_states.addState(ompl_state(key))
    goal_states.setThreshold(_GOAL_THRESHOLD)
    pdef.setGoal(goal_states)
    ompl_planner = getattr(oc, planner.algorithm.value)(si)
    if planner.algorithm is Algorithm.RRT:
        ompl_planner.setGoalBias(planner.goal_bias)
    ompl_planner.setProblemDefinition(pdef)
    ompl_planner.setup()

    max_iterations = budget.max_expansions if budget.max_expansions is not None else math.inf
    deadline = started + budget.time_s if budget.time_s is not None else math.inf
    budget_hit = [False]

    def terminate() -> bool:
        if counters[1] >= max_iterations or time.perf_counter() >= deadline:
            budget_hit[0] = True
            return True
        counters[1] += 1
        return False

    status = ompl_planner.solve(ob.PlannerTerminationCondition(terminate))
    ompl_status = OmplStatus[status.getStatus().name]
    keys: list[int] = [start]
    actions: list[int] = []
    if pdef.hasSolution():
        keys, actions = _path_steps(lattice, pdef.getSolutionPath())
    tree = np.zeros((0, 3))
    if planner.record_expanded:
        data = ob.PlannerData(si)
        ompl_planner.getPlannerData(data)
        rows = []
        for i in range(data.numVertices()):
            s = data.getVertex(i).getState()
            if s[0] >= 0.0:
                rows.append((s[0], s[1], s[2]))
        tree = np.asarray(rows, dtype=float).reshape(-1, 3)
    return _Outcome(ompl_status, tuple(keys), tuple(actions), counters[1], counters[0], tree, budget_hit[0])


def _path_steps(lattice: Lattice, path: Any) -> tuple[list[int], list[int]]:
    """A ``PathControl`` as lattice keys (one per propagation step) and the action of each step."""
    n_left, n_right = lattice.n_left, lattice.n_right

    def key_of(state: Any) -> int:
        return (round(state[2]) * n_left + round(state[0])) * n_right + round(state[1])

    keys = [key_of(path.getState(0))]
    actions: list[int] = []
    successors = lattice.successors
    for i in range(path.getControlCount()):
        action = int(path.getControl(i)[0])
        for _ in range(round(path.getControlDuration(i))):
            nxt = successors[action][keys[-1]]
            if nxt < 0:  # cannot happen: OMPL keeps only valid propagation steps
                raise RuntimeError(f"OMPL path step {ACTIONS[action].value} is infeasible on the lattice")
            keys.append(nxt)
            actions.append(action)
        if keys[-1] != key_of(path.getState(i + 1)):
            raise RuntimeError("OMPL path and lattice propagation disagree")
    return keys, actions


# ---------------------------------------------------------------------------------------
# Simplification
# ---------------------------------------------------------------------------------------


_SLIDE_INDEX = {action: ACTIONS.index(action) for action in ACTIONS if not action.is_rotation}


def simplify_path(
    lattice: Lattice, keys: Sequence[int], actions: Sequence[int], roll_cost_m: float
) -> tuple[list[int], list[int]]:
    """A path of no greater cost over the lattice's edges: loops cut, then shortcuts.

    ``keys`` are the nodes (n + 1), ``actions[i]`` the index into ``ACTIONS`` of the step
    from ``keys[i]`` to ``keys[i + 1]``; a slide costs the lattice step, a roll
    ``roll_cost_m``. Repeats until nothing shortens.
    """
    keys, actions = list(keys), list(actions)
    while True:
        before = _path_cost(lattice, actions, roll_cost_m)
        keys, actions = _cut_loops(keys, actions)
        keys, actions = _shortcut(lattice, keys, actions, roll_cost_m)
        if _path_cost(lattice, actions, roll_cost_m) >= before - 1e-12:
            return keys, actions


def _path_cost(lattice: Lattice, actions: Sequence[int], roll_cost_m: float) -> float:
    return sum(roll_cost_m if ACTIONS[a].is_rotation else lattice.step_m for a in actions)


def _cut_loops(keys: list[int], actions: list[int]) -> tuple[list[int], list[int]]:
    last = {key: i for i, key in enumerate(keys)}
    out_keys, out_actions = [keys[0]], []
    i = last[keys[0]]
    while i < len(keys) - 1:
        out_actions.append(actions[i])
        i += 1
        out_keys.append(keys[i])
        i = last[keys[i]]
    return out_keys, out_actions


def _shortcut(
    lattice: Lattice, keys: list[int], actions: list[int], roll_cost_m: float
) -> tuple[list[int], list[int]]:
    """Greedy: from each control boundary, jump to the farthest later boundary of the same
    label that at most two straight slides reach, when that is cheaper."""
    n = len(actions)
    boundaries = [0, *(i for i in range(1, n) if actions[i] != actions[i - 1]), n]
    prefix = [0.0]
    for a in actions:
        prefix.append(prefix[-1] + (roll_cost_m if ACTIONS[a].is_rotation else lattice.step_m))
    coords = [lattice.unpack(key) for key in keys]
    out_keys, out_actions = [keys[0]], []
    b = 0
    while b < len(boundaries) - 1:
        i = boundaries[b]
        il, ir, k = coords[i]
        jumped = False
        for c in range(len(boundaries) - 1, b + 1, -1):
            j = boundaries[c]
            jl, jr, jk = coords[j]
            if jk != k or (abs(jl - il) + abs(jr - ir)) * lattice.step_m >= prefix[j] - prefix[i] - 1e-12:
                continue
            connection = straight_connection(lattice, keys[i], keys[j])
            if connection is not None:
                for action, key in connection:
                    out_actions.append(action)
                    out_keys.append(key)
                b, jumped = c, True
                break
        if not jumped:
            for step in range(i, boundaries[b + 1]):
                out_actions.append(actions[step])
                out_keys.append(keys[step + 1])
            b += 1
    return out_keys, out_actions


def straight_connection(lattice: Lattice, a: int, b: int) -> list[tuple[int, int]] | None:
    """(action, key) steps from ``a`` to ``b`` (one label) by one slide per finger, or None.

    Tries the left finger first, then the right finger first; every step must be an
    edge of the lattice (both ends closing in the slide's mode).
    """
    al, ar, ak = lattice.unpack(a)
    bl, br, bk = lattice.unpack(b)
    if ak != bk:
        return None
    left = (Action.LEFT_SLIDE_UP if bl > al else Action.LEFT_SLIDE_DOWN, abs(bl - al))
    right = (Action.RIGHT_SLIDE_UP if br > ar else Action.RIGHT_SLIDE_DOWN, abs(br - ar))
    for order in ((left, right), (right, left)):
        steps: list[tuple[int, int]] = []
        key = a
        for action, count in order:
            table = lattice.successors[_SLIDE_INDEX[action]]
            for _ in range(count):
                key = table[key]
                if key < 0:
                    break
                steps.append((_SLIDE_INDEX[action], key))
            if key < 0:
                break
        if key == b:
            return steps
    return None


# ---------------------------------------------------------------------------------------
# Registration
# ---------------------------------------------------------------------------------------


def solver_specs() -> list[SolverSpec]:
    """The OMPL solvers for the registry: ompl-rrt, ompl-kpiece1, ompl-est, ompl-sst, ompl-pdst."""

    common = (
        ParamSpec("seed", int, 0, "random seed; OMPL's RNG.setSeed(seed + 1); same seed, same plan", 0.0),
        ParamSpec("step_cm", float, 0.1, "lattice step gamma_slide: one propagation step of a slide", 0.0, 5.0, True),
        ParamSpec("gamma_rotate_cm", float, 90.0, "a roll's cost beyond 2 l (eq. 6), as for A*", 0.0),
        ParamSpec("max_control_steps", int, 30, "longest control: a slide of up to this many steps", 1.0, 10_000.0),
        ParamSpec("simplify", bool, True, "cut loops and shortcut the lattice path after planning"),
        ParamSpec("record_expanded", bool, True, "keep the tree's vertices for plots"),
    )
    goal_bias = ParamSpec("goal_bias", float, 0.05, "probability of steering toward the goal", 0.0, 1.0)
    specs = []
    for algorithm in Algorithm:
        if algorithm is Algorithm.RRT:
            params = (*common, goal_bias)
        else:
            cells = ParamSpec(
                "cell_steps", float, _CELL_STEPS.get(algorithm, 4.0),
                "projection cell side in lattice steps (d_L, d_R; one cell per label)", 0.0, 1000.0, True,
            )
            params = (*common, cells)
        factory: Callable[..., OmplControlPlanner] = partial(OmplControlPlanner, algorithm=algorithm)
        specs.append(
            SolverSpec(
                f"ompl-{algorithm.value.lower()}",
                _SUMMARIES[algorithm],
                factory,
                params,
                available=partial(available, algorithm),
            )
        )
    return specs
