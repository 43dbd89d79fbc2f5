"""Bad input, swept over every subcommand and experiment: exit 2, one line on stderr, no traceback,
nothing done (nothing on stdout).

The options are found by their type in the argparse tree (tests/surface.py), so a new command or
option is swept without editing this file:

- every number is a :class:`~vfopt.commands.options.Number` or :class:`~vfopt.commands.options.Integer`
  (a plain ``float`` would take ``inf`` and ``nan``), and refuses ``inf``, ``nan`` and values below
  its minimum;
- every option that names something the command writes is an
  :class:`~vfopt.commands.options.OutputPath`, and refuses an unwritable place, a parent that is a
  file, an unsupported suffix, a directory where a file is meant and a file where a directory is;
- a missing optional extra stops the command before the work, naming the extra.
"""

from __future__ import annotations

import argparse
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest
from sigint import default_sigint
from surface import EXPERIMENTS, FIG4, ROOT, Entry, base_argv, entries, entry_ids, invoke, is_one_line_bad_input

from vfopt.commands.options import Integer, Number, OutputPath

ENTRIES = entries()
OUTPUT_DESTS = {"out", "plot", "video", "json_out", "results"}
"""Dests that name what a command writes: they must be OutputPath, so the checks below apply."""


def options_of(kind: type) -> list[tuple[Entry, argparse.Action]]:
    return [(e, a) for e in ENTRIES for a in e.actions() if isinstance(a.type, kind)]


def _id(item: tuple[Entry, argparse.Action]) -> str:
    entry, action = item
    return f"{entry.name}:{(action.option_strings or [action.dest])[0]}"


def _with(entry: Entry, action: argparse.Action, value: str, tmp: Path) -> list[str]:
    """The valid invocation with ``action`` set to ``value`` (a positional replaced in place)."""
    argv = base_argv(entry, tmp)
    if action.option_strings:
        flag = action.option_strings[0]
        if flag in argv:
            i = argv.index(flag)
            return [*argv[:i], flag, value, *argv[i + 2:]]
        return [*argv, flag, value]
    positionals = [a for a in entry.actions() if not a.option_strings]
    index = positionals.index(action)
    return [*argv[:index], value, *argv[index + 1:]]


def test_the_sweep_finds_the_commands_and_the_experiments() -> None:
    names = {e.name for e in ENTRIES}
    assert {"plan", "run", "refine", "bench", "report", "solvers", "schema", "hw scan"} <= names
    assert {p.name for p in EXPERIMENTS} <= names and len(EXPERIMENTS) >= 5


@pytest.mark.parametrize("entry", ENTRIES, ids=entry_ids(ENTRIES))
def test_every_number_and_output_option_is_typed(entry: Entry) -> None:
    for action in entry.actions():
        flag = (action.option_strings or [action.dest])[0]
        assert action.type not in (float, int), (
            f"{entry.name} {flag}: a plain {action.type.__name__} takes inf, nan and any sign; "
            "use vfopt.commands.options.Number or Integer")
        if action.dest in OUTPUT_DESTS and action.help != argparse.SUPPRESS:
            assert isinstance(action.type, OutputPath), (
                f"{entry.name} {flag}: it names an output; make it an OutputPath so it is checked before the work")


@pytest.mark.parametrize("item", options_of(Number), ids=[_id(i) for i in options_of(Number)])
def test_numbers_refuse_inf_nan_and_out_of_range(item: tuple[Entry, argparse.Action], tmp_path: Path) -> None:
    entry, action = item
    values = ["inf", "nan", "-inf", "x"]
    if action.type.minimum is not None:
        values.append(str(action.type.minimum - 1))
    for value in values:
        outcome = invoke(entry, _with(entry, action, value, tmp_path))
        assert (why := is_one_line_bad_input(outcome)) is None, f"{entry.name} {action.option_strings} {value}: {why}"


@pytest.mark.parametrize("item", options_of(Integer), ids=[_id(i) for i in options_of(Integer)])
def test_integers_refuse_fractions_and_out_of_range(item: tuple[Entry, argparse.Action], tmp_path: Path) -> None:
    entry, action = item
    values = ["1.5", "x"]
    if action.type.minimum is not None:
        values.append(str(action.type.minimum - 1))
    for value in values:
        outcome = invoke(entry, _with(entry, action, value, tmp_path))
        assert (why := is_one_line_bad_input(outcome)) is None, f"{entry.name} {action.option_strings} {value}: {why}"


