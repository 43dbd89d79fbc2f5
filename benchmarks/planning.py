"""Planning benchmark: measures, never asserts. See benchmarks/README.md for what each number means.

Run from the repository root::

    .venv/bin/python benchmarks/planning.py [--repeats 7] [--random 20] [--seed 0]

Sections:

1. Fig. 4 (7.0, 7.5, -90) -> (12, 12, 0): every A* variant x heuristic, cold and warm.
2. A seeded random set of feasible, reachable start/goal pairs: the same table, averaged,
   with each cost against A*'s and the weighted-A* bound checked on every problem.
3. Lattice build of the whole reference workspace, and where its time goes.
4. The closed-form chain against a per-node numerical root finder (scipy fsolve from 31
   initial guesses, as the original code did).
5. End-to-end CLI: ``vfopt plan problems/fig4.toml`` in a subprocess.
6. The public call ``vfopt.plan(problem, ...)`` repeated on Fig. 4: rebuilding the lattice
   every call (as before the process-wide lattice store), reading it from disk, or
   sharing it in the process.

Every time is ``time.perf_counter`` wall time in this process (or of a subprocess), and
every time is also given as a ratio to a baseline measured in the same run.
"""

from __future__ import annotations

import argparse
import contextlib
import gc
import math
import os
import platform
import resource
import shutil
import statistics
import subprocess
import sys
import tempfile
import time
from collections.abc import Callable, Iterator, Sequence
from dataclasses import dataclass
from functools import partial
from pathlib import Path
from typing import Any, TypeVar

import numpy as np

REPO = Path(__file__).resolve().parent.parent
if str(REPO) not in sys.path:  # run as a script from anywhere, without installing
    sys.path.insert(0, str(REPO))

from vfopt.model import FingerState, KinematicModel, kinematics  # noqa: E402
from vfopt.planning.base import Budget, Planner, PlanResult  # noqa: E402
from vfopt.planning.lattice import Lattice  # noqa: E402
from vfopt.planning.lattice_cache import SHARED  # noqa: E402
from vfopt.planning.registry import REGISTRY  # noqa: E402
from vfopt.problem import Problem  # noqa: E402

VARIANTS: tuple[tuple[str, dict[str, float]], ...] = (
    ("astar", {}),
    ("astar-smooth", {"beta": 0.7}),
    ("wastar", {"epsilon": 2.0}),
    ("wastar-smooth", {"epsilon": 2.0, "beta": 0.1}),
)
HEURISTICS = ("paper", "shift")
BASELINE = ("astar", "paper")
FIG4 = Problem(FingerState(0.070, 0.075, 3), FingerState(0.120, 0.120, 0), name="fig4")
BUDGET = Budget(time_s=60.0)
STEP_M = 0.001
T = TypeVar("T")
FSOLVE_GUESSES = 31


# ---------------------------------------------------------------------------------------
# Output helpers
# ---------------------------------------------------------------------------------------
def table(headers: Sequence[str], rows: Sequence[Sequence[object]], indent: str = "  ") -> str:
    """Plain text, columns aligned: text left, numbers right."""
    cells = [[_cell(v) for v in row] for row in rows]
    widths = [max(len(h), *(len(r[i]) for r in cells)) if cells else len(h) for i, h in enumerate(headers)]
    numeric = [all(_is_number(row[i]) for row in rows) if rows else False for i in range(len(headers))]

    def line(values: Sequence[str]) -> str:
        parts = [v.rjust(w) if num else v.ljust(w) for v, w, num in zip(values, widths, numeric, strict=True)]
        return indent + "  ".join(parts).rstrip()

    out = [line(list(headers)), indent + "  ".join("-" * w for w in widths)]
    out += [line(r) for r in cells]
    return "\n".join(out)


def _is_number(value: object) -> bool:
    return isinstance(value, int | float) and not isinstance(value, bool)


def _cell(value: object) -> str:
    if isinstance(value, bool):
        return "yes" if value else "no"
    if isinstance(value, int):
        return str(value)
    if isinstance(value, float):
        if math.isnan(value):
            return "-"
        if value != 0 and (abs(value) >= 1e5 or abs(value) < 1e-3):
            return f"{value:.2e}"
        return f"{value:.3f}" if abs(value) < 10 else f"{value:.1f}"
    return str(value)


def section(title: str) -> None:
    print()
    print(title)
    print("=" * len(title))


def timed(fn: Callable[[], T]) -> tuple[float, T]:
    t0 = time.perf_counter()
    out = fn()
    return time.perf_counter() - t0, out


def median_time(fn: Callable[[], object], repeats: int) -> float:
    return statistics.median(timed(fn)[0] for _ in range(repeats))


# ---------------------------------------------------------------------------------------
# 1-2. Planners
# ---------------------------------------------------------------------------------------
@dataclass
class Run:
    """One (variant, heuristic) on one problem."""

    cold_s: float  # first solve of this planner (includes its lattice build if not cached)
    warm_s: float  # median of the repeats that follow (lattice cached: "after model setup")
    result: PlanResult


