"""``vfopt solvers``: the registered solvers (the plugins' too), where each comes from, whether it is
available, its parameters."""

from __future__ import annotations

import argparse

from vfopt.commands.common import EXIT_OK, write_json

SOLVERS_SCHEMA = "vfopt.solvers/1"


def register(commands: argparse._SubParsersAction) -> None:
    solvers = commands.add_parser("solvers", help="list the solvers and their parameters")
    solvers.add_argument("--json", action="store_true", help=f"print as JSON (schema {SOLVERS_SCHEMA})")
    solvers.set_defaults(handler=run)


def run(args: argparse.Namespace) -> int:
    from vfopt.planning.registry import REGISTRY
    from vfopt.plugins import BUILTIN

    rows = []
    for name in REGISTRY.names():
        spec = REGISTRY.spec(name)
        why_not = spec.available()
        rows.append(
            {
                "name": name,
                "summary": spec.summary,
                "distribution": REGISTRY.origin(name),
                "available": why_not is None,
                "unavailable_reason": why_not,
                "params": [
                    {"name": p.name, "type": p.kind.__name__, "default": p.default, "range": p.range_text(),
                     "choices": list(p.choices) if p.choices else None, "doc": p.doc}
                    for p in spec.params
                ],
            }
        )
    if args.json:
        write_json({"schema": SOLVERS_SCHEMA, "solvers": rows})
        return EXIT_OK
    for row in rows:
        state = "" if row["available"] else f"  [unavailable: {row['unavailable_reason']}]"
        origin = "" if row["distribution"] == BUILTIN else f"  [from {row['distribution']}]"
        print(f"{row['name']:<16} {row['summary']}{origin}{state}")
        for p in row["params"]:  # type: ignore[attr-defined]
            print(f"    {p['name']:<18} {p['type']:<6} default {p['default']!s:<8} {p['doc']}")
    return EXIT_OK
