"""The paper's Table II and Fig. 5 on the simulator: three tasks x N pairs x the controllers, with 95 % CIs.

Run from the repository root::

    .venv/bin/python experiments/table2.py                     # the paper's 5 pairs, default faults
    .venv/bin/python experiments/table2.py --pairs 30 --faults default,hardware --json-out out/table2.json
    .venv/bin/python experiments/table2.py --pairs 30 --pair-seed 41 --run-seed 7000   # a fresh seed set
    .venv/bin/python experiments/table2.py --tasks 3 --pairs 30 --faults hardware --controllers replan,hybrid \\
        --fault occlusion_rate_hz=1 --fault occlusion_duration_s=10 --fault occlusion_share=0.1   # occluded
    .venv/bin/python experiments/table2.py --jobs 2 --executor dask --scheduler tcp://HOST:8786   # docs/cluster.md
    .venv/bin/python experiments/table2.py --refine             # hybrid tracks the CasADi-refined plan
    .venv/bin/python experiments/table2.py --backend emulated   # the hardware drivers over the emulated hand

Tasks (problems/table2_task{1,2,3}.toml, seeded random feasible start/goal pairs; ``--pairs
N`` draws N per task from the file's generator, the first five being the paper-sized set's):
1 position correction, 2 position and orientation, 3 as 2 with the planner and the
controllers believing a 2.0 cm cube while the true one (the simulator's) is 2.5 cm.

Methods: visual servoing twice, vfopt's servo (the paper's orientation rule, with routes
and escapes out of dead ends, a learnt re-seat jump, slip and predictions while the marker
is hidden) and the paper's alone (``--servo paper``: the law, the slide selection and the
orientation rule only, the honest "VS needs no planner" baseline); offline motion planning
(the plan executed feedforward, through its time-parametrisation); hybrid (the plan's
intermediate goals fed to the servo); replan (the planner in the loop on a model whose
object size is estimated online). A row beyond the paper is IBVS rolling as soon as a roll
fits (``roll_at = "first-fit"``). The planner has the paper's settings (solvers/paper.toml:
weighted A* with the modified heuristic, epsilon = 2, beta = 0.1).

Faults (``--faults``, comma-separated): ``default`` (gentle slip and move errors),
``hardware`` (calibrated so that feedforward is as inaccurate as on the paper's hand:
docs/execution.md), ``none``; ``--fault NAME=VALUE`` overrides a field of each.
``--tasks`` and ``--controllers`` run a subset (Fig. 5 only with all three tasks).
Every run uses the rendered camera (640x480, noise, blur, latency, dropped frames) with
ArUco detection. Seeds: pair sets from the files' seeds (or
``--pair-seed S``: task t draws from S + t), runs from ``--run-seed B`` + 100 t + pair (B = 0
by default: the seeds Table II always had), so a rerun prints the same numbers.

Each cell is the mean and its 95 % confidence interval over the pairs (Student's t; the
reached share with a Wilson interval), next to the paper's mean +- std. The orderings the
issue asks for are printed with the confidence interval of the difference (Welch): *holds*
when the interval lies on the right side of zero, *holds (within noise)* when only the means
do. Under ``hardware`` faults the issue's targets for task 3 are checked against the numbers.
The script measures and prints; it asserts nothing.
"""

from __future__ import annotations

import functools
import math
import statistics
import sys
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any

REPO = Path(__file__).resolve().parent.parent
if str(REPO) not in sys.path:  # run as a script from anywhere, without installing
    sys.path.insert(0, str(REPO))

TASKS = (
    ("a", "TASK1: POSITION CORRECTION", "problems/table2_task1.toml"),
    ("b", "TASK2: POSITION AND ORIENTATION CORRECTION", "problems/table2_task2.toml"),
    ("c", "POSITION AND ORIENTATION CORRECTION WITH MODELLING INACCURACIES", "problems/table2_task3.toml"),
)
METHODS = (("ibvs", "VS (vfopt's servo)"), ("ibvs-paper", "VS (the paper's servo)"),
           ("feedforward", "Offline Motion planning"), ("hybrid", "Hybrid"), ("replan", "Replanning"))
VARIANTS = (("ibvs-first-fit", "VS, roll at first fit"),)
"""Rows beyond the paper's: IBVS rolling as soon as a roll fits, not at the extreme position."""
SERVO_ROWS = {"ibvs": ("extreme", "full"), "ibvs-paper": ("extreme", "paper"), "ibvs-first-fit": ("first-fit", "full")}
"""The pure-servo rows: (roll_at, servo) of each."""
PLAN_ROWS = ("feedforward", "hybrid", "replan")
METRICS = (("error_cm", "Accuracy (cm)"), ("time_s", "Time taken (s)"), ("path_cm", "Path length (cm)"),
           ("switches", "Switching actions"))
_PAPER_VS = {"a": ("0.14 ± 0.1", "46 ± 22", "38 ± 29", "11 ± 3"), "b": ("0.35 ± 0.1", "76 ± 50", "90 ± 56", "16 ± 11"),
             "c": ("0.2 ± 0.02", "92.7 ± 14.74", "82 ± 145", "19 ± 8")}
