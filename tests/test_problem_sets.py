"""The random feasible pair generator behind problem sets (Table II)."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest

from vfopt.errors import ConfigError, UnknownNameError
from vfopt.model import FingerState, HandGeometry, KinematicModel, Rectangle
from vfopt.planning.lattice import Lattice
from vfopt.problem import load_problems, problems_from_dict
from vfopt.problem_sets import Orientation, goal_pose_fits, random_feasible_pairs

PROBLEMS = Path(__file__).resolve().parents[1] / "problems"
STEP_M = 0.001
REFERENCE = KinematicModel()
BELIEVED_2CM = KinematicModel(obj=Rectangle.square(0.02))


def draw(seed: int, orientation: str, model: KinematicModel = REFERENCE, count: int = 5,
         **kwargs: object) -> list[tuple[FingerState, FingerState]]:
    return random_feasible_pairs(model, count, np.random.default_rng(seed), orientation, **kwargs)  # type: ignore[arg-type]


def on_grid(model: KinematicModel, d_m: float) -> bool:
    i = (d_m - model.hand.travel_min_m) / STEP_M
    return abs(i - round(i)) < 1e-6


_LATTICES: dict[tuple[KinematicModel, int, int], Lattice] = {}


def lattice_through(model: KinematicModel, start: FingerState) -> Lattice:
    """Lattice.build(model, STEP_M, start), shared by starts with the same grid offset."""
    offsets = tuple(
        round(((d - model.hand.travel_min_m) % STEP_M) / STEP_M * 1e6) % 1_000_000
        for d in (start.d_left_m, start.d_right_m)
    )
    key = (model, offsets[0], offsets[1])
    if key not in _LATTICES:
        _LATTICES[key] = Lattice.build(model, STEP_M, start)
    return _LATTICES[key]


def assert_pair_valid(
    model: KinematicModel, start: FingerState, goal: FingerState, orientation: Orientation,
    true_model: KinematicModel | None = None,
) -> None:
    """Checked from the definition, independently of how the generator gets there."""
    for state in (start, goal):
        assert on_grid(model, state.d_left_m) and on_grid(model, state.d_right_m), state
        assert model.feasible_modes(state), state
        if true_model is not None:
            assert true_model.feasible_modes(state), state
    if true_model is not None:  # the true object can take the goal's pose, on the same chain
        aim = model.goal_configuration(goal)
        there = true_model.state_from_position(aim.object.x_m, aim.object.y_m, goal.quarter_turns, aim.mode)
        assert true_model.is_feasible(there, aim.mode), (goal, there)
        reached = true_model.configuration(there, aim.mode).object
        assert math.hypot(reached.x_m - aim.object.x_m, reached.y_m - aim.object.y_m) < 1e-9
    assert abs(goal.d_left_m - start.d_left_m) + abs(goal.d_right_m - start.d_right_m) >= 0.01 - 1e-9
    same = start.quarter_turns == goal.quarter_turns
    assert same is (orientation is Orientation.SAME)
    lattice = lattice_through(model, start)
    start_key = lattice.nearest_key(start)
    goal_key = lattice.nearest_key(goal)
    assert start_key is not None and start_key[1] < 1e-9
    assert goal_key is not None and goal_key[1] < 1e-9
    assert lattice.reachable(start_key[0])[goal_key[0]], (start, goal)


def test_same_seed_same_pairs_different_seed_different_pairs() -> None:
    a = draw(7, "different")
    assert draw(7, "different") == a
    assert draw(8, "different") != a
    assert draw(7, "same") != a


@pytest.mark.parametrize("orientation", list(Orientation))
def test_every_pair_is_feasible_reachable_and_follows_the_orientation_rule(orientation: Orientation) -> None:
    pairs = draw(11, orientation.value, count=6)
    assert len(pairs) == 6
    assert len(set(pairs)) == 6
    for start, goal in pairs:
        assert_pair_valid(REFERENCE, start, goal, orientation)


def test_pairs_are_spread_over_the_workspace() -> None:
    """Not stuck on one start or one orientation label."""
    pairs = draw(3, "different", count=20)
    assert len({start for start, _ in pairs}) >= 15
    assert len({start.quarter_turns for start, _ in pairs}) >= 3


def test_pairs_feasible_in_both_models_with_a_model_error() -> None:
    pairs = draw(5, "different", model=BELIEVED_2CM, true_model=REFERENCE)
    for start, goal in pairs:
        assert_pair_valid(BELIEVED_2CM, start, goal, Orientation.DIFFERENT, true_model=REFERENCE)


def test_the_true_model_constraint_matters() -> None:
    """A believed 5 cm cube admits states the true 2.5 cm cube cannot take; true_model excludes them.

    (For the reference hand the 2.0 cm and 2.5 cm cubes happen to have the same feasible
    lattice nodes, so Table II task 3 cannot show this.)
    """
    believed = KinematicModel(obj=Rectangle.square(0.05))
    unconstrained = draw(0, "same", model=believed, count=40)
    assert [s for pair in unconstrained for s in pair if not REFERENCE.feasible_modes(s)]
    constrained = draw(0, "same", model=believed, count=40, true_model=REFERENCE)
    for state in (s for pair in constrained for s in pair):
        assert REFERENCE.feasible_modes(state) and believed.feasible_modes(state)


def test_goal_poses_the_true_cube_cannot_take_are_left_out() -> None:
    """Set D's pair 20 (session 4): the 2.0 cm cube's pose at d_L = 13 cm, the end of travel,
    needs d_L = 13.2 cm on the true 2.5 cm cube, so no controller could reach it; such goals
    were about one in ten of task 3's, and the generator now leaves them out."""
    unreachable = FingerState(0.13, 0.102, 1)
    assert BELIEVED_2CM.feasible_modes(unreachable) and REFERENCE.feasible_modes(unreachable)
    assert not goal_pose_fits(BELIEVED_2CM, REFERENCE, unreachable)
    assert goal_pose_fits(BELIEVED_2CM, REFERENCE, FingerState(0.10, 0.10, 1))
    pairs = draw(3, "different", model=BELIEVED_2CM, true_model=REFERENCE, count=60)
    assert all(goal_pose_fits(BELIEVED_2CM, REFERENCE, goal) for _, goal in pairs)
    believed_only = draw(3, "different", model=BELIEVED_2CM, count=60)
    assert not all(goal_pose_fits(BELIEVED_2CM, REFERENCE, goal) for _, goal in believed_only)


