"""Lattices on disk, so that a new process (``vfopt plan``, a benchmark worker) need not build them.

Where: ``$VFOPT_CACHE_DIR/lattices/`` when that variable is set, else
``$XDG_CACHE_HOME/vfopt/lattices/`` (``~/.cache/vfopt/lattices/`` when XDG_CACHE_HOME is
unset, empty or not absolute, as the XDG base-directory specification says). Off when
``VFOPT_DISK_CACHE`` is ``0``, ``off``, ``false`` or ``no``. Both are read at each use.

One file per (model, grid), named by the SHA-256 of a key that holds every field of the
model (floats in hex, exact), the grid (step, first node, node counts), :data:`FORMAT_VERSION`
and a digest of the source of the modules whose code decides feasibility (:data:`_CODE`),
so an edit to the kinematics can never be answered with stale tables. The file is a magic
line, a JSON header line (shapes, the roll steps, a CRC-32 of the payload) and the raw
feasibility tables (bool), successor tables (int32), every node's sliding chains
(:func:`~vfopt.planning.lattice.chain_table`, float64) and every roll edge's four-bar
(:func:`~vfopt.planning.lattice.roll_tables`: its keys, int32, and values, float64); no
pickle. The chains and rolls are what a plan's waypoints read: with them a process plans
on a file's lattice without importing numpy (decoding needs none either), and its plans are
bit for bit those of a lattice built in the process, where numpy computes the same values.

Nothing here ever fails a plan: a directory that cannot be made or written, a file that is
truncated, corrupt, of another format or of another key, is logged at debug level and
treated as a miss. Writes go to a temporary file renamed into place, so concurrent
processes see a whole file or none. At most :attr:`DiskCache.max_entries` files are kept
(the least recently used, by modification time, are removed).
"""

from __future__ import annotations

import array
import contextlib
import dataclasses
import hashlib
import json
import logging
import os
import sys
import zlib
from pathlib import Path
from typing import TYPE_CHECKING

from vfopt.lazy import lazy_module
from vfopt.model import Action, KinematicModel, Mode
from vfopt.planning.lattice import (
    ACTIONS,
    CHAIN_LAYERS,
    ROLL_VALUES,
    FlagTables,
    Grid,
    Lattice,
    StoredPaths,
    chain_table,
    roll_tables,
)

if TYPE_CHECKING:
    import numpy as np
else:
    np = lazy_module("numpy")

log = logging.getLogger(__name__)

FORMAT_VERSION = 2
"""Bumped when the file layout changes."""

ENV_DIR = "VFOPT_CACHE_DIR"
ENV_SWITCH = "VFOPT_DISK_CACHE"
_OFF = ("0", "off", "false", "no")
_MAGIC = b"vfopt-lattice\n"
_SUFFIX = ".lattice"
_CODE = (
    "vfopt/planning/lattice.py",
    "vfopt/model/kinematics.py",
    "vfopt/model/roll.py",
    "vfopt/model/contact.py",
    "vfopt/model/geometry.py",
    "vfopt/model/state.py",
)
"""The modules whose source decides a lattice's tables (relative to the package's parent)."""


def cache_directory() -> Path | None:
    """The lattice cache directory the environment asks for, or None when it is switched off."""
    if os.environ.get(ENV_SWITCH, "").strip().lower() in _OFF:
        return None
    root = os.environ.get(ENV_DIR)
    if root:
        return Path(root) / "lattices"
    xdg = os.environ.get("XDG_CACHE_HOME", "")
    base = Path(xdg) if xdg and os.path.isabs(xdg) else Path.home() / ".cache"
    return base / "vfopt" / "lattices"


