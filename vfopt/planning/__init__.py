"""Planners: the protocol and results, the registry, the A* family on the lattice."""

from vfopt.planning.base import Budget, PlanMetrics, Planner, PlanResult, PlanStatus, SearchStats, Waypoint
from vfopt.planning.registry import REGISTRY, ParamSpec, Registry, SolverSpec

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