def test_table2_task3_file_is_feasible_for_both_models() -> None:
    problems = load_problems(PROBLEMS / "table2_task3.toml")
    assert len(problems) == 5
    for p in problems:
        assert p.model.obj == Rectangle.square(0.02)
        assert p.true_model.obj == Rectangle.square(0.025)
        assert_pair_valid(p.model, p.start, p.goal, Orientation.DIFFERENT, true_model=p.true_model)


@pytest.mark.parametrize(("stem", "orientation"), [("table2_task1", Orientation.SAME),
                                                   ("table2_task2", Orientation.DIFFERENT)])
def test_table2_files_are_valid_pairs(stem: str, orientation: Orientation) -> None:
    for p in load_problems(PROBLEMS / f"{stem}.toml"):
        assert_pair_valid(p.model, p.start, p.goal, orientation)


def test_set_file_matches_the_generator() -> None:
    """load_problems expands [set] with default_rng(seed): experiments can redraw the same pairs."""
    data = {"name": "demo", "set": {"count": 3, "seed": 42, "orientation": "different"}}
    problems = problems_from_dict(data, "<api>")
    expected = draw(42, "different", count=3)
    assert [(p.start, p.goal) for p in problems] == expected
    assert [p.name for p in problems] == ["demo-1", "demo-2", "demo-3"]


def test_set_default_orientation_is_same() -> None:
    problems = problems_from_dict({"set": {"count": 2, "seed": 1}}, "dir/myset.toml")
    assert [p.name for p in problems] == ["myset-1", "myset-2"]
    assert all(p.start.quarter_turns == p.goal.quarter_turns for p in problems)


def test_set_step_is_honoured() -> None:
    problems = problems_from_dict({"set": {"count": 3, "seed": 1, "step_cm": 0.5}}, "<api>")
    for p in problems:
        for d in (p.start.d_left_m, p.start.d_right_m, p.goal.d_left_m, p.goal.d_right_m):
            i = (d - 0.065) / 0.005
            assert math.isclose(i, round(i), abs_tol=1e-6)


