"""vfopt bench on Dask (loopback only), shards and merges, the executor options' bad input."""

from __future__ import annotations

import argparse
import importlib.util
import json
import os
import platform
import re
import signal
import socket
import subprocess
import sys
import time
from collections import Counter
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import pytest

from vfopt.bench.config import load_cases, parse_solvers
from vfopt.bench.executors import ExecutorSpec
from vfopt.bench.partition import CaseRange, Shard
from vfopt.bench.runner import BenchConfig, enumerate_tasks
from vfopt.bench.store import ResultStore
from vfopt.cli import main
from vfopt.commands.common import add_deprecated_alias, add_executor_arguments, executor_spec
from vfopt.errors import ConfigError

ROOT = Path(__file__).resolve().parents[2]
VFOPT = [sys.executable, "-m", "vfopt"]
SOLVERS = "astar,wastar-smooth"


def write_set(directory: Path, count: int, seed: int = 7) -> Path:
    path = directory / f"random{count}.toml"
    path.write_text(f'name = "random{count}"\n[set]\ncount = {count}\nseed = {seed}\norientation = "different"\n',
                    encoding="utf-8")
    return path


def outcomes(directory: Path) -> dict[tuple[object, ...], dict[str, Any]]:
    """Every record but what the harness measures (times, memory, pid, host), by key."""
    return {
        (r.key.problem_file, r.key.case, r.key.solver_id, r.key.run, r.key.seed): r.outcome()
        for r in ResultStore.in_directory(directory).records()
    }


def bench(*args: str, timeout: float = 180) -> subprocess.CompletedProcess[str]:
    return subprocess.run([*VFOPT, "bench", *args], capture_output=True, text=True, cwd=ROOT, timeout=timeout)


def listening(pid: int) -> list[tuple[int, str, int]]:
    """(pid, address, port) of every listening socket of a process and its descendants."""
    psutil = pytest.importorskip("psutil")
    root = psutil.Process(pid)
    out = []
    for process in [root, *root.children(recursive=True)]:
        try:
            connections = process.net_connections(kind="inet")
        except psutil.NoSuchProcess:
            continue
        out += [(process.pid, c.laddr.ip, c.laddr.port) for c in connections if c.status == psutil.CONN_LISTEN]
    return out


@pytest.fixture(scope="module")
def cluster() -> Iterator[Any]:
    """A 2-worker LocalCluster on 127.0.0.1 (no dashboard), closed whatever the tests do."""
    distributed = pytest.importorskip("distributed")
    local = distributed.LocalCluster(n_workers=2, threads_per_worker=1, processes=True, host="127.0.0.1",
                                     dashboard_address=None, silence_logs=40)
    try:
        yield local
    finally:
        local.close(timeout=30)


# -- Dask -----------------------------------------------------------------------------------


@pytest.mark.slow
def test_a_dask_local_cluster_gives_the_records_of_the_local_pool(tmp_path: Path) -> None:
    pytest.importorskip("distributed")
    problems = str(write_set(tmp_path, 10))
    common = [problems, "--solvers", SOLVERS, "--jobs", "2", "--no-plots"]
    dask = bench(*common, "--executor", "dask", "--out", str(tmp_path / "dask"))
    assert dask.returncode == 0, dask.stderr
    first = dask.stdout.splitlines()[0]
    assert first.startswith("running on Dask LocalCluster of 2 workers (tcp://127.0.0.1:")
    if importlib.util.find_spec("bokeh") is not None:  # Dask serves a dashboard
        assert "; dashboard http://127.0.0.1:" in first
    assert "20 runs in" in dask.stdout
    local = bench(*common, "--executor", "local", "--out", str(tmp_path / "local"))
    assert local.returncode == 0, local.stderr
    assert not local.stdout.startswith("running on")
    records = outcomes(tmp_path / "dask")
    assert len(records) == 20 and records == outcomes(tmp_path / "local")
    lines = (tmp_path / "dask" / "results.jsonl").read_text(encoding="utf-8").splitlines()
    assert len(lines) == 20  # each run once
    hosts = {json.loads(line)["host"] for line in lines}
    pids = {json.loads(line)["pid"] for line in lines}
    assert hosts == {platform.node()} and len(pids) <= 2 and all(isinstance(p, int) for p in pids)
    meta = json.loads((tmp_path / "dask" / "bench.json").read_text())
    assert meta["invocations"][-1]["executor"].startswith("Dask LocalCluster of 2 workers")


