"""The public JSON of a plan: schema "vfopt.plan/1" (DESIGN.md)."""

from __future__ import annotations

import math
from typing import TYPE_CHECKING, Any

from vfopt.model import Configuration, HandGeometry, Rectangle
from vfopt.planning.base import PlanResult

if TYPE_CHECKING:
    from vfopt.problem import Problem

PLAN_SCHEMA = "vfopt.plan/1"


def _number(x: float) -> float | None:
    return x if math.isfinite(x) else None


def pose_json(config: Configuration) -> dict[str, float]:
    pose = config.object
    return {"x_m": pose.x_m, "y_m": pose.y_m, "yaw_rad": pose.yaw_rad}


def hand_json(hand: HandGeometry, obj: Rectangle) -> dict[str, Any]:
    return {
        "palm_width_m": hand.palm_width_m,
        "finger_width_m": hand.finger_width_m,
        "object_width_m": obj.width_m,
        "object_height_m": obj.height_m,
        "travel_m": [hand.travel_min_m, hand.travel_max_m],
        "left_range_rad": [hand.left_range.min_rad, hand.left_range.max_rad],
        "right_range_rad": [hand.right_range.min_rad, hand.right_range.max_rad],
    }


def plan_to_json(result: PlanResult, problem: Problem) -> dict[str, Any]:
    """The plan as a JSON-ready dict; angles and poses are those of the planner's model.

    Without a plan (no waypoints) ``cost`` and ``metrics`` are null, as in the bench records.
    """
    return {
        "schema": PLAN_SCHEMA,
        "problem": problem.name,
        "status": result.status.value,
        "message": result.message,
        "solver": result.solver,
        "params": dict(result.params),
        "cost": _number(result.cost),
        "suboptimality_bound": result.suboptimality_bound,
        "stats": {
            "expansions": result.stats.expansions,
            "generated": result.stats.generated,
            "reopened": result.stats.reopened,
            "time_s": result.stats.time_s,
        },
        "metrics": {
            "path_length_m": result.metrics.path_length_m,
            "switches": result.metrics.switches,
            "actions": result.metrics.actions,
            "rotations": result.metrics.rotations,
        } if result.waypoints else None,  # no plan, nothing measured: null, as in bench records
        "solutions": [
            {"time_s": x.time_s, "cost": _number(x.cost), "bound": x.bound, "expansions": x.expansions}
            for x in result.solutions
        ],
        "hand": hand_json(problem.model.hand, problem.model.obj),
        "waypoints": [
            {
                "action": w.action.value if w.action is not None else "start",
                "mode": w.mode.value,
                "d_left_m": w.configuration.state.d_left_m,
                "d_right_m": w.configuration.state.d_right_m,
                "alpha_deg": w.configuration.state.alpha_deg,
                "theta_left_rad": w.configuration.theta_left_rad,
                "theta_right_rad": w.configuration.theta_right_rad,
                "object": pose_json(w.configuration),
            }
            for w in result.waypoints
        ],
    }
