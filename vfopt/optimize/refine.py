"""Refine a plan into a continuous, time-stamped trajectory: the ``Refiner`` protocol and CasADi.

:class:`CasadiRefiner` takes a plan's mode sequence and switch points as the initial guess,
solves the NLP of :mod:`vfopt.optimize.nlp` (built once per sequence shape and cached in
the refiner), and returns a :class:`RefineResult`. The result's trajectory always passes
:func:`vfopt.optimize.checks.trajectory_violations`: if the NLP fails, or its solution fails
a check, the status is ``fallback`` and the trajectory is the plan itself, time-parametrised
(:func:`vfopt.optimize.timing.time_parametrize`).

By default the refined trajectory is also constrained to be no slower and no longer than
that time-parametrised plan (``not_worse=True``), when the plan ends at the goal; a plan
that ends at the lattice node nearest an off-lattice goal is not comparable (the
refinement has further to go), and its metrics are only reported.

Importing this module does not import CasADi; creating a :class:`CasadiRefiner` does.
"""

from __future__ import annotations

import enum
import importlib.util
import logging
import math
import time
from collections import OrderedDict
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field, replace
from typing import TYPE_CHECKING, Any, Protocol, runtime_checkable

import numpy as np

from vfopt.errors import ConfigError
from vfopt.model import FingerState, Mode, ObjectPose
from vfopt.model.direct import direct_constructor
from vfopt.optimize.checks import (
    TrajectoryColumns,
    TrajectoryMetrics,
    chain_residuals,
    roll_fits,
    trajectory_metrics,
    trajectory_violations,
)
from vfopt.optimize.objective import Objective, ObjectiveKind
from vfopt.optimize.segments import SegmentKind, kinds_of, same_state, segments_from_plan, switch_count
from vfopt.optimize.timing import time_parametrize
from vfopt.planning.base import PlanResult
from vfopt.problem import Problem
from vfopt.trajectory import Trajectory, TrajectorySample

if TYPE_CHECKING:
    from vfopt.optimize.nlp import NlpOutcome, NlpSolution, SequenceNlp
    from vfopt.planning.lattice import Lattice

log = logging.getLogger(__name__)

_state = direct_constructor(FingerState)
_pose = direct_constructor(ObjectPose)
_sample = direct_constructor(TrajectorySample)

INSTALL_HINT = "pip install 'vfopt[optimize]'"
NOT_WORSE_RTOL = 1e-4
"""Relative slack of the not-worse-than-the-plan bounds. Where the sequence leaves no freedom
(every switch point fixed by the goal) the plan's own timing is about the optimum, and the
NLP's knot grid (uniform in time) can come out a few ppm slower than the plan's 1 mm steps
on the same path (measured: 6e-6 relative); a bound without slack would make such NLPs
infeasible."""


class RefineStatus(enum.Enum):
    SOLVED = "solved"  # the NLP converged, every check passed, the trajectory ends at the goal
    FALLBACK = "fallback"  # the NLP failed or its solution failed a check: the plan, time-parametrised

    @property
    def success(self) -> bool:
        return self is RefineStatus.SOLVED


class NlpSolverName(enum.Enum):
    """The NLP solvers the refiner can use (the values are CasADi plugin names)."""

    IPOPT = "ipopt"
    SQPMETHOD = "sqpmethod"
    SQPMETHOD_IPOPT = "sqpmethod+ipopt"  # sqpmethod; IPOPT on the NLPs it does not solve
    FATROP = "fatrop"


def default_solver() -> NlpSolverName:
    """The refiner's NLP solver when none is named: ``sqpmethod+ipopt``, or ``ipopt`` where
    this CasADi has no qpOASES (sqpmethod's QP solver; the PyPI wheels have it).

    sqpmethod from the timed guess needs about 4 iterations where IPOPT needs 12-17, and
    IPOPT (from the same start) takes what sqpmethod does not solve, so the two solve the
    same problems (``docs/refine.md``, "Measured"); IPOPT alone: ``CasadiRefiner("ipopt")``.
    """
    if available(NlpSolverName.SQPMETHOD_IPOPT) is None:
        return NlpSolverName.SQPMETHOD_IPOPT
    return NlpSolverName.IPOPT


