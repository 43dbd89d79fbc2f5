"""Independent checks and metrics of a :class:`~vfopt.trajectory.Trajectory`.

Every trajectory the refiner returns passes :func:`trajectory_violations`, which uses only
the contact geometry (:func:`vfopt.model.contact.pad_gaps`), the limits of the problem and
the numpy closed forms, never the NLP's own expressions:

- each sample is on its mode's closed chain: in a slide, flush on the sticking pad, touching
  the other, penetrating neither; in a roll, the pinned corners on both pads and no corner
  in a pad (the four-bar); residual <= ``CHAIN_TOL_M``;
- a slide sample's angles are the closed form's at its finger state;
- joint angles and finger travel within the hand's limits;
- finger speed between consecutive samples at most ``max_finger_speed_rad_s``, and every
  change of friction configuration given ``friction_switch_s`` of standstill.

Pure numpy.
"""

from __future__ import annotations

import math
import operator
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from vfopt.model import Configuration, FingerState, KinematicModel, Mode, ObjectPose
from vfopt.model import kinematics as kin
from vfopt.model.contact import pad_gaps
from vfopt.model.roll import PENETRATION_TOL_M, ROLL_SAMPLES, roll_chain, roll_shift
from vfopt.problem import Problem
from vfopt.trajectory import Trajectory, TrajectorySample

CHAIN_TOL_M = 1e-6
"""Largest accepted distance of a sample from its closed chain (the issue's 1e-6 m)."""
ANGLE_TOL_RAD = 1e-7
"""Slack of joint limits and of a slide sample's angles against the closed form."""
TRAVEL_TOL_M = 1e-9
SPEED_RTOL = 1e-6
"""Relative slack of the speed check (the NLP's constraint tolerance is far below it)."""
TIME_TOL_S = 1e-9
GOAL_STATE_TOL_M = 1e-6
"""A trajectory reaches the goal when its last finger state is this close (max norm)."""


@dataclass(frozen=True, slots=True)
class TrajectoryMetrics:
    """What the issue measures of a trajectory.

    ``duration_s`` includes the friction switches; ``path_length_m`` is the polyline
    through the object centres of the samples; ``switches`` changes of friction
    configuration; ``goal_error_m`` the distance of the final object centre from the goal
    pose (the goal state on the final sample's chain); ``goal_reached`` whether the final
    finger state is the goal's; ``max_violation_m`` the largest chain residual;
    ``max_finger_speed_rad_s`` the fastest finger between two samples.
    """

    duration_s: float
    path_length_m: float
    switches: int
    goal_error_m: float
    goal_reached: bool
    max_violation_m: float
    max_finger_speed_rad_s: float
    samples: int


def sample(t_s: float, mode: Mode, config: Configuration) -> TrajectorySample:
    """A sample of ``config`` at time ``t_s`` with ``mode`` in force."""
    return TrajectorySample(t_s, mode, config.theta_left_rad, config.theta_right_rad, config.state, config.object)


def friction_changes(a: Mode, b: Mode) -> bool:
    """Whether going from mode ``a`` to ``b`` switches a friction surface (none at the start)."""
    if Mode.NONE in (a, b):
        return False
    return a.friction != b.friction


def step_time(limits_speed: float, switch_s: float, a: TrajectorySample, b: TrajectorySample) -> float:
    """Least time from sample ``a`` to ``b``: the friction switch, then the slower finger at full speed."""
    move = max(abs(b.theta_left_rad - a.theta_left_rad), abs(b.theta_right_rad - a.theta_right_rad))
    return (switch_s if friction_changes(a.mode, b.mode) else 0.0) + move / limits_speed


