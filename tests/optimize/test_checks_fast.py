"""The trajectory checks' ``math`` paths against their numpy references: the same doubles, the same messages."""

from __future__ import annotations

from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

from vfopt.model import FingerState, KinematicModel, Mode, Rectangle
from vfopt.model import kinematics as kin
from vfopt.model.contact import pad_gaps
from vfopt.model.roll import roll_feasible
from vfopt.optimize import checks
from vfopt.optimize.checks import TrajectoryColumns
from vfopt.optimize.timing import time_parametrize
from vfopt.planning.registry import REGISTRY
from vfopt.problem import Problem, load_problems
from vfopt.trajectory import Trajectory

MODELS = [KinematicModel(), KinematicModel(obj=Rectangle(0.02, 0.03))]
PROBLEMS = [
    Problem(FingerState(0.070, 0.075, 3), FingerState(0.12, 0.12, 0), name="fig4"),
    Problem(FingerState(0.07, 0.07, 0), FingerState(0.12, 0.12, 0), name="fig5"),
    *load_problems(Path(__file__).resolve().parents[2] / "problems" / "one_roll50.toml")[:3],
]


@pytest.mark.parametrize("model", MODELS, ids=["cube", "rectangle"])
@pytest.mark.parametrize("n", [13, 40])
def test_the_math_closed_form_gives_the_array_paths_doubles(model: KinematicModel, n: int) -> None:
    """What the check compares against (``chain_angles``, one state in ``math``) is, to the last bit,
    what the numpy check computed (``chain`` on arrays of a segment's states)."""
    hand, obj = model.hand, model.obj
    rng = np.random.default_rng(11 + n)
    compared = 0
    for mode in (Mode.SLIDE_LEFT, Mode.SLIDE_RIGHT):
        for k in range(4):
            d_left = rng.uniform(hand.travel_min_m, hand.travel_max_m, n)
            d_right = rng.uniform(hand.travel_min_m, hand.travel_max_m, n)
            sol = kin.chain(hand, obj, mode, d_left, d_right, k)
            for i in range(n):
                _, left, right = kin.chain_angles(hand, obj, mode, float(d_left[i]), float(d_right[i]), k)
                assert left.hex() == float(sol.theta_left[i]).hex(), (mode, k, d_left[i], d_right[i])
                assert right.hex() == float(sol.theta_right[i]).hex(), (mode, k, d_left[i], d_right[i])
                compared += 1
    assert compared == 8 * n


def _trajectories() -> list[tuple[Problem, Trajectory]]:
    planner = REGISTRY.create("wastar-smooth")
    out = []
    for problem in PROBLEMS:
        plan = planner.solve(problem)
        assert plan.success, problem.name
        out.append((problem, time_parametrize(problem, plan)))
    return out


def _moved(trajectory: Trajectory, rng: np.random.Generator, offsets: list[float]) -> Trajectory:
    """``trajectory`` with a few slide samples' angles moved by ``offsets`` (one sample each)."""
    samples = list(trajectory.samples)
    slides = [i for i, s in enumerate(samples) if s.mode in (Mode.SLIDE_LEFT, Mode.SLIDE_RIGHT)]
    for i, offset in zip(rng.choice(slides, size=len(offsets), replace=False).tolist(), offsets):
        s = samples[i]
        if rng.random() < 0.5:
            samples[i] = replace(s, theta_left_rad=s.theta_left_rad + offset)
        else:
            samples[i] = replace(s, theta_right_rad=s.theta_right_rad + offset)
    return Trajectory(tuple(samples))


def test_the_math_check_reports_what_the_numpy_check_reports() -> None:
    rng = np.random.default_rng(4)
    reported = 0
    for problem, trajectory in _trajectories():
        model = problem.model
        cases = [trajectory] + [
            _moved(trajectory, rng, offsets)
            for offsets in ([0.5e-7], [1.5e-7], [-2e-6, 3e-7], [float("nan")], [1e-3, 2e-3, 3e-3, 4e-3, -5e-3, 1e-4])
            for _ in range(3)
        ]
        for case in cases:
            cols = TrajectoryColumns.of(case)
            fast = checks._closed_form_mismatches(cols, model)
            assert fast == checks._closed_form_mismatches_numpy(cols, model)
            reported += bool(fast)
        assert checks._closed_form_mismatches(TrajectoryColumns.of(trajectory), model) == []
    assert reported >= 3 * 4 * len(PROBLEMS)  # every case moved beyond the tolerance was reported