@contextlib.contextmanager
def lattice_cache_env(name: str, value: str) -> Iterator[None]:
    """The environment variable ``name`` set to ``value``, the process's lattice store emptied
    before and after."""
    before = os.environ.get(name)
    os.environ[name] = value
    SHARED.clear()
    try:
        yield
    finally:
        SHARED.clear()
        if before is None:
            os.environ.pop(name)
        else:
            os.environ[name] = before


def lattices_from_scratch() -> contextlib.AbstractContextManager[None]:
    """The process's lattice store emptied and the disk cache off: every lattice is built."""
    return lattice_cache_env("VFOPT_DISK_CACHE", "0")


def solve_repeated(planner: Planner, problem: Problem, repeats: int) -> Run:
    gc.collect()  # so that one row's garbage (lattices of earlier planners) is not timed in the next
    with lattices_from_scratch():  # cold: this solve builds the lattice, as a new process without a cache would
        cold, result = timed(lambda: planner.solve(problem, BUDGET))
    warm = [timed(lambda: planner.solve(problem, BUDGET))[0] for _ in range(repeats)]
    return Run(cold, statistics.median(warm) if warm else cold, result)


def make_planner(name: str, params: dict[str, float], heuristic: str) -> Planner:
    options: dict[str, Any] = {"heuristic": heuristic, **params}
    return REGISTRY.create(name, **options)


def describe(name: str, params: dict[str, Any]) -> str:
    if not params:
        return name
    values = (f"{k} {v:g}" if isinstance(v, float) else f"{k} {v}" for k, v in params.items())
    return name + " (" + ", ".join(values) + ")"


def bench_fig4(repeats: int) -> None:
    section("1. Fig. 4: (7.0, 7.5, -90) -> (12, 12, 0), reference hand, 1 mm lattice")
    print(f"  cold = first solve of a new planner (builds its lattice); warm = median of {repeats} more")
    print("  cost in the planner's cm units (slide 0.1, roll 2 l + gamma_rotate = 95); ratios vs astar/paper")
    # Warm-up: the process's first solve also pays one-off costs (lazy imports, first numpy
    # calls); without it the first row's cold time would not be comparable with the others.
    make_planner("astar", {}, "paper").solve(FIG4, BUDGET)
    runs: dict[tuple[str, str], Run] = {}
    for name, params in VARIANTS:
        for heuristic in HEURISTICS:
            runs[name, heuristic] = solve_repeated(make_planner(name, params, heuristic), FIG4, repeats)
    base = runs[BASELINE]
    rows = []
    for (name, heuristic), run in runs.items():
        r = run.result
        rows.append(
            [
                describe(name, dict(VARIANTS)[name]),
                heuristic,
                r.status.value,
                run.cold_s * 1e3,
                run.cold_s / base.cold_s,
                run.warm_s * 1e3,
                run.warm_s / base.warm_s,
                r.stats.expansions,
                r.cost * 100,
                r.metrics.switches,
                r.metrics.rotations,
                r.metrics.path_length_m * 100,
            ]
        )
    print(
        table(
            [
                "variant",
                "h",
                "status",
                "cold ms",
                "x base",
                "warm ms",
                "x base",
                "expanded",
                "cost",
                "switches",
                "rolls",
                "path cm",
            ],
            rows,
        )
    )
    print()
    for (name, heuristic), run in runs.items():
        rolls = [
            (w.action.value, _cm_pair(previous.configuration.state), _cm_pair(w.configuration.state))
            for previous, w in zip(run.result.waypoints, run.result.waypoints[1:], strict=False)
            if w.action is not None and w.action.is_rotation
        ]
        text = "; ".join(f"{a} {s} -> {e}" for a, s, e in rolls) or "none"
        print(f"  {name:14s} {heuristic:5s} rolls: {text}")
    warm_solve_parts(runs, repeats)


def warm_solve_parts(runs: dict[tuple[str, str], Run], repeats: int) -> None:
    """What a warm solve spends outside the search loop: the per-goal heuristic table and
    the waypoints (closed-form configurations and roll paths) of the plan."""
    from vfopt.planning.heuristics import heuristic_table
    from vfopt.planning.waypoints import build_waypoints

    model = FIG4.model
    lattice = Lattice.build(model, STEP_M, FIG4.start)
    goal = lattice.nearest_key(FIG4.goal)
    assert goal is not None
    base = runs[BASELINE]
    rows: list[list[object]] = []
    for heuristic in HEURISTICS:
        t = median_time(partial(heuristic_table, lattice, goal[0], heuristic, 0.9), repeats)
        rows.append([f"heuristic_table({heuristic!r}), {lattice.size} nodes", t * 1e3, t / base.warm_s])
    result = base.result
    steps = [(w.action, w.configuration.state) for w in result.waypoints[1:] if w.action is not None]
    t = median_time(lambda: build_waypoints(model, FIG4.start, steps), repeats)
    rows.append([f"build_waypoints, astar/paper plan ({len(steps)} actions)", t * 1e3, t / base.warm_s])
    build_waypoints(model, FIG4.start, steps, lattice)  # fills the tables, as a planner's first plan does
    t = median_time(lambda: build_waypoints(model, FIG4.start, steps, lattice), repeats)
    rows.append(["  the same, read from the lattice's chain tables (what planners do)", t * 1e3, t / base.warm_s])
    print()
    print("  parts of a warm solve (outside the search loop); ratio vs the astar/paper warm solve")
    print(table(["part", "ms", "x astar warm"], rows))


