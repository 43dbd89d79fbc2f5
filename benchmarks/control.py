"""Execution benchmark: controller steps, detection, rendering, the plant. Measures, never asserts.

Run from the repository root::

    .venv/bin/python benchmarks/control.py [--repeats 15] [--frames 60]
    .venv/bin/python benchmarks/control.py --sections 5 --baseline /tmp/main_tree [--pairs 3] [--rounds 3]

1. Controller step: the issue's budget is 1 ms per step, so that the loop runs at the
   camera's 30 frames/s with room to spare. Each method (IBVS, hybrid, feedforward) runs
   Fig. 5 and the 15 Table II problems on the simulator (rendered camera, ArUco
   detection); every (state, feedback) the controller saw is kept, and each step is then
   timed again ``--repeats`` times with the garbage collector off (median of the repeats).
   "decision" steps are those that take a fresh measurement and choose the next move (the
   IBVS law, the slide selection); the others only advance a motion or wait for a frame.
2. Detection of one 640x480 frame (noise 2, blur 0.7, as the simulator renders them) with
   :class:`vfopt.vision.detect.MarkerDetector`, and the rendering itself, over ``--frames``
   frames of configurations along a run (the issue's budget for detection: 2 ms).
3. One plant step (1/30 s) of :class:`vfopt.sim.SimHand` without a camera.
4. The one-state kinematics (``kinematics.chain`` of two scalars, in ``math``) against the
   numpy path it replaced, in this process: one call, and hybrid's recorded decision steps
   under ``--faults hardware`` (Table II task 3) timed with the fast paths on, with chains of
   a few states (up to ``kinematics.SMALL_CHAIN``) through numpy, with the slip budget of
   every candidate slide computed at once (``slides.LAZY_BUDGET`` off), with the servo's
   state copied by ``dataclasses.replace`` (``frozen.FAST_REPLACE`` off), and with all of
   these (:func:`slow_decisions`, the baseline): median and p95 of the steps. Since session 7
   :func:`~vfopt.control.slides.chains_at` and the slip budget's start run in ``math`` without
   these switches (``kinematics.chain_floats``), so the baseline is no longer the whole old
   path: section 5 compares with an old tree itself.

5. With ``--baseline TREE`` (a ``git archive`` of another commit, e.g. main's): hybrid, IBVS and
   replan on ``--pairs`` Table II task 3 pairs under ``--faults hardware`` (experiments/table2.py's
   jobs and seeds), recorded and each decision step timed again as in section 1, in this tree and
   in TREE, each in a process of its own (``--tree``), alternately for ``--rounds`` rounds: median
   and p95 of the decision steps, medians over the rounds, and this tree / TREE ratios. The runs
   are the same in both trees (benchmarks/identity.py checks that), so the same steps are timed.

Times are ``time.perf_counter`` wall times in this process; the first line prints the load
average, since other processes on the machine inflate single times.
"""

from __future__ import annotations

import argparse
import contextlib
import gc
import os
import statistics
import sys
import time
from collections.abc import Callable, Iterator
from pathlib import Path
from typing import Any

REPO = Path(__file__).resolve().parent.parent
TREE = Path(sys.argv[sys.argv.index("--tree") + 1]).resolve() if "--tree" in sys.argv[:-1] else REPO
"""The tree whose vfopt runs: this one, or ``--tree DIR``'s (section 5's baseline processes)."""
if str(TREE) not in sys.path or TREE != REPO:  # run as a script from anywhere, without installing
    sys.path.insert(0, str(TREE))

import numpy as np  # noqa: E402

from vfopt.backends import SAFE, Command  # noqa: E402
from vfopt.control import make_controller  # noqa: E402
from vfopt.control.base import Feedback  # noqa: E402
from vfopt.control.slides import clear_measurement_caches  # noqa: E402
from vfopt.execution import run  # noqa: E402
from vfopt.planning.registry import REGISTRY  # noqa: E402
from vfopt.problem import Problem, load_problem, load_problems  # noqa: E402
from vfopt.sim import CameraSettings, Faults, SimHand  # noqa: E402


