"""Problem files: the shipped ones load, defaults and units are right, bad input is named."""

from __future__ import annotations

import math
from pathlib import Path

import pytest

from vfopt.errors import ConfigError, UnknownNameError
from vfopt.model import FingerState, KinematicModel, Mode, Rectangle
from vfopt.problem import Problem, Tolerances, load_problem, load_problems, problem_from_dict

PROBLEMS = Path(__file__).resolve().parents[1] / "problems"

START_GOAL = """
[start]
d_left_cm = 7.0
d_right_cm = 7.5
alpha_deg = -90

[goal]
d_left_cm = 12
d_right_cm = 12
alpha_deg = 0
"""


def write(tmp_path: Path, text: str, name: str = "case.toml") -> Path:
    path = tmp_path / name
    path.write_text(text, encoding="utf-8")
    return path


def minimal() -> dict[str, object]:
    return {
        "start": {"d_left_cm": 7.0, "d_right_cm": 7.5, "alpha_deg": -90},
        "goal": {"d_left_cm": 12, "d_right_cm": 12},
    }


# -- shipped files ---------------------------------------------------------------------


def test_fig4_is_the_papers_task() -> None:
    problem = load_problem(PROBLEMS / "fig4.toml")
    assert problem.name == "fig4"
    assert problem.start == FingerState(0.07, 0.075, 3)
    assert problem.goal == FingerState(0.12, 0.12, 0)
    assert problem.model == problem.true_model == KinematicModel()
    assert problem.source == str(PROBLEMS / "fig4.toml")
    assert "Fig. 4" in problem.description
    # The paper's poses are feasible in the reference model.
    assert problem.model.feasible_modes(problem.start)
    assert problem.model.feasible_modes(problem.goal)


def test_fig5_is_the_papers_task() -> None:
    problem = load_problem(PROBLEMS / "fig5.toml")
    assert problem.name == "fig5"
    assert problem.start == FingerState(0.07, 0.07, 0)
    assert problem.goal == FingerState(0.12, 0.12, 0)
    assert load_problems(PROBLEMS / "fig5.toml") == [problem]


@pytest.mark.parametrize(
    ("stem", "same_orientation", "believed_side_m"),
    [("table2_task1", True, 0.025), ("table2_task2", False, 0.025), ("table2_task3", False, 0.020)],
)
def test_table2_sets_load(stem: str, same_orientation: bool, believed_side_m: float) -> None:
    problems = load_problems(PROBLEMS / f"{stem}.toml")
    assert [p.name for p in problems] == [f"{stem}-{i}" for i in range(1, 6)]
    for p in problems:
        assert (p.start.quarter_turns == p.goal.quarter_turns) is same_orientation
        assert p.model.obj.width_m == pytest.approx(believed_side_m)
        assert p.model.obj.is_square
        assert p.true_model.obj == KinematicModel().obj
        assert p.true_model.feasible_modes(p.start) and p.true_model.feasible_modes(p.goal)
        assert p.model.feasible_modes(p.start) and p.model.feasible_modes(p.goal)
    assert len({(p.start, p.goal) for p in problems}) == 5
    # Deterministic: loading again gives the same problems.
    assert load_problems(PROBLEMS / f"{stem}.toml") == problems


def test_every_shipped_file_loads_and_is_documented() -> None:
    readme = (PROBLEMS / "README.md").read_text(encoding="utf-8")
    files = sorted(PROBLEMS.glob("*.toml"))
    assert {f.name for f in files} >= {
        "fig4.toml", "fig5.toml", "table2_task1.toml", "table2_task2.toml", "table2_task3.toml"
    }
    for path in files:
        assert load_problems(path), path
        assert path.name in readme, f"{path.name} is not described in problems/README.md"


def test_load_problem_refuses_a_set_file() -> None:
    path = PROBLEMS / "table2_task1.toml"
    with pytest.raises(ConfigError) as info:
        load_problem(path)
    assert str(info.value).startswith(f"{path}: set: ")
    assert "load_problems" in str(info.value)


# -- defaults and units ----------------------------------------------------------------


