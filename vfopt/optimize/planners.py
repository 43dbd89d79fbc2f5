"""Optimization planners beside the A* family: ``sequence-nlp`` and ``minlp``.

Both pose the task as optimization over mode sequences and switch points, and both return
the same :class:`~vfopt.planning.base.PlanResult` contract as A* (waypoints one lattice
step apart, checked by :func:`~vfopt.planning.validate.plan_violations`), as an
:class:`OptimizationPlanResult` that also carries the refined trajectory, which ends
exactly at the goal (the waypoints end at the goal's nearest lattice node, as A*'s do).

``sequence-nlp``
    Enumerates mode sequences breadth-first (:mod:`vfopt.optimize.sequences`), pruned by
    what each prefix can reach; ranks the sequences that reach the goal by slide length
    plus a cost per friction switch; solves the refinement NLP of the best ``max_nlps``
    (seeded with each sequence's cheapest switch points) and keeps the best objective.
    ``stats.expansions`` counts sequence prefixes expanded.
``minlp``
    The mode of each slide slot and the rolls between them as integer variables over a
    horizon, solved by bonmin (:mod:`vfopt.optimize.minlp`); its sequence and switch points
    seed the refinement NLP. Before bonmin, the lattice's mode sequences (the enumeration
    of ``sequence-nlp``, up to :data:`SEED_SEGMENTS` segments) give the horizon the task
    needs, bonmin's starting point, and the answer when bonmin still finds nothing: its NLP
    relaxations are nonconvex, so its INFEASIBLE is no proof, and the lattice's best
    sequence is refined instead. So ``infeasible`` means that no sequence of up to that many
    segments reaches the goal on the lattice (or none fits a horizon set by hand), and its
    message names the horizon. ``stats.expansions`` counts bonmin's branch-and-bound nodes,
    ``stats.generated`` the NLP relaxations it solved; ``Budget.max_expansions`` is its
    node limit.

``cost`` is the refinement NLP's objective value (local optima: no bound on it).
``suboptimality_bound`` is the optimality gap of the plan on the lattice: the lattice cost of
its waypoints (eqs. 5-6, gamma_rotate 90) over the lattice's lower bound, the optimum of an
A* search on the same lattice (:func:`vfopt.planning.astar.lattice_lower_bound`; the
admissible heuristic at the start if that search would take more than a few thousand
expansions). So it bounds how far the waypoints are from the best lattice plan, not the
objective in ``cost``.

Importing this module does not import CasADi.
"""

from __future__ import annotations

import math
import time
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np

from vfopt.model import Action, FingerState, KinematicModel
from vfopt.optimize.objective import Objective, ObjectiveKind
from vfopt.planning.astar import lattice_lower_bound
from vfopt.planning.base import Budget, PlanResult, PlanStatus, SearchStats, Waypoint
from vfopt.planning.lattice import Lattice
from vfopt.planning.lattice_cache import LatticeCache, LatticeEndpoints
from vfopt.planning.waypoints import build_waypoints, start_configuration

if TYPE_CHECKING:
    from vfopt.optimize.refine import CasadiRefiner, RefineResult, SequenceOutcome
    from vfopt.optimize.segments import SegmentKind
    from vfopt.optimize.sequences import Enumeration
    from vfopt.problem import Problem

# The rest of vfopt.optimize imports CasADi: it is imported inside the functions below, when
# a planner solves, so that making a planner (and the registry) stays cheap.



@dataclass(frozen=True, slots=True)
class OptimizationPlanResult(PlanResult):
    """A :class:`PlanResult` with the refined trajectory (``refined``), the mode
    sequence chosen and how many NLPs were solved to choose it."""

    refined: RefineResult | None = None
    sequence: tuple[SegmentKind, ...] = ()
    nlp_solves: int = 0