class Recorder:
    """Wraps a controller and keeps every (state, feedback) it is stepped with."""

    def __init__(self, controller: Any) -> None:
        self.controller = controller
        self.name = controller.name
        self.calls: list[tuple[Any, Feedback, bool]] = []

    def start(self, feedback: Feedback) -> Any:
        return self.controller.start(feedback)

    def step(self, state: Any, feedback: Feedback) -> Any:
        out = self.controller.step(state, feedback)
        decided = _iteration(out.state) != _iteration(state)
        self.calls.append((state, feedback, decided))
        return out


def _iteration(state: Any) -> int:
    """The servo's iteration count of a controller state (replan's is its servo's)."""
    return int(getattr(state, "iteration", getattr(getattr(state, "servo", None), "iteration", 0)))


def time_steps(recorder: Recorder, repeats: int) -> tuple[list[float], list[float]]:
    """Median times of every recorded step, split into (decision steps, the others)."""
    decisions, others = [], []
    gc.disable()
    try:
        for state, feedback, decided in recorder.calls:
            samples = []
            for _ in range(repeats):
                clear_measurement_caches()  # each repeat as cold as the step was in the run
                started = time.perf_counter()
                recorder.controller.step(state, feedback)
                samples.append(time.perf_counter() - started)
            (decisions if decided else others).append(statistics.median(samples))
    finally:
        gc.enable()
    return decisions, others


def describe(times: list[float]) -> str:
    if not times:
        return "none"
    a = np.array(times) * 1e3
    return (f"n {len(a):5d}  median {np.median(a):6.3f} ms  p95 {np.percentile(a, 95):6.3f} ms  "
            f"max {a.max():6.3f} ms")


def controller_section(problems: list[Problem], repeats: int) -> None:
    print("1. Controller step (median of repeats per recorded step)")
    planner = REGISTRY.create("wastar-smooth", epsilon=2.0, beta=0.1)
    for method in ("ibvs", "hybrid", "feedforward"):
        decisions: list[float] = []
        others: list[float] = []
        for i, problem in enumerate(problems):
            plan = None if method == "ibvs" else planner.solve(problem)
            recorder = Recorder(make_controller(method, problem, plan=plan))
            run(recorder, SimHand(problem, Faults(), CameraSettings()), problem, seed=10 + i)
            d, o = time_steps(recorder, repeats)
            decisions += d
            others += o
        print(f"   {method:12} decision steps  {describe(decisions)}")
        print(f"   {'':12} other steps     {describe(others)}")


def vision_section(problem: Problem, frames: int) -> None:
    from vfopt.vision import Camera, MarkerDetector, MarkerLayout, RenderOptions, render

    print(f"2. Vision, {frames} frames of a Fig. 5 run (640x480, noise 2, blur 0.7)")
    plan = REGISTRY.create("wastar-smooth", epsilon=2.0, beta=0.1).solve(problem)
    configs = [w.configuration for w in plan.waypoints]
    picks = [configs[i] for i in np.linspace(0, len(configs) - 1, frames).round().astype(int)]
    camera, layout = Camera(), MarkerLayout()
    options = RenderOptions(noise_std=2.0, blur_px=0.7)
    detector = MarkerDetector(camera, layout)
    rng = np.random.default_rng(0)
    images, render_times, detect_times, errors = [], [], [], []
    for c in picks:
        started = time.perf_counter()
        image = render(camera, layout, problem.true_model.hand, problem.true_model.obj, c.theta_left_rad,
                       c.theta_right_rad, c.object, options, rng)
        render_times.append(time.perf_counter() - started)
        images.append(image)
    for image, c in zip(images, picks):
        started = time.perf_counter()
        found = detector.detect(image)
        detect_times.append(time.perf_counter() - started)
        if found is not None:
            errors.append(found.pose.distance_to(c.object))
    print(f"   render   {describe(render_times)}")
    print(f"   detect   {describe(detect_times)}")
    if errors:
        print(f"   detected {len(errors)} of {len(picks)}; position error median {np.median(errors) * 1e3:.3f} mm, "
              f"max {max(errors) * 1e3:.3f} mm")