def _bad_outputs(kind: OutputPath, tmp: Path) -> dict[str, str]:
    suffix = kind.suffixes[0] if kind.suffixes else ""
    a_file = tmp / "a_file.txt"
    a_file.write_text("x")
    bad = {
        "unwritable place": f"/proc/vfopt-sweep/x{suffix}",
        "read-only place": f"/proc/sys/x{suffix}",
        "parent is a file": str(a_file / f"x{suffix}"),
    }
    if kind.directory:
        bad["an existing file"] = str(a_file)
    else:
        bad["an existing directory"] = str(tmp)
        if kind.suffixes:
            bad["unsupported suffix"] = str(tmp / "x.xyz")
    return bad


@pytest.mark.parametrize("item", options_of(OutputPath), ids=[_id(i) for i in options_of(OutputPath)])
def test_outputs_are_checked_before_the_work(item: tuple[Entry, argparse.Action], tmp_path: Path) -> None:
    entry, action = item
    for what, value in _bad_outputs(action.type, tmp_path).items():
        outcome = invoke(entry, _with(entry, action, value, tmp_path))
        why = is_one_line_bad_input(outcome)
        assert why is None, f"{entry.name} {(action.option_strings or [action.dest])[0]} on {what} ({value}): {why}"
        assert value in outcome.err or repr(value) in outcome.err, f"the message names the path: {outcome.err!r}"


@pytest.mark.skipif(os.geteuid() == 0, reason="root may write anywhere: permissions cannot be tested as root")
def test_an_output_without_permission_is_refused(tmp_path: Path) -> None:  # pragma: no cover - CI runs as a user
    locked = tmp_path / "locked"
    locked.mkdir()
    locked.chmod(0o500)
    plan = next(e for e in ENTRIES if e.name == "plan")
    outcome = invoke(plan, [FIG4, "--plot", str(locked / "x.png")])
    assert is_one_line_bad_input(outcome) is None and "Permission denied" in outcome.err


def test_plot_without_a_suffix_writes_and_names_the_png(tmp_path: Path) -> None:
    plan = next(e for e in ENTRIES if e.name == "plan")
    outcome = invoke(plan, [FIG4, "--plot", str(tmp_path / "fig")])
    assert outcome.code == 0, outcome.err
    assert f"wrote          {tmp_path / 'fig.png'}" in outcome.out and (tmp_path / "fig.png").exists()
    assert (tmp_path / "fig_hand.png").exists() and not (tmp_path / "fig").exists()


def test_a_write_that_fails_after_the_work_keeps_the_summary(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    import vfopt.plots

    def full_disk(*args: object, **kwargs: object) -> Path:
        raise OSError(28, "No space left on device", str(tmp_path / "x.png"))

    monkeypatch.setattr(vfopt.plots, "plot_finger_space", full_disk)
    plan = next(e for e in ENTRIES if e.name == "plan")
    outcome = invoke(plan, [FIG4, "--plot", str(tmp_path / "x.png"), "--json"])
    assert outcome.code == 2 and "No space left on device" in outcome.err and outcome.err.count("\n") == 1
    assert '"schema": "vfopt.plan/1"' in outcome.out  # the result first, then the failure


def test_time_limit_inf_is_refused_by_every_command_that_plans(tmp_path: Path) -> None:
    with_limit = [e for e in ENTRIES if any("--time-limit" in a.option_strings for a in e.actions())]
    assert {"plan", "run", "bench"} <= {e.name for e in with_limit}
    for entry in with_limit:
        action = next(a for a in entry.actions() if "--time-limit" in a.option_strings)
        outcome = invoke(entry, _with(entry, action, "inf", tmp_path))
        assert is_one_line_bad_input(outcome) is None, (entry.name, outcome)
        assert "--time-limit" in outcome.err and "finite" in outcome.err


# ---------------------------------------------------------------------------------------
# A missing optional extra: exit 2 before the work, naming it
# ---------------------------------------------------------------------------------------

_BLOCKED_RUN = """
import sys
for name in [m for m in sys.modules if m == {module!r} or m.startswith({module!r} + ".")]:
    del sys.modules[name]
sys.modules[{module!r}] = None
sys.argv = {argv!r}
if sys.argv[0] == "vfopt":
    from vfopt.cli import main
    raise SystemExit(main(sys.argv[1:]))
import runpy
runpy.run_path(sys.argv[0], run_name="__main__")
"""


def run_without(module: str, argv: list[str], cwd: Path) -> subprocess.CompletedProcess[str]:
    """``argv`` (``vfopt ...`` or an experiment script) in a fresh interpreter where ``module`` cannot be imported."""
    code = _BLOCKED_RUN.format(module=module, argv=argv)
    return subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120, cwd=cwd)