class _OptimizationPlanner:
    """What both planners share: endpoint checks, the lattice of the waypoints, the refiner."""

    def __init__(
        self,
        name: str,
        params: dict[str, object],
        *,
        objective: str,
        slide_knots: int,
        nlp_solver: str,
        step_cm: float,
    ) -> None:
        self.name = name
        self._params = params
        self.objective = Objective.preset(ObjectiveKind(objective))
        self.step_m = step_cm / 100.0
        self._slide_knots = slide_knots
        self._nlp_solver = nlp_solver
        self._refiner: CasadiRefiner | None = None
        self._lattices = LatticeCache(self.step_m)

    @property
    def params(self) -> Mapping[str, object]:
        return dict(self._params)

    @property
    def refiner(self) -> CasadiRefiner:
        """The refiner (made on first use; it keeps the built NLPs across solves)."""
        if self._refiner is None:
            from vfopt.optimize.refine import CasadiRefiner

            self._refiner = CasadiRefiner(self._nlp_solver, slide_knots=self._slide_knots, not_worse=False)
        return self._refiner

    def lattice(self, model: KinematicModel, anchor: FingerState) -> Lattice:
        return self._lattices.get(model, anchor)

    # -- results -------------------------------------------------------------------
    def _result(self, status: PlanStatus, message: str, stats: SearchStats | None = None,
                waypoints: tuple[Waypoint, ...] = ()) -> OptimizationPlanResult:
        return OptimizationPlanResult(
            status=status, message=message, solver=self.name, params=self.params, waypoints=waypoints,
            stats=stats or SearchStats(), expanded=np.zeros((0, 3)),
        )

    def _at_the_goal(self, problem: Problem, started: float) -> OptimizationPlanResult:
        """The start is the goal's lattice node: the plan is the start, the trajectory one sample."""
        from vfopt.optimize.checks import trajectory_metrics
        from vfopt.optimize.refine import RefineResult, RefineStats, RefineStatus
        from vfopt.optimize.segments import same_state
        from vfopt.optimize.timing import time_parametrize

        waypoints = self._start_only(problem)
        plan = PlanResult(PlanStatus.EXACT, "", self.name, self.params, waypoints)
        still = time_parametrize(problem, plan)
        metrics = trajectory_metrics(still, problem)
        exact = same_state(problem.start, problem.goal, 1e-12)
        refined = RefineResult(
            RefineStatus.SOLVED if exact else RefineStatus.FALLBACK,
            "the start is the goal: nothing to refine" if exact else
            "the goal is within half a lattice step of the start; no mode sequence was searched",
            self.objective.kind, self.objective, 0.0 if exact else math.nan, still, metrics, metrics, (),
            RefineStats(),
        )
        return OptimizationPlanResult(
            status=PlanStatus.EXACT,
            message="the start is the goal's lattice node: no action needed",
            solver=self.name,
            params=self.params,
            waypoints=waypoints,
            cost=0.0,
            suboptimality_bound=1.0,
            stats=SearchStats(time_s=time.perf_counter() - started),
            expanded=np.zeros((0, 3)),
            refined=refined,
        )

    def _start_only(self, problem: Problem) -> tuple[Waypoint, ...]:
        config = start_configuration(problem.model, problem.start, None)
        return (Waypoint(None, config),)

    def _finish(
        self,
        problem: Problem,
        lattice: Lattice,
        keys: tuple[int, int],
        kinds: tuple[SegmentKind, ...],
        ends_options: Sequence[Sequence[float]],
        outcome: SequenceOutcome | None,
        stats: SearchStats,
        message: str,
        nlp_solves: int,
    ) -> OptimizationPlanResult:
        """The plan on the lattice and the refined trajectory (or the plan's timing if the NLP failed)."""
        from vfopt.optimize.checks import trajectory_metrics
        from vfopt.optimize.refine import RefineResult, RefineStats, RefineStatus
        from vfopt.optimize.rounding import lattice_steps
        from vfopt.optimize.timing import time_parametrize

        steps = None
        for ends in ends_options:
            steps = lattice_steps(lattice, keys[0], keys[1], kinds, ends)
            if steps is not None:
                break
        if steps is None:
            return self._result(
                PlanStatus.INFEASIBLE,
                f"{message}; but the mode sequence {_names(kinds)} could not be put on the {self.step_m * 1000:g} mm "
                "lattice (every rounding of its switch points meets an infeasible node): the goal is not reachable "
                "by it on the lattice",
                stats,
            )
        waypoints, metrics = build_waypoints(problem.model, problem.start, steps)
        gap = self._lattice_gap(lattice, keys, steps)
        plan = PlanResult(PlanStatus.EXACT, message, self.name, self.params, waypoints, metrics=metrics)
        lattice_timing = time_parametrize(problem, plan)
        baseline = trajectory_metrics(lattice_timing, problem)
        objective = self.objective
        if outcome is not None and outcome.ok and outcome.trajectory is not None:
            refined = RefineResult(
                RefineStatus.SOLVED, outcome.message, objective.kind, objective, outcome.objective,
                outcome.trajectory, trajectory_metrics(outcome.trajectory, problem), baseline, kinds,
                outcome.stats, outcome.solution,
            )
            cost = outcome.objective
        else:
            why = outcome.message if outcome is not None else "no NLP was solved"
            refined = RefineResult(
                RefineStatus.FALLBACK, f"{why}; the trajectory is the plan, time-parametrised", objective.kind,
                objective, math.nan, lattice_timing, baseline, baseline, kinds,
                outcome.stats if outcome is not None else RefineStats(),
            )
            motion = baseline.duration_s - baseline.switches * problem.limits.friction_switch_s
            cost = objective.time * motion + objective.length * baseline.path_length_m / 0.01
        m = refined.metrics
        full = (
            f"{message}; sequence {_names(kinds)}; refined ({refined.status.value}): duration {m.duration_s:.3f} s, "
            f"path {m.path_length_m * 100:.2f} cm, {m.switches} switches, goal error {m.goal_error_m * 1000:.3g} mm"
        )
        return OptimizationPlanResult(
            status=PlanStatus.EXACT,
            message=full,
            solver=self.name,
            params=self.params,
            waypoints=waypoints,
            cost=cost,
            suboptimality_bound=gap,
            stats=stats,
            metrics=metrics,
            expanded=np.zeros((0, 3)),
            refined=refined,
            sequence=kinds,
            nlp_solves=nlp_solves,
        )


    def _lattice_gap(self, lattice: Lattice, keys: tuple[int, int], steps: Sequence[tuple[Action, object]]) -> float:
        """The waypoints' lattice cost over the lattice's lower bound to the same goal node (>= 1)."""
        roll = lattice.roll_cost_m(GAMMA_ROTATE_M)
        cost = sum(roll if action.is_rotation else lattice.step_m for action, _ in steps)
        h = self._lattices.heuristic(lattice, keys[1], "shift", GAMMA_ROTATE_M)
        lower = lattice_lower_bound(lattice, h, keys[0], keys[1], GAMMA_ROTATE_M)
        ratio = cost / lower if lower > 0 else 1.0
        return ratio if ratio > 1.0 + 1e-12 else 1.0  # equal costs summed in another order: optimal