def test_defaults_are_the_reference_hand() -> None:
    problem = problem_from_dict(minimal(), "somewhere/my_task.toml")
    hand, obj = problem.model.hand, problem.model.obj
    # REFERENCE.md section 1, written out (not taken from the code's own constants).
    assert hand.palm_width_m == pytest.approx(0.05)
    assert hand.finger_width_m == pytest.approx(0.01)
    assert hand.travel_min_m == pytest.approx(0.065)
    assert hand.travel_max_m == pytest.approx(0.13)
    assert hand.left_range.min_rad == pytest.approx(math.radians(42.5))
    assert hand.left_range.max_rad == pytest.approx(math.radians(142.5))
    assert hand.right_range.min_rad == pytest.approx(math.radians(37.5))
    assert hand.right_range.max_rad == pytest.approx(math.radians(137.5))
    assert (obj.width_m, obj.height_m) == pytest.approx((0.025, 0.025))
    assert problem.tolerances.position_m == pytest.approx(0.001)
    assert problem.tolerances.orientation_rad == pytest.approx(math.radians(10))
    assert problem.model is problem.true_model
    assert problem.name == "my_task"
    assert problem.description == ""
    assert problem.goal == FingerState(0.12, 0.12, 0)  # alpha_deg defaults to 0


def test_file_units_are_converted_to_si(tmp_path: Path) -> None:
    path = write(
        tmp_path,
        """
name = "units"
description = "cm and deg in, m and rad out"
[hand]
palm_width_cm = 6
finger_width_cm = 1.2
travel_min_cm = 6.0
travel_max_cm = 14.0
left_angle_deg = [40, 140]
right_angle_deg = [35.0, 135.0]
[object]
shape = "rectangle"
width_cm = 2.5
height_cm = 3.0
[tolerance]
position_cm = 0.5
orientation_deg = 5
[start]
d_left_cm = 8.5
d_right_cm = 9.25
alpha_deg = 180
[goal]
d_left_cm = 11
d_right_cm = 10
alpha_deg = 270
"""
        + "",
    )
    p = load_problem(path)
    hand = p.true_model.hand
    assert (hand.palm_width_m, hand.finger_width_m) == pytest.approx((0.06, 0.012))
    assert (hand.travel_min_m, hand.travel_max_m) == pytest.approx((0.06, 0.14))
    assert (hand.left_range.min_rad, hand.left_range.max_rad) == pytest.approx(
        (math.radians(40), math.radians(140))
    )
    assert (hand.right_range.min_rad, hand.right_range.max_rad) == pytest.approx(
        (math.radians(35), math.radians(135))
    )
    assert (p.true_model.obj.width_m, p.true_model.obj.height_m) == pytest.approx((0.025, 0.03))
    assert p.tolerances.position_m == pytest.approx(0.005)
    assert p.tolerances.orientation_rad == pytest.approx(math.radians(5))
    assert (p.start.d_left_m, p.start.d_right_m, p.start.quarter_turns) == pytest.approx((0.085, 0.0925, 2))
    assert p.goal.quarter_turns == 3
    assert p.name == "units"
    assert p.model is p.true_model


def test_model_section_overrides_only_what_it_names() -> None:
    data = minimal() | {
        "hand": {"palm_width_cm": 6.0},
        "object": {"side_cm": 2.5},
        "model": {"hand": {"finger_width_cm": 1.2}, "object": {"side_cm": 2.0}},
    }
    p = problem_from_dict(data, "<api>")
    assert p.true_model.obj.width_m == pytest.approx(0.025)
    assert p.model.obj.width_m == pytest.approx(0.02) and p.model.obj.is_square
    assert p.model.hand.palm_width_m == pytest.approx(0.06)  # from the true [hand]
    assert p.model.hand.finger_width_m == pytest.approx(0.012)
    assert p.true_model.hand.finger_width_m == pytest.approx(0.01)
    assert p.model.hand.left_range == p.true_model.hand.left_range
    assert p.model != p.true_model
    assert p.name == "problem"


def test_model_rectangle_defaults_to_the_true_object() -> None:
    data = minimal() | {
        "object": {"shape": "rectangle", "width_cm": 2.0, "height_cm": 3.0},
        "model": {"object": {"height_cm": 2.8}},
    }
    p = problem_from_dict(data, "<api>")
    assert (p.model.obj.width_m, p.model.obj.height_m) == pytest.approx((0.02, 0.028))


