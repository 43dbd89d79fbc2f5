"""experiments/try_floor.py: a perfectly aimed re-seat's miss of the goal, under the plant's re-seat noise."""

from __future__ import annotations

from pathlib import Path
from types import ModuleType

import numpy as np
import pytest
from surface import load_experiment

ROOT = Path(__file__).resolve().parents[1]


@pytest.fixture(scope="module")
def try_floor() -> ModuleType:
    return load_experiment(ROOT / "experiments" / "try_floor.py")


@pytest.fixture(scope="module")
def problem(try_floor: ModuleType) -> object:
    return try_floor.table2.task_problem(try_floor.table2.TASKS[2][2], 0, 5, None)


def test_a_re_seat_that_lands_where_the_model_says_slides_onto_the_goal(try_floor: ModuleType,
                                                                        problem: object) -> None:
    goals = try_floor.goal_misses(problem, 20, 1e-9, np.random.default_rng(0))
    assert goals and all(max(misses) < 1e-5 for _, misses in goals)


def test_the_chance_grows_with_the_acceptance_and_a_2_mm_spread_misses_half_a_millimetre_mostly(
        try_floor: ModuleType, problem: object) -> None:
    goals = [try_floor.Goal(0, chain, misses)
             for chain, misses in try_floor.goal_misses(problem, 400, 0.002, np.random.default_rng(1))]
    chances = [try_floor.chance(goals, r) for r in (0.0003, 0.0005, 0.001, 0.01)]
    assert chances == sorted(chances) and chances[-1] > 0.9
    assert 0.1 < chances[1] < 0.35  # |N(0, 2 mm)| < 0.5 mm: 0.20


@pytest.mark.parametrize("argv", [["--accept-mm", "0"], ["--accept-mm", "x"], ["--pairs", "0"], ["--draws", "-1"]])
def test_bad_input_exits_2_with_one_line(try_floor: ModuleType, argv: list[str],
                                         capsys: pytest.CaptureFixture[str]) -> None:
    assert try_floor.main(argv) == 2
    err = capsys.readouterr().err.strip()
    assert err and len(err.splitlines()) == 1
