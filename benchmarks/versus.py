"""This tree against another (main's, exported): `vfopt.plan` repeated, in fresh interpreters, round by round.

Measures, never asserts. Run from the repository root::

    git -C ../main archive HEAD | tar -x -C /tmp/main_tree      # once: the baseline's source
    .venv/bin/python benchmarks/versus.py /tmp/main_tree [--rounds 7] [--calls 40] [--solver wastar-smooth]

Each round starts one interpreter per tree (this tree first, then the baseline), each
importing its own ``vfopt`` (the tree's directory first on ``sys.path``), planning the
problem a few times to warm up and then ``--calls`` times, timed with
``time.process_time`` (CPU, so that another process's time slice is not charged) and
``time.perf_counter`` (wall). Printed: each round's medians and the ratio this / baseline,
then the medians over the rounds, and the load average before and after. Both trees use
the same lattice disk cache, each its own file (the key includes the code).
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import subprocess
import sys
from pathlib import Path

REPO = Path(__file__).resolve().parent.parent

_CHILD = """
import json, statistics, sys, time
tree, solver, calls, params, problem = sys.argv[1], sys.argv[2], int(sys.argv[3]), json.loads(sys.argv[4]), sys.argv[5]
sys.path.insert(0, tree)
import vfopt
from vfopt.problem import load_problem
assert vfopt.__file__.startswith(tree), vfopt.__file__
p = load_problem(problem)
for _ in range(5):
    vfopt.plan(p, solver, **params)
cpu, wall = [], []
for _ in range(calls):
    c, w = time.process_time(), time.perf_counter()
    vfopt.plan(p, solver, **params)
    cpu.append(time.process_time() - c)
    wall.append(time.perf_counter() - w)
print(json.dumps([statistics.median(cpu), statistics.median(wall)]))
"""


def _one(tree: Path, args: argparse.Namespace) -> tuple[float, float]:
    out = subprocess.run(
        [sys.executable, "-c", _CHILD, str(tree), args.solver, str(args.calls), args.params, str(args.problem)],
        capture_output=True, text=True, check=True, cwd="/",
    )
    cpu, wall = json.loads(out.stdout)
    return cpu, wall


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("baseline", type=Path, help="the other source tree (a directory holding vfopt/)")
    parser.add_argument("--rounds", type=int, default=7, help="rounds, each tree once a round (default 7)")
    parser.add_argument("--calls", type=int, default=40, help="timed calls per interpreter (default 40)")
    parser.add_argument("--solver", default="wastar-smooth", help="solver (default wastar-smooth)")
    parser.add_argument("--params", default=None,
                        help='JSON parameters (default {"epsilon": 2, "beta": 0.1} for wastar-smooth, else {})')
    parser.add_argument("--problem", type=Path, default=REPO / "problems" / "fig4.toml", help="problem file")
    args = parser.parse_args(argv)
    if args.params is None:
        args.params = json.dumps({"epsilon": 2.0, "beta": 0.1} if args.solver == "wastar-smooth" else {})
    args.problem = args.problem.resolve()
    print(f"vfopt.plan({args.problem.name}, {args.solver!r}, **{args.params}) repeated {args.calls} times a process")
    print(f"this tree {REPO} against {args.baseline}; load average {os.getloadavg()[0]:.2f} on {os.cpu_count()} CPUs")
    print(f"{'round':>5}  {'this cpu ms':>11}  {'base cpu ms':>11}  {'cpu ratio':>9}  {'this wall':>9}  "
          f"{'base wall':>9}  {'wall ratio':>10}")
    rows = []
    for i in range(args.rounds):
        mine, theirs = _one(REPO, args), _one(args.baseline.resolve(), args)
        rows.append((*mine, *theirs))
        print(f"{i + 1:>5}  {mine[0] * 1e3:>11.3f}  {theirs[0] * 1e3:>11.3f}  {mine[0] / theirs[0]:>9.2f}  "
              f"{mine[1] * 1e3:>9.3f}  {theirs[1] * 1e3:>9.3f}  {mine[1] / theirs[1]:>10.2f}")
    med = [statistics.median(r[j] for r in rows) for j in range(4)]
    cpu_ratio = statistics.median(r[0] / r[2] for r in rows)
    wall_ratio = statistics.median(r[1] / r[3] for r in rows)
    print(f"{'median':>5}  {med[0] * 1e3:>11.3f}  {med[2] * 1e3:>11.3f}  {cpu_ratio:>9.2f}  "
          f"{med[1] * 1e3:>9.3f}  {med[3] * 1e3:>9.3f}  {wall_ratio:>10.2f}")
    print(f"load average at the end {os.getloadavg()[0]:.2f}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
