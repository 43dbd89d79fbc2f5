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
from collections.abc import Callable, Iterator, Sequence

# Before anything imports numpy: its OpenBLAS starts a thread per core at import (about
# 55 ms of a 0.3 s `vfopt plan`), and nothing the command does is a large matrix product.
# A value the user set is kept.
os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

from vfopt.commands import COMMAND_MODULES
from vfopt.commands.common import EXIT_BAD_INPUT, EXIT_FAILED
from vfopt.commands.options import ERROR_PREFIX, ArgumentParser
from vfopt.errors import ConfigError, VfoptError

_VERBOSE_HELP = "log more (-vv for debug); before or after the subcommand"


def build_parser(argv: Sequence[str] | None = None) -> argparse.ArgumentParser:
    """The ``vfopt`` parser; given ``argv`` that names a subcommand, with only that one registered.

    Registering a subcommand imports its module (``hw`` imports the backends, ``run`` the
    controllers' options), so ``vfopt plan`` registers ``plan`` alone; without a subcommand
    (``vfopt``, ``vfopt --help``, a misspelt name) every one is, for the list and the
    suggestion.
    """
    parser = ArgumentParser(prog="vfopt", description="Plan and execute within-hand manipulation with a VF gripper.")
    parser.add_argument("-v", "--verbose", action="count", default=0, help=_VERBOSE_HELP)
    parser.add_argument("--version", action=_Version, nargs=0, help="show program's version number and exit")
    commands = parser.add_subparsers(dest="command", required=True, parser_class=ArgumentParser)
    named = _named_command(argv)
    for module in COMMAND_MODULES:
        if named is None or module.rpartition(".")[2] == named:
            importlib.import_module(module).register(commands)
    for sub in subparsers(parser):  # -v after the subcommand too: `vfopt plan ... -v`
        sub.add_argument("-v", "--verbose", dest="verbose_after", action="count", default=0, help=_VERBOSE_HELP)
    return parser


class _Version(argparse.Action):
    """``--version``: the installed distribution's version, read only when asked (importlib.metadata
    costs more to import than most commands take)."""

    def __call__(self, parser: argparse.ArgumentParser, *_: object) -> None:
        from vfopt import __version__

        print(f"vfopt {__version__}")  # to stdout, as argparse's own version action
        parser.exit()


def _named_command(argv: Sequence[str] | None) -> str | None:
    """The subcommand ``argv`` names (its first word that is not an option), if it is one of ours."""
    words = [w for w in (sys.argv[1:] if argv is None else argv) if not w.startswith("-")]
    names = {module.rpartition(".")[2] for module in COMMAND_MODULES}
    return words[0] if words and words[0] in names else None


def subparsers(parser: argparse.ArgumentParser) -> Iterator[argparse.ArgumentParser]:
    """Every subcommand's parser under ``parser``, depth first (``hw scan`` too)."""
    for action in parser._actions:
        if isinstance(action, argparse._SubParsersAction):
            for sub in dict.fromkeys(action.choices.values()):  # aliases map to the same parser
                yield sub
                yield from subparsers(sub)


def main(argv: Sequence[str] | None = None) -> int:
    """Run the command; the exit code (usage errors, --help and --version included: argparse's exit is caught)."""
    try:
        args = build_parser(sys.argv[1:] if argv is None else argv).parse_args(argv)
    except SystemExit as exc:
        return exc.code if isinstance(exc.code, int) else EXIT_BAD_INPUT
    args.verbose += getattr(args, "verbose_after", 0)
    logging.basicConfig(
        level=(logging.WARNING, logging.INFO, logging.DEBUG)[min(args.verbose, 2)],
        format="%(levelname)s %(name)s: %(message)s",
    )
    return guarded(lambda: args.handler(args))


def guarded(work: Callable[[], int]) -> int:
    """``work()``'s exit code, with vfopt's rules for what escapes it: a ConfigError is exit 2 and a
    VfoptError exit 1, each one line on stderr; Ctrl-C (or SIGTERM where mapped to it) 128 + the
    signal, one line; a closed stdout 1. No traceback. The experiment scripts use it too
    (:func:`run_script`)."""
    try:
        return int(work())
    except ConfigError as exc:
        print(f"{ERROR_PREFIX}{exc}", file=sys.stderr)
        return EXIT_BAD_INPUT
    except VfoptError as exc:
        print(f"{ERROR_PREFIX}{exc}", file=sys.stderr)
        return EXIT_FAILED
    except BrokenPipeError:
        return EXIT_FAILED
    except KeyboardInterrupt as exc:  # SIGINT; SIGTERM too while a hardware hand is open (it is left safe)
        detail = str(exc.args[0]) if exc.args and isinstance(exc.args[0], str) else ""
        print(f"vfopt: interrupted{': ' + detail if detail else ''}", file=sys.stderr)
        return 128 + int(getattr(exc, "signum", 2))


def run_script(main: Callable[[list[str] | None], int], argv: list[str] | None = None) -> int:
    """An experiment script's ``__main__``: its ``main(argv)`` under :func:`guarded`, so the scripts
    exit as the vfopt command does (usage errors already are one line: they use
    :class:`vfopt.commands.options.ArgumentParser`)."""
    try:
        return guarded(lambda: main(argv))
    except SystemExit as exc:
        return exc.code if isinstance(exc.code, int) else EXIT_BAD_INPUT


if __name__ == "__main__":
    raise SystemExit(main())
