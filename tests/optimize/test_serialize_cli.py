"""vfopt.trajectory/1, reading plans back, ``vfopt plan --refine`` and ``vfopt refine``: output and exit codes."""

from __future__ import annotations

import json
import math
from pathlib import Path

import pytest

pytest.importorskip("casadi")

from vfopt.cli import main
from vfopt.errors import ConfigError
from vfopt.model import KinematicModel, Mode
from vfopt.model.contact import pad_gaps
from vfopt.optimize.serialize import TRAJECTORY_SCHEMA, plan_from_json, trajectory_from_json

ROOT = Path(__file__).resolve().parents[2]
FIG4 = str(ROOT / "problems" / "fig4.toml")


def run(capsys: pytest.CaptureFixture[str], *argv: str) -> tuple[int, str, str]:
    code = main(list(argv))
    out, err = capsys.readouterr()
    return code, out, err


def _plan_json(capsys: pytest.CaptureFixture[str], tmp_path: Path) -> Path:
    code, out, _ = run(capsys, "plan", FIG4, "--solver", "wastar-smooth", "--json")
    assert code == 0
    path = tmp_path / "fig4.json"
    path.write_text(out)
    return path


def test_must_show_plan_refine_json(capsys: pytest.CaptureFixture[str]) -> None:
    """`vfopt plan problems/fig4.toml --solver wastar-smooth --refine --json`, checked from its JSON alone."""
    code, out, err = run(capsys, "plan", FIG4, "--solver", "wastar-smooth", "--refine", "--json")
    assert code == 0, err
    doc = json.loads(out)
    assert doc["schema"] == TRAJECTORY_SCHEMA and doc["status"] == "solved" and doc["objective"] == "time"
    assert doc["plan"]["schema"] == "vfopt.plan/1" and doc["plan"]["status"] == "exact"
    metrics, baseline = doc["metrics"], doc["baseline"]
    assert set(metrics) >= {"duration_s", "path_length_m", "switches", "goal_error_m", "max_violation_m"}
    assert set(doc["stats"]) >= {"build_time_s", "solve_time_s", "iterations"}
    # Final object pose within 0.1 mm of the goal (the goal on the final chain, slide-on-left).
    model = KinematicModel()
    goal = model.configuration(model_goal := _goal(doc), Mode.SLIDE_LEFT).object
    last = doc["samples"][-1]
    assert math.hypot(last["object"]["x_m"] - goal.x_m, last["object"]["y_m"] - goal.y_m) <= 1e-4
    assert (last["d_left_m"], last["d_right_m"]) == pytest.approx((model_goal.d_left_m, model_goal.d_right_m))
    assert metrics["goal_error_m"] <= 1e-4
    # Every knot on its mode's closed chain to 1e-6 m, within joint and velocity limits.
    hand = model.hand
    speed = doc["limits"]["max_finger_speed_rad_s"]
    for prev, s in zip([None, *doc["samples"]], doc["samples"]):
        g = pad_gaps(hand, model.obj, s["theta_left_rad"], s["theta_right_rad"], s["object"]["x_m"],
                     s["object"]["y_m"], s["object"]["yaw_rad"])
        residual = {
            "slide_right": float(g.residual("left")),
            "slide_left": float(g.residual("right")),
        }.get(s["mode"], max(abs(g.left.min()), abs(g.right.min()), -min(g.left.min(), g.right.min(), 0.0)))
        assert residual <= 1e-6, s
        assert hand.left_range.min_rad <= s["theta_left_rad"] <= hand.left_range.max_rad
        assert hand.right_range.min_rad <= s["theta_right_rad"] <= hand.right_range.max_rad
        if prev is not None:
            dt = s["t_s"] - prev["t_s"]
            for key in ("theta_left_rad", "theta_right_rad"):
                assert abs(s[key] - prev[key]) <= speed * dt * (1 + 1e-6) + 1e-12
    assert metrics["max_violation_m"] <= 1e-6
    # Not worse than the lattice plan's time-parametrisation, same or fewer switches.
    assert metrics["path_length_m"] <= baseline["path_length_m"]
    assert metrics["path_length_m"] <= doc["plan"]["metrics"]["path_length_m"]  # also the plan's own (corner-cut) one
    assert metrics["duration_s"] <= baseline["duration_s"]
    assert metrics["switches"] <= baseline["switches"] == doc["plan"]["metrics"]["switches"]


def _goal(doc: dict) -> object:  # type: ignore[type-arg]
    from vfopt.model import FingerState

    g = doc["goal"]
    return FingerState(g["d_left_m"], g["d_right_m"], round(g["alpha_deg"] / 90) % 4)