def available(solver: NlpSolverName | str = NlpSolverName.IPOPT) -> str | None:
    """None if the refiner can run with ``solver``, else why not and what to install."""
    name = solver.value if isinstance(solver, NlpSolverName) else str(solver)
    if name == NlpSolverName.SQPMETHOD_IPOPT.value:
        return available(NlpSolverName.SQPMETHOD) or available(NlpSolverName.IPOPT)
    if importlib.util.find_spec("casadi") is None:
        return f"CasADi is not installed: {INSTALL_HINT}"
    if name == NlpSolverName.FATROP.value:
        return (
            "fatrop solves optimal-control problems in stage structure (states, controls, dynamics as "
            "equalities); the refinement NLP does not have it (a roll's constraints depend on its start "
            "state, the durations are global): use ipopt or sqpmethod"
        )
    import casadi

    plugin = name
    if not casadi.has_nlpsol(plugin):
        return f"this CasADi install has no {plugin} plugin: {INSTALL_HINT}"
    if name == NlpSolverName.SQPMETHOD.value and not casadi.has_conic("qpoases"):
        return f"sqpmethod needs the qpoases QP solver, which this CasADi install lacks: {INSTALL_HINT}"
    return None


@dataclass(frozen=True, slots=True)
class RefineStats:
    """Where the time went and what the solver did.

    ``build_time_s`` is 0 when the NLP came from the cache (``reused``). ``solve_time_s``
    is the wall time of the solver calls; ``solver_time_s`` the part the solver itself
    reports, of which ``function_time_s`` was spent in CasADi's function evaluations;
    ``total_time_s`` the whole :meth:`Refiner.refine` call (checks and Python included).
    """

    solver: str = ""
    solver_status: str = ""
    iterations: int = 0
    nlp_solves: int = 0
    reused: bool = False
    warm_started: bool = False
    variables: int = 0
    constraints: int = 0
    build_time_s: float = 0.0
    solve_time_s: float = 0.0
    solver_time_s: float = math.nan
    function_time_s: float = math.nan
    total_time_s: float = 0.0


@dataclass(frozen=True, slots=True)
class RefineResult:
    """The outcome of a refinement. ``trajectory`` always passes the checks of
    :mod:`vfopt.optimize.checks`; with status ``fallback`` it is the time-parametrised plan.

    ``objective`` is the NLP's objective value (nan for a fallback); ``baseline`` the
    metrics of the time-parametrised plan (None when there was no plan, as for the
    optimization planners); ``sequence`` the mode sequence refined.
    """

    status: RefineStatus
    message: str
    objective_kind: ObjectiveKind
    weights: Objective
    objective: float
    trajectory: Trajectory
    metrics: TrajectoryMetrics
    baseline: TrajectoryMetrics | None
    sequence: tuple[SegmentKind, ...]
    stats: RefineStats
    solution: NlpSolution | None = field(default=None, repr=False, compare=False)

    @property
    def success(self) -> bool:
        return self.status.success


@runtime_checkable
class Refiner(Protocol):
    """Turns a plan into a trajectory (DESIGN.md data flow: ``Refiner.refine(problem, plan)``)."""

    def refine(
        self,
        problem: Problem,
        plan: PlanResult,
        objective: Objective | None = None,
        warm_start: RefineResult | None = None,
    ) -> RefineResult: ...


@dataclass(frozen=True, slots=True)
class SequenceGuess:
    """An initial guess for a mode sequence: where each slide segment ends (the moving d)."""

    kinds: tuple[SegmentKind, ...]
    slide_ends: tuple[float, ...]


@dataclass(frozen=True, slots=True)
class SequenceOutcome:
    """What :meth:`CasadiRefiner.solve_sequence` found: a checked trajectory, or why not."""

    ok: bool
    message: str
    trajectory: Trajectory | None
    objective: float
    stats: RefineStats
    solution: NlpSolution | None
    slide_ends: tuple[float, ...]
    metrics: TrajectoryMetrics | None = None  # the trajectory's, when there is one


@dataclass(frozen=True, slots=True)
class _Prepared:
    """A plan checked for a problem: its mode sequence, its time-parametrisation and the guess."""

    plan: PlanResult
    problem: Problem
    kinds: tuple[SegmentKind, ...]
    lattice: Trajectory
    baseline: TrajectoryMetrics
    guess: SequenceGuess
    note: str
    on_lattice: tuple[Lattice, int, int] | None  # the plan's lattice, start and end keys


