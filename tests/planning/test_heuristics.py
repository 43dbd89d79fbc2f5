"""The heuristic tables: the plain-Python form (a process without numpy) is the numpy one, bit for bit."""

from __future__ import annotations

import numpy as np
import pytest

from vfopt.model import FingerState, KinematicModel, Rectangle
from vfopt.planning import heuristics
from vfopt.planning.lattice import Lattice


@pytest.mark.parametrize("model", [KinematicModel(), KinematicModel(obj=Rectangle(0.03, 0.02))], ids=["cube", "rect"])
@pytest.mark.parametrize("name", heuristics.HEURISTICS)
def test_the_python_table_is_the_numpy_table(model: KinematicModel, name: str) -> None:
    lattice = Lattice.build(model, 0.002, FingerState(0.07, 0.075, 3))
    rng = np.random.default_rng(4)
    for goal in rng.integers(0, lattice.size, 12).tolist():
        for gamma in (0.9, 0.05, 0.0):
            python = heuristics._python_table(lattice, goal, name, gamma)
            vectorised = heuristics._numpy_table(lattice, goal, name, gamma)
            assert len(python) == lattice.size
            assert [v.hex() for v in python] == [v.hex() for v in vectorised]


def test_an_unknown_heuristic_is_refused_by_both() -> None:
    lattice = Lattice.build(KinematicModel(), 0.005, FingerState(0.07, 0.075, 0))
    for table in (heuristics._python_table, heuristics._numpy_table):
        with pytest.raises(ValueError, match="unknown heuristic 'manhattan'"):
            table(lattice, 0, "manhattan", 0.9)