def _plot_cases(tmp: Path) -> list[tuple[str, list[str]]]:
    """Every output that needs an extra (OutputPath.needs), and every command that plots unless --no-plots."""
    cases = []
    for entry, action in options_of(OutputPath):
        for module, _extra in action.type.needs:
            suffix = action.type.suffixes[0] if action.type.suffixes else ""
            argv = _with(entry, action, str(tmp / f"out{suffix}"), tmp)
            cases.append((module, _argv0(entry) + argv))
    for entry in ENTRIES:
        if any("--no-plots" in a.option_strings for a in entry.actions()):
            cases.append(("matplotlib", _argv0(entry) + base_argv(entry, tmp)))
    return cases


def _argv0(entry: Entry) -> list[str]:
    if entry.name.endswith(".py"):
        return [str(ROOT / "experiments" / entry.name)]
    return ["vfopt", *entry.name.split()]


def test_a_missing_extra_stops_before_the_work_naming_it(tmp_path: Path) -> None:
    cases = _plot_cases(tmp_path)
    assert any(argv[:2] == ["vfopt", "plan"] for _, argv in cases) and any("table2.py" in argv[0] for _, argv in cases)
    for module, argv in cases:
        done = run_without(module, argv, tmp_path)
        shown = " ".join(argv)
        assert done.returncode == 2, f"{shown} without {module}: exit {done.returncode}: {done.stderr[-500:]}"
        assert "Traceback" not in done.stderr and done.stderr.count("\n") == 1, (shown, done.stderr)
        assert "pip install 'vfopt[" in done.stderr and module in done.stderr, (shown, done.stderr)
        assert done.stdout == "", (shown, done.stdout)
        assert not (tmp_path / "out" / "results.jsonl").exists() and not (tmp_path / "results").exists()


EXTRA_CASES = [
    ("cv2", ["vfopt", "run", str(ROOT / "problems" / "fig5.toml")]),
    ("casadi", ["vfopt", "plan", FIG4, "--refine"]),
    ("casadi", ["vfopt", "run", FIG4, "--refine"]),
    ("casadi", ["vfopt", "plan", FIG4, "--solver", "sequence-nlp"]),
    ("ompl", ["vfopt", "plan", FIG4, "--solver", "ompl-rrt"]),
    ("ompl", ["vfopt", "bench", FIG4, "--solvers", "ompl-est", "--no-plots", "--out", "b"]),
    ("cv2", [str(ROOT / "experiments" / "controller_sweep.py"), "--cases", "1"]),
]


@pytest.mark.parametrize(("module", "argv"), EXTRA_CASES, ids=[f"{m}:{' '.join(a[1:3])}" for m, a in EXTRA_CASES])
def test_solvers_and_backends_name_their_missing_extra(module: str, argv: list[str], tmp_path: Path) -> None:
    done = run_without(module, argv, tmp_path)
    assert done.returncode == 2 and done.stderr.count("\n") == 1 and "Traceback" not in done.stderr, done.stderr
    assert "pip install 'vfopt[" in done.stderr and done.stdout == ""
    assert not (tmp_path / "b" / "results.jsonl").exists()


# ---------------------------------------------------------------------------------------
# Ctrl-C: stop fast, one line, no traceback
# ---------------------------------------------------------------------------------------

SWALLOWED = pytest.mark.xfail(strict=False, reason=(
    "open: a Ctrl-C reaching compare_refinement.py in some CasADi phase (not IPOPT's iterations, not bonmin's "
    "branch and bound, both handled) is still swallowed now and then and the script runs on (1 of 3 full runs)"))
