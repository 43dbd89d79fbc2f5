"""experiments/last_approach.py: the split of a run at its first pose near the goal, on made-up samples."""

from __future__ import annotations

from pathlib import Path
from types import ModuleType

import pytest
from surface import load_experiment

from vfopt.backends import Friction
from vfopt.execution import RunSample
from vfopt.model.state import ObjectPose

ROOT = Path(__file__).resolve().parents[1]
HIGH, LOW = Friction.HIGH, Friction.LOW


@pytest.fixture(scope="module")
def last_approach() -> ModuleType:
    return load_experiment(ROOT / "experiments" / "last_approach.py")


def _sample(t_s: float, x_m: float, friction: tuple[Friction, Friction], moving: bool) -> RunSample:
    return RunSample(t_s, friction[0], friction[1], 1.0, 1.0, moving, ObjectPose(x_m, 0.0, 0.0), None)


def test_a_run_is_cut_at_its_first_true_pose_within_the_radius_of_the_goal(last_approach: ModuleType) -> None:
    goal = ObjectPose(0.0, 0.0, 0.0)
    slide_r, slide_l = (HIGH, LOW), (LOW, HIGH)
    samples = [_sample(0.0, 0.010, slide_r, True), _sample(1.0, 0.004, slide_r, True),  # 6 mm of slide
               _sample(2.0, 0.002, slide_l, True),  # a switch, and within 3 mm: the cut
               _sample(3.0, 0.003, slide_r, True), _sample(4.0, 0.0, slide_l, True)]  # two tries more
    at, switches, t_s, path = last_approach.split_run(samples, goal, 0.003)
    assert at is not None
    before_switches, before_t, before_path = at
    assert (before_t, t_s) == (2.0, 4.0)
    assert before_path == pytest.approx(0.008) and path == pytest.approx(0.008 + 0.001 + 0.003)
    assert switches - before_switches == 2
    assert last_approach.split_run(samples, goal, 0.0005)[0] == (switches, 4.0, pytest.approx(path))  # at the end
    assert last_approach.split_run(samples[:-1], goal, 0.0005)[0] is None  # never that close


def test_the_summary_counts_each_switch_after_the_cut_as_a_try(last_approach: ModuleType) -> None:
    split = last_approach.Split
    rows = [split(0, "replan", "reached", 10, 30.0, 0.4, 4, 0.25, (4, 15.0, 0.28)),  # 6 tries
            split(1, "replan", "stalled", 8, 20.0, 0.3, 4, 0.25, (4, 10.0, 0.2)),  # 4 tries, none landed
            split(2, "replan", "limit", 1, 5.0, 0.05, 4, 0.25, None)]  # never came near
    lines = last_approach.summary(rows, 0.003)
    assert "3 runs, 1 reached" in lines[0]
    assert any("2 came within 3 mm" in line and "after: 5.0 switches" in line for line in lines)
    assert lines[-1].endswith("1 / 10 = 0.10")
    alone = last_approach.summary([split(0, "ibvs", "limit", 0, 1.0, 0.0, None, None, None)], 0.003)
    assert alone[-1] == "  no run came within 3 mm of the goal"


@pytest.mark.parametrize("argv", [["--controllers", "feedforward"], ["--within-mm", "0"], ["--faults", "nope"],
                                  ["--pairs", "0"]])
def test_bad_input_exits_2_with_one_line(last_approach: ModuleType, argv: list[str],
                                         capsys: pytest.CaptureFixture[str]) -> None:
    assert last_approach.main(argv) == 2
    err = capsys.readouterr().err.strip()
    assert err and len(err.splitlines()) == 1
