"""The process's lattice store and the disk cache: shared, bounded, exact, and never in the way."""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np
import pytest

import vfopt
from vfopt.model import Action, FingerState, KinematicModel, Mode, Rectangle
from vfopt.planning import lattice_disk
from vfopt.planning.base import Budget, PlanResult, PlanStatus
from vfopt.planning.lattice import Grid, Lattice
from vfopt.planning.lattice_cache import SHARED, LatticeCache, LatticeStore
from vfopt.planning.lattice_disk import DiskCache, cache_directory
from vfopt.planning.registry import REGISTRY
from vfopt.planning.validate import plan_violations
from vfopt.problem import Problem, load_problem
from vfopt.problem_sets import random_feasible_pairs

MODEL = KinematicModel()
STEP = 0.001
FIG4 = Problem(FingerState(0.070, 0.075, 3), FingerState(0.12, 0.12, 0), name="fig4")
FIG5 = Problem(FingerState(0.07, 0.07, 0), FingerState(0.12, 0.12, 0), name="fig5")
LATTICE_SOLVERS = [
    ("astar", {"heuristic": "paper"}),
    ("astar", {"heuristic": "shift"}),
    ("wastar-smooth", {"epsilon": 2.0, "beta": 0.1}),
    ("astar-smooth", {"node": "state-action"}),
]


def _problems() -> list[Problem]:
    rng = np.random.default_rng(11)
    pairs = random_feasible_pairs(MODEL, 6, rng, "same") + random_feasible_pairs(MODEL, 6, rng, "different")
    off_grid = [
        Problem(FingerState(0.07234, 0.0811, 0), FingerState(0.11, 0.10, 1), name="off-grid-1"),
        Problem(FingerState(0.0905, 0.1003, 2), FingerState(0.08, 0.09, 2), name="off-grid-2"),
    ]
    rect = KinematicModel(obj=Rectangle(0.02, 0.03))
    rectangle = Problem(FingerState(0.08, 0.08, 1), FingerState(0.11, 0.12, 0), model=rect, true_model=rect)
    return [FIG4, FIG5, *(Problem(s, g, name=f"random-{i}") for i, (s, g) in enumerate(pairs)), *off_grid, rectangle]


PROBLEMS = _problems()


def _same_plan(a: PlanResult, b: PlanResult) -> None:
    assert a.status is b.status and a.message == b.message
    assert a.waypoints == b.waypoints  # every state, angle and pose, to the last bit
    assert a.cost == b.cost and a.metrics == b.metrics
    assert (a.stats.expansions, a.stats.generated, a.stats.reopened) == (
        b.stats.expansions,
        b.stats.generated,
        b.stats.reopened,
    )
    assert np.array_equal(a.expanded, b.expanded)


@pytest.mark.parametrize(("name", "params"), LATTICE_SOLVERS, ids=lambda v: str(v))
def test_shared_lattices_give_the_plans_of_a_fresh_build(name: str, params: dict[str, object]) -> None:
    """Plans through the shared store (warmed by every other problem, in shuffled order) are bit-identical to
    plans on a lattice built for that problem alone, as every call built it before the store existed."""
    order = np.random.default_rng(5).permutation(len(PROBLEMS))
    for i in order:
        problem = PROBLEMS[i]
        shared = vfopt.plan(problem, name, Budget(time_s=30), **params)
        fresh_planner = REGISTRY.create(name, **params)
        fresh_planner._lattices = LatticeCache(STEP, LatticeStore(1, disk=None))  # type: ignore[attr-defined]
        fresh = fresh_planner.solve(problem, Budget(time_s=30))
        assert fresh.status is PlanStatus.EXACT, (problem.name, fresh.message)
        _same_plan(shared, fresh)


def test_starts_on_one_grid_share_one_lattice_bit_for_bit() -> None:
    """Every start on the 1 mm grid computes the same grid, so the tables are those of any one of them."""
    grids = {Grid.through(MODEL.hand, STEP, p.start) for p in PROBLEMS[:14]}
    assert len(grids) == 1
    reference = Lattice.build(MODEL, STEP, FingerState(0.065, 0.065, 0))
    assert reference.grid == next(iter(grids))


