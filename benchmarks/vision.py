"""Vision benchmark: measures, never asserts. docs/vision.md says what each number means.

Run from the repository root::

    .venv/bin/python benchmarks/vision.py [--repeats 200] [--poses 200] [--seed 0] [--runs]

Sections:

1. Render time of one 640x480 frame: clean, blurred, noisy, both; ratios to the clean frame.
2. Detection time of one frame (``MarkerDetector.detect``, the full-frame path) and where it
   goes; ratios to the detection of a clean frame, measured in the same run. Also OpenCV's
   default detector parameters, the detector without the edge refinement, and a moving
   sequence through :class:`vfopt.vision.track.MarkerTracker` (region first) against the
   full-frame path on the same frames.
3. Pose error over a seeded sweep of feasible configurations (both sliding modes, all four
   orientation labels, across the workspace) at several noise and blur levels.
4. Occlusion: the band over the marker's -x side as the hidden fraction grows, then seeded
   occluders of each kind (finger edge, blob, glare) over 1, 5 and 10 % of the marker:
   frames vfopt measures, against OpenCV's default detector on the same frames, and what
   the tracker adds by following a marker from its last corners.
5. With ``--runs``: detection and the controller's decision steps inside closed-loop runs
   (IBVS and hybrid on Fig. 5 and Table II task 3, default and hardware faults): the
   tracker's time per frame against the full-frame path's on the same frames, and
   detection + decision step per decision.
6. With ``--baseline TREE`` (a ``git archive`` of another commit, e.g. main's) only: the same
   closed-loop runs (IBVS and hybrid on ``--pairs`` Table II task 3 pairs, hardware faults) in
   this tree and in TREE, each in a process of its own, alternately for ``--rounds`` rounds: the
   tracker's time per frame, detection + decision step per decision, the decision step alone, and the runs' own
   ``decision_p95_s`` (detection plus the step, over every period with a frame), and that p95 in
   CPU time (``time.process_time`` of the whole process: OpenCV spreads a full-frame detection over
   its threads, so this bounds from above what the work takes where no other process takes the
   cores away; on a loaded machine the wall-time p95 is mostly time slices lost to others); the per-frame
   detection and detection + decision step in CPU time too (median and p95: what the load inflates least);
   medians over the rounds and this tree / TREE ratios. The runs are the same (benchmarks/identity.py checks it),
   so both trees detect the same frames and take the same decisions.
7. With ``--kinds`` only: replan, hybrid and IBVS on ``--pairs`` Table II task 3 pairs (hardware faults),
   every period with a frame classed by the tracker's frame kind (found in the region, in the whole
   frame, followed, missed) and whether the step planned: each kind's share, its share of the periods
   at or above their run's p95 of detection + step, and its detection and step times. This says which
   frames set the p95.
8. With ``--threads`` only: OpenCV's thread count (:data:`vfopt.vision.detect.OPENCV_THREADS`,
   :data:`~vfopt.vision.detect.THOROUGH_THREADS`): a moving sequence through the tracker (region first), the
   same frames searched whole, and frames whose object marker a blob hides (the whole frame looked at
   twice), each with one thread throughout, two throughout, and the detector's default (one, two for the
   second look), interleaved for ``--rounds`` rounds: medians of wall time and of the process's CPU time
   (``time.process_time``: OpenCV's waiting workers count), and the ratios to two threads throughout.

Every time is ``time.perf_counter`` wall time in this process: the median of ``--repeats``
calls after one warm-up call, with the 90th (or 95th) percentile beside it (other processes
on a shared machine make single calls slow; the median absorbs most of it).
"""

from __future__ import annotations

import argparse
import math
import os
import statistics
import sys
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np

REPO = Path(__file__).resolve().parent.parent
TREE = Path(sys.argv[sys.argv.index("--tree") + 1]).resolve() if "--tree" in sys.argv[:-1] else REPO
"""The tree whose vfopt runs: this one, or ``--tree DIR``'s (``--baseline``'s processes)."""
if str(TREE) not in sys.path or TREE != REPO:  # run as a script from anywhere, without installing
    sys.path.insert(0, str(TREE))

from vfopt.backends import Observation  # noqa: E402
from vfopt.model import KinematicModel, Mode  # noqa: E402
from vfopt.model.state import Configuration, FingerState  # noqa: E402
from vfopt.vision import (  # noqa: E402
    Camera,
    MarkerDetector,
    MarkerLayout,
    RenderOptions,
    available,
    desired_features,
    render,
)
from vfopt.vision.detect import MarkerObservation, refine_corners  # noqa: E402
from vfopt.vision.render import Occluder, OccluderKind  # noqa: E402
from vfopt.vision.track import MarkerTracker  # noqa: E402