def _cm_pair(state: FingerState) -> str:
    return f"({state.d_left_m * 100:.1f}, {state.d_right_m * 100:.1f}, {state.alpha_deg:g})"


def random_pairs(model: KinematicModel, count: int, seed: int) -> tuple[list[tuple[FingerState, FingerState]], str]:
    """Half position-only (same alpha), half with a different alpha; seeded."""
    rng = np.random.default_rng(seed)
    same, different = count // 2, count - count // 2
    try:
        from vfopt.problem_sets import random_feasible_pairs
    except ImportError:
        pairs = _inline_pairs(model, same, rng, True) + _inline_pairs(model, different, rng, False)
        return pairs, "inline generator (vfopt.problem_sets not found)"
    pairs = []
    if same:
        pairs += random_feasible_pairs(model, same, rng, "same")
    if different:
        pairs += random_feasible_pairs(model, different, rng, "different")
    return pairs, "vfopt.problem_sets.random_feasible_pairs"


def _inline_pairs(
    model: KinematicModel, count: int, rng: np.random.Generator, same: bool
) -> list[tuple[FingerState, FingerState]]:
    """Lattice nodes on the 1 mm grid, feasible in a sliding mode, goal reachable."""
    hand = model.hand
    lattice = Lattice.build(model, STEP_M, FingerState(hand.travel_min_m, hand.travel_min_m, 0))
    pairs: list[tuple[FingerState, FingerState]] = []
    for _ in range(200 * max(count, 1)):
        if len(pairs) == count:
            break
        start_key = int(rng.integers(lattice.size))
        if not lattice.node_feasible(start_key):
            continue
        k0 = lattice.unpack(start_key)[2]
        reach = np.flatnonzero(lattice.reachable(start_key))
        goals = [
            int(g)
            for g in reach
            if int(g) != start_key and lattice.node_feasible(int(g)) and (lattice.unpack(int(g))[2] == k0) == same
        ]
        if goals:
            pairs.append((lattice.state(start_key), lattice.state(goals[int(rng.integers(len(goals)))])))
    return pairs


