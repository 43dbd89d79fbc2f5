"""Suggesting the name a user meant: one rule for every unknown name vfopt reports.

A suggestion is offered only when it is close: the same name in another case
(``ASTAR`` -> ``astar``), or a spelling at least :data:`CUTOFF` similar
(:class:`difflib.SequenceMatcher` ratio, compared case-insensitively: ``wastr`` ->
``wastar``). A far guess (``nope`` -> ``ompl-est``) misleads more than it helps, so none
is made.
"""

from __future__ import annotations

import difflib
from collections.abc import Iterable

CUTOFF = 0.65


def closest(name: str, candidates: Iterable[str]) -> str | None:
    """The candidate ``name`` most likely meant, or None when none is close."""
    names = list(candidates)
    lowered = {n.lower(): n for n in reversed(names)}
    wanted = str(name).lower()
    if wanted in lowered:
        return lowered[wanted]
    close = difflib.get_close_matches(wanted, list(lowered), n=1, cutoff=CUTOFF)
    return lowered[close[0]] if close else None


def suggestion(name: str, candidates: Iterable[str]) -> str:
    """``"; did you mean 'x'?"`` for the closest candidate, or ``""``."""
    best = closest(name, candidates)
    return f"; did you mean {best!r}?" if best is not None else ""
