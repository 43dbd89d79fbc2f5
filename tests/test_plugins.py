"""Plugins found by entry points, and contained when they fail (vfopt.plugins).

Each test writes a distribution of its own into a temporary directory (a module and a
``*.dist-info`` with ``entry_points.txt``), read through importlib.metadata: on
``sys.path`` in a fresh process for the commands, or passed to a :class:`Catalog` here.
Nothing is installed into the environment.
"""

from __future__ import annotations

import json
import logging
import os
import subprocess
import sys
import textwrap
from collections.abc import Iterator
from importlib import metadata
from pathlib import Path

import pytest

import vfopt
from vfopt.planning import astar
from vfopt.planning.specs import SolverSpec
from vfopt.plugins import BUILTIN, Catalog, Group

ROOT = Path(__file__).resolve().parents[1]
FIG4 = str(ROOT / "problems" / "fig4.toml")
FIG5 = str(ROOT / "problems" / "fig5.toml")

ASTAR = astar.solver_specs()[0]  # not from vfopt.REGISTRY: that would read the test's distributions on sys.path

# A plugin module: each entry point below names one of its functions.
PLUGIN = '''
from vfopt import ControllerSpec, SolverSpec
from vfopt.planning.astar import BestFirstSearch

CALLS = []


def solvers():
    CALLS.append("solvers")
    return [SolverSpec("plugin-astar", "A* under another name", BestFirstSearch),
            SolverSpec("astar", "a second astar", BestFirstSearch)]


def one_solver():
    return SolverSpec("plugin-one", "one spec, not a list", BestFirstSearch)


def raises():
    raise RuntimeError("boom")


def not_a_spec():
    return "plugin-astar"


def bad_name():
    return SolverSpec("two words", "a name no command line can pass", BestFirstSearch)


def controllers():
    from vfopt.control import make_controller

    def open_loop(inputs):
        return make_controller("feedforward", inputs.problem, plan=inputs.plan, trajectory=inputs.trajectory)

    return ControllerSpec("open-loop", "feedforward, from a plugin", open_loop)
'''


def write_distribution(directory: Path, name: str, entry_points: dict[str, dict[str, str]],
                       module: str = PLUGIN) -> Path:
    """A distribution ``name`` 0.1 in ``directory``: module ``<name>_module`` and its entry points."""
    package = name.replace("-", "_")
    (directory / f"{package}_module.py").write_text(textwrap.dedent(module))
    info = directory / f"{package}-0.1.dist-info"
    info.mkdir()
    (info / "METADATA").write_text(f"Metadata-Version: 2.1\nName: {name}\nVersion: 0.1\n")
    sections = []
    for group, items in entry_points.items():
        lines = [f"{key} = {value.replace('MODULE', f'{package}_module')}" for key, value in items.items()]
        sections.append(f"[{group}]\n" + "\n".join(lines) + "\n")
    (info / "entry_points.txt").write_text("\n".join(sections))
    return directory


def catalog_of(directory: Path, group: Group = Group.SOLVERS) -> Catalog[SolverSpec]:
    """A solver catalog with one built-in ("astar") and the plugins of ``directory`` only."""

    def found(group: Group) -> list[metadata.EntryPoint]:
        return [ep for dist in metadata.distributions(path=[str(directory)]) for ep in dist.entry_points
                if ep.group == group.value]

    return Catalog("solver", SolverSpec, [ASTAR], group, found)


def vfopt_command(path: Path, *argv: str) -> subprocess.CompletedProcess[str]:
    env = {**os.environ, "PYTHONPATH": os.pathsep.join([str(path), os.environ.get("PYTHONPATH", "")])}
    return subprocess.run([sys.executable, "-m", "vfopt", *argv], capture_output=True, text=True, timeout=300,
                          cwd=ROOT, env=env)