def test_out_of_range_states_load_fine() -> None:
    """Outside finger travel or joint limits is for the planner to report, not the loader."""
    data = {
        "start": {"d_left_cm": 1.0, "d_right_cm": 20.0, "alpha_deg": 90},
        "goal": {"d_left_cm": -3.0, "d_right_cm": 7.0},
    }
    p = problem_from_dict(data, "<api>")
    assert p.start == FingerState(0.01, 0.2, 1)
    assert not p.model.feasible_modes(p.start)
    assert not p.model.feasible_modes(p.goal)


def test_problem_defaults_are_unchanged() -> None:
    p = Problem(FingerState(0.07, 0.07), FingerState(0.12, 0.12))
    assert p.tolerances == Tolerances()
    assert p.name == "problem" and p.source is None and p.description == ""


# -- Cartesian poses -------------------------------------------------------------------

ROUND_TRIP = [
    (FingerState(0.07, 0.07, 0), Mode.SLIDE_RIGHT),
    (FingerState(0.07, 0.07, 0), Mode.SLIDE_LEFT),
    (FingerState(0.12, 0.12, 0), Mode.SLIDE_RIGHT),
    (FingerState(0.09, 0.11, 0), Mode.SLIDE_LEFT),
    (FingerState(0.10, 0.08, 1), Mode.SLIDE_RIGHT),
    (FingerState(0.07, 0.075, 3), Mode.SLIDE_LEFT),
    (FingerState(0.12, 0.12, 2), Mode.SLIDE_RIGHT),
]


@pytest.mark.parametrize(("state", "mode"), ROUND_TRIP)
def test_cartesian_pose_round_trip(state: FingerState, mode: Mode) -> None:
    model = KinematicModel()
    config = model.configuration(state, mode)
    pose = {
        "x_cm": config.object.x_m * 100,
        "y_cm": config.object.y_m * 100,
        "yaw_deg": math.degrees(config.object.yaw_rad),
        "mode": mode.value,
    }
    p = problem_from_dict({"start": {"d_left_cm": 7, "d_right_cm": 7}, "goal": pose}, "<api>")
    assert p.goal.quarter_turns == state.quarter_turns
    assert p.goal.d_left_m == pytest.approx(state.d_left_m, abs=1e-9)
    assert p.goal.d_right_m == pytest.approx(state.d_right_m, abs=1e-9)


@pytest.mark.parametrize("mode", [Mode.SLIDE_RIGHT, Mode.SLIDE_LEFT])
def test_cartesian_round_trip_includes_a_palm_corner_contact(mode: Mode) -> None:
    model = KinematicModel()
    state = FingerState(0.071, 0.101, 0)
    assert model.is_feasible(state, mode)
    assert bool(model.chain(state, mode).palm_corner)
    c = model.configuration(state, mode).object
    pose: dict[str, object] = {"x_cm": c.x_m * 100, "y_cm": c.y_m * 100, "yaw_deg": math.degrees(c.yaw_rad)}
    if mode is Mode.SLIDE_LEFT:  # slide_right is the default
        pose["mode"] = "slide_left"
    p = problem_from_dict({"start": pose, "goal": {"d_left_cm": 12, "d_right_cm": 12}}, "<api>")
    assert (p.start.d_left_m, p.start.d_right_m) == pytest.approx((0.071, 0.101), abs=1e-9)


def test_cartesian_pose_uses_the_believed_model() -> None:
    believed = KinematicModel(obj=Rectangle.square(0.02))
    state = FingerState(0.10, 0.10, 0)
    c = believed.configuration(state, Mode.SLIDE_RIGHT).object
    data = {
        "start": {"x_cm": c.x_m * 100, "y_cm": c.y_m * 100, "yaw_deg": math.degrees(c.yaw_rad)},
        "goal": {"d_left_cm": 12, "d_right_cm": 12},
        "model": {"object": {"side_cm": 2.0}},
    }
    p = problem_from_dict(data, "<api>")
    assert (p.start.d_left_m, p.start.d_right_m) == pytest.approx((0.10, 0.10), abs=1e-9)