def bench_random(count: int, seed: int, repeats: int) -> None:
    section(f"2. Random set: {count} feasible, reachable start/goal pairs (seed {seed})")
    model = KinematicModel()
    t_gen, (pairs, how) = timed(lambda: random_pairs(model, count, seed))
    n_same = sum(1 for s, g in pairs if s.quarter_turns == g.quarter_turns)
    print(f"  drawn by {how} in {t_gen * 1e3:.0f} ms: {n_same} with the same alpha, {len(pairs) - n_same} different")
    problems = [Problem(s, g, name=f"random-{i + 1}") for i, (s, g) in enumerate(pairs)]
    if not problems:
        print("  no pairs drawn; skipped")
        return
    print(f"  one planner per row solves all problems; warm = median of {repeats} solves per problem,")
    print("  cold = the row's very first solve (its lattice build); cost ratio = cost / astar-paper cost")
    runs: dict[tuple[str, str], list[Run]] = {}
    for name, params in VARIANTS:
        for heuristic in HEURISTICS:
            planner = make_planner(name, params, heuristic)
            runs[name, heuristic] = [solve_repeated(planner, p, repeats) for p in problems]
    base = runs[BASELINE]
    optimum = np.array([r.result.cost for r in base])
    base_warm = float(np.mean([r.warm_s for r in base]))
    rows = []
    for (name, heuristic), rs in runs.items():
        ok = [r.result.success for r in rs]
        warm = np.array([r.warm_s for r in rs]) * 1e3
        cost = np.array([r.result.cost for r in rs])
        ratio = cost / optimum
        rows.append(
            [
                describe(name, dict(VARIANTS)[name]),
                heuristic,
                f"{sum(ok)}/{len(rs)}",
                rs[0].cold_s * 1e3,
                float(warm.mean()),
                float(np.median(warm)),
                float(warm.mean()) / (base_warm * 1e3),
                float(np.mean([r.result.stats.expansions for r in rs])),
                float(np.median([r.result.stats.expansions for r in rs])),
                float(np.nanmean(ratio)),
                float(np.nanmax(ratio)),
                float(np.mean([r.result.metrics.switches for r in rs])),
                float(np.median([r.result.metrics.switches for r in rs])),
                float(np.nanmean([r.result.metrics.path_length_m * 100 for r in rs])),
            ]
        )
    print(
        table(
            [
                "variant",
                "h",
                "solved",
                "cold ms",
                "warm mean",
                "median",
                "x base",
                "exp mean",
                "median",
                "cost/A*",
                "max",
                "sw mean",
                "median",
                "path cm",
            ],
            rows,
        )
    )

    print()
    print("  bound check on every problem: optimum <= cost <= bound x optimum")
    print("  (optimum = astar/paper cost; bound = the result's suboptimality_bound)")
    check_rows = []
    for (name, heuristic), rs in runs.items():
        bounds = [r.result.suboptimality_bound or math.inf for r in rs]
        cost = np.array([r.result.cost for r in rs])
        below = [i + 1 for i, (c, o) in enumerate(zip(cost, optimum, strict=True)) if c < o - 1e-9]
        above = [i + 1 for i, (c, o, b) in enumerate(zip(cost, optimum, bounds, strict=True)) if c > b * o + 1e-9]
        optimal = sum(1 for c, o in zip(cost, optimum, strict=True) if abs(c - o) <= 1e-9)
        check_rows.append(
            [
                name,
                heuristic,
                max(bounds),
                not below and not above,
                optimal,
                ", ".join(map(str, below)) or "-",
                ", ".join(map(str, above)) or "-",
            ]
        )
    print(
        table(
            ["variant", "h", "bound", "held on all", "= optimum", "cheaper than A* (#)", "over bound (#)"], check_rows
        )
    )

    print()
    print("  smooth vs plain: mean friction switches over the set (and problems where smooth has more)")
    smooth_rows = []
    for plain, smooth in (("astar", "astar-smooth"), ("wastar", "wastar-smooth")):
        for heuristic in HEURISTICS:
            a = [r.result.metrics.switches for r in runs[plain, heuristic]]
            b = [r.result.metrics.switches for r in runs[smooth, heuristic]]
            worse = sum(1 for x, y in zip(a, b, strict=True) if y > x)
            smooth_rows.append(
                [
                    f"{smooth} vs {plain}",
                    heuristic,
                    float(np.mean(a)),
                    float(np.mean(b)),
                    float(np.mean(b)) / float(np.mean(a)) if np.mean(a) else math.nan,
                    worse,
                ]
            )
    print(table(["pair", "h", "plain sw", "smooth sw", "smooth/plain", "smooth more (#)"], smooth_rows))

    print()
    print("  per problem (astar/paper optimum; expansions and switches per variant, paper heuristic):")
    per_rows = []
    for i, p in enumerate(problems):
        row: list[object] = [i + 1, _cm_pair(p.start), _cm_pair(p.goal), optimum[i] * 100]
        for name, _ in VARIANTS:
            r = runs[name, "paper"][i].result
            row += [r.stats.expansions, r.metrics.switches]
        per_rows.append(row)
    headers = ["#", "start", "goal", "A* cost"]
    for name, _ in VARIANTS:
        short = {"astar": "A*", "astar-smooth": "A*b", "wastar": "wA*", "wastar-smooth": "wA*b"}[name]
        headers += [f"{short} exp", "sw"]
    print(table(headers, per_rows))


# ---------------------------------------------------------------------------------------
# 3. Lattice
# ---------------------------------------------------------------------------------------
def bench_lattice(repeats: int) -> None:
    section("3. Lattice feasibility of the whole reference workspace (1 mm, 66 x 66 x 4 labels)")
    model = KinematicModel()
    anchor = FIG4.start
    total = median_time(lambda: Lattice.build(model, STEP_M, anchor), repeats)
    lattice = Lattice.build(model, STEP_M, anchor)
    shares = _build_shares(model, anchor, repeats)
    start_key = lattice.nearest_key(anchor)
    assert start_key is not None
    t_reach = median_time(lambda: lattice.reachable(start_key[0]), repeats)
    nodes = lattice.size
    feasible = sum(lattice.node_feasible(k) for k in range(nodes))
    print(
        f"  {lattice.n_left} x {lattice.n_right} x 4 = {nodes} nodes, {feasible} feasible in a sliding mode; "
        f"median of {repeats}"
    )
    print("  the split is each part's share of Lattice.build under cProfile, times the unprofiled median;")
    print("  it follows whatever build calls (for a square, each check runs for one parity of k only)")
    notes = {
        "slide chains": "kinematics.chain + feasible over the grid, both modes",
        "roll checks": "roll_feasible, both directions (31 phi samples + contact)",
        "successor tables": "numpy tables -> Python lists for the search loop",
        "rest": "everything else in build",
    }
    rows: list[list[object]] = [["Lattice.build, total", total * 1e3, 1.0, "once per (model, grid); cached"]]
    for part, share in shares.items():
        rows.append([f"  {part}", share * total * 1e3, share, notes.get(part, "")])
    rows.append(["reachable() from fig4 start", t_reach * 1e3, t_reach / total, "breadth-first search over the table"])
    print(table(["what", "ms", "x build", "note"], rows))