class CasadiRefiner:
    """The CasADi refiner (sqpmethod, then IPOPT where it fails, by default: :func:`default_solver`).

    Parameters
    ----------
    solver
        ``"sqpmethod+ipopt"`` (the default, None: :func:`default_solver`): sqpmethod, and
        IPOPT (from the same start, with its own NLP, built when first needed) on an NLP that
        sqpmethod does not solve; ``solver_options`` are then IPOPT's. From the timed guess
        sqpmethod needs about 4 iterations where IPOPT needs 11-20, and solves all but a few
        of the NLPs IPOPT solves (``docs/refine.md``). ``"ipopt"``: IPOPT alone;
        ``"sqpmethod"`` (SQP with qpOASES; the chains are then evaluated with a clipped
        law-of-cosines argument so that no trial step is NaN) alone.
        ``"fatrop"`` is refused with the reason (see :func:`available`).
    slide_knots
        Knot intervals per slide segment (2..200).
    time_limit_s, max_iterations
        Limits of one NLP solve.
    solver_options
        Extra options: IPOPT option names for ipopt (``{"max_iter": 100}``), nlpsol
        options for sqpmethod; ``casadi.<name>`` for CasADi's own nlpsol options. Checked
        when the refiner is made: an unknown name or a bad value raises ConfigError.
    not_worse
        Constrain the refined trajectory to be no slower and no longer than the plan's
        time-parametrisation.
    warm_dual
        Warm starts also pass the previous multipliers, to a second IPOPT instance with
        ``warm_start_init_point`` (built on the first warm start, about 0.1 s). Measured on
        Fig. 4's neighbours: 2 iterations, against 12 from the primal solution alone
        (``benchmarks/refine.py``). ``False``: primal only.
    cache_size
        Built NLPs kept, by sequence shape.
    simplify
        Refine the plan's mode sequence without the slides that its cheapest realisation on
        the lattice leaves empty (:func:`vfopt.optimize.sequences.simplest_realisation`):
        a subsequence of the plan's, never a switch more, seeded at that realisation's
        switch points. Chattering plans (a slide there and back between two others) then
        converge in a fraction of the iterations, where their NLP otherwise drives whole
        segments to zero length (issue 11: 172 against 24 iterations). A plan with nothing
        to drop is refined exactly as with ``False``.
    timed_guess
        Seed the NLP at the switch points of the sequence's fastest realisation on the plan's
        lattice (:func:`vfopt.optimize.sequences.fastest_ends`: every slide at full speed,
        1 mm steps) instead of the plan's own, which are the cheapest in the planner's cost,
        not in time. On Fig. 4 the first slide's end is then 10.0 cm instead of 10.9 (the
        optimum: 9.96) and IPOPT needs 13 iterations instead of 44, to the same optimum.
        ``False``: the plan's switch points (or the simplified sequence's).
    """

    def __init__(
        self,
        solver: NlpSolverName | str | None = None,
        *,
        slide_knots: int = 12,
        time_limit_s: float = 5.0,
        max_iterations: int = 500,
        solver_options: Mapping[str, object] | None = None,
        not_worse: bool = True,
        warm_dual: bool = True,
        cache_size: int = 16,
        simplify: bool = True,
        timed_guess: bool = True,
    ) -> None:
        if solver is None:
            solver = default_solver()
        try:
            self.solver = solver if isinstance(solver, NlpSolverName) else NlpSolverName(solver)
        except ValueError:
            names = ", ".join(s.value for s in NlpSolverName)
            raise ConfigError(f"expected an NLP solver among {names}, found {solver!r}", key="solver") from None
        why_not = available(self.solver)
        if why_not is not None:
            raise ConfigError(f"NLP solver {self.solver.value!r} is not available: {why_not}", key="solver")
        if isinstance(slide_knots, bool) or not isinstance(slide_knots, int) or not 2 <= slide_knots <= 200:
            raise ConfigError(f"expected an integer from 2 to 200, found {slide_knots!r}", key="slide_knots")
        if not (isinstance(time_limit_s, int | float) and math.isfinite(time_limit_s) and time_limit_s > 0):
            raise ConfigError(f"expected a time limit > 0 s, found {time_limit_s!r}", key="time_limit_s")
        if isinstance(max_iterations, bool) or not isinstance(max_iterations, int) or max_iterations < 1:
            raise ConfigError(f"expected an integer >= 1, found {max_iterations!r}", key="max_iterations")
        if isinstance(cache_size, bool) or not isinstance(cache_size, int) or cache_size < 1:
            raise ConfigError(f"expected an integer >= 1, found {cache_size!r}", key="cache_size")
        from vfopt.optimize import nlp

        self._nlp = nlp
        self._backup: CasadiRefiner | None = None
        if self.solver is NlpSolverName.SQPMETHOD_IPOPT:
            # The IPOPT stage: the same settings, its own NLPs (built on the first NLP that
            # sqpmethod does not solve) and the user's solver options (IPOPT's names).
            self._backup = CasadiRefiner(
                NlpSolverName.IPOPT, slide_knots=slide_knots, time_limit_s=time_limit_s,
                max_iterations=max_iterations, solver_options=solver_options, not_worse=not_worse,
                warm_dual=warm_dual, cache_size=cache_size, simplify=simplify, timed_guess=timed_guess,
            )
            solver_options = None
        kind = nlp.NlpSolver.SQPMETHOD if self._backup is not None else nlp.NlpSolver(self.solver.value)
        self._kind = kind
        self.slide_knots = slide_knots
        self.time_limit_s = float(time_limit_s)
        self.max_iterations = max_iterations
        self.not_worse = not_worse
        self.warm_dual = warm_dual
        self.cache_size = cache_size
        self.simplify = simplify
        self.timed_guess = timed_guess
        user = dict(solver_options or {})
        base = nlp.default_options(kind, self.time_limit_s, max_iterations)
        if kind is nlp.NlpSolver.SQPMETHOD:
            base["qpsol"] = "qpoases"
            base["qpsol_options"] = {"printLevel": "none", "error_on_fail": False}
        self._options = nlp.merged_options(kind, base, user)
        if user:
            nlp.check_options(kind, self._options)
        self._warm_options: dict[str, Any] | None = None
        if warm_dual and kind is nlp.NlpSolver.IPOPT:
            # From a solution of a nearby problem (124 warm starts toward goals 0.3-1 mm from
            # Fig. 4's and one_roll50's, each of the same sequence): against mu_init 1e-6 and pushes
            # of 1e-9, median 4 iterations instead of 6 (Fig. 4's neighbours 2 instead of 4), the
            # same 121 solved, objectives within 3e-9 of a cold solve's; mu_init 1e-8, pushes of
            # 1e-5 or the adaptive strategy were no better.
            warm = nlp.merged_options(kind, self._options, {
                "warm_start_init_point": "yes",
                "warm_start_bound_push": 1e-6,
                "warm_start_mult_bound_push": 1e-6,
                "warm_start_slack_bound_push": 1e-6,
                "mu_init": 1e-9,
            })
            self._warm_options = warm
        self._cache: OrderedDict[Any, SequenceNlp] = OrderedDict()
        self._walks: OrderedDict[Any, Any] = OrderedDict()  # sequences.walk by (model, grid, start, kinds)
        self._plans: OrderedDict[int, _Prepared] = OrderedDict()  # checked plans by id (see _prepared)
        self.builds = 0
        """How many NLPs this refiner has built (a cached shape is not rebuilt)."""

    # ------------------------------------------------------------------------------
    def refine(
        self,
        problem: Problem,
        plan: PlanResult,
        objective: Objective | None = None,
        warm_start: RefineResult | None = None,
    ) -> RefineResult:
        """Refine ``plan`` for ``problem``; see the module docstring.

        Raises
        ------
        ConfigError
            For an empty plan, or one inconsistent with ``problem`` (another start, another
            hand geometry, a waypoint off its chain).
        """
        started = time.perf_counter()
        objective = objective or Objective.preset(ObjectiveKind.TIME)
        prepared = self._prepared(problem, plan)
        lattice, baseline, kinds = prepared.lattice, prepared.baseline, prepared.kinds

        def fallback(message: str, stats: RefineStats) -> RefineResult:
            return RefineResult(
                RefineStatus.FALLBACK,
                message + "; the trajectory is the plan, time-parametrised",
                objective.kind,
                objective,
                math.nan,
                lattice,
                baseline,
                baseline,
                kinds,
                replace(stats, total_time_s=time.perf_counter() - started),
            )

        if not kinds:
            if same_state(problem.start, problem.goal, 1e-12):
                return RefineResult(
                    RefineStatus.SOLVED, "the start is the goal: nothing to refine", objective.kind, objective,
                    0.0, lattice, baseline, baseline, (), RefineStats(total_time_s=time.perf_counter() - started),
                )
            return fallback("the plan has no actions, but the goal is not the start", RefineStats())
        guess, note = prepared.guess, prepared.note
        warm = warm_start.solution if warm_start is not None else None
        shape = self._nlp.NlpShape(guess.kinds, self.slide_knots, 30)
        if self.timed_guess and (warm is None or warm.shape != shape):  # a warm start needs no guess
            fastest = self._fastest(problem, prepared.on_lattice, guess.kinds)
            if fastest is not None:
                guess = SequenceGuess(guess.kinds, fastest)
        bounds = self._baseline_bounds(problem, lattice, baseline) if self.not_worse else (math.inf, math.inf)
        outcome = self.solve_sequence(problem, guess, objective, bounds, warm)
        if not outcome.ok or outcome.trajectory is None or outcome.metrics is None:
            return fallback(outcome.message + note, outcome.stats)
        metrics = outcome.metrics
        message = (
            f"{outcome.message}{note}; duration {metrics.duration_s:.3f} s (plan {baseline.duration_s:.3f} s), "
            f"path {metrics.path_length_m * 100:.2f} cm (plan {baseline.path_length_m * 100:.2f} cm), "
            f"{metrics.switches} switches (plan {baseline.switches})"
        )
        return RefineResult(
            RefineStatus.SOLVED,
            message,
            objective.kind,
            objective,
            outcome.objective,
            outcome.trajectory,
            metrics,
            baseline,
            guess.kinds,
            replace(outcome.stats, total_time_s=time.perf_counter() - started),
            outcome.solution,
        )

    def _prepared(self, problem: Problem, plan: PlanResult) -> _Prepared:
        """What a refine needs of ``(problem, plan)`` before the NLP: checked once per plan object.

        The checks of :func:`segments_from_plan` (the plan's start, every waypoint on its chain
        within limits), the plan time-parametrised, its metrics and the initial guess depend
        on nothing but ``problem`` and the plan's waypoints, metrics and ``step_cm``
        parameter. A plan is frozen, and
        the cache keeps a reference to it, so the same object (``is``, not an equal copy: its
        id cannot be reused while the cache holds it) with an equal problem gives the same
        answers: a warm refine of a plan it has already refined (a replanning loop, a sweep
        over objectives) does not check it again. A new plan object, whatever its values, is
        checked in full.
        """
        key = id(plan)
        found = self._plans.get(key)
        if found is not None and found.plan is plan and found.problem == problem:
            self._plans.move_to_end(key)
            return found
        segments = segments_from_plan(problem, plan)
        lattice = time_parametrize(problem, plan)
        baseline = trajectory_metrics(lattice, problem)
        kinds = kinds_of(segments)
        slides = [s for s in segments if not s.kind.is_roll]
        guess = SequenceGuess(kinds, tuple(s.end.d_left_m if s.kind.moves_left else s.end.d_right_m for s in slides))
        note = ""
        on_lattice = self._plan_lattice(problem, plan) if kinds and (self.simplify or self.timed_guess) else None
        simpler = self._simplified(problem, on_lattice, kinds) if self.simplify else None
        if simpler is not None:
            dropped = len(kinds) - len(simpler.kinds)
            note = (
                f"; refined the plan's sequence without the {dropped} segment{'s' if dropped != 1 else ''} its "
                f"cheapest realisation on the lattice leaves empty ({len(kinds)} -> {len(simpler.kinds)} segments)"
            )
            guess = simpler
        prepared = _Prepared(plan, problem, kinds, lattice, baseline, guess, note, on_lattice)
        self._plans[key] = prepared
        while len(self._plans) > self.cache_size:
            self._plans.popitem(last=False)
        return prepared

    def _baseline_bounds(
        self, problem: Problem, lattice: Trajectory, baseline: TrajectoryMetrics
    ) -> tuple[float, float]:
        """(motion time, path length) the refined trajectory may not exceed: the plan's.

        Only when the plan ends at the goal: a plan that stops at the lattice node nearest an
        off-lattice goal has done less than the refinement must (its slides are shorter), so
        there the bounds are left off and the metrics are only reported.
        """
        if not same_state(lattice.samples[-1].state, problem.goal, 1e-9):
            return math.inf, math.inf
        switches = baseline.switches * problem.limits.friction_switch_s
        motion = baseline.duration_s - switches
        return motion * (1 + NOT_WORSE_RTOL), baseline.path_length_m * (1 + NOT_WORSE_RTOL)

    def _plan_lattice(self, problem: Problem, plan: PlanResult) -> tuple[Lattice, int, int] | None:
        """(the plan's lattice, its start key, its end key), or None when there is no lattice to
        ask: a plan whose step is unknown, or whose start and end are not nodes of one lattice."""
        from vfopt.planning.lattice_cache import LatticeCache

        step_cm = plan.params.get("step_cm")
        if not plan.waypoints or not isinstance(step_cm, int | float) or isinstance(step_cm, bool) or step_cm <= 0:
            return None
        first, last = plan.waypoints[0].configuration.state, plan.waypoints[-1].configuration.state
        lattice = LatticeCache(step_cm / 100.0).get(problem.model, first)
        start, end = lattice.nearest_key(first), lattice.nearest_key(last)
        if start is None or end is None or max(start[1], end[1]) > 1e-9:
            return None
        return lattice, start[0], end[0]

    def _walk(self, key: tuple[Any, ...], make: Callable[[], Any]) -> Any:
        """A walk of the sequence tree from a start (``make()``), kept by ``key``: it does not
        depend on the goal, so the next refine (a warm start toward a nearby goal, a replan
        from the same start) reuses it."""
        if key in self._walks:
            self._walks.move_to_end(key)
            return self._walks[key]
        walked = make()
        self._walks[key] = walked
        while len(self._walks) > self.cache_size:
            self._walks.popitem(last=False)
        return walked

    def _simplified(
        self, problem: Problem, found: tuple[Lattice, int, int] | None, kinds: tuple[SegmentKind, ...]
    ) -> SequenceGuess | None:
        """The plan's sequence without the slides its cheapest lattice realisation leaves empty,
        seeded at that realisation; None when there is nothing to drop (or no lattice)."""
        from vfopt.optimize.sequences import simplest_realisation, walk

        if found is None:
            return None
        lattice, start, end = found
        key = (problem.model, lattice.grid, start, kinds)
        walked = self._walk(key, lambda: walk(lattice, start, kinds))
        # A pure function of the walk and the end node, kept as the fastest realisation's ends are:
        # a new plan object toward the same lattice node (a replan, a copy) does not trace it back again.
        simple = None if walked is None else self._walk(
            (*key, end, "simplest"), lambda: simplest_realisation(lattice, start, end, kinds, walked)
        )
        if simple is None or simple.kinds == kinds:
            return None
        return SequenceGuess(simple.kinds, simple.slide_ends)

    def _fastest(
        self, problem: Problem, found: tuple[Lattice, int, int] | None, kinds: tuple[SegmentKind, ...]
    ) -> tuple[float, ...] | None:
        """The switch points of the fastest realisation of ``kinds`` on the plan's lattice
        (:func:`vfopt.optimize.sequences.fastest_ends`), or None."""
        from vfopt.optimize.sequences import fastest_ends, timed_walk

        if found is None:
            return None
        lattice, start, end = found
        speed = problem.limits.max_finger_speed_rad_s
        key = (problem.model, lattice.grid, start, kinds, speed)
        walked = self._walk(key, lambda: timed_walk(lattice, start, kinds, speed))
        if walked is None:
            return None
        # A pure function of the walk and the end node: kept too, so that refining the same
        # plan again (another objective, a repeated refine) does not trace it back again.
        ends: tuple[float, ...] | None = self._walk((*key, end), lambda: fastest_ends(lattice, walked, end, speed))
        return ends

    # ------------------------------------------------------------------------------
    def nlp_for(self, kinds: Sequence[SegmentKind]) -> tuple[SequenceNlp, bool]:
        """The NLP of ``kinds`` (built now, or from the cache) and whether it was cached."""
        nlp = self._nlp
        shape = nlp.NlpShape(tuple(kinds), self.slide_knots, 30)
        key = (shape, self._kind)
        built = self._cache.get(key)
        if built is not None:
            self._cache.move_to_end(key)
            return built, True
        built = nlp.SequenceNlp(shape, self._kind, self._options, self._warm_options,
                                safe=self._kind is not nlp.NlpSolver.IPOPT)
        self.builds += 1
        self._cache[key] = built
        while len(self._cache) > self.cache_size:
            self._cache.popitem(last=False)
        return built, False

    def solve_sequence(
        self,
        problem: Problem,
        guess: SequenceGuess,
        objective: Objective,
        bounds: tuple[float, float] = (math.inf, math.inf),
        warm: NlpSolution | None = None,
    ) -> SequenceOutcome:
        """Solve the NLP of ``guess.kinds`` from ``guess`` (or from ``warm``, a solution of the
        same shape) and check the result with :mod:`vfopt.optimize.checks`; with
        ``sqpmethod+ipopt``, IPOPT solves (from the same start) what sqpmethod does not."""
        first = self._solve_sequence(problem, guess, objective, bounds, warm)
        if first.ok or self._backup is None:
            return first
        second = self._backup.solve_sequence(problem, guess, objective, bounds, warm)
        a, b = first.stats, second.stats
        stats = replace(
            b,
            solver=self.solver.value,
            iterations=a.iterations + b.iterations,
            nlp_solves=a.nlp_solves + b.nlp_solves,
            reused=a.reused and b.reused,
            build_time_s=a.build_time_s + b.build_time_s,
            solve_time_s=a.solve_time_s + b.solve_time_s,
            solver_time_s=_plus(a.solver_time_s, b.solver_time_s),
            function_time_s=_plus(a.function_time_s, b.function_time_s),
        )
        message = f"{second.message} (after sqpmethod: {first.message})"
        return replace(second, message=message, stats=stats)

    @property
    def builds_total(self) -> int:
        """NLPs built by this refiner and its IPOPT stage."""
        return self.builds + (self._backup.builds if self._backup is not None else 0)

    def _solve_sequence(
        self,
        problem: Problem,
        guess: SequenceGuess,
        objective: Objective,
        bounds: tuple[float, float],
        warm: NlpSolution | None,
    ) -> SequenceOutcome:
        nlp = self._nlp
        model = problem.model
        kinds = guess.kinds
        turns = _turns(problem.start.quarter_turns, kinds)
        built, reused = self.nlp_for(kinds)
        stats = RefineStats(
            solver=self.solver.value,
            reused=reused,
            variables=built.n_x,
            constraints=built.n_g,
            build_time_s=0.0 if reused else built.build_time_s,
        )
        data = nlp.NlpData(
            model, problem.limits, problem.start, problem.goal, objective, turns, bounds[0], bounds[1]
        )
        warm_ok = warm is not None and warm.shape == built.shape
        if warm is not None and warm_ok:
            x0 = warm.x
        else:
            x0 = built.guess(data, _guess_knots(problem.start, kinds, guess.slide_ends, model, self.slide_knots))
        stats = replace(stats, warm_started=warm_ok)
        p = built.parameters(data)
        check = built.precheck(data, p)
        if not check.ok:
            return SequenceOutcome(
                False, f"the mode sequence cannot satisfy a constraint: {check.message}", None, math.nan, stats,
                None, (),
            )
        outcome = built.solve(data, x0, warm if (warm_ok and self.warm_dual) else None, p)
        stats = _add(stats, outcome)
        if not outcome.success:
            if not outcome.trace:
                detail = "; its last iterate is not finite"
            else:
                families = built.violated_families(data, outcome.x, p)
                detail = (
                    "; not converged: " + ", ".join(families)
                    if families
                    else "; no constraint is violated by more than 1e-7 at its last iterate: it stopped before "
                    "its own tolerances (feasibility 1e-10, optimality 1e-8) held"
                )
            return SequenceOutcome(
                False, f"the NLP did not converge: {outcome.message}{detail}", None, math.nan, stats, None, ()
            )
        # The samples, and their columns (for every check and metric below) from the same arrays.
        trajectory, columns = _trajectory(built, outcome, kinds, turns, problem)
        residuals = chain_residuals(trajectory, model, columns=columns)
        problems = _check(trajectory, problem, kinds, built, residuals, columns)
        if problems:
            more = f" (and {len(problems) - 1} more)" if len(problems) > 1 else ""
            return SequenceOutcome(
                False, f"the NLP's solution failed a check: {problems[0]}{more}", None, math.nan, stats, None, ()
            )
        slide_ends = tuple(float(k[-1]) for k in built.slide_knots_of(outcome.x))
        metrics = trajectory_metrics(trajectory, problem, residuals=residuals, columns=columns)
        return SequenceOutcome(True, outcome.message, trajectory, outcome.objective, stats, outcome.solution,
                               slide_ends, metrics)


