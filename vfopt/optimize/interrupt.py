"""Ctrl-C during a CasADi solve: CasADi catches it, so vfopt re-raises it after the solve.

CasADi checks for signals while IPOPT or bonmin iterate; on Ctrl-C it stops the solver and
returns a failed solve (IPOPT's ``NonIpopt_Exception_Thrown``, after a "KeyboardInterruptException"
warning) instead of raising. A refinement would then report a failure and the program go
on to the next NLP, so Ctrl-C did nothing visible. :func:`interrupts_kept` notes a SIGINT
that arrives during the block and raises :class:`KeyboardInterrupt` when the block ends.
bonmin's branch and bound installs a SIGINT handler of its own while it runs (Python's never
sees the signal there): it returns ``USER_INTERRUPT``, which :mod:`vfopt.optimize.minlp`
turns into :class:`KeyboardInterrupt`.
"""

from __future__ import annotations

import signal
import threading
from collections.abc import Iterator
from contextlib import contextmanager
from types import FrameType


@contextmanager
def interrupts_kept() -> Iterator[None]:
    """Run the block; if SIGINT arrived meanwhile (even if swallowed inside it), raise KeyboardInterrupt after.

    Only where Python's own Ctrl-C handler is in force, in the main thread: a worker that
    ignores SIGINT (the benchmark's) keeps ignoring it.
    """
    if threading.current_thread() is not threading.main_thread() or (
        signal.getsignal(signal.SIGINT) is not signal.default_int_handler
    ):
        yield
        return
    seen: list[int] = []

    def note(signum: int, frame: FrameType | None) -> None:
        seen.append(signum)
        raise KeyboardInterrupt

    signal.signal(signal.SIGINT, note)
    try:
        yield
    finally:
        signal.signal(signal.SIGINT, signal.default_int_handler)
    if seen:
        raise KeyboardInterrupt