@dataclass(frozen=True, slots=True)
class TrajectoryColumns:
    """A trajectory's samples as columns, read in one pass: what the checks and metrics compute on.

    Each array holds the samples' own floats in order (contiguous float64), so a check on the
    columns computes what it computed on arrays made from the samples one attribute at a time.
    """

    t: np.ndarray
    theta_left: np.ndarray
    theta_right: np.ndarray
    d_left: np.ndarray
    d_right: np.ndarray
    x: np.ndarray
    y: np.ndarray
    yaw: np.ndarray
    modes: tuple[Mode, ...]
    quarter_turns: tuple[int, ...]

    @classmethod
    def of(cls, trajectory: Trajectory) -> TrajectoryColumns:
        samples = trajectory.samples
        rows = [
            (s.t_s, s.theta_left_rad, s.theta_right_rad, s.state.d_left_m, s.state.d_right_m, s.object.x_m,
             s.object.y_m, s.object.yaw_rad)
            for s in samples
        ]
        # One array, then one contiguous row per column (a transposed copy).
        table = np.array(rows, dtype=float).reshape(len(rows), 8).T.copy()
        t, theta_left, theta_right, d_left, d_right, x, y, yaw = table
        modes, turns = tuple(s.mode for s in samples), tuple(s.state.quarter_turns for s in samples)
        return cls(t, theta_left, theta_right, d_left, d_right, x, y, yaw, modes, turns)


def chain_residuals(
    trajectory: Trajectory, model: KinematicModel, *, columns: TrajectoryColumns | None = None
) -> np.ndarray:
    """Distance (m) of each sample from the closed chain of its mode (0 when exact); ``columns``
    is the trajectory's :class:`TrajectoryColumns` when the caller has them."""
    samples = trajectory.samples
    if not samples:
        return np.zeros(0)
    cols = columns if columns is not None else TrajectoryColumns.of(trajectory)
    gaps = pad_gaps(model.hand, model.obj, cols.theta_left, cols.theta_right, cols.x, cols.y, cols.yaw)
    # PadGaps.residual("left") and ("right") and the roll's residual share their reductions: each is
    # taken once here (the same operations on the same arrays, so the same doubles).
    low_left, low_right = gaps.left.min(axis=-1), gaps.right.min(axis=-1)
    touch_left, touch_right = np.abs(low_left), np.abs(low_right)
    penetration = np.maximum(0.0, -np.minimum(low_left, low_right))
    flush_left = np.abs(np.sort(gaps.left, axis=-1)[..., :2]).max(axis=-1)
    flush_right = np.abs(np.sort(gaps.right, axis=-1)[..., :2]).max(axis=-1)
    left = np.maximum(np.maximum(flush_left, touch_right), penetration)  # flush on the left pad
    right = np.maximum(np.maximum(flush_right, touch_left), penetration)
    # A roll: one corner pinned on each pad, no corner in a pad (not flush on either).
    roll = np.maximum(np.maximum(touch_left, touch_right), penetration)
    modes = cols.modes
    out = np.where(
        [m is Mode.SLIDE_RIGHT for m in modes],
        left,
        np.where(
            [m is Mode.SLIDE_LEFT for m in modes],
            right,
            np.where([m is Mode.ROTATE for m in modes], roll, np.minimum(left, right)),
        ),
    )
    return np.asarray(out, dtype=float)


def goal_pose(model: KinematicModel, goal: FingerState, final_mode: Mode) -> ObjectPose | None:
    """The object pose of ``goal`` on the chain the trajectory ends on (None if it has none)."""
    modes: Sequence[Mode] = (final_mode,) if final_mode in (Mode.SLIDE_LEFT, Mode.SLIDE_RIGHT) else (
        Mode.SLIDE_RIGHT,
        Mode.SLIDE_LEFT,
    )
    for mode in modes:
        if model.is_feasible(goal, mode):
            return model.configuration(goal, mode).object
    return None


def _final_chain(trajectory: Trajectory) -> Mode:
    """The sliding chain of the last sample (a roll ends flush, on the chain it rolled onto)."""
    return trajectory.samples[-1].mode