CLEAN = RenderOptions()
NOISY = RenderOptions(noise_std=3.0, blur_px=0.8)
SIM_CAMERA = RenderOptions(noise_std=2.0, blur_px=0.7)  # vfopt.sim.CameraSettings' defaults


def timed(fn: Callable[[], object], repeats: int) -> tuple[float, float]:
    """(median, 90th percentile) wall time of ``fn()`` in seconds, after one warm-up call."""
    fn()
    times = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t0)
    times.sort()
    return statistics.median(times), times[min(len(times) - 1, int(0.9 * len(times)))]


def random_configurations(model: KinematicModel, n: int, rng: np.random.Generator) -> list[Configuration]:
    """``n`` feasible sliding configurations, uniform over d in the travel box, all labels, both modes."""
    hand = model.hand
    out: list[Configuration] = []
    while len(out) < n:
        state = FingerState(
            float(rng.uniform(hand.travel_min_m, hand.travel_max_m)),
            float(rng.uniform(hand.travel_min_m, hand.travel_max_m)),
            int(rng.integers(4)),
        )
        mode = (Mode.SLIDE_RIGHT, Mode.SLIDE_LEFT)[int(rng.integers(2))]
        if model.is_feasible(state, mode):
            out.append(model.configuration(state, mode))
    return out


def frame(
    camera: Camera,
    layout: MarkerLayout,
    model: KinematicModel,
    c: Configuration,
    options: RenderOptions,
    rng: np.random.Generator | None = None,
) -> np.ndarray:
    return render(
        camera, layout, model.hand, model.obj, c.theta_left_rad, c.theta_right_rad, c.object, options, rng
    )


def section_render(camera: Camera, layout: MarkerLayout, model: KinematicModel, c: Configuration, repeats: int) -> None:
    print("\n## 1. Render one frame (640x480)\n")
    rng = np.random.default_rng(0)
    rows = [
        ("clean", CLEAN),
        ("blur 0.8 px", RenderOptions(blur_px=0.8)),
        ("noise 3", RenderOptions(noise_std=3.0)),
        ("noise 3 + blur 0.8", NOISY),
    ]
    base = None
    print(f"{'frame':<22}{'median ms':>10}{'p90 ms':>9}{'x clean':>9}")
    for name, opts in rows:
        med, p90 = timed(lambda opts=opts: frame(camera, layout, model, c, opts, rng), repeats)
        base = base or med
        print(f"{name:<22}{med * 1e3:>10.3f}{p90 * 1e3:>9.3f}{med / base:>9.2f}")


