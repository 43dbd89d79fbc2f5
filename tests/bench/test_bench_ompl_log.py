"""The OMPL benchmark logs: read back by the reader the ompl wheel ships (ompl.tools.readBenchmarkLog)."""

from __future__ import annotations

import math
import sqlite3
from pathlib import Path

import pytest

from vfopt.bench.ompl_log import OMPL_STATUS_NAMES, RUN_PROPERTIES, Experiment, PlannerRuns, format_log, log_row
from vfopt.bench.records import RunKey, RunRecord, RunStatus, canonical_json

tools = pytest.importorskip("ompl.tools")
pytestmark = pytest.mark.ompl


def rec(solver: str, run: int, status: RunStatus, time_s: float, cost: float | None) -> RunRecord:
    key = RunKey("problems/p.toml", 1, solver, canonical_json({}), run, 40 + run)
    return RunRecord(
        key=key, problem="p", solver=solver, params={}, status=status, message="", time_s=time_s,
        solver_time_s=time_s, time_limit_s=5.0, cost=cost, path_length_m=None if cost is None else 0.25,
        switches=None if cost is None else 4, actions=None if cost is None else 90, expansions=12, generated=30,
        memory_mb=0.5, peak_rss_mb=60.0,
    )


def experiment(planners: list[PlannerRuns], setup: str = "vfopt problem p\nsecond line") -> Experiment:
    return Experiment(
        name="p", setup=setup, properties={"problem_file": ("VARCHAR(512)", "problems/p.toml"),
                                           "problem case": ("INTEGER", 1)},
        host="host-1", date="2026-01-01T00:00:00+00:00", cpu="a CPU", seed=7, time_limit_s=5.0,
        total_time_s=1.25, planners=planners,
    )


def read(tmp_path: Path, *logs: Experiment) -> sqlite3.Connection:
    paths = []
    for i, exp in enumerate(logs):
        path = tmp_path / f"log{i}.log"
        path.write_text(format_log(exp), encoding="utf-8")
        paths.append(str(path))
    db = tmp_path / "benchmark.db"
    tools.readBenchmarkLog(str(db), paths, False)
    tools.computeViews(str(db), False)
    return sqlite3.connect(db)