def test_every_planner_and_every_call_shares_the_store() -> None:
    store = LatticeStore(4, disk=None)
    planners = [REGISTRY.create("astar"), REGISTRY.create("wastar-smooth")]
    for planner in planners:
        planner._lattices = LatticeCache(STEP, store)  # type: ignore[attr-defined]
    first = planners[0].lattice(MODEL, FIG4.start)  # type: ignore[attr-defined]
    assert planners[1].lattice(MODEL, FIG5.start) is first  # type: ignore[attr-defined]
    assert store.stats.builds == 1 and store.stats.hits == 1
    assert planners[0].lattice(MODEL, FingerState(0.0905, 0.1, 0)) is not first  # type: ignore[attr-defined]
    assert store.stats.builds == 2


def test_vfopt_plan_called_again_does_not_build_again() -> None:
    vfopt.plan(FIG4, "wastar-smooth")
    before = SHARED.stats
    for solver in ("wastar-smooth", "astar", "wastar"):
        vfopt.plan(FIG4, solver)
    after = SHARED.stats
    assert after.builds == before.builds and after.disk_hits == before.disk_hits
    assert after.hits == before.hits + 3


def test_the_store_is_bounded_least_recently_used_first() -> None:
    store = LatticeStore(2, disk=None)
    models = [KinematicModel(obj=Rectangle.square(side)) for side in (0.020, 0.0201, 0.0202)]
    grid = Grid.through(MODEL.hand, 0.005, FingerState(0.065, 0.065, 0))
    a = store.get(models[0], grid)
    store.get(models[1], grid)
    assert store.get(models[0], grid) is a  # used again: now the most recent
    store.get(models[2], grid)  # drops models[1]
    assert len(store) == 2
    builds = store.stats.builds
    assert store.get(models[0], grid) is a
    store.get(models[1], grid)
    assert store.stats.builds == builds + 1


def test_a_model_a_tenth_of_a_millimetre_larger_is_another_lattice() -> None:
    """The key is exact: the tables of a 20.0 mm cube are never handed out for a 20.1 mm one."""
    store = LatticeStore(4, disk=None)
    grid = Grid.through(MODEL.hand, STEP, FingerState(0.065, 0.065, 0))
    small = store.get(KinematicModel(obj=Rectangle.square(0.0200)), grid)
    larger = store.get(KinematicModel(obj=Rectangle.square(0.0201)), grid)
    assert small is not larger and store.stats.builds == 2
    assert small.roll_steps != larger.roll_steps or not np.array_equal(small.roll_ok[True], larger.roll_ok[True])


# -- snapping ------------------------------------------------------------------------------


def test_snapped_replans_from_measured_states_share_one_lattice() -> None:
    store = LatticeStore(4, disk=None)
    planner = REGISTRY.create("wastar-smooth", snap_start=True)
    planner._lattices = LatticeCache(STEP, store)  # type: ignore[attr-defined]
    rng = np.random.default_rng(2)
    for _ in range(5):
        measured = FingerState(0.08 + rng.uniform(0, 0.001), 0.09 + rng.uniform(0, 0.001), 0)
        result = planner.solve(Problem(measured, FingerState(0.11, 0.1, 1)))
        assert result.status is PlanStatus.EXACT
        first = result.waypoints[0].configuration.state
        assert abs(first.d_left_m - measured.d_left_m) <= STEP / 2 + 1e-12
        assert abs(first.d_right_m - measured.d_right_m) <= STEP / 2 + 1e-12
        assert "the start was moved" in result.message and "mm onto the lattice node" in result.message
        assert plan_violations(result, MODEL, STEP) == []
    assert store.stats.builds == 1 and store.stats.hits == 4


def test_snapping_leaves_a_start_on_the_grid_alone() -> None:
    for problem in PROBLEMS[:6]:
        plain = vfopt.plan(problem, "wastar-smooth")
        snapped = vfopt.plan(problem, "wastar-smooth", snap_start=True)
        _same_plan(plain, snapped)
        assert snapped.waypoints[0].configuration.state == problem.start


