"""``vfopt schema [NAME]``: print a published JSON Schema (draft 2020-12), or list them."""

from __future__ import annotations

import argparse
import sys

from vfopt.commands.common import EXIT_OK


def register(commands: argparse._SubParsersAction) -> None:
    schema = commands.add_parser(
        "schema", help="print the JSON Schema of a vfopt JSON format (plan, trajectory, run, ...), or list them",
        description="Every JSON document vfopt writes names its schema in its 'schema' key; this prints that "
        "schema (draft 2020-12, self-contained), e.g. `vfopt schema run > run.schema.json`. See docs/formats.md.",
    )
    schema.add_argument("name", nargs="?", metavar="NAME", help="a short name (run) or an id (vfopt.run/1)")
    schema.set_defaults(handler=run)


def run(args: argparse.Namespace) -> int:
    from vfopt import schemas

    if args.name is None:
        width = max(len(s.name) for s in schemas.SCHEMAS)
        for s in schemas.SCHEMAS:
            print(f"{s.name:<{width}}  {s.id:<20} {s.written_by}")
        return EXIT_OK
    sys.stdout.write(schemas.text(args.name))
    return EXIT_OK
