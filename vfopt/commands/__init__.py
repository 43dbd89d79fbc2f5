"""One module per ``vfopt`` subcommand, each with ``register(subparsers)``.

A command's module imports only argparse-level things at the top; the work (and any
heavy library) is imported inside its handler, so ``vfopt --help`` and ``vfopt plan``
start fast.
"""

COMMAND_MODULES = (
    "vfopt.commands.plan",
    "vfopt.commands.solvers",
    "vfopt.commands.refine",
    "vfopt.commands.bench",
    "vfopt.commands.report",
    "vfopt.commands.run",
    "vfopt.commands.hw",
    "vfopt.commands.schema",
)
