"""A module imported on first use, so that a process that never needs it never pays for it.

``vfopt plan`` on a lattice from the disk cache runs no numpy at all (the search, the
heuristic and the waypoints read plain Python tables, :mod:`vfopt.planning.lattice_disk`),
yet the modules it goes through use numpy elsewhere; ``import numpy`` alone is about half
of that process's time. Those modules write::

    if TYPE_CHECKING:
        import numpy as np
    else:
        np = lazy_module("numpy")

and ``np.array(...)`` imports numpy at its first call. A name read once is kept on the
stand-in, so later reads cost what a module attribute costs.
"""

from __future__ import annotations

import importlib
import types


class _LazyModule(types.ModuleType):
    """Stands for module ``__name__`` until an attribute is read, then imports it."""

    def __getattr__(self, name: str) -> object:
        value = getattr(importlib.import_module(self.__name__), name)
        setattr(self, name, value)  # the next read finds it without coming here
        return value


def lazy_module(name: str) -> types.ModuleType:
    """A stand-in for module ``name`` that imports it when one of its attributes is first read."""
    return _LazyModule(name)