PAPER: dict[str, dict[str, tuple[str, str, str, str]]] = {
    "a": {"ibvs": _PAPER_VS["a"], "ibvs-paper": _PAPER_VS["a"],
          "feedforward": ("3.1 ± 2.3", "10 ± 1", "13 ± 3", "2 ± 0"),
          "hybrid": ("0.36 ± 0.2", "27 ± 15", "20 ± 3", "6 ± 2")},
    "b": {"ibvs": _PAPER_VS["b"], "ibvs-paper": _PAPER_VS["b"],
          "feedforward": ("2 ± 1.8", "28 ± 3", "33 ± 5", "4 ± 0"),
          "hybrid": ("0.2 ± 0.1", "54 ± 10", "57 ± 9", "12 ± 4")},
    "c": {"ibvs": _PAPER_VS["c"], "ibvs-paper": _PAPER_VS["c"],
          "feedforward": ("1.0 ± 0.8", "20 ± 2.65", "32 ± 5", "5 ± 2"),
          "hybrid": ("0.3 ± 0.2", "37.3 ± 15.4", "35 ± 10", "7 ± 2")},
}
SOLVER = "solvers/paper.toml"
BACKENDS = {"sim": "simulator", "emulated": "emulated hand: the hardware drivers over emulated devices"}
FAULT_SETS = ("default", "hardware", "none")
FIG5 = "problems/fig5.toml"
FIG5_METHODS = ("ibvs", "feedforward", "hybrid", "replan")


@dataclass(frozen=True)
class Job:
    task: str
    path: str
    case: int  # 0-based
    method: str
    seed: int
    keep: bool = False  # return the whole RunResult (for Fig. 5)
    solver: str = SOLVER  # planner (name or preset) of feedforward, hybrid and replan
    refine: bool = False  # feedforward and hybrid execute the CasADi-refined trajectory
    backend: str = "sim"  # sim, or emulated (the hardware drivers over the emulated rig)
    faults: str = "default"  # the simulator's fault set (vfopt.sim.faults.FaultPreset)
    pairs: int = 5  # pairs drawn from the task's file (the case is one of them)
    pair_seed: int | None = None  # the pair set's seed (None: the file's)
    fault_values: tuple[str, ...] = ()  # NAME=VALUE overrides of the fault set (--fault)


def task_problem(path: str, case: int, pairs: int, pair_seed: int | None) -> Any:
    """Pair ``case`` of ``pairs`` drawn from the problem-set file ``path`` (with ``pair_seed``: a fresh set)."""
    return _task_problems(path, pairs, pair_seed)[case]


@functools.lru_cache(maxsize=8)
def _task_problems(path: str, pairs: int, pair_seed: int | None) -> tuple[Any, ...]:
    """The pair set, drawn once per worker process: drawing 30 pairs costs about 1 s (the lattice's
    reachability from each start), as much as one run, and every run of the set asks for it."""
    from vfopt.problem import problems_from_dict
    from vfopt.tomlio import read_toml

    data = read_toml(REPO / path, "a problem file (TOML)")
    data["set"] = {**data["set"], "count": pairs}
    if pair_seed is not None:
        data["set"]["seed"] = pair_seed
    return tuple(problems_from_dict(data, str(REPO / path)))