def test_cartesian_yaw_off_the_chain_says_by_how_much() -> None:
    c = KinematicModel().configuration(FingerState(0.12, 0.12, 0), Mode.SLIDE_RIGHT).object
    yaw = math.degrees(c.yaw_rad) + 15.0  # same quarter turn, but 15 deg off the chain's yaw
    data = {"start": {"d_left_cm": 7, "d_right_cm": 7},
            "goal": {"x_cm": c.x_m * 100, "y_cm": c.y_m * 100, "yaw_deg": yaw}}
    with pytest.raises(ConfigError) as info:
        problem_from_dict(data, "poses.toml")
    message = str(info.value)
    assert message.startswith("poses.toml: goal.yaw_deg: ")
    assert "not on the closed chain" in message
    assert "15.0 deg off" in message
    # Within a wider orientation tolerance it loads.
    wider = data | {"tolerance": {"orientation_deg": 20}}
    assert problem_from_dict(wider, "poses.toml").goal.quarter_turns == 0


def test_cartesian_pose_without_a_finger_state_names_the_section() -> None:
    data = {"start": {"x_cm": 0.0, "y_cm": 0.5, "yaw_deg": 0}, "goal": {"d_left_cm": 12, "d_right_cm": 12}}
    with pytest.raises(ConfigError) as info:
        problem_from_dict(data, "poses.toml")
    message = str(info.value)
    assert message.startswith("poses.toml: start: expected an object pose with a finger state")
    assert "found none" in message


# -- bad input -------------------------------------------------------------------------

GOAL = "[goal]\nd_left_cm = 12\nd_right_cm = 12\n"
START = "[start]\nd_left_cm = 7\nd_right_cm = 7\n"
HAND = START + GOAL + "[hand]\n"