def test_refine_command_round_trips_plan_json_and_plots(capsys: pytest.CaptureFixture[str], tmp_path: Path) -> None:
    pytest.importorskip("matplotlib")
    plan_path = _plan_json(capsys, tmp_path)
    code, out, err = run(capsys, "refine", str(plan_path), "--problem", FIG4, "--json", "--plot",
                         str(tmp_path / "r.png"))
    assert code == 0, err
    doc = json.loads(out)
    trajectory = trajectory_from_json(doc, "stdout")
    assert len(trajectory.samples) == len(doc["samples"]) and trajectory.switches == doc["metrics"]["switches"]
    assert trajectory.duration_s == pytest.approx(doc["metrics"]["duration_s"])
    for name in ("r.png", "r_hand.png"):
        data = (tmp_path / name).read_bytes()
        assert data.startswith(b"\x89PNG") and len(data) > 20_000
    # Without --problem the plan's own hand, start and last waypoint are the problem.
    code, out, _ = run(capsys, "refine", str(plan_path))
    assert code == 0 and "goal: the plan's last waypoint" in out


def test_plan_refine_summary_and_failed_plan_exit_codes(capsys: pytest.CaptureFixture[str], tmp_path: Path) -> None:
    code, out, _ = run(capsys, "plan", FIG4, "--refine", "--objective", "length")
    assert code == 0
    assert "refined        solved" in out and "timed plan" in out
    bad = tmp_path / "bad.toml"
    bad.write_text("[start]\nd_left_cm = 7.0\nd_right_cm = 7.5\nalpha_deg = -90\n"
                   "[goal]\nd_left_cm = 13.0\nd_right_cm = 7.0\n")
    code, out, _ = run(capsys, "plan", str(bad), "--refine")
    assert code == 1 and "not run: there is no plan to refine" in out
    code, out, _ = run(capsys, "plan", str(bad), "--refine", "--json")
    doc = json.loads(out)  # --refine --json is a trajectory document, with or without a plan
    assert code == 1 and doc["schema"] == "vfopt.trajectory/1" and doc["status"] == "no_plan"
    assert doc["samples"] == [] and doc["plan"]["status"] == "invalid_goal"


@pytest.mark.parametrize(
    ("extra", "message"),
    [
        (["--weight", "time=-1"], "--weight: objective.time: expected a finite weight >= 0, found -1"),
        (["--weight", "length=nan"], "expected a finite weight >= 0, found nan"),
        (["--weight", "speed=1"], "expected a weight named time, length or smooth, found 'speed'"),
        (["--option", "max_itr=3"], "No such IPOPT option: max_itr"),
        (["--nlp-solver", "fatrop"], "NLP solver 'fatrop' is not available"),
        (["--knots", "1"], "expected an integer from 2 to 200, found 1"),
    ],
)
def test_bad_refine_options_exit_2_with_one_line(
    capsys: pytest.CaptureFixture[str], tmp_path: Path, extra: list[str], message: str
) -> None:
    plan_path = _plan_json(capsys, tmp_path)
    code, out, err = run(capsys, "refine", str(plan_path), *extra)
    assert code == 2 and out == ""
    assert err.count("\n") == 1 and message in err, err
    # The same options on `vfopt plan --refine` fail before planning.
    code, out, err = run(capsys, "plan", FIG4, "--refine", *extra)
    assert code == 2 and message in err


def test_bad_plan_files_exit_2(capsys: pytest.CaptureFixture[str], tmp_path: Path) -> None:
    plan_path = _plan_json(capsys, tmp_path)
    doc = json.loads(plan_path.read_text())
    cases = {}
    empty = dict(doc, waypoints=[], status="infeasible", message="no plan")
    cases["empty"] = (empty, "expected a plan with waypoints, found an empty plan (status infeasible")
    moved = json.loads(json.dumps(doc))
    moved["waypoints"][30]["theta_left_rad"] += 0.02
    cases["moved"] = (moved, "waypoint 30 (right_slide_up): off its closed chain")
    other = json.loads(json.dumps(doc))
    other["hand"]["palm_width_m"] = 0.06
    cases["other"] = (other, "hand.palm_width_m: expected the hand of")
    cases["schema"] = (dict(doc, schema="vfopt.plan/9"), "schema: expected 'vfopt.plan/1', found 'vfopt.plan/9'")
    for name, (data, message) in cases.items():
        path = tmp_path / f"{name}.json"
        path.write_text(json.dumps(data))
        extra = ["--problem", FIG4] if name in ("other", "moved") else []
        code, _out, err = run(capsys, "refine", str(path), *extra)
        assert code == 2, (name, err)
        assert message in err, (name, err)


def test_a_fallback_exits_1_with_a_valid_trajectory(capsys: pytest.CaptureFixture[str], tmp_path: Path) -> None:
    plan_path = _plan_json(capsys, tmp_path)
    code, out, err = run(capsys, "refine", str(plan_path), "--nlp-solver", "ipopt", "--option", "max_iter=2", "--json")
    assert code == 1, err
    doc = json.loads(out)
    assert doc["status"] == "fallback" and doc["objective_value"] is None
    assert doc["metrics"] == doc["baseline"]


def test_plan_from_json_errors_name_the_key() -> None:
    with pytest.raises(ConfigError, match=r"waypoints\[0\]\.action: expected start or one of"):
        plan_from_json({"schema": "vfopt.plan/1", "status": "exact", "waypoints": [{"action": "jump"}]}, "p.json")
    with pytest.raises(ConfigError, match=r"p.json: status: expected one of exact"):
        plan_from_json({"schema": "vfopt.plan/1", "status": "fine", "waypoints": []}, "p.json")