def run_job(job: Job) -> dict[str, Any]:
    """Plan (if needed) and run one method on one problem; the metrics (and the result for Fig. 5)."""
    from vfopt.commands.common import resolve_solver
    from vfopt.control import make_controller
    from vfopt.control.ibvs import IbvsParams
    from vfopt.errors import CommunicationError
    from vfopt.execution import run
    from vfopt.planning.base import Budget
    from vfopt.planning.registry import REGISTRY
    from vfopt.problem import load_problem
    from vfopt.sim import CameraSettings, SimHand
    from vfopt.sim.faults import fault_preset

    problem = (load_problem(REPO / job.path) if job.task == "fig5"
               else task_problem(job.path, job.case, job.pairs, job.pair_seed))
    plan = None
    failed = {"job": job, "problem": problem.name, "error_cm": math.nan, "time_s": math.nan, "path_cm": math.nan,
              "switches": math.nan, "plan_switches": None, "plan_path_cm": None}
    if job.method in PLAN_ROWS:
        preset = REPO / job.solver
        solver, params, source = resolve_solver(str(preset) if preset.is_file() else job.solver, [])
        plan = REGISTRY.create(solver, source=source, **params).solve(problem, Budget(time_s=30.0))
        if not plan.success:
            return {**failed, "status": f"no plan ({plan.status.value})", "message": plan.message}
    trajectory = None
    if plan is not None and job.refine and job.method != "replan":
        from vfopt.optimize.refine import CasadiRefiner

        trajectory = CasadiRefiner().refine(problem, plan).trajectory  # the fallback is the timed plan
    if job.method in SERVO_ROWS:
        roll_at, servo = SERVO_ROWS[job.method]
        controller = make_controller("ibvs", problem, ibvs=IbvsParams(roll_at=roll_at, servo=servo))
    else:
        controller = make_controller(job.method, problem, plan=plan, trajectory=trajectory)
    if job.backend == "emulated":
        from vfopt.hardware.emulator.rig import make_emulated_hand

        hand: Any = make_emulated_hand(problem, fault_preset(job.faults, job.fault_values), CameraSettings(),
                                       seed=job.seed)
    else:
        hand = SimHand(problem, fault_preset(job.faults, job.fault_values), CameraSettings())
    started = time.perf_counter()
    try:
        result = run(controller, hand, problem, seed=job.seed)
    except CommunicationError as exc:  # an emulated device that never answered: count it, keep the table
        return {**failed, "status": f"no hand ({exc})", "message": str(exc)}
    m = result.metrics
    out: dict[str, Any] = {
        "job": job,
        "problem": problem.name,
        "status": result.status.value,
        "message": result.message,
        "error_cm": m.position_error_m * 100,
        "time_s": m.time_s,
        "path_cm": m.path_length_m * 100,
        "switches": m.switches,
        "plan_switches": None if plan is None else plan.metrics.switches,
        "plan_path_cm": None if plan is None else plan.metrics.path_length_m * 100,
        "control_max_ms": result.stats.control_max_s * 1e3,
        "control_mean_ms": result.stats.control_mean_s * 1e3,
        "detect_mean_ms": result.stats.detect_mean_s * 1e3,
        "decision_p95_ms": result.stats.decision_p95_s * 1e3,
        "wall_s": time.perf_counter() - started,
        "steps": result.stats.steps,
        "counters": dict(result.stats.counters),
        "predicted_samples": sum(1 for s in result.samples if s.note is not None and s.note.object_predicted),
        **_replan_summary(result),
    }
    if job.keep:
        out["result"] = result
        out["plan"] = plan
    return out


def _replan_summary(result: Any) -> dict[str, Any]:
    """Replan's record: its planning times, and its size estimate after the first slide and at the end."""
    times = [float(dict(e.values)["planning_time_s"]) for s in result.samples if s.note is not None
             for e in s.note.events]
    widths = [(s.t_s, s.note.object_width_m) for s in result.samples
              if s.note is not None and s.note.object_width_m is not None]
    if not widths:
        return {}
    after_slide = _width_after_first_slide(result.samples)
    return {"replans": len(times), "planning_times_ms": [t * 1e3 for t in times],
            "width_first_mm": widths[0][1] * 1e3, "width_after_slide_mm": None if after_slide is None
            else after_slide * 1e3, "width_final_mm": widths[-1][1] * 1e3}


def _width_after_first_slide(samples: Any) -> float | None:
    """The size estimate the servo made its next move with after its first slide: that slide over (a
    move with one pad low; a roll or a re-seat before it is not one), and the frame after it learnt. The
    run's last estimate where no move followed; None: no slide.

    Before session 10 the estimate was read at the instant the first move ended, before any frame after
    it could be learnt (the first frames' estimate); in session 10 it was the one the second move was
    made with, which, where the first move was a roll (set V pair 12, session 11), was read before any
    slide at all.
    """
    moving = [s.moving for s in samples]
    sliding = [s.moving and s.friction_left is not s.friction_right for s in samples]
    first = next((i for i, m in enumerate(sliding) if m), None)
    if first is None:
        return None
    still = next((i for i in range(first, len(samples)) if not moving[i]), None)
    after = None if still is None else next((i for i in range(still, len(samples)) if moving[i]), None)
    widths = [s.note.object_width_m for s in samples[:len(samples) if after is None else after + 1]
              if s.note is not None and s.note.object_width_m is not None]
    return widths[-1] if widths else None


def jobs(solver: str = SOLVER, refine: bool = False, backend: str = "sim", faults: str = "default",
         pairs: int = 5, pair_seed: int | None = None, run_seed: int = 0, fig5: bool = True,
         tasks: tuple[int, ...] = (1, 2, 3), methods: tuple[str, ...] | None = None,
         fault_values: tuple[str, ...] = ()) -> list[Job]:
    """The runs: ``tasks`` (1-based) x ``pairs`` x ``methods`` (default all), and Fig. 5's with ``fig5``."""
    chosen = [m for m, _ in METHODS + VARIANTS if methods is None or m in methods]
    out = []
    for t, (key, _, path) in enumerate(TASKS):
        if t + 1 not in tasks:
            continue
        seed_of_set = None if pair_seed is None else pair_seed + t
        for case in range(pairs):
            for method in chosen:
                out.append(Job(key, path, case, method, seed=run_seed + 100 * (t + 1) + case, solver=solver,
                               refine=refine, backend=backend, faults=faults, pairs=pairs, pair_seed=seed_of_set,
                               fault_values=fault_values))
    if fig5:
        for method in FIG5_METHODS:
            if methods is None or method in methods:
                out.append(Job("fig5", FIG5, 0, method, seed=run_seed + 5, keep=True, solver=solver, refine=refine,
                               backend=backend, faults=faults, fault_values=fault_values))
    return out