def plant_section(problem: Problem, steps: int = 600) -> None:
    print("3. Plant step (1/30 s, no camera)")
    times = []
    with SimHand(problem, Faults()) as hand:
        hand.reset(0)
        for _ in range(steps):
            started = time.perf_counter()
            hand.step(SAFE if len(times) % 2 else Command(), 1 / 30)
            times.append(time.perf_counter() - started)
    print(f"   step     {describe(times)}")


@contextlib.contextmanager
def numpy_chain() -> Iterator[None]:
    """Within: one-state chains take the numpy path (the baseline of section 4)."""
    from vfopt.model import kinematics

    fast = kinematics._scalar_chain

    def through_numpy(hand: Any, obj: Any, mode: Any, d_left: float, d_right: float, k: int) -> Any:
        return kinematics.chain(hand, obj, mode, np.asarray(d_left), np.asarray(d_right), k)

    kinematics._scalar_chain = through_numpy  # type: ignore[assignment]
    try:
        with numpy_small_chains():  # or the one state's 0-d arrays would take the loop in math
            yield
    finally:
        kinematics._scalar_chain = fast


@contextlib.contextmanager
def _switched(module: Any, name: str, value: Any) -> Iterator[None]:
    """Within: ``module.name`` is ``value`` (a fast path's switch), as it was after."""
    old = getattr(module, name)
    setattr(module, name, value)
    try:
        yield
    finally:
        setattr(module, name, old)


def numpy_small_chains() -> contextlib.AbstractContextManager[None]:
    """Within: chains of a few states take numpy's path, not the loop in ``math``."""
    from vfopt.model import kinematics

    return _switched(kinematics, "SMALL_CHAIN", -1)


def budget_at_once() -> contextlib.AbstractContextManager[None]:
    """Within: the slip budget of every candidate slide is computed, not the first one's alone."""
    from vfopt.control import slides

    return _switched(slides, "LAZY_BUDGET", False)


def dataclass_replace() -> contextlib.AbstractContextManager[None]:
    """Within: the servo's state is copied by :func:`dataclasses.replace`, not by :func:`vfopt.frozen.replace`."""
    from vfopt import frozen

    return _switched(frozen, "FAST_REPLACE", False)


@contextlib.contextmanager
def slow_decisions() -> Iterator[None]:
    """Within: every fast path of the decision step off (the baseline of section 4)."""
    with numpy_chain(), budget_at_once(), dataclass_replace():
        yield