class DiskCache:
    """Lattices as files in a directory.

    Parameters
    ----------
    directory
        Where the files go; None (the default) asks :func:`cache_directory` at each use.
    max_entries
        Files kept; the least recently used beyond it are removed after a save.
    """

    def __init__(self, directory: str | os.PathLike[str] | None = None, max_entries: int = 64) -> None:
        self._directory = Path(directory) if directory is not None else None
        self.max_entries = max_entries
        self._code: str | None = None

    @property
    def directory(self) -> Path | None:
        return self._directory if self._directory is not None else cache_directory()

    def key(self, model: KinematicModel, grid: Grid) -> str:
        """The file name's digest: the model, the grid, the format and the code, exactly."""
        if self._code is None:
            self._code = _code_digest()
        text = json.dumps(
            {"format": FORMAT_VERSION, "code": self._code, "model": _exact(model), "grid": _exact(grid)},
            sort_keys=True,
        )
        return hashlib.sha256(text.encode()).hexdigest()

    def load(self, model: KinematicModel, grid: Grid) -> Lattice | None:
        """The lattice of ``model`` on ``grid`` if a valid file holds it, else None."""
        directory = self.directory
        if directory is None:
            return None
        key = self.key(model, grid)
        path = directory / (key + _SUFFIX)
        try:
            data = path.read_bytes()
        except OSError:
            return None
        try:
            lattice = _decode(data, key, model, grid)
        except (ValueError, KeyError, TypeError) as exc:
            log.debug("ignoring lattice cache file %s: %s", path, exc)
            return None
        with contextlib.suppress(OSError):
            os.utime(path)  # recently used: kept longest
        return lattice

    def save(self, lattice: Lattice) -> None:
        """Write ``lattice``'s file; never raises (a failure is logged at debug level)."""
        directory = self.directory
        if directory is None:
            return
        import tempfile  # only a miss writes: not imported at the start of every process

        key = self.key(lattice.model, lattice.grid)
        try:
            directory.mkdir(parents=True, exist_ok=True)
            with tempfile.NamedTemporaryFile(dir=directory, prefix=".tmp-", suffix=_SUFFIX, delete=False) as out:
                out.write(_encode(lattice, key))
            os.replace(out.name, directory / (key + _SUFFIX))
        except OSError as exc:
            log.debug("could not write the lattice cache in %s: %s", directory, exc)
            return
        self._prune(directory)

    def _prune(self, directory: Path) -> None:
        try:
            files = sorted(directory.glob("*" + _SUFFIX), key=lambda p: p.stat().st_mtime)
            for old in files[: max(0, len(files) - self.max_entries)]:
                old.unlink()
        except OSError as exc:
            log.debug("could not prune the lattice cache in %s: %s", directory, exc)


def _exact(value: object) -> object:
    """A JSON-ready value of a dataclass tree with every float in hex (exact)."""
    if dataclasses.is_dataclass(value) and not isinstance(value, type):
        return {f.name: _exact(getattr(value, f.name)) for f in dataclasses.fields(value)}
    if isinstance(value, float):
        return value.hex()
    if isinstance(value, bool | int | str) or value is None:
        return value
    raise TypeError(f"expected dataclasses of numbers in a lattice key, found {type(value).__name__}")


def _code_digest() -> str:
    root = Path(__file__).resolve().parent.parent.parent
    digest = hashlib.sha256()
    for name in _CODE:
        try:
            digest.update((root / name).read_bytes())
        except OSError:
            digest.update(name.encode())
    return digest.hexdigest()


def _encode(lattice: Lattice, key: str) -> bytes:
    tables = [lattice.slide_ok.raw(Mode.SLIDE_LEFT), lattice.slide_ok.raw(Mode.SLIDE_RIGHT), lattice.roll_ok.raw(True),
              lattice.roll_ok.raw(False)]
    payload = b"".join(tables) + np.asarray(lattice.successors, dtype="<i4").tobytes()
    grid = lattice.grid
    payload += b"".join(
        np.ascontiguousarray(chain_table(lattice.model, grid, mode, k), dtype="<f8").tobytes()
        for mode, k in CHAIN_LAYERS
    )
    rolls = roll_tables(lattice)
    counts = {}
    for ccw, name in ((True, "ccw"), (False, "cw")):
        table = lattice.successors[ACTIONS.index(Action.ROTATE_CCW if ccw else Action.ROTATE_CW)]
        keys = np.flatnonzero(np.asarray(table) >= 0)
        payload += keys.astype("<i4").tobytes() + np.ascontiguousarray(rolls[ccw], dtype="<f8").tobytes()
        counts[name] = len(keys)
    header = {
        "format": FORMAT_VERSION,
        "key": key,
        "n": [lattice.n_left, lattice.n_right],
        "actions": len(ACTIONS),
        "roll_steps": {"ccw": lattice.roll_steps[True], "cw": lattice.roll_steps[False]},
        "roll_rounding_m": lattice.roll_rounding_m.hex(),
        "roll_edges": counts,
        "roll_values": ROLL_VALUES,
        "crc32": zlib.crc32(payload),
        "bytes": len(payload),
    }
    return _MAGIC + json.dumps(header).encode() + b"\n" + payload