def _build_shares(model: KinematicModel, anchor: FingerState, repeats: int) -> dict[str, float]:
    """Share of Lattice.build's time in slide chains, roll checks and successor tables."""
    import cProfile
    import pstats

    profile = cProfile.Profile()
    for _ in range(repeats):
        profile.runcall(Lattice.build, model, STEP_M, anchor)
    stats = pstats.Stats(profile).stats  # type: ignore[attr-defined]

    def cumulative(file_end: str, name: str, exclude_callers_in: str | None = None) -> float:
        out = 0.0
        for (file, _, func), (_, _, _, ct, callers) in stats.items():
            if not (file.endswith(file_end) and func == name):
                continue
            if exclude_callers_in is None:
                out += ct
            else:
                out += sum(c[3] for caller, c in callers.items() if not caller[0].endswith(exclude_callers_in))
        return out

    total = cumulative("lattice.py", "build")
    if total <= 0.0:
        return {}
    parts = {
        "slide chains": cumulative("kinematics.py", "chain", "roll.py")
        + cumulative("kinematics.py", "feasible", "roll.py"),
        "roll checks": cumulative("roll.py", "roll_feasible"),
        "successor tables": cumulative("lattice.py", "_successor_tables"),
    }
    shares = {k: v / total for k, v in parts.items() if v > 0.0}
    shares["rest"] = max(0.0, 1.0 - sum(shares.values()))
    return shares


# ---------------------------------------------------------------------------------------
# 4. Closed form vs root finder
# ---------------------------------------------------------------------------------------
def bench_root_finder(count: int, seed: int) -> None:
    section(f"4. Closed form vs per-node root finder: slide-on-right closure at {count} lattice states")
    try:
        from scipy.optimize import fsolve
    except ImportError:
        print("  scipy is not installed (pip install scipy, or 'vfopt[dev]'); skipped")
        return
    model = KinematicModel()
    hand, obj = model.hand, model.obj
    w_p, f_w = hand.palm_width_m, hand.finger_width_m
    w = obj.width_m
    rng = np.random.default_rng(seed)
    n = round((hand.travel_max_m - hand.travel_min_m) / STEP_M) + 1
    d_left = hand.travel_min_m + STEP_M * rng.integers(n, size=count)
    d_right = hand.travel_min_m + STEP_M * rng.integers(n, size=count)

    # R(theta_L) q = P + R(theta_R) (s, f_w), q = (d_L, -(f_w + w)), s = d_R: the top-corner case.
    def residual(theta: np.ndarray, dl: float, dr: float) -> list[float]:
        tl, tr = theta
        qa, qb = dl, -(f_w + w)
        cl, sl, cr, sr = math.cos(tl), math.sin(tl), math.cos(tr), math.sin(tr)
        return [cl * qa - sl * qb - (w_p + cr * dr - sr * f_w), sl * qa + cl * qb - (sr * dr + cr * f_w)]

    guesses_left = np.linspace(hand.left_range.min_rad, hand.left_range.max_rad, FSOLVE_GUESSES)
    guesses_right = np.clip(guesses_left, hand.right_range.min_rad, hand.right_range.max_rad)

    def fsolve_one(dl: float, dr: float) -> tuple[float, float] | None:
        for g in zip(guesses_left, guesses_right, strict=True):
            sol, _, ier, _ = fsolve(residual, np.array(g), args=(dl, dr), full_output=True, xtol=1e-12)
            if ier != 1 or max(abs(v) for v in residual(sol, dl, dr)) > 1e-9:
                continue
            tl = math.remainder(float(sol[0]), 2 * math.pi)
            tr = math.remainder(float(sol[1]), 2 * math.pi)
            if bool(kinematics.within_limits(hand, tl, tr)):
                return tl, tr
        return None

    def fsolve_all() -> list[tuple[float, float] | None]:
        return [fsolve_one(float(a), float(b)) for a, b in zip(d_left, d_right, strict=True)]

    def closed_scalar() -> list[tuple[float, float, bool, bool]]:
        out = []
        for a, b in zip(d_left.tolist(), d_right.tolist(), strict=True):
            sol = kinematics.slide_right_chain(hand, obj, a, b, 0)
            ok = bool(kinematics.feasible(hand, sol, a, b))
            out.append((float(sol.theta_left), float(sol.theta_right), ok, bool(sol.palm_corner)))
        return out

    def closed_vector() -> tuple[kinematics.ChainArrays, np.ndarray]:
        sol = kinematics.slide_right_chain(hand, obj, d_left, d_right, 0)
        return sol, kinematics.feasible(hand, sol, d_left, d_right)

    t_fsolve, found = timed(fsolve_all)
    t_scalar = min(timed(closed_scalar)[0] for _ in range(3))
    t_vector = min(timed(closed_vector)[0] for _ in range(20))
    scalar = closed_scalar()
    sol, ok = closed_vector()
    assert isinstance(found, list)

    top = ~np.asarray(sol.palm_corner)
    both = [i for i in range(count) if found[i] is not None and ok[i] and top[i]]
    solved = {i: f for i, f in enumerate(found) if f is not None}
    err = max(
        (
            max(abs(solved[i][0] - float(sol.theta_left[i])), abs(solved[i][1] - float(sol.theta_right[i])))
            for i in both
        ),
        default=math.nan,
    )
    scalar_err = max(
        (
            max(abs(scalar[i][0] - float(sol.theta_left[i])), abs(scalar[i][1] - float(sol.theta_right[i])))
            for i in range(count)
            if ok[i]
        ),
        default=math.nan,
    )
    only_fsolve_idx = [i for i in range(count) if found[i] is not None and not (ok[i] and top[i])]
    only_fsolve = len(only_fsolve_idx)
    palm = [i for i in only_fsolve_idx if ok[i]]
    depth = _top_corner_penetration(model, d_left[only_fsolve_idx], [solved[i] for i in only_fsolve_idx])
    only_closed = sum(1 for i in range(count) if found[i] is None and ok[i] and top[i])
    print(
        f"  {count} random (d_L, d_R) on the 1 mm grid, alpha 0; fsolve from {FSOLVE_GUESSES} guesses "
        "(theta_L on a grid over its range, theta_R alike), first converged in-limit solution"
    )
    rows = [
        ["fsolve, per state", t_fsolve / count * 1e6, t_fsolve / t_scalar, t_fsolve / t_vector],
        ["slide_right_chain, scalar per state", t_scalar / count * 1e6, 1.0, t_scalar / t_vector],
        ["slide_right_chain, vectorised", t_vector / count * 1e6, t_vector / t_scalar, 1.0],
    ]
    print(table(["method", "us / state", "x scalar", "x vectorised"], rows))
    print()
    print(
        f"  feasible in slide-on-right (closed form): {int(ok.sum())}, of which the top corner touches: "
        f"{int((ok & top).sum())}, the palm-side corner: {int((ok & ~top).sum())}"
    )
    print(f"  fsolve found an in-limit top-corner solution: {sum(f is not None for f in found)}")
    print(f"  max |angle difference|, fsolve vs closed form, {len(both)} states both solve (top corner): {err:.2e} rad")
    print(
        f"  fsolve solved where the closed form does not use the top corner: {only_fsolve} "
        f"({len(palm)} where the palm-side corner touches, {only_fsolve - len(palm)} where the closed form's "
        "contact is out of limits)"
    )
    if only_fsolve:
        worst = max(depth)
        print(
            f"    there the top-corner object penetrates a pad by up to {worst * 1e3:.2f} mm "
            f"(median {statistics.median(depth) * 1e3:.2f} mm): the original's assumed-top-corner bug"
        )
    print(f"  closed form feasible (top corner) but fsolve found nothing: {only_closed}")
    print(f"  scalar vs vectorised closed form, max |difference|: {scalar_err:.2e} rad")


