"""``vfopt report``: regenerate a benchmark's tables, OMPL logs and plots from its JSON lines; merge shards."""

from __future__ import annotations

import argparse

from vfopt.commands.common import EXIT_OK
from vfopt.commands.options import PLOT_NEEDS, OutputPath, missing_extra, warn
from vfopt.errors import ConfigError


def register(commands: argparse._SubParsersAction) -> None:
    report = commands.add_parser(
        "report", help="regenerate summary tables, OMPL logs and plots of vfopt bench directories; merge shards",
        description="Regenerate the summary, OMPL logs and plots of a vfopt bench directory from its results.jsonl; "
        "with several directories (shards, machines) and --out, merge them first: a run found twice is kept "
        "once if both agree, and refused if they do not. See docs/bench.md.",
    )
    report.add_argument("directories", nargs="+", metavar="DIR", help="directories written by vfopt bench --out")
    report.add_argument("--out", metavar="MERGED", type=OutputPath(directory=True, what="directory"),
                        help="merge the directories into this new one, and report there")
    report.add_argument("--no-plots", action="store_true", help="skip the figures (no matplotlib needed)")
    report.set_defaults(handler=run)


def run(args: argparse.Namespace) -> int:
    from collections import defaultdict

    from vfopt.bench.merge import merge_directories
    from vfopt.bench.report import write_report
    from vfopt.bench.store import describe_corrupt

    if args.out is None and len(args.directories) > 1:
        raise ConfigError(f"expected --out MERGED to merge {len(args.directories)} directories, found none",
                          source="vfopt report")
    if not args.no_plots:
        require_plots()
    target = args.directories[0]
    if args.out is not None:
        merged = merge_directories(args.directories, args.out)
        by_file = defaultdict(list)
        for path, bad in merged.corrupt:
            by_file[path].append(bad)
        for path, lines in by_file.items():
            warn(describe_corrupt(path, lines, "skipped"))
        print(f"merged {len(args.directories)} directories into {merged.results_path}: {merged.records} runs"
              + (f" ({merged.duplicates} found twice, agreeing, kept once)" if merged.duplicates else ""))
        target = args.out
    report = write_report(target, plots=not args.no_plots)
    if report.skipped and report.results is not None:
        warn(describe_corrupt(report.results, report.skipped, "skipped, not counted"))
    print(f"{report.records} runs: wrote {report.summary_markdown}, {report.summary_csv}, "
          f"{len(report.logs)} OMPL logs" + (f", {len(report.plots)} plots" if report.plots else ""))
    return EXIT_OK


def require_plots() -> None:
    """Without --no-plots the figures need matplotlib: say so before any work (exit 2)."""
    why = missing_extra(PLOT_NEEDS)
    if why is not None:
        raise ConfigError(f"the figures {why} (or pass --no-plots)", source="--no-plots")
