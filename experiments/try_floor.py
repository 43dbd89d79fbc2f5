"""The last approach's floor: how often one re-seat can land the object where a slide reaches the goal.

Run from the repository root::

    .venv/bin/python experiments/try_floor.py --pairs 30 --pair-seed 99848
    .venv/bin/python experiments/try_floor.py --draws 4000 --accept-mm 0.5,1 --json-out out/floor.json

Near the goal every switch of the last approach (``vfopt/control/finish.py``) is a try: a
re-seat onto the other chain y, then a slide along y onto the goal. A slide along y keeps
y's sticking contact where the re-seat put it, so the pose it reaches misses the goal by
about as much as that contact missed the goal state's. Under ``--faults hardware`` the
plant re-seats each contact N(0, ``reseat_std_m``) = 2 mm off the state the model predicts
(``vfopt/sim/plant.py``), whatever the controller does.

For each goal of Table II task 3 (``experiments/table2.py``'s pairs; the true 2.5 cm cube,
the model exact), and each chain y the goal has a finger state G_y on: the object sits on
the other chain at G_y's contacts (a perfect aim: the re-seat the model predicts lands on
G_y itself), the plant's re-seat noise is drawn ``--draws`` times, and each landing's
nearest slide end along y (every 0.1 mm of the whole travel, then every 5 um, where the chain closes and
the contacts stay on the pads) gives the miss. A try succeeds where the miss is within the
acceptance radius (the servo stops at half the problem's 1 mm position tolerance, 0.5 mm).

With a try's chance p, the tries a last approach needs are geometric with mean 1 / p;
the offline plan's last switch is the first try, so a controller that re-seats to finish
needs about 1 / p - 1 switches more than the plan even with a perfect aim, no slip and an
exact camera. The script measures and prints; it asserts nothing.
"""

from __future__ import annotations

import math
import sys
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
import table2  # the sibling script: its problem sets and seeds

STEP_M = 0.0001
"""The slide ends searched: every 0.1 mm of the finger travel ..."""
FINE_M = np.linspace(-0.0001, 0.0001, 41)
"""... then every 5 um within 0.1 mm of the nearest."""


@dataclass(frozen=True, slots=True)
class Goal:
    """One goal's misses: the pair, the chain re-seated onto, and the miss of each draw (m; inf: no landing)."""

    case: int
    chain: str
    misses: tuple[float, ...]


def goal_misses(problem: Any, draws: int, std_m: float,
                rng: np.random.Generator) -> list[tuple[str, tuple[float, ...]]]:
    """(the chain, the misses of ``draws`` perfectly aimed tries onto it), for each chain the goal of ``problem``
    has a state on."""
    from vfopt.errors import InfeasibleStateError
    from vfopt.execution import goal_pose
    from vfopt.model import SLIDING_MODES, Mode, kinematics

    model = problem.true_model
    hand = model.hand
    pose = goal_pose(problem)
    travel = np.arange(hand.travel_min_m, hand.travel_max_m + STEP_M / 2, STEP_M)
    out = []
    for y in SLIDING_MODES:
        x = SLIDING_MODES[1] if y is SLIDING_MODES[0] else SLIDING_MODES[0]
        try:
            g_y = model.state_from_position(pose.x_m, pose.y_m, problem.goal.quarter_turns, y)
        except InfeasibleStateError:
            continue
        if not (model.is_feasible(g_y, y) and model.is_feasible(g_y, x)):
            continue  # no state on y, or the aim itself cannot sit on the other chain
        shift = rng.normal(0.0, std_m, (draws, 2))
        dl0, dr0 = g_y.d_left_m + shift[:, 0], g_y.d_right_m + shift[:, 1]
        lands = np.asarray(kinematics.chain(hand, model.obj, y, dl0, dr0, g_y.quarter_turns).closes, dtype=bool)
        # (where the noisy landing does not close the plant lands it where the model says: counted as a miss)
        stick = (dl0 if y is Mode.SLIDE_RIGHT else dr0)[:, None]
        coarse = _nearest(model, y, g_y.quarter_turns, pose, stick, travel[None, :])
        fine = _nearest(model, y, g_y.quarter_turns, pose, stick, coarse[1][:, None] + FINE_M[None, :])
        miss = np.minimum(coarse[0], fine[0])
        misses = np.where(lands, miss, np.inf).tolist()
        out.append((y.value, tuple(misses)))
    return out


