"""Camera capture from a video file, the calibration file, and ChArUco calibration on synthetic views.

The ChArUco views are rendered exactly: for every pixel of a camera with known intrinsics
and distortion, the ray through it is intersected with the board's plane in a known pose
and the printed board image is sampled there (a homography of the undistorted rays).
"""

from __future__ import annotations

import math
import time
from pathlib import Path

import numpy as np
import pytest

cv2 = pytest.importorskip("cv2")

from vfopt.errors import CommunicationError, ConfigError, UnknownNameError  # noqa: E402
from vfopt.hardware.camera import CaptureCamera, FrameSource  # noqa: E402
from vfopt.hardware.camera_calibration import (  # noqa: E402
    CameraCalibration,
    CharucoBoardSpec,
    calibrate_charuco,
    calibrate_from_images,
    load_camera_calibration,
    save_camera_calibration,
)
from vfopt.model import KinematicModel, Mode  # noqa: E402
from vfopt.model.state import FingerState  # noqa: E402
from vfopt.vision import Camera, MarkerDetector, MarkerLayout, render  # noqa: E402

W, H = 640, 480
TRUE = CameraCalibration(W, H, 610.0, 605.0, 322.5, 236.0, (-0.12, 0.05, 0.001, -0.0008, 0.0))
BOARD = CharucoBoardSpec()  # 7 x 5 squares of 3 cm, 2.2 cm DICT_4X4_50 markers
FOCAL_TOLERANCE = 0.005  # relative
PRINCIPAL_TOLERANCE_PX = 3.0


class TickClock:
    """A clock that moves 1 s every time it is read: capture times show the order frames came in."""

    def __init__(self) -> None:
        self.t = 0.0

    def now(self) -> float:
        self.t += 1.0
        return self.t

    def sleep(self, seconds: float) -> None:
        raise AssertionError("the capture thread must not sleep on the clock")


# -- synthetic ChArUco views -----------------------------------------------------------


def _rotation(ax: float, ay: float, az: float) -> np.ndarray:
    def r(v: list[float]) -> np.ndarray:
        return cv2.Rodrigues(np.array(v, dtype=float))[0]

    return r([0, 0, az]) @ r([0, ay, 0]) @ r([ax, 0, 0])


def board_views(truth: CameraCalibration, board: CharucoBoardSpec, square_px: int = 80, margin_px: int = 40) -> list:
    """Nine views: head-on, tilted 26 deg four ways, and four toward the image corners."""
    printed = board.image(square_px, margin_px)
    u, v = np.meshgrid(np.arange(truth.width_px, dtype=float), np.arange(truth.height_px, dtype=float))
    pixels = np.stack([u.ravel(), v.ravel()], axis=1).reshape(-1, 1, 2)
    rays = cv2.undistortPoints(pixels, truth.matrix(), np.asarray(truth.distortion), criteria=(3, 50, 1e-12))
    rays = np.column_stack([rays.reshape(-1, 2), np.ones(pixels.shape[0])]).T
    centre = np.array([board.squares_x * board.square_m / 2, board.squares_y * board.square_m / 2, 0.0])
    poses = [(0, 0, 0, 0, 0, 0.32), (0.45, 0, 0.1, 0, 0, 0.34), (-0.45, 0, -0.1, 0, 0, 0.34),
             (0, 0.45, 0.15, 0, 0, 0.34), (0, -0.45, -0.15, 0, 0, 0.34)]
    poses += [(0.3 * sy, -0.3 * sx, 0.2 * sx * sy, 0.09 * sx, 0.065 * sy, 0.36) for sx in (-1, 1) for sy in (-1, 1)]
    scale = square_px / board.square_m
    frames = []
    for ax, ay, az, ox, oy, z in poses:
        rot = _rotation(ax, ay, az)
        t = np.array([ox, oy, z]) - rot @ centre
        b = np.linalg.solve(np.column_stack([rot[:, 0], rot[:, 1], t]), rays)  # board (X, Y, 1) up to scale
        map_x = (margin_px - 0.5 + b[0] / b[2] * scale).reshape(truth.height_px, truth.width_px).astype(np.float32)
        map_y = (margin_px - 0.5 + b[1] / b[2] * scale).reshape(truth.height_px, truth.width_px).astype(np.float32)
        img = cv2.remap(printed, map_x, map_y, cv2.INTER_LINEAR, borderMode=cv2.BORDER_CONSTANT, borderValue=110)
        frames.append(cv2.GaussianBlur(img, (0, 0), 0.6))  # a little optical blur
    return frames


