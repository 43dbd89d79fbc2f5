"""The paper's Table II and Fig. 5 on the simulator: three tasks x five pairs x three methods.

Run from the repository root::

    .venv/bin/python experiments/table2.py                 # prints the three sub-tables, writes out/fig5_runs.png
    .venv/bin/python experiments/table2.py --workers 2 --out out --json out/table2.json
    .venv/bin/python experiments/table2.py --refine         # hybrid tracks the CasADi-refined plan
    .venv/bin/python experiments/table2.py --backend emulated   # the hardware drivers over the emulated hand

Tasks (problems/table2_task{1,2,3}.toml, five seeded random feasible start/goal pairs
each): 1 position correction, 2 position and orientation, 3 as 2 with the planner and the
controllers believing a 2.0 cm cube while the true one (the simulator's) is 2.5 cm.
Methods: visual servoing (pure IBVS, with the paper's orientation rule: go to the extreme
position, then roll), offline motion planning (the plan executed feedforward, through its
time-parametrisation) and hybrid (the plan's intermediate goals fed to IBVS). A fourth row,
not in the paper, is IBVS rolling as soon as a roll fits on the way (``roll_at =
"first-fit"``), the strongest pure-servo baseline vfopt has. The planner has the paper's
settings (solvers/paper.toml: weighted A* with the modified heuristic, epsilon = 2, beta =
0.1). Every run uses the simulator's default faults (slip, short or overshooting moves,
actuator noise and quantization, friction switch delays; ``--faults hardware`` for the set
calibrated to the paper's hand, docs/execution.md) and its rendered camera (640x480,
noise, blur, latency, dropped frames) with ArUco detection; the run's seed is fixed by
(task, pair), so a rerun prints the same numbers. Each cell is mean +- sample standard
deviation over the five pairs, next to the paper's value. ``--backend emulated`` runs the
same jobs through the hardware drivers (vfopt.hardware.HardwareHand) over the emulated
motors, friction servos and camera (vfopt.hardware.emulator.rig), whose plant is the
simulator's: every command crosses emulated serial bytes. Fig. 5: start (7, 7, 0), goal (12, 12, 0), the three methods.

The script measures and prints; it asserts nothing. The last lines say whether the
orderings the issue asks for hold on these numbers, and the same against the fourth row.
"""

from __future__ import annotations

import argparse
import json
import math
import statistics
import sys
import time
from concurrent.futures import ProcessPoolExecutor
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
METHODS = (("ibvs", "Visual servoing"), ("feedforward", "Offline Motion planning"), ("hybrid", "Hybrid"))
VARIANTS = (("ibvs-first-fit", "VS, roll at first fit"),)
"""Rows beyond the paper's: IBVS rolling as soon as a roll fits, not at the extreme position."""
ROLL_RULE = {"ibvs": "extreme", "ibvs-first-fit": "first-fit"}
METRICS = (("error_cm", "Accuracy (cm)"), ("time_s", "Time taken (s)"), ("path_cm", "Path length (cm)"),
           ("switches", "Switching actions"))
PAPER: dict[str, dict[str, tuple[str, str, str, str]]] = {
    "a": {"ibvs": ("0.14 ± 0.1", "46 ± 22", "38 ± 29", "11 ± 3"),
          "feedforward": ("3.1 ± 2.3", "10 ± 1", "13 ± 3", "2 ± 0"),
          "hybrid": ("0.36 ± 0.2", "27 ± 15", "20 ± 3", "6 ± 2")},
    "b": {"ibvs": ("0.35 ± 0.1", "76 ± 50", "90 ± 56", "16 ± 11"),
          "feedforward": ("2 ± 1.8", "28 ± 3", "33 ± 5", "4 ± 0"),
          "hybrid": ("0.2 ± 0.1", "54 ± 10", "57 ± 9", "12 ± 4")},
    "c": {"ibvs": ("0.2 ± 0.02", "92.7 ± 14.74", "82 ± 145", "19 ± 8"),
          "feedforward": ("1.0 ± 0.8", "20 ± 2.65", "32 ± 5", "5 ± 2"),
          "hybrid": ("0.3 ± 0.2", "37.3 ± 15.4", "35 ± 10", "7 ± 2")},
}
SOLVER = "solvers/paper.toml"
BACKENDS = {"sim": "simulator", "emulated": "emulated hand: the hardware drivers over emulated devices"}
FIG5 = "problems/fig5.toml"