# -- statistics ------------------------------------------------------------------------

def t_quantile(df: int) -> float:
    """The two-sided 95 % quantile of Student's t with ``df`` degrees of freedom (1.96 for large df)."""
    table = {1: 12.706, 2: 4.303, 3: 3.182, 4: 2.776, 5: 2.571, 6: 2.447, 7: 2.365, 8: 2.306, 9: 2.262, 10: 2.228,
             12: 2.179, 15: 2.131, 20: 2.086, 25: 2.060, 29: 2.045, 30: 2.042, 40: 2.021, 60: 2.000, 120: 1.980}
    if df < 1:
        return math.nan
    below = max(k for k in table if k <= df)
    return table[below] if df <= 120 else 1.960


def mean_ci(values: list[float]) -> tuple[float, float, int]:
    """(mean, 95 % CI half-width, n) of the finite ``values`` (half-width nan for fewer than two)."""
    finite = [v for v in values if math.isfinite(v)]
    if not finite:
        return math.nan, math.nan, 0
    mean = statistics.fmean(finite)
    if len(finite) < 2:
        return mean, math.nan, 1
    return mean, t_quantile(len(finite) - 1) * statistics.stdev(finite) / math.sqrt(len(finite)), len(finite)


def wilson(successes: int, n: int) -> tuple[float, float]:
    """The 95 % Wilson interval of a share ``successes`` / ``n``."""
    if n == 0:
        return math.nan, math.nan
    z = 1.96
    p = successes / n
    centre = (p + z * z / (2 * n)) / (1 + z * z / n)
    half = z * math.sqrt(p * (1 - p) / n + z * z / (4 * n * n)) / (1 + z * z / n)
    return max(0.0, centre - half), min(1.0, centre + half)


def diff_ci(a: list[float], b: list[float]) -> tuple[float, float]:
    """mean(a) - mean(b) and the half-width of its 95 % Welch interval."""
    a = [v for v in a if math.isfinite(v)]
    b = [v for v in b if math.isfinite(v)]
    if len(a) < 2 or len(b) < 2:
        return (statistics.fmean(a) - statistics.fmean(b) if a and b else math.nan), math.nan
    va, vb = statistics.variance(a) / len(a), statistics.variance(b) / len(b)
    se = math.sqrt(va + vb)
    df = (va + vb) ** 2 / ((va * va) / (len(a) - 1) + (vb * vb) / (len(b) - 1)) if va + vb > 0 else len(a) + len(b)
    return statistics.fmean(a) - statistics.fmean(b), t_quantile(int(df)) * se


def cell(values: list[float]) -> str:
    mean, half, n = mean_ci(values)
    if n == 0:
        return "n/a"
    digits = 2 if abs(mean) < 10 else 1
    missing = f" ({len(values) - n} n/a)" if n < len(values) else ""
    if not math.isfinite(half):
        return f"{mean:.{digits}f}{missing}"
    return f"{mean:.{digits}f} ± {half:.{digits}f}{missing}"


# -- tables ----------------------------------------------------------------------------

def _mine(rows: list[dict[str, Any]], key: str, method: str, faults: str | None = None) -> list[dict[str, Any]]:
    return [r for r in rows if r["job"].task == key and r["job"].method == method
            and (faults is None or r["job"].faults == faults)]


def table(rows: list[dict[str, Any]], key: str, title: str) -> str:
    """One task's sub-table: per method, mean ± 95 % CI of each metric (paper's mean ± std beside), reached."""
    width = 24
    pairs = max((r["job"].pairs for r in rows if r["job"].task == key), default=0)
    lines = [f"{key}. {title}  ({pairs} pairs; mean ± 95 % CI)", "",
             f"{'':26}" + "".join(f"{label:>{width + 16}}" for _, label in METRICS) + f"{'reached (95 % CI)':>26}"]
    for method, label in METHODS + VARIANTS:
        mine = _mine(rows, key, method)
        if not mine:
            continue
        cells = []
        for (metric, _), paper in zip(METRICS, PAPER[key].get(method, ("-",) * len(METRICS))):
            cells.append(f"{cell([float(r[metric]) for r in mine]):>{width}} (paper {paper:>{9}})")
        reached = sum(1 for r in mine if r["status"] == "reached")
        low, high = wilson(reached, len(mine))
        share = f"{reached}/{len(mine)} [{100 * low:.0f}, {100 * high:.0f} %]"
        lines.append(f"{label:26}" + "".join(f"{c:>{width + 16}}" for c in cells) + f"{share:>26}")
    return "\n".join(lines)


def _values(rows: list[dict[str, Any]], method: str, metric: str, key: str = "c") -> list[float]:
    return [float(r[metric]) for r in _mine(rows, key, method)]


