"""An example vfopt plugin: a breadth-first planner (``bfs``) and a tracing backend (``traced-sim``).

The entry points of ``pyproject.toml`` name :func:`solver_specs` and :func:`backend_specs`;
vfopt calls each once per process, the first time it looks a solver or a backend up.
Importing this package imports little of vfopt: the planner and the backend modules are
imported only when vfopt asks for the specs.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

if TYPE_CHECKING:
    from vfopt import BackendSpec, SolverSpec

__version__ = "0.1.0"


def solver_specs() -> list[SolverSpec]:
    """The ``vfopt.solvers`` entry point."""
    from vfopt_example_plugin.planner import solver_specs as specs

    return specs()


def backend_specs() -> list[BackendSpec]:
    """The ``vfopt.backends`` entry point."""
    from vfopt_example_plugin.backend import backend_specs as specs

    return specs()
