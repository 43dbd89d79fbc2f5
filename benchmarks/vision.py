"""Vision benchmark: measures, never asserts. docs/vision.md says what each number means.

Run from the repository root::

    .venv/bin/python benchmarks/vision.py [--repeats 200] [--poses 200] [--seed 0]

Sections:

1. Render time of one 640x480 frame: clean, blurred, noisy, both; ratios to the clean frame.
2. Detection time of one frame (``MarkerDetector.detect``) and where it goes; ratios to the
   detection of a clean frame, measured in the same run. Also OpenCV's default detector
   parameters, and the detector without the edge refinement.
3. Pose error over a seeded sweep of feasible configurations (both sliding modes, all four
   orientation labels, across the workspace) at several noise and blur levels.
4. Occlusion: how often the object marker is still reported as the hidden fraction grows.

Every time is ``time.perf_counter`` wall time in this process: the median of ``--repeats``
calls after one warm-up call, with the 90th percentile beside it (other processes on a
shared machine make single calls slow; the median absorbs most of it).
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

import numpy as np

REPO = Path(__file__).resolve().parent.parent
if str(REPO) not in sys.path:  # run as a script from anywhere, without installing
    sys.path.insert(0, str(REPO))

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
from vfopt.vision.detect import refine_corners  # noqa: E402

CLEAN = RenderOptions()
NOISY = RenderOptions(noise_std=3.0, blur_px=0.8)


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
    print(f"\n## 4. Occlusion of the object marker ({n} configurations, noise 3 + blur 0.8)\n")
    configs = random_configurations(model, n, np.random.default_rng(seed + 2))
    detector = MarkerDetector(camera, layout)
    print(f"{'hidden':>7}{'detected':>10}{'pos max mm':>12}")
    for q in (0.0, 0.01, 0.02, 0.05, 0.1, 0.3, 1.0):
        opts = RenderOptions(noise_std=3.0, blur_px=0.8, occlusion=q)
        missed, pos, _, _ = _errors(detector, camera, layout, model, configs, opts, np.random.default_rng(seed))
        worst = f"{pos.max() * 1e3:.3f}" if len(pos) else "-"
        print(f"{q:>7.2f}{n - missed:>6}/{n:<3}{worst:>12}")


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeats", type=int, default=200, help="timed calls behind every median (default 200)")
    parser.add_argument("--poses", type=int, default=200, help="configurations in the pose sweep (default 200)")
    parser.add_argument("--seed", type=int, default=0, help="seed of the sweep and the noise (default 0)")
    args = parser.parse_args(argv)
    why_not = available()
    if why_not:
        print(f"vision benchmark skipped: {why_not}")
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
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
