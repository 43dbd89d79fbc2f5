"""vfopt: planning and executing within-hand manipulation with a variable-friction gripper.

Quick use::

    import vfopt
    problem = vfopt.load_problem("problems/fig4.toml")
    result = vfopt.plan(problem, solver="wastar-smooth", epsilon=2, beta=0.1)
    print(result.status, result.cost, result.metrics)
"""

from __future__ import annotations

from pathlib import Path
from typing import TYPE_CHECKING

from vfopt.errors import ConfigError, InfeasibleStateError, UnknownNameError, VfoptError

if TYPE_CHECKING:
    from vfopt.planning.base import Budget, PlanResult
    from vfopt.problem import Problem

__version__ = "0.1.0"

__all__ = [
    "REGISTRY",
    "Budget",
    "ConfigError",
    "InfeasibleStateError",
    "PlanResult",
    "PlanStatus",
    "Planner",
    "Problem",
    "UnknownNameError",
    "VfoptError",
    "load_problem",
    "load_problems",
    "plan",
]


def plan(
    problem: Problem | str | Path,
    solver: str = "wastar-smooth",
    budget: Budget | None = None,
    **params: object,
) -> PlanResult:
    """Plan ``problem`` (a Problem or a problem file) with a registered solver.

    Unknown solvers and parameters raise :class:`UnknownNameError`; a plan that cannot
    be found is a result with a status (``result.success`` is False), not an error.
    """
    from vfopt.planning.registry import REGISTRY
    from vfopt.problem import load_problem

    if isinstance(problem, str | Path):
        problem = load_problem(problem)
    return REGISTRY.create(solver, None, **params).solve(problem, budget)


_LAZY = {
    "REGISTRY": "vfopt.planning.registry",
    "Budget": "vfopt.planning.base",
    "Planner": "vfopt.planning.base",
    "PlanResult": "vfopt.planning.base",
    "PlanStatus": "vfopt.planning.base",
    "Problem": "vfopt.problem",
    "load_problem": "vfopt.problem",
    "load_problems": "vfopt.problem",
}


def __getattr__(name: str) -> object:
    """Import the heavier parts on first use, so ``import vfopt`` stays fast."""
    if name in _LAZY:
        import importlib

        return getattr(importlib.import_module(_LAZY[name]), name)
    raise AttributeError(f"module 'vfopt' has no attribute {name!r}")
