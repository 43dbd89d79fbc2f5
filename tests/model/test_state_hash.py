"""The friction, mode and action enums hash by identity (C code), and still work as keys everywhere."""

from __future__ import annotations

import pickle

import pytest

from vfopt.model.state import Action, Friction, Mode


@pytest.mark.parametrize("kind", (Friction, Mode, Action))
def test_members_hash_by_identity_and_stay_keys(kind: type) -> None:
    members = list(kind)  # type: ignore[call-overload]
    assert all(hash(m) == object.__hash__(m) for m in members)
    assert type(kind).__dict__.get("__hash__") is None and kind.__dict__["__hash__"] is object.__hash__
    table = {m: i for i, m in enumerate(members)}
    assert [table[m] for m in members] == list(range(len(members)))
    assert all(kind(m.value) is m and kind[m.name] is m for m in members)  # by value and by name, as before
    assert all(pickle.loads(pickle.dumps(m)) is m and hash(pickle.loads(pickle.dumps(m))) == hash(m)
               for m in members)
    assert len(set(members) | set(members)) == len(members)