def trajectory_metrics(
    trajectory: Trajectory,
    problem: Problem,
    *,
    residuals: np.ndarray | None = None,
    columns: TrajectoryColumns | None = None,
) -> TrajectoryMetrics:
    """The metrics of ``trajectory``; ``residuals`` is its :func:`chain_residuals` and ``columns``
    its :class:`TrajectoryColumns` when the caller has them."""
    model = problem.model
    samples = trajectory.samples
    if not samples:
        return TrajectoryMetrics(0.0, 0.0, 0, math.inf, False, 0.0, 0.0, 0)
    cols = columns if columns is not None else TrajectoryColumns.of(trajectory)
    if residuals is None:
        residuals = chain_residuals(trajectory, model, columns=cols)
    last = samples[-1]
    reached = _state_error(last.state, problem.goal) <= GOAL_STATE_TOL_M
    target = goal_pose(model, problem.goal, _final_chain(trajectory))
    error = math.inf if target is None else last.object.distance_to(target)
    # Trajectory.path_length_m's sum on the columns' floats (the samples' own), without the pose objects.
    xs, ys = cols.x.tolist(), cols.y.tolist()
    path_length = sum(map(math.hypot, map(operator.sub, xs, xs[1:]), map(operator.sub, ys, ys[1:])))
    return TrajectoryMetrics(
        duration_s=trajectory.duration_s,
        path_length_m=path_length,
        switches=trajectory.switches,
        goal_error_m=error,
        goal_reached=reached,
        max_violation_m=float(residuals.max()),
        max_finger_speed_rad_s=_fastest(*_steps(cols)),
        samples=len(samples),
    )


def _steps(cols: TrajectoryColumns) -> tuple[np.ndarray, np.ndarray]:
    r"""(dt, move) of each pair of consecutive samples: the time between them and the larger
    finger rotation, :math:`\max(|\Delta\theta_L|, |\Delta\theta_R|)`."""
    left, right = cols.theta_left, cols.theta_right
    return np.diff(cols.t), np.maximum(np.abs(np.diff(left)), np.abs(np.diff(right)))


def _fastest(dt: np.ndarray, move: np.ndarray) -> float:
    """The fastest finger between two samples: inf if one moves in no time; a NaN pair is skipped."""
    ahead = dt > 0
    if np.any(~ahead & (move > 0)):
        return math.inf
    with np.errstate(divide="ignore", invalid="ignore"):
        speeds = move[ahead] / dt[ahead]
    speeds = speeds[~np.isnan(speeds)]
    return float(max(0.0, speeds.max())) if speeds.size else 0.0


def trajectory_violations(
    trajectory: Trajectory,
    problem: Problem,
    *,
    require_goal: bool = True,
    residuals: np.ndarray | None = None,
    columns: TrajectoryColumns | None = None,
) -> list[str]:
    """Everything wrong with ``trajectory`` for ``problem``; an empty list when it is valid.

    With ``require_goal`` the last finger state must be the problem's goal (within
    ``GOAL_STATE_TOL_M``). The first sample must be the problem's start. ``residuals`` is
    the trajectory's :func:`chain_residuals` and ``columns`` its :class:`TrajectoryColumns` when
    the caller has them.

    Each family of checks runs on arrays first; only a family that finds something is
    walked sample by sample, for the messages (the same list, in the same order, as a walk
    of every sample).
    """
    model = problem.model
    samples = trajectory.samples
    if not samples:
        return ["the trajectory has no samples"]
    found: list[str] = []
    if _state_error(samples[0].state, problem.start) > GOAL_STATE_TOL_M:
        found.append(f"sample 0: state {_fmt(samples[0].state)} is not the problem's start {_fmt(problem.start)}")
    cols = columns if columns is not None else TrajectoryColumns.of(trajectory)
    if residuals is None:
        residuals = chain_residuals(trajectory, model, columns=cols)
    for i in np.flatnonzero(residuals > CHAIN_TOL_M)[:5]:
        found.append(f"sample {i} ({samples[i].mode.value}): off its closed chain by {residuals[i]:.2e} m")
    if not _within_limits(cols, model):
        found += _limit_violations(samples, model)
    found += _closed_form_mismatches(cols, model)
    speed = problem.limits.max_finger_speed_rad_s
    switch_s = problem.limits.friction_switch_s
    dt, move = _steps(cols)
    modes = cols.modes
    switches = np.array([a is not b and friction_changes(a, b) for a, b in zip(modes, modes[1:])], dtype=bool)
    needed = np.where(switches, switch_s, 0.0) + move / (speed * (1.0 + SPEED_RTOL))
    for i in np.flatnonzero(dt < needed - TIME_TOL_S) + 1:
        found.append(
            f"sample {i}: {dt[i - 1]:.6f} s after the previous one, {needed[i - 1]:.6f} s needed "
            f"(finger speed limit {speed:.4f} rad/s, friction switch {switch_s:g} s)"
        )
    if require_goal:
        error = _state_error(samples[-1].state, problem.goal)
        if error > GOAL_STATE_TOL_M:
            found.append(f"the last state {_fmt(samples[-1].state)} is not the goal {_fmt(problem.goal)}")
    return found