@pytest.fixture(scope="module")
def views() -> list:
    return board_views(TRUE, BOARD)


def test_charuco_calibration_recovers_the_intrinsics_of_synthetic_views(views: list) -> None:
    cal, rms = calibrate_charuco(views, BOARD, distance_m=0.2)
    errors = {
        "focal_x": cal.focal_x_px / TRUE.focal_x_px - 1,
        "focal_y": cal.focal_y_px / TRUE.focal_y_px - 1,
        "principal_u_px": cal.principal_u_px - TRUE.principal_u_px,
        "principal_v_px": cal.principal_v_px - TRUE.principal_v_px,
    }
    print("ChArUco recovery:", {k: round(e, 5) for k, e in errors.items()}, "rms", round(rms, 4), "px,",
          "k1", round(cal.distortion[0], 4))
    assert abs(errors["focal_x"]) < FOCAL_TOLERANCE and abs(errors["focal_y"]) < FOCAL_TOLERANCE
    assert abs(errors["principal_u_px"]) < PRINCIPAL_TOLERANCE_PX
    assert abs(errors["principal_v_px"]) < PRINCIPAL_TOLERANCE_PX
    assert 0 < rms < 0.3 and cal.rms_px == rms and cal.views == len(views)
    assert (cal.width_px, cal.height_px, cal.distance_m) == (W, H, 0.2)
    assert len(cal.distortion) == 5 and abs(cal.distortion[0] - TRUE.distortion[0]) < 0.03


def test_a_wrong_board_or_too_few_views_is_a_clear_error(views: list) -> None:
    with pytest.raises(ConfigError, match=r"expected at least 3 views showing >= 6 ChArUco corners .* found 2 of 2"):
        calibrate_charuco(views[:2], BOARD)
    other = CharucoBoardSpec(dictionary="DICT_5X5_50")
    with pytest.raises(ConfigError, match="found 0 of 9 frames"):
        calibrate_charuco(views, other)
    with pytest.raises(ConfigError, match=r"frames\[1\]: expected every frame 640x480, found 320x240"):
        calibrate_charuco([views[0], views[1][:240, :320]], BOARD)
    with pytest.raises(ConfigError, match=r"board\.marker_m"):
        CharucoBoardSpec(square_m=0.02, marker_m=0.03)


def test_calibrating_from_a_folder_writes_a_file_that_loads_back(tmp_path: Path, views: list) -> None:
    folder = tmp_path / "shots"
    folder.mkdir()
    for i, view in enumerate(views[:6]):
        cv2.imwrite(str(folder / f"view{i:02d}.png"), view)
    (folder / "notes.txt").write_text("not an image", encoding="utf-8")
    out = tmp_path / "camera.toml"
    cal, rms = calibrate_from_images(folder, BOARD, out, distance_m=0.215)
    assert cal.views == 6 and rms == cal.rms_px
    loaded = load_camera_calibration(out)
    assert loaded.distance_m == pytest.approx(0.215)
    for name in ("focal_x_px", "focal_y_px", "principal_u_px", "principal_v_px", "rms_px"):
        assert getattr(loaded, name) == pytest.approx(getattr(cal, name), rel=1e-9)
    assert loaded.distortion == pytest.approx(cal.distortion, rel=1e-9, abs=1e-12)
    assert f'board = "{BOARD.describe()}"' in out.read_text(encoding="utf-8")
    with pytest.raises(ConfigError, match="no such folder"):
        calibrate_from_images(tmp_path / "none", BOARD)
    with pytest.raises(ConfigError, match="found none"):
        calibrate_from_images(tmp_path / "shots" / "..", BOARD)  # tmp_path holds no images, only folders and toml


