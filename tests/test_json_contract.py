"""One published contract: every JSON document the CLI and the experiments write is valid against the
schema it names (vfopt/schemas, draft 2020-12), and ``--json`` is pure JSON on stdout at every verbosity.

The commands with ``--json`` are found in the argparse tree (tests/surface.py); the variants below add
the outcomes a command can have (no plan, a refined plan, an emulated backend's counters).
"""

from __future__ import annotations

import argparse
import json
import subprocess
import sys
from pathlib import Path
from typing import Any

import pytest

jsonschema = pytest.importorskip("jsonschema")

from surface import FIG4, FIG5, ROOT, base_argv, entries, invoke, load_experiment  # noqa: E402

from vfopt import schemas  # noqa: E402

INFEASIBLE_GOAL = str(ROOT / "problems" / "infeasible" / "goal_joint_limit.toml")
JSON_ENTRIES = [e for e in entries() if any(a.option_strings == ["--json"] and isinstance(a, argparse._StoreTrueAction)
                                             for a in e.actions())]
"""The commands whose --json prints a document on stdout (an experiment writes one with --json-out FILE)."""
FAST = {"run": ["--controller", "feedforward", "--faults", "none"]}
"""Options that only make a command's base invocation quicker (the JSON is the same format)."""
VARIANTS = {
    "plan": [[], ["--solver", "ompl-rrt"], ["--solver", "sequence-nlp"], ["--refine"], ["--refine", "GOAL"],
             ["GOAL"]],
    "run": [[], ["--controller", "ibvs", "GOAL"], ["--controller", "hybrid", "--backend", "emulated"],
            ["--refine"], ["GOAL"]],
    "refine": [[]],
    "solvers": [[]],
}


def assert_valid(document: Any) -> None:
    problems = schemas.validate(document)
    assert not problems, "\n".join(problems[:10])


def _cli(argv: list[str], verbosity: str = "-vv") -> subprocess.CompletedProcess[str]:
    return subprocess.run([sys.executable, "-m", "vfopt", verbosity, *argv], capture_output=True, text=True,
                          timeout=300, cwd=ROOT)


# ---------------------------------------------------------------------------------------
# The schemas themselves
# ---------------------------------------------------------------------------------------


@pytest.mark.parametrize("info", schemas.SCHEMAS, ids=[s.name for s in schemas.SCHEMAS])
def test_each_schema_is_valid_draft_2020_12_and_printed_by_vfopt_schema(info: schemas.SchemaInfo) -> None:
    schema = schemas.load(info.name)
    jsonschema.Draft202012Validator.check_schema(schema)
    assert schema["$schema"] == "https://json-schema.org/draft/2020-12/schema" and schema["title"] == info.id
    assert schema["properties"]["schema"] == {"const": info.id}
    done = _cli(["schema", info.name], "-v")
    assert done.returncode == 0 and json.loads(done.stdout) == schema
    assert json.loads(_cli(["schema", info.id], "-v").stdout) == schema


def test_vfopt_schema_lists_them_and_refuses_an_unknown_name() -> None:
    done = _cli(["schema"], "-v")
    assert done.returncode == 0 and all(s.id in done.stdout for s in schemas.SCHEMAS)
    done = _cli(["schema", "Plan"], "-v")
    assert done.returncode == 2 and "did you mean 'plan'?" in done.stderr and done.stderr.count("\n") == 1


def test_shared_definitions_are_the_same_in_every_schema() -> None:
    seen: dict[str, tuple[str, Any]] = {}
    for info in schemas.SCHEMAS:
        for name, definition in schemas.load(info.name).get("$defs", {}).items():
            if name in seen:
                assert definition == seen[name][1], f"$defs/{name} differs between {seen[name][0]} and {info.file}"
            else:
                seen[name] = (info.file, definition)


def test_the_enums_are_the_codes() -> None:
    from vfopt.bench.records import RunStatus as BenchStatus
    from vfopt.execution import RunStatus
    from vfopt.model import Action, Mode
    from vfopt.optimize.refine import RefineStatus
    from vfopt.optimize.serialize import NO_PLAN
    from vfopt.planning.base import PlanStatus

    plan, run, trajectory = schemas.load("plan"), schemas.load("run"), schemas.load("trajectory")
    assert plan["$defs"]["status"]["enum"] == [s.value for s in PlanStatus]
    assert plan["$defs"]["action"]["enum"] == ["start", *(a.value for a in Action)]
    assert plan["$defs"]["mode"]["enum"] == [m.value for m in Mode]
    assert run["properties"]["status"]["enum"] == [s.value for s in RunStatus]
    assert trajectory["properties"]["status"]["enum"] == [*(s.value for s in RefineStatus), NO_PLAN]
    assert schemas.load("bench-run")["properties"]["status"]["enum"] == [s.value for s in BenchStatus]


def test_validation_catches_what_is_wrong() -> None:
    doc = json.loads(_cli(["plan", FIG4, "--json"], "-v").stdout)
    assert_valid(doc)
    broken = {**doc, "status": "done", "waypoints": [{**doc["waypoints"][0], "mode": "fly"}]}
    del broken["hand"]
    problems = schemas.validate(broken)
    assert any("'done' is not one of" in p for p in problems) and any("'hand' is a required" in p for p in problems)
    assert any("waypoints/0/mode" in p for p in problems)
    assert schemas.validate({"schema": "vfopt.nothing/9"}) and schemas.validate([1, 2])


# ---------------------------------------------------------------------------------------
# Every --json of the CLI, at every verbosity
# ---------------------------------------------------------------------------------------


