"""Where a controller's switches, time and path go: before and after it first comes near the goal.

Run from the repository root::

    .venv/bin/python experiments/last_approach.py --pairs 30 --pair-seed 99848 --run-seed 36539
    .venv/bin/python experiments/last_approach.py --controllers replan,hybrid --within-mm 3 --json-out out/last.json

Each run of Table II task 3 (``experiments/table2.py``'s runs, the same seeds) is split at
the first sample whose true pose lies within ``--within-mm`` of the goal pose: the
switches, hand time and true path before that sample are the approach, the rest the last
approach (``vfopt/control/finish.py``: re-seat, slide onto the goal, again). The offline
plan's switches and path are printed next to them (the issue's targets compare with
those). Every switch after the split is a try at landing the sticking contact within the
goal's window; a reached run's last try succeeded, so the reached runs over the tries
after the split estimate one try's chance (runs that never got near count in neither).

The script measures and prints; it asserts nothing.
"""

from __future__ import annotations

import math
import statistics
import sys
from collections.abc import Sequence
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Any

sys.path.insert(0, str(Path(__file__).resolve().parent))
import table2  # the sibling script: its runs, seeds and problem sets

SERVO_CONTROLLERS = ("replan", "hybrid", "ibvs")


@dataclass(frozen=True, slots=True)
class Split:
    """One run cut where the true pose first came within the radius of the goal (``at`` None: it never did)."""

    case: int
    method: str
    status: str
    switches: int
    time_s: float
    path_m: float
    plan_switches: int | None
    plan_path_m: float | None
    at: tuple[int, float, float] | None  # (switches, time s, path m) before the cut


def split_run(samples: Any, goal: Any, within_m: float) -> tuple[tuple[int, float, float] | None, int, float, float]:
    """(the cut, or None; total switches, end time, true path) of a run's samples.

    Switches are counted as the run's metrics count them (:class:`vfopt.execution.SwitchCounter`);
    the path is the true pose's, summed sample to sample.
    """
    from vfopt.execution import SwitchCounter

    counter = SwitchCounter()
    path, previous, at = 0.0, None, None
    t_s = 0.0
    for s in samples:
        counter.add((s.friction_left, s.friction_right), s.moving)
        t_s = s.t_s
        pose = s.object_true
        if pose is None:
            continue
        if previous is not None:
            path += previous.distance_to(pose)
        previous = pose
        if at is None and pose.distance_to(goal) < within_m:
            at = (counter.switches, s.t_s, path)
    return at, counter.switches, t_s, path


def run_split(job: Any, within_m: float) -> Split:
    """Run ``job`` (keeping its samples) and split it."""
    from vfopt.execution import goal_pose

    out = table2.run_job(replace(job, keep=True))
    result = out.get("result")
    plan_sw = out.get("plan_switches")
    plan_path = out.get("plan_path_cm")
    if result is None:  # no plan, or the hand did not answer: nothing to split
        return Split(job.case, job.method, out["status"], 0, math.nan, math.nan, plan_sw, None, None)
    problem = table2.task_problem(job.path, job.case, job.pairs, job.pair_seed)
    at, _, _, _ = split_run(result.samples, goal_pose(problem), within_m)
    # the totals as table2.py reports them (the run's metrics: its time ends at the verdict, not the last sample)
    return Split(job.case, job.method, out["status"], int(out["switches"]), float(out["time_s"]),
                 float(out["path_cm"]) / 100.0, plan_sw, None if plan_path is None else plan_path / 100.0, at)


