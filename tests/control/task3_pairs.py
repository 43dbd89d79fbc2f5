"""Table II task 3 pairs the control tests are about, pinned as states.

They were drawn (30 pairs, set A's pair seed 9278 + task 3 - 1 = 9280) before the generator
learnt to leave out goal poses the true cube cannot take (vfopt.problem_sets.goal_pose_fits),
which redrew the set from the first such goal on; a change to the generator must not move them.
"""

from __future__ import annotations

from dataclasses import replace

from vfopt.model import FingerState
from vfopt.problem import Problem, load_problems

SET_A = {  # case (0-based) -> (start, goal)
    2: (FingerState(0.116, 0.077, 1), FingerState(0.076, 0.098, 0)),
    5: (FingerState(0.13, 0.094, 0), FingerState(0.093, 0.104, 3)),
    10: (FingerState(0.076, 0.102, 2), FingerState(0.091, 0.069, 1)),
    12: (FingerState(0.081, 0.093, 1), FingerState(0.104, 0.122, 3)),
}


def set_a_pair(case: int) -> Problem:
    """Set A's task 3 pair ``case`` (0-based), as drawn then."""
    start, goal = SET_A[case]
    return replace(load_problems("problems/table2_task3.toml")[0], start=start, goal=goal,
                   name=f"table2_task3-setA-{case + 1}")


LATER = {  # (set, case) -> (start, goal): pairs of sets drawn later (docs/issue10_history.md), pinned the same way
    ("H", 1): (FingerState(0.1, 0.121, 1), FingerState(0.116, 0.081, 2)),  # --pair-seed 44563, 30 pairs
    ("E1", 1): (FingerState(0.067, 0.073, 3), FingerState(0.082, 0.069, 0)),  # --pair-seed 5151, 30 pairs
    ("F", 28): (FingerState(0.091, 0.109, 2), FingerState(0.11, 0.075, 0)),  # --pair-seed 99848, 30 pairs
    ("N", 27): (FingerState(0.13, 0.092, 1), FingerState(0.106, 0.127, 2)),  # --pair-seed 90439, 30 pairs
    ("K", 18): (FingerState(0.109, 0.107, 0), FingerState(0.101, 0.069, 1)),  # --pair-seed 19211, 30 pairs
}


def later_pair(name: str, case: int) -> Problem:
    """Set ``name``'s task 3 pair ``case`` (0-based), as drawn then."""
    start, goal = LATER[(name, case)]
    return replace(load_problems("problems/table2_task3.toml")[0], start=start, goal=goal,
                   name=f"table2_task3-set{name}-{case + 1}")