# -- the calibration file --------------------------------------------------------------


def test_the_calibration_file_round_trips_and_makes_the_detector_s_camera(tmp_path: Path) -> None:
    path = tmp_path / "camera.toml"
    cal = CameraCalibration(W, H, 601.25, 600.5, 318.75, 241.125, (-0.1, 0.02, 0.0, 0.0, 0.0), distance_m=0.2,
                            rms_px=0.21, views=14)
    save_camera_calibration(path, cal)
    assert load_camera_calibration(path) == cal
    camera = cal.camera()
    assert isinstance(camera, Camera)
    assert camera.matrix() == pytest.approx(np.array([[601.25, 0, 318.75], [0, 600.5, 241.125], [0, 0, 1]]))
    assert camera.distortion == cal.distortion and camera.distance_m == 0.2
    MarkerDetector(camera, MarkerLayout())  # the detector takes it as it is


@pytest.mark.parametrize(
    ("old", "new", "message"),
    [
        ("focal_x_px = 601.25", "focal_x_px = -1", r"camera.focal_x_px: expected a number > 0 \(px\), found -1"),
        ("width_px = 640", "width_px = 8", "camera.width_px: expected an integer >= 16, found 8"),
        ("distortion = [-0.1, 0.02, 0.0, 0.0, 0.0]", "distortion = [1, 2]",
         r"camera.distortion: expected 0, 4, 5, 8, 12 or 14 numbers"),
        ("distance_cm = 20.0", "distance_mm = 200", "camera.distance_mm"),
        ("principal_v_px = 241.125\n", "", "camera.principal_v_px: expected a number \\(px\\), found no such key"),
    ],
)
def test_a_bad_calibration_file_names_the_file_and_the_key(tmp_path: Path, old: str, new: str, message: str) -> None:
    path = tmp_path / "camera.toml"
    save_camera_calibration(path, CameraCalibration(W, H, 601.25, 600.5, 318.75, 241.125,
                                                    (-0.1, 0.02, 0.0, 0.0, 0.0)))
    text = path.read_text(encoding="utf-8")
    assert old in text
    path.write_text(text.replace(old, new), encoding="utf-8")
    with pytest.raises(ConfigError, match=rf"^{path}: {message}") as info:
        load_camera_calibration(path)
    assert "\n" not in str(info.value)
    if "distance_mm" in new:
        assert isinstance(info.value, UnknownNameError)


# -- capture ---------------------------------------------------------------------------


def write_video(path: Path, frames: list[np.ndarray], fps: float = 30.0) -> Path:
    """A lossless (FFV1) video of grey frames, as VideoCapture will play it back."""
    h, w = frames[0].shape
    writer = cv2.VideoWriter(str(path), cv2.VideoWriter_fourcc(*"FFV1"), fps, (w, h), False)
    if not writer.isOpened():
        pytest.skip("this OpenCV cannot write FFV1 video")
    for frame in frames:
        writer.write(frame)
    writer.release()
    return path


def numbered_frames(n: int, w: int = 64, h: int = 48) -> list[np.ndarray]:
    return [np.full((h, w), 5 * k, dtype=np.uint8) for k in range(n)]


def wait_until(condition, timeout_s: float = 5.0) -> None:  # type: ignore[no-untyped-def]
    deadline = time.monotonic() + timeout_s
    while not condition():
        assert time.monotonic() < deadline, "timed out"
        time.sleep(0.005)