def section_detect(camera: Camera, layout: MarkerLayout, model: KinematicModel, c: Configuration, repeats: int) -> None:
    import cv2

    print("\n## 2. Detect one frame\n")
    detector = MarkerDetector(camera, layout)
    clean = frame(camera, layout, model, c, CLEAN)
    noisy = frame(camera, layout, model, c, NOISY, np.random.default_rng(1))
    base, base90 = timed(lambda: detector.detect(clean), repeats)
    rows: list[tuple[str, float, float]] = [("detect, clean frame (baseline)", base, base90)]
    rows.append(("detect, noise 3 + blur 0.8", *timed(lambda: detector.detect(noisy), repeats)))
    aruco = detector._detector  # the tuned cv2.aruco.ArucoDetector inside
    rows.append(("  cv2 detectMarkers (tuned)", *timed(lambda: aruco.detectMarkers(noisy), repeats)))
    corners, _ids, _ = aruco.detectMarkers(noisy)
    stacked = np.stack([np.asarray(x, dtype=float).reshape(4, 2) for x in corners])
    rows.append(("  refine_corners (both)", *timed(lambda: refine_corners(noisy, stacked, layout.cells), repeats)))
    pnp = timed(lambda: detector._marker_poses(layout.object_id, stacked[0]), repeats)
    rows.append(("  solvePnPGeneric (one marker)", *pnp))
    default = cv2.aruco.ArucoDetector(cv2.aruco.getPredefinedDictionary(cv2.aruco.DICT_4X4_50))
    rows.append(("cv2 detectMarkers, default params", *timed(lambda: default.detectMarkers(noisy), repeats)))
    plain = MarkerDetector(camera, layout, refine_edges=False)
    rows.append(("detect without edge refinement", *timed(lambda: plain.detect(noisy), repeats)))
    print(f"{'what':<36}{'median ms':>10}{'p90 ms':>9}{'x base':>8}")
    for name, med, p90 in rows:
        print(f"{name:<36}{med * 1e3:>10.3f}{p90 * 1e3:>9.3f}{med / base:>8.2f}")
    print("\nTarget: detection of one frame <= 2 ms (issue 5); a 30 frames/s camera gives 33 ms per frame.")
    section_sequence(camera, layout, model, c, max(30, repeats // 2))


def section_sequence(camera: Camera, layout: MarkerLayout, model: KinematicModel, c: Configuration,
                     frames: int) -> None:
    """A moving sequence (0.5 mm per frame along the right finger, noise 2 + blur 0.7): tracker vs full frame."""
    rng = np.random.default_rng(3)
    images = []
    for i in range(frames):
        state = FingerState(c.state.d_left_m, c.state.d_right_m - 0.0005 * (i % 40), c.state.quarter_turns)
        images.append(frame(camera, layout, model, model.configuration(state, c.mode), SIM_CAMERA, rng))
    detector = MarkerDetector(camera, layout)
    tracker = MarkerTracker(detector)
    full, tracked = [], []
    for _ in range(3):  # interleaved, so that the load hits both alike
        for image in images:
            t0 = time.perf_counter()
            detector.detect(image)
            t1 = time.perf_counter()
            tracker.detect(image)
            t2 = time.perf_counter()
            full.append(t1 - t0)
            tracked.append(t2 - t1)
    base = statistics.median(full)
    print(f"\nA moving sequence of {frames} frames (noise 2 + blur 0.7), 3 passes; tracker {tracker.stats}")
    print(f"{'path':<36}{'median ms':>10}{'p95 ms':>9}{'x full':>8}")
    for name, times in (("full frame (the old path)", full), ("tracker: region first", tracked)):
        print(f"{name:<36}{statistics.median(times) * 1e3:>10.3f}{np.percentile(times, 95) * 1e3:>9.3f}"
              f"{statistics.median(times) / base:>8.2f}")


def _errors(
    detector: MarkerDetector,
    camera: Camera,
    layout: MarkerLayout,
    model: KinematicModel,
    configs: list[Configuration],
    options: RenderOptions,
    rng: np.random.Generator,
) -> tuple[int, np.ndarray, np.ndarray, np.ndarray]:
    pos, yaw, feat = [], [], []
    missed = 0
    for c in configs:
        obs = detector.detect(frame(camera, layout, model, c, options, rng))
        if obs is None:
            missed += 1
            continue
        pos.append(obs.pose.distance_to(c.object))
        yaw.append(abs(math.remainder(obs.pose.yaw_rad - c.object.yaw_rad, 2 * math.pi)))
        s = desired_features(camera, layout, c.object)
        feat.append(float(np.hypot(*(obs.features[:2] - s[:2]))))
    return missed, np.array(pos), np.array(yaw), np.array(feat)


def section_sweep(camera: Camera, layout: MarkerLayout, model: KinematicModel, n: int, seed: int) -> None:
    print(f"\n## 3. Pose error over {n} feasible configurations (seed {seed})\n")
    configs = random_configurations(model, n, np.random.default_rng(seed))
    labels = sorted({c.state.quarter_turns for c in configs})
    print(f"labels covered: {labels}; modes: {sorted({c.mode.value for c in configs})}")
    detector = MarkerDetector(camera, layout)
    plain = MarkerDetector(camera, layout, refine_edges=False)
    rows = [
        ("clean", detector, CLEAN),
        ("blur 0.8", detector, RenderOptions(blur_px=0.8)),
        ("noise 3 + blur 0.8", detector, NOISY),
        ("noise 6 + blur 1.5", detector, RenderOptions(noise_std=6.0, blur_px=1.5)),
        ("noise 10 + blur 2.0", detector, RenderOptions(noise_std=10.0, blur_px=2.0)),
        ("noise 3 + blur 0.8, no edge refine", plain, NOISY),
    ]
    print(
        f"{'frames':<36}{'missed':>7}{'pos max mm':>11}{'p95':>7}{'mean':>7}"
        f"{'yaw max deg':>12}{'p95':>7}{'feat max px':>12}"
    )
    for name, det, opts in rows:
        missed, pos, yaw, feat = _errors(det, camera, layout, model, configs, opts, np.random.default_rng(seed + 1))
        if len(pos) == 0:
            print(f"{name:<36}{missed:>7}  (nothing detected)")
            continue
        print(
            f"{name:<36}{missed:>7}{pos.max() * 1e3:>11.3f}{np.percentile(pos, 95) * 1e3:>7.3f}"
            f"{pos.mean() * 1e3:>7.3f}{math.degrees(yaw.max()):>12.3f}{math.degrees(np.percentile(yaw, 95)):>7.3f}"
            f"{feat.max():>12.3f}"
        )
    print("\nTarget: within 0.5 mm and 1 deg with noise and blur on (issue 5, e.g. noise 3, blur 0.8 px).")


def section_occlusion(camera: Camera, layout: MarkerLayout, model: KinematicModel, n: int, seed: int) -> None:
    import cv2

    print(f"\n## 4. Occlusion of the object marker ({n} configurations)\n")
    configs = random_configurations(model, n, np.random.default_rng(seed + 2))
    detector = MarkerDetector(camera, layout)
    print("A band over the marker's -x side, reaching over the face's margin (noise 3 + blur 0.8):")
    print(f"{'hidden':>7}{'detected':>10}{'pos max mm':>12}")
    for q in (0.0, 0.01, 0.02, 0.05, 0.1, 0.3, 1.0):
        opts = RenderOptions(noise_std=3.0, blur_px=0.8, occlusion=q)
        missed, pos, _, _ = _errors(detector, camera, layout, model, configs, opts, np.random.default_rng(seed))
        worst = f"{pos.max() * 1e3:.3f}" if len(pos) else "-"
        print(f"{q:>7.2f}{n - missed:>6}/{n:<3}{worst:>12}")
    default = cv2.aruco.ArucoDetector(cv2.aruco.getPredefinedDictionary(getattr(cv2.aruco, layout.dictionary)))
    print("\nSeeded occluders (noise 2 + blur 0.7); frames measured by vfopt / read by OpenCV's default detector;"
          "\n'followed': a sequence of 2 clear frames, then 4 occluded ones with the object moving 0.3 mm per frame,"
          "\nthrough the tracker: occluded frames measured, of those the full-frame detector alone lost:")
    print(f"{'occluder':<12}{'hidden':>7}{'vfopt':>8}{'OpenCV':>8}{'pos max mm':>12}{'yaw max deg':>13}"
          f"{'followed':>12}")
    rng = np.random.default_rng(seed + 3)
    for kind in OccluderKind:
        for share in (0.01, 0.05, 0.10):
            ours = theirs = 0
            pos_m: list[float] = []
            yaw_rad: list[float] = []
            followed = lost = 0
            for c in configs:
                occluder = Occluder.random(kind, share, rng)
                opts = RenderOptions(noise_std=2.0, blur_px=0.7, occluders=(occluder,))
                image = frame(camera, layout, model, c, opts, rng)
                obs = detector.detect(image)
                _, ids, _ = default.detectMarkers(image)
                theirs += ids is not None and {layout.reference_id, layout.object_id} <= set(ids.ravel().tolist())
                if obs is not None:
                    ours += 1
                    pos_m.append(obs.pose.distance_to(c.object))
                    yaw_rad.append(abs(math.remainder(obs.pose.yaw_rad - c.object.yaw_rad, 2 * math.pi)))
                f, g = _followed(camera, layout, model, c, occluder, detector, MarkerTracker(detector), rng)
                followed, lost = followed + f, lost + g
            worst = f"{max(pos_m) * 1e3:>12.3f}{math.degrees(max(yaw_rad)):>13.3f}" if pos_m else f"{'-':>12}{'-':>13}"
            print(f"{kind.value:<12}{share:>7.2f}{ours:>5}/{n:<2}{theirs:>5}/{n:<2}{worst}{followed:>6}/{lost:<5}")


def _followed(camera: Camera, layout: MarkerLayout, model: KinematicModel, c: Configuration, occluder: Occluder,
              detector: MarkerDetector, tracker: MarkerTracker, rng: np.random.Generator) -> tuple[int, int]:
    """(occluded frames the tracker measured that the detector alone lost, frames the detector alone lost)."""
    if c.mode is Mode.ROTATE:
        return 0, 0
    followed = lost = 0
    step = 0.0003 if c.state.d_right_m < 0.1 else -0.0003
    for i in range(6):
        state = FingerState(c.state.d_left_m, c.state.d_right_m + i * step, c.state.quarter_turns)
        if not model.is_feasible(state, c.mode):
            break
        ci = model.configuration(state, c.mode)
        opts = RenderOptions(noise_std=2.0, blur_px=0.7, occluders=(occluder,) if i >= 2 else ())
        image = frame(camera, layout, model, ci, opts, rng)
        tracked = tracker.detect(image)
        if i >= 2 and detector.detect(image) is None:
            lost += 1
            followed += tracked is not None and tracked.pose.distance_to(ci.object) < 1e-3
    return followed, lost


def section_runs(seed: int) -> None:
    """Detection and decision steps inside closed-loop runs (see the module docstring)."""
    from vfopt.control import make_controller
    from vfopt.execution import run
    from vfopt.planning.registry import REGISTRY
    from vfopt.problem import load_problem, load_problems
    from vfopt.sim import CameraSettings, SimHand
    from vfopt.sim.faults import fault_preset

    print("\n## 5. Inside runs: detection per frame, and detection + decision step\n")
    problems = [load_problem(REPO / "problems" / "fig5.toml"),
                load_problems(REPO / "problems" / "table2_task3.toml")[0]]
    planner = REGISTRY.create("wastar-smooth", epsilon=2.0, beta=0.1)
    print(f"{'run':<34}{'status':<12}{'frames':>7}{'full ms':>16}{'tracked ms':>16}{'x full':>8}"
          f"{'det+decision ms':>18}")
    for faults in ("default", "hardware"):
        for problem in problems:
            for method in ("ibvs", "hybrid"):
                plan = planner.solve(problem) if method == "hybrid" else None
                timer = _Timed(make_controller(method, problem, plan=plan))
                detector = MarkerDetector(Camera(), MarkerLayout())
                tracker = MarkerTracker(detector)

                def perceive(obs: Observation, timer: _Timed = timer, tracker: MarkerTracker = tracker,
                             detector: MarkerDetector = detector) -> MarkerObservation | None:
                    image = obs.frame
                    if image is None:
                        timer.detect_s = 0.0
                        return None
                    t0 = time.perf_counter()
                    detector.detect(image)  # the old path on the same frame, for the ratio
                    t1 = time.perf_counter()
                    found = tracker.detect(image)
                    t2 = time.perf_counter()
                    timer.full.append(t1 - t0)
                    timer.tracked.append(t2 - t1)
                    timer.detect_s = t2 - t1
                    return found

                hand = SimHand(problem, fault_preset(faults), CameraSettings())
                result = run(timer, hand, problem, seed=seed + 20, perceive=perceive)
                name = f"{faults} {problem.name} {method}"
                full, tracked, both = (np.array(x) * 1e3 for x in (timer.full, timer.tracked, timer.decisions))
                print(f"{name:<34}{result.status.value:<12}{len(tracked):>7}"
                      f"{_median_p95(full, 3)}{_median_p95(tracked, 3)}"
                      f"{np.median(tracked) / np.median(full) if len(full) else math.nan:>8.2f}"
                      f" {_median_p95(both, 3, 8)}")
    print("\nms as median/p95. Target (issue 10): detection + one decision step <= 2 ms p95 inside runs.")


def _median_p95(values: np.ndarray, digits: int, p95_width: int = 7) -> str:
    """``median/p95`` of ``values``, the median right-aligned in 8 characters, the p95 left-aligned;
    ``-`` for none (a run that ended before its first frame or decision)."""
    if len(values) == 0:
        return f"{'-':>8}/{'-':<{p95_width}}"
    return f"{np.median(values):>8.{digits}f}/{np.percentile(values, 95):<{p95_width}.{digits}f}"


def _iteration(state: Any) -> int:
    """The servo's iteration count of a controller state; hybrid's and replan's are their servo's (a
    baseline tree's states may not say so themselves: they gained ``iteration`` in session 8)."""
    return int(getattr(state, "iteration", getattr(getattr(state, "servo", None), "iteration", 0)))


class _Timed:
    """Wraps a controller: the time of each step that made a decision, plus the frame's detection time."""

    def __init__(self, controller: Any) -> None:
        self.controller = controller
        self.name: str = controller.name
        self.full: list[float] = []
        self.tracked: list[float] = []
        self.decisions: list[float] = []
        self.steps: list[float] = []  # the decision steps alone (``decisions`` without the detection)
        self.steps_cpu: list[float] = []  # as ``steps``, in CPU time
        self.detect_s = 0.0
        self.detect_cpu_s: float | None = None  # the last frame's detection in CPU time (None: no frame since)
        self.frames_cpu: list[float] = []  # detection + the step after it, CPU time, every period with a frame
        self.tracked_cpu: list[float] = []  # each frame's detection, CPU time
        self.decisions_cpu: list[float] = []  # as ``decisions``, in CPU time

    def start(self, feedback: Any) -> Any:
        return self.controller.start(feedback)

    def step(self, state: Any, feedback: Any) -> Any:
        t0, c0 = time.perf_counter(), time.process_time()
        out = self.controller.step(state, feedback)
        spent, cpu = time.perf_counter() - t0, time.process_time() - c0
        if _iteration(out.state) != _iteration(state):  # a fresh measurement, a new move
            self.decisions.append(self.detect_s + spent)
            self.decisions_cpu.append((self.detect_cpu_s or 0.0) + cpu)
            self.steps.append(spent)
            self.steps_cpu.append(cpu)
        if self.detect_cpu_s is not None:
            self.frames_cpu.append(self.detect_cpu_s + cpu)
            self.detect_cpu_s = None
        return out


def runs_child(pairs: int) -> None:
    """In a process of one tree: IBVS and hybrid on ``pairs`` Table II task 3 pairs (hardware faults), timed
    inside the runs; one JSON line."""
    import json

    import vfopt
    from vfopt.control import make_controller
    from vfopt.execution import run
    from vfopt.planning.registry import REGISTRY
    from vfopt.problem import load_problems
    from vfopt.sim import CameraSettings, SimHand
    from vfopt.sim.faults import fault_preset

    assert Path(vfopt.__file__).resolve().is_relative_to(TREE), (vfopt.__file__, TREE)
    planner = REGISTRY.create("wastar-smooth", epsilon=2.0, beta=0.1)
    series: dict[str, list[float]] = {what: [] for what in _SERIES}
    run_p95: list[float] = []
    cpu_p95: list[float] = []
    for i, problem in enumerate(load_problems(TREE / "problems" / "table2_task3.toml")[:pairs]):
        for method in ("ibvs", "hybrid"):
            plan = planner.solve(problem) if method == "hybrid" else None
            timer = _Timed(make_controller(method, problem, plan=plan))
            tracker = MarkerTracker(MarkerDetector(Camera(), MarkerLayout()))

            def perceive(obs: Observation, timer: _Timed = timer, tracker: MarkerTracker = tracker
                         ) -> MarkerObservation | None:
                if obs.frame is None:
                    timer.detect_s, timer.detect_cpu_s = 0.0, None
                    return None
                t0, c0 = time.perf_counter(), time.process_time()
                found = tracker.detect(obs.frame)
                timer.detect_s, timer.detect_cpu_s = time.perf_counter() - t0, time.process_time() - c0
                timer.tracked.append(timer.detect_s)
                timer.tracked_cpu.append(timer.detect_cpu_s)
                return found

            result = run(timer, SimHand(problem, fault_preset("hardware"), CameraSettings()), problem,
                         seed=300 + i, perceive=perceive)
            for what in _SERIES:
                series[what] += getattr(timer, what)
            run_p95.append(result.stats.decision_p95_s)
            cpu_p95.append(float(np.percentile(timer.frames_cpu, 95)))
    print(json.dumps({**series, "run_p95": run_p95, "cpu_p95": cpu_p95}), flush=True)


_SERIES = ("tracked", "decisions", "steps", "tracked_cpu", "decisions_cpu", "steps_cpu")
"""What :func:`runs_child` times (:class:`_Timed`'s lists): each frame's detection, detection + decision step,
the decision step alone; each in wall and in CPU time."""


_KINDS = ("regional", "full", "followed", "missed")


def section_kinds(pairs: int) -> None:
    """Section 7: inside runs, where each period's detection + step goes, by frame kind and step kind."""
    from vfopt.control import make_controller
    from vfopt.execution import run
    from vfopt.planning.registry import REGISTRY
    from vfopt.problem import load_problems
    from vfopt.sim import CameraSettings, SimHand
    from vfopt.sim.faults import fault_preset

    print(f"\n## 7. Inside runs, by frame kind ({pairs} Table II task 3 pairs, hardware faults; load average "
          f"{os.getloadavg()[0]:.2f})\n")
    print("kind: the tracker's (found in the region, in the whole frame, followed, missed), '+replan' where the step"
          " planned;\n'at p95': of the periods at or above their run's p95 of detection + step, the share of this"
          " kind\n")
    planner = REGISTRY.create("wastar-smooth", epsilon=2.0, beta=0.1)
    print(f"{'controller':<12}{'kind':<18}{'share':>7}{'at p95':>8}{'detect ms':>16}{'step ms':>16}")
    for method in ("replan", "hybrid", "ibvs"):
        periods: list[tuple[str, float, float]] = []
        top: dict[str, int] = {}
        for i, problem in enumerate(load_problems(REPO / "problems" / "table2_task3.toml")[:pairs]):
            plan = planner.solve(problem) if method != "ibvs" else None
            timer = _Kinds(make_controller(method, problem, plan=plan))
            tracker = MarkerTracker(MarkerDetector(Camera(), MarkerLayout()))

            def perceive(obs: Observation, timer: _Kinds = timer, tracker: MarkerTracker = tracker
                         ) -> MarkerObservation | None:
                if obs.frame is None:
                    return None
                before = [getattr(tracker.stats, k) for k in _KINDS]
                t0 = time.perf_counter()
                found = tracker.detect(obs.frame)
                timer.detect_s = time.perf_counter() - t0
                timer.kind = next(k for k, b in zip(_KINDS, before) if getattr(tracker.stats, k) > b)
                return found

            run(timer, SimHand(problem, fault_preset("hardware"), CameraSettings()), problem, seed=300 + i,
                perceive=perceive)
            threshold = float(np.percentile([d + s for _, d, s in timer.periods], 95))
            for kind, d, s in timer.periods:
                top[kind] = top.get(kind, 0) + (d + s >= threshold)
            periods += timer.periods
        kinds = sorted({k for k, _, _ in periods}, key=lambda k: -sum(1 for p in periods if p[0] == k))
        for kind in kinds:
            det = np.array([d for k, d, _ in periods if k == kind]) * 1e3
            step = np.array([s for k, _, s in periods if k == kind]) * 1e3
            print(f"{method:<12}{kind:<18}{len(det) / len(periods):>7.1%}{top[kind] / sum(top.values()):>8.1%}"
                  f"{_median_p95(det, 2)}{_median_p95(step, 2)}")
    print("\nms as median/p95 over the periods of that kind.")


class _Kinds:
    """Wraps a controller: each period with a frame as (frame kind, detection s, step s)."""

    def __init__(self, controller: Any) -> None:
        self.controller = controller
        self.name: str = controller.name
        self.detect_s: float | None = None
        self.kind = ""
        self.periods: list[tuple[str, float, float]] = []

    def start(self, feedback: Any) -> Any:
        return self.controller.start(feedback)

    def step(self, state: Any, feedback: Any) -> Any:
        t0 = time.perf_counter()
        out = self.controller.step(state, feedback)
        spent = time.perf_counter() - t0
        if self.detect_s is not None:
            planned = out.note is not None and bool(out.note.events)
            self.periods.append((self.kind + ("+replan" if planned else ""), self.detect_s, spent))
            self.detect_s = None
        return out


def section_baseline(baseline: Path, pairs: int, rounds: int) -> None:
    """Section 6: this tree against ``baseline`` inside the same runs, alternately (see the module docstring)."""
    import json
    import subprocess

    print(f"\n## 6. Inside runs, this tree / {baseline} (IBVS and hybrid, {pairs} Table II task 3 pairs, hardware"
          f" faults; {rounds} alternating rounds, medians over them)\n")
    figures: dict[tuple[str, str], list[float]] = {}
    for _ in range(rounds):
        for name, tree in (("baseline", baseline), ("this", REPO)):
            cmd = [sys.executable, str(Path(__file__).resolve()), "--runs-child", "--pairs", str(pairs),
                   "--tree", str(tree)]
            row = json.loads(subprocess.run(cmd, check=True, capture_output=True, text=True).stdout.splitlines()[-1])
            for what in _SERIES:
                figures.setdefault((name, f"{what} median"), []).append(statistics.median(row[what]))
                figures.setdefault((name, f"{what} p95"), []).append(float(np.percentile(row[what], 95)))
            figures.setdefault((name, "run p95 median"), []).append(statistics.median(row["run_p95"]))
            figures.setdefault((name, "cpu p95 median"), []).append(statistics.median(row["cpu_p95"]))
            counts = (len(row["tracked"]), len(row["decisions"]), len(row["run_p95"]))
    print(f"{'ms':<44}{'this':>8}{'baseline':>10}{'ratio':>8}")
    labels = {"tracked median": "detection per frame, median", "tracked p95": "detection per frame, p95",
              "decisions median": "detection + decision step, median",
              "decisions p95": "detection + decision step, p95",
              "steps median": "decision step alone, median", "steps p95": "decision step alone, p95",
              "run p95 median": "runs' decision_p95 (every frame), median",
              "cpu p95 median": "the same in CPU time (process_time), median",
              "tracked_cpu median": "CPU time: detection per frame, median",
              "tracked_cpu p95": "CPU time: detection per frame, p95",
              "decisions_cpu median": "CPU time: detection + decision step, median",
              "decisions_cpu p95": "CPU time: detection + decision step, p95",
              "steps_cpu median": "CPU time: decision step alone, median",
              "steps_cpu p95": "CPU time: decision step alone, p95"}
    for key, label in labels.items():
        this, base = (statistics.median(figures[(n, key)]) for n in ("this", "baseline"))
        print(f"{label:<44}{this * 1e3:>8.3f}{base * 1e3:>10.3f}{this / base:>8.2f}")
    print(f"\n{counts[0]} frames, {counts[1]} decisions, {counts[2]} runs per round; load average after "
          f"{os.getloadavg()[0]:.2f}")


def section_threads(rounds: int, frames: int = 60) -> None:
    """OpenCV's thread count: the tracker's frames, whole frames and hidden-marker frames, wall and CPU time."""
    import cv2

    camera, layout, model = Camera(), MarkerLayout(), KinematicModel()
    c = model.configuration(FingerState(0.09, 0.11, 1), Mode.SLIDE_RIGHT)
    rng = np.random.default_rng(3)
    hidden = RenderOptions(noise_std=2.0, blur_px=0.7, occluders=(Occluder(OccluderKind.BLOB, 0.6),))
    moving, covered = [], []
    for i in range(frames):
        state = FingerState(c.state.d_left_m, c.state.d_right_m - 0.0005 * (i % 40), c.state.quarter_turns)
        ci = model.configuration(state, c.mode)
        moving.append(frame(camera, layout, model, ci, SIM_CAMERA, rng))
        covered.append(frame(camera, layout, model, ci, hidden, rng))
    before = cv2.getNumThreads()
    variants = {"two threads throughout": 2, "one thread throughout": 1, "default (one; two for the 2nd look)": 0}
    kinds = ("tracked frame", "whole frame", "hidden object marker")
    wall: dict[tuple[str, str], list[float]] = {}
    cpu: dict[tuple[str, str], list[float]] = {}
    try:
        for _ in range(rounds):
            for name, threads in variants.items():
                if threads:
                    cv2.setNumThreads(threads)
                detector = MarkerDetector(camera, layout, opencv_threads=None if threads else 1)
                tracker = MarkerTracker(detector)
                calls: dict[str, Callable[[np.ndarray], object]] = {
                    "tracked frame": tracker.detect, "whole frame": detector.detect,
                    "hidden object marker": detector.detect}
                for kind in kinds:
                    images = covered if kind == "hidden object marker" else moving
                    w, p = [], []
                    for image in images:
                        c0, t0 = time.process_time(), time.perf_counter()
                        calls[kind](image)
                        w.append(time.perf_counter() - t0)
                        p.append(time.process_time() - c0)
                    wall.setdefault((name, kind), []).append(statistics.median(w))
                    cpu.setdefault((name, kind), []).append(statistics.median(p))
    finally:
        cv2.setNumThreads(before)
    print(f"\n## 8. OpenCV's thread count ({frames} frames a kind, noise 2 + blur 0.7, {rounds} interleaved rounds;"
          f" load average {os.getloadavg()[0]:.2f}, {os.cpu_count()} CPUs)\n")
    print(f"{'ms, medians over rounds':<38}{'kind':<22}{'wall':>7}{'x two':>7}{'cpu':>7}{'x two':>7}")
    base = "two threads throughout"
    for kind in kinds:
        for name in variants:
            mw, mc = statistics.median(wall[(name, kind)]), statistics.median(cpu[(name, kind)])
            bw, bc = statistics.median(wall[(base, kind)]), statistics.median(cpu[(base, kind)])
            print(f"{name:<38}{kind:<22}{mw * 1e3:>7.3f}{mw / bw:>7.2f}{mc * 1e3:>7.3f}{mc / bc:>7.2f}")


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeats", type=int, default=200, help="timed calls behind every median (default 200)")
    parser.add_argument("--poses", type=int, default=200, help="configurations in the pose sweep (default 200)")
    parser.add_argument("--seed", type=int, default=0, help="seed of the sweep and the noise (default 0)")
    parser.add_argument("--runs", action="store_true", help="also time detection inside closed-loop runs (slow)")
    parser.add_argument("--baseline", type=Path, help="only section 6: inside runs against this tree, alternately")
    parser.add_argument("--pairs", type=int, default=2, help="section 6: Table II task 3 pairs (default 2)")
    parser.add_argument("--rounds", type=int, default=3, help="section 6: alternating rounds (default 3)")
    parser.add_argument("--kinds", action="store_true", help="only section 7: inside runs, by frame kind")
    parser.add_argument("--threads", action="store_true", help="only section 8: OpenCV's thread count")
    parser.add_argument("--runs-child", action="store_true", help=argparse.SUPPRESS)
    parser.add_argument("--tree", type=Path, help=argparse.SUPPRESS)  # read before the imports: TREE
    args = parser.parse_args(argv)
    why_not = available()
    if why_not:
        print(f"vision benchmark skipped: {why_not}")
        return 0
    if args.runs_child:
        runs_child(args.pairs)
        return 0
    if args.kinds:
        section_kinds(args.pairs)
        return 0
    if args.threads:
        section_threads(args.rounds)
        return 0
    if args.baseline is not None:
        section_baseline(args.baseline, args.pairs, args.rounds)
        return 0
    import cv2

    print(f"# vfopt vision benchmark  (OpenCV {cv2.__version__}, load average {os.getloadavg()[0]:.2f}, "
          f"{os.cpu_count()} CPUs)")
    camera, layout, model = Camera(), MarkerLayout(), KinematicModel()
    c = model.configuration(FingerState(0.09, 0.11, 1), Mode.SLIDE_RIGHT)
    section_render(camera, layout, model, c, args.repeats)
    section_detect(camera, layout, model, c, args.repeats)
    section_sweep(camera, layout, model, args.poses, args.seed)
    section_occlusion(camera, layout, model, min(args.poses, 50), args.seed)
    if args.runs:
        section_runs(args.seed)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
