"""Summary statistics: medians, quartiles and success rates, in Markdown and CSV."""

from __future__ import annotations

import csv
import io
import math

import pytest

from vfopt.bench.records import RunKey, RunRecord, RunStatus, canonical_json
from vfopt.bench.summary import ALL_PROBLEMS, Quartiles, Summarizer, to_csv, to_markdown


def rec(file: str, solver: str, run: int, status: RunStatus, time_s: float, length_m: float | None) -> RunRecord:
    key = RunKey(file, 1, solver, canonical_json({}), run, run)
    ok = status in (RunStatus.EXACT, RunStatus.APPROXIMATE)
    return RunRecord(
        key=key, problem="p", solver=solver, params={}, status=status, message="", time_s=time_s,
        solver_time_s=time_s, time_limit_s=1.0, path_length_m=length_m, switches=run if ok else None,
        expansions=10 * (run + 1), memory_mb=0.0,
    )


def test_quartiles_follow_numpys_linear_interpolation() -> None:
    q = Quartiles.of([4.0, 1.0, 3.0, 2.0])
    assert (q.n, q.q1, q.median, q.q3) == (4, 1.75, 2.5, 3.25)
    assert Quartiles.of([]).n == 0 and math.isnan(Quartiles.of([]).median)


def test_times_count_every_run_plan_metrics_only_successful_ones() -> None:
    s = Summarizer(solver_order=["b", "a"])
    s.add(rec("f1.toml", "a", 0, RunStatus.EXACT, 0.010, 0.20))
    s.add(rec("f1.toml", "a", 1, RunStatus.EXACT, 0.030, 0.40))
    s.add(rec("f1.toml", "a", 2, RunStatus.TIMEOUT, 1.000, 0.99))  # a partial plan's length is not counted
    s.add(rec("f1.toml", "a", 3, RunStatus.ERROR, 0.002, None))
    s.add(rec("f2.toml", "b", 0, RunStatus.APPROXIMATE, 0.5, 0.3))
    groups = s.groups()
    assert [(g.problem_file, g.solver) for g in groups] == [
        ("f1.toml", "a"), ("f2.toml", "b"), (ALL_PROBLEMS, "b"), (ALL_PROBLEMS, "a"),
    ]
    a = groups[0]
    assert (a.runs, a.successes, a.errors, a.success_rate) == (4, 2, 1, 0.5)
    assert a.stat("time").n == 4 and a.stat("time").median == pytest.approx(0.02)
    assert a.stat("path_length").n == 2 and a.stat("path_length").median == pytest.approx(0.30)
    assert a.stat("switches").median == 0.5 and a.stat("expansions").n == 4
    assert dict(a.statuses) == {"exact": 2, "timeout": 1, "error": 1}
    assert s.values("f1.toml", "a", "path_length") == [0.20, 0.40]


def test_markdown_puts_success_beside_the_times_and_csv_has_si_values() -> None:
    s = Summarizer()
    for run, t in enumerate((0.001, 0.002, 0.003)):
        s.add(rec("problems/x.toml", "astar", run, RunStatus.EXACT, t, 0.25))
    md = to_markdown(s.groups())
    header = next(line for line in md.splitlines() if line.startswith("| solver"))
    cells = [c.strip() for c in header.strip("|").split("|")]
    assert cells[:4] == ["solver", "runs", "success", "time (ms)"]
    row = next(line for line in md.splitlines() if line.startswith("| `astar`"))
    assert "| 3/3 (100 %) | 2.00 [1.50, 2.50] |" in row and "25.00 [25.00, 25.00]" in row
    rows = list(csv.DictReader(io.StringIO(to_csv(s.groups()))))
    assert rows[0]["solver"] == "astar" and rows[0]["success_rate"] == "1.0"
    assert float(rows[0]["time_s_median"]) == pytest.approx(0.002)
    assert float(rows[0]["path_length_m_q3"]) == pytest.approx(0.25)
    assert rows[0]["cost_m_median"] == ""  # no costs recorded: empty, not "nan"