def _within_limits(cols: TrajectoryColumns, model: KinematicModel) -> bool:
    """Whether every sample's joint angles and finger travel are within the hand's limits (NaN is not)."""
    hand = model.hand
    left, right = cols.theta_left, cols.theta_right
    return bool(
        np.all((hand.left_range.min_rad - ANGLE_TOL_RAD <= left) & (left <= hand.left_range.max_rad + ANGLE_TOL_RAD))
        and np.all(
            (hand.right_range.min_rad - ANGLE_TOL_RAD <= right) & (right <= hand.right_range.max_rad + ANGLE_TOL_RAD)
        )
        and all(
            np.all((hand.travel_min_m - TRAVEL_TOL_M <= d) & (d <= hand.travel_max_m + TRAVEL_TOL_M))
            for d in (cols.d_left, cols.d_right)
        )
    )


def _limit_violations(samples: Sequence[TrajectorySample], model: KinematicModel) -> list[str]:
    """The messages of every joint angle and finger travel outside the hand's limits, sample by sample."""
    hand = model.hand
    found: list[str] = []
    for i, s in enumerate(samples):
        for name, theta, limits in (
            ("theta_left", s.theta_left_rad, hand.left_range),
            ("theta_right", s.theta_right_rad, hand.right_range),
        ):
            if not limits.min_rad - ANGLE_TOL_RAD <= theta <= limits.max_rad + ANGLE_TOL_RAD:
                found.append(
                    f"sample {i}: {name} {math.degrees(theta):.4f} deg outside its range "
                    f"[{math.degrees(limits.min_rad):.4f}, {math.degrees(limits.max_rad):.4f}] deg"
                )
        for name, d in (("d_left", s.state.d_left_m), ("d_right", s.state.d_right_m)):
            if not hand.travel_min_m - TRAVEL_TOL_M <= d <= hand.travel_max_m + TRAVEL_TOL_M:
                found.append(f"sample {i}: {name} {d * 100:.4f} cm outside finger travel")
    return found


def _closed_form_mismatches(cols: TrajectoryColumns, model: KinematicModel) -> list[str]:
    """A slide sample's angles must be the closed form's at its state.

    One state at a time in ``math`` (:func:`vfopt.model.kinematics.chain_angles`: the array
    path's operations in the same order, the same doubles; 39 states in about a third of the
    time of three 13-state numpy calls, which cost some 70 us each whatever their size); the
    messages of :func:`_closed_form_mismatches_numpy`, in its order. A state that ``math``
    refuses (an infinite coordinate: numpy makes it nan) takes the numpy path.
    """
    hand, obj = model.hand, model.obj
    angles = kin.chain_angles
    tol = ANGLE_TOL_RAD
    # (mode, k) in the order of their first sample, as the numpy path groups them.
    groups: dict[tuple[Mode, int], list[tuple[int, float]]] = {}
    rows = zip(cols.modes, cols.quarter_turns, cols.d_left.tolist(), cols.d_right.tolist(),
               cols.theta_left.tolist(), cols.theta_right.tolist())
    group: tuple[Mode | None, int] = (None, 0)
    bad: list[tuple[int, float]] = []
    try:
        for i, (mode, k, d_left, d_right, theta_left, theta_right) in enumerate(rows):
            if mode is not Mode.SLIDE_LEFT and mode is not Mode.SLIDE_RIGHT:
                continue
            if mode is not group[0] or k != group[1]:  # a segment's samples share theirs: one look-up a segment
                group = (mode, k)
                bad = groups.setdefault((mode, k), [])
            _, left, right = angles(hand, obj, mode, d_left, d_right, k)
            a, b = abs(left - theta_left), abs(right - theta_right)
            if not (a <= tol and b <= tol):
                bad.append((i, _nan_max(a, b)))
    except (ValueError, ZeroDivisionError, OverflowError):
        return _closed_form_mismatches_numpy(cols, model)
    return [
        f"sample {i} ({mode.value}): angles differ from the closed form at its state by {off:.2e} rad"
        for (mode, _), bad in groups.items()
        for i, off in bad[:3]
    ]