GAMMA_ROTATE_M = 0.9
"""The roll cost beyond 2 l of the lattice cost the gap is measured in (the A* family's default)."""


def _names(kinds: Sequence[SegmentKind]) -> str:
    return ", ".join(k.value for k in kinds) if kinds else "(none)"


def exact_goal_ends(
    model: KinematicModel, start: FingerState, kinds: Sequence[SegmentKind], ends: Sequence[float], goal: FingerState
) -> tuple[float, ...]:
    """``ends`` with the last slide of each finger moved so that the sequence ends at ``goal`` exactly."""
    from vfopt.optimize.segments import end_state

    out = list(ends)
    reached = end_state(model, start, kinds, out)
    slides = [i for i, k in enumerate(kinds) if not k.is_roll]
    for moves_left, error in ((True, goal.d_left_m - reached.d_left_m), (False, goal.d_right_m - reached.d_right_m)):
        last = max((n for n, i in enumerate(slides) if kinds[i].moves_left is moves_left), default=None)
        if last is not None:
            out[last] += error
    return tuple(out)


def _budget_left(budget: Budget, started: float) -> float:
    return math.inf if budget.time_s is None else budget.time_s - (time.perf_counter() - started)


class SequenceNlpPlanner(_OptimizationPlanner):
    """Mode-sequence enumeration with reachability pruning, then the NLP of the best few."""

    def __init__(
        self,
        name: str,
        *,
        objective: str = "time",
        max_segments: int = 6,
        max_nlps: int = 2,
        switch_cost_cm: float = 1.0,
        slide_knots: int = 12,
        nlp_solver: str = "ipopt",
        step_cm: float = 0.1,
    ) -> None:
        params: dict[str, object] = {
            "objective": objective,
            "max_segments": max_segments,
            "max_nlps": max_nlps,
            "switch_cost_cm": switch_cost_cm,
            "slide_knots": slide_knots,
            "nlp_solver": nlp_solver,
            "step_cm": step_cm,
        }
        super().__init__(name, params, objective=objective, slide_knots=slide_knots, nlp_solver=nlp_solver,
                         step_cm=step_cm)
        self.max_segments = max_segments
        self.max_nlps = max_nlps
        self.switch_cost_m = switch_cost_cm / 100.0

    def solve(self, problem: Problem, budget: Budget | None = None) -> PlanResult:
        from vfopt.optimize.refine import SequenceGuess
        from vfopt.optimize.sequences import Candidate, enumerate_sequences

        budget = budget or Budget()
        started = time.perf_counter()
        found = self._lattices.endpoints(problem)
        if not isinstance(found, LatticeEndpoints):
            return self._result(*found)
        lattice, start_key, goal_key = found.lattice, found.start, found.goal
        if start_key == goal_key:
            return self._at_the_goal(problem, started)

        def stop(expansions: int) -> bool:
            if budget.max_expansions is not None and expansions >= budget.max_expansions:
                return True
            return _budget_left(budget, started) <= 0

        enum = enumerate_sequences(lattice, start_key, goal_key, self.max_segments, stop)

        def stats() -> SearchStats:
            return SearchStats(enum.expansions, enum.generated, 0, time.perf_counter() - started)

        if enum.budget_hit:
            return self._result(
                PlanStatus.TIMEOUT,
                f"budget exhausted after {enum.expansions} expansions of the mode-sequence tree "
                f"({len(enum.candidates)} sequences reaching the goal so far, none refined); the plan is the start",
                stats(),
                self._start_only(problem),
            )
        if not enum.candidates:
            return self._result(
                PlanStatus.INFEASIBLE,
                f"the goal is not reachable from the start by any mode sequence of up to {self.max_segments} "
                f"segments: all {enum.expansions} sequence prefixes explored",
                stats(),
            )
        ranked = sorted(enum.candidates, key=lambda c: (c.estimate(self.switch_cost_m), len(c.kinds)))
        best: tuple[Candidate, SequenceOutcome] | None = None
        solved = 0
        first: SequenceOutcome | None = None
        for candidate in ranked[: self.max_nlps]:
            if solved and _budget_left(budget, started) <= 0:
                break
            guess = SequenceGuess(
                candidate.kinds,
                exact_goal_ends(problem.model, problem.start, candidate.kinds, candidate.slide_ends, problem.goal),
            )
            outcome = self.refiner.solve_sequence(problem, guess, self.objective)
            solved += 1
            first = first or outcome
            if outcome.ok and (best is None or outcome.objective < best[1].objective):
                best = (candidate, outcome)
        cut = " (the time budget ended the NLPs early)" if solved < min(self.max_nlps, len(ranked)) else ""
        message = (
            f"{len(enum.candidates)} mode sequences reach the goal ({enum.expansions} prefixes expanded); "
            f"solved {solved} NLP{'s' if solved != 1 else ''}{cut}"
        )
        if best is None:
            top = ranked[0]
            return self._finish(problem, lattice, (start_key, goal_key), top.kinds, [top.slide_ends], first,
                                stats(), message + ", none converged", solved)
        candidate, outcome = best
        return self._finish(
            problem, lattice, (start_key, goal_key), candidate.kinds, [outcome.slide_ends, candidate.slide_ends],
            outcome, stats(), message, solved,
        )