@dataclass(frozen=True)
class Job:
    task: str
    path: str
    case: int  # 0-based
    method: str
    seed: int
    keep: bool = False  # return the whole RunResult (for Fig. 5)
    solver: str = SOLVER  # planner (name or preset) of feedforward and hybrid
    refine: bool = False  # feedforward and hybrid execute the CasADi-refined trajectory
    backend: str = "sim"  # sim, or emulated (the hardware drivers over the emulated rig)
    faults: str = "default"  # the simulator's fault set (vfopt.sim.faults.FaultPreset)


def run_job(job: Job) -> dict[str, Any]:
    """Plan (if needed) and run one method on one problem; the metrics (and the result for Fig. 5)."""
    from vfopt.commands.common import resolve_solver
    from vfopt.control import make_controller
    from vfopt.control.ibvs import IbvsParams
    from vfopt.errors import CommunicationError
    from vfopt.execution import run
    from vfopt.planning.base import Budget
    from vfopt.planning.registry import REGISTRY
    from vfopt.problem import load_problems
    from vfopt.sim import CameraSettings, SimHand
    from vfopt.sim.faults import fault_preset

    problem = load_problems(REPO / job.path)[job.case]
    plan = None
    if job.method not in ROLL_RULE:
        preset = REPO / job.solver
        solver, params, source = resolve_solver(str(preset) if preset.is_file() else job.solver, [])
        plan = REGISTRY.create(solver, source=source, **params).solve(problem, Budget(time_s=30.0))
        if not plan.success:
            return {"job": job, "status": f"no plan ({plan.status.value})", "error_cm": math.nan, "time_s": math.nan,
                    "path_cm": math.nan, "switches": math.nan, "plan_switches": None}
    trajectory = None
    if plan is not None and job.refine:
        from vfopt.optimize.refine import CasadiRefiner

        trajectory = CasadiRefiner().refine(problem, plan).trajectory  # the fallback is the timed plan
    if job.method in ROLL_RULE:
        controller = make_controller("ibvs", problem, ibvs=IbvsParams(roll_at=ROLL_RULE[job.method]))
    else:
        controller = make_controller(job.method, problem, plan=plan, trajectory=trajectory)
    if job.backend == "emulated":
        from vfopt.hardware.emulator.rig import make_emulated_hand

        hand: Any = make_emulated_hand(problem, fault_preset(job.faults), CameraSettings(), seed=job.seed)
    else:
        hand = SimHand(problem, fault_preset(job.faults), CameraSettings())
    started = time.perf_counter()
    try:
        result = run(controller, hand, problem, seed=job.seed)
    except CommunicationError as exc:  # an emulated device that never answered: count it, keep the table
        return {"job": job, "status": f"no hand ({exc})", "error_cm": math.nan, "time_s": math.nan,
                "path_cm": math.nan, "switches": math.nan, "plan_switches": None}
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
        "control_max_ms": result.stats.control_max_s * 1e3,
        "control_mean_ms": result.stats.control_mean_s * 1e3,
        "detect_mean_ms": result.stats.detect_mean_s * 1e3,
        "wall_s": time.perf_counter() - started,
        "steps": result.stats.steps,
        "counters": dict(result.stats.counters),
    }
    if job.keep:
        out["result"] = result
        out["plan"] = plan
    return out


def jobs(solver: str = SOLVER, refine: bool = False, backend: str = "sim", faults: str = "default") -> list[Job]:
    out = []
    for t, (key, _, path) in enumerate(TASKS):
        for case in range(5):
            for method, _ in METHODS + VARIANTS:
                out.append(Job(key, path, case, method, seed=100 * (t + 1) + case, solver=solver, refine=refine,
                               backend=backend, faults=faults))
    for method, _ in METHODS:
        out.append(Job("fig5", FIG5, 0, method, seed=5, keep=True, solver=solver, refine=refine, backend=backend,
                       faults=faults))
    return out


def mean_std(values: list[float]) -> str:
    finite = [v for v in values if math.isfinite(v)]
    if not finite:
        return "n/a"
    mean = statistics.fmean(finite)
    std = statistics.stdev(finite) if len(finite) > 1 else 0.0
    digits = 2 if abs(mean) < 10 else 1
    missing = f" ({len(values) - len(finite)} n/a)" if len(finite) < len(values) else ""
    return f"{mean:.{digits}f} ± {std:.{digits}f}{missing}"


