"""Compare every planner on the benchmark sets and write a short report with plots.

Run from the repository root::

    .venv/bin/python experiments/compare_planners.py results/compare            # everything (minutes)
    .venv/bin/python experiments/compare_planners.py results/quick --max-cases 10 --runs 2

Planners: the A* family (astar, astar-smooth, wastar, wastar-smooth), the OMPL planners
that are available (ompl-rrt, ompl-kpiece1, ompl-est) and every other registered and
available solver (the optimization planners sequence-nlp and minlp when CasADi is
installed). Problem sets: the paper's tasks (fig4, fig5, table2_task1..3), random100,
hard and problems/infeasible/. Deterministic planners (no seed parameter) run once per
problem, seeded ones ``--runs`` times with per-run seeds derived from ``--seed``.

Everything goes through the benchmark harness (vfopt.bench), so RESULTS_DIR is a normal
``vfopt bench`` directory (results.jsonl, ompl/*.log, summary.md/csv, plots/) and a
rerun resumes. The script then writes RESULTS_DIR/report.md: which planner wins on what,
with the numbers, and the figures. It measures and reports; it asserts nothing.

Comparable cost: solvers report costs in their own units (A* and OMPL: the lattice cost of
eqs. (5)-(6); the optimization planners: their NLP objective), so the report compares
plans by the lattice cost recomputed from each plan's actions, slides x 1 mm + rolls x
(2 l + gamma_rotate) = 0.95 m with the paper's constants, next to the optimum (astar's).
"""

from __future__ import annotations

import argparse
import math
import statistics
import sys
import time
from collections import defaultdict
from pathlib import Path

REPO = Path(__file__).resolve().parent.parent
if str(REPO) not in sys.path:  # run as a script from anywhere, without installing
    sys.path.insert(0, str(REPO))

from vfopt.bench.config import ProblemCase, SolverConfig, load_cases, parse_solvers  # noqa: E402
from vfopt.bench.records import RunRecord  # noqa: E402
from vfopt.bench.report import write_report  # noqa: E402
from vfopt.bench.runner import BenchConfig, run_benchmark  # noqa: E402
from vfopt.bench.store import ResultStore  # noqa: E402
from vfopt.bench.summary import ALL_PROBLEMS, GroupSummary, Summarizer  # noqa: E402
from vfopt.planning.registry import REGISTRY  # noqa: E402

ASTAR = ("astar", "astar-smooth", "wastar", "wastar-smooth")
OMPL = ("ompl-rrt", "ompl-kpiece1", "ompl-est")
SETS = (
    "problems/fig4.toml",
    "problems/fig5.toml",
    "problems/table2_task1.toml",
    "problems/table2_task2.toml",
    "problems/table2_task3.toml",
    "problems/random100.toml",
    "problems/hard.toml",
    "problems/infeasible",
)
SLIDE_COST_M, ROLL_COST_M = 0.001, 0.95
OPTIMUM = "astar"


def lattice_cost(r: RunRecord) -> float | None:
    if r.actions is None or r.rotations is None:
        return None
    return (r.actions - r.rotations) * SLIDE_COST_M + r.rotations * ROLL_COST_M


def choose_solvers(only: str | None) -> list[str]:
    if only:
        return [s.strip() for s in only.split(",") if s.strip()]
    names = [n for n in (*ASTAR, *OMPL) if n in REGISTRY.names()]
    names += [n for n in REGISTRY.names() if n not in names and not n.startswith("ompl-")]
    return [n for n in names if REGISTRY.spec(n).available() is None]


