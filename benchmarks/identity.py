"""Closed-loop runs of this tree against a baseline tree: the same decisions, bit for bit. Checks, never times.

Run from the repository root::

    git -C /work/main archive HEAD | tar -x -C /tmp/baseline     # or any other commit's tree
    .venv/bin/python benchmarks/identity.py --baseline /tmp/baseline [--tasks 1,3] [--pairs 2]

A speed-up of the decision's hot paths (:mod:`vfopt.model.kinematics`, :mod:`vfopt.control.slides`,
the detector) must not change a single motion. Each tree runs the same Table II jobs
(``experiments/table2.py``'s own ``jobs`` and ``run_job``: the rendered camera, ArUco detection, the
fault sets asked for) in its own process, with the tree first on ``sys.path``, and prints one
fingerprint per run: status, message, final error, time, path, switches, loop steps, frames,
detections, and a SHA-256 over every sample's time, friction commands, encoder angles and
measured pose (``float.hex``, so equal means the same doubles). The two lists must be equal line
by line; the script prints each run that differs and exits 1 if any does.

Replan's planner keeps a time budget, so a much slower or faster machine could in principle
let it stop elsewhere; both trees run here, one after the other, on the same machine.
"""

from __future__ import annotations

import argparse
import hashlib
import json
import os
import subprocess
import sys
import time
from pathlib import Path
from typing import Any

REPO = Path(__file__).resolve().parent.parent


def _hex(value: float | None) -> str:
    return "-" if value is None else float(value).hex()


def fingerprint(result: Any) -> str:
    """A SHA-256 over the samples: what the hand did and what the camera said, as exact doubles."""
    digest = hashlib.sha256()
    for s in result.samples:
        pose = s.object_measured
        fields = [_hex(s.t_s), str(s.friction_left), str(s.friction_right), _hex(s.theta_left_rad),
                  _hex(s.theta_right_rad), str(s.moving)]
        fields += ["-"] if pose is None else [_hex(pose.x_m), _hex(pose.y_m), _hex(pose.yaw_rad)]
        digest.update(("|".join(fields) + "\n").encode())
    return digest.hexdigest()[:16]


def child(tree: Path, tasks: tuple[int, ...], pairs: int, faults: tuple[str, ...], controllers: tuple[str, ...],
          run_seed: int) -> None:
    """In a process with ``tree`` first on sys.path: one JSON line per run on stdout."""
    sys.path.insert(0, str(tree))
    sys.path.insert(0, str(tree / "experiments"))
    import dataclasses

    import table2  # experiments/table2.py of that tree

    import vfopt

    assert Path(vfopt.__file__).resolve().is_relative_to(tree.resolve()), vfopt.__file__
    for fault in faults:
        for job in table2.jobs(faults=fault, pairs=pairs, tasks=tasks, methods=controllers, fig5=False,
                               run_seed=run_seed):
            row = table2.run_job(dataclasses.replace(job, keep=True))
            result = row.get("result")
            line = {"run": f"{fault} task {job.task} pair {job.case} {job.method}", "status": row["status"],
                    "message": row.get("message", ""), "error_cm": _hex(row["error_cm"]),
                    "time_s": _hex(row["time_s"]), "path_cm": _hex(row["path_cm"]),
                    "switches": row["switches"], "steps": row.get("steps"),
                    "samples": None if result is None else fingerprint(result),
                    "frames": None if result is None else result.stats.frames,
                    "detections": None if result is None else result.stats.detections,
                    "decision_p95_ms": row.get("decision_p95_ms")}
            print(json.dumps(line), flush=True)


def runs_of(tree: Path, args: argparse.Namespace) -> tuple[list[dict[str, Any]], float]:
    started = time.perf_counter()
    cmd = [sys.executable, str(Path(__file__).resolve()), "--child", str(tree), "--tasks", args.tasks,
           "--pairs", str(args.pairs), "--faults", args.faults, "--controllers", args.controllers,
           "--run-seed", str(args.run_seed)]
    env = {**os.environ, "PYTHONPATH": str(tree)}
    out = subprocess.run(cmd, check=True, capture_output=True, text=True, env=env, cwd=tree).stdout
    return [json.loads(line) for line in out.splitlines() if line.startswith("{")], time.perf_counter() - started


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--baseline", type=Path, help="the tree to compare with (a git archive's root)")
    parser.add_argument("--tasks", default="1,3", help="Table II tasks (default 1,3)")
    parser.add_argument("--pairs", type=int, default=2, help="pairs per task (default 2)")
    parser.add_argument("--faults", default="hardware,default", help="fault sets (default hardware,default)")
    parser.add_argument("--controllers", default="hybrid,replan,ibvs", help="table rows (default hybrid,replan,ibvs)")
    parser.add_argument("--run-seed", type=int, default=0, help="added to every run's seed (default 0)")
    parser.add_argument("--child", type=Path, help=argparse.SUPPRESS)
    args = parser.parse_args(argv)
    tasks = tuple(int(t) for t in args.tasks.split(","))
    if args.child is not None:
        child(args.child, tasks, args.pairs, tuple(args.faults.split(",")), tuple(args.controllers.split(",")),
              args.run_seed)
        return 0
    if args.baseline is None:
        parser.error("--baseline is required")
    load = os.getloadavg()
    print(f"load average {load[0]:.2f} {load[1]:.2f} {load[2]:.2f}")
    base, base_s = runs_of(args.baseline, args)
    this, this_s = runs_of(REPO, args)
    keys = ("status", "message", "error_cm", "time_s", "path_cm", "switches", "steps", "samples", "frames",
            "detections")
    differ = 0
    for a, b in zip(base, this):
        same = all(a[k] == b[k] for k in keys) and a["run"] == b["run"]
        differ += not same
        print(f"{'same  ' if same else 'DIFFER'} {b['run']:40} {b['status']:12} steps {b['steps']}"
              f"  samples {b['samples']}  detection + decision p95 {a['decision_p95_ms']:.2f}"
              f" -> {b['decision_p95_ms']:.2f} ms")
        if not same:
            for k in keys:
                if a[k] != b[k]:
                    print(f"       {k}: {a[k]!r} -> {b[k]!r}")
    if len(base) != len(this):
        differ += 1
        print(f"DIFFER the baseline made {len(base)} runs, this tree {len(this)}")
    print(f"{len(this) - differ} of {len(this)} runs identical (baseline {base_s:.0f} s, this tree {this_s:.0f} s)")
    return 1 if differ else 0


if __name__ == "__main__":
    raise SystemExit(main())
