"""Occluders over the object marker: how they are drawn, and detection that tolerates them.

vfopt/vision/render.py (:class:`Occluder`), detect.py (the layout's two-marker dictionary,
the refinement's checks) and track.py (:class:`MarkerTracker`: regions first, markers
followed from their last corners).
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from vfopt.errors import ConfigError
from vfopt.model import KinematicModel, Mode
from vfopt.model.state import Configuration, FingerState, ObjectPose
from vfopt.vision import Camera, MarkerDetector, MarkerLayout, RenderOptions, render
from vfopt.vision.markers import layout_dictionary
from vfopt.vision.render import Occluder, OccluderKind, _area_beyond
from vfopt.vision.track import MarkerTracker

cv2 = pytest.importorskip("cv2", reason="rendering and detection need OpenCV: pip install 'vfopt[vision]'")

CAMERA_DEFAULTS = RenderOptions(noise_std=2.0, blur_px=0.7)  # the simulated camera's (vfopt.sim.CameraSettings)
SHARES = (0.01, 0.05, 0.10)


def frame(camera: Camera, layout: MarkerLayout, model: KinematicModel, c: Configuration, options: RenderOptions,
          rng: np.random.Generator | int | None = 0, pose: ObjectPose | None = None) -> np.ndarray:
    return render(camera, layout, model.hand, model.obj, c.theta_left_rad, c.theta_right_rad,
                  c.object if pose is None else pose, options, rng)


def marker_samples(camera: Camera, layout: MarkerLayout, pose: ObjectPose, n: int = 80) -> tuple[np.ndarray, ...]:
    """Image points of an n x n grid over the object marker, and the grid in marker-side units."""
    g = (np.arange(n) + 0.5) / n - 0.5
    lx, ly = np.meshgrid(g, g)
    c, s = math.cos(pose.yaw_rad), math.sin(pose.yaw_rad)
    side = layout.object_marker_m
    x = pose.x_m + side * (c * lx - s * ly)
    y = pose.y_m + side * (s * lx + c * ly)
    u, v = camera.project(x, y)
    return u, v, lx, ly


def opencv_finds_both(default: object, image: np.ndarray) -> bool:
    _, ids, _ = default.detectMarkers(image)  # type: ignore[attr-defined]
    return ids is not None and {0, 1} <= set(ids.ravel().tolist())


@pytest.fixture(scope="module")
def opencv_default() -> object:
    return cv2.aruco.ArucoDetector(cv2.aruco.getPredefinedDictionary(cv2.aruco.DICT_4X4_50))


# -- drawing -----------------------------------------------------------------------------------


@pytest.mark.parametrize("kind", list(OccluderKind))
@pytest.mark.parametrize("share", [0.02, 0.10, 0.30])
def test_an_occluder_hides_its_share_of_the_marker(camera: Camera, layout: MarkerLayout, model: KinematicModel,
                                                   sweep: list[Configuration], kind: OccluderKind,
                                                   share: float) -> None:
    c = sweep[5]
    occluder = Occluder.random(kind, share, np.random.default_rng(3))
    plain = frame(camera, layout, model, c, RenderOptions(), None)
    hidden = frame(camera, layout, model, c, RenderOptions(occluders=(occluder,)), None)
    u, v, lx, ly = marker_samples(camera, layout, c.object)
    px = (np.round(v).astype(int), np.round(u).astype(int))
    if kind is OccluderKind.GLARE:
        covered = hidden[px] >= 250  # saturated core
    else:
        covered = np.abs(hidden[px].astype(int) - 40) <= 3  # the occluder's grey
        covered &= np.abs(plain[px].astype(int) - 40) > 3
    if kind is OccluderKind.FINGER_EDGE:
        n = (math.cos(occluder.angle_rad), math.sin(occluder.angle_rad))
        inside = lx * n[0] + ly * n[1] >= occluder.edge_offset()
    else:
        inside = np.hypot(lx - occluder.x, ly - occluder.y) <= occluder.radius
    assert inside.mean() == pytest.approx(share, abs=0.01)  # the geometry hides the share asked for
    # what the frame shows: the occluder where the geometry says, within a pixel's antialiasing
    assert covered.mean() == pytest.approx(share, abs=0.25 * share + 0.005), (covered.mean(), share)
    assert np.count_nonzero(covered & ~inside) <= 0.1 * np.count_nonzero(inside) + 20
    far = np.ones(plain.shape, dtype=bool)
    reach = 130  # a finger edge's polygon reaches 1.5 marker sides (81 px) from the centre in x and y
    far[int(v.min()) - reach:int(v.max()) + reach, int(u.min()) - reach:int(u.max()) + reach] = False
    assert np.array_equal(plain[far], hidden[far])  # nothing drawn away from the marker


def test_the_edge_offset_leaves_the_share_beyond_the_line() -> None:
    for angle in np.linspace(0.0, 2.0 * math.pi, 13):
        for share in (0.001, 0.05, 0.5, 0.99):
            edge = Occluder(OccluderKind.FINGER_EDGE, share, angle_rad=float(angle))
            n = (math.cos(angle), math.sin(angle))
            assert _area_beyond(n, edge.edge_offset()) == pytest.approx(share, abs=1e-9)


def test_random_occluders_are_seeded_and_discs_stay_on_the_marker() -> None:
    a = [Occluder.random(k, 0.1, np.random.default_rng(4)) for k in OccluderKind]
    assert a == [Occluder.random(k, 0.1, np.random.default_rng(4)) for k in OccluderKind]
    assert a != [Occluder.random(k, 0.1, np.random.default_rng(5)) for k in OccluderKind]
    rng = np.random.default_rng(0)
    for _ in range(200):
        disc = Occluder.random(OccluderKind.BLOB, float(rng.uniform(0, 0.7)), rng)
        assert max(abs(disc.x), abs(disc.y)) + disc.radius <= 0.5 + 1e-9


@pytest.mark.parametrize(("kwargs", "message"), [
    ({"kind": "blob", "share": 0.1}, r"render.occluders.kind: expected an OccluderKind, found 'blob'"),
    ({"kind": OccluderKind.BLOB, "share": 1.2}, r"render.occluders.share: expected a share in \[0, 1\], found 1.2"),
    ({"kind": OccluderKind.GLARE, "share": 0.9}, r"expected a share <= pi/4 for a disc inside the marker"),
    ({"kind": OccluderKind.BLOB, "share": 0.1, "x": 0.4}, r"render.occluders.x: expected the disc inside the marker"),
    ({"kind": OccluderKind.FINGER_EDGE, "share": 0.1, "angle_rad": math.inf}, r"render.occluders.angle_rad"),
])
def test_bad_occluders_say_what_was_expected(kwargs: dict[str, object], message: str) -> None:
    with pytest.raises(ConfigError, match=message):
        Occluder(**kwargs)  # type: ignore[arg-type]
    with pytest.raises(ConfigError, match=r"render.occluders: expected a tuple of Occluder"):
        RenderOptions(occluders=(0.1,))  # type: ignore[arg-type]


# -- detection under occlusion -----------------------------------------------------------------


def test_the_layout_dictionary_holds_only_the_two_markers() -> None:
    layout = MarkerLayout()
    d = layout_dictionary(layout)
    full = cv2.aruco.getPredefinedDictionary(cv2.aruco.DICT_4X4_50)
    assert d.bytesList.shape[0] == 2 and d.maxCorrectionBits == 3 and full.maxCorrectionBits == 1
    assert np.array_equal(d.bytesList[1], full.bytesList[layout.object_id])
    assert layout_dictionary(MarkerLayout(reference_id=5, object_id=17)).maxCorrectionBits == 2


@pytest.mark.parametrize("kind", list(OccluderKind))
def test_detection_under_occlusion_wherever_opencv_detects(
    camera: Camera, layout: MarkerLayout, model: KinematicModel, detector: MarkerDetector,
    sweep: list[Configuration], opencv_default: object, kind: OccluderKind,
) -> None:
    """At 1, 5 and 10 % of the marker hidden: every frame OpenCV's default detector reads, vfopt measures too,
    and well."""
    rng = np.random.default_rng({OccluderKind.FINGER_EDGE: 1, OccluderKind.BLOB: 2, OccluderKind.GLARE: 3}[kind])
    for share in SHARES:
        ours = theirs = 0
        for c in sweep[::3]:
            occluder = Occluder.random(kind, share, rng)
            image = frame(camera, layout, model, c, RenderOptions(noise_std=2.0, blur_px=0.7, occluders=(occluder,)),
                          rng)
            obs = detector.detect(image)
            opencv = opencv_finds_both(opencv_default, image)
            theirs += opencv
            ours += obs is not None
            assert obs is not None or not opencv, (share, occluder)
            if obs is not None:
                assert obs.pose.distance_to(c.object) < 1e-3, (share, occluder)
                assert abs(math.remainder(obs.pose.yaw_rad - c.object.yaw_rad, 2 * math.pi)) < math.radians(1.0)
        assert ours >= theirs
        if kind is not OccluderKind.FINGER_EDGE:  # bits flipped by a disc: corrected (measured 85-100 %); OpenCV none
            assert ours >= 0.6 * len(sweep[::3]) and (share < 0.05 or ours > theirs), (share, ours, theirs)


def test_a_wire_across_or_a_blob_on_a_corner_no_longer_loses_the_marker(
    camera: Camera, layout: MarkerLayout, model: KinematicModel, detector: MarkerDetector,
    sweep: list[Configuration], opencv_default: object,
) -> None:
    """The issue's cases: a 1 px wire across the marker, a 2-4 px blob on a corner."""
    rng = np.random.default_rng(8)
    ours = theirs = 0
    for c in sweep[::2]:
        image = frame(camera, layout, model, c, RenderOptions(blur_px=0.7), rng)
        u, v = camera.project(c.object.x_m, c.object.y_m)
        a = float(rng.uniform(0, math.pi))
        ends = [(round((u + k * 60 * math.cos(a)) * 16), round((v + k * 60 * math.sin(a)) * 16)) for k in (-1, 1)]
        cv2.line(image, ends[0], ends[1], 40, 1, cv2.LINE_AA, 4)
        image = np.clip(image + rng.normal(0.0, 2.0, image.shape), 0, 255).astype(np.uint8)
        obs = detector.detect(image)
        opencv = opencv_finds_both(opencv_default, image)
        assert obs is not None or not opencv
        ours, theirs = ours + (obs is not None), theirs + opencv
        if obs is not None:
            assert obs.pose.distance_to(c.object) < 0.5e-3
    assert ours >= theirs and ours >= 0.6 * len(sweep[::2])  # measured: 12 of 18, as many as OpenCV
    for c in sweep[::4]:  # a blob 3 px across, in a corner of the marker
        r = math.sqrt(0.0025 / math.pi)
        sx, sy = rng.choice([-1.0, 1.0], 2)
        blob = Occluder(OccluderKind.BLOB, 0.0025, x=float(sx * (0.5 - r)), y=float(sy * (0.5 - r)))
        obs = detector.detect(frame(camera, layout, model, c, RenderOptions(noise_std=2.0, blur_px=0.7,
                                                                            occluders=(blob,)), rng))
        assert obs is not None and obs.pose.distance_to(c.object) < 0.5e-3