def _verdict(difference: float, half: float, want_negative: bool) -> str:
    """holds / holds (within noise) / DOES NOT HOLD for a difference that should be < 0 (or > 0)."""
    sign = -1.0 if want_negative else 1.0
    if not math.isfinite(difference):
        return "n/a"
    if math.isfinite(half) and sign * difference - half > 0:
        return "holds"
    if sign * difference > 0:
        return "holds (within noise)"
    return "DOES NOT HOLD"


def orderings(rows: list[dict[str, Any]]) -> list[str]:
    """The issue's orderings on task 3, each with its difference of means and 95 % CI."""
    lines = []

    def mean_at_most(method: str, metric: str, bound: float, what: str) -> None:
        mean, half, _ = mean_ci(_values(rows, method, metric))
        ok = "holds" if math.isfinite(mean) and mean + (half if math.isfinite(half) else 0.0) <= bound else (
            "holds (within noise)" if math.isfinite(mean) and mean <= bound else "DOES NOT HOLD")
        lines.append(f"  {ok:>20}  {what}: {mean:.3f} ± {half:.3f}")

    def less(a: str, b: str, metric: str, what: str) -> None:
        left, right = _values(rows, a, metric), _values(rows, b, metric)
        if not (left and right):
            not_run = " and ".join(m for m, v in ((a, left), (b, right)) if not v)
            lines.append(f"  {'n/a':>20}  {what}: {not_run} not run")
            return
        difference, half = diff_ci(left, right)
        lines.append(f"  {_verdict(difference, half, True):>20}  {what}: difference {difference:+.2f} ± {half:.2f}")

    mean_at_most("hybrid", "error_cm", 0.1, "task 3: hybrid mean accuracy <= 0.1 cm")
    mean_at_most("ibvs", "error_cm", 0.1, "task 3: IBVS mean accuracy <= 0.1 cm")
    ff, _, _ = mean_ci(_values(rows, "feedforward", "error_cm"))
    worse = max(mean_ci(_values(rows, m, "error_cm"))[0] for m in ("hybrid", "ibvs"))
    verdict = "holds" if ff > 3 * worse else "DOES NOT HOLD"
    lines.append(f"  {verdict:>20}  task 3: feedforward visibly worse (mean error {ff:.2f} cm > 3 x {worse:.3f} cm)")
    less("hybrid", "ibvs", "switches", "task 3: hybrid fewer switches than IBVS")
    less("hybrid", "ibvs", "path_cm", "task 3: hybrid shorter path than IBVS")
    less("hybrid", "ibvs-paper", "switches", "task 3: hybrid fewer switches than the paper's IBVS")
    less("hybrid", "ibvs-paper", "path_cm", "task 3: hybrid shorter path than the paper's IBVS")
    less("hybrid", "ibvs-first-fit", "switches", "beyond the paper, task 3: hybrid fewer switches than first-fit IBVS")
    less("hybrid", "ibvs-first-fit", "path_cm", "beyond the paper, task 3: hybrid shorter path than first-fit IBVS")
    less("replan", "ibvs-first-fit", "switches", "task 3: replan fewer switches than first-fit IBVS")
    less("replan", "ibvs-first-fit", "path_cm", "task 3: replan shorter path than first-fit IBVS")
    return lines