def test_a_state_math_refuses_takes_the_numpy_path() -> None:
    problem, trajectory = _trajectories()[0]
    samples = list(trajectory.samples)
    i = next(i for i, s in enumerate(samples) if s.mode is Mode.SLIDE_RIGHT)
    samples[i] = replace(samples[i], state=replace(samples[i].state, d_right_m=float("inf")))
    cols = TrajectoryColumns.of(Trajectory(tuple(samples)))
    with np.errstate(invalid="ignore"):
        expected = checks._closed_form_mismatches_numpy(cols, problem.model)
        assert checks._closed_form_mismatches(cols, problem.model) == expected
    assert any(f.startswith(f"sample {i} (slide_right)") for f in expected)


def _residuals_by_pad_gaps(trajectory: Trajectory, model: KinematicModel) -> np.ndarray:
    """chain_residuals as written on PadGaps.residual (the reference of the shared reductions)."""
    cols = TrajectoryColumns.of(trajectory)
    gaps = pad_gaps(model.hand, model.obj, cols.theta_left, cols.theta_right, cols.x, cols.y, cols.yaw)
    left, right = np.asarray(gaps.residual("left")), np.asarray(gaps.residual("right"))
    pinned = np.maximum(np.abs(gaps.left.min(axis=-1)), np.abs(gaps.right.min(axis=-1)))
    penetration = np.maximum(0.0, -np.minimum(gaps.left.min(axis=-1), gaps.right.min(axis=-1)))
    roll = np.maximum(pinned, penetration)
    modes = cols.modes
    return np.where([m is Mode.SLIDE_RIGHT for m in modes], left, np.where(
        [m is Mode.SLIDE_LEFT for m in modes], right,
        np.where([m is Mode.ROTATE for m in modes], roll, np.minimum(left, right))))


def test_chain_residuals_are_the_pad_gaps_residuals_to_the_last_bit() -> None:
    rng = np.random.default_rng(8)
    for problem, trajectory in _trajectories():
        for case in [trajectory] + [_moved(trajectory, rng, [1e-4, -3e-3, 2e-6]) for _ in range(4)]:
            samples = list(case.samples)
            i = int(rng.integers(len(samples)))  # and an object moved off its chain
            samples[i] = replace(samples[i], object=replace(samples[i].object, x_m=samples[i].object.x_m + 1e-4))
            for moved in (case, Trajectory(tuple(samples))):
                ours = checks.chain_residuals(moved, problem.model)
                assert ours.tobytes() == _residuals_by_pad_gaps(moved, problem.model).tobytes()
                assert moved is case or ours[i] > checks.CHAIN_TOL_M


@pytest.mark.parametrize("model", MODELS, ids=["cube", "rectangle"])
def test_roll_fits_answers_what_roll_feasible_answers(model: KinematicModel) -> None:
    hand, obj = model.hand, model.obj
    rng = np.random.default_rng(21)
    answers = []
    for _ in range(4000):
        ccw, k = bool(rng.integers(2)), int(rng.integers(4))
        d_left, d_right = rng.uniform(hand.travel_min_m - 0.005, hand.travel_max_m + 0.005, 2).tolist()
        expected = bool(roll_feasible(hand, obj, ccw, d_left, d_right, k))
        assert checks.roll_fits(model, ccw, FingerState(d_left, d_right, k)) is expected, (ccw, d_left, d_right, k)
        answers.append(expected)
    assert 0.02 < np.mean(answers) < 0.98
    # Across the boundary: sweeps of d_R through states that roll and states that do not.
    crossings = 0
    for ccw in (True, False):
        for k in range(4):
            for d_left in np.linspace(hand.travel_min_m, hand.travel_max_m, 7).tolist():
                d_right = np.linspace(hand.travel_min_m, hand.travel_max_m, 301)
                expected = roll_feasible(hand, obj, ccw, d_left, d_right, k)
                ours = [checks.roll_fits(model, ccw, FingerState(d_left, d, k)) for d in d_right.tolist()]
                assert ours == expected.tolist()
                crossings += int(np.count_nonzero(np.diff(expected.astype(int))))
    assert crossings > 20


def test_the_metrics_path_length_is_the_trajectorys_to_the_last_bit() -> None:
    rng = np.random.default_rng(9)
    for problem, trajectory in _trajectories():
        for case in [trajectory, _moved(trajectory, rng, [1e-3]), Trajectory(trajectory.samples[:1])]:
            metrics = checks.trajectory_metrics(case, problem)
            assert float(metrics.path_length_m).hex() == float(case.path_length_m).hex()
        assert checks.trajectory_metrics(trajectory, problem).path_length_m > 0.01
