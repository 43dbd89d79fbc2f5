"""Every command line a user touches, found rather than listed: the vfopt subcommands (from the
argparse tree) and the experiment scripts (experiments/*.py, their parsers caught as they parse).

The sweeps of ``test_cli_sweep.py`` and ``test_json_contract.py`` run over :func:`entries`, so a new
subcommand, experiment or option is covered without editing them. A positional or required option
needs a sample value (:data:`SAMPLES`, by its dest): a new one fails the sweep until it has one.
"""

from __future__ import annotations

import argparse
import contextlib
import importlib.util
import io
import json
import signal
import sys
from collections.abc import Callable, Iterator
from dataclasses import dataclass
from pathlib import Path
from types import ModuleType
from typing import Any

ROOT = Path(__file__).resolve().parents[1]
FIG4 = str(ROOT / "problems" / "fig4.toml")
FIG5 = str(ROOT / "problems" / "fig5.toml")
EXPERIMENTS = sorted((ROOT / "experiments").glob("*.py"))


@dataclass(frozen=True)
class Entry:
    """One command line: its name (``plan``, ``hw scan``, ``table2.py``), its parser, how to call it."""

    name: str
    parser: argparse.ArgumentParser
    call: Callable[[list[str]], int]

    def actions(self) -> list[argparse.Action]:
        return [a for a in self.parser._actions if not isinstance(a, argparse._HelpAction | argparse._VersionAction)]


@dataclass(frozen=True)
class Outcome:
    code: int
    out: str
    err: str


class _Captured(Exception):
    def __init__(self, parser: argparse.ArgumentParser) -> None:
        self.parser = parser


def load_experiment(path: Path) -> ModuleType:
    spec = importlib.util.spec_from_file_location(f"experiment_{path.stem}", path)
    assert spec is not None and spec.loader is not None
    if spec.name in sys.modules:
        return sys.modules[spec.name]
    module = importlib.util.module_from_spec(spec)
    sys.modules[spec.name] = module  # dataclasses look their module up there
    spec.loader.exec_module(module)
    return module


def experiment_parser(module: ModuleType) -> argparse.ArgumentParser:
    """The parser ``module.main`` builds, caught at its ``parse_args`` (nothing after it runs)."""
    original = argparse.ArgumentParser.parse_args

    def catch(self: argparse.ArgumentParser, *args: Any, **kwargs: Any) -> Any:
        raise _Captured(self)

    argparse.ArgumentParser.parse_args = catch  # type: ignore[method-assign]
    try:
        module.main([])
    except _Captured as caught:
        return caught.parser
    finally:
        argparse.ArgumentParser.parse_args = original  # type: ignore[method-assign]
    raise AssertionError(f"{module.__name__}.main never parsed its arguments")


def _script_call(module: ModuleType) -> Callable[[list[str]], int]:
    from vfopt.cli import run_script

    return lambda argv: run_script(module.main, argv)


def entries() -> list[Entry]:
    """Every leaf subcommand of ``vfopt``, then every experiment script."""
    from vfopt.cli import build_parser, main, subparsers

    out = []
    for parser in subparsers(build_parser()):
        if any(isinstance(a, argparse._SubParsersAction) for a in parser._actions):
            continue  # `vfopt hw` itself: its subcommands are the entries
        words = parser.prog.split()[1:]
        out.append(Entry(" ".join(words), parser, lambda argv, words=words: main([*words, *argv])))
    for path in EXPERIMENTS:
        module = load_experiment(path)
        out.append(Entry(path.name, experiment_parser(module), _script_call(module)))
    return out


def entry_ids(items: list[Any]) -> list[str]:
    return [getattr(item, "name", str(item)) for item in items]


# ---------------------------------------------------------------------------------------
# Sample values for positionals and required options, by dest
# ---------------------------------------------------------------------------------------


def samples(tmp: Path) -> dict[str, list[str]]:
    """A valid value for every positional or required option the commands have, by dest."""
    plan = tmp / "plan.json"
    if not plan.exists():
        from vfopt.cli import main

        with contextlib.redirect_stdout(io.StringIO()) as out:
            assert main(["plan", FIG4, "--json"]) == 0
        plan.write_text(out.getvalue())
    bench = tmp / "bench"
    if not (bench / "results.jsonl").exists():
        from vfopt.cli import main

        with contextlib.redirect_stdout(io.StringIO()):
            assert main(["bench", FIG4, "--solvers", "astar", "--jobs", "0", "--out", str(bench), "--no-plots",
                         "--quiet"]) == 0
    return {
        "problem": [FIG4],
        "problems": [FIG4],
        "plan": [str(plan)],
        "directory": [str(bench)],
        "directories": [str(bench)],
        "results": [str(tmp / "results")],
        "solvers": ["astar"],
        "out": [str(tmp / "out")],
        "deg": ["2"],
        "name": ["run"],
    }


def base_argv(entry: Entry, tmp: Path) -> list[str]:
    """A valid invocation of ``entry``: its positionals and required options, from :func:`samples`."""
    known = samples(tmp)
    positionals: list[str] = []
    options: list[str] = []
    for action in entry.actions():
        required = not action.option_strings or action.required
        if not required or isinstance(action, argparse._SubParsersAction):
            continue
        if action.choices is not None and action.dest not in known:
            value = [str(next(iter(action.choices)))]
        else:
            assert action.dest in known, (
                f"{entry.name}: add a sample value for {action.dest!r} to samples() in tests/surface.py")
            value = known[action.dest]
        if action.option_strings:
            options += [action.option_strings[0], *value]
        else:
            positionals += value
    return [*positionals, *options]


# ---------------------------------------------------------------------------------------
# Running one invocation in this process, bounded in time
# ---------------------------------------------------------------------------------------


class Deadline(Exception):
    pass


@contextlib.contextmanager
def deadline(seconds: int) -> Iterator[None]:
    """Raise :class:`Deadline` in this (main) thread after ``seconds``: an invocation that should have
    stopped at its arguments but went on to work fails the test instead of hanging it."""

    def expire(signum: int, frame: Any) -> None:
        raise Deadline(f"still running after {seconds} s")

    previous = signal.signal(signal.SIGALRM, expire)
    signal.alarm(seconds)
    try:
        yield
    finally:
        signal.alarm(0)
        signal.signal(signal.SIGALRM, previous)


def invoke(entry: Entry, argv: list[str], seconds: int = 60) -> Outcome:
    """``entry`` with ``argv`` in this process: exit code, stdout, stderr."""
    out, err = io.StringIO(), io.StringIO()
    with deadline(seconds), contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
        code = entry.call(argv)
    return Outcome(code, out.getvalue(), err.getvalue())


def is_one_line_bad_input(outcome: Outcome) -> str | None:
    """Why ``outcome`` is not exit 2 with one ``vfopt: error:`` line, nothing on stdout, no traceback."""
    if outcome.code != 2:
        return f"exit {outcome.code}, expected 2 (stderr: {outcome.err[-300:]!r})"
    if "Traceback" in outcome.err:
        return f"a traceback: {outcome.err[-500:]}"
    lines = [line for line in outcome.err.splitlines() if not line.startswith("vfopt: warning: ")]
    if len(lines) != 1 or not lines[0].startswith("vfopt: error: "):
        return f"expected one 'vfopt: error:' line on stderr, found {outcome.err!r}"
    if outcome.out:
        return f"expected nothing on stdout (no work done), found {outcome.out[:200]!r}"
    return None


def json_document(text: str) -> Any:
    return json.loads(text)


def python() -> str:
    return sys.executable