def main(argv: list[str] | None = None) -> int:
    from vfopt.commands.options import TIME_LIMIT, ArgumentParser, Integer, OutputPath, warn
    from vfopt.commands.report import require_plots

    parser = ArgumentParser(prog="compare_planners.py", description=__doc__.split("\n\n")[0])
    parser.add_argument("results", type=OutputPath(directory=True, what="directory"),
                        help="output directory (a vfopt bench directory; resumed if it exists)")
    parser.add_argument("--runs", type=Integer(1), default=3,
                        help="runs of each seeded planner per problem (default 3)")
    parser.add_argument("--seed", type=Integer(0), default=0, help="base seed (default 0)")
    parser.add_argument("--jobs", type=Integer(0), default=None, help="worker processes (default: CPUs)")
    parser.add_argument("--time-limit", type=TIME_LIMIT, default=10.0, help="per run, s (default 10)")
    parser.add_argument("--max-cases", type=Integer(1), default=None, help="only the first N cases of each set file")
    parser.add_argument("--solvers", default=None, help="comma-separated solvers instead of all available")
    parser.add_argument("--no-plots", action="store_true", help="skip the figures (no matplotlib needed)")
    args = parser.parse_args(argv)
    if not args.no_plots:
        require_plots()  # before the runs, not after them

    out = Path(args.results)
    cases, failures = load_cases([REPO / s for s in SETS])
    for failure in failures:
        warn(f"{failure.problem_file}: {failure.reason}; skipped")
    cases = _as_sets(cases)
    if args.max_cases is not None:
        cases = [c for c in cases if c.case <= args.max_cases]
    solvers = parse_solvers(choose_solvers(args.solvers))
    deterministic = [s for s in solvers if not s.seeded]
    seeded = [s for s in solvers if s.seeded]
    jobs = {} if args.jobs is None else {"jobs": args.jobs}
    started = time.perf_counter()
    for group, runs in ((deterministic, 1), (seeded, args.runs)):
        if group:
            config = BenchConfig(runs=runs, seed=args.seed, time_limit_s=args.time_limit, **jobs)
            outcome = run_benchmark(cases, group, out, config)
            print(f"{', '.join(s.label for s in group)}: {outcome.ran} runs in {outcome.wall_s:.1f} s "
                  f"({outcome.skipped} already done)")
    report = write_report(out, plots=not args.no_plots)
    text = comparison(out, solvers, time.perf_counter() - started, args)
    (out / "report.md").write_text(text, encoding="utf-8")
    print(f"{report.records} runs; wrote {out / 'report.md'}, {report.summary_markdown}")
    return 0


def _as_sets(cases: list[ProblemCase]) -> list[ProblemCase]:
    """Paths relative to the repository; the files of a directory set become its cases 1, 2, ..."""
    out: list[ProblemCase] = []
    counters: dict[str, int] = defaultdict(int)
    directories = {_relative(str(REPO / s)) for s in SETS if (REPO / s).is_dir()}
    for c in cases:
        file = _relative(c.problem_file)
        parent = str(Path(file).parent)
        if parent in directories:
            counters[parent] += 1
            out.append(ProblemCase(parent, counters[parent], c.problem))
        else:
            out.append(ProblemCase(file, c.case, c.problem))
    return out


def _relative(path: str) -> str:
    p = Path(path)
    try:
        return str(p.resolve().relative_to(REPO))
    except ValueError:
        return path


# ---------------------------------------------------------------------------------------
# The report
# ---------------------------------------------------------------------------------------