def test_capture_keeps_only_the_newest_grey_frame_with_its_capture_time(tmp_path: Path) -> None:
    video = write_video(tmp_path / "count.avi", numbered_frames(40))
    clock = TickClock()
    camera = CaptureCamera(str(video), clock=clock, width=64, height=48, fps=400.0)
    assert camera.latest() == (None, None)  # nothing opened in the constructor
    assert isinstance(camera, FrameSource)
    with camera:
        frame, t = camera.latest()  # open() waited for the first frame
        assert frame is not None and t is not None
        assert frame.shape == (48, 64) and frame.dtype == np.uint8 and not frame.flags.writeable
        seen = [(int(frame[0, 0]), t)]
        wait_until(lambda: camera.ended)
        last, t_last = camera.latest()
        assert last is not None and t_last is not None
        seen.append((int(last[0, 0]), t_last))
        stats = camera.stats
    assert seen[0][0] % 5 == 0 and seen[0][0] < 5 * 39  # an early frame (the first, unless the thread ran ahead)
    assert seen[1][0] == 5 * 39 and seen[1][1] > seen[0][1]  # then the newest: the last of the file
    # every frame was stored; all but the two that were read were replaced unread
    assert stats.captured == 40 and stats.overwritten == 38 and stats.failed_reads == 0
    assert camera.latest()[0] is last  # close() keeps the last frame


def test_a_file_is_paced_like_a_camera(tmp_path: Path) -> None:
    video = write_video(tmp_path / "paced.avi", numbered_frames(11))
    start = time.monotonic()
    with CaptureCamera(str(video), width=None, height=None, fps=50.0) as camera:
        wait_until(lambda: camera.ended)
    assert time.monotonic() - start >= 10 / 50.0 * 0.9  # 10 frame periods after the first, at least


def test_capture_errors_say_what_and_where(tmp_path: Path) -> None:
    with pytest.raises(ConfigError, match=r"camera.index: expected a camera device or a video file, found no such"):
        CaptureCamera(str(tmp_path / "none.avi")).open()
    with pytest.raises(CommunicationError, match=r"^camera on /dev/vf-no-camera: no such device"):
        CaptureCamera("/dev/vf-no-camera").open()
    video = write_video(tmp_path / "small.avi", numbered_frames(3))
    with pytest.raises(ConfigError, match=r"expected 640x480 frames \(the camera calibration's size\), found 64x48"):
        CaptureCamera(str(video)).open()
    (tmp_path / "junk.avi").write_bytes(b"not a video")
    with pytest.raises(CommunicationError, match=r"^camera on .*junk.avi: cannot open it as a video"):
        CaptureCamera(str(tmp_path / "junk.avi"), width=None, height=None).open()


def test_the_detector_runs_unchanged_on_captured_frames(tmp_path: Path) -> None:
    model = KinematicModel()
    layout = MarkerLayout()
    ideal = Camera()
    configs = [model.configuration(FingerState(d, d, 0), Mode.SLIDE_RIGHT) for d in (0.08, 0.09, 0.10)]
    frames = [render(ideal, layout, model.hand, model.obj, c.theta_left_rad, c.theta_right_rad, c.object)
              for c in configs]
    video = write_video(tmp_path / "scene.avi", frames)
    calibration = CameraCalibration(W, H, ideal.fx, ideal.fy, ideal.cu, ideal.cv, distance_m=ideal.distance_m)
    detector = MarkerDetector(calibration.camera(), layout)
    with CaptureCamera(str(video), fps=1000.0) as camera:
        first, _ = camera.latest()
        wait_until(lambda: camera.ended)
        last, _ = camera.latest()
    for frame, config in ((first, configs[0]), (last, configs[-1])):
        assert frame is not None
        seen = detector.detect(frame)
        assert seen is not None
        assert math.hypot(seen.pose.x_m - config.object.x_m, seen.pose.y_m - config.object.y_m) < 0.001
