"""Ctrl-C in the child processes the tests interrupt."""

from __future__ import annotations

import signal


def default_sigint() -> None:
    """In a child, before it starts: Ctrl-C's default, as a terminal's process has it.

    A test run started in the background (``cmd &``, a CI runner's job) ignores SIGINT; children
    inherit that, and Python then installs no KeyboardInterrupt handler, so the SIGINT a test sends
    would do nothing. Pass as ``preexec_fn``.
    """
    signal.signal(signal.SIGINT, signal.SIG_DFL)