def comparison(out: Path, solvers: list[SolverConfig], elapsed_s: float, args: argparse.Namespace) -> str:
    labels = [s.label for s in solvers]
    summarizer = Summarizer(labels, [_relative(str(REPO / s)) for s in SETS])
    by_problem: dict[tuple[str, int], dict[str, list[RunRecord]]] = defaultdict(lambda: defaultdict(list))
    current = {(s.label, s.params_json) for s in solvers}
    for record in ResultStore.in_directory(out).records():
        if (record.solver, record.key.params_json) not in current:
            continue  # another solver, or runs made before a solver's defaults changed
        summarizer.add(record)
        by_problem[(record.key.problem_file, record.key.case)][record.solver].append(record)
    groups = summarizer.groups()
    lines = [
        "# Planner comparison",
        "",
        f"Solvers: {', '.join(f'`{s}`' for s in labels)}. Seeded planners: {args.runs} runs per problem "
        f"(base seed {args.seed}); time limit {args.time_limit} s per run"
        + (f"; first {args.max_cases} cases of each set" if args.max_cases else "") + ".",
        f"Wall time of this invocation: {elapsed_s:.0f} s. Full tables: [summary.md](summary.md); "
        "OMPL logs: `ompl/` (`ompl_benchmark_statistics.py ompl/*.log`).",
        "",
        "Cost below is the lattice cost recomputed from each plan's actions (slides x 1 mm + rolls x 0.95 m), "
        "comparable across planner families; `x opt` is its median ratio to astar's optimal cost on the same "
        "problems. Times are wall times of `Planner.solve`.",
        "",
    ]
    files = summarizer.problem_files()
    for file in [*files, ALL_PROBLEMS] if len(files) > 1 else files:
        rows = [g for g in groups if g.problem_file == file]
        if not rows:
            continue
        lines += [f"## {Path(file).stem if file != ALL_PROBLEMS else 'all problems'}", ""]
        lines += _table(rows, by_problem, file)
        lines += ["", *_verdicts(rows, by_problem, file), ""]
    lines += ["## Figures", ""]
    for name, title in (("success", "success rate"), ("time", "planning time"),
                        ("path_length", "object path length"), ("switches", "friction switches")):
        if (out / "plots" / f"{name}.png").exists():
            lines += [f"![{title}](plots/{name}.png)", ""]
    return "\n".join(lines) + "\n"


def _cost_ratios(by_problem: dict[tuple[str, int], dict[str, list[RunRecord]]], file: str, solver: str) -> list[float]:
    ratios = []
    for (problem_file, _case), solvers in by_problem.items():
        if file not in (ALL_PROBLEMS, problem_file):
            continue
        best = [lattice_cost(r) for r in solvers.get(OPTIMUM, []) if r.success]
        if not best or best[0] is None or best[0] <= 0:
            continue
        for r in solvers.get(solver, []):
            cost = lattice_cost(r)
            if r.success and cost is not None:
                ratios.append(cost / best[0])
    return ratios


def _table(rows: list[GroupSummary], by_problem: dict[tuple[str, int], dict[str, list[RunRecord]]],
           file: str) -> list[str]:
    out = ["| solver | runs | success | time ms, median [IQR] | x opt (median, max) | path cm | switches | rolls |",
           "|---|---:|---:|---:|---:|---:|---:|---:|"]
    for g in rows:
        t, p, s, r = (g.stat(m) for m in ("time", "path_length", "switches", "rotations"))
        ratios = _cost_ratios(by_problem, file, g.solver)
        ratio = f"{statistics.median(ratios):.3f}, {max(ratios):.3f}" if ratios else "-"
        out.append(
            f"| `{g.solver}` | {g.runs} | {_pct(g.success_rate)} | {_ms(t.median)} [{_ms(t.q1)}, {_ms(t.q3)}]"
            f" | {ratio} | {_num(p.median * 100)} | {_num(s.median, 1)} | {_num(r.median, 1)} |"
        )
    return out


