"""The example plugin of examples/plugin, installed (scripts/setup.sh dev does), through every
command and check a plugin's planner and backend go through.

Its planner is also checked by tests/planning/test_contract.py (it is registered); here
it goes through :func:`vfopt.check_planner` as its author would run it, and its backend
through :func:`vfopt.check_hand`.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import pytest

import vfopt
from vfopt.cli import main
from vfopt.vision import available as vision_available

ROOT = Path(__file__).resolve().parents[1]
FIG4 = str(ROOT / "problems" / "fig4.toml")
FIG5 = str(ROOT / "problems" / "fig5.toml")

try:
    import vfopt_example_plugin  # noqa: F401
except ImportError:
    # scripts/test.sh installs it (setup.sh dev) and sets VFOPT_REQUIRE_PLUGIN: there a missing plugin
    # is a failure; elsewhere (the tests of an sdist, a venv without it) these tests skip.
    if os.environ.get("VFOPT_REQUIRE_PLUGIN"):
        pytest.fail("the example plugin is not installed: pip install -e examples/plugin", pytrace=False)
    pytest.skip("the example plugin is not installed: pip install -e examples/plugin", allow_module_level=True)


def run(capsys: pytest.CaptureFixture[str], *argv: str) -> tuple[int, str, str]:
    code = main(list(argv))
    out, err = capsys.readouterr()
    return code, out, err


def test_its_planner_and_backend_are_registered_from_its_distribution() -> None:
    assert vfopt.REGISTRY.origin("bfs") == "vfopt-example-plugin"
    from vfopt.backend_registry import BACKENDS

    assert BACKENDS.origin("traced-sim") == "vfopt-example-plugin"
    assert BACKENDS.origin("sim") == "vfopt"


def test_its_planner_passes_the_planner_contract() -> None:
    assert vfopt.check_planner(lambda: vfopt.REGISTRY.create("bfs")) == []


@pytest.mark.skipif(vision_available() is not None, reason=str(vision_available()))
def test_its_backend_passes_the_hand_conformance_check(tmp_path: Path) -> None:
    from vfopt.backend_registry import BACKENDS

    spec = BACKENDS.get("traced-sim")
    inputs = vfopt.BackendInputs(vfopt.load_problem(FIG5), seed=4, options={"trace": str(tmp_path / "t.jsonl")})
    assert vfopt.check_hand(lambda: spec.factory(inputs), seed=4) == []
    lines = (tmp_path / "t.jsonl").read_text().splitlines()
    assert json.loads(lines[0])["reset"] == 4 and "command" in json.loads(lines[1])


def test_solvers_lists_it_with_its_distribution(capsys: pytest.CaptureFixture[str]) -> None:
    code, out, _ = run(capsys, "solvers")
    assert code == 0
    line = next(line for line in out.splitlines() if line.startswith("bfs "))
    assert "[from vfopt-example-plugin]" in line
    code, out, _ = run(capsys, "solvers", "--json")
    rows = {row["name"]: row for row in json.loads(out)["solvers"]}  # vfopt.solvers/1
    assert rows["bfs"]["distribution"] == "vfopt-example-plugin" and rows["astar"]["distribution"] == "vfopt"
    assert [p["name"] for p in rows["bfs"]["params"]] == ["step_cm", "gamma_rotate_cm"]


def test_plan_with_its_solver(capsys: pytest.CaptureFixture[str]) -> None:
    code, out, err = run(capsys, "plan", FIG4, "--solver", "bfs", "--set", "step_cm=0.2", "--json")
    assert code == 0, err
    plan = json.loads(out)
    assert plan["schema"] == "vfopt.plan/1" and plan["status"] == "exact" and plan["solver"] == "bfs"
    assert plan["params"] == {"step_cm": 0.2, "gamma_rotate_cm": 90.0} and plan["suboptimality_bound"] is None
    assert plan["metrics"]["rotations"] == 1


def test_bench_runs_it_beside_a_built_in_in_worker_processes(tmp_path: Path) -> None:
    out = tmp_path / "bench"
    done = subprocess.run(
        [sys.executable, "-m", "vfopt", "bench", FIG4, "--solvers", "astar,bfs", "--runs", "1", "--jobs", "2",
         "--out", str(out), "--no-plots", "--quiet"],
        capture_output=True, text=True, timeout=300, cwd=ROOT,
    )
    assert done.returncode == 0, done.stderr
    records = [json.loads(line) for line in (out / "results.jsonl").read_text().splitlines()]
    assert {(r["solver"], r["status"]) for r in records} == {("astar", "exact"), ("bfs", "exact")}
    assert "| `bfs` | 1 | 1/1 (100 %)" in (out / "summary.md").read_text()
    log = (out / "ompl" / "fig4.log").read_text()
    assert "2 planners\nastar\n" in log and "\nbfs\n" in log


@pytest.mark.skipif(vision_available() is not None, reason=str(vision_available()))
def test_run_on_its_backend_reaches_the_goal(capsys: pytest.CaptureFixture[str], tmp_path: Path) -> None:
    trace = tmp_path / "fig5.jsonl"
    code, out, err = run(capsys, "run", FIG5, "--backend", "traced-sim", "--backend-option", f"trace={trace}",
                         "--json")
    assert code == 0, err
    data = json.loads(out)
    assert data["status"] == "reached" and data["backend"] == "traced-sim"
    assert data["stats"]["counters"]["traced_steps"] == len(trace.read_text().splitlines()) - 1  # and the reset
    code, _, err = run(capsys, "run", FIG5, "--backend", "traced-sim")
    assert code == 2 and "expected --backend-option trace=FILE" in err


def test_run_help_lists_its_backend_with_its_option(capsys: pytest.CaptureFixture[str]) -> None:
    code = main(["run", "--help"])  # main returns the exit code of -h (0), as of every usage error
    out = capsys.readouterr().out
    assert code == 0
    assert "[vfopt-example-plugin]" in next(line for line in out.splitlines() if line.startswith("  traced-sim "))
    assert "option trace: the JSON-lines file to write (required)" in out
