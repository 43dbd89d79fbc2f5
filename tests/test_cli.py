"""The vfopt command end to end: exit codes, one-line errors, the plan JSON."""

from __future__ import annotations

import json
import math
import subprocess
import sys
from pathlib import Path

import pytest

from vfopt.cli import main
from vfopt.model import FingerState, KinematicModel, Mode
from vfopt.model.contact import pad_gaps

ROOT = Path(__file__).resolve().parents[1]
FIG4 = str(ROOT / "problems" / "fig4.toml")
PAPER = str(ROOT / "solvers" / "paper.toml")


def run(capsys: pytest.CaptureFixture[str], *argv: str) -> tuple[int, str, str]:
    code = main(list(argv))
    out, err = capsys.readouterr()
    return code, out, err


def test_fig4_json_is_exact_on_its_chains_and_at_the_goal(capsys: pytest.CaptureFixture[str]) -> None:
    code, out, err = run(
        capsys, "plan", FIG4, "--solver", "wastar-smooth", "--set", "epsilon=2", "--set", "beta=0.1", "--json"
    )
    assert code == 0, err
    plan = json.loads(out)
    assert plan["schema"] == "vfopt.plan/1"
    assert plan["status"] == "exact"
    assert plan["solver"] == "wastar-smooth" and plan["params"]["epsilon"] == 2.0 and plan["params"]["beta"] == 0.1
    assert plan["suboptimality_bound"] == 2.0
    assert set(plan["stats"]) >= {"expansions", "generated", "time_s"}
    assert set(plan["metrics"]) == {"path_length_m", "switches", "actions", "rotations"}
    last = plan["waypoints"][-1]
    assert abs(last["d_left_m"] - 0.12) <= 0.0005 and abs(last["d_right_m"] - 0.12) <= 0.0005
    assert last["alpha_deg"] == 0
    model = KinematicModel()
    for wp in plan["waypoints"]:
        gaps = pad_gaps(
            model.hand, model.obj, wp["theta_left_rad"], wp["theta_right_rad"],
            wp["object"]["x_m"], wp["object"]["y_m"], wp["object"]["yaw_rad"],
        )
        sticking = {"slide_right": "left", "slide_left": "right", "rotate": "left"}.get(wp["mode"])
        residual = (
            min(gaps.residual("left"), gaps.residual("right")) if sticking is None else gaps.residual(sticking)
        )
        assert residual <= 1e-9, wp
        assert model.hand.left_range.min_rad <= wp["theta_left_rad"] <= model.hand.left_range.max_rad
        assert model.hand.right_range.min_rad <= wp["theta_right_rad"] <= model.hand.right_range.max_rad
    rotations = [i for i, wp in enumerate(plan["waypoints"]) if wp["mode"] == "rotate"]
    assert len(rotations) == plan["metrics"]["rotations"] == 1
    before = plan["waypoints"][rotations[0] - 1]
    assert model.roll_feasible(FingerState(before["d_left_m"], before["d_right_m"], 3), ccw=True)


def test_preset_and_summary(capsys: pytest.CaptureFixture[str]) -> None:
    code, out, _ = run(capsys, "plan", FIG4, "--solver", PAPER)
    assert code == 0
    assert out.startswith("fig4: exact (wastar-smooth, epsilon=2.0, beta=0.1")
    assert "switches" in out and "path length" in out


