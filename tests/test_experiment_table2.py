"""experiments/table2.py's summaries on made-up numbers (the runs themselves are the experiment's)."""

from __future__ import annotations

import importlib.util
import math
import sys
from pathlib import Path
from types import ModuleType
from typing import Any

import pytest

ROOT = Path(__file__).resolve().parents[1]


@pytest.fixture(scope="module")
def table2() -> ModuleType:
    spec = importlib.util.spec_from_file_location("table2", ROOT / "experiments" / "table2.py")
    assert spec is not None and spec.loader is not None
    module = importlib.util.module_from_spec(spec)
    sys.modules["table2"] = module  # dataclasses look their module up by name
    spec.loader.exec_module(module)
    return module


def _rows(table2: ModuleType, path_cm: dict[str, float]) -> list[dict[str, Any]]:
    rows = []
    for job in table2.jobs():
        if job.task == "fig5":
            continue
        error = 2.0 if job.method == "feedforward" else 0.03 + 0.001 * job.case
        rows.append({"job": job, "status": "reached", "error_cm": error, "time_s": 10.0 + job.case,
                     "path_cm": path_cm.get(job.method, 20.0) + job.case, "switches": 4 + job.case})
    return rows


def test_every_task_method_and_pair_is_a_job(table2: ModuleType) -> None:
    jobs = [j for j in table2.jobs() if j.task != "fig5"]
    methods = [m for m, _ in table2.METHODS + table2.VARIANTS]
    assert {"ibvs", "ibvs-paper", "feedforward", "hybrid", "replan", "ibvs-first-fit"} <= set(methods)
    assert len(jobs) == 3 * 5 * len(methods)
    assert len({j.seed for j in jobs if j.method == "ibvs"}) == 15  # a seed per (task, pair)
    thirty = [j for j in table2.jobs(pairs=30, faults="hardware", fig5=False)]
    assert len(thirty) == 3 * 30 * len(methods) and {j.faults for j in thirty} == {"hardware"}
    fresh = table2.jobs(pairs=30, pair_seed=41, run_seed=7000, fig5=False)
    assert {j.pair_seed for j in fresh} == {41, 42, 43} and min(j.seed for j in fresh) == 7100
    assert not {j.seed for j in fresh} & {j.seed for j in thirty}


def test_tasks_controllers_and_fault_overrides_select_the_jobs(table2: ModuleType) -> None:
    chosen = table2.jobs(pairs=30, faults="hardware", tasks=(3,), methods=("replan", "hybrid"), fig5=False,
                         fault_values=("occlusion_rate_hz=0.5",))
    assert len(chosen) == 30 * 2 and {j.task for j in chosen} == {"c"}
    assert {j.method for j in chosen} == {"replan", "hybrid"}
    assert {j.fault_values for j in chosen} == {("occlusion_rate_hz=0.5",)}


def test_more_pairs_extend_the_papers_five(table2: ModuleType) -> None:
    """The first five of 30 pairs are the paper-sized set's (one generator, one seed)."""
    five = [table2.task_problem("problems/table2_task3.toml", i, 5, None) for i in range(5)]
    thirty = [table2.task_problem("problems/table2_task3.toml", i, 30, None) for i in range(5)]
    assert [(p.start, p.goal) for p in five] == [(p.start, p.goal) for p in thirty]
    fresh = table2.task_problem("problems/table2_task3.toml", 0, 30, 41)
    assert (fresh.start, fresh.goal) != (five[0].start, five[0].goal)


def test_the_table_prints_mean_and_ci_next_to_the_paper(table2: ModuleType) -> None:
    text = table2.table(_rows(table2, {}), "c", "TASK 3")
    assert "VS (the paper's servo)" in text and "VS, roll at first fit" in text and "Replanning" in text
    # five pairs at 0.030, 0.031, ..., 0.034 cm: mean 0.032, t(4) * s / sqrt(5) = 0.002
    assert "0.03 ± 0.00 (paper 0.2 ± 0.02)" in text.replace("  ", " ")
    assert "5/5 [57, 100 %]" in text


def test_confidence_intervals() -> None:
    spec = importlib.util.spec_from_file_location("table2_ci", ROOT / "experiments" / "table2.py")
    assert spec is not None and spec.loader is not None
    module = importlib.util.module_from_spec(spec)
    sys.modules["table2_ci"] = module
    spec.loader.exec_module(module)
    mean, half, n = module.mean_ci([1.0, 2.0, 3.0, 4.0, 5.0])
    assert (mean, n) == (3.0, 5) and half == pytest.approx(2.776 * math.sqrt(2.5) / math.sqrt(5))
    low, high = module.wilson(29, 30)
    assert 0.82 < low < 0.84 and 0.99 < high <= 1.0
    difference, half = module.diff_ci([1.0, 1.1, 0.9, 1.0], [2.0, 2.2, 1.8, 2.0])
    assert difference == pytest.approx(-1.0) and 0.0 < half < 0.5
    assert module._verdict(-1.0, 0.5, True) == "holds" and module._verdict(-0.2, 0.5, True) == "holds (within noise)"
    assert module._verdict(0.3, 0.5, True) == "DOES NOT HOLD"


