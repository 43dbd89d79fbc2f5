"""The public JSON of a refined trajectory, schema "vfopt.trajectory/1" (docs/formats.md),
and reading back the JSON of a plan ("vfopt.plan/1") for ``vfopt refine PLAN.json``.

SI units throughout, except ``alpha_deg`` (the orientation label). Numbers that are not
finite (no objective value for a fallback, no goal pose) are written as null.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from typing import Any

from vfopt.errors import ConfigError
from vfopt.model import Action, Configuration, FingerState, HandGeometry, Mode, ObjectPose, Rectangle
from vfopt.model.geometry import AngleRange
from vfopt.model.state import quarter_turns_from_deg
from vfopt.optimize.checks import TrajectoryMetrics
from vfopt.optimize.objective import Objective
from vfopt.optimize.refine import RefineResult
from vfopt.planning.base import PlanMetrics, PlanResult, PlanStatus, SearchStats, Waypoint
from vfopt.planning.serialize import PLAN_SCHEMA, hand_json
from vfopt.problem import Problem
from vfopt.trajectory import Trajectory, TrajectorySample

TRAJECTORY_SCHEMA = "vfopt.trajectory/1"
NO_PLAN = "no_plan"
"""The status of a trajectory document written when there was no plan to refine."""


def _number(x: float) -> float | None:
    return float(x) if math.isfinite(x) else None


def metrics_json(metrics: TrajectoryMetrics) -> dict[str, Any]:
    return {
        "duration_s": metrics.duration_s,
        "path_length_m": metrics.path_length_m,
        "switches": metrics.switches,
        "goal_error_m": _number(metrics.goal_error_m),
        "goal_reached": metrics.goal_reached,
        "max_violation_m": metrics.max_violation_m,
        "max_finger_speed_rad_s": _number(metrics.max_finger_speed_rad_s),
        "samples": metrics.samples,
    }


def sample_json(sample: TrajectorySample) -> dict[str, Any]:
    return {
        "t_s": sample.t_s,
        "mode": sample.mode.value,
        "theta_left_rad": sample.theta_left_rad,
        "theta_right_rad": sample.theta_right_rad,
        "d_left_m": sample.state.d_left_m,
        "d_right_m": sample.state.d_right_m,
        "alpha_deg": sample.state.alpha_deg,
        "object": {"x_m": sample.object.x_m, "y_m": sample.object.y_m, "yaw_rad": sample.object.yaw_rad},
    }


def trajectory_to_json(
    result: RefineResult, problem: Problem, plan: Mapping[str, Any] | None = None
) -> dict[str, Any]:
    """The refinement as a JSON-ready dict; ``plan`` (a vfopt.plan/1 dict) is embedded when given."""
    stats = result.stats
    weights = result.weights
    out: dict[str, Any] = {
        "schema": TRAJECTORY_SCHEMA,
        "problem": problem.name,
        "status": result.status.value,
        "message": result.message,
        "objective": result.objective_kind.value,
        "weights": {"time": weights.time, "length": weights.length, "smooth": weights.smooth},
        "objective_value": _number(result.objective),
        "sequence": [kind.value for kind in result.sequence],
        "metrics": metrics_json(result.metrics),
        "baseline": metrics_json(result.baseline) if result.baseline is not None else None,
        "stats": {
            "solver": stats.solver,
            "solver_status": stats.solver_status,
            "iterations": stats.iterations,
            "nlp_solves": stats.nlp_solves,
            "reused": stats.reused,
            "warm_started": stats.warm_started,
            "variables": stats.variables,
            "constraints": stats.constraints,
            "build_time_s": stats.build_time_s,
            "solve_time_s": stats.solve_time_s,
            "solver_time_s": _number(stats.solver_time_s),
            "function_time_s": _number(stats.function_time_s),
            "total_time_s": stats.total_time_s,
        },
        "limits": {
            "max_finger_speed_rad_s": problem.limits.max_finger_speed_rad_s,
            "friction_switch_s": problem.limits.friction_switch_s,
        },
        "hand": hand_json(problem.model.hand, problem.model.obj),
        "start": _state_json(problem.start),
        "goal": _state_json(problem.goal),
        "samples": [sample_json(s) for s in result.trajectory.samples],
    }
    if plan is not None:
        out["plan"] = dict(plan)
    return out


def no_plan_trajectory_json(problem: Problem, plan: Mapping[str, Any], objective: Objective) -> dict[str, Any]:
    """``vfopt plan --refine --json`` when there is no plan: a vfopt.trajectory/1 document with
    status ``no_plan``, no metrics, no samples, and the plan's vfopt.plan/1 saying why."""
    return {
        "schema": TRAJECTORY_SCHEMA,
        "problem": problem.name,
        "status": NO_PLAN,
        "message": f"not refined: there is no plan ({plan.get('status')}: {plan.get('message')})",
        "objective": objective.kind.value,
        "weights": {"time": objective.time, "length": objective.length, "smooth": objective.smooth},
        "objective_value": None,
        "sequence": [],
        "metrics": None,
        "baseline": None,
        "stats": None,
        "limits": {
            "max_finger_speed_rad_s": problem.limits.max_finger_speed_rad_s,
            "friction_switch_s": problem.limits.friction_switch_s,
        },
        "hand": hand_json(problem.model.hand, problem.model.obj),
        "start": _state_json(problem.start),
        "goal": _state_json(problem.goal),
        "samples": [],
        "plan": dict(plan),
    }