def _worker_settings() -> tuple[object, ...]:
    import dask

    from vfopt.bench.executors import LOCAL_CLUSTER_CONFIG

    return (*(dask.config.get(key) for key in LOCAL_CLUSTER_CONFIG if "pre-spawn" not in key),
            os.environ.get("MALLOC_TRIM_THRESHOLD_"))


@pytest.mark.slow
def test_the_local_clusters_workers_run_with_the_settings_of_docs_dask_workers_yaml(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    pytest.importorskip("distributed")
    yaml = pytest.importorskip("yaml")
    from vfopt.bench.executors import LOCAL_CLUSTER_CONFIG, ExecutorKind, open_workers

    def flat(tree: dict[str, Any], prefix: str = "") -> dict[str, object]:
        out: dict[str, object] = {}
        for key, value in tree.items():
            out.update(flat(value, f"{prefix}{key}.") if isinstance(value, dict) else {f"{prefix}{key}": value})
        return out

    assert flat(yaml.safe_load((ROOT / "docs" / "dask-workers.yaml").read_text(encoding="utf-8"))) == \
        dict(LOCAL_CLUSTER_CONFIG)
    monkeypatch.delenv("MALLOC_TRIM_THRESHOLD_", raising=False)  # as a shell without it starts vfopt
    with open_workers(ExecutorSpec(ExecutorKind.DASK, 1, dashboard=None)) as workers:
        settings = workers.executor.submit(_worker_settings).result(timeout=60)
    assert settings == (False, "1s", "5s", "1s", None)  # profiler off, slow timers, glibc's own trim threshold


def test_the_local_cluster_listens_on_loopback_only(cluster: Any) -> None:
    sockets = listening(os.getpid())
    assert len({pid for pid, _, _ in sockets}) >= 3  # the scheduler (here) and two worker processes
    assert {address for _, address, _ in sockets} == {"127.0.0.1"}, sockets


@pytest.mark.slow
def test_a_worker_killed_mid_run_costs_nothing_and_repeats_nothing(cluster: Any, tmp_path: Path) -> None:
    distributed = pytest.importorskip("distributed")
    problems = str(write_set(tmp_path, 30, seed=11))
    solvers = "astar,astar-smooth,wastar-smooth"
    total = 30 * 3 * 2  # a second or two on an idle machine: long enough to kill a worker in the middle
    out = tmp_path / "killed"
    process = subprocess.Popen(
        [*VFOPT, "bench", problems, "--solvers", solvers, "--runs", "2", "--executor", "dask", "--scheduler",
         cluster.scheduler_address, "--out", str(out), "--quiet", "--no-plots"],
        cwd=ROOT, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
    )
    killed: list[int] = []
    try:
        with distributed.Client(cluster.scheduler_address, timeout="10s", set_as_default=False) as client:
            pids = client.run(os.getpid)
            results = out / "results.jsonl"
            deadline = time.monotonic() + 90
            while not killed and process.poll() is None and time.monotonic() < deadline:
                written = results.read_bytes().count(b"\n") if results.exists() else 0
                busy = [address for address, keys in client.processing().items() if keys and address in pids]
                if written >= 2 and busy:
                    os.kill(pids[busy[0]], signal.SIGKILL)  # the worker dies with a chunk in hand
                    killed.append(pids[busy[0]])
                time.sleep(0.02)
        _, stderr = process.communicate(timeout=240)
    finally:
        if process.poll() is None:
            process.kill()
            process.communicate()
    assert killed, "the benchmark finished before a worker could be killed"
    assert process.returncode == 0, stderr
    lines = (out / "results.jsonl").read_text(encoding="utf-8").splitlines()
    keys = [(r["problem_file"], r["case"], r["solver"], r["run"], r["seed"]) for r in map(json.loads, lines)]
    assert len(keys) == total and len(set(keys)) == total  # every run, each once
    clean = tmp_path / "clean"
    assert main(["bench", problems, "--solvers", solvers, "--runs", "2", "--jobs", "0", "--out", str(clean),
                 "--quiet", "--no-plots"]) == 0
    assert outcomes(out) == outcomes(clean)


@pytest.mark.slow
def test_an_unreachable_scheduler_fails_in_one_line_within_10_s(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    pytest.importorskip("distributed")
    with socket.socket() as s:  # a port nothing listens on
        s.bind(("127.0.0.1", 0))
        port = s.getsockname()[1]
    started = time.monotonic()  # in this process: what is timed is vfopt's, not an interpreter's start
    code = main(["bench", str(ROOT / "problems" / "fig4.toml"), "--solvers", "astar", "--executor", "dask",
                 "--scheduler", f"tcp://127.0.0.1:{port}", "--out", str(tmp_path / "out")])
    elapsed = time.monotonic() - started
    err = capsys.readouterr().err
    assert code == 2 and elapsed < 10, (elapsed, err)
    lines = err.strip().splitlines()
    assert len(lines) == 1, err
    assert lines[0].startswith(f"vfopt: error: --scheduler: expected a Dask scheduler at 'tcp://127.0.0.1:{port}' "
                               "within 5 s, found none (OSError: ")
    assert not (tmp_path / "out").exists()


# -- sharding and merging ---------------------------------------------------------------------


def test_shards_merged_equal_one_unsharded_run(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    problems = str(write_set(tmp_path, 10))
    common = ["bench", problems, "--solvers", SOLVERS, "--jobs", "0", "--quiet", "--no-plots"]
    shards = [tmp_path / f"shard{k}" for k in (1, 2, 3)]
    for k, directory in enumerate(shards, start=1):
        assert main([*common, "--shard", f"{k}/3", "--out", str(directory)]) == 0
    assert main([*common, "--out", str(tmp_path / "whole")]) == 0
    parts = [outcomes(d) for d in shards]
    assert sorted(len(p) for p in parts) == [6, 7, 7]  # 20 runs dealt out: sizes differ by at most one
    assert not set(parts[0]) & set(parts[1]) and not set(parts[1]) & set(parts[2]) and not set(parts[0]) & set(parts[2])
    capsys.readouterr()
    merged = tmp_path / "merged"
    assert main(["report", *map(str, shards), "--out", str(merged), "--no-plots"]) == 0
    assert f"merged 3 directories into {merged / 'results.jsonl'}: 20 runs" in capsys.readouterr().out
    assert outcomes(merged) == outcomes(tmp_path / "whole")
    assert len(list((merged / "ompl").glob("*.log"))) == 10
    summary = (merged / "summary.md").read_text(encoding="utf-8")
    assert "| `astar` | 10 | 10/10 (100 %) |" in summary and "| `wastar-smooth` | 10 | 10/10 (100 %) |" in summary
    meta = json.loads((merged / "bench.json").read_text())
    assert meta["merged_from"] == [str(d) for d in shards] and len(meta["invocations"]) == 3
    # a shard merged again with the whole: duplicates that agree are kept once
    assert main(["report", str(shards[0]), str(tmp_path / "whole"), "--out", str(tmp_path / "again"),
                 "--no-plots"]) == 0
    assert f"20 runs ({len(parts[0])} found twice, agreeing, kept once)" in capsys.readouterr().out
    assert outcomes(tmp_path / "again") == outcomes(tmp_path / "whole")


def test_a_merge_with_a_conflicting_duplicate_fails_in_one_line(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    problems = str(ROOT / "problems" / "fig4.toml")
    for name in ("a", "b"):
        assert main(["bench", problems, "--solvers", "astar", "--jobs", "0", "--quiet", "--no-plots",
                     "--out", str(tmp_path / name)]) == 0
    results = tmp_path / "b" / "results.jsonl"
    record = json.loads(results.read_text(encoding="utf-8"))
    record |= {"time_s": 99.0, "host": "elsewhere", "pid": 1}  # measured: may differ
    results.write_text(json.dumps(record) + "\n", encoding="utf-8")
    assert main(["report", str(tmp_path / "a"), str(tmp_path / "b"), "--out", str(tmp_path / "ok"),
                 "--no-plots"]) == 0
    record |= {"status": "timeout", "success": False}
    results.write_text(json.dumps(record) + "\n", encoding="utf-8")
    capsys.readouterr()
    code = main(["report", str(tmp_path / "a"), str(tmp_path / "b"), "--out", str(tmp_path / "bad"), "--no-plots"])
    err = capsys.readouterr().err
    assert code == 2 and len(err.strip().splitlines()) == 1, err
    assert err.startswith(f"vfopt: error: {results}: run {problems} case 1, astar ")
    assert f"disagrees with {tmp_path / 'a' / 'results.jsonl'}: status 'exact' there, 'timeout' here; success " \
           "True there, False here; expected duplicates to agree but for times, memory, pid and host" in err
    assert not (tmp_path / "bad").exists()
    assert main(["report", str(tmp_path / "a"), str(tmp_path / "b")]) == 2
    assert "expected --out MERGED to merge 2 directories, found none" in capsys.readouterr().err
    assert main(["report", str(tmp_path / "a"), "--out", str(tmp_path / "ok")]) == 2
    assert "expected a new directory (or one of the inputs) for the merge, found results.jsonl already there" in \
        capsys.readouterr().err


# -- bad input ----------------------------------------------------------------------------------


@pytest.mark.parametrize(
    ("args", "message"),
    [
        (["--shard", "4/3"], "--shard: expected K/N with integers 1 <= K <= N, found '4/3'"),
        (["--shard", "x"], "--shard: expected K/N with integers 1 <= K <= N, found 'x'"),
        (["--shard", "0/2"], "--shard: expected K/N with integers 1 <= K <= N, found '0/2'"),
        (["--cases", "5-2"], "--cases: expected A-B with integers 1 <= A <= B, found '5-2'"),
        (["--cases", "2-x"], "--cases: expected A-B with integers 1 <= A <= B, found '2-x'"),
        (["--cases", "3-7"], "table2_task1.toml: --cases 3-7: expected a range within 1-5, the cases of the file"),
        (["--scheduler", "tcp://127.0.0.1:8786"],
         "--scheduler: expected --executor dask with a scheduler address, found --executor local"),
        (["--executor", "dask", "--jobs", "0"], "--jobs: expected at least 1 job for a Dask LocalCluster, found 0"),
    ],
)
def test_bad_executor_shard_and_case_options_are_one_line_exit_2(
    args: list[str], message: str, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    out = tmp_path / "out"
    code = main(["bench", str(ROOT / "problems" / "table2_task1.toml"), "--solvers", "astar", "--out", str(out),
                 *args])
    err = capsys.readouterr().err
    assert code == 2 and len(err.strip().splitlines()) == 1, err
    assert err.startswith("vfopt: error: ") and message in err
    assert not out.exists()


def test_cases_select_a_range_of_each_file() -> None:
    cases, _ = load_cases([ROOT / "problems" / "table2_task1.toml", ROOT / "problems" / "table2_task2.toml"])
    chosen = CaseRange.parse("2-4").select(cases)
    assert [(Path(c.problem_file).name, c.case) for c in chosen] == [
        *(("table2_task1.toml", i) for i in (2, 3, 4)), *(("table2_task2.toml", i) for i in (2, 3, 4)),
    ]
    assert CaseRange.parse("5") == CaseRange(5, 5) and str(CaseRange.parse(" 2 - 4 ")) == "2-4"


@pytest.mark.parametrize("count", [1, 2, 3, 7])
def test_shards_split_every_run_list_exactly_and_evenly(count: int) -> None:
    cases, _ = load_cases([ROOT / "problems" / "table2_task1.toml", ROOT / "problems" / "table2_task2.toml"])
    solvers = parse_solvers(SOLVERS)
    whole = [t.key for t in enumerate_tasks(cases, solvers, BenchConfig(runs=2))]
    parts = [[t.key for t in enumerate_tasks(cases, solvers, BenchConfig(runs=2, shard=Shard(k, count)))]
             for k in range(1, count + 1)]
    assert Counter(k for part in parts for k in part) == Counter(whole)  # each run in exactly one shard
    assert max(map(len, parts)) - min(map(len, parts)) <= 1
    for part in parts:
        assert part == [k for k in whole if k in set(part)]  # in the benchmark's order
    if count == 2:  # dealt out by hash, not by position: both solvers and both files in each shard
        assert all({k.solver_name for k in part} == {"astar", "wastar-smooth"} for part in parts)
        assert all(len({k.problem_file for k in part}) == 2 for part in parts)


def test_the_executor_options_and_their_deprecated_spellings(capsys: pytest.CaptureFixture[str]) -> None:
    parser = argparse.ArgumentParser(prog="table2.py")
    add_executor_arguments(parser)
    add_deprecated_alias(parser, "--workers", "--jobs", "jobs", kind=int)
    parser.add_argument("--no-plots", action="store_true")
    add_deprecated_alias(parser, "--no-plot", "--no-plots", "no_plots", flag=True)
    args = parser.parse_args(["--workers", "3", "--no-plot"])
    assert (args.jobs, args.no_plots, args.executor, args.scheduler) == (3, True, "local", None)
    assert capsys.readouterr().err.splitlines() == [
        "table2.py: warning: --workers is deprecated; use --jobs",
        "table2.py: warning: --no-plot is deprecated; use --no-plots",
    ]
    args = parser.parse_args(["--jobs", "2", "--executor", "dask", "--scheduler", "tcp://10.0.0.5:8786"])
    spec = executor_spec(args)
    assert (spec.kind.value, spec.jobs, spec.scheduler) == ("dask", 2, "tcp://10.0.0.5:8786")
    assert "--workers" not in parser.format_help() and "--jobs" in parser.format_help()
    with pytest.raises(ConfigError, match=re.escape("--executor: expected local|dask, found 'slurm'")):
        ExecutorSpec.parse("slurm", 2)
