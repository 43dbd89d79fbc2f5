r"""Cost-to-go estimates over a whole lattice, computed once per (lattice, goal).

Both are admissible and consistent for the costs of eqs. (5)-(6) (slide: the step;
roll: a + h + gamma_rotate, which is 2 l + gamma_rotate for a square of side l):

``paper`` (eq. 7): Manhattan distance in (d_L, d_R) plus gamma_rotate per quarter turn
still needed (the paper's |alpha difference| in degrees when gamma_rotate = 90). A slide
changes it by at most the step; a roll changes the Manhattan term by at most a + h and
the orientation term by gamma_rotate: never more than the edge's cost.

``shift`` (REFERENCE.md section 5): every roll moves (d_L, d_R) by a fixed amount, so for
j signed quarter turns still to do, the slides still needed are exactly the Manhattan
distance after removing the j rolls' shift:

.. math::

    h(s) = \min_{j \equiv \Delta k \ (4)} |\Delta d_L - S_L(j)| + |\Delta d_R - S_R(j)|
           + |j| (a + h + \gamma_{rotate}),

with :math:`S(j)` the summed shift of the j rolls. A slide changes each candidate by at
most the step; a roll turns candidate j into j - 1 at a cost of at most its own. It is
never below ``paper`` and usually well above it, so A* expands fewer nodes.
"""

from __future__ import annotations

import math
import sys
from typing import TYPE_CHECKING

from vfopt.lazy import lazy_module
from vfopt.planning.lattice import Lattice

if TYPE_CHECKING:
    import numpy as np
else:
    np = lazy_module("numpy")

HEURISTICS = ("paper", "shift")


def heuristic_table(lattice: Lattice, goal_key: int, name: str, gamma_rotate_m: float) -> list[float]:
    """h for every key of ``lattice`` toward ``goal_key``, as a flat list (key order).

    On numpy arrays when the process has imported numpy (3-5 times faster for ``shift``),
    else in plain Python over the grid's rows, so that a process planning on a lattice from
    the disk cache need not import it; both are the same sums in the same order
    (``|dl| + |dr| + turns * gamma_rotate``, and the ``shift`` candidates' minimum), so the
    same floats (``tests/planning/test_heuristics.py``).
    """
    if "numpy" in sys.modules:
        return _numpy_table(lattice, goal_key, name, gamma_rotate_m)
    return _python_table(lattice, goal_key, name, gamma_rotate_m)


def _python_table(lattice: Lattice, goal_key: int, name: str, gamma_rotate_m: float) -> list[float]:
    gl, gr, gk = lattice.unpack(goal_key)
    step = lattice.step_m
    dl = [(gl - i) * step for i in range(lattice.n_left)]  # still to go, along the left finger
    dr = [(gr - i) * step for i in range(lattice.n_right)]
    out: list[float] = []
    if name == "paper":
        abs_dl, abs_dr = [abs(v) for v in dl], [abs(v) for v in dr]
        for k in range(4):
            need = (gk - k) % 4  # CCW quarter turns modulo a full turn
            turns = min(need, 4 - need) * gamma_rotate_m
            for a in abs_dl:
                out += [a + b + turns for b in abs_dr]
    elif name == "shift":
        for kk in range(4):
            rolls = [j for j in range(-3, 4) if not (j - (gk - kk)) % 4]
            candidates = [_roll_sequence(lattice, kk, j, gamma_rotate_m) for j in rolls]
            for a in dl:
                row = [math.inf] * len(dr)
                for sl, sr, cost in candidates:
                    left = abs(a - sl)
                    cand = [left + abs(b - sr) + cost for b in dr]
                    row = [h if h <= c else c for h, c in zip(row, cand)]
                out += row
    else:
        raise ValueError(f"unknown heuristic {name!r}; expected one of {HEURISTICS}")
    return out


def _numpy_table(lattice: Lattice, goal_key: int, name: str, gamma_rotate_m: float) -> list[float]:
    """:func:`heuristic_table` on numpy arrays."""
    gl, gr, gk = lattice.unpack(goal_key)
    step = lattice.step_m
    il = np.arange(lattice.n_left)[None, :, None]
    ir = np.arange(lattice.n_right)[None, None, :]
    k = np.arange(4)[:, None, None]
    dl = (gl - il) * step  # still to go, along the left finger
    dr = (gr - ir) * step
    need = (gk - k) % 4  # CCW quarter turns modulo a full turn
    if name == "paper":
        turns = np.minimum(need, 4 - need)
        h = np.abs(dl) + np.abs(dr) + turns * gamma_rotate_m
    elif name == "shift":
        h = np.full(np.broadcast_shapes(dl.shape, dr.shape, k.shape), np.inf)
        for kk in range(4):
            for j in range(-3, 4):
                if (j - (gk - kk)) % 4:
                    continue
                sl, sr, cost = _roll_sequence(lattice, kk, j, gamma_rotate_m)
                cand = np.abs(dl - sl) + np.abs(dr - sr) + cost
                h[kk] = np.minimum(h[kk], cand[0])
    else:
        raise ValueError(f"unknown heuristic {name!r}; expected one of {HEURISTICS}")
    return np.broadcast_to(h, (4, lattice.n_left, lattice.n_right)).ravel().tolist()


def _roll_sequence(lattice: Lattice, k: int, turns: int, gamma_rotate_m: float) -> tuple[float, float, float]:
    """Summed (shift d_L, shift d_R, cost) of ``turns`` signed quarter turns from label k,
    with the shifts as the lattice rounds them."""
    ccw = turns > 0
    sl = sr = cost = 0.0
    for _ in range(abs(turns)):
        di_left, di_right = lattice.roll_steps[ccw][k % 4]
        sl += di_left * lattice.step_m
        sr += di_right * lattice.step_m
        cost += lattice.roll_cost_m(gamma_rotate_m)
        k += 1 if ccw else -1
    return sl, sr, cost