def _top_corner_penetration(
    model: KinematicModel, d_left: np.ndarray, angles: list[tuple[float, float]]
) -> list[float]:
    """Deepest pad penetration (m, >= 0) of the object placed by a top-corner solution,
    checked independently of the closure with :func:`vfopt.model.contact.pad_gaps`."""
    from vfopt.model.contact import pad_gaps

    hand, obj = model.hand, model.obj
    out = []
    for (tl, tr), dl in zip(angles, d_left, strict=True):
        a, b = float(dl) - obj.height_m / 2.0, -(hand.finger_width_m + obj.width_m / 2.0)
        x, y = math.cos(tl) * a - math.sin(tl) * b, math.sin(tl) * a + math.cos(tl) * b
        gaps = pad_gaps(hand, obj, tl, tr, x, y, tl - math.pi / 2.0)
        out.append(max(0.0, -float(min(gaps.left.min(), gaps.right.min()))))
    return out


# ---------------------------------------------------------------------------------------
# 5. CLI
# ---------------------------------------------------------------------------------------
def bench_cli(runs: int = 7, baseline_tree: Path | None = None) -> None:
    section("5. End-to-end CLI: vfopt plan problems/fig4.toml (process start included)")
    exe = Path(sys.executable).with_name("vfopt")
    command = str(exe) if exe.exists() else shutil.which("vfopt")
    problem = REPO / "problems" / "fig4.toml"
    if command is None:
        print("  skipped: no 'vfopt' console script next to this interpreter or on PATH")
        return
    if not problem.exists():
        print(f"  skipped: {problem} does not exist")
        return
    cpus = str(os.cpu_count() or 1)

    cpu: dict[int, float] = {}  # id of a run's result -> the child's CPU time (user + system), s

    def run(args: list[str], env: dict[str, str], cwd: Path = REPO) -> tuple[float, int, str]:
        before = resource.getrusage(resource.RUSAGE_CHILDREN)
        t0 = time.perf_counter()
        proc = subprocess.run(args, capture_output=True, text=True, cwd=cwd, check=False, env=env)
        elapsed = time.perf_counter() - t0
        after = resource.getrusage(resource.RUSAGE_CHILDREN)
        last = proc.stderr.strip().splitlines()
        out = (elapsed, proc.returncode, last[-1] if last else "")
        cpu[id(out)] = after.ru_utime + after.ru_stime - before.ru_utime - before.ru_stime
        return out

    plan = [command, "plan", str(problem.relative_to(REPO))]
    with tempfile.TemporaryDirectory() as directory, tempfile.TemporaryDirectory() as bytecode:
        drop = ("OPENBLAS_NUM_THREADS", "VFOPT_DISK_CACHE", "PYTHONDONTWRITEBYTECODE", "PYTHONPYCACHEPREFIX")
        env = {k: v for k, v in os.environ.items() if k not in drop}
        env["VFOPT_CACHE_DIR"] = directory
        # Bytecode cached (in a directory of this run's), as an installed package has it; the
        # environment may forbid writing it (PYTHONDONTWRITEBYTECODE): then a source tree's
        # modules (vfopt, never byte-compiled there) are compiled at every start, while the
        # standard library's and numpy's come from their installed caches. Its own row.
        compiled = {**env, "PYTHONDONTWRITEBYTECODE": "1"}
        env["PYTHONPYCACHEPREFIX"] = bytecode
        landed = {**env, "OPENBLAS_NUM_THREADS": cpus, "VFOPT_DISK_CACHE": "0"}
        cases = [
            ("python -c pass (interpreter start)", [sys.executable, "-c", "pass"], env),
            (f"python -c 'import numpy', OPENBLAS_NUM_THREADS={cpus}", [sys.executable, "-c", "import numpy"],
             {**env, "OPENBLAS_NUM_THREADS": cpus}),
            ("python -c 'import numpy', OPENBLAS_NUM_THREADS=1", [sys.executable, "-c", "import numpy"],
             {**env, "OPENBLAS_NUM_THREADS": "1"}),
            (f"vfopt plan, OPENBLAS_NUM_THREADS={cpus}, lattice built (as landed)", plan, landed),
            ("vfopt plan, lattice built (VFOPT_DISK_CACHE=0)", plan, {**env, "VFOPT_DISK_CACHE": "0"}),
            ("vfopt plan, lattice from the disk cache, PYTHONDONTWRITEBYTECODE=1", plan, compiled),
            ("vfopt plan, lattice from the disk cache (now)", plan, env),
        ]
        cwd = {label: REPO for label, _, _ in cases}
        compare: dict[str, str] = {}  # a row of this tree -> the same row of the baseline tree
        if baseline_tree is not None:
            # The same command from another source tree (main's exported, say): `python -m
            # vfopt.cli` in that directory imports its vfopt; the same cache directory (each
            # tree's files have their own keys) and bytecode cache.
            other = [sys.executable, "-m", "vfopt.cli", "plan", str(problem.relative_to(REPO))]
            for mine, theirs, case_env in (
                (cases[-1][0], f"  baseline {baseline_tree}, disk cache", env),
                (cases[-2][0], f"  baseline {baseline_tree}, disk cache, PYTHONDONTWRITEBYTECODE=1", compiled),
            ):
                cases.append((theirs, other, case_env))
                cwd[theirs] = baseline_tree
                compare[mine] = theirs
        run(plan, env)  # writes the disk cache and the bytecode
        run([sys.executable, "-c", "import numpy"], env)
        if baseline_tree is not None:
            run(cases[-1][1], env, baseline_tree)
        results: dict[str, list[tuple[float, int, str]]] = {label: [] for label, _, _ in cases}
        for _ in range(runs):  # interleaved, so that a burst of load on the machine hits every row alike
            for label, args, case_env in cases:
                results[label].append(run(args, case_env, cwd[label]))
    rows = []
    base = statistics.median(t for t, _, _ in results[cases[0][0]])
    landed_median = statistics.median(t for t, _, _ in results[cases[3][0]])
    for label, _, _ in cases:
        med = statistics.median(t for t, _, _ in results[label])
        codes = sorted({c for _, c, _ in results[label]})
        against = ""
        if label in compare:  # the median of the round-by-round ratios to the baseline tree's row
            pairs = zip(results[label], results[compare[label]])
            against = f"{statistics.median(a / b for (a, _, _), (b, _, _) in pairs):.2f}"
        cpu_ms = statistics.median(cpu[id(r)] for r in results[label]) * 1e3
        rows.append([label, med * 1e3, cpu_ms, med / base, med / landed_median, against, ",".join(map(str, codes))])
        if any(c != 0 for c in codes):
            print(f"  note: {label} exited with {codes}: {results[label][-1][2]}")
    headers = ["command", f"median ms of {runs}", "cpu ms", "x interpreter", "x as landed", "x baseline tree", "exit"]
    print(table(headers, rows))


