"""One benchmark run: its key, its derived seed and its result, as one JSON line.

A run is identified by :class:`RunKey`: (problem file, case, solver name, solver
parameters, run index, seed). Resuming skips every key already in the results file, so a
key must not depend on anything that changes between a clean run and a resumed one (not
on the order of runs, the worker, the time).

Schema ``vfopt.bench.run/1`` (one JSON object per line, SI units; ``null`` where a value
does not exist, e.g. the cost of a run without a plan)::

    {"schema": "vfopt.bench.run/1",
     "problem_file": "problems/random100.toml", "case": 17, "problem": "random100-17",
     "solver": "wastar:epsilon=3",          # the label given on the command line
     "solver_name": "wastar", "params": {...all parameters, seed excluded...},
     "run": 0, "seed": 1234567,
     "status": "exact|approximate|timeout|infeasible|invalid_start|invalid_goal|error",
     "success": true, "message": "...",
     "time_s": 0.0041,                      # wall time of Planner.solve, measured by the harness
     "solver_time_s": 0.0040,               # the solver's own stats.time_s
     "time_limit_s": 10.0,
     "cost": 1.045, "path_length_m": 0.2675, "switches": 3, "actions": 96, "rotations": 1,
     "expansions": 613, "generated": 1822, "optimizer_calls": null,
     "suboptimality_bound": 2.0,           # cost <= bound x optimal (null: none claimed)
     "solutions": [{"time_s": 0.0012, "cost": 1.2, "bound": 3.0},   # the plans over time (an anytime
                   {"time_s": 0.0040, "cost": 1.045, "bound": 1.0}], # solver: each improvement; others: one)
     "goal_error_m": 0.0, "goal_turns_error": 0,
     "peak_rss_mb": 81.2, "overhead_s": 0.00009, "pid": 4242, "host": "node17"}

``peak_rss_mb`` is the worker process's peak resident set size after the run
(``resource.getrusage``'s ``ru_maxrss``: a process-lifetime peak, so it never falls; null
where :mod:`resource` does not exist). ``memory_mb`` (how much the run raised that peak) is
no longer written: it was 0 for almost every run, a worker's runs sharing its lattices; it
is read from older files. ``overhead_s`` is the worker's time on the run outside ``solve`` (planner lookup,
metrics, serialisation). ``pid`` and ``host`` name the worker process and its machine
(``platform.node()``; missing in files written before it was recorded).

Two records of one key *agree* when everything but what the harness measures
(:data:`MEASURED_FIELDS`: times, memory, pid, host) is equal: the same run on two
machines or in two shards agrees, unless its outcome depends on the machine's speed
(a timeout on one, a plan on the other).
"""

from __future__ import annotations

import enum
import hashlib
import json
import math
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

from vfopt.planning.base import PlanStatus

RUN_SCHEMA = "vfopt.bench.run/1"
SEED_MODULUS = 2**31 - 1
"""Derived seeds lie in [0, SEED_MODULUS): any solver's seed parameter takes them."""
MEASURED_FIELDS = frozenset({"time_s", "solver_time_s", "peak_rss_mb", "memory_mb", "overhead_s", "pid", "host"})
"""Fields of a record's JSON that the harness measures: they differ between two runs of one key."""


class RunStatus(enum.Enum):
    """A plan's status, or ``error`` when the solver raised."""

    EXACT = "exact"
    APPROXIMATE = "approximate"
    TIMEOUT = "timeout"
    INFEASIBLE = "infeasible"
    INVALID_START = "invalid_start"
    INVALID_GOAL = "invalid_goal"
    ERROR = "error"

    @property
    def success(self) -> bool:
        return self in (RunStatus.EXACT, RunStatus.APPROXIMATE)

    @classmethod
    def of(cls, status: PlanStatus) -> RunStatus:
        return cls(status.value)


def canonical_json(value: object) -> str:
    """Sorted keys, no spaces: equal values give equal text."""
    return json.dumps(value, sort_keys=True, separators=(",", ":"), allow_nan=False)