BAD = [
    # (file text, key in the message, fragments the message must contain)
    (HAND + "palm_width_cm = \"5\"\n", "hand.palm_width_cm",
     ["expected a number > 0 (cm)", "found the string '5'"]),
    (HAND + "finger_width_cm = true\n", "hand.finger_width_cm",
     ["expected a number > 0 (cm)", "found the boolean true"]),
    (HAND + "palm_width_cm = 0\n", "hand.palm_width_cm", ["expected a number > 0 (cm)", "found 0"]),
    (HAND + "travel_min_cm = -1.0\n", "hand.travel_min_cm", ["> 0", "found -1.0"]),
    (HAND + "palm_width_cm = nan\n", "hand.palm_width_cm", ["expected a finite number", "nan"]),
    (HAND + "travel_max_cm = inf\n", "hand.travel_max_cm", ["expected a finite number", "inf"]),
    (HAND + "travel_min_cm = 13\ntravel_max_cm = 6.5\n", "hand.travel_max_cm",
     ["travel_min_cm < travel_max_cm", "found 13 >= 6.5"]),
    (HAND + "left_angle_deg = [142.5, 42.5]\n", "hand.left_angle_deg",
     ["min < max", "found [142.5, 42.5]"]),
    (HAND + "right_angle_deg = [40, 40]\n", "hand.right_angle_deg", ["min < max", "found [40, 40]"]),
    (HAND + "right_angle_deg = [40]\n", "hand.right_angle_deg",
     ["two numbers [min, max]", "an array of 1 item"]),
    (HAND + "left_angle_deg = [40, \"90\"]\n", "hand.left_angle_deg",
     ["two numbers", "the string '90'"]),
    (HAND + "left_angle_deg = [40, nan]\n", "hand.left_angle_deg", ["finite", "nan"]),
    (START + GOAL + "hand = 5\n", "hand", ["expected a table", "found 5"]),
    (START + GOAL + "[object]\nside_cm = -2.5\n", "object.side_cm", ["> 0 (cm)", "found -2.5"]),
    (START + GOAL + "[object]\nshape = \"rectangle\"\nwidth_cm = 0\n", "object.width_cm", ["> 0", "found 0"]),
    (START + GOAL + "[object]\nwidth_cm = 2.0\n", "object.width_cm", ["shape = 'square'", "rectangle"]),
    (START + GOAL + "[object]\nshape = \"rectangle\"\nside_cm = 2.0\n", "object.side_cm",
     ["width_cm and height_cm", "found side_cm"]),
    (START + GOAL + "[model.object]\nside_cm = 0\n", "model.object.side_cm", ["> 0", "found 0"]),
    (START + GOAL + "[model.hand]\nleft_angle_deg = [90, 10]\n", "model.hand.left_angle_deg", ["min < max"]),
    (START + GOAL + "[tolerance]\nposition_cm = 0\n", "tolerance.position_cm", ["> 0 (cm)", "found 0"]),
    (START + GOAL + "[tolerance]\norientation_deg = \"ten\"\n", "tolerance.orientation_deg",
     ["a number > 0 (deg)", "the string 'ten'"]),
    (GOAL + "[start]\nd_left_cm = 7\nd_right_cm = 7\nalpha_deg = 45\n", "start.alpha_deg",
     ["expected a multiple of 90", "found 45"]),
    (GOAL + "[start]\nd_left_cm = nan\nd_right_cm = 7\n", "start.d_left_cm", ["finite", "nan"]),
    (GOAL + "[start]\nd_left_cm = 7\nd_right_cm = -inf\n", "start.d_right_cm", ["finite", "-inf"]),
    (GOAL + "[start]\nd_left_cm = 7\n", "start.d_right_cm", ["expected a number (cm)", "found no such key"]),
    (GOAL + "[start]\nd_left_cm = 7\nd_right_cm = [7]\n", "start.d_right_cm", ["a number (cm)", "an array"]),
    (GOAL + "[start]\nd_left_cm = 7\nd_right_cm = 7\nx_cm = 2.5\n", "start",
     ["expected finger-space keys", "or Cartesian keys", "found both (d_left_cm, d_right_cm, x_cm)"]),
    (GOAL + "[start]\n", "start", ["expected finger-space keys", "found an empty table"]),
    (GOAL + "[start]\nx_cm = 2.5\n", "start.y_cm", ["expected a number (cm)", "found no such key"]),
    (GOAL + "[start]\nx_cm = 2.5\ny_cm = 10.7\nyaw_deg = true\n", "start.yaw_deg",
     ["a number (deg)", "the boolean true"]),
    (GOAL, "start", ["expected a [start] table", "found no such section"]),
    (START, "goal", ["expected a [goal] table", "found no such section"]),
    (START + GOAL + "name = 3\n", "name", ["expected a string", "found 3"]),
    (START + GOAL + "[set]\ncount = 5\nseed = 1\n", "set", ["expected either [set] or [start] and [goal]"]),
]


@pytest.mark.parametrize(
    ("text", "key", "fragments"), BAD, ids=[f"{i}-{case[1]}" for i, case in enumerate(BAD)]
)
def test_bad_input_names_file_and_key(tmp_path: Path, text: str, key: str, fragments: list[str]) -> None:
    # Top-level keys must precede the tables in TOML: move a trailing "name = ..." up.
    lines = text.splitlines()
    top = [line for line in lines if line.startswith(("name =", "hand ="))]
    path = write(tmp_path, "\n".join(top + [line for line in lines if line not in top]) + "\n")
    with pytest.raises(ConfigError) as info:
        load_problems(path)
    message = str(info.value)
    assert message.startswith(f"{path}: {key}: "), message
    for fragment in fragments:
        assert fragment in message, (fragment, message)
    assert "\n" not in message


def test_missing_file(tmp_path: Path) -> None:
    path = tmp_path / "nowhere.toml"
    with pytest.raises(ConfigError) as info:
        load_problem(path)
    assert str(info.value) == f"{path}: expected a problem file (TOML), found no such file"
    with pytest.raises(ConfigError):
        load_problems(path)


def test_malformed_toml_gives_line_and_column(tmp_path: Path) -> None:
    path = write(tmp_path, START + "[goal]\nd_left_cm = 12\nd_right_cm = = 12\n")
    with pytest.raises(ConfigError) as info:
        load_problem(path)
    message = str(info.value)
    assert message.startswith(f"{path}: expected valid TOML, found a syntax error at line 6, column 14: ")
    assert "\n" not in message