def test_without_snapping_a_measured_start_is_the_plans_start() -> None:
    measured = FingerState(0.07234, 0.0811, 0)
    result = vfopt.plan(Problem(measured, FingerState(0.11, 0.1, 1)), "wastar-smooth")
    assert result.waypoints[0].configuration.state == measured
    assert "moved" not in result.message


# -- disk ----------------------------------------------------------------------------------


def _tables_equal(a: Lattice, b: Lattice) -> bool:
    return (
        a.grid == b.grid
        and a.successors == b.successors
        and a.roll_steps == b.roll_steps
        and a.roll_rounding_m == b.roll_rounding_m
        and all(np.array_equal(a.slide_ok[m], b.slide_ok[m]) for m in (Mode.SLIDE_LEFT, Mode.SLIDE_RIGHT))
        and all(np.array_equal(a.roll_ok[c], b.roll_ok[c]) for c in (True, False))
    )


def test_a_new_process_reads_the_lattice_from_disk(tmp_path: Path) -> None:
    grid = Grid.through(MODEL.hand, STEP, FIG4.start)
    writer = LatticeStore(2, DiskCache(tmp_path))
    built = writer.get(MODEL, grid)
    assert len(list((tmp_path).glob("*.lattice"))) == 1
    reader = LatticeStore(2, DiskCache(tmp_path))  # another process: empty memory, same directory
    loaded = reader.get(MODEL, grid)
    assert reader.stats.disk_hits == 1 and reader.stats.builds == 0
    assert _tables_equal(loaded, built) and loaded.model == MODEL


