"""experiments/table2.py's summaries on made-up numbers (the runs themselves are the experiment's)."""

from __future__ import annotations

import importlib.util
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
    assert len(jobs) == 3 * 5 * len(methods)
    assert len({j.seed for j in jobs if j.method == "ibvs"}) == 15  # a seed per (task, pair)


def test_the_table_prints_mean_and_std_next_to_the_paper(table2: ModuleType) -> None:
    text = table2.table(_rows(table2, {}), "c", "TASK 3")
    assert "Visual servoing" in text and "VS, roll at first fit" in text
    assert "0.03 ± 0.00 (paper 0.2 ± 0.02)" in text.replace("  ", " ")
    assert "reached the goal (of 5): Visual servoing 5" in text


@pytest.mark.parametrize(("hybrid_path", "holds"), [(15.0, True), (25.0, False)])
def test_the_path_ordering_follows_the_numbers(table2: ModuleType, hybrid_path: float, holds: bool) -> None:
    lines = table2.orderings(_rows(table2, {"hybrid": hybrid_path, "ibvs": 20.0}))
    line = next(x for x in lines if x.endswith("task 3: hybrid shorter path than IBVS"))
    assert line.strip().startswith("holds") is holds


def test_the_table_plot_is_written(table2: ModuleType, tmp_path: Path) -> None:
    pytest.importorskip("matplotlib")
    written = table2._plot_table(_rows(table2, {}), tmp_path / "table2.png")
    assert written is not None and written.stat().st_size > 10_000
