"""The results file: records round-trip, seeds, corrupt-line detection on resume."""

from __future__ import annotations

import json
import logging
from pathlib import Path

import pytest

from vfopt.bench.records import SEED_MODULUS, RunKey, RunRecord, RunStatus, canonical_json, derive_seed
from vfopt.bench.store import ResultStore, append_line


def record(run: int, status: RunStatus = RunStatus.EXACT, cost: float | None = 1.5) -> RunRecord:
    key = RunKey("problems/x.toml", 2, "astar", canonical_json({"step_cm": 0.1}), run, 1000 + run)
    return RunRecord(
        key=key, problem="x-2", solver="astar", params={"step_cm": 0.1}, status=status, message="m",
        time_s=0.01 * (run + 1), solver_time_s=0.009, time_limit_s=10.0, cost=cost, path_length_m=0.2,
        switches=3, actions=40, rotations=1, expansions=100, generated=300, goal_error_m=0.0, goal_turns_error=0,
        peak_rss_mb=50.0, memory_mb=0.5, overhead_s=1e-5, pid=7,
    )


def write(path: Path, records: list[RunRecord]) -> None:
    store = ResultStore(path)
    fd = store.open_append()
    try:
        for r in records:
            append_line(fd, r.to_line())
    finally:
        import os

        os.close(fd)


def test_record_round_trips_through_its_json_line() -> None:
    r = record(3)
    line = r.to_line()
    assert line.endswith(b"\n") and line.count(b"\n") == 1
    back = RunRecord.from_json(json.loads(line))
    assert back == r
    data = json.loads(line)
    assert data["schema"] == "vfopt.bench.run/1" and data["success"] is True and data["status"] == "exact"
    missing = RunRecord.from_json(json.loads(record(0, RunStatus.ERROR, cost=float("nan")).to_line()))
    assert missing.cost is None and not missing.success  # NaN is written as null


@pytest.mark.parametrize(
    ("change", "match"),
    [
        ({"schema": "other/1"}, "expected schema 'vfopt.bench.run/1'"),
        ({"case": "2"}, "expected case to be an integer"),
        ({"status": "done"}, "'done' is not a valid RunStatus"),
        ({"cost": "1.0"}, "expected cost to be a number or null"),
    ],
)
def test_bad_records_say_what_is_wrong(change: dict[str, object], match: str) -> None:
    data = json.loads(record(0).to_line()) | change
    with pytest.raises(ValueError, match=match):
        RunRecord.from_json(data)
    data = json.loads(record(0).to_line())
    del data["seed"]
    with pytest.raises(ValueError, match="expected the key 'seed'"):
        RunRecord.from_json(data)


def test_seeds_are_stable_distinct_and_in_range() -> None:
    base = derive_seed(0, "problems/a.toml", 1, "astar{}", 0)
    assert base == derive_seed(0, "problems/a.toml", 1, "astar{}", 0)
    assert base == 1392822831  # fixed across processes and machines (BLAKE2b, not Python's salted hash)
    variants = {
        derive_seed(1, "problems/a.toml", 1, "astar{}", 0),
        derive_seed(0, "problems/b.toml", 1, "astar{}", 0),
        derive_seed(0, "problems/a.toml", 2, "astar{}", 0),
        derive_seed(0, "problems/a.toml", 1, "wastar{}", 0),
        derive_seed(0, "problems/a.toml", 1, "astar{}", 1),
    }
    assert base not in variants and len(variants) == 5
    assert all(0 <= s < SEED_MODULUS for s in variants)


def test_scan_finds_finished_keys_and_first_line_wins(tmp_path: Path) -> None:
    path = tmp_path / "results.jsonl"
    duplicate = RunRecord.from_json(json.loads(record(1).to_line()) | {"message": "second"})
    write(path, [record(0), record(1), duplicate])
    scan = ResultStore(path).prepare()
    assert scan.finished == {record(0).key, record(1).key} and scan.duplicates == 1 and scan.corrupt == ()
    assert [r.message for r in ResultStore(path).records()] == ["m", "m"]


def test_interrupted_last_line_is_set_aside_and_its_run_redone(
    tmp_path: Path, caplog: pytest.LogCaptureFixture
) -> None:
    path = tmp_path / "results.jsonl"
    write(path, [record(0), record(1)])
    partial = record(2).to_line()[:57]
    with path.open("ab") as f:
        f.write(partial)  # a write cut short: no newline
    with caplog.at_level(logging.INFO, logger="vfopt.bench.store"):
        scan = ResultStore(path).prepare()
    assert scan.finished == {record(0).key, record(1).key}
    assert len(scan.corrupt) == 1 and scan.corrupt[0].line == 3
    assert "incomplete last line" in scan.corrupt[0].reason
    assert f"{path}: line 3: incomplete last line (an interrupted write)" in caplog.text
    assert path.read_bytes() == record(0).to_line() + record(1).to_line()
    assert (tmp_path / "results.jsonl.corrupt").read_bytes() == partial + b"\n"
    write(path, [record(2)])  # the resumed run appends cleanly after the repair
    assert [r.key.run for r in ResultStore(path).records()] == [0, 1, 2]