def targets(rows: list[dict[str, Any]]) -> list[str]:
    """The issue's targets for task 3 under hardware faults, each met or missed with the numbers."""
    replan = _mine(rows, "c", "replan")
    if not replan:
        return []
    lines = []

    def check(ok: bool, what: str) -> None:
        lines.append(f"  {'met' if ok else 'MISSED':>8}  {what}")

    def share(method: str) -> tuple[float, int, int]:
        mine = _mine(rows, "c", method)
        reached = sum(1 for r in mine if r["status"] == "reached")
        return (reached / len(mine) if mine else math.nan), reached, len(mine)

    for method, bound in (("replan", 0.95), ("hybrid", 0.90), ("ibvs", 0.90)):
        p, k, n = share(method)
        if not n:
            lines.append(f"  {'n/a':>8}  {method} reached: {method} not run (target >= {100 * bound:.0f} %)")
            continue
        low, high = wilson(k, n)
        check(p >= bound, f"{method} reached {k}/{n} = {100 * p:.0f} % [{100 * low:.0f}, {100 * high:.0f}] "
                          f"(target >= {100 * bound:.0f} %)")
    err, err_half, _ = mean_ci([float(r["error_cm"]) for r in replan])
    check(err <= 0.05, f"replan final error {err:.3f} ± {err_half:.3f} cm (target <= 0.05 cm)")
    plan_sw = [r["plan_switches"] for r in replan if r.get("plan_switches") is not None]
    sw, sw_half, _ = mean_ci([float(r["switches"]) for r in replan])
    psw = statistics.fmean(plan_sw) if plan_sw else math.nan
    check(sw <= psw + 2, f"replan switches {sw:.2f} ± {sw_half:.2f} vs the offline plan's {psw:.2f} + 2")
    plan_path = [r["plan_path_cm"] for r in replan if r.get("plan_path_cm") is not None]
    path, path_half, _ = mean_ci([float(r["path_cm"]) for r in replan])
    ppath = statistics.fmean(plan_path) if plan_path else math.nan
    check(path <= 1.1 * ppath, f"replan path {path:.1f} ± {path_half:.1f} cm vs 1.1 x the plan's {ppath:.1f} cm "
                               f"= {1.1 * ppath:.1f} cm")
    ff_time, _, _ = mean_ci(_values(rows, "feedforward", "time_s"))
    time_, time_half, _ = mean_ci([float(r["time_s"]) for r in replan])
    check(time_ <= 1.3 * ff_time, f"replan time {time_:.1f} ± {time_half:.1f} s vs 1.3 x feedforward's "
                                  f"{ff_time:.1f} s = {1.3 * ff_time:.1f} s")
    widths = [abs(r["width_after_slide_mm"] - 25.0) for r in replan if r.get("width_after_slide_mm") is not None]
    within = sum(1 for w in widths if w <= 1.0)
    check(bool(widths) and within == len(widths),
          f"size estimate within 1 mm of 25 mm after the first slide in {within}/{len(widths)} runs "
          f"(largest error {max(widths, default=math.nan):.2f} mm)")
    planning = sorted(t for r in replan for t in r.get("planning_times_ms", []))
    if planning:
        check(statistics.median(planning) <= 10.0,
              f"a replan: median {statistics.median(planning):.1f} ms, p95 {_p95(planning):.1f} ms, "
              f"largest {planning[-1]:.1f} ms over {len(planning)} replans (target median <= 10 ms)")
    decision = [float(r["decision_p95_ms"]) for r in rows if r["job"].task == "c" and "decision_p95_ms" in r]
    if decision:
        check(statistics.median(decision) <= 2.0,
              f"detection + decision step p95 inside runs: median over task-3 runs {statistics.median(decision):.2f} "
              f"ms, largest {max(decision):.2f} ms (target <= 2 ms)")
    return lines


def _p95(values: list[float]) -> float:
    ordered = sorted(values)
    return ordered[min(len(ordered) - 1, math.ceil(0.95 * len(ordered)) - 1)]


def _bad_input(message: str) -> int:
    print(f"vfopt: error: table2.py: {message}", file=sys.stderr)  # the prefix of every vfopt error
    return 2