def _turns(k0: int, kinds: Sequence[SegmentKind]) -> tuple[int, ...]:
    out = []
    k = k0
    for kind in kinds:
        out.append(k % 4)
        k += kind.turns
    return tuple(out)


def _guess_knots(
    start: FingerState, kinds: Sequence[SegmentKind], slide_ends: Sequence[float], model: Any, n: int
) -> list[np.ndarray]:
    """Knots 1..n of each slide, evenly spaced in d from its start to its end.

    (Measured on Fig. 4, Fig. 5 and Table II: fewer IPOPT iterations than knots spread
    evenly in time along the plan's path, which start with every speed limit active.)
    """
    state = start
    ends = iter(slide_ends)
    knots: list[np.ndarray] = []
    for kind in kinds:
        if kind.is_roll:
            state = model.roll_end(state, ccw=kind is SegmentKind.ROLL_CCW)
            continue
        end = next(ends)
        if kind.moves_left:
            knots.append(np.linspace(state.d_left_m, end, n + 1)[1:])
            state = FingerState(end, state.d_right_m, state.quarter_turns)
        else:
            knots.append(np.linspace(state.d_right_m, end, n + 1)[1:])
            state = FingerState(state.d_left_m, end, state.quarter_turns)
    return knots


def _plus(a: float, b: float) -> float:
    """a + b, where a nan (a time the solver does not report) counts as nothing."""
    if math.isnan(a):
        return b
    return a if math.isnan(b) else a + b


