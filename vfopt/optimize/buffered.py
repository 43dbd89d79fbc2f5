"""A CasADi function called with numpy arrays in place, without CasADi's Python conversions.

Calling a ``casadi.Function`` from Python turns every numpy argument into a ``DM`` and every
output back into numpy: about 35-60 us per 612-vector here, 0.3 ms of the 3.2 ms that a warm
refine's solver call took (``benchmarks/README.md``, session 8). A
:class:`BufferedFunction` evaluates the same function through one ``casadi.FunctionBuffer``:
the buffer reads the arguments' memory and writes the outputs' directly, so the function
computes on the same doubles and returns the same doubles.

The buffer owns one memory of the function (a checkout), so every call of one
:class:`BufferedFunction` shares that memory: a solver's state that carries from call to call
(qpOASES hot-starts each QP from the last one it solved) goes from one call to the next as it
does for calls through ``Function.__call__``, which all use memory 0.

A buffer's evaluation skips the wrapper's bookkeeping: the timers and call counters of its
statistics add up over calls, and there is no ``t_wall_total``. :meth:`BufferedFunction.stats`
gives them per call, as the wrapper does: the counters' and timers' growth over the last call, and
the call's own wall and process time as ``t_wall_total`` and ``t_proc_total``.

One buffer holds one set of argument addresses, so calls from several threads take turns (a
lock); through the wrapper each concurrent call would have had a memory of its own.

Imports CasADi: imported only by :mod:`vfopt.optimize.nlp`.
"""

from __future__ import annotations

import threading
import time
from collections.abc import Callable
from typing import Any

import numpy as np


class BufferedFunction:
    """``function`` evaluated on numpy arrays through one ``FunctionBuffer``.

    Parameters
    ----------
    function
        A ``casadi.Function`` whose inputs and outputs are dense column vectors.
    statistics
        Keep what :meth:`stats` needs (a read of the buffer's statistics per call, about 10 us,
        where the last call's were not read): for a solver. Without, :meth:`stats` refuses.
    """

    __slots__ = (
        "_after", "_before", "_buffer", "_eval", "_in_sizes", "_last", "_lock", "_out_sizes", "_statistics", "_unread",
        "function",
    )

    def __init__(self, function: Any, *, statistics: bool = False) -> None:
        self.function = function
        self._statistics = statistics
        self._buffer, self._eval = function.buffer()
        self._in_sizes = tuple(int(function.nnz_in(i)) for i in range(function.n_in()))
        self._out_sizes = tuple(int(function.nnz_out(i)) for i in range(function.n_out()))
        # The buffer's running counters and timers before and after the last call (after: once read).
        self._before: dict[str, Any] = {}
        self._after: dict[str, Any] = {}
        self._unread = False  # whether the last call's statistics are still to be read
        self._last: tuple[float, float] | None = None  # the last call's (wall, process) time
        self._lock = threading.Lock()

    def __call__(self, *args: np.ndarray) -> list[np.ndarray]:
        """The outputs (new float64 arrays, one per output) at ``args`` (one array per input).

        Raises
        ------
        ValueError
            If the number of arguments or an argument's size is not the function's.
        RuntimeError
            What the function raises (as a call through ``Function.__call__`` would).
        """
        if len(args) != len(self._in_sizes):
            raise ValueError(f"expected {len(self._in_sizes)} arguments, found {len(args)}")
        with self._lock:
            return self._call(args)

    def _call(self, args: tuple[np.ndarray, ...]) -> list[np.ndarray]:
        buffer = self._buffer
        # Kept referenced until the evaluation is over: the buffer holds their addresses.
        kept = [np.ascontiguousarray(a, dtype=float) for a in args]
        for i, (array, size) in enumerate(zip(kept, self._in_sizes)):
            if array.size != size:
                raise ValueError(f"expected argument {i} of {size} values, found {array.size}")
            buffer.set_arg(i, array.reshape(-1).data)
        outputs = [np.empty(size) for size in self._out_sizes]
        for i, array in enumerate(outputs):
            buffer.set_res(i, array.data)
        if not self._statistics:
            _evaluate(self._eval)
            return outputs
        if self._unread:  # the sums after the last call, which nobody read
            self._after = self._running()
        self._before, self._unread = self._after, True
        wall, cpu = time.perf_counter(), time.process_time()
        try:
            _evaluate(self._eval)
        finally:
            self._last = (time.perf_counter() - wall, time.process_time() - cpu)
        return outputs

    def stats(self) -> dict[str, Any]:
        """The statistics of the last call, per call as ``Function.stats`` gives them (see the module
        docstring). Raises RuntimeError before the first call."""
        with self._lock:
            return self._stats()

    def _stats(self) -> dict[str, Any]:
        if not self._statistics:
            raise RuntimeError(f"{self.function.name()!r} keeps no statistics: made without statistics=True")
        if self._last is None:
            raise RuntimeError(f"no statistics of {self.function.name()!r} yet: it has not been called")
        raw = dict(self._buffer.stats())
        if self._unread:
            self._after, self._unread = _running(raw), False
        before = self._before
        out = {k: (v - before.get(k, 0) if k in self._after else v) for k, v in raw.items()}
        out["t_wall_total"], out["t_proc_total"] = self._last
        return out

    def _running(self) -> dict[str, Any]:
        try:
            return _running(dict(self._buffer.stats()))
        except RuntimeError:  # no statistics yet (the last call failed before it set any up)
            return {}


def _evaluate(evaluate: Callable[[], object]) -> None:
    """Run ``evaluate``; a Python exception raised while it ran is raised as itself.

    CasADi's solvers check for Ctrl-C while they iterate, and that check runs Python's signal
    handlers: one that raises (``KeyboardInterrupt``, :func:`vfopt.optimize.interrupt.interrupts_kept`'s)
    leaves its exception set while CasADi stops the solver and returns. Through the wrapper SWIG
    clears it; the buffer's evaluation returns with it set, which CPython reports as a SystemError
    caused by it. The solve itself has ended as it does through the wrapper."""
    try:
        evaluate()
    except SystemError as exc:
        if isinstance(exc.__cause__, BaseException) and not isinstance(exc.__cause__, SystemError):
            raise exc.__cause__ from None
        raise


def _running(stats: dict[str, Any]) -> dict[str, Any]:
    """The counters and timers of ``stats`` (which a buffer's calls add up)."""
    return {k: v for k, v in stats.items() if k.startswith(("n_call_", "t_wall_", "t_proc_"))}


def zeros(n: int) -> np.ndarray:
    """A read-only vector of ``n`` zeros: an argument that a caller leaves unset (CasADi reads an
    unset vector argument as zeros)."""
    out = np.zeros(n)
    out.setflags(write=False)
    return out

