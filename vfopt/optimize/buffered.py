"""A CasADi function called with numpy arrays in place, without CasADi's Python conversions.

Calling a ``casadi.Function`` from Python turns every numpy argument into a ``DM`` and every
output back into numpy: about 35-60 us per 612-vector here, 0.3 ms of the 3.2 ms that a warm
refine's solver call took (``benchmarks/README.md``, session 9). A
:class:`BufferedFunction` evaluates the same function through one ``casadi.FunctionBuffer``:
the buffer reads the arguments' memory and writes the outputs' directly, so the function
computes on the same doubles and returns the same doubles.

The buffer owns one memory of the function (a checkout), so every call of one
:class:`BufferedFunction` shares that memory: a solver's state that carries from call to call
(qpOASES hot-starts each QP from the last one it solved) goes from one call to the next as it
does for calls through ``Function.__call__``, which all use memory 0.

Imports CasADi: imported only by :mod:`vfopt.optimize.nlp`.
"""

from __future__ import annotations

from typing import Any

import numpy as np


class BufferedFunction:
    """``function`` evaluated on numpy arrays through one ``FunctionBuffer``.

    Parameters
    ----------
    function
        A ``casadi.Function`` whose inputs and outputs are dense column vectors.
    """

    __slots__ = ("_buffer", "_eval", "_in_sizes", "_out_sizes", "function")

    def __init__(self, function: Any) -> None:
        self.function = function
        self._buffer, self._eval = function.buffer()
        self._in_sizes = tuple(int(function.nnz_in(i)) for i in range(function.n_in()))
        self._out_sizes = tuple(int(function.nnz_out(i)) for i in range(function.n_out()))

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
        self._eval()
        return outputs

    def stats(self) -> dict[str, Any]:
        """The function's statistics of the last evaluation (of the buffer's memory)."""
        return dict(self._buffer.stats())


def zeros(n: int) -> np.ndarray:
    """A read-only vector of ``n`` zeros: an argument that a caller leaves unset (CasADi reads an
    unset vector argument as zeros)."""
    out = np.zeros(n)
    out.setflags(write=False)
    return out

