"""Refinement benchmark: measures, never asserts. What the numbers mean: docs/refine.md ("Measured").

Run from the repository root::

    .venv/bin/python benchmarks/refine.py [--repeats 9] [--nearby 6] [--seed 0]

Sections (issue 3's speed targets in brackets):

1. Building the NLP of the Fig. 4 plan's mode sequence [<= 1 s].
2. Refining the Fig. 4 plan with the NLP built [<= 100 ms], and where the time goes:
   the solver's own work, CasADi's function evaluations, and Python around them.
3. Warm starts from a nearby solution [<= 30 ms]: goals 0.3 to 1 mm from Fig. 4's, each
   refined cold (from its plan) and warm (from the Fig. 4 solution), with the multipliers
   (the default) and primal only (``warm_dual=False``).
4. The same refinement with sqpmethod (qpOASES).
5. ``problems/one_roll50.toml`` (issue 11: solved on >= 95 %): wastar-smooth plans refined
   with the plan's sequence simplified (the default) and kept as it is (``simplify=False``),
   seeded at the plan's own switch points (``timed_guess=False``), and by IPOPT alone
   (the default solver is sqpmethod with IPOPT where it fails, ``sqpmethod+ipopt``).
6. Issue 11's targets (built <= 20 ms, warm <= 5 ms) and IPOPT's floor on the Fig. 4 NLP:
   the refiner as it is (``sqpmethod+ipopt`` since session 7), IPOPT alone and IPOPT's
   previous settings (``timed_guess=False``, ``mu_init`` 1e-2) in the same process; a warm start of the same
   plan object (checked once) and of a new one (checked again); the solver's fixed cost per
   call (``max_iter`` 0) and its cost per iteration, so that the floor is fixed + iterations
   x per iteration + the Python around it.

Every time is ``time.perf_counter`` wall time in this process, the median of ``--repeats``,
and also a ratio to a baseline measured in the same run: one warm A* (wastar-smooth) solve
of Fig. 4 on its cached lattice.
"""

from __future__ import annotations

import argparse
import os
import statistics
import sys
import time
from collections.abc import Callable
from dataclasses import replace
from pathlib import Path
from typing import Any, TypeVar

import numpy as np

REPO = Path(__file__).resolve().parent.parent
if str(REPO) not in sys.path:  # run as a script from anywhere, without installing
    sys.path.insert(0, str(REPO))

from vfopt.model import FingerState  # noqa: E402
from vfopt.optimize.refine import CasadiRefiner, RefineResult, available, default_solver  # noqa: E402
from vfopt.planning.registry import REGISTRY  # noqa: E402
from vfopt.problem import Problem  # noqa: E402

FIG4 = Problem(FingerState(0.070, 0.075, 3), FingerState(0.120, 0.120, 0), name="fig4")
TARGETS = {"build": 1.0, "built": 0.100, "warm": 0.030}
T = TypeVar("T")


def median_time(fn: Callable[[], T], repeats: int) -> tuple[float, T]:
    times = []
    result: Any = None
    for _ in range(repeats):
        started = time.perf_counter()
        result = fn()
        times.append(time.perf_counter() - started)
    return statistics.median(times), result


def ms(x: float) -> str:
    return f"{x * 1000:8.1f} ms"