def chain_section(repeats: int, rounds: int = 3) -> None:
    from vfopt.model import Mode, kinematics
    from vfopt.model.geometry import REFERENCE_HAND, REFERENCE_OBJECT

    print("4. One-state kinematics: math path / numpy path, same process")
    calls = 2000
    for name, mode in (("slide_left", Mode.SLIDE_LEFT), ("slide_right", Mode.SLIDE_RIGHT)):
        ratios = []
        for _ in range(rounds):
            times = []
            for patched in (False, True):
                with numpy_chain() if patched else contextlib.nullcontext():
                    started = time.perf_counter()
                    for i in range(calls):
                        kinematics.chain(REFERENCE_HAND, REFERENCE_OBJECT, mode, 0.09 + 1e-6 * i, 0.10, 1)
                    times.append((time.perf_counter() - started) / calls)
            ratios.append(times[0] / times[1])
        print(f"   one {name} chain   math {times[0] * 1e6:6.1f} us  numpy {times[1] * 1e6:6.1f} us  "
              f"ratio (median of {rounds}) {statistics.median(ratios):.2f}")
    problems = load_problems(REPO / "problems" / "table2_task3.toml")[:2]
    planner = REGISTRY.create("wastar-smooth", epsilon=2.0, beta=0.1)
    recorders = []
    for i, problem in enumerate(problems):
        recorder = Recorder(make_controller("hybrid", problem, plan=planner.solve(problem)))
        run(recorder, SimHand(problem, Faults.hardware(), CameraSettings()), problem, seed=10 + i)
        recorders.append(recorder)
    variants: dict[str, Callable[[], contextlib.AbstractContextManager[Any]]] = {
        "none (all fast paths on)": contextlib.nullcontext, "numpy chains of a few states": numpy_small_chains,
        "every slip budget at once": budget_at_once, "dataclasses.replace": dataclass_replace,
        "all of these": slow_decisions}
    medians: dict[str, list[float]] = {name: [] for name in variants}
    p95s: dict[str, list[float]] = {name: [] for name in variants}
    for _ in range(rounds):
        for name, switch in variants.items():
            with switch():
                decisions = [t for r in recorders for t in time_steps(r, repeats)[0]]
            medians[name].append(statistics.median(decisions))
            p95s[name].append(float(np.percentile(decisions, 95)))
    baseline = "all of these"
    base_median, base_p95 = statistics.median(medians[baseline]), statistics.median(p95s[baseline])
    print(f"   hybrid decision steps (task 3, hardware faults, {len(decisions)} steps; medians of {rounds} rounds;"
          f" each row with that fast path off; ratios to {baseline} off)")
    for name in variants:
        median, p95 = statistics.median(medians[name]), statistics.median(p95s[name])
        print(f"     {name:34} median {median * 1e3:6.3f} ms ({median / base_median:.2f})"
              f"  p95 {p95 * 1e3:6.3f} ms ({p95 / base_p95:.2f})")
    load = os.getloadavg() if hasattr(os, "getloadavg") else (float("nan"),) * 3
    print(f"   load average after: {load[0]:.2f} {load[1]:.2f} {load[2]:.2f}")


BASELINE_METHODS = ("hybrid", "ibvs", "replan")


def recorded_decisions(pairs: int) -> list[tuple[str, Recorder]]:
    """Hybrid, IBVS and replan on the first ``pairs`` Table II task 3 pairs under ``--faults hardware``
    (experiments/table2.py's jobs, seeds and plans): each run's controller, recorded."""
    sys.path.insert(0, str(TREE / "experiments"))
    import table2

    from vfopt.commands.common import resolve_solver
    from vfopt.control.ibvs import IbvsParams
    from vfopt.sim.faults import fault_preset

    recorders = []
    for job in table2.jobs(faults="hardware", pairs=pairs, tasks=(3,), methods=BASELINE_METHODS, fig5=False):
        problem = table2.task_problem(job.path, job.case, job.pairs, job.pair_seed)
        plan = None
        if job.method in table2.PLAN_ROWS:
            solver, params, source = resolve_solver(str(TREE / job.solver), [])
            plan = REGISTRY.create(solver, source=source, **params).solve(problem)
        if job.method in table2.SERVO_ROWS:
            roll_at, servo = table2.SERVO_ROWS[job.method]
            controller = make_controller("ibvs", problem, ibvs=IbvsParams(roll_at=roll_at, servo=servo))
        else:
            controller = make_controller(job.method, problem, plan=plan)
        recorder = Recorder(controller)
        run(recorder, SimHand(problem, fault_preset("hardware"), CameraSettings()), problem, seed=job.seed)
        recorders.append((job.method, recorder))
    return recorders


def decision_child(pairs: int, repeats: int) -> None:
    """In a process of one tree: the median time of each recorded decision step, one JSON line per method."""
    import json

    import vfopt

    assert Path(vfopt.__file__).resolve().is_relative_to(TREE), (vfopt.__file__, TREE)
    recorders = recorded_decisions(pairs)
    for method in BASELINE_METHODS:
        times = [t for m, r in recorders if m == method for t in time_steps(r, repeats)[0]]
        print(json.dumps({"method": method, "times": times}), flush=True)