def _nan_max(a: float, b: float) -> float:
    """``np.maximum`` of two floats: the larger, or nan where either is nan."""
    if a != a:
        return a
    return b if b != b or b > a else a


def _closed_form_mismatches_numpy(cols: TrajectoryColumns, model: KinematicModel) -> list[str]:
    """:func:`_closed_form_mismatches` on arrays: one :func:`vfopt.model.kinematics.chain` call per
    chain and k (the reference the ``math`` path is tested against)."""
    found: list[str] = []
    groups: dict[tuple[Mode, int], list[int]] = {}
    for i, (mode, k) in enumerate(zip(cols.modes, cols.quarter_turns)):
        if mode is Mode.SLIDE_LEFT or mode is Mode.SLIDE_RIGHT:
            groups.setdefault((mode, k), []).append(i)
    for (mode, k), indices in groups.items():
        sol = kin.chain(model.hand, model.obj, mode, cols.d_left[indices], cols.d_right[indices], k)
        off = np.maximum(
            np.abs(sol.theta_left - cols.theta_left[indices]),
            np.abs(sol.theta_right - cols.theta_right[indices]),
        )
        bad = ~(off <= ANGLE_TOL_RAD)
        for j in np.flatnonzero(bad)[:3]:
            found.append(
                f"sample {indices[j]} ({mode.value}): angles differ from the closed form at its state by "
                f"{off[j]:.2e} rad"
            )
    return found


_ROLL_PHI = np.linspace(0.0, kin.HALF_PI, ROLL_SAMPLES)
_ROLL_PHI.setflags(write=False)


def roll_fits(model: KinematicModel, ccw: bool, state: FingerState) -> bool:
    """Whether a roll from ``state`` closes and stays within limits all the way: what
    :func:`vfopt.model.roll.roll_feasible` answers for one state, by the same operations.

    ``roll_feasible`` broadcasts over arrays of states, and for one state its bookkeeping
    (broadcasting, the phi grid, indexing the states that pass each stage) costs as much as the
    four-bar; here the stages run on the one state's 31 samples, in the same order on the same
    doubles (tests/optimize/test_checks_fast.py: the same answers on 8000 states and across the
    feasibility boundary).
    """
    hand, obj = model.hand, model.obj
    d_left, d_right, k = state.d_left_m, state.d_right_m, state.quarter_turns
    dl, dr, _ = roll_shift(obj, ccw, k)
    if not (kin.within_travel(hand, d_left, d_right) and kin.within_travel(hand, d_left + dl, d_right + dr)):
        return False
    sol = roll_chain(hand, obj, ccw, d_left, d_right, k, _ROLL_PHI)
    if not bool((sol.closes & kin.within_limits(hand, sol.theta_left, sol.theta_right)).all()):
        return False
    # No other corner pushed into a pad, from the first sample after phi = 0 (see roll_feasible).
    gaps = pad_gaps(hand, obj, sol.theta_left[1:], sol.theta_right[1:], sol.x[1:], sol.y[1:], sol.yaw[1:])
    worst = np.minimum(gaps.left.min(axis=-1), gaps.right.min(axis=-1))
    return bool((worst >= -PENETRATION_TOL_M).all())


def _state_error(a: FingerState, b: FingerState) -> float:
    if a.quarter_turns % 4 != b.quarter_turns % 4:
        return math.inf
    return max(abs(a.d_left_m - b.d_left_m), abs(a.d_right_m - b.d_right_m))


def _fmt(state: FingerState) -> str:
    return f"({state.d_left_m * 100:.4f} cm, {state.d_right_m * 100:.4f} cm, {state.alpha_deg:g} deg)"