def verdict(value: float, target: float) -> str:
    return f"target <= {target * 1000:.0f} ms: {'met' if value <= target else 'MISSED'}"


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeats", type=int, default=9)
    parser.add_argument("--nearby", type=int, default=6, help="nearby goals in section 3")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--one-roll", type=int, default=50, help="problems of one_roll50.toml in section 5 (0 skips)")
    args = parser.parse_args(argv)
    why_not = available()
    if why_not is not None:
        print(f"skipped: {why_not}")
        return 0
    load = os.getloadavg()[0] if hasattr(os, "getloadavg") else float("nan")
    print(f"refinement benchmark: {args.repeats} repeats, load average {load:.2f}, python {sys.version.split()[0]}")

    planner = REGISTRY.create("wastar-smooth")
    plan = planner.solve(FIG4)
    base_s, _ = median_time(lambda: planner.solve(FIG4), args.repeats)
    print(f"\nbaseline: warm A* (wastar-smooth) solve of Fig. 4 {ms(base_s)}")

    def x_base(t: float) -> str:
        return f"{t / base_s:7.1f} x A*"

    # 1. Build ---------------------------------------------------------------------------
    builds = []
    for _ in range(max(3, args.repeats // 3)):
        refiner = CasadiRefiner()
        built, _ = refiner.nlp_for(_kinds(refiner, plan))
        builds.append(built.build_time_s)
    build = statistics.median(builds)
    print("\n1. build the NLP of the Fig. 4 sequence (slide_right, rotate_ccw, slide_right, slide_left)")
    print(f"   {ms(build)}  {x_base(build)}  ({built.n_x} variables, {built.n_g} constraints)  "
          f"{verdict(build, TARGETS['build'])}")

    # 2. Refine with the NLP built -------------------------------------------------------
    refiner = CasadiRefiner()
    first = refiner.refine(FIG4, plan)
    total, result = median_time(lambda: refiner.refine(FIG4, plan), args.repeats)
    s = result.stats
    print("\n2. refine the Fig. 4 plan, NLP built (cold start from the plan)")
    print(f"   total {ms(total)}  {x_base(total)}  {verdict(total, TARGETS['built'])}")
    print(f"   status {result.status.value}, {s.iterations} iterations; duration {result.metrics.duration_s:.3f} s "
          f"(plan {result.baseline.duration_s:.3f} s), path {result.metrics.path_length_m * 100:.2f} cm "
          f"(plan {result.baseline.path_length_m * 100:.2f} cm)")
    _split(result)

    # 3. Warm starts ---------------------------------------------------------------------
    rng = np.random.default_rng(args.seed)
    rows, other = [], []
    refiner_primal = CasadiRefiner(warm_dual=False)
    primal_first = refiner_primal.refine(FIG4, plan)
    dual = refiner  # the default: warm starts pass the multipliers too
    dual_first = first
    sequence = result.sequence
    tries = 0
    while len(rows) < args.nearby and tries < 20 * args.nearby:
        tries += 1
        offset = rng.uniform(0.0003, 0.001) * rng.choice([-1.0, 1.0], size=2)
        problem = replace(FIG4, goal=FingerState(0.12 + offset[0], 0.12 + offset[1], 0))
        nearby_plan = planner.solve(problem)
        cold_t, cold = median_time(lambda p=problem, q=nearby_plan: refiner.refine(p, q), args.repeats)
        if cold.sequence != sequence:  # a warm start needs the same NLP: report these apart
            other.append((offset * 1000, cold_t, cold))
            continue
        warm_t, warm = median_time(
            lambda p=problem, q=nearby_plan: refiner_primal.refine(p, q, warm_start=primal_first), args.repeats
        )
        dual_t, dual_r = median_time(lambda p=problem, q=nearby_plan: dual.refine(p, q, warm_start=dual_first),
                                     args.repeats)
        rows.append((offset * 1000, cold_t, cold, warm_t, warm, dual_t, dual_r))
    print("\n3. warm start from the Fig. 4 solution, goals nearby whose plan has Fig. 4's sequence (offset in mm)")
    print("   offset (mm)       cold ms  iters   primal ms  iters   primal+dual ms  iters  |objective warm - cold|")
    for offset, cold_t, cold, warm_t, warm, dual_t, dual_r in rows:
        print(f"   ({offset[0]:+.2f}, {offset[1]:+.2f})  {cold_t * 1000:8.1f} {cold.stats.iterations:6d}  "
              f"{warm_t * 1000:10.1f} {warm.stats.iterations:6d}  {dual_t * 1000:14.1f} {dual_r.stats.iterations:6d}"
              f"  {abs(dual_r.objective - cold.objective):.1e}  {_ok(cold, warm, dual_r)}")
    if rows:
        cold_median = statistics.median(r[1] for r in rows)
        warm_median = statistics.median(r[3] for r in rows)
        dual_median = statistics.median(r[5] for r in rows)
        print(f"   median cold {ms(cold_median)}  {x_base(cold_median)}")
        print(f"   median warm, primal and multipliers (the default) {ms(dual_median)}  {x_base(dual_median)}  "
              f"{verdict(dual_median, TARGETS['warm'])}")
        print(f"   median warm, primal only (warm_dual=False)         {ms(warm_median)}  {x_base(warm_median)}")
        _split(rows[0][6], indent="   split of the first (default) warm solve: ")
    for offset, cold_t, cold in other:
        print(f"   ({offset[0]:+.2f}, {offset[1]:+.2f}): the plan's sequence differs "
              f"({', '.join(k.value for k in cold.sequence)}): cold only, {cold_t * 1000:.1f} ms, "
              f"{cold.stats.iterations} iterations, {cold.status.value}")

    # 4. sqpmethod -----------------------------------------------------------------------
    if available("sqpmethod") is None:
        sqp = CasadiRefiner("sqpmethod")
        sqp.refine(FIG4, plan)
        sqp_t, sqp_r = median_time(lambda: sqp.refine(FIG4, plan), args.repeats)
        print("\n4. sqpmethod (qpOASES), NLP built")
        print(f"   total {ms(sqp_t)}  {x_base(sqp_t)}; status {sqp_r.status.value}, {sqp_r.stats.iterations} "
              f"iterations, objective {sqp_r.objective:.6f} (ipopt {result.objective:.6f})")
        _split(sqp_r)
    if args.one_roll > 0:
        _one_roll(args.one_roll, base_s)
    _floor(plan, args.repeats)
    return 0


def _floor(plan: Any, repeats: int) -> None:
    """Section 6: issue 11's two targets, the previous settings alongside, and IPOPT's floor."""
    near = replace(FIG4, goal=FingerState(0.12075, 0.11925, 0))
    near_plan = REGISTRY.create("wastar-smooth").solve(near)
    print("\n6. issue 11: refine Fig. 4 with the NLP built (target <= 20 ms) and warm (<= 5 ms), medians")
    print("   refiner                                  built ms  iters   warm ms  iters   warm, new plan object ms")
    previous = CasadiRefiner("ipopt", timed_guess=False, solver_options={"mu_init": 1e-2})
    rows: list[tuple[str, CasadiRefiner]] = [
        (f"{default_solver().value} (the default)", CasadiRefiner()),
        ("ipopt (the default before session 7)", CasadiRefiner("ipopt")),
        ("ipopt, timed_guess off, mu_init 1e-2", previous),
    ]
    for label, refiner in rows:
        first = refiner.refine(FIG4, plan)
        refiner.refine(near, near_plan, warm_start=first)  # builds the warm solver
        built_t, built = median_time(lambda r=refiner: r.refine(FIG4, plan), repeats)
        warm_t, warm = median_time(lambda r=refiner, f=first: r.refine(near, near_plan, warm_start=f), repeats)
        fresh_t, _ = median_time(lambda r=refiner, f=first: r.refine(near, replace(near_plan), warm_start=f), repeats)
        print(f"   {label:40s} {built_t * 1000:8.1f} {built.stats.iterations:6d}  {warm_t * 1000:8.1f}"
              f" {warm.stats.iterations:6d}   {fresh_t * 1000:8.1f}   objective {built.objective:.9f}, "
              f"warm {warm.objective:.9f}")
    default = CasadiRefiner()
    first_default = default.refine(FIG4, plan)
    _split(default.refine(FIG4, plan), indent="   split of a built refine (the default): ")
    default.refine(near, near_plan, warm_start=first_default)
    warm_default = default.refine(near, near_plan, warm_start=first_default)
    _split(warm_default, indent="   split of a warm refine (the default): ")
    refiner = CasadiRefiner("ipopt")  # IPOPT's floor: its own statistics and options
    result = refiner.refine(FIG4, plan)
    _split(refiner.refine(FIG4, plan), indent="   split of a built refine (ipopt): ")
    refiner.refine(near, near_plan, warm_start=result)  # builds the warm solver
    warm_r = refiner.refine(near, near_plan, warm_start=result)
    _split(warm_r, indent="   split of a warm refine (ipopt): ")
    built_nlp, _ = refiner.nlp_for(result.sequence)
    if built_nlp._warm_options is None or result.solution is None:
        return
    # The solver's fixed cost per call: IPOPT with max_iter 0 (initialisation, the first
    # evaluations, the least-squares multipliers of a cold start), cold from the guess and
    # warm from the solution.
    args = _last_args(refiner, FIG4, plan)
    fixed = {}
    for name, options, start in (
        ("cold", built_nlp._options, {"x0": args.pop("x0")}),
        ("warm", built_nlp._warm_options,
         {"x0": result.solution.x, "lam_x0": result.solution.lam_x, "lam_g0": result.solution.lam_g}),
    ):
        no_iteration = built_nlp._make_solver({**options, "ipopt": {**options["ipopt"], "max_iter": 0}})
        fixed[name], _ = median_time(lambda s=no_iteration.function, a={**args, **start}: s(**a), repeats)
    cold = _stats_of(built_nlp._solver, refiner, FIG4, plan, repeats)
    n = max(cold["iterations"], 1)
    per_iteration = (cold["solver"] - fixed["cold"]) / n
    print(f"   IPOPT on this NLP ({built_nlp.n_x} variables, {built_nlp.n_g} constraints): a call that does no "
          f"iteration {fixed['cold'] * 1000:.2f} ms cold, {fixed['warm'] * 1000:.2f} ms warm; per iteration "
          f"{per_iteration * 1000:.2f} ms, of which CasADi's function evaluations {cold['functions'] / n * 1000:.2f}"
          f" ms (the exact Hessian {cold['hessian'] / n * 1000:.2f} ms)")
    load = os.getloadavg()[0] if hasattr(os, "getloadavg") else float("nan")
    print(f"   floor of the solver alone: built {fixed['cold'] * 1000:.1f} + {cold['iterations']:.0f} x "
          f"{per_iteration * 1000:.2f} = {(fixed['cold'] + cold['iterations'] * per_iteration) * 1000:.1f} ms, "
          f"warm {fixed['warm'] * 1000:.1f} + {warm_r.stats.iterations} x {per_iteration * 1000:.2f} = "
          f"{(fixed['warm'] + warm_r.stats.iterations * per_iteration) * 1000:.1f} ms; load average {load:.2f}")


def _last_args(refiner: CasadiRefiner, problem: Problem, plan: Any) -> dict[str, Any]:
    """The solver's arguments of a cold refine of ``plan`` (guess, parameters and bounds as the refiner makes them)."""
    built_nlp, _ = refiner.nlp_for(refiner.refine(problem, plan).sequence)
    captured: dict[str, Any] = {}
    real = built_nlp.solve

    def spy(data: Any, x0: Any, warm: Any = None, p: Any = None) -> Any:
        captured["data"], captured["x0"] = data, x0
        return real(data, x0, warm, p)

    built_nlp.solve = spy  # type: ignore[method-assign]
    try:
        refiner.refine(problem, plan)
    finally:
        del built_nlp.solve
    data = captured["data"]
    lbx, ubx, lbg, ubg = built_nlp.bounds(data)
    x0 = np.clip(captured["x0"], lbx, ubx)
    return {"x0": x0, "p": built_nlp.parameters(data), "lbx": lbx, "ubx": ubx, "lbg": lbg, "ubg": ubg}


def _stats_of(solver: Any, refiner: CasadiRefiner, problem: Problem, plan: Any, repeats: int) -> dict[str, float]:
    """Medians of the cold solver's own time, function time, Hessian time and iterations over refines."""
    rows = []
    for _ in range(repeats):
        refiner.refine(problem, plan)
        st = solver.stats()
        rows.append((float(st["t_wall_total"]),
                     sum(float(v) for k, v in st.items() if k.startswith("t_wall_nlp_")),
                     float(st.get("t_wall_nlp_hess_l", 0.0)), int(st["iter_count"])))
    return {
        "solver": statistics.median(r[0] for r in rows),
        "functions": statistics.median(r[1] for r in rows),
        "hessian": statistics.median(r[2] for r in rows),
        "iterations": statistics.median(r[3] for r in rows),
    }


def _one_roll(count: int, base_s: float) -> None:
    from vfopt.problem import load_problems

    problems = load_problems(REPO / "problems" / "one_roll50.toml")[:count]
    planner = REGISTRY.create("wastar-smooth")
    plans = [planner.solve(p) for p in problems]
    print(f"\n5. problems/one_roll50.toml, first {len(problems)}: wastar-smooth plans refined (objective time)")
    print("   refiner                 solved  median iters  max iters  median ms  x A*")
    refiners = [
        (f"default ({default_solver().value})", CasadiRefiner()),
        ("plan's sequence", CasadiRefiner(simplify=False)),
        ("plan's switch points", CasadiRefiner(timed_guess=False)),
        ("ipopt", CasadiRefiner("ipopt")),
    ]
    for label, refiner in refiners:
        times, results = [], []
        for p, plan in zip(problems, plans):
            started = time.perf_counter()
            results.append(refiner.refine(p, plan))
            times.append(time.perf_counter() - started)
        iterations = [r.stats.iterations for r in results]
        median = statistics.median(times)
        solved = sum(r.success for r in results)
        print(f"   {label:22s}  {solved:3d}/{len(results)}  {statistics.median(iterations):12.0f}"
              f"  {max(iterations):9d}  {median * 1000:9.1f}  {median / base_s:5.1f}")
        for p, r in zip(problems, results):
            if not r.success:
                print(f"     {p.name}: {r.message[:160]}")


def _kinds(refiner: CasadiRefiner, plan: Any) -> Any:
    from vfopt.optimize.segments import kinds_of, segments_from_plan

    return kinds_of(segments_from_plan(FIG4, plan))


def _ok(*results: RefineResult) -> str:
    failed = [r.message for r in results if not r.success]
    return "FAILED: " + "; ".join(failed) if failed else "ok"


def _split(result: RefineResult, indent: str = "   ") -> None:
    s = result.stats
    total = s.total_time_s
    solver_own = s.solver_time_s - s.function_time_s
    casadi_call = s.solve_time_s - s.solver_time_s
    python = total - s.solve_time_s - s.build_time_s
    parts = [
        ("solver (IPOPT/SQP iterations, linear algebra)", solver_own),
        ("CasADi function evaluations", s.function_time_s),
        ("CasADi call overhead", casadi_call),
        ("Python (guess, checks, trajectory)", python),
    ]
    print(f"{indent}of {total * 1000:.1f} ms: " + ", ".join(
        f"{name} {value * 1000:.1f} ms ({100 * value / total:.0f}%)" for name, value in parts))


if __name__ == "__main__":
    raise SystemExit(main())