def main(argv: list[str] | None = None) -> int:
    from vfopt.commands.common import add_deprecated_alias, add_executor_arguments, executor_spec
    from vfopt.commands.options import ArgumentParser, Integer, OutputPath

    parser = ArgumentParser(prog="table2.py", description=__doc__.split("\n\n")[0])
    add_executor_arguments(parser)
    add_deprecated_alias(parser, "--workers", "--jobs", "jobs", kind=Integer(0))
    parser.add_argument("--out", default="out", type=OutputPath(directory=True, what="directory"),
                        help="directory for fig5_runs.png and table2.png (default out)")
    parser.add_argument("--json-out", metavar="FILE", type=OutputPath((".json",)),
                        help="also write every run's numbers to this JSON file (schema vfopt.experiment/1)")
    add_deprecated_alias(parser, "--json", "--json-out", "json_out", kind=OutputPath((".json",)))
    parser.add_argument("--no-plots", action="store_true", help="skip Fig. 5 and the table's figure")
    add_deprecated_alias(parser, "--no-plot", "--no-plots", "no_plots", flag=True)
    parser.add_argument("--pairs", type=Integer(1), default=5, help="pairs per task (default 5, the paper's)")
    parser.add_argument("--pair-seed", type=Integer(0), help="seed of fresh pair sets (task t draws from it + t)")
    parser.add_argument("--run-seed", type=Integer(0), default=0, help="added to every run's seed (default 0)")
    parser.add_argument(
        "--solver", default=SOLVER,
        help=f"planner of feedforward, hybrid and replan, a name or preset (default {SOLVER}, the paper's settings)",
    )
    parser.add_argument("--refine", action="store_true",
                        help="feedforward and hybrid execute the plan refined by CasADi (the optimize extra)")
    parser.add_argument("--backend", choices=tuple(BACKENDS), default="sim",
                        help="sim (the simulator; default) or emulated (the hardware drivers over the emulated hand)")
    parser.add_argument("--faults", default="default",
                        help=f"comma-separated fault sets among {', '.join(FAULT_SETS)} (default: default)")
    parser.add_argument("--fault", dest="fault_values", action="append", default=[], metavar="NAME=VALUE",
                        help="override one field of every fault set (repeatable, SI units), e.g. "
                             "--fault occlusion_rate_hz=0.5")
    parser.add_argument("--tasks", default="1,2,3",
                        help="comma-separated tasks among 1, 2, 3 (default all; fewer skip Fig. 5)")
    parser.add_argument("--controllers", help="comma-separated rows among "
                        f"{', '.join(m for m, _ in METHODS + VARIANTS)} (default all)")
    try:
        args = parser.parse_args(argv)
    except SystemExit as exc:  # argparse's own errors are already one line, exit 2
        return int(exc.code or 0)
    fault_sets = [f.strip() for f in args.faults.split(",") if f.strip()]
    unknown = [f for f in fault_sets if f not in FAULT_SETS]
    if unknown or not fault_sets:
        return _bad_input(f"expected --faults among {', '.join(FAULT_SETS)}, found {args.faults!r}")
    if args.pairs < 1:
        return _bad_input(f"expected --pairs >= 1, found {args.pairs}")
    try:
        tasks = tuple(sorted({int(t) for t in args.tasks.split(",") if t.strip()}))
    except ValueError:
        tasks = ()
    if not tasks or any(t not in (1, 2, 3) for t in tasks):
        return _bad_input(f"expected --tasks among 1, 2, 3, found {args.tasks!r}")
    names = [m for m, _ in METHODS + VARIANTS]
    methods = None if args.controllers is None else tuple(c.strip() for c in args.controllers.split(",") if c.strip())
    if methods is not None and (not methods or any(m not in names for m in methods)):
        return _bad_input(f"expected --controllers among {', '.join(names)}, found {args.controllers!r}")
    if args.run_seed < 0 or (args.pair_seed is not None and args.pair_seed < 0):
        return _bad_input("expected seeds >= 0")
    from vfopt.bench.executors import open_workers
    from vfopt.bench.runner import progress_bar
    from vfopt.commands.report import require_plots
    from vfopt.errors import ConfigError

    try:
        spec = executor_spec(args)
        from vfopt.sim.faults import fault_preset

        for faults in fault_sets:  # an unknown or out-of-range --fault is bad input, before any run
            fault_preset(faults, args.fault_values)
    except ConfigError as exc:
        return _bad_input(str(exc))

    if not args.no_plots:
        require_plots()  # before the runs, not after them
    started = time.perf_counter()
    todo: list[Job] = []
    for faults in fault_sets:
        todo += jobs(args.solver, args.refine, args.backend, faults, args.pairs, args.pair_seed, args.run_seed,
                     fig5=faults == fault_sets[0] and len(tasks) == len(TASKS), tasks=tasks, methods=methods,
                     fault_values=tuple(args.fault_values))
    overrides = f" with {', '.join(args.fault_values)}" if args.fault_values else ""
    print(f"{len(todo)} runs ({args.pairs} pairs x {len(tasks)} tasks x {len(methods or names)} controllers x "
          f"{len(fault_sets)} fault sets{overrides}{', and Fig. 5' if len(tasks) == len(TASKS) else ''})",
          file=sys.stderr)
    rows: list[dict[str, Any]] = []
    bar = progress_bar(len(todo))
    with open_workers(spec) as workers:
        ran_on = workers.description
        for row in workers.executor.map(run_job, todo):
            rows.append(row)
            bar(1)
    bar(None)
    where = BACKENDS[args.backend]
    seeds = (f"pair seeds {'of the files' if args.pair_seed is None else f'{args.pair_seed} + task'}, "
             f"run seeds {args.run_seed} + 100 task + pair")
    for faults in fault_sets:
        table_rows = [r for r in rows if r["job"].task != "fig5" and r["job"].faults == faults]
        print(f"TABLE II  PERFORMANCE METRICS FOR DIFFERENT TASKS ({where}, {faults} faults{overrides}; {seeds})")
        refined = ", refined (CasADi)" if args.refine else ""
        print(f"planner of feedforward, hybrid and replan: {args.solver}{refined}\n")
        for t, (key, title, _) in enumerate(TASKS):
            if t + 1 not in tasks:
                continue
            print(table(table_rows, key, title))
            print()
        if 3 not in tasks:
            continue
        print(f"Orderings (task 3, model error 2.0 cm believed, 2.5 cm true, {faults} faults; 95 % CIs):")
        print("\n".join(orderings(table_rows)))
        if faults == "hardware":
            print(f"\nTargets (task 3, hardware faults, {args.pairs} pairs):")
            print("\n".join(targets(table_rows)))
        print()
    fig5 = [r for r in rows if r["job"].task == "fig5"]
    if fig5:
        print(f"Fig. 5 (start (7, 7, 0), goal (12, 12, 0), {fault_sets[0]} faults):")
    for r in fig5:
        print(f"  {r['job'].method:12} {r['status']:12} accuracy {r['error_cm']:.3f} cm, {r['time_s']:.1f} s, "
              f"path {r['path_cm']:.1f} cm, {r['switches']} switches")
    if not args.no_plots and fig5:
        suffix = "" if args.backend == "sim" else f"_{args.backend}"
        first = [r for r in rows if r["job"].task != "fig5" and r["job"].faults == fault_sets[0]]
        for written in (_plot_fig5(fig5, Path(args.out) / f"fig5_runs{suffix}.png", where),
                        _plot_table(first, Path(args.out) / f"table2{suffix}.png", where)):
            if written is not None:
                print(f"  wrote {written}")
    ran = [r for r in rows if "control_max_ms" in r]
    control_max = max((r["control_max_ms"] for r in ran), default=math.nan)
    control_mean = statistics.fmean(r["control_mean_ms"] for r in ran) if ran else math.nan
    detect = [r["detect_mean_ms"] for r in ran if r.get("detect_mean_ms")]
    print(f"\nController step: mean {control_mean:.3f} ms, largest {control_max:.2f} ms (in the loop, GC and load "
          f"included); detection mean {statistics.fmean(detect) if detect else math.nan:.2f} ms.")
    if args.backend == "emulated":
        totals: dict[str, int] = {}
        for r in rows:
            for name, value in r.get("counters", {}).items():
                totals[name] = totals.get(name, 0) + value
        steps = sum(r.get("steps", 0) for r in rows)
        print(f"Bus traffic over {steps} control periods: " + ", ".join(f"{k} {v}" for k, v in totals.items()))
    print(f"{len(rows)} runs in {time.perf_counter() - started:.1f} s on {ran_on}")
    if args.json_out:
        from vfopt.schemas import experiment_json, write_json_file

        dump = [{k: v for k, v in r.items() if k not in ("result", "plan")} for r in rows]
        write_json_file(args.json_out, experiment_json("table2", args, dump))
    return 0