def baseline_section(baseline: Path, pairs: int, repeats: int, rounds: int) -> None:
    """Decision steps of this tree against ``baseline``'s (a ``git archive`` of another commit), alternately."""
    import json
    import subprocess

    print(f"5. Decision steps inside runs (hybrid, IBVS, replan on {pairs} Table II task 3 pairs, hardware faults):"
          f" this tree / {baseline}, {rounds} alternating rounds, each a process of its own")
    medians: dict[tuple[str, str], list[float]] = {}
    p95s: dict[tuple[str, str], list[float]] = {}
    counts: dict[str, int] = {}
    for _ in range(rounds):
        for name, tree in (("baseline", baseline), ("this", REPO)):
            cmd = [sys.executable, str(Path(__file__).resolve()), "--decision-child", "--pairs", str(pairs),
                   "--repeats", str(repeats), "--tree", str(tree)]
            out = subprocess.run(cmd, check=True, capture_output=True, text=True).stdout
            for line in out.splitlines():
                row = json.loads(line)
                times = row["times"] or [float("nan")]
                medians.setdefault((name, row["method"]), []).append(statistics.median(times))
                p95s.setdefault((name, row["method"]), []).append(float(np.percentile(times, 95)))
                counts[row["method"]] = len(row["times"])
    for method in BASELINE_METHODS:
        base_m, this_m = (statistics.median(medians[(n, method)]) for n in ("baseline", "this"))
        base_p, this_p = (statistics.median(p95s[(n, method)]) for n in ("baseline", "this"))
        print(f"   {method:8} {counts[method]:4d} steps  median {this_m * 1e3:6.3f} ms (baseline {base_m * 1e3:6.3f},"
              f" ratio {this_m / base_m:.2f})  p95 {this_p * 1e3:6.3f} ms (baseline {base_p * 1e3:6.3f},"
              f" ratio {this_p / base_p:.2f})")
    load = os.getloadavg() if hasattr(os, "getloadavg") else (float("nan"),) * 3
    print(f"   load average after: {load[0]:.2f} {load[1]:.2f} {load[2]:.2f}")


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--repeats", type=int, default=15, help="timed repeats of each recorded step (default 15)")
    parser.add_argument("--frames", type=int, default=60, help="frames rendered and detected (default 60)")
    parser.add_argument("--sections", default="1234", help="which sections to run (default 1234)")
    parser.add_argument("--baseline", type=Path,
                        help="section 5: decision steps against this tree (a git archive's root), alternately")
    parser.add_argument("--pairs", type=int, default=2, help="section 5: Table II task 3 pairs (default 2)")
    parser.add_argument("--rounds", type=int, default=3, help="section 5: alternating rounds (default 3)")
    parser.add_argument("--decision-child", action="store_true", help=argparse.SUPPRESS)
    parser.add_argument("--tree", type=Path, help=argparse.SUPPRESS)  # read before the imports: TREE
    args = parser.parse_args(argv)
    if args.decision_child:
        decision_child(args.pairs, args.repeats)
        return 0
    load = os.getloadavg() if hasattr(os, "getloadavg") else (float("nan"),) * 3
    print(f"load average {load[0]:.2f} {load[1]:.2f} {load[2]:.2f}; python {sys.version.split()[0]}")
    fig5 = load_problem(REPO / "problems" / "fig5.toml")
    problems = [fig5, *(p for task in (1, 2, 3) for p in load_problems(REPO / "problems" / f"table2_task{task}.toml"))]
    if "1" in args.sections:
        controller_section(problems, args.repeats)
    if "2" in args.sections:
        vision_section(fig5, args.frames)
    if "3" in args.sections:
        plant_section(fig5)
    if "4" in args.sections:
        chain_section(max(3, args.repeats // 3))
    if "5" in args.sections or args.baseline is not None:
        if args.baseline is None:
            parser.error("section 5 needs --baseline TREE")
        baseline_section(args.baseline, args.pairs, max(3, args.repeats // 3), args.rounds)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
