"""The JSON Schemas (draft 2020-12) of every JSON document vfopt writes: its published contract.

Each document vfopt writes (``--json`` on stdout, the files of ``vfopt bench``) is an object
whose ``schema`` key names one of :data:`SCHEMAS`; the schema files ship inside the package
(``vfopt/schemas/*.json``) and ``vfopt schema NAME`` prints one. Each schema is
self-contained (no references to other files), so a user can validate with any draft
2020-12 validator, e.g. ``vfopt schema run > run.schema.json``.

Within a version (``/1``) keys may be added but never removed or changed in meaning: the
schemas require the documented keys and allow others (``additionalProperties`` is left
open), so a consumer written against ``/1`` keeps working.

:func:`validate` (the tests use it) needs the ``jsonschema`` package (the ``dev`` extra).
"""

from __future__ import annotations

import json
from dataclasses import dataclass
from functools import cache
from importlib import resources
from typing import Any

from vfopt.errors import ConfigError, UnknownNameError


@dataclass(frozen=True, slots=True)
class SchemaInfo:
    """One published schema: the short name of ``vfopt schema NAME``, its id, its file, who writes it."""

    name: str
    id: str
    file: str
    written_by: str


SCHEMAS = (
    SchemaInfo("plan", "vfopt.plan/1", "plan-1.json", "vfopt plan --json"),
    SchemaInfo("trajectory", "vfopt.trajectory/1", "trajectory-1.json",
               "vfopt plan --refine --json, vfopt refine --json"),
    SchemaInfo("run", "vfopt.run/1", "run-1.json", "vfopt run --json"),
    SchemaInfo("bench-run", "vfopt.bench.run/1", "bench-run-1.json", "vfopt bench: each line of results.jsonl"),
    SchemaInfo("bench", "vfopt.bench/1", "bench-1.json", "vfopt bench: bench.json"),
    SchemaInfo("solvers", "vfopt.solvers/1", "solvers-1.json", "vfopt solvers --json"),
    SchemaInfo("experiment", "vfopt.experiment/1", "experiment-1.json", "experiments/*.py --json-out FILE"),
)


def info(name: str) -> SchemaInfo:
    """The schema called ``name``: a short name (``run``) or an id (``vfopt.run/1``)."""
    for schema in SCHEMAS:
        if name in (schema.name, schema.id):
            return schema
    from vfopt.names import suggestion

    names = [s.name for s in SCHEMAS]
    raise UnknownNameError(f"unknown schema {name!r}{suggestion(name, names)} (known: {', '.join(names)})")


def text(name: str) -> str:
    """The schema file's text, as shipped."""
    return resources.files(__package__).joinpath(info(name).file).read_text(encoding="utf-8")


@cache
def _load(file: str) -> dict[str, Any]:
    return json.loads(resources.files(__package__).joinpath(file).read_text(encoding="utf-8"))


def load(name: str) -> dict[str, Any]:
    """The schema as a dict (a fresh copy)."""
    return json.loads(json.dumps(_load(info(name).file)))


def validate(document: Any) -> list[str]:
    """Everything wrong with ``document`` against the schema its ``schema`` key names; [] when valid.

    Documents embedded by another (the plan inside ``vfopt plan --refine --json``) are
    validated against their own schema too. Needs ``jsonschema``.
    """
    try:
        from jsonschema import Draft202012Validator
    except ImportError:  # pragma: no cover - the dev extra has it
        raise ConfigError("validating JSON needs jsonschema: pip install 'vfopt[dev]'") from None
    if not isinstance(document, dict) or not isinstance(document.get("schema"), str):
        return [f"expected an object with a 'schema' key naming one of {', '.join(s.id for s in SCHEMAS)}, "
                f"found {type(document).__name__}"]
    try:
        schema = _load(info(document["schema"]).file)
    except UnknownNameError as exc:
        return [str(exc)]
    validator = Draft202012Validator(schema, format_checker=Draft202012Validator.FORMAT_CHECKER)
    problems = [f"{document['schema']}: {'/'.join(map(str, e.absolute_path)) or '(top)'}: {e.message}"
                for e in sorted(validator.iter_errors(document), key=lambda e: list(map(str, e.absolute_path)))]
    for key, value in document.items():
        if key != "schema" and isinstance(value, dict) and isinstance(value.get("schema"), str):
            problems += [f"{key}: {p}" for p in validate(value)]
    return problems


EXPERIMENT_SCHEMA = "vfopt.experiment/1"


def jsonable(value: Any) -> Any:
    """``value`` with every float that is not finite as None (JSON has no NaN), dataclasses and
    enums as plain values, tuples as lists: what :func:`json.dumps` with ``allow_nan=False`` takes."""
    import dataclasses
    import enum
    import math

    if isinstance(value, float):
        return value if math.isfinite(value) else None
    if isinstance(value, enum.Enum):
        return jsonable(value.value)
    if dataclasses.is_dataclass(value) and not isinstance(value, type):
        return {f.name: jsonable(getattr(value, f.name)) for f in dataclasses.fields(value)}
    if isinstance(value, dict):
        return {str(k): jsonable(v) for k, v in value.items()}
    if isinstance(value, list | tuple):
        return [jsonable(v) for v in value]
    if value is None or isinstance(value, bool | int | str):
        return value
    return str(value)


def experiment_json(experiment: str, args: Any, runs: list[Any], **extra: Any) -> dict[str, Any]:
    """The document an experiment script writes with ``--json-out FILE`` (schema vfopt.experiment/1):
    which experiment, its arguments, one object per run, and what else it measured."""
    options = vars(args) if hasattr(args, "__dict__") else dict(args)
    return jsonable({"schema": EXPERIMENT_SCHEMA, "experiment": experiment, "args": options, "runs": runs, **extra})


def write_json_file(path: str, document: dict[str, Any]) -> None:
    """Write ``document`` (strict JSON: no NaN) to ``path``, parent folders created."""
    from pathlib import Path

    target = Path(path)
    target.parent.mkdir(parents=True, exist_ok=True)
    target.write_text(json.dumps(document, indent=1, allow_nan=False) + "\n", encoding="utf-8")