@dataclass(frozen=True, slots=True)
class RunKey:
    """What identifies a run across a clean and a resumed benchmark."""

    problem_file: str
    case: int  # 1-based case of the file (1 for a single-problem file)
    solver_name: str
    params_json: str  # canonical JSON of the solver's parameters, seed excluded
    run: int  # 0-based run index
    seed: int

    @property
    def solver_id(self) -> str:
        return f"{self.solver_name}{self.params_json}"


def derive_seed(base_seed: int, problem_file: str, case: int, solver_id: str, run: int) -> int:
    """A run's seed from (base seed, problem, solver, run index), in [0, 2**31 - 1).

    BLAKE2b of the four, so that it is the same in every process and on every machine
    (Python's ``hash`` is salted per process), and independent of the order of the runs.
    """
    text = f"{base_seed}\x1f{problem_file}\x1f{case}\x1f{solver_id}\x1f{run}".encode()
    return int.from_bytes(hashlib.blake2b(text, digest_size=8).digest(), "big") % SEED_MODULUS


def _number(x: float | None) -> float | None:
    return x if x is not None and math.isfinite(x) else None


@dataclass(frozen=True, slots=True)
class RunRecord:
    """One run's result: the key, what the solver reported, what the harness measured."""

    key: RunKey
    problem: str
    solver: str  # label
    params: Mapping[str, object]
    status: RunStatus
    message: str
    time_s: float | None  # None when unknown (the worker process died)
    solver_time_s: float | None
    time_limit_s: float | None
    cost: float | None = None
    path_length_m: float | None = None
    switches: int | None = None
    actions: int | None = None
    rotations: int | None = None
    expansions: int | None = None
    generated: int | None = None
    optimizer_calls: int | None = None
    goal_error_m: float | None = None
    goal_turns_error: int | None = None
    peak_rss_mb: float | None = None
    memory_mb: float | None = None
    overhead_s: float | None = None
    pid: int | None = None
    host: str | None = None
    suboptimality_bound: float | None = None
    solutions: tuple[tuple[float, float, float | None], ...] = ()  # (time_s, cost, bound) per plan, in order

    @property
    def success(self) -> bool:
        return self.status.success

    def outcome(self) -> dict[str, Any]:
        """The record's JSON without :data:`MEASURED_FIELDS` (nor the times of its solutions): what two
        runs of its key must agree on."""
        data = {k: v for k, v in self.to_json().items() if k not in MEASURED_FIELDS}
        data["solutions"] = [{k: v for k, v in s.items() if k != "time_s"} for s in data["solutions"]]
        return data

    def to_json(self) -> dict[str, Any]:
        k = self.key
        return {
            "schema": RUN_SCHEMA,
            "problem_file": k.problem_file,
            "case": k.case,
            "problem": self.problem,
            "solver": self.solver,
            "solver_name": k.solver_name,
            "params": json.loads(k.params_json),
            "run": k.run,
            "seed": k.seed,
            "status": self.status.value,
            "success": self.success,
            "message": self.message,
            "time_s": _number(self.time_s),
            "solver_time_s": _number(self.solver_time_s),
            "time_limit_s": self.time_limit_s,
            "cost": _number(self.cost),
            "path_length_m": _number(self.path_length_m),
            "switches": self.switches,
            "actions": self.actions,
            "rotations": self.rotations,
            "expansions": self.expansions,
            "generated": self.generated,
            "optimizer_calls": self.optimizer_calls,
            "goal_error_m": _number(self.goal_error_m),
            "goal_turns_error": self.goal_turns_error,
            "peak_rss_mb": _number(self.peak_rss_mb),
            "overhead_s": _number(self.overhead_s),
            "pid": self.pid,
            "host": self.host,
            "suboptimality_bound": _number(self.suboptimality_bound),
            "solutions": [{"time_s": t, "cost": _number(c), "bound": _number(b)} for t, c, b in self.solutions],
            **({"memory_mb": self.memory_mb} if self.memory_mb is not None else {}),  # files before it was dropped
        }

    def to_line(self) -> bytes:
        """The record as one line of UTF-8 JSON, newline included."""
        return (json.dumps(self.to_json(), allow_nan=False, separators=(",", ":")) + "\n").encode()

    @classmethod
    def from_json(cls, data: object) -> RunRecord:
        """The record of a parsed line; ValueError naming what is wrong."""
        if not isinstance(data, dict):
            raise ValueError(f"expected a JSON object, found {type(data).__name__}")
        if data.get("schema") != RUN_SCHEMA:
            raise ValueError(f"expected schema {RUN_SCHEMA!r}, found {data.get('schema')!r}")
        try:
            params = data["params"]
            if not isinstance(params, dict):
                raise ValueError(f"expected params to be an object, found {type(params).__name__}")
            key = RunKey(
                problem_file=_typed(data, "problem_file", str),
                case=_typed(data, "case", int),
                solver_name=_typed(data, "solver_name", str),
                params_json=canonical_json(params),
                run=_typed(data, "run", int),
                seed=_typed(data, "seed", int),
            )
            return cls(
                key=key,
                problem=_typed(data, "problem", str),
                solver=_typed(data, "solver", str),
                params=params,
                status=RunStatus(data["status"]),
                message=_typed(data, "message", str),
                time_s=_optional(data, "time_s", float),
                solver_time_s=_optional(data, "solver_time_s", float),
                time_limit_s=_optional(data, "time_limit_s", float),
                cost=_optional(data, "cost", float),
                path_length_m=_optional(data, "path_length_m", float),
                switches=_optional(data, "switches", int),
                actions=_optional(data, "actions", int),
                rotations=_optional(data, "rotations", int),
                expansions=_optional(data, "expansions", int),
                generated=_optional(data, "generated", int),
                optimizer_calls=_optional(data, "optimizer_calls", int),
                goal_error_m=_optional(data, "goal_error_m", float),
                goal_turns_error=_optional(data, "goal_turns_error", int),
                peak_rss_mb=_optional(data, "peak_rss_mb", float),
                memory_mb=_optional(data, "memory_mb", float),
                overhead_s=_optional(data, "overhead_s", float),
                pid=_optional(data, "pid", int),
                host=_optional_text(data, "host"),
                suboptimality_bound=_optional(data, "suboptimality_bound", float),
                solutions=_solutions(data.get("solutions")),
            )
        except KeyError as exc:
            raise ValueError(f"expected the key {exc.args[0]!r}, found none") from None


