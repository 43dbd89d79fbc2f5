"""``vfopt bench`` and ``vfopt report`` end to end: outputs, Ctrl-C and resume, bad input."""

from __future__ import annotations

import json
import os
import signal
import sqlite3
import subprocess
import sys
import time
from pathlib import Path

import pytest
from sigint import default_sigint

from vfopt.bench.records import RunStatus
from vfopt.bench.store import ResultStore
from vfopt.cli import main
from vfopt.planning.registry import REGISTRY, SolverSpec
from vfopt.problem import Problem

ROOT = Path(__file__).resolve().parents[2]
VFOPT = [sys.executable, "-m", "vfopt"]
TASKS = [str(ROOT / "problems" / "table2_task1.toml"), str(ROOT / "problems" / "table2_task2.toml")]


def bench(*args: str, **kwargs: object) -> subprocess.CompletedProcess[str]:
    return subprocess.run([*VFOPT, "bench", *args], capture_output=True, text=True, cwd=ROOT, timeout=120,
                          **kwargs)  # type: ignore[call-overload]


def outcomes(directory: Path) -> dict[tuple[object, ...], tuple[object, ...]]:
    """What a run found, by key; a run that ended on its time budget (an OMPL planner's
    approximate solution) only by its status, since how far it got depends on the machine's load."""
    return {
        (r.key.problem_file, r.key.case, r.solver, r.key.run, r.key.seed): (
            (r.status, r.cost, r.actions, r.switches, r.rotations, r.expansions, r.generated, r.path_length_m)
            if r.status is RunStatus.EXACT else (r.status,)
        )
        for r in ResultStore.in_directory(directory).records()
    }


@pytest.mark.ompl
def test_bench_writes_json_lines_ompl_logs_tables_and_plots(tmp_path: Path) -> None:
    tools = pytest.importorskip("ompl.tools")
    problems = tmp_path / "random6.toml"
    problems.write_text('name = "random6"\n[set]\ncount = 6\nseed = 100\norientation = "different"\n',
                        encoding="utf-8")
    out = tmp_path / "out"
    done = bench(str(problems), "--solvers", "astar,wastar-smooth,ompl-kpiece1", "--runs", "1", "--jobs", "2",
                 "--out", str(out))
    assert done.returncode == 0, done.stderr
    assert "18 runs in" in done.stdout and "(0 of 18 already done)" in done.stdout
    lines = (out / "results.jsonl").read_text(encoding="utf-8").splitlines()
    assert len(lines) == 18
    records = [json.loads(line) for line in lines]
    assert {r["solver"] for r in records} == {"astar", "wastar-smooth", "ompl-kpiece1"}
    assert all(r["status"] == "exact" and r["success"] for r in records)
    assert len({r["seed"] for r in records if r["solver"] == "ompl-kpiece1"}) == 6
    logs = sorted(str(p) for p in (out / "ompl").glob("*.log"))
    assert len(logs) == 6
    tools.readBenchmarkLog(str(tmp_path / "b.db"), logs, False)
    db = sqlite3.connect(tmp_path / "b.db")
    assert db.execute("SELECT count(*), sum(solved) FROM runs").fetchone() == (18, 18)
    assert db.execute("SELECT count(*) FROM experiments").fetchone() == (6,)
    summary = (out / "summary.md").read_text(encoding="utf-8")
    for solver in ("astar", "wastar-smooth", "ompl-kpiece1"):
        assert f"| `{solver}` | 6 | 6/6 (100 %) |" in summary
    assert len((out / "summary.csv").read_text(encoding="utf-8").splitlines()) == 1 + 3
    for name in ("time", "path_length", "switches", "success"):
        png = out / "plots" / f"{name}.png"
        assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n" and png.stat().st_size > 5000


@pytest.mark.ompl
def test_ctrl_c_half_way_then_rerun_completes_the_rest_and_equals_a_clean_run(tmp_path: Path) -> None:
    pytest.importorskip("ompl")
    # A time limit far above what KPIECE1 needs here: a run the limit cuts short is not reproducible (how far
    # it got depends on the machine's load), and this test compares a resumed benchmark with a clean one.
    args = [*TASKS, "--solvers", "astar,ompl-kpiece1", "--runs", "3", "--jobs", "2", "--quiet", "--no-plots",
            "--time-limit", "60"]
    total = 2 * 5 * 2 * 3
    out = tmp_path / "interrupted"
    process = subprocess.Popen([*VFOPT, "bench", *args, "--out", str(out)], cwd=ROOT, start_new_session=True,
                               stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                               preexec_fn=default_sigint)
    results = out / "results.jsonl"
    deadline = time.monotonic() + 60
    while time.monotonic() < deadline and process.poll() is None:
        if results.exists() and results.read_bytes().count(b"\n") >= 6:
            break
        time.sleep(0.01)
    os.killpg(process.pid, signal.SIGINT)  # Ctrl-C: the whole process group
    _, stderr = process.communicate(timeout=60)
    assert process.returncode == 130, stderr
    assert "interrupted" in stderr
    finished = len(outcomes(out))
    assert 6 <= finished < total

    resumed = bench(*args, "--out", str(out))
    assert resumed.returncode == 0, resumed.stderr
    clean = tmp_path / "clean"
    assert bench(*args, "--out", str(clean)).returncode == 0
    after = json.loads((out / "bench.json").read_text())["invocations"][-1]
    assert after["skipped"] == finished and after["ran"] == total - finished
    assert outcomes(out) == outcomes(clean) and len(outcomes(clean)) == total
    assert len(results.read_bytes().splitlines()) == total  # nothing redone, nothing lost


