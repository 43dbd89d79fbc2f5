"""Solver presets: a TOML file naming a solver and its parameters (``solvers/*.toml``).

.. code-block:: toml

    solver = "wastar-smooth"
    description = "the paper's experiment settings"
    [params]
    epsilon = 2.0
    beta = 0.1
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

from vfopt.errors import ConfigError, UnknownNameError
from vfopt.planning.registry import REGISTRY, Registry
from vfopt.tomlio import read_toml


@dataclass(frozen=True, slots=True)
class SolverPreset:
    solver: str
    params: dict[str, object] = field(default_factory=dict)
    description: str = ""
    source: str | None = None


def load_preset(path: str | Path, registry: Registry = REGISTRY) -> SolverPreset:
    """Read and validate a preset; errors name the file and the key."""
    source = str(path)
    data = read_toml(path, "a solver preset (TOML)")
    allowed = {"solver", "description", "params"}
    for key in data:
        if key not in allowed:
            raise UnknownNameError(f"{source}: unknown key {key!r} (expected: {', '.join(sorted(allowed))})")
    solver = data.get("solver")
    if not isinstance(solver, str):
        raise ConfigError(f"expected a solver name, found {solver!r}", source=source, key="solver")
    params = data.get("params", {})
    if not isinstance(params, dict):
        raise ConfigError(f"expected a table, found {params!r}", source=source, key="params")
    try:
        registry.spec(solver)
    except UnknownNameError as exc:
        raise UnknownNameError(f"{source}: solver: {exc}") from None
    values = registry.validate(solver, params, source)
    description = data.get("description", "")
    return SolverPreset(solver, {k: values[k] for k in params}, str(description), source)