def _solutions(value: object) -> tuple[tuple[float, float, float | None], ...]:
    """The ``solutions`` list of a record (absent in records written before it existed)."""
    if value is None:
        return ()
    if not isinstance(value, list):
        raise ValueError(f"expected solutions to be a list, found {type(value).__name__}")
    out = []
    for item in value:
        if not isinstance(item, dict):
            raise ValueError(f"expected each solution to be an object, found {type(item).__name__}")
        time_s, cost = _optional(item, "time_s", float), _optional(item, "cost", float)
        if time_s is None or cost is None:
            raise ValueError(f"expected a solution's time_s and cost to be numbers, found {item!r}")
        out.append((time_s, cost, _optional(item, "bound", float)))
    return tuple(out)


def _typed(data: Mapping[str, Any], name: str, kind: type) -> Any:
    value = data[name]
    if kind is int and (isinstance(value, bool) or not isinstance(value, int)):
        raise ValueError(f"expected {name} to be an integer, found {value!r}")
    if kind is str and not isinstance(value, str):
        raise ValueError(f"expected {name} to be a string, found {value!r}")
    return value


def _optional_text(data: Mapping[str, Any], name: str) -> str | None:
    value = data.get(name)
    if value is not None and not isinstance(value, str):
        raise ValueError(f"expected {name} to be a string or null, found {value!r}")
    return value


def _optional(data: Mapping[str, Any], name: str, kind: type) -> Any:
    value = data.get(name)
    if value is None:
        return None
    if isinstance(value, bool) or not isinstance(value, int | float):
        raise ValueError(f"expected {name} to be a number or null, found {value!r}")
    if kind is int:
        if not isinstance(value, int):
            raise ValueError(f"expected {name} to be an integer or null, found {value!r}")
        return value
    return float(value)