def test_nothing_is_read_where_the_object_marker_is_not(camera: Camera, layout: MarkerLayout,
                                                        model: KinematicModel, detector: MarkerDetector,
                                                        sweep: list[Configuration]) -> None:
    """Up to 3 bit errors corrected, yet a hidden object marker is not found elsewhere in the scene."""
    rng = np.random.default_rng(9)
    for c in sweep:
        covered = Occluder(OccluderKind.FINGER_EDGE, 1.0)
        image = frame(camera, layout, model, c, RenderOptions(noise_std=3.0, blur_px=0.8, occluders=(covered,)), rng)
        assert detector.detect(image) is None
        found = detector.find(image)
        assert found is not None and layout.object_id not in found and layout.reference_id in found


# -- the tracker ---------------------------------------------------------------------------------


def moving(model: KinematicModel, start: Configuration, frames: int, step_m: float) -> list[Configuration]:
    """The object sliding along the right finger, ``step_m`` per frame."""
    out = []
    for i in range(frames):
        state = FingerState(start.state.d_left_m, start.state.d_right_m + i * step_m, start.state.quarter_turns)
        out.append(model.configuration(state, start.mode))
    return out


def test_the_tracker_searches_the_region_first_and_measures_as_the_full_frame_does(
    camera: Camera, layout: MarkerLayout, model: KinematicModel, detector: MarkerDetector,
    sweep: list[Configuration],
) -> None:
    rng = np.random.default_rng(12)
    start = next(c for c in sweep if c.mode.value == "slide_right" and c.state.d_right_m < 0.1)
    tracker = MarkerTracker(detector)
    for c in moving(model, start, 20, 0.0005):
        image = frame(camera, layout, model, c, CAMERA_DEFAULTS, rng)
        tracked, full = tracker.detect(image), detector.detect(image)
        assert tracked is not None and full is not None
        assert tracked.pose.distance_to(full.pose) < 0.1e-3
        assert tracked.pose.distance_to(c.object) < 0.5e-3
    assert (tracker.stats.full, tracker.stats.regional, tracker.stats.missed) == (1, 19, 0)
    # A jump far out of the region: found in the whole frame.
    far = next(c for c in sweep if c.object.distance_to(start.object) > 0.03)
    obs = tracker.detect(frame(camera, layout, model, far, CAMERA_DEFAULTS, rng))
    assert obs is not None and obs.pose.distance_to(far.object) < 0.5e-3 and tracker.stats.full == 2
    # The camera bumped by 8 px: the reference marker is not where it was, found again in the whole frame.
    image = frame(camera, layout, model, far, CAMERA_DEFAULTS, rng)
    shifted = np.full_like(image, 60)
    shifted[:, 8:] = image[:, :-8]
    obs = tracker.detect(shifted)
    assert obs is not None and obs.pose.distance_to(far.object) < 0.5e-3 and tracker.stats.full == 3
    tracker.reset()
    assert tracker.stats.regional == 0


