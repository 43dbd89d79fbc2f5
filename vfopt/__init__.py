"""vfopt: planning and executing within-hand manipulation with a variable-friction gripper.

Quick use::

    import vfopt
    problem = vfopt.load_problem("problems/fig4.toml")
    result = vfopt.plan(problem, solver="wastar-smooth", epsilon=2, beta=0.1)
    print(result.status, result.cost, result.metrics)

The extension API (docs/extending.md) is importable from here too, and kept stable: the
specs a plugin returns from its entry points (:class:`SolverSpec` with its
:class:`ParamSpec`, :class:`ControllerSpec`, :class:`BackendSpec`) and what their factories
receive (:class:`ControllerInputs`, :class:`BackendInputs`); the protocols a plugin
implements (:class:`Planner` with :class:`Budget`, :class:`PlanResult`, :class:`PlanStatus`;
:class:`Controller`; :class:`Hand`) and their checks (:func:`check_planner`, :func:`check_hand`).
"""

from __future__ import annotations

from pathlib import Path
from typing import TYPE_CHECKING

from vfopt.errors import ConfigError, InfeasibleStateError, UnknownNameError, VfoptError

if TYPE_CHECKING:
    from vfopt.backend_registry import BackendInputs, BackendSpec
    from vfopt.backends import Hand, check_hand
    from vfopt.control.base import Controller
    from vfopt.control.registry import ControllerInputs, ControllerSpec
    from vfopt.planning.base import Budget, Planner, PlanResult, PlanStatus
    from vfopt.planning.contract import check_planner
    from vfopt.planning.registry import REGISTRY
    from vfopt.planning.specs import ParamSpec, SolverSpec
    from vfopt.problem import Problem, load_problem, load_problems

    __version__: str  # read on first use (module __getattr__)


def _version() -> str:
    """The installed distribution's version: pyproject.toml is the one place it is written."""
    from importlib.metadata import PackageNotFoundError, version

    try:
        return version("vfopt")
    except PackageNotFoundError:  # imported from a source tree that was never installed
        return "0+unknown"



EXTENSION_API = (
    "BackendInputs",
    "BackendSpec",
    "Budget",
    "Controller",
    "ControllerInputs",
    "ControllerSpec",
    "Hand",
    "ParamSpec",
    "PlanResult",
    "PlanStatus",
    "Planner",
    "SolverSpec",
    "check_hand",
    "check_planner",
)
"""The names a plugin builds on (docs/extending.md); they keep their meaning across minor versions."""

__all__ = [
    "REGISTRY",
    "BackendInputs",
    "BackendSpec",
    "Budget",
    "ConfigError",
    "Controller",
    "ControllerInputs",
    "ControllerSpec",
    "Hand",
    "InfeasibleStateError",
    "ParamSpec",
    "PlanResult",
    "PlanStatus",
    "Planner",
    "Problem",
    "SolverSpec",
    "UnknownNameError",
    "VfoptError",
    "check_hand",
    "check_planner",
    "load_problem",
    "load_problems",
    "plan",
]


def plan(
    problem: Problem | str | Path,
    solver: str | Path = "wastar-smooth",
    budget: Budget | None = None,
    **params: object,
) -> PlanResult:
    """Plan ``problem`` (a Problem or a problem file) with a solver: a registered name or a preset file.

    ``solver`` is a name (``vfopt.REGISTRY.names()``) or a solver preset (``solvers/paper.toml``,
    as ``vfopt plan --solver`` takes); ``params`` override the preset's. Parameters are typed
    values (``epsilon=2``, not ``"2"``): text is parsed only where the input is text (the
    command line's ``--set``). Unknown solvers and parameters raise :class:`UnknownNameError`,
    a problem that is neither a Problem nor a path :class:`ConfigError`; a plan that cannot
    be found is a result with a status (``result.success`` is False), not an error.
    """
    from vfopt.planning.presets import is_preset_path, load_preset
    from vfopt.planning.registry import REGISTRY
    from vfopt.problem import Problem, load_problem

    if isinstance(problem, str | Path):
        problem = load_problem(problem)
    elif not isinstance(problem, Problem):
        raise ConfigError(
            f"expected a Problem or the path of a problem file, found {type(problem).__name__} {problem!r:.60}"
            + (" (build one with vfopt.problem.problem_from_dict)" if isinstance(problem, dict) else ""),
            source="<api>", key="problem",
        )
    if budget is not None and not isinstance(budget, _budget_class()):
        raise ConfigError(f"expected a Budget or None, found {type(budget).__name__}", source="<api>", key="budget")
    source = None
    if is_preset_path(solver):
        preset = load_preset(solver)
        solver, params, source = preset.solver, {**preset.params, **params}, preset.source
    return REGISTRY.create(str(solver), source, **params).solve(problem, budget)


def _budget_class() -> type:
    from vfopt.planning.base import Budget

    return Budget


_LAZY = {
    "REGISTRY": "vfopt.planning.registry",
    "BackendInputs": "vfopt.backend_registry",
    "BackendSpec": "vfopt.backend_registry",
    "Budget": "vfopt.planning.base",
    "Controller": "vfopt.control.base",
    "ControllerInputs": "vfopt.control.registry",
    "ControllerSpec": "vfopt.control.registry",
    "Hand": "vfopt.backends",
    "ParamSpec": "vfopt.planning.specs",
    "Planner": "vfopt.planning.base",
    "PlanResult": "vfopt.planning.base",
    "PlanStatus": "vfopt.planning.base",
    "SolverSpec": "vfopt.planning.specs",
    "check_hand": "vfopt.backends",
    "check_planner": "vfopt.planning.contract",
    "Problem": "vfopt.problem",
    "load_problem": "vfopt.problem",
    "load_problems": "vfopt.problem",
}


def __getattr__(name: str) -> object:
    """Import the heavier parts on first use, so ``import vfopt`` stays fast; ``__version__`` too
    (importlib.metadata takes longer to import than a plan takes)."""
    if name == "__version__":
        return _version()
    if name in _LAZY:
        import importlib

        return getattr(importlib.import_module(_LAZY[name]), name)
    raise AttributeError(f"module 'vfopt' has no attribute {name!r}")