def test_malformed_toml_at_end_of_document(tmp_path: Path) -> None:
    path = write(tmp_path, START + "[goal]\nd_left_cm = [12,")
    with pytest.raises(ConfigError, match=r"syntax error at line 5, column \d+: "):
        load_problem(path)


def test_non_utf8_file(tmp_path: Path) -> None:
    path = tmp_path / "latin1.toml"
    path.write_bytes(b"name = \"caf\xe9\"\n")
    with pytest.raises(ConfigError, match="expected UTF-8 text"):
        load_problem(path)


@pytest.mark.parametrize(
    ("text", "key", "suggestion"),
    [
        (START + GOAL + "[hand]\npalm_widht_cm = 5\n", "hand.palm_widht_cm", "palm_width_cm"),
        (START + GOAL + "[object]\nsize_cm = 2.5\n", "object.size_cm", "side_cm"),
        ("[strat]\nd_left_cm = 7\n" + GOAL, "strat", "start"),
        (GOAL + "[start]\nd_left = 7\nd_right_cm = 7\n", "start.d_left", "d_left_cm"),
        (START + GOAL + "[model.hnad]\npalm_width_cm = 5\n", "model.hnad", "hand"),
        (START + GOAL + "[model.object]\nsid_cm = 2\n", "model.object.sid_cm", "side_cm"),
        (START + GOAL + "[tolerance]\npostion_cm = 0.1\n", "tolerance.postion_cm", "position_cm"),
        (START + "[goal]\nx_cm = 2.5\ny_cm = 10.7\nmode = \"slide_rigth\"\n", "goal.mode", "slide_right"),
        (START + GOAL + "[object]\nshape = \"sqaure\"\n", "object.shape", "square"),
    ],
)
def test_unknown_key_suggests_the_closest(tmp_path: Path, text: str, key: str, suggestion: str) -> None:
    path = write(tmp_path, text)
    with pytest.raises(UnknownNameError) as info:
        load_problem(path)
    message = str(info.value)
    assert message.startswith(f"{path}: {key}: expected one of ")
    assert message.endswith(f"did you mean {suggestion!r}?")
    assert isinstance(info.value, KeyError) and isinstance(info.value, ConfigError)


def test_unknown_key_without_a_close_match_lists_the_keys() -> None:
    with pytest.raises(UnknownNameError) as info:
        problem_from_dict(minimal() | {"zzz": 1}, "<api>")
    message = str(info.value)
    assert message.startswith("<api>: zzz: expected one of name, description, hand,")
    assert "found unknown key 'zzz'" in message and "did you mean" not in message


def test_non_table_data_is_refused() -> None:
    with pytest.raises(ConfigError, match="expected a table of problem data"):
        problem_from_dict([1, 2], "<api>")  # type: ignore[arg-type]


def test_the_shipped_start_goal_text_loads(tmp_path: Path) -> None:
    """The module's own example text is valid (guards the BAD cases' building blocks)."""
    assert load_problem(write(tmp_path, START_GOAL)).start == FingerState(0.07, 0.075, 3)
    assert load_problem(write(tmp_path, START + GOAL, "ok.toml")).name == "ok"


def test_limits_section_converts_degrees_and_rejects_negative_switch_time(tmp_path: Path) -> None:
    import math

    from vfopt.model.limits import MotionLimits

    base = "[start]\nd_left_cm = 7\nd_right_cm = 7\n[goal]\nd_left_cm = 9\nd_right_cm = 9\n"
    path = tmp_path / "limits.toml"
    path.write_text(base + "[limits]\nmax_finger_speed_deg_s = 90\nfriction_switch_s = 0.2\n")
    problem = load_problem(path)
    assert problem.limits.max_finger_speed_rad_s == pytest.approx(math.pi / 2)
    assert problem.limits.friction_switch_s == 0.2
    assert problem.limits.max_finger_accel_rad_s2 == MotionLimits().max_finger_accel_rad_s2
    path.write_text(base + "[limits]\nfriction_switch_s = -1\n")
    with pytest.raises(ConfigError, match=r"limits\.friction_switch_s: expected a number >= 0"):
        load_problem(path)
