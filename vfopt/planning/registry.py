"""Planners by name, with their parameters declared and validated strictly.

``REGISTRY.create("wastar-smooth", epsilon=2, beta=0.1)`` makes a planner; an unknown
solver or parameter, or a value of the wrong type or out of range, raises
:class:`~vfopt.errors.ConfigError` (:class:`~vfopt.errors.UnknownNameError` for names,
with the closest known name suggested). Solvers with optional dependencies report
``available()``: None when usable, otherwise why not and what to install. Other
distributions add solvers through the ``vfopt.solvers`` entry points (:mod:`vfopt.plugins`).
"""

from __future__ import annotations

import importlib
from collections.abc import Callable, Iterable, Mapping

from vfopt.errors import ConfigError
from vfopt.planning import astar
from vfopt.planning.base import Planner
from vfopt.planning.specs import ParamSpec, SolverSpec
from vfopt.plugins import REGISTERED_IN_CODE, Catalog, Group

__all__ = ["REGISTRY", "ParamSpec", "Registry", "SolverSpec"]


class Registry:
    """Solvers by name: the package's own, then those of installed plugins.

    ``Registry(specs)`` holds ``specs`` only; :data:`REGISTRY` also finds the solvers of
    the ``vfopt.solvers`` entry points (:mod:`vfopt.plugins`), the first time a name is
    looked up.
    """

    def __init__(self, specs: Iterable[SolverSpec] = (), catalog: Catalog[SolverSpec] | None = None) -> None:
        self._catalog = catalog if catalog is not None else Catalog("solver", SolverSpec, specs)

    def register(self, spec: SolverSpec, origin: str = REGISTERED_IN_CODE) -> None:
        """Add ``spec``; a name already taken raises ``ValueError``."""
        self._catalog.register(spec, origin)

    def unregister(self, name: str) -> None:
        """Remove solver ``name``."""
        self._catalog.unregister(name)

    def names(self) -> tuple[str, ...]:
        return self._catalog.names()

    def spec(self, name: str) -> SolverSpec:
        return self._catalog.get(name)

    def origin(self, name: str) -> str:
        """Where solver ``name`` comes from: ``"vfopt"`` or the distribution of its plugin."""
        return self._catalog.origin(name)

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


def _specs_of(module: str) -> Callable[[], list[SolverSpec]]:
    """``module.solver_specs``, the module imported when first called."""
    return lambda: list(importlib.import_module(module).solver_specs())


DEFERRED: tuple[tuple[tuple[str, ...], str], ...] = (
    (("arastar",), "vfopt.planning.arastar"),
    (("ompl-rrt", "ompl-kpiece1", "ompl-est", "ompl-sst", "ompl-pdst"), "vfopt.planning.ompl_planners"),
    (("sequence-nlp", "minlp"), "vfopt.optimize.specs"),
)
"""The built-in solvers whose modules are imported only when one of them is looked up (or the
solvers are listed): a plan with an A* solver, what ``vfopt plan`` runs by default, imports none
of them (about 5 ms of its start-up). Each module's ``solver_specs()`` must give exactly its
names here (checked when they are made, and by tests/planning/test_registry_lazy.py)."""

REGISTRY = Registry(catalog=Catalog(
    "solver",
    SolverSpec,
    astar.solver_specs(),
    Group.SOLVERS,
    deferred=[(names, _specs_of(module)) for names, module in DEFERRED],
))
"""The package's solvers and the plugins' (entry points ``vfopt.solvers``, docs/extending.md).
In one program, ``REGISTRY.register(SolverSpec(...))`` adds one."""
