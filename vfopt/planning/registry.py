"""Planners by name, with their parameters declared and validated strictly.

``REGISTRY.create("wastar-smooth", epsilon=2, beta=0.1)`` makes a planner; an unknown
solver or parameter, or a value of the wrong type or out of range, raises
:class:`~vfopt.errors.ConfigError` (:class:`~vfopt.errors.UnknownNameError` for names,
with the closest known name suggested). Solvers with optional dependencies report
``available()``: None when usable, otherwise why not and what to install.
"""

from __future__ import annotations

from collections.abc import Iterable, Mapping

from vfopt.errors import ConfigError, UnknownNameError
from vfopt.optimize import specs as optimize_specs
from vfopt.planning import astar, ompl_planners
from vfopt.planning.base import Planner
from vfopt.planning.specs import ParamSpec, SolverSpec, suggest

__all__ = ["REGISTRY", "ParamSpec", "Registry", "SolverSpec"]


class Registry:
    """Solvers by name. The package's solvers are registered in :data:`REGISTRY`."""

    def __init__(self, specs: Iterable[SolverSpec] = ()) -> None:
        self._specs: dict[str, SolverSpec] = {}
        for spec in specs:
            self.register(spec)

    def register(self, spec: SolverSpec) -> None:
        if spec.name in self._specs:
            raise ValueError(f"a solver named {spec.name!r} is already registered")
        self._specs[spec.name] = spec

    def names(self) -> tuple[str, ...]:
        return tuple(self._specs)

    def spec(self, name: str) -> SolverSpec:
        try:
            return self._specs[name]
        except KeyError:
            hint = suggest(name, self._specs)
            raise UnknownNameError(
                f"unknown solver {name!r}{hint} (known: {', '.join(self._specs)})"
            ) from None

    def validate(self, name: str, params: Mapping[str, object], source: str | None = None) -> dict[str, object]:
        """Defaults overlaid with ``params``, each checked and converted."""
        spec = self.spec(name)
        values = spec.defaults()
        for key, value in params.items():
            values[key] = spec.param(key, source).coerce(value, source)
        return values

    def create(self, name: str, source: str | None = None, **params: object) -> Planner:
        spec = self.spec(name)
        values = self.validate(name, params, source)
        why_not = spec.available()
        if why_not is not None:
            raise ConfigError(f"solver {name!r} is not available: {why_not}")
        return spec.factory(name=name, **values)


REGISTRY = Registry([*astar.solver_specs(), *ompl_planners.solver_specs(), *optimize_specs.solver_specs()])
"""The package's solvers. Register your own with ``REGISTRY.register(SolverSpec(...))``."""