def table(rows: list[dict[str, Any]], key: str, title: str) -> str:
    width = 24
    lines = [f"{key}. {title}", "", f"{'':26}" + "".join(f"{label:>{width + 16}}" for _, label in METRICS)]
    for method, label in METHODS + VARIANTS:
        mine = [r for r in rows if r["job"].task == key and r["job"].method == method]
        cells = []
        for (metric, _), paper in zip(METRICS, PAPER[key].get(method, ("-",) * len(METRICS))):
            cells.append(f"{mean_std([float(r[metric]) for r in mine]):>{width}} (paper {paper:>{9}})")
        lines.append(f"{label:26}" + "".join(f"{c:>{width + 16}}" for c in cells))
    reached = {m: sum(1 for r in rows if r["job"].task == key and r["job"].method == m and r["status"] == "reached")
               for m, _ in METHODS + VARIANTS}
    lines.append("reached the goal (of 5): " + ", ".join(f"{label} {reached[m]}" for m, label in METHODS + VARIANTS))
    return "\n".join(lines)


def orderings(rows: list[dict[str, Any]]) -> list[str]:
    def mean(method: str, metric: str) -> float:
        values = [float(r[metric]) for r in rows if r["job"].task == "c" and r["job"].method == method]
        finite = [v for v in values if math.isfinite(v)]
        return statistics.fmean(finite) if finite else math.nan

    checks = [
        ("task 3: hybrid mean accuracy <= 0.1 cm", mean("hybrid", "error_cm") <= 0.1),
        ("task 3: IBVS mean accuracy <= 0.1 cm", mean("ibvs", "error_cm") <= 0.1),
        ("task 3: feedforward visibly worse (mean error > 3 x the worse of hybrid and IBVS)",
         mean("feedforward", "error_cm") > 3 * max(mean("hybrid", "error_cm"), mean("ibvs", "error_cm"))),
        ("task 3: hybrid fewer switches than IBVS", mean("hybrid", "switches") < mean("ibvs", "switches")),
        ("task 3: hybrid shorter path than IBVS", mean("hybrid", "path_cm") < mean("ibvs", "path_cm")),
        ("beyond the paper, task 3: hybrid fewer switches than IBVS rolling at first fit",
         mean("hybrid", "switches") < mean("ibvs-first-fit", "switches")),
        ("beyond the paper, task 3: hybrid shorter path than IBVS rolling at first fit",
         mean("hybrid", "path_cm") < mean("ibvs-first-fit", "path_cm")),
    ]
    return [f"  {'holds' if ok else 'DOES NOT HOLD':>13}  {what}" for what, ok in checks]


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--workers", type=int, default=2, help="worker processes (default 2)")
    parser.add_argument("--out", default="out", help="directory for fig5_runs.png (default out)")
    parser.add_argument("--json", help="also write every run's numbers to this JSON file")
    parser.add_argument("--no-plot", action="store_true", help="skip Fig. 5")
    parser.add_argument(
        "--solver", default=SOLVER,
        help=f"planner of feedforward and hybrid, a name or preset (default {SOLVER}, the paper's settings)",
    )
    parser.add_argument("--refine", action="store_true",
                        help="feedforward and hybrid execute the plan refined by CasADi (the optimize extra)")
    parser.add_argument("--backend", choices=tuple(BACKENDS), default="sim",
                        help="sim (the simulator; default) or emulated (the hardware drivers over the emulated hand)")
    parser.add_argument("--faults", choices=("default", "none", "hardware"), default="default",
                        help="the simulator's fault set (default: default; hardware: calibrated to the paper's hand)")
    args = parser.parse_args(argv)
    from vfopt.bench.runner import progress_bar

    started = time.perf_counter()
    todo = jobs(args.solver, args.refine, args.backend, args.faults)
    rows: list[dict[str, Any]] = []
    bar = progress_bar(len(todo))
    with ProcessPoolExecutor(max_workers=max(1, args.workers)) as pool:
        for row in pool.map(run_job, todo):
            rows.append(row)
            bar(1)
    bar(None)
    table_rows = [r for r in rows if r["job"].task != "fig5"]
    where = BACKENDS[args.backend]
    print(f"TABLE II  PERFORMANCE METRICS FOR DIFFERENT TASKS ({where}; mean ± sample std over 5 pairs)")
    refined = ", refined (CasADi)" if args.refine else ""
    print(f"planner of feedforward and hybrid: {args.solver}{refined}; simulator faults: {args.faults}\n")
    for key, title, _ in TASKS:
        print(table(table_rows, key, title))
        print()
    print(f"Orderings (task 3, model error 2.0 cm believed, 2.5 cm true, {args.faults} faults):")
    print("\n".join(orderings(table_rows)))
    fig5 = [r for r in rows if r["job"].task == "fig5"]
    print("\nFig. 5 (start (7, 7, 0), goal (12, 12, 0)):")
    for r in fig5:
        print(f"  {r['job'].method:12} {r['status']:12} accuracy {r['error_cm']:.3f} cm, {r['time_s']:.1f} s, "
              f"path {r['path_cm']:.1f} cm, {r['switches']} switches")
    if not args.no_plot:
        suffix = "" if args.backend == "sim" else f"_{args.backend}"
        for written in (_plot_fig5(fig5, Path(args.out) / f"fig5_runs{suffix}.png", where),
                        _plot_table(table_rows, Path(args.out) / f"table2{suffix}.png", where)):
            if written is not None:
                print(f"  wrote {written}")
    control_max = max(r.get("control_max_ms", 0.0) for r in rows)
    control_mean = statistics.fmean(r.get("control_mean_ms", 0.0) for r in rows)
    detect = statistics.fmean(r.get("detect_mean_ms", 0.0) for r in rows if r.get("detect_mean_ms"))
    print(f"\nController step: mean {control_mean:.3f} ms, largest {control_max:.2f} ms (in the loop, GC and load "
          f"included); detection mean {detect:.2f} ms. benchmarks/control.py times them in isolation.")
    if args.backend == "emulated":
        totals: dict[str, int] = {}
        for r in rows:
            for name, value in r.get("counters", {}).items():
                totals[name] = totals.get(name, 0) + value
        steps = sum(r.get("steps", 0) for r in rows)
        print(f"Bus traffic over {steps} control periods: " + ", ".join(f"{k} {v}" for k, v in totals.items()))
    print(f"{len(rows)} runs in {time.perf_counter() - started:.1f} s with {args.workers} workers")
    if args.json:
        Path(args.json).parent.mkdir(parents=True, exist_ok=True)
        dump = [{k: (v.__dict__ if k == "job" else v) for k, v in r.items() if k not in ("result", "plan")}
                for r in rows]
        Path(args.json).write_text(json.dumps(dump, indent=1, default=str))
    return 0


