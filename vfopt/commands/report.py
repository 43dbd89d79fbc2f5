"""``vfopt report``: regenerate a benchmark's tables, OMPL logs and plots from its JSON lines; merge shards."""

from __future__ import annotations

import argparse
import sys

from vfopt.commands.common import EXIT_BAD_INPUT, EXIT_OK


def register(commands: argparse._SubParsersAction) -> None:
    report = commands.add_parser(
        "report", help="regenerate summary tables, OMPL logs and plots of vfopt bench directories; merge shards",
        description="Regenerate the summary, OMPL logs and plots of a vfopt bench directory from its results.jsonl; "
        "with several directories (shards, machines) and --out, merge them first: a run found twice is kept "
        "once if both agree, and refused if they do not. See docs/bench.md.",
    )
    report.add_argument("directories", nargs="+", metavar="DIR", help="directories written by vfopt bench --out")
    report.add_argument("--out", metavar="MERGED", help="merge the directories into this new one, and report there")
    report.add_argument("--no-plots", action="store_true", help="skip the figures (no matplotlib needed)")
    report.set_defaults(handler=run)


def run(args: argparse.Namespace) -> int:
    from vfopt.bench.merge import merge_directories
    from vfopt.bench.report import write_report

    if args.out is None and len(args.directories) > 1:
        print(f"vfopt: error: expected --out MERGED to merge {len(args.directories)} directories, found none",
              file=sys.stderr)
        return EXIT_BAD_INPUT
    target = args.directories[0]
    if args.out is not None:
        merged = merge_directories(args.directories, args.out)
        for path, bad in merged.corrupt:
            print(f"vfopt: warning: {bad.describe(path)}; skipped", file=sys.stderr)
        print(f"merged {len(args.directories)} directories into {merged.results_path}: {merged.records} runs"
              + (f" ({merged.duplicates} found twice, agreeing, kept once)" if merged.duplicates else ""))
        target = args.out
    report = write_report(target, plots=not args.no_plots)
    print(f"{report.records} runs: wrote {report.summary_markdown}, {report.summary_csv}, "
          f"{len(report.logs)} OMPL logs" + (f", {len(report.plots)} plots" if report.plots else ""))
    return EXIT_OK