# ---------------------------------------------------------------------------------------
# 6. vfopt.plan repeated
# ---------------------------------------------------------------------------------------
API_SOLVERS: tuple[tuple[str, dict[str, Any]], ...] = (
    ("wastar-smooth", {"epsilon": 2.0, "beta": 0.1}),
    ("astar", {}),
    ("astar", {"heuristic": "paper"}),
    ("astar", {"heuristic": "shift"}),
)


def bench_plan_api(repeats: int) -> None:
    section("6. vfopt.plan(fig4, solver, ...) repeated: the public call, a new planner each time")
    import vfopt

    runs = max(repeats, 15)
    print(f"  median of {runs} calls; ratio vs 'rebuild' of the same solver (measured in this run)")
    print("  rebuild: store emptied, disk cache off before each call (every call before the shared store)")
    print("  disk:    store emptied before each call, lattice read from the disk cache (a new process)")
    print("  shared:  nothing emptied (what a repeated call costs now)")

    def call(solver: str, params: dict[str, Any]) -> PlanResult:
        return vfopt.plan(FIG4, solver, BUDGET, **params)

    rows: list[list[object]] = []
    with tempfile.TemporaryDirectory() as directory, lattice_cache_env("VFOPT_CACHE_DIR", directory):
        # the disk cache in a directory of its own: the 'disk' rows read what this run wrote
        for solver, params in API_SOLVERS:
            label = describe(solver, params) if params else f"{solver} (defaults)"
            call(solver, params)  # imports, first numpy calls, and the disk file written
            with lattices_from_scratch():
                rebuild = median_time(lambda: (SHARED.clear(), call(solver, params)), runs)  # noqa: B023
            call(solver, params)
            disk = median_time(lambda: (SHARED.clear(), call(solver, params)), runs)  # noqa: B023
            call(solver, params)
            shared = median_time(lambda: call(solver, params), runs)  # noqa: B023
            result = call(solver, params)
            for how, t in (("rebuild", rebuild), ("disk", disk), ("shared", shared)):
                rows.append([label, how, t * 1e3, t / rebuild, result.stats.expansions, result.cost * 100])
    print(table(["solver", "lattice", "ms", "x rebuild", "expanded", "cost"], rows))