def _plot_fig5(rows: list[dict[str, Any]], path: Path, where: str = "simulator") -> Path | None:
    try:
        from vfopt.plots.run import plot_runs
        from vfopt.problem import load_problem
    except ImportError:
        return None
    order = {m: i for i, (m, _) in enumerate(METHODS)}
    labels = dict(METHODS)
    rows = sorted(rows, key=lambda r: order[r["job"].method])
    problem = load_problem(REPO / FIG5)
    plan = next((r.get("plan") for r in rows if r.get("plan") is not None), None)
    runs = [(labels[r["job"].method], r["result"]) for r in rows if "result" in r]
    return plot_runs(runs, problem, path, plan=plan,
                     title=f"Fig. 5: object path from (7, 7, 0) to (12, 12, 0), cm ({where})")


def _plot_table(rows: list[dict[str, Any]], path: Path, where: str = "simulator") -> Path | None:
    """Table II as bars: one panel per metric, tasks along x, mean +- std per method, the paper's means as marks."""
    try:
        from vfopt.plots.common import figure_class, save_figure
    except ImportError:
        return None
    fig = figure_class()(figsize=(13, 3.6), layout="constrained")
    axes = fig.subplots(1, len(METRICS))
    methods = METHODS + VARIANTS
    width = 0.8 / len(methods)
    colours = ("tab:orange", "tab:gray", "tab:blue", "tab:olive")
    for ax, (metric, label) in zip(axes, METRICS):
        for i, ((method, name), colour) in enumerate(zip(methods, colours)):
            means, stds, papers = [], [], []
            for key, _, _ in TASKS:
                values = [float(r[metric]) for r in rows if r["job"].task == key and r["job"].method == method]
                finite = [v for v in values if math.isfinite(v)]
                means.append(statistics.fmean(finite) if finite else math.nan)
                stds.append(statistics.stdev(finite) if len(finite) > 1 else 0.0)
                paper = PAPER[key].get(method)
                papers.append(float(paper[METRICS.index((metric, label))].split("±")[0]) if paper else math.nan)
            x = [t + (i - (len(methods) - 1) / 2) * width for t in range(len(TASKS))]
            ax.bar(x, means, width, yerr=stds, color=colour, label=name, capsize=2)
            ax.plot(x, papers, "kD", markersize=4, label="paper (mean)" if i == 0 else None)
        ax.set_xticks(range(len(TASKS)), [f"task {t + 1}" for t in range(len(TASKS))])
        ax.set_title(label)
        if metric == "error_cm":
            ax.set_yscale("log")
        ax.grid(axis="y", alpha=0.3)
    handles, labels = axes[0].get_legend_handles_labels()
    fig.legend(handles, labels, loc="outside lower center", ncol=len(labels), fontsize=8)
    fig.suptitle(f"Table II ({where}): mean ± std over 5 pairs; diamonds: the paper's means (its hardware)")
    return save_figure(fig, path)


if __name__ == "__main__":
    raise SystemExit(main())
