"""``vfopt bench``: every solver on every problem, N runs each, in parallel processes or on a Dask cluster."""

from __future__ import annotations

import argparse
import signal
from pathlib import Path
from types import FrameType

from vfopt.commands.common import EXIT_BAD_INPUT, EXIT_OK, add_executor_arguments, executor_spec
from vfopt.commands.options import TIME_LIMIT, Integer, OutputPath, warn
from vfopt.errors import ConfigError

OUT_DIR = OutputPath(directory=True, what="directory")


def register(commands: argparse._SubParsersAction) -> None:
    bench = commands.add_parser(
        "bench",
        help="benchmark solvers on problem files; results, OMPL logs, tables and plots in --out",
        description="Run every solver on every problem N times in worker processes (or on a Dask cluster). "
        "Each finished run is appended to OUT/results.jsonl as it comes back; rerunning the same command "
        "resumes, skipping finished runs. See docs/bench.md and docs/cluster.md.",
    )
    bench.add_argument("problems", nargs="+", metavar="PROBLEMS",
                       help="problem files (single problems or [set] files) or directories of them")
    bench.add_argument("--solvers", required=True, metavar="A,B,...",
                       help="comma-separated solvers: NAME, NAME:KEY=VALUE[:KEY=VALUE...] or a preset file")
    bench.add_argument("--runs", type=Integer(1), default=1, help="runs per problem and solver (default 1)")
    bench.add_argument("--seed", type=Integer(0), default=0,
                       help="base seed; each run's seed derives from it (default 0)")
    add_executor_arguments(bench)
    bench.add_argument("--shard", metavar="K/N", help="run only the K-th of N parts of the runs (merge the parts "
                       "with vfopt report DIR1 ... DIRN --out MERGED)")
    bench.add_argument("--cases", metavar="A-B", help="only cases A to B (1-based, inclusive) of each problem file")
    bench.add_argument("--time-limit", type=TIME_LIMIT, default=10.0, help="time budget per run in s (default 10)")
    bench.add_argument("--out", metavar="DIR", type=OUT_DIR, help="output directory (created; resumed if it exists; "
                       "default results/NAME, NAME from the problem files' names)")
    bench.add_argument("--quiet", action="store_true", help="no progress bar and no summary on stdout")
    bench.add_argument("--no-plots", action="store_true", help="skip the figures (no matplotlib needed)")
    bench.set_defaults(handler=run)


def default_out(problems: list[str]) -> Path:
    """``results/NAME`` for a bench without ``--out``: NAME joins the problem files' (or folders') names."""
    names = [Path(p).stem or "problems" for p in problems]
    name = "-".join(dict.fromkeys(names))
    return Path("results") / (name if len(name) <= 60 else f"{name[:60]}-etc")


def _interrupt(signum: int, frame: FrameType | None) -> None:
    raise KeyboardInterrupt


def _interrupted(out: str) -> str:
    """What an interrupted benchmark kept, from the invocation it logged in bench.json."""
    from vfopt.bench.runner import read_meta
    from vfopt.bench.store import RESULTS_FILE

    last = (read_meta(out).get("invocations") or [{}])[-1]
    if not isinstance(last, dict) or not last.get("interrupted"):
        return ""
    return (f"{last.get('ran', 0)} of {last.get('total', '?')} runs written to {out}/{RESULTS_FILE} "
            "(and logged in bench.json); run the same command again to resume")


def run(args: argparse.Namespace) -> int:
    from vfopt.bench.config import check_picklable, load_cases, parse_solvers
    from vfopt.bench.executors import ExecutorKind, open_workers
    from vfopt.bench.partition import CaseRange, Shard
    from vfopt.bench.report import write_report
    from vfopt.bench.runner import BenchConfig, run_benchmark
    from vfopt.bench.store import describe_corrupt
    from vfopt.commands.report import require_plots

    if args.out is None:
        args.out = OUT_DIR.check(str(default_out(args.problems)))
    spec = executor_spec(args)
    if not args.no_plots:
        require_plots()  # before any run, not after them
    shard = Shard.parse(args.shard) if args.shard is not None else Shard()
    case_range = CaseRange.parse(args.cases) if args.cases is not None else None
    solvers = parse_solvers(args.solvers)  # unknown or unavailable: stops before any run
    if spec.kind is ExecutorKind.DASK or spec.jobs != 0:  # the solvers' factories travel to other processes
        check_picklable(solvers)
    config = BenchConfig(runs=args.runs, seed=args.seed, jobs=args.jobs, time_limit_s=args.time_limit, shard=shard)
    cases, failures = load_cases(args.problems)
    for failure in failures:
        warn(f"{failure.problem_file}: {failure.reason}; skipped")
    if case_range is not None:
        cases = case_range.select(cases)
    if not cases:
        raise ConfigError("no problem could be loaded; nothing to run", source="vfopt bench")
    previous = signal.signal(signal.SIGTERM, _interrupt)  # kill PID: stop as Ctrl-C does
    try:
        with open_workers(spec) as workers:
            if not args.quiet and spec.kind is ExecutorKind.DASK:
                dashboard = f"; dashboard {workers.dashboard_link}" if workers.dashboard_link else ""
                print(f"running on {workers.description}{dashboard}", flush=True)
            outcome = run_benchmark(cases, solvers, args.out, config, workers=workers,
                                    progress=False if args.quiet else None)
    except KeyboardInterrupt as exc:
        raise KeyboardInterrupt(_interrupted(args.out)) from exc
    finally:
        signal.signal(signal.SIGTERM, previous)
    if outcome.corrupt:
        warn(describe_corrupt(outcome.results_path, outcome.corrupt,
                              f"set aside in {outcome.results_path.name}.corrupt and run again"))
    report = write_report(args.out, plots=not args.no_plots)
    if not args.quiet:
        part = "" if shard.whole else f" of shard {shard}"
        print(
            f"{outcome.ran} runs{part} in {outcome.wall_s:.1f} s ({outcome.skipped} of {outcome.total} already done"
            f"{f', {outcome.crashed} crashed' if outcome.crashed else ''}); "
            f"{report.records} runs in {outcome.results_path}"
        )
        print(f"wrote {report.summary_markdown}, {report.summary_csv}, {len(report.logs)} OMPL logs in "
              f"{report.logs[0].parent if report.logs else '-'}"
              + (f", plots in {report.plots[0].parent}" if report.plots else ""))
    return EXIT_BAD_INPUT if failures else EXIT_OK
