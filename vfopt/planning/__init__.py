"""Planners: the protocol and results, the registry, the A* family on the lattice.

The names below are imported on first use, so that importing one module of this package
(``vfopt.planning.lattice``, say) does not import the registry and every planner with it.
"""

from __future__ import annotations

import importlib
from typing import TYPE_CHECKING

if TYPE_CHECKING:
    from vfopt.planning.base import Budget, PlanMetrics, Planner, PlanResult, PlanStatus, SearchStats, Waypoint
    from vfopt.planning.registry import REGISTRY, Registry
    from vfopt.planning.specs import ParamSpec, SolverSpec

__all__ = [
    "REGISTRY",
    "Budget",
    "ParamSpec",
    "PlanMetrics",
    "PlanResult",
    "PlanStatus",
    "Planner",
    "Registry",
    "SearchStats",
    "SolverSpec",
    "Waypoint",
]

_HOME = {
    "REGISTRY": "vfopt.planning.registry",
    "Registry": "vfopt.planning.registry",
    "ParamSpec": "vfopt.planning.specs",
    "SolverSpec": "vfopt.planning.specs",
    **{name: "vfopt.planning.base" for name in
       ("Budget", "PlanMetrics", "Planner", "PlanResult", "PlanStatus", "SearchStats", "Waypoint")},
}


def __getattr__(name: str) -> object:
    if name in _HOME:
        return getattr(importlib.import_module(_HOME[name]), name)
    raise AttributeError(f"module 'vfopt.planning' has no attribute {name!r}")
