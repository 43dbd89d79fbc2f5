"""Parts of a benchmark: ``--shard K/N`` of its runs, ``--cases A-B`` of each problem file.

For schedulers without Dask (a SLURM array, a few machines by hand): each shard is run
as its own ``vfopt bench ... --shard K/N --out DIR_K``, anywhere, and
``vfopt report DIR_1 ... DIR_N --out MERGED`` merges them (:mod:`vfopt.bench.merge`).

The runs are put in the order of the BLAKE2b hash of their keys (problem file, case,
solver and parameters, run index, seed) and dealt out in turn: the i-th run in that order
goes to shard ``1 + i mod N``. So the N shards split the run list exactly (each run in
one shard), the same on every machine; their sizes differ by at most one run; and each
shard gets a mix of every problem file and solver (dealing out the runs in the order they
are listed could give one shard every run of one solver). The split depends on the whole
run list: run every shard with the same problems, solvers, runs and seed, and give a new
solver added later its own shards (and directories).
"""

from __future__ import annotations

import hashlib
import re
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import TypeVar

from vfopt.bench.config import ProblemCase
from vfopt.bench.records import RunKey
from vfopt.errors import ConfigError

T = TypeVar("T")
_SHARD = re.compile(r"\s*(\d+)\s*/\s*(\d+)\s*")
_CASES = re.compile(r"\s*(\d+)\s*(?:-\s*(\d+)\s*)?")


@dataclass(frozen=True, slots=True)
class Shard:
    """Shard ``index`` (1-based) of ``count``; ``Shard(1, 1)`` is the whole benchmark."""

    index: int = 1
    count: int = 1

    def __post_init__(self) -> None:
        if not 1 <= self.index <= self.count:
            raise ConfigError(f"expected K/N with integers 1 <= K <= N, found '{self.index}/{self.count}'",
                              source="--shard")

    @classmethod
    def parse(cls, text: str) -> Shard:
        """``"2/8"`` -> ``Shard(2, 8)``; ConfigError for anything else."""
        match = _SHARD.fullmatch(text)
        if match is None or not 1 <= int(match[1]) <= int(match[2]):
            raise ConfigError(f"expected K/N with integers 1 <= K <= N, found {text!r}", source="--shard")
        return cls(int(match[1]), int(match[2]))

    @property
    def whole(self) -> bool:
        return self.count == 1

    def select(self, items: Sequence[T], key: Callable[[T], RunKey]) -> list[T]:
        """This shard's part of ``items`` (runs, identified by ``key``), in their order."""
        if self.count == 1:
            return list(items)
        order = sorted(range(len(items)), key=lambda i: (_hash(key(items[i])), i))
        mine = set(order[self.index - 1 :: self.count])
        return [item for i, item in enumerate(items) if i in mine]

    def __str__(self) -> str:
        return f"{self.index}/{self.count}"


def _hash(key: RunKey) -> bytes:
    text = "\x1f".join(map(str, (key.problem_file, key.case, key.solver_id, key.run, key.seed)))
    return hashlib.blake2b(text.encode(), digest_size=8).digest()


@dataclass(frozen=True, slots=True)
class CaseRange:
    """Cases ``first`` to ``last`` (1-based, both included) of every problem file."""

    first: int
    last: int

    def __post_init__(self) -> None:
        if not 1 <= self.first <= self.last:
            raise ConfigError(f"expected A-B with integers 1 <= A <= B, found '{self.first}-{self.last}'",
                              source="--cases")

    @classmethod
    def parse(cls, text: str) -> CaseRange:
        """``"11-20"`` -> ``CaseRange(11, 20)``, ``"7"`` -> ``CaseRange(7, 7)``; ConfigError otherwise."""
        match = _CASES.fullmatch(text)
        first = int(match[1]) if match else 0
        last = int(match[2]) if match and match[2] is not None else first
        if match is None or not 1 <= first <= last:
            raise ConfigError(f"expected A-B with integers 1 <= A <= B, found {text!r}", source="--cases")
        return cls(first, last)

    def select(self, cases: Sequence[ProblemCase]) -> list[ProblemCase]:
        """The cases in the range; ConfigError naming a file that has fewer than ``last`` cases."""
        counts: dict[str, int] = {}
        for case in cases:
            counts[case.problem_file] = max(counts.get(case.problem_file, 0), case.case)
        for file, count in counts.items():
            if count < self.last:
                raise ConfigError(f"--cases {self}: expected a range within 1-{count}, the cases of the file",
                                  source=file)
        return [c for c in cases if self.first <= c.case <= self.last]

    def __str__(self) -> str:
        return f"{self.first}-{self.last}"
