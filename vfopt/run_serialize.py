"""The public JSON of an execution run: schema "vfopt.run/1" (DESIGN.md, docs/formats.md)."""

from __future__ import annotations

import math
from collections.abc import Mapping
from typing import TYPE_CHECKING, Any

from vfopt.control.base import ControlEvent
from vfopt.errors import InfeasibleStateError
from vfopt.execution import RunResult, RunSample, RunStatus
from vfopt.model.state import ObjectPose

if TYPE_CHECKING:
    from vfopt.problem import Problem

RUN_SCHEMA = "vfopt.run/1"


def _number(x: float) -> float | None:
    return x if math.isfinite(x) else None


def pose_json(pose: ObjectPose | None) -> dict[str, float] | None:
    if pose is None:
        return None
    return {"x_m": pose.x_m, "y_m": pose.y_m, "yaw_rad": pose.yaw_rad}


def sample_json(sample: RunSample) -> dict[str, Any]:
    note = sample.note
    data: dict[str, Any] = {
        "t_s": sample.t_s,
        "friction": {"left": sample.friction_left.value, "right": sample.friction_right.value},
        "theta_left_rad": sample.theta_left_rad,
        "theta_right_rad": sample.theta_right_rad,
        "moving": sample.moving,
        "object_true": pose_json(sample.object_true),
        "object_measured": pose_json(sample.object_measured),
        "object_predicted": pose_json(None if note is None else note.object_predicted),
    }
    if note is not None and note.object_width_m is not None:
        data["object_width_m"] = note.object_width_m
        data["object_width_std_m"] = note.object_width_std_m
    if note is not None and note.events:
        data["events"] = [event_json(event) for event in note.events]
    return data


def event_json(event: ControlEvent) -> dict[str, Any]:
    """A controller's event (a replan) as a sample's ``events`` entry: kind, message, its named values."""
    data: dict[str, Any] = {"kind": event.kind.value, "message": event.message}
    for key, value in event.values:
        data[key] = _number(value) if isinstance(value, float) else value
    return data


def estimate_json(result: RunResult) -> dict[str, float | None] | None:
    """The controller's last estimate of the object's size in the run (None when it made none)."""
    for sample in reversed(result.samples):
        note = sample.note
        if note is not None and note.object_width_m is not None:
            return {"object_width_m": note.object_width_m, "object_width_std_m": note.object_width_std_m}
    return None


def run_to_json(result: RunResult, problem_name: str, extra: Mapping[str, Any] | None = None) -> dict[str, Any]:
    """The run as a JSON-ready dict. ``extra`` adds keys (e.g. the plan's summary)."""
    m, s = result.metrics, result.stats
    data: dict[str, Any] = {
        "schema": RUN_SCHEMA,
        "problem": problem_name,
        "status": result.status.value,
        "message": result.message,
        "controller": result.controller,
        "backend": result.backend,
        "seed": result.seed,
        "goal": pose_json(result.goal),
        "tolerance_m": _number(result.tolerance_m),
        "metrics": {
            "position_error_m": _number(m.position_error_m),
            "orientation_error_deg": _number(m.orientation_error_deg),
            "time_s": m.time_s,
            "path_length_m": m.path_length_m,
            "switches": m.switches,
        },
        "stats": {
            "steps": s.steps,
            "frames": s.frames,
            "detections": s.detections,
            "control_max_s": s.control_max_s,
            "control_mean_s": s.control_mean_s,
            "detect_mean_s": s.detect_mean_s,
            "decision_p95_s": s.decision_p95_s,
        },
    }
    if s.counters:
        data["stats"]["counters"] = dict(s.counters)
    if result.fault is not None:
        data["fault"] = result.fault.value
    estimate = estimate_json(result)
    if estimate is not None:
        data["estimate"] = estimate
    if extra:
        data.update(extra)
    data["samples"] = [sample_json(sample) for sample in result.samples]
    return data


def not_run_json(problem: Problem, message: str, controller: str, backend: str, seed: int,
                 extra: Mapping[str, Any] | None = None) -> dict[str, Any]:
    """The vfopt.run/1 document of a run that never started (no plan, an infeasible start or goal).

    Status ``not_reached``; every key of a run is there, and what was never measured
    (``metrics``, ``stats``) is null, ``samples`` empty; ``goal`` is null when the goal
    has no configuration.
    """
    from vfopt.execution import goal_pose

    try:
        goal = pose_json(goal_pose(problem))
    except InfeasibleStateError:
        goal = None
    data: dict[str, Any] = {
        "schema": RUN_SCHEMA,
        "problem": problem.name,
        "status": RunStatus.NOT_REACHED.value,
        "message": message,
        "controller": controller,
        "backend": backend,
        "seed": seed,
        "goal": goal,
        "tolerance_m": _number(problem.tolerances.position_m),
        "metrics": None,
        "stats": None,
    }
    if extra:
        data.update(extra)
    data["samples"] = []
    return data