@pytest.fixture
def on_path(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> Iterator[Path]:
    """``tmp_path`` on sys.path; the plugin modules imported from it are forgotten afterwards."""
    monkeypatch.syspath_prepend(str(tmp_path))
    yield tmp_path
    for name in [n for n in sys.modules if n.startswith("vfopt_") and n.endswith("_module")]:
        del sys.modules[name]


def test_a_plugin_raising_leaves_the_built_ins_listed_with_one_warning(tmp_path: Path) -> None:
    write_distribution(tmp_path, "vfopt-broken", {"vfopt.solvers": {"broken": "MODULE:raises"}})
    done = vfopt_command(tmp_path, "solvers")
    assert done.returncode == 0, done.stderr
    names = [line.split()[0] for line in done.stdout.splitlines() if not line.startswith(" ")]
    assert names[:4] == ["astar", "astar-smooth", "wastar", "wastar-smooth"]
    assert done.stderr.count("\n") == 1, done.stderr  # one warning, no traceback
    assert done.stderr == ("WARNING vfopt.plugins: skipped plugin 'broken' of vfopt-broken 0.1 "
                           "(entry point vfopt.solvers): RuntimeError: boom\n")


def test_a_broken_plugin_leaves_plan_working(tmp_path: Path) -> None:
    write_distribution(tmp_path, "vfopt-broken", {"vfopt.solvers": {"broken": "MODULE:raises"}})
    done = vfopt_command(tmp_path, "plan", FIG4, "--solver", "astar", "--json")
    assert done.returncode == 0, done.stderr
    assert json.loads(done.stdout)["status"] == "exact"
    assert done.stderr == ""  # a built-in solver loads no plugin (vfopt.plugins.Catalog)
    done = vfopt_command(tmp_path, "plan", FIG4, "--solver", "no-such-solver")
    assert done.returncode == 2
    assert done.stderr.count("RuntimeError: boom") == 1 and "unknown solver 'no-such-solver'" in done.stderr


def test_plugins_are_found_once_and_named_after_their_distribution(on_path: Path) -> None:
    write_distribution(on_path, "vfopt-good", {"vfopt.solvers": {"many": "MODULE:solvers", "one": "MODULE:one_solver"}})
    catalog = catalog_of(on_path)
    assert catalog.names() == ("astar", "plugin-astar", "plugin-one")
    assert catalog.origin("plugin-astar") == "vfopt-good" and catalog.origin("astar") == BUILTIN
    catalog.get("plugin-one")
    import vfopt_good_module  # type: ignore[import-not-found]

    assert vfopt_good_module.CALLS == ["solvers"]  # called once, however many look-ups


def test_a_name_taken_by_a_built_in_is_refused_and_the_rest_kept(on_path: Path,
                                                                 caplog: pytest.LogCaptureFixture) -> None:
    write_distribution(on_path, "vfopt-good", {"vfopt.solvers": {"many": "MODULE:solvers"}})
    with caplog.at_level(logging.WARNING, logger="vfopt.plugins"):
        catalog = catalog_of(on_path)
        assert catalog.get("astar").summary.startswith("A*: optimal")  # still the built-in
        assert "plugin-astar" in catalog
    assert [r.getMessage() for r in caplog.records] == [
        "refused solver 'astar' of plugin 'many' of vfopt-good 0.1 (entry point vfopt.solvers): "
        "the name is taken by the built-in solver"
    ]


def test_a_name_taken_by_another_plugin_is_refused(on_path: Path, caplog: pytest.LogCaptureFixture) -> None:
    write_distribution(on_path, "vfopt-first", {"vfopt.solvers": {"one": "MODULE:one_solver"}})
    write_distribution(on_path, "vfopt-second", {"vfopt.solvers": {"one": "MODULE:one_solver"}})
    with caplog.at_level(logging.WARNING, logger="vfopt.plugins"):
        catalog = catalog_of(on_path)
        first = catalog.origin("plugin-one")
    second = ({"vfopt-first", "vfopt-second"} - {first}).pop()
    assert [r.getMessage() for r in caplog.records] == [
        f"refused solver 'plugin-one' of plugin 'one' of {second} 0.1 (entry point vfopt.solvers): "
        f"the name is taken by the solver from {first}"
    ]


@pytest.mark.parametrize(
    ("target", "error"),
    [
        ("MODULE:raises", "RuntimeError: boom"),
        ("MODULE:not_a_spec", "TypeError: expected SolverSpec or a list of them, found str 'plugin-astar'"),
        ("MODULE:bad_name", "TypeError: expected a name of letters, digits and _.+- for a SolverSpec, "
                            "found 'two words'"),
        ("MODULE:missing", "AttributeError: module 'vfopt_bad_module' has no attribute 'missing'"),
        ("vfopt_no_such_module:solvers", "ModuleNotFoundError: No module named 'vfopt_no_such_module'"),
        ("MODULE:CALLS", "TypeError: expected a zero-argument callable, found list []"),
    ],
)
def test_a_plugin_that_fails_is_skipped_with_one_warning_naming_its_distribution_and_error(
        on_path: Path, caplog: pytest.LogCaptureFixture, target: str, error: str) -> None:
    write_distribution(on_path, "vfopt-bad", {"vfopt.solvers": {"bad": target, "fine": "MODULE:one_solver"}})
    with caplog.at_level(logging.WARNING, logger="vfopt.plugins"):
        catalog = catalog_of(on_path)
        assert catalog.names() == ("astar", "plugin-one")
        catalog.names()
    assert [r.getMessage() for r in caplog.records] == [
        f"skipped plugin 'bad' of vfopt-bad 0.1 (entry point vfopt.solvers): {error}"
    ]


def test_unknown_names_suggest_plugin_names_and_groups_are_kept_apart(on_path: Path) -> None:
    write_distribution(on_path, "vfopt-good", {"vfopt.solvers": {"one": "MODULE:one_solver"}})
    catalog = catalog_of(on_path)
    with pytest.raises(vfopt.UnknownNameError, match=r"unknown solver 'plugin-onr'; did you mean 'plugin-one'\?"):
        catalog.get("plugin-onr")
    assert catalog_of(on_path, Group.BACKENDS).names() == ("astar",)  # another group: nothing of the solvers'


def test_a_plugin_controller_runs_under_vfopt_run(tmp_path: Path) -> None:
    write_distribution(tmp_path, "vfopt-ctl", {"vfopt.controllers": {"ctl": "MODULE:controllers"}})
    done = vfopt_command(tmp_path, "run", FIG5, "--controller", "open-loop", "--faults", "none", "--json")
    assert done.stderr == ""
    data = json.loads(done.stdout)
    assert data["controller"] == "feedforward" and data["plan"]["status"] == "exact"
    assert data["status"] in ("reached", "not_reached")  # open loop on the simulator: either, but it ran
    help_text = vfopt_command(tmp_path, "run", "--help").stdout
    assert "  open-loop      feedforward, from a plugin  [vfopt-ctl]" in help_text


def test_registered_in_code_is_refused_on_a_taken_name() -> None:
    catalog: Catalog[SolverSpec] = Catalog("solver", SolverSpec, [ASTAR])
    with pytest.raises(ValueError, match=r"a solver named 'astar' is already registered \(from vfopt\)"):
        catalog.register(ASTAR)
    catalog.register(SolverSpec("mine", "mine", ASTAR.factory))
    assert catalog.origin("mine") == "this program"


def test_the_extension_api_is_importable_from_the_top_level() -> None:
    for name in vfopt.EXTENSION_API:
        assert getattr(vfopt, name) is not None, name
    assert set(vfopt.EXTENSION_API) <= set(vfopt.__all__)
    assert vfopt.SolverSpec is SolverSpec and vfopt.check_planner.__module__ == "vfopt.planning.contract"
