"""This tree against another (main's, exported): `vfopt.plan` repeated, refinement, or the marker edge refinement.

Measures, never asserts. Run from the repository root::

    git -C ../main archive HEAD | tar -x -C /tmp/main_tree      # once: the baseline's source
    .venv/bin/python benchmarks/versus.py /tmp/main_tree [--rounds 7] [--calls 40] [--solver wastar-smooth]
    .venv/bin/python benchmarks/versus.py /tmp/main_tree --what corners [--rounds 5]
    .venv/bin/python benchmarks/versus.py /tmp/main_tree --what refine [--rounds 7] [--calls 15]

``--what plan`` (the default):
Each round starts one interpreter per tree (this tree first, then the baseline), each
importing its own ``vfopt`` (the tree's directory first on ``sys.path``), planning the
problem a few times to warm up and then ``--calls`` times, timed with
``time.process_time`` (CPU, so that another process's time slice is not charged) and
``time.perf_counter`` (wall). Printed: each round's medians and the ratio this / baseline,
then the medians over the rounds, and the load average before and after. Both trees use
the same lattice disk cache, each its own file (the key includes the code).

``--what refine``: issue 11's refinement rows. Each round starts one interpreter per tree, as
``plan`` does; each refines the Fig. 4 wastar-smooth plan with the default ``CasadiRefiner``
(the NLP built: a first refine is not timed), then ``--calls`` times again ("built"), and warm
starts from that solution toward a goal 0.75 mm away (the same plan object each call: "warm";
a copy of it each call: "warm, new plan"). Printed per round: the medians of each, CPU and
wall, and the ratios this / baseline; then the medians over rounds, the iterations and
objectives (the same in both trees when the change is bit for bit), and the load average.

``--what corners``: ``vfopt.vision.detect.refine_corners`` of both trees in this process (the
baseline's module loaded from its file), on the detector's corners of seeded frames of the
simulated camera (noise 2, blur 0.7) and on those corners moved by 0.7 and 1.4 px of noise:
first whether both give the same corners and flags to the last bit, then the two called
alternately on each case, ``--rounds`` passes; the median time of each and the median of the
per-case ratios.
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


_REFINE_CHILD = """
import json, statistics, sys, time
from dataclasses import replace
tree, calls = sys.argv[1], int(sys.argv[2])
sys.path.insert(0, tree)
import vfopt
assert vfopt.__file__.startswith(tree), vfopt.__file__
from vfopt.model import FingerState
from vfopt.optimize.refine import CasadiRefiner
from vfopt.problem import Problem
fig4 = Problem(FingerState(0.070, 0.075, 3), FingerState(0.120, 0.120, 0), name="fig4")
near = replace(fig4, goal=FingerState(0.12075, 0.11925, 0))
plan, near_plan = vfopt.plan(fig4, "wastar-smooth"), vfopt.plan(near, "wastar-smooth")
refiner = CasadiRefiner()
first = refiner.refine(fig4, plan)
refiner.refine(near, near_plan, warm_start=first)  # builds the warm solver
out = {}
for name, call in (
    ("built", lambda: refiner.refine(fig4, plan)),
    ("warm", lambda: refiner.refine(near, near_plan, warm_start=first)),
    ("fresh", lambda: refiner.refine(near, replace(near_plan), warm_start=first)),
):
    call()
    cpu, wall = [], []
    for _ in range(calls):
        c, w = time.process_time(), time.perf_counter()
        result = call()
        cpu.append(time.process_time() - c)
        wall.append(time.perf_counter() - w)
    out[name] = [statistics.median(cpu), statistics.median(wall), result.stats.iterations, result.objective,
                 result.status.value]
print(json.dumps(out))
"""


def refine(baseline: Path, rounds: int, calls: int) -> None:
    """``--what refine``: the two trees' built and warm refinements, alternately in fresh interpreters."""
    def one(tree: Path) -> dict[str, list[float]]:
        out = subprocess.run([sys.executable, "-c", _REFINE_CHILD, str(tree), str(calls)],
                             capture_output=True, text=True, check=True, cwd="/")
        return dict(json.loads(out.stdout.strip().splitlines()[-1]))

    names = {"built": "built", "warm": "warm", "fresh": "warm, new plan"}
    print(f"refine Fig. 4 (wastar-smooth plan), {calls} calls a process; this tree {REPO} against {baseline}; "
          f"load average {os.getloadavg()[0]:.2f} on {os.cpu_count()} CPUs")
    print(f"{'round':>5}  " + "  ".join(f"{label + ' ms (this/base)':>30}" for label in names.values()))
    rows = []
    for i in range(rounds):
        mine, theirs = one(REPO), one(baseline)
        rows.append((mine, theirs))
        print(f"{i + 1:>5}  " + "  ".join(
            f"{mine[k][1] * 1e3:>9.2f} / {theirs[k][1] * 1e3:>6.2f} = {mine[k][1] / theirs[k][1]:5.2f}" for k in names))
    print("medians over rounds (wall; CPU in brackets), and the median of the per-round ratios:")
    for key, label in names.items():
        m = [statistics.median(r[s][key][j] for r in rows) for s in (0, 1) for j in (0, 1)]
        ratio = statistics.median(r[0][key][1] / r[1][key][1] for r in rows)
        cpu_ratio = statistics.median(r[0][key][0] / r[1][key][0] for r in rows)
        last, other = rows[-1][0][key], rows[-1][1][key]
        print(f"   {label:15s} this {m[1] * 1e3:7.2f} ms ({m[0] * 1e3:.2f}), baseline {m[3] * 1e3:7.2f} ms "
              f"({m[2] * 1e3:.2f}): wall ratio {ratio:.2f}, CPU ratio {cpu_ratio:.2f}; iterations {last[2]} / "
              f"{other[2]}, objective {last[3]:.10f} / {other[3]:.10f}, {last[4]} / {other[4]}")
    print(f"load average at the end {os.getloadavg()[0]:.2f}")


