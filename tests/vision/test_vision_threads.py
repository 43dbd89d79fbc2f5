"""OpenCV's thread count (vfopt/vision/detect.py, ``opencv_threads``): set by the detector, results unchanged.

The detector runs OpenCV on one thread (:data:`vfopt.vision.detect.OPENCV_THREADS`) because two burn twice
the CPU time for the same wall time on these frames. That is a speed-up only if OpenCV computes the same
with one thread as with two: these tests detect the same frames both ways and compare every corner and
pose to the last bit.
"""

from __future__ import annotations

from collections.abc import Iterator

import numpy as np
import pytest

from vfopt.errors import ConfigError
from vfopt.model import KinematicModel
from vfopt.model.state import Configuration
from vfopt.vision import Camera, MarkerDetector, MarkerLayout, MarkerTracker, RenderOptions, render
from vfopt.vision.detect import OPENCV_THREADS, THOROUGH_THREADS
from vfopt.vision.render import Occluder, OccluderKind

cv2 = pytest.importorskip("cv2", reason="detection needs OpenCV: pip install 'vfopt[vision]'")


@pytest.fixture
def restore_threads() -> Iterator[None]:
    before = cv2.getNumThreads()
    yield
    cv2.setNumThreads(before)


def test_the_detector_sets_the_thread_count(camera: Camera, layout: MarkerLayout, restore_threads: None) -> None:
    cv2.setNumThreads(2)
    MarkerDetector(camera, layout)
    assert cv2.getNumThreads() == OPENCV_THREADS == 1
    cv2.setNumThreads(2)
    MarkerDetector(camera, layout, opencv_threads=None)
    assert cv2.getNumThreads() == 2
    MarkerDetector(camera, layout, opencv_threads=3)
    assert cv2.getNumThreads() == 3


@pytest.mark.parametrize("bad", [0, -1, 1.5, True, "1"])
def test_a_bad_thread_count_is_a_config_error(camera: Camera, layout: MarkerLayout, bad: object) -> None:
    with pytest.raises(ConfigError, match=r"^opencv_threads: expected a thread count >= 1 or None, found "):
        MarkerDetector(camera, layout, opencv_threads=bad)  # type: ignore[arg-type]


def _frames(
    camera: Camera, layout: MarkerLayout, model: KinematicModel, sweep: list[Configuration]
) -> list[np.ndarray]:
    """Noisy frames of the sweep, every third with a glare spot, a blob or a finger edge over the object marker
    (the whole-frame search's second look at OpenCV's default thresholds, three windows, runs on those)."""
    rng = np.random.default_rng(5)
    kinds = list(OccluderKind)
    out = []
    for i, c in enumerate(sweep[:24]):
        occluders = (Occluder(kinds[(i // 3) % 3], 0.08, angle_rad=0.7 * i),) if i % 3 == 0 else ()
        options = RenderOptions(noise_std=3.0, blur_px=0.8, occluders=occluders)
        out.append(render(camera, layout, model.hand, model.obj, c.theta_left_rad, c.theta_right_rad, c.object,
                          options, rng))
    return out


def _detections(detector: MarkerDetector, frames: list[np.ndarray]) -> list[object]:
    """Every frame's whole-frame corners and observation, and the tracker's over the sequence, as exact values."""
    tracker = MarkerTracker(detector)
    out: list[object] = []
    for image in frames:
        found = detector.find(detector.grey(image))
        out.append(None if found is None else {k: v.tobytes() for k, v in found.items()})
        for obs in (detector.detect(image), tracker.detect(image)):
            out.append(None if obs is None else (obs.pose, obs.object_corners_px.tobytes(), obs.features.tobytes()))
    return out


def test_one_thread_detects_exactly_what_two_do(
    camera: Camera, layout: MarkerLayout, model: KinematicModel, sweep: list[Configuration], restore_threads: None
) -> None:
    frames = _frames(camera, layout, model, sweep)
    cv2.setNumThreads(2)
    as_it_is = MarkerDetector(camera, layout, opencv_threads=None)  # OpenCV's count throughout
    two = _detections(as_it_is, frames)
    cv2.setNumThreads(1)
    one = _detections(as_it_is, frames)
    default = _detections(MarkerDetector(camera, layout), frames)  # one thread, two for the second look
    assert cv2.getNumThreads() == OPENCV_THREADS
    assert sum(x is not None for x in one) > len(one) // 2  # the frames are mostly detected: a real comparison
    assert one == two
    assert default == two


class _Counting:
    """A cv2 ArucoDetector stand-in that records OpenCV's thread count at each call."""

    def __init__(self, inner: object) -> None:
        self.inner = inner
        self.threads: list[int] = []

    def detectMarkers(self, grey: np.ndarray) -> object:  # cv2's name
        self.threads.append(cv2.getNumThreads())
        return self.inner.detectMarkers(grey)  # type: ignore[attr-defined]


def test_the_second_look_runs_on_thorough_threads(
    camera: Camera, layout: MarkerLayout, model: KinematicModel, sweep: list[Configuration], restore_threads: None
) -> None:
    detector = MarkerDetector(camera, layout)
    first, second = _Counting(detector._detector), _Counting(detector._thorough)
    detector._detector, detector._thorough = first, second  # type: ignore[assignment]
    c = sweep[0]
    hidden = RenderOptions(noise_std=2.0, occluders=(Occluder(OccluderKind.BLOB, 0.6),))
    image = render(camera, layout, model.hand, model.obj, c.theta_left_rad, c.theta_right_rad, c.object, hidden, 0)
    assert detector.detect(image) is None  # the object marker hidden: the whole frame is looked at twice
    assert first.threads == [OPENCV_THREADS] and second.threads == [THOROUGH_THREADS] == [2]
    assert cv2.getNumThreads() == OPENCV_THREADS