class MinlpPlanner(_OptimizationPlanner):
    """The mode choice as integers over a horizon of slides, solved by bonmin, then refined."""

    def __init__(
        self,
        name: str,
        *,
        objective: str = "time",
        horizon: int = 0,
        switch_cost_cm: float = 1.0,
        slide_samples: int = 3,
        roll_samples: int = 7,
        slide_knots: int = 12,
        nlp_solver: str = "ipopt",
        step_cm: float = 0.1,
    ) -> None:
        params: dict[str, object] = {
            "objective": objective,
            "horizon": horizon,
            "switch_cost_cm": switch_cost_cm,
            "slide_samples": slide_samples,
            "roll_samples": roll_samples,
            "slide_knots": slide_knots,
            "nlp_solver": nlp_solver,
            "step_cm": step_cm,
        }
        super().__init__(name, params, objective=objective, slide_knots=slide_knots, nlp_solver=nlp_solver,
                         step_cm=step_cm)
        self.horizon = horizon
        self.switch_cost_cm = switch_cost_cm
        self.slide_samples = slide_samples
        self.roll_samples = roll_samples

    def solve(self, problem: Problem, budget: Budget | None = None) -> PlanResult:
        from vfopt.optimize.minlp import MinlpOptions, MinlpSeed, slots_needed, solve_minlp
        from vfopt.optimize.sequences import allowed_rolls, enumerate_sequences

        budget = budget or Budget()
        started = time.perf_counter()
        found = self._lattices.endpoints(problem)
        if not isinstance(found, LatticeEndpoints):
            return self._result(*found)
        lattice, start_key, goal_key = found.lattice, found.start, found.goal
        if start_key == goal_key:
            return self._at_the_goal(problem, started)
        # The lattice's mode sequences: which horizon the task needs, a feasible start for
        # bonmin, and the answer when bonmin's nonconvex relaxations stall (module docstring).
        enum = enumerate_sequences(
            lattice, start_key, goal_key, SEED_SEGMENTS, lambda _: _budget_left(budget, started) <= 0
        )
        if enum.budget_hit:
            return self._result(
                PlanStatus.TIMEOUT,
                f"budget exhausted after {enum.expansions} expansions of the lattice's mode-sequence tree, "
                "before the MINLP; the plan is the start",
                SearchStats(0, 0, 0, time.perf_counter() - started),
                self._start_only(problem),
            )
        rolls = allowed_rolls(problem.goal.quarter_turns - problem.start.quarter_turns)[1]
        fitting = [c for c in enum.candidates if not self.horizon or slots_needed(c.kinds) <= self.horizon]
        if not fitting:
            return self._result(PlanStatus.INFEASIBLE, self._unreachable(enum, rolls), SearchStats(
                0, 0, 0, time.perf_counter() - started))
        best = min(fitting, key=lambda c: (c.estimate(self.switch_cost_cm / 100.0), len(c.kinds)))
        horizon = self.horizon or max(3, 2 + rolls, slots_needed(best.kinds))
        options = MinlpOptions(
            horizon=horizon,
            slide_samples=self.slide_samples,
            roll_samples=self.roll_samples,
            switch_cost_cm=self.switch_cost_cm,
            time_limit_s=max(min(_budget_left(budget, started), 1e6), 1e-3),
            node_limit=budget.max_expansions,
        )
        seed = MinlpSeed(
            best.kinds, exact_goal_ends(problem.model, problem.start, best.kinds, best.slide_ends, problem.goal)
        )
        outcome = solve_minlp(problem.model, problem.start, problem.goal, options, seed)
        stats = SearchStats(outcome.nodes, outcome.nlps, 0, time.perf_counter() - started)
        summary = f"bonmin: {outcome.status}, {outcome.nodes} nodes, {outcome.nlps} NLP relaxations"
        out_of_time = budget.time_s is not None and time.perf_counter() - started >= budget.time_s
        if not outcome.feasible and (outcome.node_limit_hit or out_of_time):
            return self._result(
                PlanStatus.TIMEOUT,
                f"budget exhausted ({summary}) before a mode sequence was found; the plan is the start",
                stats,
                self._start_only(problem),
            )
        tried = []
        if outcome.feasible and outcome.kinds:
            tried.append((outcome.kinds, outcome.slide_ends, f"{summary}; horizon {horizon}; sequence cost "
                                                             f"{outcome.objective:.3f}"))
        note = "found no mode sequence" if not outcome.feasible else "found a sequence that the lattice cannot hold"
        tried.append((best.kinds, best.slide_ends, (
            f"{summary}; horizon {horizon}; bonmin {note} although it started from one the lattice has (its NLP "
            "relaxations are nonconvex: that is no proof), so the lattice's best sequence is refined")))
        result: OptimizationPlanResult | None = None
        for kinds, ends, message in tried:
            result = self._refined(problem, lattice, (start_key, goal_key), kinds, ends, stats, message)
            if result.status is PlanStatus.EXACT:
                return result
        assert result is not None
        return result

    def _refined(
        self, problem: Problem, lattice: Lattice, keys: tuple[int, int], kinds: tuple[SegmentKind, ...],
        ends: tuple[float, ...], stats: SearchStats, message: str,
    ) -> OptimizationPlanResult:
        """The sequence refined (seeded at ``ends``) and put on the lattice (:meth:`_finish`)."""
        from vfopt.optimize.refine import SequenceGuess

        guess = SequenceGuess(kinds, exact_goal_ends(problem.model, problem.start, kinds, ends, problem.goal))
        refined = self.refiner.solve_sequence(problem, guess, self.objective)
        ends_options = [ends]
        if refined.ok:
            ends_options.insert(0, refined.slide_ends)
        return self._finish(problem, lattice, keys, kinds, ends_options, refined, stats, message, 1)

    def _unreachable(self, enum: Enumeration, rolls: int) -> str:
        """Why no horizon can help, or which horizon is too short: the message of ``infeasible``."""
        if self.horizon and enum.candidates:
            from vfopt.optimize.minlp import slots_needed

            need = min(slots_needed(c.kinds) for c in enum.candidates)
            slides = f"{self.horizon} slide{'s' if self.horizon != 1 else ''}"
            return (
                f"the goal is not reachable from the start by any mode sequence of up to {slides} "
                f"(the horizon set): on the lattice the shortest sequences that reach it need a horizon of {need}"
            )
        horizon = self.horizon or max(3, 2 + rolls)
        return (
            f"the goal is not reachable from the start by any mode sequence of up to {SEED_SEGMENTS} segments "
            f"on the lattice ({enum.expansions} sequence prefixes explored; the MINLP's horizon would be "
            f"{horizon} slide{'s' if horizon != 1 else ''}), so the MINLP was not solved"
        )


SEED_SEGMENTS = 8
"""Longest mode sequence (slides and rolls) the minlp planner looks for on the lattice."""


__all__ = ["MinlpPlanner", "OptimizationPlanResult", "SequenceNlpPlanner", "exact_goal_ends"]
