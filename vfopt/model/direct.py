"""Constructors of frozen slotted dataclasses for hot loops: the same object, in about 0.6 of the time.

A frozen dataclass's generated ``__init__`` sets each field through
``object.__setattr__`` (the frozen class's own ``__setattr__`` refuses), which makes a
three-field value such as :class:`~vfopt.model.state.ObjectPose` cost 0.54 us to
create, against 0.30 us this way (idle 2-core machine, call overhead subtracted; a loop
over the setters instead of the unrolled 2-, 3-, 5- and 6-field versions is no faster than
``__init__``). A plan of 97 waypoints creates four values per waypoint, so construction alone
was a third of building its waypoints. :func:`direct_constructor` returns a function
that creates the instance with ``object.__new__`` and sets its slots through their
descriptors: an instance equal to, hashing as and printing as ``cls(*values)``. It
checks nothing, so it serves only classes without ``__post_init__`` (which it refuses),
and its callers pass the fields positionally, all of them, in declaration order.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable
from typing import Any, TypeVar

T = TypeVar("T")


def direct_constructor(cls: type[T]) -> Callable[..., T]:
    """``make(*values)`` equal to ``cls(*values)`` for a frozen ``slots=True`` dataclass of 2, 3, 5 or 6 fields."""
    if not (dataclasses.is_dataclass(cls) and "__slots__" in cls.__dict__):
        raise TypeError(f"expected a slotted dataclass, found {cls!r}")
    if hasattr(cls, "__post_init__"):
        raise TypeError(f"{cls.__name__} has a __post_init__ that a direct constructor would skip")
    setters: list[Callable[[Any, Any], None]] = [cls.__dict__[f.name].__set__ for f in dataclasses.fields(cls)]
    new = object.__new__
    if len(setters) == 2:
        s0, s1 = setters

        def make2(v0: object, v1: object) -> T:
            obj = new(cls)
            s0(obj, v0)
            s1(obj, v1)
            return obj

        return make2
    if len(setters) == 3:
        s0, s1, s2 = setters

        def make3(v0: object, v1: object, v2: object) -> T:
            obj = new(cls)
            s0(obj, v0)
            s1(obj, v1)
            s2(obj, v2)
            return obj

        return make3
    if len(setters) == 5:
        s0, s1, s2, s3, s4 = setters

        def make5(v0: object, v1: object, v2: object, v3: object, v4: object) -> T:
            obj = new(cls)
            s0(obj, v0)
            s1(obj, v1)
            s2(obj, v2)
            s3(obj, v3)
            s4(obj, v4)
            return obj

        return make5
    if len(setters) == 6:
        t0, t1, t2, t3, t4, t5 = setters

        def make6(v0: object, v1: object, v2: object, v3: object, v4: object, v5: object) -> T:
            obj = new(cls)
            t0(obj, v0)
            t1(obj, v1)
            t2(obj, v2)
            t3(obj, v3)
            t4(obj, v4)
            t5(obj, v5)
            return obj

        return make6
    raise TypeError(f"expected a dataclass of 2, 3, 5 or 6 fields, {cls.__name__} has {len(setters)}")
