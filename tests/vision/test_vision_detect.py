"""ArUco detection and the relative pose (vfopt/vision/detect.py), on rendered and synthetic frames.

The must-show of issue 5: over a sweep of feasible configurations across the workspace,
all four orientation labels, both sliding modes and mid-roll, with noise and blur on,
the pose is recovered within 0.5 mm and 1 deg.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from vfopt.errors import ConfigError
from vfopt.model import KinematicModel
from vfopt.model.state import Configuration, ObjectPose
from vfopt.vision import Camera, MarkerDetector, MarkerLayout, RenderOptions, desired_features, render
from vfopt.vision.detect import refine_corners, relative_planar_pose
from vfopt.vision.markers import marker_corners, marker_corners_in_plane, marker_image

cv2 = pytest.importorskip("cv2", reason="detection needs OpenCV: pip install 'vfopt[vision]'")

NOISY = RenderOptions(noise_std=3.0, blur_px=0.8)
POSITION_TOL_M = 0.0005
YAW_TOL_RAD = math.radians(1.0)


def pose_error(measured: ObjectPose, true: ObjectPose) -> tuple[float, float]:
    """(position error m, |yaw error| rad), the yaw compared modulo a full turn."""
    return measured.distance_to(true), abs(math.remainder(measured.yaw_rad - true.yaw_rad, 2.0 * math.pi))


def _frame(camera: Camera, layout: MarkerLayout, model: KinematicModel, c: Configuration,
           options: RenderOptions = NOISY, rng: np.random.Generator | int | None = 0) -> np.ndarray:
    return render(camera, layout, model.hand, model.obj, c.theta_left_rad, c.theta_right_rad, c.object, options, rng)


def test_pose_recovered_over_the_sweep_with_noise_and_blur(
    camera: Camera, layout: MarkerLayout, model: KinematicModel, detector: MarkerDetector, sweep: list[Configuration]
) -> None:
    rng = np.random.default_rng(11)
    errors = []
    for c in sweep:
        obs = detector.detect(_frame(camera, layout, model, c, rng=rng))
        assert obs is not None, c
        errors.append(pose_error(obs.pose, c.object))
        # The features are those of the true pose (what IBVS compares against desired_features).
        s_true = desired_features(camera, layout, c.object)
        assert np.abs(obs.features[:2] - s_true[:2]).max() < 0.3
        assert abs(math.remainder(obs.features[2] - s_true[2], 2 * math.pi)) < YAW_TOL_RAD
    pos, yaw = np.array(errors).T
    assert {c.state.quarter_turns for c in sweep} == {0, 1, 2, 3}
    assert pos.max() < POSITION_TOL_M, f"max position error {pos.max() * 1e3:.3f} mm"
    assert yaw.max() < YAW_TOL_RAD, f"max yaw error {math.degrees(yaw.max()):.3f} deg"
    # Measured: max about 0.15 mm and 0.2 deg; a regression to cornerSubPix corners gives ~1 mm.
    assert pos.mean() < 0.15e-3


def test_edge_refinement_removes_the_corner_bias(
    camera: Camera, layout: MarkerLayout, model: KinematicModel, detector: MarkerDetector, sweep: list[Configuration]
) -> None:
    plain = MarkerDetector(camera, layout, refine_edges=False)
    refined_err, plain_err = [], []
    for i, c in enumerate(sweep[::4]):
        img = _frame(camera, layout, model, c, rng=i)
        refined_err.append(pose_error(detector.detect(img).pose, c.object)[0])  # type: ignore[union-attr]
        plain_err.append(pose_error(plain.detect(img).pose, c.object)[0])  # type: ignore[union-attr]
    assert np.mean(plain_err) > 3 * np.mean(refined_err)


def test_the_observation(camera: Camera, layout: MarkerLayout, model: KinematicModel, detector: MarkerDetector,
                         sweep: list[Configuration]) -> None:
    c = sweep[0]
    obs = detector.detect(_frame(camera, layout, model, c, RenderOptions()))
    assert obs is not None
    assert obs.object_corners_px.shape == (4, 2) and obs.features.shape == (3,)
    assert not obs.object_corners_px.flags.writeable and not obs.features.flags.writeable
    u, v = camera.project(c.object.x_m, c.object.y_m)
    assert np.allclose(obs.object_corners_px.mean(axis=0), [u, v], atol=0.3)
    assert -math.pi <= obs.pose.yaw_rad <= math.pi
    # A BGR frame gives the same answer.
    bgr = cv2.cvtColor(_frame(camera, layout, model, c, RenderOptions()), cv2.COLOR_GRAY2BGR)
    again = detector.detect(bgr)
    assert again is not None and again.pose.distance_to(obs.pose) < 1e-9


@pytest.mark.parametrize("occlusion", [0.05, 0.3, 1.0])
def test_an_occluded_object_marker_gives_none(camera: Camera, layout: MarkerLayout, model: KinematicModel,
                                              detector: MarkerDetector, sweep: list[Configuration],
                                              occlusion: float) -> None:
    options = RenderOptions(noise_std=3.0, blur_px=0.8, occlusion=occlusion)
    for c in sweep[::9]:
        assert detector.detect(_frame(camera, layout, model, c, options)) is None


def test_a_marker_out_of_view_gives_none(camera: Camera, layout: MarkerLayout, model: KinematicModel,
                                         detector: MarkerDetector, sweep: list[Configuration]) -> None:
    c = sweep[0]
    # The object drawn ever closer to, then across, the image's right edge (the renderer draws any pose).
    seen = {True: 0, False: 0}
    for x in np.linspace(0.11, 0.14, 13):
        pose = ObjectPose(float(x), 0.1, 0.2)
        img = render(camera, layout, model.hand, model.obj, c.theta_left_rad, c.theta_right_rad, pose, NOISY, 0)
        obs = detector.detect(img)
        u, _ = camera.project(*marker_corners_in_plane(pose, layout.object_marker_m))
        if u.max() < camera.width_px - 5:  # in view
            seen[True] += 1
            assert obs is not None and pose_error(obs.pose, pose)[0] < POSITION_TOL_M, x
        elif u.max() > camera.width_px:  # partly out of view
            seen[False] += 1
            assert obs is None, x
    assert seen[True] >= 3 and seen[False] >= 3
    # The reference marker out of view: a camera moved right by 4 cm.
    moved = Camera(centre_x_m=camera.centre_x_m + 0.04)
    img = _frame(moved, layout, model, c)
    assert MarkerDetector(moved, layout).detect(img) is None


def test_missing_or_duplicated_markers_give_none(camera: Camera, layout: MarkerLayout, model: KinematicModel,
                                                 detector: MarkerDetector, sweep: list[Configuration]) -> None:
    assert detector.detect(np.full((480, 640), 128, dtype=np.uint8)) is None
    img = _frame(camera, layout, model, sweep[0])
    # A detector that expects other ids finds neither of its markers.
    assert MarkerDetector(camera, MarkerLayout(reference_id=5, object_id=6)).detect(img) is None
    # The object marker twice: the pose would be ambiguous.
    left = ObjectPose(0.0, 0.1, 0.0)
    right = ObjectPose(0.07, 0.1, 0.0)
    c = sweep[0]
    a = render(camera, layout, model.hand, model.obj, c.theta_left_rad, c.theta_right_rad, left)
    b = render(camera, layout, model.hand, model.obj, c.theta_left_rad, c.theta_right_rad, right)
    assert detector.detect(a) is not None and detector.detect(b) is not None
    split = int(camera.project(0.035, 0.0)[0])
    both = np.ascontiguousarray(np.concatenate([a[:, :split], b[:, split:]], axis=1))
    _, ids, _ = cv2.aruco.ArucoDetector(cv2.aruco.getPredefinedDictionary(cv2.aruco.DICT_4X4_50)).detectMarkers(both)
    assert sorted(ids.ravel().tolist()) == [0, 1, 1]
    assert detector.detect(both) is None


def test_bad_frames_are_config_errors(detector: MarkerDetector) -> None:
    with pytest.raises(ConfigError, match=r"max_tilt_rad: expected an angle in \(0, pi\] rad, found 0.0"):
        MarkerDetector(Camera(), MarkerLayout(), max_tilt_rad=0.0)
    with pytest.raises(ConfigError, match=r"image: expected a \(480, 640\) grey or \(480, 640, 3\) BGR image "
                                          r"\(the camera's size\), found shape \(240, 320\)"):
        detector.detect(np.zeros((240, 320), dtype=np.uint8))
    with pytest.raises(ConfigError, match="image: expected an 8-bit \\(uint8\\) image, found dtype float64"):
        detector.detect(np.zeros((480, 640)))


def _rotation(rx: float, ry: float, rz: float) -> np.ndarray:
    return cv2.Rodrigues(np.array([rx, ry, rz]))[0]  # type: ignore[no-any-return]


def test_relative_pose_ignores_where_the_camera_is() -> None:
    # Camera-frame poses of the two markers for a gripper seen from an arbitrary camera.
    reference = ObjectPose(-0.07, 0.02, 0.3)
    obj = ObjectPose(0.03, 0.09, 1.1)
    height = 0.025

    def marker_in_camera(pose: ObjectPose, z: float, cam_r: np.ndarray, cam_t: np.ndarray):  # type: ignore[no-untyped-def]
        r_g = _rotation(0.0, 0.0, pose.yaw_rad)
        return cam_r @ r_g, cam_r @ np.array([pose.x_m, pose.y_m, z]) + cam_t

    for angles, t in (((math.pi, 0.0, 0.0), (0.0, 0.1, 0.22)), ((2.9, 0.3, -0.8), (0.02, 0.05, 0.3))):
        cam_r = _rotation(*angles)
        rr, tr = marker_in_camera(reference, 0.0, cam_r, np.array(t))
        ro, to = marker_in_camera(obj, height, cam_r, np.array(t))
        got = relative_planar_pose(rr, tr, ro, to, reference)
        assert got.distance_to(obj) < 1e-12
        assert math.remainder(got.yaw_rad - obj.yaw_rad, 2 * math.pi) == pytest.approx(0.0, abs=1e-12)


def _synthetic_view(k: np.ndarray, cam_r: np.ndarray, cam_t: np.ndarray, layout: MarkerLayout, obj: ObjectPose,
                    height_m: float, rng: np.random.Generator, object_tilt_rad: float = 0.0) -> np.ndarray:
    """A frame from an arbitrarily placed camera: the two markers on white plates, blurred and noisy.

    ``object_tilt_rad`` tilts the object's top face about its own x axis (an object not lying flat).
    """
    img = np.full((480, 640), 70, dtype=np.uint8)
    for pose, side, z, marker_id, tilt in (
        (layout.reference_pose, layout.reference_marker_m, 0.0, layout.reference_id, 0.0),
        (obj, layout.object_marker_m, height_m, layout.object_id, object_tilt_rad),
    ):
        c, s = math.cos(pose.yaw_rad), math.sin(pose.yaw_rad)

        def image_of(local: np.ndarray, c: float = c, s: float = s, p: ObjectPose = pose, z: float = z,
                     tilt: float = tilt) -> np.ndarray:
            ly, lz = local[:, 1] * math.cos(tilt), local[:, 1] * math.sin(tilt)
            g = np.stack([p.x_m + c * local[:, 0] - s * ly, p.y_m + s * local[:, 0] + c * ly, z + lz], axis=-1)
            p = (g @ cam_r.T + cam_t) @ k.T
            return (p[:, :2] / p[:, 2:]).astype(np.float32)

        plate = image_of(marker_corners(side * 1.4))
        cv2.fillConvexPoly(img, np.round(plate * 16).astype(np.int32), 225, cv2.LINE_AA, 4)
        src = (25 + marker_image(layout.dictionary, marker_id, 12, 2).astype(float) * (200 / 255)).astype(np.uint8)
        lo, hi = 1.5, 2 + 6 * 12 - 0.5
        h = cv2.getPerspectiveTransform(np.array([[lo, lo], [hi, lo], [hi, hi], [lo, hi]], np.float32),
                                        image_of(marker_corners(side)))
        cv2.warpPerspective(src, h, (640, 480), dst=img, flags=cv2.INTER_LINEAR, borderMode=cv2.BORDER_TRANSPARENT)
    img = cv2.GaussianBlur(img, (0, 0), 0.8)
    return np.clip(img + rng.normal(0.0, 3.0, img.shape) + 0.5, 0, 255).astype(np.uint8)


def test_a_tilted_real_camera_is_fine(layout: MarkerLayout) -> None:
    """Only the intrinsics reach the detector: a camera tilted 8 deg, turned 25 deg and offset works."""
    k = np.array([[640.0, 0.0, 331.0], [0.0, 636.0, 244.0], [0.0, 0.0, 1.0]])
    camera = Camera.from_calibration(k, 640, 480)  # placement fields left at their defaults: unused
    detector = MarkerDetector(camera, layout)
    rng = np.random.default_rng(3)
    cam_r = _rotation(0.0, 0.0, 0.45) @ _rotation(math.radians(8.0), 0.0, 0.0) @ np.diag([1.0, -1.0, -1.0])
    worst = (0.0, 0.0)
    for obj in (ObjectPose(0.02, 0.07, 0.2), ObjectPose(-0.01, 0.10, -1.4), ObjectPose(0.05, 0.09, 2.8)):
        cam_t = -cam_r @ np.array([0.0, 0.07, 0.25])  # camera centre above the gripper
        obs = detector.detect(_synthetic_view(k, cam_r, cam_t, layout, obj, 0.025, rng))
        assert obs is not None
        err = pose_error(obs.pose, obj)
        worst = (max(worst[0], err[0]), max(worst[1], err[1]))
    assert worst[0] < POSITION_TOL_M and worst[1] < YAW_TOL_RAD


def test_lens_distortion_is_undone(camera: Camera, layout: MarkerLayout, model: KinematicModel,
                                   sweep: list[Configuration]) -> None:
    """A barrel-distorted frame: accurate with the distortion coefficients; without, millimetres off or rejected."""
    dist = np.array([-0.25, 0.08, 0.0, 0.0, 0.0])
    k = camera.matrix()
    # Each pixel of the distorted frame shows the ideal frame at its undistorted position.
    grid = np.stack(np.meshgrid(np.arange(640.0), np.arange(480.0)), axis=-1).reshape(-1, 1, 2)
    criteria = (cv2.TERM_CRITERIA_COUNT | cv2.TERM_CRITERIA_EPS, 30, 1e-9)
    ideal_at = cv2.undistortPoints(grid, k, dist, P=k, criteria=criteria).reshape(480, 640, 2).astype(np.float32)
    distorted_camera = Camera(distortion=tuple(dist))
    with_dist, without = MarkerDetector(distorted_camera, layout), MarkerDetector(camera, layout)
    good, bad = [], []
    for c in sweep[1::6]:
        ideal = _frame(camera, layout, model, c, RenderOptions(blur_px=0.8))
        img = cv2.remap(ideal, ideal_at[..., 0], ideal_at[..., 1], cv2.INTER_LINEAR)
        good.append(pose_error(with_dist.detect(img).pose, c.object)[0])  # type: ignore[union-attr]
        ignorant = without.detect(img)  # None when the markers' planes disagree by more than 10 deg
        bad.append(math.inf if ignorant is None else pose_error(ignorant.pose, c.object)[0])
    assert max(good) < POSITION_TOL_M
    assert min(bad) > 2e-3


def test_markers_in_planes_far_from_parallel_are_rejected(layout: MarkerLayout) -> None:
    """An object marker tilted 25 deg out of the gripper plane is an implausible measurement."""
    k = Camera().matrix()
    cam_r = np.diag([1.0, -1.0, -1.0])
    cam_t = -cam_r @ np.array([0.0, 0.07, 0.25])
    obj = ObjectPose(0.02, 0.08, 0.3)
    strict = MarkerDetector(Camera(), layout)
    lenient = MarkerDetector(Camera(), layout, max_tilt_rad=math.radians(40.0))
    flat = _synthetic_view(k, cam_r, cam_t, layout, obj, 0.025, np.random.default_rng(0))
    tilted = _synthetic_view(k, cam_r, cam_t, layout, obj, 0.025, np.random.default_rng(0), math.radians(25.0))
    assert strict.detect(flat) is not None
    assert strict.detect(tilted) is None
    assert lenient.detect(tilted) is not None


def test_heavy_noise_gives_none_or_a_good_pose(camera: Camera, layout: MarkerLayout, model: KinematicModel,
                                              detector: MarkerDetector, sweep: list[Configuration]) -> None:
    """Noise 10 and blur 2 px: some frames are lost, none is reported grossly wrong."""
    rng = np.random.default_rng(2)
    options = RenderOptions(noise_std=10.0, blur_px=2.0)
    errors = []
    for c in sweep:
        obs = detector.detect(_frame(camera, layout, model, c, options, rng))
        if obs is not None:
            errors.append(pose_error(obs.pose, c.object)[0])
    assert len(errors) >= 0.6 * len(sweep)
    assert max(errors) < 1.5e-3


def test_refine_corners_fixes_corners_pixels_off(camera: Camera, layout: MarkerLayout, model: KinematicModel,
                                                 detector: MarkerDetector, sweep: list[Configuration]) -> None:
    c = sweep[3]
    img = _frame(camera, layout, model, c, RenderOptions(blur_px=1.0))
    u, v = camera.project(*marker_corners_in_plane(c.object, layout.object_marker_m))
    truth = np.stack([u, v], axis=-1)
    start = truth + np.array([[1.5, -1.0], [-1.2, 0.8], [0.9, 1.4], [-1.4, -1.1]])  # inside half a cell (9 px)
    refined, ok = refine_corners(img, start[None], layout.cells)
    assert ok.tolist() == [True]
    assert np.abs(refined[0] - truth).max() < 0.05
    # A finger over one side of the marker's edge (4 px either side): the only edge there is the finger's,
    # 4 px out. Refined onto it, the marker is a 54 x 58 px rectangle, a square tilted by 21 deg, and the
    # measurement refuses it (the planes' check), even started from the true corners.
    mid, centre = (truth[0] + truth[1]) / 2, truth.mean(axis=0)
    out = (mid - centre) / np.linalg.norm(mid - centre)
    band = np.stack([truth[0] + 4 * out, truth[1] + 4 * out, truth[1] - 4 * out, truth[0] - 4 * out])
    covered = cv2.fillConvexPoly(img.copy(), np.round(band * 16).astype(np.int32), 30, cv2.LINE_AA, 4)
    refined, ok = refine_corners(covered, truth[None], layout.cells)
    assert not ok[0] or np.abs(refined[0] - truth).max() > 2.0  # not the marker's own edge
    found = detector.find(img)
    assert found is not None
    found[layout.object_id] = truth
    assert detector.measure(img, found)[0] is not None
    assert detector.measure(covered, found)[0] is None