# ---------------------------------------------------------------------------------------
def main(argv: Sequence[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0] if __doc__ else None)
    parser.add_argument("--repeats", type=int, default=7, help="timed repeats per measurement (default 7)")
    parser.add_argument("--random", type=int, default=20, help="random start/goal pairs (default 20; 0 skips)")
    parser.add_argument("--seed", type=int, default=0, help="seed of the random pairs and states (default 0)")
    parser.add_argument("--states", type=int, default=500, help="states for the root-finder comparison")
    parser.add_argument(
        "--sections", default="1,2,3,4,5,6", help="which sections to run, comma-separated (default all: 1,2,3,4,5,6)"
    )
    parser.add_argument("--cli-runs", type=int, default=7, help="rounds of section 5's commands (default 7)")
    parser.add_argument(
        "--baseline-tree", type=Path, metavar="DIR",
        help="section 5: also run `python -m vfopt.cli plan` from this source tree (main's, exported), "
        "round by round with this tree's rows, and print this tree's / its time",
    )
    args = parser.parse_args(argv)
    if args.repeats < 1:
        parser.error("--repeats must be >= 1")
    try:
        sections = {int(part) for part in args.sections.split(",") if part.strip()}
    except ValueError:
        parser.error(f"--sections: expected numbers 1-6 separated by commas, found {args.sections!r}")
    if not sections or not sections <= set(range(1, 7)):
        parser.error(f"--sections: expected numbers 1-6 separated by commas, found {args.sections!r}")

    started = time.perf_counter()
    print(
        f"vfopt planning benchmark: Python {platform.python_version()}, numpy {np.__version__}, "
        f"{platform.machine()}, repeats {args.repeats}, seed {args.seed}"
    )
    if hasattr(os, "getloadavg"):
        print(
            f"load average at start (1 min): {os.getloadavg()[0]:.2f} on {os.cpu_count()} CPUs "
            "(other processes on the machine add noise to every time below)"
        )
    runs: list[tuple[int, Callable[[], None]]] = [
        (1, lambda: bench_fig4(args.repeats)),
        (2, lambda: bench_random(args.random, args.seed, args.repeats) if args.random > 0 else None),
        (3, lambda: bench_lattice(args.repeats)),
        (4, lambda: bench_root_finder(args.states, args.seed)),
        (5, lambda: bench_cli(args.cli_runs, args.baseline_tree)),
        (6, lambda: bench_plan_api(args.repeats)),
    ]
    for number, bench in runs:
        if number in sections:
            bench()
    print()
    print(f"total benchmark time {time.perf_counter() - started:.1f} s")
    return 0


if __name__ == "__main__":
    sys.exit(main())
