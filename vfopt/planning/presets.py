"""Solver presets: a TOML file naming a solver and its parameters (``solvers/*.toml``).

.. code-block:: toml

    solver = "wastar-smooth"
    description = "the paper's experiment settings"
    [params]
    epsilon = 2.0
    beta = 0.1
"""

from __future__ import annotations

import os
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


def is_preset_path(text: str | os.PathLike[str]) -> bool:
    """Whether a solver argument names a preset file rather than a registered solver.

    One rule for ``vfopt plan --solver``, ``vfopt bench --solvers`` and :func:`vfopt.plan`:
    a path object, a name ending in ``.toml``, or a path (with a separator) to a file.
    """
    if isinstance(text, os.PathLike):
        return True
    return text.endswith(".toml") or (os.sep in text and Path(text).is_file())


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
