"""``vfopt report``: regenerate a benchmark's tables, OMPL logs and plots from its JSON lines."""

from __future__ import annotations

import argparse

from vfopt.commands.common import EXIT_OK


def register(commands: argparse._SubParsersAction) -> None:
    report = commands.add_parser(
        "report", help="regenerate summary tables, OMPL logs and plots of a vfopt bench directory"
    )
    report.add_argument("directory", metavar="DIR", help="a directory written by vfopt bench --out")
    report.add_argument("--no-plots", action="store_true", help="skip the figures (no matplotlib needed)")
    report.set_defaults(handler=run)


def run(args: argparse.Namespace) -> int:
    from vfopt.bench.report import write_report

    report = write_report(args.directory, plots=not args.no_plots)
    print(f"{report.records} runs: wrote {report.summary_markdown}, {report.summary_csv}, "
          f"{len(report.logs)} OMPL logs" + (f", {len(report.plots)} plots" if report.plots else ""))
    return EXIT_OK
