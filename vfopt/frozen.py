"""``dataclasses.replace`` for frozen slotted dataclasses, without their ``__init__``.

The servo copies its state (a frozen dataclass of some 40 fields) a dozen times a decision;
:func:`dataclasses.replace` reads the fields, builds the keyword arguments and runs the frozen
``__init__``, which sets each field through ``object.__setattr__`` again. For a class whose
``__init__`` does nothing else (every field an ``init`` field, no ``__post_init__``, no
``InitVar``) copying the slots directly makes the same object in a fraction of the time; any
other class, and any call :func:`dataclasses.replace` would refuse, goes to it.
"""

from __future__ import annotations

import dataclasses
import functools
from collections.abc import Callable
from typing import Any, TypeVar, cast

T = TypeVar("T")

FAST_REPLACE = True
"""False: every call goes to :func:`dataclasses.replace` (the baseline of benchmarks/control.py)."""


@functools.cache
def _copier(cls: type) -> Callable[[Any], Any] | None:
    """A function that copies the slots of a ``cls`` object into a new one, if replacing can do that, else None.

    Straight-line code, generated once per class (as :mod:`dataclasses` generates ``__init__``):
    a loop over the fields would cost about as much as the ``__init__`` it saves.
    """
    if not dataclasses.is_dataclass(cls) or hasattr(cls, "__post_init__") or "__slots__" not in cls.__dict__:
        return None
    fields = dataclasses.fields(cls)
    if len(fields) != len(cls.__dataclass_fields__) or not all(f.init for f in fields):  # InitVar, ClassVar
        return None
    names = [f.name for f in fields]
    if set(names) != set(cls.__dict__["__slots__"]) or not all(name.isidentifier() for name in names):
        return None
    # each slot set through its own descriptor's __set__ (what object.__setattr__ ends in, without looking
    # the name up on the class each time: about half the copy's time)
    lines = ["def copy(obj):", "    new = make(cls)"]
    lines += [f"    set_{i}(new, obj.{name})" for i, name in enumerate(names)]
    lines.append("    return new")
    scope: dict[str, Any] = {"make": object.__new__, "cls": cls}
    scope.update({f"set_{i}": cls.__dict__[name].__set__ for i, name in enumerate(names)})
    exec("\n".join(lines), scope)  # the names are the class's own field identifiers
    return cast("Callable[[Any], Any]", scope["copy"])


def replace(obj: T, /, **changes: Any) -> T:
    """:func:`dataclasses.replace`: a copy of ``obj`` with ``changes``, the same object it makes."""
    cls: type = type(obj)
    copy = _copier(cls) if FAST_REPLACE else None
    if copy is None or not changes.keys() <= cls.__dataclass_fields__.keys():  # type: ignore[attr-defined]
        return dataclasses.replace(obj, **changes)  # type: ignore[type-var]
    new: T = copy(obj)
    for name, value in changes.items():
        object.__setattr__(new, name, value)
    return new