LONG_RUNS = [
    ["vfopt", "bench", str(ROOT / "problems" / "random100.toml"), "--solvers", "ompl-rrt", "--runs", "3",
     "--jobs", "2", "--no-plots"],
    # plans, refines (CasADi) and runs: 8.6 s on an idle 2-core machine (3.6 s with default faults, by now
    # too close to the 3 s the Ctrl-C waits)
    ["vfopt", "run", FIG4, "--refine", "--faults", "hardware", "--video", "VIDEO"],
    *[pytest.param([str(path)], marks=SWALLOWED) if path.stem == "compare_refinement" else [str(path)]
      for path in EXPERIMENTS if path.stem != "learn"],
]
LONGER = {"calibrate_faults": ["--pairs", "120", "--grid", "slip_bias=0.1,0.2,0.3"]}
"""Experiments whose default run now ends within the 6 s before the Ctrl-C (calibrate_faults: 5.3 s idle;
with a three-value grid 5.7 s, with 120 pairs too 18.8 s)."""


def _interrupt(argv: list[str], cwd: Path, after_s: float) -> tuple[subprocess.CompletedProcess[str], float | None]:
    """Run ``argv``, Ctrl-C its process group after ``after_s``; the result and the time it took to stop
    (None when it had ended by itself before the signal)."""
    command = [sys.executable, "-m", "vfopt", *argv[1:]] if argv[0] == "vfopt" else [sys.executable, *argv]
    proc = subprocess.Popen(command, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, cwd=cwd,
                            start_new_session=True,  # its own process group, as a terminal's Ctrl-C reaches
                            preexec_fn=default_sigint)
    time.sleep(after_s)
    if proc.poll() is not None:
        out, err = proc.communicate()
        return subprocess.CompletedProcess(command, proc.returncode, out, err), None
    sent = time.monotonic()
    os.killpg(proc.pid, signal.SIGINT)
    try:
        out, err = proc.communicate(timeout=30)
    except subprocess.TimeoutExpired:
        os.killpg(proc.pid, signal.SIGKILL)
        out, err = proc.communicate()
    return subprocess.CompletedProcess(command, proc.returncode, out, err), time.monotonic() - sent


@pytest.mark.slow
@pytest.mark.parametrize("argv", LONG_RUNS, ids=[" ".join(Path(a).name for a in getattr(argv, "values", [argv])[0][:2])
                                                 for argv in LONG_RUNS])
def test_ctrl_c_stops_fast_in_one_line(argv: list[str], tmp_path: Path) -> None:
    if argv[:2] == ["vfopt", "bench"]:
        argv = [*argv, "--out", str(tmp_path / "b")]
    if argv[0].endswith("compare_planners.py"):
        argv = [*argv, str(tmp_path / "cmp")]
    argv = [*argv, *LONGER.get(Path(argv[0]).stem, [])]
    argv = [str(tmp_path / "run.gif") if a == "VIDEO" else a for a in argv]
    after_s = 3.0 if argv[:2] == ["vfopt", "run"] else 6.0
    done, stop_s = _interrupt(argv, ROOT, after_s=after_s)
    assert stop_s is not None, f"{argv[0]} ended within {after_s} s, before its Ctrl-C: give it more work (LONGER)"
    assert "Traceback" not in done.stderr, done.stderr[-2000:]
    assert done.returncode == 130, (done.returncode, done.stderr[-1000:])
    assert stop_s < 10.0, f"took {stop_s:.1f} s to stop"
    lines = [line for line in done.stderr.splitlines() if not line.startswith("vfopt: ") or "interrupted" in line]
    assert [line for line in lines if "interrupted" in line], done.stderr


@pytest.mark.slow
def test_an_interrupted_bench_is_logged_and_resumes(tmp_path: Path) -> None:
    import json

    out = tmp_path / "b"
    argv = ["vfopt", "bench", str(ROOT / "problems" / "random100.toml"), "--solvers", "astar,ompl-rrt",
            "--jobs", "2", "--no-plots", "--out", str(out)]
    done, _ = _interrupt(argv, ROOT, after_s=12.0)
    assert done.returncode == 130 and "run the same command again to resume" in done.stderr, done.stderr
    meta = json.loads((out / "bench.json").read_text())
    last = meta["invocations"][-1]
    written = sum(1 for _ in (out / "results.jsonl").open())
    assert last["interrupted"] is True and last["ran"] == written > 0 and last["total"] == 200