def summary(rows: list[Split], within_m: float) -> list[str]:
    """The per-controller lines: means over all runs, then before / after the cut over the runs that came near."""
    lines = []
    for method in dict.fromkeys(r.method for r in rows):
        mine = [r for r in rows if r.method == method]
        near = [r for r in mine if r.at is not None]
        reached = [r for r in near if r.status == "reached"]

        def mean(values: Sequence[float]) -> float:
            return statistics.fmean(values) if values else math.nan

        lines.append(f"{method}: {len(mine)} runs, {sum(r.status == 'reached' for r in mine)} reached; "
                     f"{mean([r.switches for r in mine]):.1f} switches, {mean([r.time_s for r in mine]):.1f} s, "
                     f"{mean([r.path_m for r in mine]) * 100:.1f} cm")
        plans = [r for r in mine if r.plan_switches is not None and r.plan_path_m is not None]
        if plans:
            lines.append(f"  offline plan: {mean([float(r.plan_switches or 0) for r in plans]):.2f} switches, "
                         f"{mean([r.plan_path_m or 0.0 for r in plans]) * 100:.1f} cm")
        if not near:
            lines.append(f"  no run came within {within_m * 1000:g} mm of the goal")
            continue
        before = [r.at for r in near if r.at is not None]
        after_sw = [r.switches - b[0] for r, b in zip(near, before, strict=True)]
        lines.append(f"  {len(near)} came within {within_m * 1000:g} mm; before: "
                     f"{mean([b[0] for b in before]):.1f} switches, {mean([b[1] for b in before]):.1f} s, "
                     f"{mean([b[2] for b in before]) * 100:.1f} cm; after: {mean(after_sw):.1f} switches "
                     f"(median {statistics.median(after_sw):g}), "
                     f"{mean([r.time_s - b[1] for r, b in zip(near, before, strict=True)]):.1f} s, "
                     f"{mean([r.path_m - b[2] for r, b in zip(near, before, strict=True)]) * 100:.1f} cm")
        tries = sum(after_sw)
        if tries:
            lines.append(f"  one try's chance (reached of them / their switches after): "
                         f"{len(reached)} / {tries} = {len(reached) / tries:.2f}")
    return lines


def main(argv: list[str] | None = None) -> int:
    from vfopt.commands.options import ArgumentParser, Integer, Number, OutputPath

    parser = ArgumentParser(prog="last_approach.py", description=__doc__.split("\n\n")[0])
    parser.add_argument("--pairs", type=Integer(1), default=30, help="task 3 pairs (default 30)")
    parser.add_argument("--pair-seed", type=Integer(0), help="seed of a fresh pair set (as table2.py's)")
    parser.add_argument("--run-seed", type=Integer(0), default=0, help="added to every run's seed (default 0)")
    parser.add_argument("--faults", default="hardware", help="the fault set (default hardware)")
    parser.add_argument("--controllers", default="replan",
                        help=f"comma-separated among {', '.join(SERVO_CONTROLLERS)} (default replan)")
    parser.add_argument("--within-mm", type=Number(0.0, exclusive=True, unit="mm"), default=3.0,
                        help="the cut: the first true pose this close to the goal (default 3 mm)")
    parser.add_argument("--jobs", type=Integer(1), default=1, help="worker processes (default 1)")
    parser.add_argument("--json-out", metavar="FILE", type=OutputPath((".json",)), help="every run's split")
    try:
        args = parser.parse_args(argv)
    except SystemExit as exc:
        return int(exc.code or 0)
    methods = tuple(c.strip() for c in args.controllers.split(",") if c.strip())
    if not methods or any(m not in SERVO_CONTROLLERS for m in methods):
        return _bad_input(f"expected --controllers among {', '.join(SERVO_CONTROLLERS)}, found {args.controllers!r}")
    from vfopt.errors import ConfigError
    from vfopt.sim.faults import fault_preset

    try:
        fault_preset(args.faults)
    except ConfigError as exc:
        return _bad_input(str(exc))
    from functools import partial

    from vfopt.bench.runner import progress_bar

    todo = table2.jobs(faults=args.faults, pairs=args.pairs, pair_seed=args.pair_seed, run_seed=args.run_seed,
                       fig5=False, tasks=(3,), methods=methods)
    within_m = args.within_mm / 1000.0
    bar = progress_bar(len(todo))
    rows: list[Split] = []
    if args.jobs == 1:
        for job in todo:
            rows.append(run_split(job, within_m))
            bar(1)
    else:
        from concurrent.futures import ProcessPoolExecutor

        with ProcessPoolExecutor(args.jobs) as pool:
            for row in pool.map(partial(run_split, within_m=within_m), todo):
                rows.append(row)
                bar(1)
    bar(None)
    pair_seed = "of the file" if args.pair_seed is None else args.pair_seed + 2
    seeds = f"pair seed {pair_seed}, run seeds {args.run_seed} + 300 + pair"
    print(f"Table II task 3, {args.faults} faults, {args.pairs} pairs ({seeds})")
    print("\n".join(summary(rows, within_m)))
    if args.json_out is not None:  # each run's split; "at": the switches, time (s) and path (m) before the cut
        from vfopt.schemas import experiment_json, write_json_file

        write_json_file(args.json_out, experiment_json("last_approach", args, rows, within_m=within_m))
    return 0


def _bad_input(message: str) -> int:
    print(f"last_approach.py: error: {message}", file=sys.stderr)
    return 2


if __name__ == "__main__":
    from vfopt.cli import run_script

    raise SystemExit(run_script(main))