def test_the_tracker_follows_a_marker_a_finger_edge_hides_from_detection(
    camera: Camera, layout: MarkerLayout, model: KinematicModel, detector: MarkerDetector,
    sweep: list[Configuration], opencv_default: object,
) -> None:
    rng = np.random.default_rng(13)
    followed = lost_by_detection = 0
    for c0 in [c for c in sweep if c.mode is not Mode.ROTATE][::3]:
        tracker = MarkerTracker(detector)
        edge = Occluder.random(OccluderKind.FINGER_EDGE, 0.01, rng)
        step = 0.0003 if c0.state.d_right_m < 0.1 else -0.0003
        for i, c in enumerate(moving(model, c0, 6, step)):
            options = RenderOptions(noise_std=2.0, blur_px=0.7, occluders=(edge,) if i >= 2 else ())
            image = frame(camera, layout, model, c, options, rng)
            obs = tracker.detect(image)
            if i < 2:
                continue
            alone = detector.detect(image)
            assert alone is not None or not opencv_finds_both(opencv_default, image)
            lost_by_detection += alone is None
            if obs is not None:
                assert obs.pose.distance_to(c.object) < 1e-3
                followed += alone is None
    assert lost_by_detection > 30
    assert followed >= 0.3 * lost_by_detection  # measured: about half of the frames at 1 %
    no_follow = MarkerTracker(detector, follow_frames=0)
    c = sweep[0]
    no_follow.detect(frame(camera, layout, model, c, CAMERA_DEFAULTS, rng))
    edge = Occluder(OccluderKind.FINGER_EDGE, 0.02, angle_rad=math.radians(45.0))
    image = frame(camera, layout, model, c, RenderOptions(noise_std=2.0, blur_px=0.7, occluders=(edge,)), rng)
    if detector.detect(image) is None:
        assert no_follow.detect(image) is None and no_follow.stats.followed == 0
