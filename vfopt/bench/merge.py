"""Merging benchmark directories (shards, or runs on several machines) into one.

``vfopt report DIR1 DIR2 ... --out MERGED`` streams the records of every directory in
the order given (each file's first line of a key, as :meth:`ResultStore.records` reads
it) into ``MERGED/results.jsonl``, and merges their ``bench.json``. A key found in two
directories is kept once if the two records agree (:meth:`RunRecord.outcome`: equal but
for times, memory, pid and host) and refused otherwise, with a
:class:`~vfopt.errors.ConfigError` naming both files, the run and the fields that differ:
a merge never picks one of two different results for a run silently.

Memory: one key and a 16-byte digest of its outcome per run (not the records).
"""

from __future__ import annotations

import hashlib
import logging
import os
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from vfopt.bench.records import RunKey, RunRecord, canonical_json
from vfopt.bench.runner import META_SCHEMA, dump_meta, read_meta
from vfopt.bench.store import CorruptLine, ResultStore, append_line
from vfopt.errors import ConfigError

logger = logging.getLogger(__name__)


@dataclass(frozen=True, slots=True)
class MergeOutcome:
    """What a merge did."""

    records: int  # in the merged file
    duplicates: int  # records found in more than one directory (agreeing), kept once
    corrupt: tuple[tuple[Path, CorruptLine], ...]  # lines of the inputs that are not records (skipped)
    results_path: Path


def _digest(record: RunRecord) -> bytes:
    return hashlib.blake2b(canonical_json(record.outcome()).encode(), digest_size=16).digest()


def describe_key(key: RunKey) -> str:
    """A run for messages: ``problems/x.toml case 3, astar {...}, run 0 (seed 123)``."""
    return f"{key.problem_file} case {key.case}, {key.solver_name} {key.params_json}, run {key.run} (seed {key.seed})"


def merge_directories(inputs: Sequence[str | os.PathLike[str]], out_dir: str | os.PathLike[str]) -> MergeOutcome:
    """Merge the results of ``inputs`` into ``out_dir`` (results.jsonl and bench.json).

    ``out_dir`` may be one of the inputs; otherwise it must not hold a results file yet.
    Raises :class:`ConfigError` for an input without results, an output that would be
    overwritten, or two records of one key that disagree (nothing is written then).
    """
    sources = [Path(d) for d in inputs]
    out = Path(out_dir)
    if not sources:
        raise ConfigError("expected at least one benchmark directory to merge, found none", source="vfopt report")
    stores = [ResultStore.in_directory(d) for d in sources]
    for store in stores:
        if not store.path.exists():
            raise ConfigError(f"expected a benchmark directory with {store.path.name}, found none",
                              source=str(store.path.parent))
    target = ResultStore.in_directory(out)
    same = [s for s in stores if s.path.resolve() == target.path.resolve()] if target.path.exists() else []
    if target.path.exists() and not same:
        raise ConfigError(f"expected a new directory (or one of the inputs) for the merge, found {target.path.name} "
                          "already there", source=str(out))
    corrupt = tuple((store.path, bad) for store in stores for bad in store.scan()[0].corrupt)
    created = not out.exists()
    out.mkdir(parents=True, exist_ok=True)
    tmp = target.path.with_name(target.path.name + ".merging")
    seen: dict[RunKey, tuple[int, bytes]] = {}
    duplicates = 0
    fd = os.open(tmp, os.O_WRONLY | os.O_CREAT | os.O_TRUNC, 0o644)
    try:
        for index, store in enumerate(stores):
            for record in store.records():
                digest = _digest(record)
                earlier = seen.get(record.key)
                if earlier is None:
                    seen[record.key] = (index, digest)
                    append_line(fd, record.to_line())
                elif earlier[1] != digest:
                    raise _conflict(stores[earlier[0]], store, record)
                else:
                    duplicates += 1
    except BaseException:
        os.close(fd)
        tmp.unlink(missing_ok=True)
        if created:
            out.rmdir()
        raise
    os.close(fd)
    os.replace(tmp, target.path)
    _write_meta(out, sources, [read_meta(d) for d in sources])
    return MergeOutcome(len(seen), duplicates, corrupt, target.path)


def _conflict(first: ResultStore, second: ResultStore, record: RunRecord) -> ConfigError:
    theirs = next(r for r in first.records() if r.key == record.key).outcome()
    mine = record.outcome()
    fields = [k for k in mine if mine[k] != theirs.get(k)]
    shown = "; ".join(f"{k} {theirs.get(k)!r} there, {mine[k]!r} here" for k in fields[:3])
    more = f" (and {len(fields) - 3} more)" if len(fields) > 3 else ""
    return ConfigError(f"run {describe_key(record.key)} disagrees with {first.path}: {shown}{more}; expected "
                       "duplicates to agree but for times, memory, pid and host", source=str(second.path))


def _write_meta(out: Path, sources: Sequence[Path], metas: Sequence[dict[str, Any]]) -> None:
    """bench.json of the merge: the union of solvers and problem files, the hosts, every invocation."""
    solvers: list[dict[str, Any]] = []
    labels: set[str] = set()
    files: list[str] = []
    for meta in metas:
        for s in meta.get("solvers", []):
            if isinstance(s, dict) and s.get("label") not in labels:
                labels.add(s.get("label", ""))
                solvers.append(s)
        files += [f for f in meta.get("problem_files", []) if f not in files]

    def common(name: str) -> Any:
        values = {canonical_json(m.get(name)) for m in metas if name in m}
        return metas[0].get(name) if len(values) == 1 else None

    def joined(name: str, sep: str) -> str:
        return sep.join(dict.fromkeys(str(m[name]) for m in metas if m.get(name)))

    merged: dict[str, Any] = {
        "schema": META_SCHEMA,
        "solvers": solvers,
        "problem_files": files,
        "runs": max((m.get("runs", 0) or 0 for m in metas), default=0),
        "seed": common("seed"),
        "time_limit_s": common("time_limit_s"),
        "host": joined("host", ","),
        "cpu": joined("cpu", " | "),
        "started_utc": min((m["started_utc"] for m in metas if m.get("started_utc")), default=None),
        "merged_from": [str(d) for d in sources],
        "invocations": [dict(i, directory=str(d)) for d, m in zip(sources, metas) for i in m.get("invocations", [])],
    }
    for name in ("seed", "time_limit_s"):
        if merged[name] is None and any(name in m for m in metas):
            logger.warning("the merged directories differ in %s: %s", name,
                           ", ".join(f"{d} {m.get(name)}" for d, m in zip(sources, metas)))
    dump_meta(out, merged)
