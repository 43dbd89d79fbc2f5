"""Built-in solvers whose modules are imported only when needed (vfopt.planning.registry.DEFERRED)."""

from __future__ import annotations

import json
import subprocess
import sys
from importlib import metadata
from pathlib import Path

import pytest

from vfopt.optimize import specs as optimize_specs
from vfopt.planning import arastar, astar, ompl_planners
from vfopt.planning.registry import DEFERRED
from vfopt.planning.specs import SolverSpec
from vfopt.plugins import BUILTIN, Catalog, Group

ROOT = Path(__file__).resolve().parents[2]
MODULES = ("vfopt.planning.arastar", "vfopt.planning.ompl_planners", "vfopt.optimize.specs")

_PROBE = """
import json, sys
from vfopt.planning.registry import REGISTRY
for name in sys.argv[1:]:
    REGISTRY.spec(name)
print(json.dumps([m for m in {modules!r} if m in sys.modules]))
"""


def _imported_after_looking_up(*names: str) -> list[str]:
    done = subprocess.run([sys.executable, "-c", _PROBE.format(modules=MODULES), *names], capture_output=True,
                          text=True, timeout=120, cwd=ROOT, check=True)
    return list(json.loads(done.stdout))


def test_an_astar_solver_imports_none_of_the_deferred_modules() -> None:
    assert _imported_after_looking_up("wastar-smooth", "astar") == []


def test_a_deferred_solver_imports_its_own_module_only() -> None:
    assert _imported_after_looking_up("minlp") == ["vfopt.optimize.specs"]
    assert _imported_after_looking_up("arastar") == ["vfopt.planning.arastar"]


def test_the_deferred_names_are_their_modules_solvers_in_the_listed_order() -> None:
    modules = {"vfopt.planning.arastar": arastar, "vfopt.planning.ompl_planners": ompl_planners,
               "vfopt.optimize.specs": optimize_specs}
    assert [module for _, module in DEFERRED] == list(modules)
    for names, module in DEFERRED:
        assert names == tuple(spec.name for spec in modules[module].solver_specs())
    # `vfopt solvers` (a fresh process: this one's registry may hold specs a test registered) lists
    # them as before: astar's, then arastar's, ompl's and the optimization planners', all built in.
    done = subprocess.run([sys.executable, "-m", "vfopt", "solvers", "--json"], capture_output=True, text=True,
                          timeout=120, cwd=ROOT, check=True)
    listed = [row for row in json.loads(done.stdout)["solvers"] if row["distribution"] == BUILTIN]
    expected = [s.name for m in (astar, arastar, ompl_planners, optimize_specs) for s in m.solver_specs()]
    assert [row["name"] for row in listed] == expected


def _spec(name: str) -> SolverSpec:
    return SolverSpec(name, f"{name} for the test", astar.BestFirstSearch)


def _catalog(calls: list[str], entry_points: list[metadata.EntryPoint] | None = None,
             names: tuple[str, ...] = ("late-a", "late-b")) -> Catalog[SolverSpec]:
    def late() -> list[SolverSpec]:
        calls.append("late")
        return [_spec("late-b"), _spec("late-a")]

    def other() -> list[SolverSpec]:
        calls.append("other")
        return [_spec("other")]

    return Catalog("solver", SolverSpec, [_spec("first")], Group.SOLVERS, lambda group: entry_points or [],
                   deferred=[(names, late), (("other",), other)])


def test_a_deferred_built_in_is_made_when_first_looked_up_and_is_a_built_in() -> None:
    calls: list[str] = []
    catalog = _catalog(calls)
    assert calls == []
    assert catalog.get("late-a").name == "late-a" and catalog.origin("late-b") == BUILTIN
    catalog.get("late-b")
    assert calls == ["late"]  # once, for both of its names; "other" not yet
    assert catalog.names() == ("first", "late-a", "late-b", "other")  # the listed order, not the made one
    assert calls == ["late", "other"]


def test_a_deferred_built_ins_name_is_refused_to_code_and_listed_before_the_plugins() -> None:
    plugin = metadata.EntryPoint("p", "vfopt.planning.astar:solver_specs", Group.SOLVERS.value)
    calls: list[str] = []
    catalog = _catalog(calls, [plugin])
    with pytest.raises(ValueError, match="'late-a' is already registered"):
        catalog.register(_spec("late-a"))
    assert catalog.origin("late-a") == BUILTIN and catalog.names()[:4] == ("first", "late-a", "late-b", "other")
    assert catalog.names()[4:] == ("astar", "astar-smooth", "wastar", "wastar-smooth")  # the plugin's, after


def test_deferred_specs_that_are_not_their_names_are_an_error() -> None:
    catalog = _catalog([], names=("late-a", "late-c"))
    with pytest.raises(RuntimeError, match="expected the deferred solvers late-a, late-c, found late-b, late-a"):
        catalog.get("late-c")