def _nearest(model: Any, chain: Any, quarter_turns: int, pose: Any, stick: np.ndarray,
             slide: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Per row: the least distance to ``pose`` over the slide ends ``slide`` along ``chain`` with the
    sticking contact at ``stick`` (inf where none is feasible), and the sliding coordinate there."""
    from vfopt.model import Mode, kinematics

    stick, slide = np.broadcast_arrays(stick, slide)
    dl, dr = (stick, slide) if chain is Mode.SLIDE_RIGHT else (slide, stick)
    ends = kinematics.chain(model.hand, model.obj, chain, dl, dr, quarter_turns)
    ok = kinematics.feasible(model.hand, ends, dl, dr)
    miss = np.where(ok, np.hypot(ends.x - pose.x_m, ends.y - pose.y_m), np.inf)
    best = np.argmin(miss, axis=1)
    rows = np.arange(miss.shape[0])
    return miss[rows, best], slide[rows, best]


def chance(goals: list[Goal], accept_m: float) -> float:
    """The share of all tries whose miss is within ``accept_m``."""
    misses = np.concatenate([np.asarray(g.misses) for g in goals])
    return float(np.mean(misses <= accept_m)) if misses.size else math.nan


def main(argv: list[str] | None = None) -> int:
    from vfopt.commands.options import ArgumentParser, Integer, OutputPath

    parser = ArgumentParser(prog="try_floor.py", description=__doc__.split("\n\n")[0])
    parser.add_argument("--pairs", type=Integer(1), default=30, help="task 3 pairs (default 30)")
    parser.add_argument("--pair-seed", type=Integer(0), help="seed of a fresh pair set (as table2.py's)")
    parser.add_argument("--draws", type=Integer(1), default=2000,
                        help="re-seats drawn per goal and chain (default 2000)")
    parser.add_argument("--seed", type=Integer(0), default=0, help="seed of the draws (default 0)")
    parser.add_argument("--accept-mm", type=_radii, default=_radii("0.3,0.5,0.7,1"),
                        help="comma-separated acceptance radii in mm (default 0.3,0.5,0.7,1)")
    parser.add_argument("--json-out", metavar="FILE", type=OutputPath((".json",)), help="every goal's misses")
    try:
        args = parser.parse_args(argv)
    except SystemExit as exc:
        return int(exc.code or 0)
    radii = args.accept_mm
    from vfopt.sim.faults import Faults

    std_m = Faults.hardware().reseat_std_m
    rng = np.random.default_rng(args.seed)
    path = table2.TASKS[2][2]
    goals: list[Goal] = []
    for case in range(args.pairs):
        problem = table2.task_problem(path, case, args.pairs, args.pair_seed)
        goals += [Goal(case, chain, misses) for chain, misses in goal_misses(problem, args.draws, std_m, rng)]
    pair_seed = "of the file" if args.pair_seed is None else args.pair_seed + 2
    print(f"Table II task 3, {args.pairs} goals (pair seed {pair_seed}), {len(goals)} goal chains, "
          f"{args.draws} re-seats each, {std_m * 1000:g} mm re-seat spread, perfect aim")
    for r in radii:
        p = chance(goals, r)
        tries = 1.0 / p if p > 0 else math.inf
        print(f"  accept within {r * 1000:g} mm: a try's chance {p:.3f}, tries needed {tries:.1f} on average "
              f"(the plan's switches + {tries - 1.0:.1f})")
    if args.json_out is not None:
        from vfopt.schemas import experiment_json, write_json_file

        rows = [{"case": g.case, "chain": g.chain, "misses_m": [m if math.isfinite(m) else None for m in g.misses]}
                for g in goals]
        write_json_file(args.json_out, experiment_json("try_floor", args, rows, reseat_std_m=std_m,
                                                       chances={f"{r * 1000:g}": chance(goals, r) for r in radii}))
    return 0


def _radii(text: str) -> tuple[float, ...]:
    """``--accept-mm``: comma-separated radii > 0 in mm, as metres."""
    import argparse

    try:
        radii = tuple(float(part) / 1000.0 for part in text.split(","))
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected numbers in mm, found {text!r}") from None
    if any(not (math.isfinite(r) and r > 0) for r in radii):
        raise argparse.ArgumentTypeError(f"expected radii > 0 mm, found {text!r}")
    return radii


if __name__ == "__main__":
    from vfopt.cli import run_script

    raise SystemExit(run_script(main))