def _decode(data: bytes, key: str, model: KinematicModel, grid: Grid) -> Lattice:
    """The lattice of a file's bytes, without numpy: the tables stay bytes until a caller
    asks for an array (:class:`~vfopt.planning.lattice.FlagTables`), the successors become
    lists, the chains and roll paths ``array('d')`` rows when first read."""
    if not data.startswith(_MAGIC):
        raise ValueError("not a vfopt lattice file")
    line_end = data.index(b"\n", len(_MAGIC))
    header = json.loads(data[len(_MAGIC) : line_end])
    payload = memoryview(data)[line_end + 1 :]
    if header["format"] != FORMAT_VERSION or header["key"] != key:
        found = f"format {header['format']} / key {header['key'][:12]}"
        raise ValueError(f"{found}, expected format {FORMAT_VERSION} / key {key[:12]}")
    n_left, n_right = header["n"]
    if (n_left, n_right) != (grid.n_left, grid.n_right) or header["actions"] != len(ACTIONS):
        raise ValueError("shapes differ from the grid's")
    if header["roll_values"] != ROLL_VALUES:
        raise ValueError(f"{header['roll_values']} values per roll, expected {ROLL_VALUES}")
    if len(payload) != header["bytes"] or zlib.crc32(payload) != header["crc32"]:
        raise ValueError("truncated or corrupt payload")
    nodes = n_left * n_right
    size = 4 * nodes
    tables = [bytes(payload[i * size : (i + 1) * size]) for i in range(4)]
    at = 4 * size
    successors = tuple(_ints(payload[at + 4 * size * a : at + 4 * size * (a + 1)]) for a in range(len(ACTIONS)))
    at += 4 * size * len(ACTIONS)
    chains = payload[at : at + 8 * 6 * nodes * len(CHAIN_LAYERS)]
    at += len(chains)
    rolls = {}
    for ccw, name in ((True, "ccw"), (False, "cw")):
        count = int(header["roll_edges"][name])
        keys = _ints(payload[at : at + 4 * count])
        at += 4 * count
        rolls[ccw] = (keys, payload[at : at + 8 * ROLL_VALUES * count])
        at += 8 * ROLL_VALUES * count
    if at != len(payload):
        raise ValueError(f"{len(payload)} payload bytes, the header's shapes need {at}")

    def steps(name: str) -> tuple[tuple[int, int], ...]:
        return tuple((int(a), int(b)) for a, b in header["roll_steps"][name])

    shape = (4, n_left, n_right)
    return Lattice(
        model,
        grid.step_m,
        grid.d0_left_m,
        grid.d0_right_m,
        n_left,
        n_right,
        FlagTables({Mode.SLIDE_LEFT: tables[0], Mode.SLIDE_RIGHT: tables[1]}, shape),
        FlagTables({True: tables[2], False: tables[3]}, shape),
        {True: steps("ccw"), False: steps("cw")},
        float.fromhex(header["roll_rounding_m"]),
        successors,
        stored=StoredPaths(chains, rolls, nodes),
    )


def _ints(data: memoryview) -> list[int]:
    """Little-endian int32 bytes as a list (through numpy when the process has it: 4x faster)."""
    if "numpy" in sys.modules:
        listed: list[int] = np.frombuffer(data, "<i4").tolist()
        return listed
    if sys.byteorder == "little":
        return data.cast("i").tolist()
    values = array.array("i")
    values.frombytes(data)
    values.byteswap()
    return values.tolist()