def test_unknown_solver_stops_before_any_run(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    out = tmp_path / "out"
    code = main(["bench", TASKS[0], "--solvers", "astar,wastar-smoth", "--out", str(out)])
    err = capsys.readouterr().err
    assert code == 2
    assert len(err.strip().splitlines()) == 1
    assert "unknown solver 'wastar-smoth'; did you mean 'wastar-smooth'?" in err
    assert not out.exists()


def test_bad_problem_file_is_reported_and_skipped(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    bad = tmp_path / "bad.toml"
    bad.write_text("[start]\nd_left_cm = 7\n", encoding="utf-8")
    out = tmp_path / "out"
    code = main(["bench", str(bad), str(ROOT / "problems" / "fig5.toml"), "--solvers", "astar", "--jobs", "0",
                 "--out", str(out), "--no-plots"])
    captured = capsys.readouterr()
    assert code == 2
    expected = f"vfopt: warning: {bad}: start.d_right_cm: expected a number (cm), found no such key; skipped"
    assert expected in captured.err
    assert [r.problem for r in ResultStore.in_directory(out).records()] == ["fig5"]
    assert "1 runs in" in captured.out


def test_a_raising_solver_is_an_error_row_and_the_benchmark_goes_on(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    class Boom:
        def __init__(self, name: str) -> None:
            self.name = name
            self.params: dict[str, object] = {}

        def solve(self, problem: Problem, budget: object = None) -> object:
            raise RuntimeError("the solver broke")

    REGISTRY.register(SolverSpec("boom", "always raises", Boom))
    out = tmp_path / "out"
    try:
        code = main(["bench", str(ROOT / "problems" / "fig4.toml"), str(ROOT / "problems" / "fig5.toml"),
                     "--solvers", "boom,astar", "--jobs", "0", "--out", str(out), "--no-plots"])
    finally:
        REGISTRY.unregister("boom")
    assert code == 0, capsys.readouterr().err
    records = {(r.problem, r.solver): r for r in ResultStore.in_directory(out).records()}
    assert len(records) == 4
    assert records[("fig4", "boom")].status.value == "error"
    assert records[("fig4", "boom")].message == "RuntimeError: the solver broke"
    assert records[("fig5", "astar")].status.value == "exact"
    summary = (out / "summary.md").read_text(encoding="utf-8")
    assert "| `boom` | 1 | 0/1 (0 %) |" in summary and "error 1" in summary


def test_report_regenerates_everything_from_the_json_lines(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    out = tmp_path / "out"
    assert main(["bench", str(ROOT / "problems" / "fig4.toml"), "--solvers", "astar,wastar", "--runs", "2",
                 "--jobs", "0", "--out", str(out), "--quiet"]) == 0
    assert capsys.readouterr().out == ""  # --quiet
    before = {p.name: p.read_bytes() for p in (out / "summary.md", out / "summary.csv", out / "ompl" / "fig4.log")}
    for p in (out / "summary.md", out / "summary.csv", out / "ompl" / "fig4.log", out / "plots" / "time.png"):
        p.unlink()
    assert main(["report", str(out)]) == 0
    assert "4 runs: wrote" in capsys.readouterr().out
    after = {p.name: p.read_bytes() for p in (out / "summary.md", out / "summary.csv", out / "ompl" / "fig4.log")}
    assert after == before and (out / "plots" / "time.png").exists()
    assert main(["report", str(tmp_path / "nothing")]) == 2
    assert "expected a benchmark directory with results.jsonl, found none" in capsys.readouterr().err


def test_a_solver_whose_factory_cannot_be_pickled_is_refused_before_any_run(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    from vfopt.planning.astar import BestFirstSearch

    REGISTRY.register(SolverSpec("local", "a lambda factory", lambda name, **params: BestFirstSearch(name, **params)))
    out = tmp_path / "out"
    try:
        code = main(["bench", str(ROOT / "problems" / "fig4.toml"), "--solvers", "astar,local", "--jobs", "2",
                     "--out", str(out), "--no-plots", "--quiet"])
        err = capsys.readouterr().err
        assert code == 2 and err.count("\n") == 1 and not out.exists()
        assert ("--solvers: solver 'local' (from this program) cannot be sent to worker processes: its "
                "factory cannot be pickled") in err and "or run with --jobs 0" in err
        code = main(["bench", str(ROOT / "problems" / "fig4.toml"), "--solvers", "local", "--jobs", "0",
                     "--out", str(out), "--no-plots", "--quiet"])
        assert code == 0, capsys.readouterr().err
    finally:
        REGISTRY.unregister("local")


def test_without_out_the_results_go_to_results_named_after_the_problem_files(tmp_path: Path,
                                                                            monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.chdir(tmp_path)
    fig4 = str(ROOT / "problems" / "fig4.toml")
    assert main(["bench", fig4, "--solvers", "wastar-smooth", "--jobs", "0", "--quiet", "--no-plots"]) == 0
    records = list(ResultStore.in_directory(tmp_path / "results" / "fig4").records())
    assert [r.solver for r in records] == ["wastar-smooth"]