def _add(stats: RefineStats, outcome: NlpOutcome) -> RefineStats:
    plus = _plus
    return replace(
        stats,
        solver_status=outcome.return_status,
        iterations=stats.iterations + outcome.iterations,
        nlp_solves=stats.nlp_solves + 1,
        solve_time_s=stats.solve_time_s + outcome.solve_time_s,
        solver_time_s=plus(stats.solver_time_s, outcome.solver_time_s),
        function_time_s=plus(stats.function_time_s, outcome.function_time_s),
    )


def _trajectory(
    built: SequenceNlp, outcome: NlpOutcome, kinds: Sequence[SegmentKind], turns: Sequence[int], problem: Problem
) -> tuple[Trajectory, TrajectoryColumns]:
    """The solution's samples, and their :class:`TrajectoryColumns` made from the same arrays (the
    samples' own doubles: what ``TrajectoryColumns.of`` would read back from them)."""
    trace = outcome.trace
    last_roll = built.shape.roll_intervals
    names = ("t", "theta_left", "theta_right", "d_left", "d_right", "x", "y", "yaw")
    t, theta_left, theta_right, d_left, d_right, x, y, yaw = (np.ascontiguousarray(trace[n], float) for n in names)
    t_s, theta_l, theta_r, d_l, d_r, x_m, y_m, yaw_r = (
        a.tolist() for a in (t, theta_left, theta_right, d_left, d_right, x, y, yaw)
    )
    samples: list[TrajectorySample] = []
    modes: list[Mode] = []
    labels: list[int] = []
    for info, ts, tl, tr, dl, dr, xs, ys, yaws in zip(built.samples, t_s, theta_l, theta_r, d_l, d_r, x_m, y_m, yaw_r):
        if info.segment < 0:
            k = problem.start.quarter_turns
        else:
            k = turns[info.segment]
            if info.roll_index == last_roll:
                k += kinds[info.segment].turns
        k %= 4
        samples.append(_sample(ts, info.mode, tl, tr, _state(dl, dr, k), _pose(xs, ys, yaws)))
        modes.append(info.mode)
        labels.append(k)
    columns = TrajectoryColumns(t, theta_left, theta_right, d_left, d_right, x, y, yaw, tuple(modes), tuple(labels))
    return Trajectory(tuple(samples)), columns


def _check(
    trajectory: Trajectory,
    problem: Problem,
    kinds: Sequence[SegmentKind],
    built: SequenceNlp,
    residuals: np.ndarray,
    columns: TrajectoryColumns,
) -> list[str]:
    """The trajectory checks, every roll's start feasible by the numpy four-bar (31 samples),
    and the friction switches those of the mode sequence."""
    found = trajectory_violations(trajectory, problem, residuals=residuals, columns=columns)
    if found:
        return found
    model = problem.model
    starts = [trajectory.samples[i].state for i, info in enumerate(built.samples) if info.roll_index == 1]
    rolls = [k for k in kinds if k.is_roll]
    for kind, state in zip(rolls, starts):
        ccw = kind is SegmentKind.ROLL_CCW
        if not roll_fits(model, ccw, state):
            found.append(f"the {kind.value} roll from {state} does not fit (numpy four-bar check)")
    if switch_count(kinds) != trajectory.switches:
        found.append(f"{trajectory.switches} friction switches, the mode sequence has {switch_count(kinds)}")
    return found