@pytest.mark.parametrize(("hybrid_path", "holds"), [(15.0, True), (25.0, False)])
def test_the_path_ordering_follows_the_numbers(table2: ModuleType, hybrid_path: float, holds: bool) -> None:
    lines = table2.orderings(_rows(table2, {"hybrid": hybrid_path, "ibvs": 20.0}))
    line = next(x for x in lines if "task 3: hybrid shorter path than IBVS:" in x)
    assert line.strip().startswith("holds") is holds


def test_an_ordering_over_a_controller_not_run_says_so(table2: ModuleType) -> None:
    rows = [r for r in _rows(table2, {"hybrid": 15.0, "ibvs": 20.0}) if r["job"].method != "ibvs-paper"]
    lines = table2.orderings(rows)
    line = next(x for x in lines if "hybrid fewer switches than the paper's IBVS" in x)
    assert line.split()[0] == "n/a" and line.endswith("ibvs-paper not run") and "nan" not in line


@pytest.mark.parametrize(("argv", "message"), [
    (["--pairs", "0"], "argument --pairs: expected an integer >= 1, found '0'"),
    (["--faults", "default,gentle"], "expected --faults among default, hardware, none, found 'default,gentle'"),
    (["--pairs", "many"], "argument --pairs: expected an integer, found 'many'"),
    (["--faults", "nope"], "expected --faults among default, hardware, none, found 'nope'"),
    (["--fault", "occlusion_share=0.9"], "expected a number in [0, 0.75], found 0.9"),
    (["--fault", "slipperiness=1"], "expected a fault among"),
    (["--tasks", "4"], "expected --tasks among 1, 2, 3, found '4'"),
    (["--controllers", "ibvs,pid"], "expected --controllers among ibvs, ibvs-paper"),
])
def test_bad_input_is_exit_2_and_one_line(table2: ModuleType, argv: list[str], message: str,
                                          capsys: pytest.CaptureFixture[str]) -> None:
    assert table2.main(argv) == 2
    captured = capsys.readouterr()
    assert captured.out == "" and captured.err.count("\n") == 1 and message in captured.err


def test_the_table_plot_is_written(table2: ModuleType, tmp_path: Path) -> None:
    pytest.importorskip("matplotlib")
    written = table2._plot_table(_rows(table2, {}), tmp_path / "table2.png")
    assert written is not None and written.stat().st_size > 10_000


def test_targets_say_n_a_for_a_controller_not_run(table2: ModuleType) -> None:
    from types import SimpleNamespace

    def row(method: str, status: str) -> dict[str, Any]:
        return {"job": SimpleNamespace(task="c", method=method, faults="hardware"), "status": status,
                "error_cm": 0.01, "switches": 5, "plan_switches": 4, "path_cm": 30.0, "plan_path_cm": 28.0,
                "time_s": 20.0}

    lines = table2.targets([row("replan", "reached"), row("replan", "limit"), row("feedforward", "stopped"),
                            row("hybrid", "reached")])
    by_method = {m: next(line for line in lines if f" {m} reached" in line) for m in ("replan", "hybrid", "ibvs")}
    assert "MISSED" in by_method["replan"] and "1/2 = 50 %" in by_method["replan"]
    assert "met" in by_method["hybrid"] and "1/1 = 100 %" in by_method["hybrid"]
    assert "n/a" in by_method["ibvs"] and "not run" in by_method["ibvs"] and "nan" not in by_method["ibvs"]


def test_the_width_after_the_first_slide_is_the_one_the_next_move_was_made_with(table2: ModuleType) -> None:
    from vfopt.backends import Friction
    from vfopt.control.base import StepNote
    from vfopt.execution import RunSample

    def sample(t: float, moving: bool, width: float | None, roll: bool = False) -> RunSample:
        note = None if width is None else StepNote(object_width_m=width)
        right = Friction.HIGH if roll else Friction.LOW  # a roll: both pads high; a slide: one low
        return RunSample(t, Friction.HIGH, right, 1.0, 1.0, moving, None, None, note)

    widths = [0.020, 0.020, 0.020, 0.021, 0.024, 0.025, 0.025, 0.026]
    moving = [False, True, True, False, False, False, True, False]
    samples = [sample(0.1 * i, m, w) for i, (m, w) in enumerate(zip(moving, widths))]
    assert table2._width_after_first_slide(samples) == 0.025  # the frame after the slide learnt, not 0.021
    assert table2._width_after_first_slide(samples[:6]) == 0.025  # no move after it: the last estimate
    assert table2._width_after_first_slide([sample(0.0, False, 0.02)]) is None  # nothing moved
    rolled_first = [sample(0.0, False, 0.023), sample(0.1, True, 0.023, roll=True), sample(0.2, False, 0.0235),
                    sample(0.3, True, 0.0235), sample(0.4, False, 0.025), sample(0.5, True, 0.025)]
    assert table2._width_after_first_slide(rolled_first) == 0.025  # not 0.0235, the estimate after the roll
    assert table2._width_after_first_slide(rolled_first[:3]) is None  # a roll alone is no slide