def _one(tree: Path, args: argparse.Namespace) -> tuple[float, float]:
    out = subprocess.run(
        [sys.executable, "-c", _CHILD, str(tree), args.solver, str(args.calls), args.params, str(args.problem)],
        capture_output=True, text=True, check=True, cwd="/",
    )
    cpu, wall = json.loads(out.stdout)
    return cpu, wall


def corners(baseline: Path, rounds: int) -> None:
    import importlib.util
    import time

    import numpy as np

    sys.path.insert(0, str(REPO / "benchmarks"))
    import vision as bench_vision  # the benchmark's frame helper

    from vfopt.model import KinematicModel, Mode
    from vfopt.model.state import FingerState
    from vfopt.vision import Camera, MarkerDetector, MarkerLayout
    from vfopt.vision import detect as mine

    spec = importlib.util.spec_from_file_location("baseline_detect", baseline / "vfopt" / "vision" / "detect.py")
    assert spec is not None and spec.loader is not None
    theirs = importlib.util.module_from_spec(spec)
    sys.modules[spec.name] = theirs  # dataclasses look their module up
    spec.loader.exec_module(theirs)
    model, camera, layout = KinematicModel(), Camera(), MarkerLayout()
    detector = MarkerDetector(camera, layout)
    rng = np.random.default_rng(3)
    cases = []
    while len(cases) < 150:
        state = FingerState(float(rng.uniform(0.07, 0.11)), float(rng.uniform(0.07, 0.11)), int(rng.integers(4)))
        if not model.is_feasible(state, Mode.SLIDE_RIGHT):
            continue
        image = bench_vision.frame(camera, layout, model, model.configuration(state, Mode.SLIDE_RIGHT),
                                   bench_vision.SIM_CAMERA, rng)
        found = detector.find(detector.grey(image))
        if found is None or len(found) < 2:
            continue
        start = np.stack([found[k] for k in (layout.reference_id, layout.object_id)])
        cases += [(image, start + rng.normal(0.0, 0.7 * j, start.shape)) for j in range(3)]
    same = all(
        np.array_equal(a[1], b[1]) and np.array_equal(a[0], b[0], equal_nan=True)
        for a, b in ((mine.refine_corners(im, c, layout.cells), theirs.refine_corners(im, c, layout.cells))
                     for im, c in cases)
    )
    print(f"refine_corners on {len(cases)} cases (two markers each): the same corners and flags: {same}")
    print(f"load average {os.getloadavg()[0]:.2f} on {os.cpu_count()} CPUs")
    times: tuple[list[float], list[float]] = ([], [])
    for _ in range(rounds):
        for image, start in cases:
            t0 = time.perf_counter()
            theirs.refine_corners(image, start, layout.cells)
            t1 = time.perf_counter()
            mine.refine_corners(image, start, layout.cells)
            times[0].append(t1 - t0)
            times[1].append(time.perf_counter() - t1)
    ratio = statistics.median(b / a for a, b in zip(*times))
    print(f"median ms: baseline {statistics.median(times[0]) * 1e3:.3f}, this tree "
          f"{statistics.median(times[1]) * 1e3:.3f}; median ratio this / baseline {ratio:.2f}")
    print(f"load average at the end {os.getloadavg()[0]:.2f}")


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("baseline", type=Path, help="the other source tree (a directory holding vfopt/)")
    parser.add_argument("--rounds", type=int, default=7, help="rounds, each tree once a round (default 7)")
    parser.add_argument("--calls", type=int, default=40, help="timed calls per interpreter (default 40)")
    parser.add_argument("--solver", default="wastar-smooth", help="solver (default wastar-smooth)")
    parser.add_argument("--params", default=None,
                        help='JSON parameters (default {"epsilon": 2, "beta": 0.1} for wastar-smooth, else {})')
    parser.add_argument("--problem", type=Path, default=REPO / "problems" / "fig4.toml", help="problem file")
    parser.add_argument("--what", choices=("plan", "refine", "corners"), default="plan",
                        help="what to compare (default plan)")
    args = parser.parse_args(argv)
    if args.what == "refine":
        refine(args.baseline.resolve(), args.rounds, args.calls if args.calls != 40 else 15)
        return 0
    if args.what == "corners":
        corners(args.baseline.resolve(), args.rounds)
        return 0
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