def test_unknown_orientation_suggests() -> None:
    with pytest.raises(UnknownNameError, match=r"found 'diferent'; did you mean 'different'\?"):
        draw(1, "diferent")


@pytest.mark.parametrize(
    ("kwargs", "match"),
    [
        ({"count": 0}, "expected an integer count >= 1, found 0"),
        ({"count": True}, "expected an integer count >= 1, found True"),
        ({"step_m": 0.0}, r"expected a lattice step > 0 \(m\), found 0.0"),
        ({"step_m": math.nan}, r"expected a lattice step > 0 \(m\), found nan"),
    ],
)
def test_bad_generator_arguments(kwargs: dict[str, object], match: str) -> None:
    args: dict[str, object] = {"count": 2} | kwargs
    count = args.pop("count")
    with pytest.raises(ConfigError, match=match):
        random_feasible_pairs(REFERENCE, count, np.random.default_rng(0), "same", **args)  # type: ignore[arg-type]


def test_goals_must_be_reachable() -> None:
    """With 1.5 cm of finger travel no 90 deg roll fits (it shifts d by 2.5 cm): only same-label goals."""
    short = KinematicModel(HandGeometry(travel_min_m=0.065, travel_max_m=0.08))
    for start, goal in draw(4, "same", model=short, count=3):
        assert_pair_valid(short, start, goal, Orientation.SAME)
    with pytest.raises(ConfigError, match="found only 0"):
        draw(4, "different", model=short, count=1)


def test_no_feasible_node_is_an_error() -> None:
    huge = KinematicModel(obj=Rectangle.square(0.2))
    with pytest.raises(ConfigError, match="feasible in a sliding mode of both the model and the true model"):
        draw(0, "same", true_model=huge)


def test_too_many_pairs_for_the_rules_is_an_error() -> None:
    """With a separation larger than the workspace no goal qualifies: the generator gives up."""
    with pytest.raises(ConfigError, match=r"expected 2 feasible start/goal pairs .*found only 0"):
        draw(0, "same", count=2, min_separation_m=0.2)


def test_set_file_errors_name_the_file_and_key(tmp_path: Path) -> None:
    path = tmp_path / "bad_set.toml"
    path.write_text("[set]\ncount = 3\nseed = 1\norientation = \"sideways\"\n", encoding="utf-8")
    with pytest.raises(UnknownNameError) as info:
        load_problems(path)
    assert str(info.value).startswith(f"{path}: set.orientation: expected one of 'same', 'different'")

    path.write_text("[set]\nseed = 1\n", encoding="utf-8")
    with pytest.raises(ConfigError, match=r": set.count: expected an integer from 1 to 10000, found no such"):
        load_problems(path)

    path.write_text("[set]\ncount = 2.5\nseed = 1\n", encoding="utf-8")
    with pytest.raises(ConfigError, match=r": set.count: expected an integer from 1 to 10000, found 2.5"):
        load_problems(path)

    path.write_text("[set]\ncount = 2\nseed = -3\n", encoding="utf-8")
    with pytest.raises(ConfigError, match=r": set.seed: expected an integer >= 0, found -3"):
        load_problems(path)

    path.write_text("[set]\ncount = 2\nseed = 1\ncuont = 3\n", encoding="utf-8")
    with pytest.raises(UnknownNameError, match=r": set.cuont: .*did you mean 'count'\?"):
        load_problems(path)

    path.write_text("[object]\nside_cm = 20\n[set]\ncount = 2\nseed = 1\n", encoding="utf-8")
    with pytest.raises(ConfigError) as failed:
        load_problems(path)
    assert str(failed.value).startswith(f"{path}: set: expected lattice nodes feasible")


def test_one_roll_sets_put_every_goal_a_quarter_turn_away() -> None:
    problems = load_problems(Path(__file__).resolve().parent.parent / "problems" / "one_roll50.toml")
    assert len(problems) == 50 and problems[0].name == "one_roll50-1"
    offsets = {(p.goal.quarter_turns - p.start.quarter_turns) % 4 for p in problems}
    assert offsets == {1, 3}
    with pytest.raises(ConfigError, match="expected orientation 'different' for generator 'one_roll'"):
        problems_from_dict({"set": {"generator": "one_roll", "count": 2, "seed": 1}}, "x.toml")