def _verdicts(rows: list[GroupSummary], by_problem: dict[tuple[str, int], dict[str, list[RunRecord]]],
              file: str) -> list[str]:
    """Who wins on what, in words, with the numbers."""
    best_rate = max(g.success_rate for g in rows)
    if best_rate == 0:
        statuses = "; ".join(f"`{g.solver}` " + ", ".join(f"{k} {v}" for k, v in g.statuses) for g in rows)
        fastest = min(rows, key=lambda g: g.stat("time").median)
        return [f"No planner found a plan (as expected for infeasible cases): {statuses}. "
                f"Quickest to say so: `{fastest.solver}` (median {_ms(fastest.stat('time').median)} ms)."]
    winners = [g for g in rows if g.success_rate == best_rate]
    out = [f"- Success: {', '.join(f'`{g.solver}`' for g in winners)} solved {_pct(best_rate)} of runs"
           + (f"; lowest: `{min(rows, key=lambda g: g.success_rate).solver}` "
              f"{_pct(min(g.success_rate for g in rows))}." if len(winners) < len(rows) else ".")
           + (" Below, winners among these." if len(winners) < len(rows) else "")]

    def best(metric: str, label: str, fmt: str, scale: float = 1.0) -> None:
        candidates = [g for g in winners if g.stat(metric).n]
        if not candidates:
            return
        top = min(candidates, key=lambda g: g.stat(metric).median)
        others = sorted(candidates, key=lambda g: g.stat(metric).median)[1:3]
        rest = ", ".join(f"`{g.solver}` {format(g.stat(metric).median * scale, fmt)}" for g in others)
        out.append(f"- {label}: `{top.solver}` (median {format(top.stat(metric).median * scale, fmt)}"
                   + (f"; next {rest}" if rest else "") + ").")

    best("time", "Fastest (ms)", ".2f", 1e3)
    ratios = {g.solver: _cost_ratios(by_problem, file, g.solver) for g in winners}
    ranked = sorted((statistics.median(v), s) for s, v in ratios.items() if v)
    if ranked:
        optimal = [s for m, s in ranked if m <= 1.0 + 1e-9]
        worst = ranked[-1]
        text = (f"- Cheapest plans: {', '.join(f'`{s}`' for s in optimal) or f'`{ranked[0][1]}`'} "
                f"(median {ranked[0][0]:.3f} x the optimum)")
        if worst[0] > 1.0 + 1e-9:
            text += f"; most expensive `{worst[1]}` ({worst[0]:.3f} x)"
        out.append(text + ".")
    best("path_length", "Shortest object paths (cm)", ".2f", 100)
    best("switches", "Fewest friction switches", ".1f")
    if len(winners) < len(rows):
        notes = []
        for metric, label, scale, fmt in (("path_length", "shortest paths", 100, ".2f"),
                                          ("switches", "fewest switches", 1, ".1f")):
            top = min((g for g in rows if g.stat(metric).n), key=lambda g: g.stat(metric).median, default=None)
            if top is not None and top not in winners:
                notes.append(f"{label} `{top.solver}` ({format(top.stat(metric).median * scale, fmt)}, "
                             f"{_pct(top.success_rate)} solved)")
        if notes:
            out.append("- Counting every planner on the runs it solved: " + "; ".join(notes) + ".")
    rolls = {g.solver: g.stat("rotations").median for g in winners if g.stat("rotations").n}
    if rolls and max(rolls.values()) > min(rolls.values()):
        extra = ", ".join(f"`{s}` {v:.1f}" for s, v in rolls.items() if v > min(rolls.values()))
        out.append(f"- Extra rolls (median, against {min(rolls.values()):.1f}): {extra}.")
    return out


def _pct(rate: float) -> str:
    """A success rate; never rounded up to 100 % (or down to 0 %)."""
    if not math.isfinite(rate):
        return "-"
    if 0.0 < rate < 0.995 or rate <= 0.0 or rate >= 1.0:
        return f"{100 * rate:.0f} %" if rate >= 0.005 or rate <= 0.0 else f"{100 * rate:.1f} %"
    return f"{100 * rate:.1f} %"


def _ms(x: float) -> str:
    return "-" if not math.isfinite(x) else f"{x * 1e3:.2f}"


def _num(x: float, digits: int = 2) -> str:
    return "-" if not math.isfinite(x) else f"{x:.{digits}f}"


if __name__ == "__main__":
    from vfopt.cli import run_script

    raise SystemExit(run_script(main))