def test_corrupt_lines_in_the_middle_are_detected_with_their_line_numbers(tmp_path: Path) -> None:
    path = tmp_path / "results.jsonl"
    good = [record(0), record(1)]
    path.write_bytes(
        good[0].to_line() + b'{"schema": "vfopt.bench.run/1", "problem_fi\n' + b"\n"
        + b'["not", "a", "record"]\n' + good[1].to_line()
    )
    store = ResultStore(path)
    scan, _ = store.scan()
    assert [(c.line, c.reason.split(" (")[0]) for c in scan.corrupt] == [
        (2, "not a complete run record"), (3, "empty line"), (4, "not a complete run record"),
    ]
    assert "expected a JSON object, found list" in scan.corrupt[2].reason
    assert [r.key.run for r in store.records()] == [0, 1]  # reading skips them too
    store.prepare()
    assert path.read_bytes() == good[0].to_line() + good[1].to_line()
    assert store.scan()[0].corrupt == ()


def test_missing_file_is_an_empty_store(tmp_path: Path) -> None:
    store = ResultStore(tmp_path / "none" / "results.jsonl")
    assert store.prepare().finished == frozenset() and list(store.records()) == []


def test_report_separates_runs_whose_parameters_changed_under_one_label(tmp_path: Path) -> None:
    """A solver's default changed between invocations: both variants are shown, never mixed."""
    from dataclasses import replace

    from vfopt.bench.report import write_report

    old = record(0)
    new = replace(old, key=replace(old.key, params_json=canonical_json({"step_cm": 0.2})), params={"step_cm": 0.2},
                  time_s=0.5)
    write(tmp_path / "results.jsonl", [old, new])
    report = write_report(tmp_path, plots=False)
    summary = report.summary_markdown.read_text(encoding="utf-8")
    assert "| `astar [step_cm=0.1]` | 1 |" in summary and "| `astar [step_cm=0.2]` | 1 |" in summary
    log = report.logs[0].read_text(encoding="utf-8")
    assert "\nastar [step_cm=0.1]\n" in log and "\nastar [step_cm=0.2]\n" in log


def test_host_is_recorded_and_outcomes_leave_out_what_the_harness_measures() -> None:
    r = record(1)
    there = RunRecord.from_json(json.loads(r.to_line()) | {"host": "node17", "pid": 99, "time_s": 5.0})
    assert there.host == "node17" and r.host is None
    assert there.outcome() == r.outcome() and there != r
    assert "host" not in r.outcome() and "time_s" not in r.outcome() and r.outcome()["cost"] == 1.5
    old = json.loads(r.to_line())
    del old["host"]  # written before hosts were recorded
    assert RunRecord.from_json(old) == r
    with pytest.raises(ValueError, match="expected host to be a string or null, found 3"):
        RunRecord.from_json(old | {"host": 3})
    assert RunRecord.from_json(json.loads(r.to_line()) | {"status": "timeout"}).outcome() != r.outcome()
    from dataclasses import replace

    early, late = replace(r, solutions=((0.1, 1.5, 2.0),)), replace(r, solutions=((0.3, 1.5, 2.0),))
    assert early.outcome() == late.outcome()  # when a plan was published is measured, what it cost is not
    assert early.outcome() != replace(r, solutions=((0.1, 1.4, 2.0),)).outcome()


def test_solutions_over_time_round_trip_and_old_records_have_none() -> None:
    from dataclasses import replace

    anytime = replace(record(1), suboptimality_bound=1.0, solutions=((0.001, 1.2, 3.0), (0.004, 1.05, None)))
    data = json.loads(anytime.to_line())
    assert data["solutions"] == [{"time_s": 0.001, "cost": 1.2, "bound": 3.0},
                                 {"time_s": 0.004, "cost": 1.05, "bound": None}]
    assert RunRecord.from_json(data) == anytime
    old = json.loads(record(0).to_line())
    del old["solutions"], old["suboptimality_bound"]  # a line written before these existed
    back = RunRecord.from_json(old)
    assert back.solutions == () and back.suboptimality_bound is None
    with pytest.raises(ValueError, match="expected a solution's time_s and cost to be numbers"):
        RunRecord.from_json(data | {"solutions": [{"time_s": 0.1}]})


def test_the_report_plots_cost_and_bound_against_time(tmp_path: Path) -> None:
    pytest.importorskip("matplotlib")
    from dataclasses import replace

    from vfopt.bench.plots import plot_anytime
    from vfopt.bench.summary import Summarizer

    summarizer = Summarizer()
    for run in range(3):
        summarizer.add(replace(record(run), solutions=((0.001 * (run + 1), 1.3, 3.0), (0.01, 1.1, 1.0))))
    summarizer.add(record(5, RunStatus.TIMEOUT))  # no plan: not drawn
    assert len(summarizer.traces("astar")) == 3
    path = plot_anytime(summarizer, tmp_path / "anytime.png")
    assert path.stat().st_size > 1000
