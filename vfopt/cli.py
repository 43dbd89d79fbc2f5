"""The ``vfopt`` command.

Exit codes (DESIGN.md): 0 success, 1 the task failed (no plan, goal not reached), 2 bad
input (one line on stderr naming the file, key and expected value; no traceback).
"""

from __future__ import annotations

import argparse
import importlib
import logging
import os
import sys
from collections.abc import Sequence

# Before anything imports numpy: its OpenBLAS starts a thread per core at import (about
# 55 ms of a 0.3 s `vfopt plan`), and nothing the command does is a large matrix product.
# A value the user set is kept.
os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

from vfopt.commands import COMMAND_MODULES
from vfopt.commands.common import EXIT_BAD_INPUT, EXIT_FAILED
from vfopt.errors import ConfigError, VfoptError


class _Parser(argparse.ArgumentParser):
    def error(self, message: str) -> None:  # type: ignore[override]
        self.exit(EXIT_BAD_INPUT, f"{self.prog}: error: {message}\n")


def build_parser() -> argparse.ArgumentParser:
    parser = _Parser(prog="vfopt", description="Plan and execute within-hand manipulation with a VF gripper.")
    parser.add_argument("-v", "--verbose", action="count", default=0, help="log more (-vv for debug)")
    commands = parser.add_subparsers(dest="command", required=True, parser_class=_Parser)
    for module in COMMAND_MODULES:
        importlib.import_module(module).register(commands)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    logging.basicConfig(
        level=(logging.WARNING, logging.INFO, logging.DEBUG)[min(args.verbose, 2)],
        format="%(levelname)s %(name)s: %(message)s",
    )
    try:
        return int(args.handler(args))
    except ConfigError as exc:
        print(f"vfopt: error: {exc}", file=sys.stderr)
        return EXIT_BAD_INPUT
    except VfoptError as exc:
        print(f"vfopt: error: {exc}", file=sys.stderr)
        return EXIT_FAILED
    except BrokenPipeError:
        return EXIT_FAILED
    except KeyboardInterrupt as exc:  # SIGINT; SIGTERM too while a hardware hand is open (it is left safe)
        print("vfopt: interrupted", file=sys.stderr)
        return 128 + int(getattr(exc, "signum", 2))


if __name__ == "__main__":
    raise SystemExit(main())