@pytest.mark.parametrize(
    ("argv", "message"),
    [
        (["plan", "missing.toml"], "missing.toml: expected a problem file (TOML), found no such file"),
        (["plan", FIG4, "--solver", "wastr"], "unknown solver 'wastr'; did you mean 'wastar'?"),
        (["plan", FIG4, "--solver", "astar", "--set", "epsilon=2"], "solver 'astar' has no parameter 'epsilon'"),
        (["plan", FIG4, "--solver", "wastar", "--set", "epsilon=0.5"], "--set: epsilon: expected a value >= 1"),
        (["plan", FIG4, "--solver", "wastar", "--set", "epsilon=nan"], "--set: epsilon: expected a finite number"),
        (["plan", FIG4, "--set", "beta"], "--set: expected KEY=VALUE, found 'beta'"),
        (["plan", FIG4, "--time-limit", "0"], "--time-limit: expected a number > 0 s"),
    ],
)
def test_bad_input_is_exit_2_with_one_line(capsys: pytest.CaptureFixture[str], argv: list[str], message: str) -> None:
    code, out, err = run(capsys, *argv)
    assert code == 2
    assert out == ""
    assert err.count("\n") == 1 and err.startswith("vfopt: error: ")
    assert message in err


def test_bad_problem_file_names_file_and_key(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    bad = tmp_path / "bad.toml"
    bad.write_text("[start]\nd_left_cm = 7\nd_right_cm = 7\n[goal]\nd_left_cm = -1\nd_right_cm = 9\nfoo = 1\n")
    code, _, err = run(capsys, "plan", str(bad))
    assert code == 2
    assert str(bad) in err and "goal" in err and err.count("\n") == 1


def test_invalid_goal_is_exit_1_naming_the_limit(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    problem = tmp_path / "far.toml"
    problem.write_text("[start]\nd_left_cm = 7\nd_right_cm = 7\n[goal]\nd_left_cm = 14\nd_right_cm = 12\n")
    code, out, _ = run(capsys, "plan", str(problem), "--json")
    assert code == 1
    plan = json.loads(out)
    assert plan["status"] == "invalid_goal"
    assert "d_left = 14.00 cm exceeds finger travel 13.00 cm by 1.00 cm" in plan["message"]
    assert plan["waypoints"] == [] and plan["cost"] is None


def test_problem_set_needs_a_case(capsys: pytest.CaptureFixture[str]) -> None:
    path = str(ROOT / "problems" / "table2_task2.toml")
    code, _, err = run(capsys, "plan", path)
    assert code == 2 and "choose one with --case 1..5" in err
    code, out, _ = run(capsys, "plan", path, "--case", "2", "--json")
    assert code == 0 and json.loads(out)["problem"] == "table2_task2-2"


def test_solvers_lists_every_parameter_with_defaults(capsys: pytest.CaptureFixture[str]) -> None:
    code, out, _ = run(capsys, "solvers", "--json")
    assert code == 0
    rows = {row["name"]: row for row in json.loads(out)["solvers"]}
    assert {"astar", "astar-smooth", "wastar", "wastar-smooth"} <= set(rows)
    params = {p["name"]: p["default"] for p in rows["wastar-smooth"]["params"]}
    assert params["epsilon"] == 2.0 and params["beta"] == 0.1


def test_console_script_runs_in_a_fresh_process() -> None:
    done = subprocess.run(
        [sys.executable, "-m", "vfopt", "plan", FIG4, "--json"], capture_output=True, text=True, timeout=60
    )
    assert done.returncode == 0, done.stderr
    plan = json.loads(done.stdout)
    assert plan["status"] == "exact" and math.isfinite(plan["cost"])
    bad = subprocess.run([sys.executable, "-m", "vfopt", "plan", "nope.toml"], capture_output=True, text=True)
    assert bad.returncode == 2 and "Traceback" not in bad.stderr


def test_start_waypoint_is_on_a_sliding_chain(capsys: pytest.CaptureFixture[str]) -> None:
    _, out, _ = run(capsys, "plan", FIG4, "--json")
    start = json.loads(out)["waypoints"][0]
    assert start["action"] == "start" and start["mode"] == "none"
    model = KinematicModel()
    state = FingerState(start["d_left_m"], start["d_right_m"], 3)
    angles = [model.configuration(state, mode).theta_left_rad for mode in model.feasible_modes(state)]
    assert any(abs(a - start["theta_left_rad"]) < 1e-12 for a in angles)
    assert Mode.SLIDE_RIGHT in model.feasible_modes(state)
