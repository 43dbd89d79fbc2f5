"""The planning lattice's feasibility tables (vfopt/planning/lattice.py)."""

from __future__ import annotations

import pytest

from vfopt.model import Action, FingerState, KinematicModel, Rectangle
from vfopt.planning.lattice import ACTIONS, Lattice

CUBE_2CM = KinematicModel(obj=Rectangle.square(0.02))


@pytest.mark.parametrize(
    ("action", "blocked", "fits"),
    [
        (Action.ROTATE_CCW, FingerState(0.075, 0.085, 0), FingerState(0.084, 0.108, 0)),
        (Action.ROTATE_CW, FingerState(0.085, 0.075, 0), FingerState(0.108, 0.084, 0)),
    ],
    ids=["ccw", "cw"],
)
def test_roll_edges_are_checked_along_the_whole_roll(action: Action, blocked: FingerState, fits: FingerState) -> None:
    """From ``blocked`` a 2 cm cube's roll fits at both ends but a corner enters a pad 3 deg in
    (tests/model/test_roll.py): no roll edge. From ``fits`` it holds all the way: an edge, to
    the state the roll shift gives."""
    lattice = Lattice.build(CUBE_2CM, 0.001, blocked)
    table = lattice.successors[ACTIONS.index(action)]
    key = lattice.nearest_key(blocked)
    assert key is not None and key[1] < 1e-12 and table[key[0]] == -1
    key = lattice.nearest_key(fits)
    assert key is not None and key[1] < 1e-12
    end = CUBE_2CM.roll_end(fits, action is Action.ROTATE_CCW)
    assert table[key[0]] >= 0 and lattice.state(table[key[0]]).quarter_turns == end.quarter_turns
    reached = lattice.state(table[key[0]])
    assert reached.d_left_m == pytest.approx(end.d_left_m, abs=1e-9)
    assert reached.d_right_m == pytest.approx(end.d_right_m, abs=1e-9)