def _cases() -> list[tuple[str, list[str]]]:
    cases = []
    for entry in JSON_ENTRIES:
        for variant in VARIANTS.get(entry.name, [[]]):
            cases.append((entry.name, variant))
    return cases


@pytest.mark.parametrize(("name", "variant"), _cases(), ids=[f"{n} {' '.join(v)}".strip() for n, v in _cases()])
def test_every_json_output_is_pure_and_valid(name: str, variant: list[str], tmp_path: Path) -> None:
    entry = next(e for e in JSON_ENTRIES if e.name == name)
    argv = base_argv(entry, tmp_path)
    if "GOAL" in variant:  # the problem with an infeasible goal instead of the sample one
        argv = [INFEASIBLE_GOAL if a == FIG4 else a for a in argv]
        variant = [v for v in variant if v != "GOAL"]
    fast = [] if any(v in variant for v in ("--controller", "--refine")) else FAST.get(name, [])
    for verbosity in ("-vv", "-v"):
        done = _cli([*name.split(), *argv, *variant, *fast, "--json"], verbosity)
        assert done.returncode in (0, 1), done.stderr[-2000:]
        document = json.loads(done.stdout)  # nothing but the document on stdout, whatever is logged
        assert_valid(document)
    if name == "plan" and "--refine" in variant:
        assert document["schema"] == "vfopt.trajectory/1"
        assert document["status"] == ("no_plan" if argv[0] == INFEASIBLE_GOAL else "solved")
    if name == "run" and argv[0] == INFEASIBLE_GOAL:
        assert document["status"] == "not_reached" and "invalid_goal" in document["message"]
        assert document["metrics"] is None and document["samples"] == []
    if "emulated" in variant:
        assert document["stats"]["counters"]["bus_packets_sent"] > 0


def test_the_must_show_command_pipes_into_json_tool() -> None:
    plan = subprocess.run([sys.executable, "-m", "vfopt", "-v", "plan", FIG4, "--solver", "ompl-rrt", "--json"],
                          capture_output=True, text=True, timeout=120, cwd=ROOT)
    tool = subprocess.run([sys.executable, "-m", "json.tool"], input=plan.stdout, capture_output=True, text=True,
                          timeout=60)
    assert plan.returncode == 0 and tool.returncode == 0, (plan.stderr, tool.stderr)
    assert "OMPL Info:" in plan.stderr  # OMPL's messages are kept, on stderr


# ---------------------------------------------------------------------------------------
# Files: vfopt bench and the experiments
# ---------------------------------------------------------------------------------------


def _bench_documents(directory: Path) -> list[Any]:
    lines = (directory / "results.jsonl").read_text().splitlines()
    return [json.loads(line) for line in lines] + [json.loads((directory / "bench.json").read_text())]


def test_bench_records_and_bench_json_are_valid(tmp_path: Path) -> None:
    out = tmp_path / "b"
    done = _cli(["bench", FIG4, INFEASIBLE_GOAL, "--solvers", "astar,sequence-nlp,ompl-rrt", "--jobs", "0",
                 "--no-plots", "--out", str(out)], "-v")
    assert done.returncode == 0, done.stderr
    documents = _bench_documents(out)
    for document in documents:
        assert_valid(document)
    nlp = [d for d in documents if d.get("solver") == "sequence-nlp" and d["success"]]
    assert nlp and all(d["optimizer_calls"] >= 1 for d in nlp)  # the NLP planners' nlp_solves
    assert all(d["optimizer_calls"] is None for d in documents if d.get("solver") == "astar")
    failed = [d for d in documents if d.get("status") == "invalid_goal"]
    assert failed and all(d["cost"] is None and d["switches"] is None for d in failed)
    assert "memory_mb" not in documents[0]


def test_experiment_json_out_is_valid(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    table2 = load_experiment(ROOT / "experiments" / "table2.py")
    few = [j for j in table2.jobs() if j.case == 0 and j.task == "a" and j.method in ("ibvs", "feedforward")]
    monkeypatch.setattr(table2, "jobs", lambda *args, **kwargs: few)
    target = tmp_path / "t" / "table2.json"
    entry = next(e for e in entries() if e.name == "table2.py")
    outcome = invoke(entry, ["--jobs", "0", "--no-plots", "--json-out", str(target)], seconds=300)
    assert outcome.code == 0, outcome.err
    document = json.loads(target.read_text())
    assert_valid(document)
    assert document["experiment"] == "table2" and len(document["runs"]) == 2
    assert {r["job"]["method"] for r in document["runs"]} == {"ibvs", "feedforward"}

    target = tmp_path / "sweep.json"
    entry = next(e for e in entries() if e.name == "controller_sweep.py")
    outcome = invoke(entry, ["--problems", FIG5, "--cases", "1", "--jobs", "0", "--json-out", str(target)],
                     seconds=300)
    assert outcome.code == 0, outcome.err
    document = json.loads(target.read_text())
    assert_valid(document)
    controllers = load_experiment(ROOT / "experiments" / "controller_sweep.py").CONTROLLERS
    assert document["experiment"] == "controller_sweep" and len(document["runs"]) == len(controllers)


def test_compare_planners_writes_a_valid_bench_directory(tmp_path: Path) -> None:
    entry = next(e for e in entries() if e.name == "compare_planners.py")
    out = tmp_path / "cmp"
    outcome = invoke(entry, [str(out), "--solvers", "astar,wastar", "--max-cases", "1", "--runs", "1", "--jobs", "0",
                             "--no-plots"], seconds=600)
    assert outcome.code == 0, outcome.err
    for document in _bench_documents(out):
        assert_valid(document)
