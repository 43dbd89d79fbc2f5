"""The results file: one JSON line per finished run, appended as runs come back.

One process writes it: the benchmark's parent (:mod:`vfopt.bench.runner`), wherever the
runs themselves ran. It appends a whole line with one ``os.write`` on a file opened with
``O_APPEND``, so a run that was not finished leaves no line. What can still go wrong is
a line cut short (a full disk, a power cut, the parent killed in the middle of a write)
or edited by hand: :meth:`ResultStore.prepare`, run before a resumed benchmark starts,
finds every line that is not a complete record, moves it to ``<file>.corrupt`` (so
nothing is lost) and rewrites the file without it; the runs those lines stood for are
then run again. A key that appears twice (files concatenated by hand, two benchmarks
writing to one directory at the same time) counts once: the first line wins.

Reading (:meth:`ResultStore.records`) streams the file line by line: memory does not
grow with the number of runs.
"""

from __future__ import annotations

import json
import logging
import os
from collections.abc import Iterator, Sequence
from dataclasses import dataclass, field
from pathlib import Path

from vfopt.bench.records import RunKey, RunRecord

logger = logging.getLogger(__name__)

RESULTS_FILE = "results.jsonl"


@dataclass(frozen=True, slots=True)
class CorruptLine:
    """A line of the results file that is not a complete record."""

    line: int  # 1-based
    reason: str
    text: str

    def describe(self, path: Path) -> str:
        return f"{path}: line {self.line}: {self.reason}"


def describe_corrupt(path: Path, lines: Sequence[CorruptLine], done: str) -> str:
    """One line for every corrupt line of ``path``: how many, what ``done`` with them, the first few."""
    shown = "; ".join(f"line {bad.line}: {bad.reason}" for bad in lines[:3])
    more = f"; and {len(lines) - 3} more" if len(lines) > 3 else ""
    return f"{path}: {len(lines)} corrupt line{'s' if len(lines) != 1 else ''} {done} ({shown}{more})"


@dataclass(frozen=True, slots=True)
class ScanResult:
    """What :meth:`ResultStore.prepare` found: finished keys and the lines it set aside."""

    finished: frozenset[RunKey]
    records: int
    corrupt: tuple[CorruptLine, ...] = field(default=())
    duplicates: int = 0


class ResultStore:
    """The JSON-lines results file of one benchmark directory."""

    def __init__(self, path: str | os.PathLike[str]) -> None:
        self.path = Path(path)

    @classmethod
    def in_directory(cls, directory: str | os.PathLike[str]) -> ResultStore:
        return cls(Path(directory) / RESULTS_FILE)

    @property
    def corrupt_path(self) -> Path:
        return self.path.with_name(self.path.name + ".corrupt")

    # -- reading ---------------------------------------------------------------------
    def _lines(self) -> Iterator[tuple[int, bytes, bool]]:
        """(line number, bytes without the newline, whether it ended with a newline)."""
        if not self.path.exists():
            return
        with self.path.open("rb") as f:
            for number, raw in enumerate(f, start=1):
                complete = raw.endswith(b"\n")
                yield number, raw.rstrip(b"\n"), complete

    def scan(self) -> tuple[ScanResult, list[int]]:
        """Check every line without changing the file; also the numbers of the good lines."""
        finished: set[RunKey] = set()
        corrupt: list[CorruptLine] = []
        keep: list[int] = []
        duplicates = 0
        for number, raw, complete in self._lines():
            if not raw.strip():
                if not complete:
                    continue
                corrupt.append(CorruptLine(number, "empty line", ""))
                continue
            text = raw.decode("utf-8", errors="replace")
            if not complete:
                corrupt.append(CorruptLine(number, "incomplete last line (an interrupted write)", text))
                continue
            try:
                record = RunRecord.from_json(json.loads(text))
            except (ValueError, TypeError) as exc:  # json.JSONDecodeError is a ValueError
                corrupt.append(CorruptLine(number, f"not a complete run record ({exc})", text))
                continue
            if record.key in finished:
                duplicates += 1
            finished.add(record.key)
            keep.append(number)
        return ScanResult(frozenset(finished), len(keep), tuple(corrupt), duplicates), keep

    def prepare(self) -> ScanResult:
        """Before new runs: set corrupt lines aside (to ``<file>.corrupt``) and return what is finished.

        The caller says so (``ScanResult.corrupt``; :func:`describe_corrupt`): the CLI once, on
        stderr. Here each line is only logged at INFO, so it is not reported twice.
        """
        scan, keep = self.scan()
        if scan.corrupt:
            for bad in scan.corrupt:
                logger.info("%s; set aside in %s, its run will be redone", bad.describe(self.path), self.corrupt_path)
            with self.corrupt_path.open("ab") as aside:
                for bad in scan.corrupt:
                    aside.write(bad.text.encode() + b"\n")
            wanted = set(keep)
            tmp = self.path.with_name(self.path.name + ".tmp")
            with self.path.open("rb") as src, tmp.open("wb") as dst:
                for number, raw in enumerate(src, start=1):
                    if number in wanted:
                        dst.write(raw if raw.endswith(b"\n") else raw + b"\n")
                dst.flush()
                os.fsync(dst.fileno())
            os.replace(tmp, self.path)
        return scan

    def records(self, skipped: list[CorruptLine] | None = None) -> Iterator[RunRecord]:
        """Every complete record once (the first line of a key), streamed; corrupt lines skipped.

        ``skipped``, when given, receives each corrupt line passed over (an incomplete last
        line included), so the caller can say how many there were.
        """
        seen: set[RunKey] = set()
        for number, raw, complete in self._lines():
            if not raw.strip():
                if complete and skipped is not None:
                    skipped.append(CorruptLine(number, "empty line", ""))
                continue
            if not complete:
                if skipped is not None:
                    skipped.append(CorruptLine(number, "incomplete last line (an interrupted write)",
                                               raw.decode("utf-8", errors="replace")))
                continue
            try:
                record = RunRecord.from_json(json.loads(raw))
            except (ValueError, TypeError) as exc:
                if skipped is not None:
                    skipped.append(CorruptLine(number, f"not a complete run record ({exc})",
                                               raw.decode("utf-8", errors="replace")))
                continue
            if record.key in seen:
                continue
            seen.add(record.key)
            yield record

    # -- writing ---------------------------------------------------------------------
    def open_append(self) -> int:
        """A file descriptor for :func:`append_line` (O_APPEND: every write lands at the end)."""
        self.path.parent.mkdir(parents=True, exist_ok=True)
        return os.open(self.path, os.O_WRONLY | os.O_APPEND | os.O_CREAT, 0o644)


def append_line(fd: int, line: bytes) -> None:
    """Write ``line`` (one record, newline included) at the end of the file in one write.

    A regular file's ``write`` writes everything unless the disk is full or a signal
    arrives mid-way; the loop finishes a short write (the line is then still whole,
    though another writer's line could land in between: :meth:`ResultStore.prepare`
    would find both lines corrupt and have their runs redone).
    """
    view = memoryview(line)
    while view:
        written = os.write(fd, view)
        view = view[written:]