def test_the_file_name_depends_on_model_grid_format_and_code(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    disk = DiskCache(tmp_path)
    grid = Grid.through(MODEL.hand, STEP, FIG4.start)
    key = disk.key(MODEL, grid)
    assert disk.key(KinematicModel(obj=Rectangle.square(0.0251)), grid) != key
    assert disk.key(MODEL, Grid.through(MODEL.hand, STEP, FingerState(0.0705, 0.075, 0))) != key
    assert disk.key(MODEL, Grid.through(MODEL.hand, 0.002, FIG4.start)) != key
    monkeypatch.setattr(lattice_disk, "FORMAT_VERSION", lattice_disk.FORMAT_VERSION + 1)
    assert disk.key(MODEL, grid) != key
    monkeypatch.undo()
    other_code = DiskCache(tmp_path)
    other_code._code = "another version of the kinematics"
    assert other_code.key(MODEL, grid) != key


@pytest.mark.parametrize("damage", ["truncate", "flip", "garbage", "empty"])
def test_a_damaged_file_is_a_miss_not_an_error(tmp_path: Path, damage: str) -> None:
    grid = Grid.through(MODEL.hand, STEP, FIG4.start)
    built = LatticeStore(2, DiskCache(tmp_path)).get(MODEL, grid)
    (path,) = tmp_path.glob("*.lattice")
    data = path.read_bytes()
    if damage == "truncate":
        data = data[: len(data) // 2]
    elif damage == "flip":
        data = data[:-10] + bytes([data[-10] ^ 1]) + data[-9:]
    elif damage == "garbage":
        data = b"vfopt-lattice\n{not json\n" + data[100:]
    else:
        data = b""
    path.write_bytes(data)
    store = LatticeStore(2, DiskCache(tmp_path))
    assert _tables_equal(store.get(MODEL, grid), built)
    assert store.stats.builds == 1 and store.stats.disk_hits == 0


def test_an_unwritable_cache_directory_never_fails_a_plan(tmp_path: Path) -> None:
    blocker = tmp_path / "a-file"
    blocker.write_text("not a directory")
    store = LatticeStore(2, DiskCache(blocker / "lattices"))
    planner = REGISTRY.create("astar")
    planner._lattices = LatticeCache(STEP, store)  # type: ignore[attr-defined]
    assert planner.solve(FIG4).status is PlanStatus.EXACT
    assert store.stats.builds == 1


def test_the_disk_keeps_at_most_max_entries(tmp_path: Path) -> None:
    disk = DiskCache(tmp_path, max_entries=2)
    store = LatticeStore(8, disk)
    for i, side in enumerate((0.020, 0.021, 0.022)):
        store.get(KinematicModel(obj=Rectangle.square(side)), Grid.through(MODEL.hand, 0.005, FIG5.start))
        for j, path in enumerate(sorted(tmp_path.glob("*.lattice"), key=lambda p: p.stat().st_mtime)):
            os.utime(path, (1000 + 10 * i + j, 1000 + 10 * i + j))
    assert len(list(tmp_path.glob("*.lattice"))) == 2


def test_the_environment_chooses_the_directory(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.delenv("VFOPT_CACHE_DIR", raising=False)
    monkeypatch.delenv("VFOPT_DISK_CACHE", raising=False)
    monkeypatch.setenv("XDG_CACHE_HOME", str(tmp_path / "xdg"))
    assert cache_directory() == tmp_path / "xdg" / "vfopt" / "lattices"
    monkeypatch.setenv("XDG_CACHE_HOME", "relative/path")  # not absolute: ignored, as the XDG spec says
    assert cache_directory() == Path.home() / ".cache" / "vfopt" / "lattices"
    monkeypatch.setenv("VFOPT_CACHE_DIR", str(tmp_path / "mine"))
    assert cache_directory() == tmp_path / "mine" / "lattices"
    for off in ("0", "off", "False", "no"):
        monkeypatch.setenv("VFOPT_DISK_CACHE", off)
        assert cache_directory() is None
        assert DiskCache().load(MODEL, Grid.through(MODEL.hand, STEP, FIG4.start)) is None


def test_the_tests_never_touch_the_users_cache() -> None:
    directory = cache_directory()
    assert directory is not None and "vfopt-test-cache-" in str(directory)


def test_a_plan_on_a_lattice_from_disk_is_the_plan_on_a_built_one(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    """A process that reads the lattice from disk plans Fig. 4 exactly as one that built it."""
    monkeypatch.setenv("VFOPT_CACHE_DIR", str(tmp_path))
    problem = load_problem("problems/fig4.toml")
    built = LatticeStore(2, DiskCache())
    planner = REGISTRY.create("wastar-smooth")
    planner._lattices = LatticeCache(STEP, built)  # type: ignore[attr-defined]
    first = planner.solve(problem)
    loaded = LatticeStore(2, DiskCache())
    planner._lattices = LatticeCache(STEP, loaded)  # type: ignore[attr-defined]
    again = planner.solve(problem)
    assert built.stats.builds == 1 and loaded.stats.disk_hits == 1
    _same_plan(first, again)


# -- planning from a file's tables, without numpy ------------------------------------------

RECTANGLE = KinematicModel(obj=Rectangle(0.02, 0.03))


@pytest.mark.parametrize("model", [MODEL, RECTANGLE], ids=["cube", "rectangle"])
def test_a_files_chains_and_rolls_are_numpys_to_the_last_bit(tmp_path: Path, model: KinematicModel) -> None:
    """What the file holds for the waypoints is what numpy computes per plan: every node's
    chain in every (mode, label) layer, and every roll edge's four-bar as build_waypoints
    solves it for one roll (scalars d, the sampled phi)."""
    from vfopt.model import roll
    from vfopt.planning.lattice import ACTIONS, CHAIN_LAYERS

    grid = Grid.through(model.hand, STEP, FingerState(0.08, 0.08, 1))
    built = LatticeStore(2, DiskCache(tmp_path)).get(model, grid)
    loaded = LatticeStore(2, DiskCache(tmp_path)).get(model, grid)
    assert loaded.stored is not None and built.stored is None
    for mode, k in CHAIN_LAYERS:
        assert [list(r) for r in loaded.node_chains(mode, k).rows] == built.node_chains(mode, k).table.tolist()
    phi = np.linspace(0.0, np.pi / 2.0, roll.ROLL_SAMPLES)
    checked = 0
    for ccw in (True, False):
        table = built.successors[ACTIONS.index(Action.ROTATE_CCW if ccw else Action.ROTATE_CW)]
        keys = [key for key, succ in enumerate(table) if succ >= 0]
        for key in keys[:: max(1, len(keys) // 150)]:  # about 150 edges a direction, every label
            state = built.state(key)
            sol = roll.roll_chain(model.hand, model.obj, ccw, state.d_left_m, state.d_right_m, state.quarter_turns, phi)
            got = loaded.roll_samples(ccw, state)
            assert got is not None
            assert (list(got.xs), list(got.ys)) == (sol.x.tolist(), sol.y.tolist())
            assert (got.theta_left_end, got.theta_right_end, got.yaw_end) == (
                float(sol.theta_left[-1]), float(sol.theta_right[-1]), float(sol.yaw[-1])
            )
            checked += 1
        no_roll = next(key for key, succ in enumerate(table) if succ < 0)
        assert loaded.roll_samples(ccw, built.state(no_roll)) is None
    assert checked > 100
    off = FingerState(0.0805, 0.08, 1)
    assert loaded.roll_samples(True, off) is None
    assert loaded.roll_samples(True, FingerState(0.08 + 1e-15, 0.08, 1)) is None


@pytest.mark.parametrize(("name", "params"), LATTICE_SOLVERS, ids=lambda v: str(v))
def test_plans_on_a_files_lattice_are_those_of_a_build(tmp_path: Path, name: str, params: dict[str, object]) -> None:
    writer = LatticeStore(4, DiskCache(tmp_path))
    for problem in PROBLEMS:
        fresh_planner = REGISTRY.create(name, **params)
        fresh_planner._lattices = LatticeCache(STEP, writer)  # type: ignore[attr-defined]
        fresh = fresh_planner.solve(problem, Budget(time_s=30))  # built here (and written)
        from_file = REGISTRY.create(name, **params)
        reader = LatticeStore(4, DiskCache(tmp_path))  # a new process's store
        from_file._lattices = LatticeCache(STEP, reader)  # type: ignore[attr-defined]
        for _ in range(2):  # the file's first plan and a repeated one
            _same_plan(from_file.solve(problem, Budget(time_s=30)), fresh)
        assert reader.stats.disk_hits == 1 and reader.stats.builds == 0


def test_vfopt_plan_on_a_cached_lattice_imports_no_numpy(tmp_path: Path) -> None:
    """The command's whole plan path (problem file, search, waypoints, summary) runs on the
    file's tables: numpy, half of the process's start-up, is never imported."""
    import subprocess
    import sys

    problem = Path(__file__).resolve().parents[2] / "problems" / "fig4.toml"
    script = (
        "import sys\n"
        "from vfopt.cli import main\n"
        f"code = main(['plan', {str(problem)!r}])\n"
        "print('numpy imported:', 'numpy' in sys.modules)\n"
        "sys.exit(code)\n"
    )
    env = {**os.environ, "VFOPT_CACHE_DIR": str(tmp_path)}
    runs = [subprocess.run([sys.executable, "-c", script], env=env, capture_output=True, text=True, timeout=120)
            for _ in range(2)]
    assert [r.returncode for r in runs] == [0, 0], runs[1].stderr
    assert "numpy imported: True" in runs[0].stdout  # the first run builds the lattice with numpy
    assert "numpy imported: False" in runs[1].stdout
    assert runs[0].stdout.splitlines()[:-2] == runs[1].stdout.splitlines()[:-2]  # all but the search time


def test_a_files_lattice_and_its_plans_pickle(tmp_path: Path) -> None:
    """Worker processes send results back: a plan (its expanded rows made lazily from the
    lattice) and a lattice whose tables are views of a file's bytes pickle as their values."""
    import pickle

    grid = Grid.through(MODEL.hand, STEP, FIG4.start)
    LatticeStore(2, DiskCache(tmp_path)).get(MODEL, grid)
    store = LatticeStore(2, DiskCache(tmp_path))
    planner = REGISTRY.create("wastar-smooth")
    planner._lattices = LatticeCache(STEP, store)  # type: ignore[attr-defined]
    result = planner.solve(FIG4)
    assert store.stats.disk_hits == 1
    again = pickle.loads(pickle.dumps(result))
    _same_plan(again, result)
    lattice = store.get(MODEL, grid)
    copy = pickle.loads(pickle.dumps(lattice))
    assert _tables_equal(copy, lattice) and copy.stored is not None
    assert copy.node_chains(Mode.SLIDE_RIGHT, 3).rows == lattice.node_chains(Mode.SLIDE_RIGHT, 3).rows