def _state_json(state: FingerState) -> dict[str, float]:
    return {"d_left_m": state.d_left_m, "d_right_m": state.d_right_m, "alpha_deg": state.alpha_deg}


# ---------------------------------------------------------------------------------------
# Reading
# ---------------------------------------------------------------------------------------
class _Reader:
    def __init__(self, source: str) -> None:
        self.source = source

    def error(self, key: str, message: str) -> ConfigError:
        return ConfigError(message, source=self.source, key=key)

    def table(self, data: Any, key: str) -> Mapping[str, Any]:
        if not isinstance(data, Mapping):
            raise self.error(key, f"expected an object, found {type(data).__name__}")
        return data

    def get(self, data: Mapping[str, Any], name: str, where: str) -> Any:
        if name not in data:
            raise self.error(f"{where}.{name}" if where else name, "expected this key, found none")
        return data[name]

    def number(self, data: Mapping[str, Any], name: str, where: str) -> float:
        value = self.get(data, name, where)
        key = f"{where}.{name}" if where else name
        if isinstance(value, bool) or not isinstance(value, int | float) or not math.isfinite(value):
            raise self.error(key, f"expected a finite number, found {value!r}")
        return float(value)

    def pair(self, data: Mapping[str, Any], name: str, where: str) -> tuple[float, float]:
        value = self.get(data, name, where)
        key = f"{where}.{name}"
        if not isinstance(value, list) or len(value) != 2:
            raise self.error(key, f"expected [min, max], found {value!r}")
        if not all(isinstance(v, int | float) and not isinstance(v, bool) and math.isfinite(v) for v in value):
            raise self.error(key, f"expected two finite numbers, found {value!r}")
        return float(value[0]), float(value[1])


def hand_from_json(data: Mapping[str, Any], source: str) -> tuple[HandGeometry, Rectangle]:
    """The hand and object of a plan's ``"hand"`` block."""
    read = _Reader(source)
    hand = read.table(read.get(data, "hand", ""), "hand")
    travel = read.pair(hand, "travel_m", "hand")
    left = read.pair(hand, "left_range_rad", "hand")
    right = read.pair(hand, "right_range_rad", "hand")
    try:
        geometry = HandGeometry(
            palm_width_m=read.number(hand, "palm_width_m", "hand"),
            finger_width_m=read.number(hand, "finger_width_m", "hand"),
            travel_min_m=travel[0],
            travel_max_m=travel[1],
            left_range=AngleRange(*left),
            right_range=AngleRange(*right),
        )
        obj = Rectangle(read.number(hand, "object_width_m", "hand"), read.number(hand, "object_height_m", "hand"))
    except ConfigError as exc:
        raise read.error("hand", str(exc)) from None
    return geometry, obj