def test_ompls_reader_loads_every_run_with_its_values(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    astar = [rec("astar", 0, RunStatus.EXACT, 0.004, 1.045), rec("astar", 1, RunStatus.EXACT, 0.005, 1.045)]
    rrt = [rec("ompl-rrt", 0, RunStatus.TIMEOUT, 5.01, None), rec("ompl-rrt", 1, RunStatus.APPROXIMATE, 5.0, 1.2)]
    db = read(tmp_path, experiment([
        PlannerRuns("astar", {"solver": "astar", "step_cm": 0.1}, [log_row(r) for r in astar]),
        PlannerRuns("ompl-rrt", {"solver": "ompl-rrt", "seed": "per run"}, [log_row(r) for r in rrt]),
    ]))
    capsys.readouterr()  # the reader prints what it parses
    exp = db.execute("SELECT name, totaltime, timelimit, seed, hostname, version, problem_file, problem_case "
                     "FROM experiments").fetchall()
    assert exp == [("p", 1.25, 5.0, "7", "host-1", "vfopt 0.1.0", "problems/p.toml", 1)]
    planners = dict(db.execute("SELECT name, settings FROM plannerConfigs").fetchall())
    assert set(planners) == {"astar", "ompl-rrt"} and "step_cm = 0.1" in planners["astar"]
    columns = [row[1] for row in db.execute("PRAGMA table_info(runs)")]
    assert all(name.replace(" ", "_") in columns for name, _, _ in RUN_PROPERTIES)
    rows = db.execute(
        "SELECT plannerConfigs.name, run, time, solved, approximate_solution, status, best_cost, "
        "solution_length, switches, seed FROM runs JOIN plannerConfigs ON runs.plannerid = plannerConfigs.id "
        "ORDER BY plannerConfigs.name, run"
    ).fetchall()
    assert rows == [
        ("astar", 0, 0.004, 1, 0, 6, 1.045, 0.25, 4, 40),
        ("astar", 1, 0.005, 1, 0, 6, 1.045, 0.25, 4, 41),
        ("ompl-rrt", 0, 5.01, 0, 0, 4, None, None, None, 40),  # no plan: NULLs
        ("ompl-rrt", 1, 5.0, 1, 1, 5, 1.2, 0.25, 4, 41),
    ]
    enums = db.execute("SELECT value, description FROM enums WHERE name = 'status' ORDER BY value").fetchall()
    assert [d for _, d in enums] == list(OMPL_STATUS_NAMES) and enums[6] == (6, "Exact solution")
    best = db.execute("SELECT avg_solved FROM bestPlannerConfigs").fetchall()
    assert [b for (b,) in best] == [1.0, 0.5]  # OMPL's own view ranks by success, then time


def test_every_status_maps_to_ompls_enum(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    records = [rec("s", i, status, 0.1, None) for i, status in enumerate(RunStatus)]
    db = read(tmp_path, experiment([PlannerRuns("s", {}, [log_row(r) for r in records])]))
    capsys.readouterr()
    got = [OMPL_STATUS_NAMES[s] for (s,) in db.execute("SELECT status FROM runs ORDER BY run")]
    assert got == ["Exact solution", "Approximate solution", "Timeout", "Infeasible", "Invalid start",
                   "Invalid goal", "Crash"]


def test_several_logs_and_awkward_text_still_parse(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    """Planner labels with ':' and '=', a setup line that looks like a block end, NaN times."""
    weird = rec("wastar:epsilon=3", 0, RunStatus.EXACT, math.nan, 1.0)
    logs = [
        experiment([PlannerRuns("wastar:epsilon=3", {"epsilon": 3.0}, [log_row(weird)])],
                   setup="|>>> not the end\nline"),
        experiment([PlannerRuns("astar", {}, [])]),
    ]
    db = read(tmp_path, *logs)
    capsys.readouterr()
    assert db.execute("SELECT count(*) FROM experiments").fetchone() == (2,)
    assert db.execute("SELECT time FROM runs").fetchall() == [(None,)]
    assert db.execute("SELECT name FROM plannerConfigs ORDER BY id").fetchall() == [("wastar:epsilon=3",), ("astar",)]


def test_ompls_own_script_reads_vfopt_bench_logs_each_experiment_apart(tmp_path: Path) -> None:
    """`ompl_benchmark_statistics.py` (the tool users run, not only its reader function) on the logs of
    a `vfopt bench` over two problem files with one stem and one problem name, one of them in a folder
    with a space: two experiments, neither name cut to its last word, every run there."""
    import shutil
    import subprocess
    import sys

    import ompl

    script = Path(ompl.__file__).parent / "ompl_benchmark_statistics.py"
    if not script.exists():
        pytest.skip("this ompl wheel ships no ompl_benchmark_statistics.py")
    root = Path(__file__).resolve().parents[2]
    for folder in ("first set", "second"):
        (tmp_path / folder).mkdir()
        shutil.copy(root / "problems" / "fig4.toml", tmp_path / folder / "fig4.toml")  # both named "fig4"
    out = tmp_path / "bench"
    done = subprocess.run(
        [sys.executable, "-m", "vfopt", "bench", str(tmp_path / "first set" / "fig4.toml"),
         str(tmp_path / "second" / "fig4.toml"), "--solvers", "astar,ompl-rrt", "--runs", "2", "--jobs", "0",
         "--time-limit", "2", "--no-plots", "--quiet", "--out", str(out)],
        capture_output=True, text=True, timeout=300)
    assert done.returncode == 0, done.stderr
    logs = sorted((out / "ompl").glob("*.log"))
    assert len(logs) == 2
    db = tmp_path / "stats.db"
    stats = subprocess.run([sys.executable, str(script), "-d", str(db), *map(str, logs)],
                           capture_output=True, text=True, timeout=120)
    assert stats.returncode == 0, stats.stderr[-2000:]
    con = sqlite3.connect(db)
    names = sorted(name for (name,) in con.execute("SELECT name FROM experiments"))
    assert names == sorted(log.stem for log in logs) and len(set(names)) == 2
    assert all(" " not in name and name.endswith("fig4") and name != "fig4" for name in names)
    per_experiment = con.execute(
        "SELECT e.name, p.name, count(*) FROM runs r JOIN experiments e ON r.experimentid = e.id "
        "JOIN plannerConfigs p ON r.plannerid = p.id GROUP BY e.name, p.name").fetchall()
    assert sorted(per_experiment) == sorted((n, s, 2) for n in names for s in ("astar", "ompl-rrt"))