def _plot_fig5(rows: list[dict[str, Any]], path: Path, where: str = "simulator") -> Path | None:
    try:
        from vfopt.plots.run import plot_runs
        from vfopt.problem import load_problem
    except ImportError:
        return None
    order = {m: i for i, m in enumerate(FIG5_METHODS)}
    labels = dict(METHODS)
    rows = sorted(rows, key=lambda r: order[r["job"].method])
    problem = load_problem(REPO / FIG5)
    plan = next((r.get("plan") for r in rows if r.get("plan") is not None), None)
    runs = [(labels[r["job"].method], r["result"]) for r in rows if "result" in r]
    return plot_runs(runs, problem, path, plan=plan,
                     title=f"Fig. 5: object path from (7, 7, 0) to (12, 12, 0), cm ({where})")


ERROR_FLOOR_CM = 1e-3
"""The bottom of Table II's log accuracy axis (10 um)."""


def _plot_table(rows: list[dict[str, Any]], path: Path, where: str = "simulator") -> Path | None:
    """Table II as bars: one panel per metric, tasks along x, mean +- 95 % CI per method, the paper's means as marks."""
    try:
        from vfopt.plots.common import figure_class, save_figure
    except ImportError:
        return None
    fig = figure_class()(figsize=(14, 3.8), layout="constrained")
    axes = fig.subplots(1, len(METRICS))
    methods = METHODS + VARIANTS
    width = 0.8 / len(methods)
    colours = ("tab:orange", "tab:red", "tab:gray", "tab:blue", "tab:green", "tab:olive")
    pairs = max((r["job"].pairs for r in rows), default=0)
    for ax, (metric, label) in zip(axes, METRICS):
        for i, ((method, name), colour) in enumerate(zip(methods, colours)):
            means, halves, papers = [], [], []
            for key, _, _ in TASKS:
                mean, half, _ = mean_ci([float(r[metric]) for r in _mine(rows, key, method)])
                means.append(mean)
                halves.append(half if math.isfinite(half) else 0.0)
                paper = PAPER[key].get(method)
                papers.append(float(paper[METRICS.index((metric, label))].split("±")[0]) if paper else math.nan)
            x = [t + (i - (len(methods) - 1) / 2) * width for t in range(len(TASKS))]
            # On the log axis a bar's mean - half can be <= 0: its lower bar runs to the axis bottom
            # (ERROR_FLOOR_CM) instead of vanishing.
            low = [min(h, m - ERROR_FLOOR_CM) if metric == "error_cm" and m > ERROR_FLOOR_CM else h
                   for m, h in zip(means, halves)]
            ax.bar(x, means, width, yerr=[low, halves], color=colour, label=name, capsize=2)
            ax.plot(x, papers, "kD", markersize=4, label="paper (mean)" if i == 0 else None)
        ax.set_xticks(range(len(TASKS)), [f"task {t + 1}" for t in range(len(TASKS))])
        ax.set_title(label)
        if metric == "error_cm":
            ax.set_yscale("log")
            ax.set_ylim(bottom=ERROR_FLOOR_CM)
            ax.set_title(f"{label}, log axis")
        ax.grid(axis="y", alpha=0.3)
    handles, labels = axes[0].get_legend_handles_labels()
    fig.legend(handles, labels, loc="outside lower center", ncol=len(labels), fontsize=8)
    fig.suptitle(f"Table II ({where}): mean ± 95 % CI over {pairs} pairs; diamonds: the paper's means (its hardware); "
                 "an accuracy bar down to the axis: its lower end is below it")
    return save_figure(fig, path)


if __name__ == "__main__":
    from vfopt.cli import run_script

    raise SystemExit(run_script(main))