def plan_from_json(data: Any, source: str = "<json>") -> PlanResult:
    """A :class:`PlanResult` from a "vfopt.plan/1" document (waypoints, status, metrics).

    Raises ConfigError (naming ``source`` and the key) for another schema or a malformed
    field; whether the plan is consistent with a hand is checked by the refiner.
    """
    read = _Reader(source)
    doc = read.table(data, "")
    schema = doc.get("schema")
    if schema != PLAN_SCHEMA:
        hint = " (a refined trajectory? refine its plan instead)" if schema == TRAJECTORY_SCHEMA else ""
        raise read.error("schema", f"expected {PLAN_SCHEMA!r}, found {schema!r}{hint}")
    status_text = read.get(doc, "status", "")
    try:
        status = PlanStatus(status_text)
    except ValueError:
        names = ", ".join(s.value for s in PlanStatus)
        raise read.error("status", f"expected one of {names}, found {status_text!r}") from None
    raw = read.get(doc, "waypoints", "")
    if not isinstance(raw, list):
        raise read.error("waypoints", f"expected a list, found {type(raw).__name__}")
    waypoints = []
    actions = {a.value: a for a in Action}
    modes = {m.value: m for m in Mode}
    for i, item in enumerate(raw):
        where = f"waypoints[{i}]"
        wp = read.table(item, where)
        action_text = read.get(wp, "action", where)
        if action_text == "start":
            action = None
        elif action_text in actions:
            action = actions[action_text]
        else:
            raise read.error(f"{where}.action", f"expected start or one of {', '.join(actions)}, found {action_text!r}")
        mode_text = read.get(wp, "mode", where)
        if mode_text not in modes:
            raise read.error(f"{where}.mode", f"expected one of {', '.join(modes)}, found {mode_text!r}")
        alpha = read.number(wp, "alpha_deg", where)
        if abs(alpha / 90.0 - round(alpha / 90.0)) > 1e-9:
            raise read.error(f"{where}.alpha_deg", f"expected a multiple of 90, found {alpha!r}")
        pose = read.table(read.get(wp, "object", where), f"{where}.object")
        config = Configuration(
            FingerState(
                read.number(wp, "d_left_m", where), read.number(wp, "d_right_m", where), quarter_turns_from_deg(alpha)
            ),
            modes[mode_text],
            read.number(wp, "theta_left_rad", where),
            read.number(wp, "theta_right_rad", where),
            ObjectPose(
                read.number(pose, "x_m", f"{where}.object"),
                read.number(pose, "y_m", f"{where}.object"),
                read.number(pose, "yaw_rad", f"{where}.object"),
            ),
        )
        waypoints.append(Waypoint(action, config))
    metrics_raw = doc.get("metrics")
    stats_raw = doc.get("stats")
    metrics: Mapping[str, Any] = metrics_raw if isinstance(metrics_raw, Mapping) else {}
    stats: Mapping[str, Any] = stats_raw if isinstance(stats_raw, Mapping) else {}
    acts = [w.action for w in waypoints if w.action is not None]
    return PlanResult(
        status=status,
        message=str(doc.get("message", "")),
        solver=str(doc.get("solver", "")),
        params=dict(doc.get("params") or {}),
        waypoints=tuple(waypoints),
        cost=float(doc["cost"]) if isinstance(doc.get("cost"), int | float) else math.nan,
        stats=SearchStats(
            int(stats.get("expansions", 0) or 0), int(stats.get("generated", 0) or 0),
            int(stats.get("reopened", 0) or 0), float(stats.get("time_s", 0.0) or 0.0),
        ),
        metrics=PlanMetrics(
            float(metrics.get("path_length_m", 0.0) or 0.0),
            int(metrics.get("switches", 0) or 0),
            len(acts),
            sum(1 for a in acts if a.is_rotation),
        ),
    )


def trajectory_from_json(data: Any, source: str = "<json>") -> Trajectory:
    """The :class:`Trajectory` of a "vfopt.trajectory/1" document (for controllers and tools)."""
    read = _Reader(source)
    doc = read.table(data, "")
    if doc.get("schema") != TRAJECTORY_SCHEMA:
        raise read.error("schema", f"expected {TRAJECTORY_SCHEMA!r}, found {doc.get('schema')!r}")
    raw = read.get(doc, "samples", "")
    if not isinstance(raw, list):
        raise read.error("samples", f"expected a list, found {type(raw).__name__}")
    modes = {m.value: m for m in Mode}
    samples = []
    for i, item in enumerate(raw):
        where = f"samples[{i}]"
        s = read.table(item, where)
        mode_text = read.get(s, "mode", where)
        if mode_text not in modes:
            raise read.error(f"{where}.mode", f"expected one of {', '.join(modes)}, found {mode_text!r}")
        pose = read.table(read.get(s, "object", where), f"{where}.object")
        samples.append(
            TrajectorySample(
                read.number(s, "t_s", where),
                modes[mode_text],
                read.number(s, "theta_left_rad", where),
                read.number(s, "theta_right_rad", where),
                FingerState(
                    read.number(s, "d_left_m", where),
                    read.number(s, "d_right_m", where),
                    quarter_turns_from_deg(read.number(s, "alpha_deg", where)),
                ),
                ObjectPose(
                    read.number(pose, "x_m", f"{where}.object"),
                    read.number(pose, "y_m", f"{where}.object"),
                    read.number(pose, "yaw_rad", f"{where}.object"),
                ),
            )
        )
    try:
        return Trajectory(tuple(samples))
    except ValueError as exc:
        raise read.error("samples", str(exc)) from None
