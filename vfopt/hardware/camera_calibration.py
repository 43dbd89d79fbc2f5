r"""The camera's calibration: its values, their file, and the ChArUco routine that fits them.

- :class:`CameraCalibration` holds what :class:`vfopt.vision.detect.MarkerDetector` needs
  from a real camera (intrinsics, distortion, image size) and the camera's height above
  the object's top face; :meth:`CameraCalibration.camera` makes the
  :class:`vfopt.vision.camera.Camera` the run loop uses, so the detection code runs on
  these frames unchanged. :func:`save_camera_calibration` / :func:`load_camera_calibration`
  keep it in a small TOML file (units in the keys).
- :func:`calibrate_charuco` fits it from views of a ChArUco board (OpenCV's
  ``CharucoDetector`` and ``calibrateCamera``), minimising the reprojection error

  .. math::

      \min_{K, d, \{R_i, t_i\}} \sum_i \sum_j \lVert x_{ij} - \pi(K, d, R_i X_j + t_i) \rVert^2,

  over the board's chessboard corners :math:`X_j` seen at :math:`x_{ij}` in view
  :math:`i`; its rms (pixels) says how good the fit is (below about 0.5 px for a sharp
  camera). :func:`calibrate_from_images` runs it on a folder of photographs and writes
  the file: ``hardware/README.md`` says how to take them.
"""

from __future__ import annotations

import logging
import os
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from vfopt.errors import ConfigError
from vfopt.hardware.camera import grey_frame
from vfopt.tomlio import TomlTable, read_toml
from vfopt.vision.camera import Camera, is_finite_real
from vfopt.vision.markers import aruco_dictionary

log = logging.getLogger(__name__)

IMAGE_SUFFIXES = (".png", ".jpg", ".jpeg", ".bmp", ".tif", ".tiff")

# ---------------------------------------------------------------------------------------
# Calibration: the values and their file
# ---------------------------------------------------------------------------------------


@dataclass(frozen=True, slots=True)
class CameraCalibration:
    """A real camera's intrinsics and distortion, its image size, and where it is.

    Parameters
    ----------
    width_px, height_px
        Image size the calibration holds for.
    focal_x_px, focal_y_px, principal_u_px, principal_v_px
        The intrinsic matrix K = [[f_x, 0, c_u], [0, f_y, c_v], [0, 0, 1]] (OpenCV's
        convention: pixel centres at integer coordinates).
    distortion
        OpenCV's coefficients (k1, k2, p1, p2[, k3, ...]).
    distance_m
        Camera centre to the object's top face along the optical axis (the paper's 20 cm):
        measure it, calibration cannot.
    centre_x_m, centre_y_m
        Where the optical axis meets the gripper plane, in the gripper frame (only the
        IBVS features use it; the marker detector measures relative to the reference marker).
    rms_px
        The fit's rms reprojection error (None if unknown).
    views
        How many views the fit used (0 if unknown).
    """

    width_px: int
    height_px: int
    focal_x_px: float
    focal_y_px: float
    principal_u_px: float
    principal_v_px: float
    distortion: tuple[float, ...] = ()
    distance_m: float = 0.20
    centre_x_m: float = 0.025
    centre_y_m: float = 0.095
    rms_px: float | None = None
    views: int = 0

    def __post_init__(self) -> None:
        for name in ("focal_x_px", "focal_y_px", "principal_u_px", "principal_v_px"):
            if not is_finite_real(getattr(self, name)):
                raise ConfigError(f"expected a finite number (px), found {getattr(self, name)!r}", key=f"camera.{name}")
        self.camera()  # Camera checks sizes, focal lengths, the principal point and the distortion
        if self.rms_px is not None and not (is_finite_real(self.rms_px) and self.rms_px >= 0):
            raise ConfigError(f"expected a number >= 0 or None, found {self.rms_px!r}", key="fit.rms_px")

    def matrix(self) -> np.ndarray:
        return self.camera().matrix()

    def camera(self) -> Camera:
        """The :class:`vfopt.vision.camera.Camera` the detector and the IBVS features use."""
        matrix = np.array([[self.focal_x_px, 0.0, self.principal_u_px],
                           [0.0, self.focal_y_px, self.principal_v_px],
                           [0.0, 0.0, 1.0]], dtype=float)
        return Camera.from_calibration(
            matrix,
            self.width_px,
            self.height_px,
            self.distortion,
            distance_m=self.distance_m,
            centre_x_m=self.centre_x_m,
            centre_y_m=self.centre_y_m,
        )


_FILE_KEYS = ("camera", "fit")
_CAMERA_KEYS = ("width_px", "height_px", "focal_x_px", "focal_y_px", "principal_u_px", "principal_v_px",
                "distortion", "distance_cm", "centre_x_cm", "centre_y_cm")
_FIT_KEYS = ("rms_px", "views", "board")


def load_camera_calibration(path: str | os.PathLike[str]) -> CameraCalibration:
    """Read a camera calibration file (written by :func:`save_camera_calibration`).

    Raises :class:`ConfigError` naming the file and the key for a missing or bad value.
    """
    source = str(path)
    top = TomlTable(source, "", read_toml(path, "a camera calibration (TOML)"))
    top.check_keys(_FILE_KEYS)
    cam = top.table("camera")
    if cam is None:
        raise top.error("camera", "expected a [camera] table with the intrinsics, found no such table")
    cam.check_keys(_CAMERA_KEYS)
    fit = top.table("fit")
    if fit is not None:
        fit.check_keys(_FIT_KEYS)
    values: dict[str, Any] = {
        "width_px": cam.integer("width_px", 16),
        "height_px": cam.integer("height_px", 16),
    }
    for key in ("focal_x_px", "focal_y_px"):
        values[key] = cam.number(key, "px", positive=True, required=True)
    for key in ("principal_u_px", "principal_v_px"):
        values[key] = cam.number(key, "px", required=True)
    distortion = cam.data.get("distortion", [])
    if not (isinstance(distortion, list) and all(is_finite_real(k) for k in distortion)
            and len(distortion) in (0, 4, 5, 8, 12, 14)):
        raise cam.error("distortion", f"expected 0, 4, 5, 8, 12 or 14 numbers (OpenCV's k1, k2, p1, p2, k3, ...), "
                                      f"found {distortion!r}")
    values["distortion"] = tuple(float(k) for k in distortion)
    distance = cam.number("distance_cm", "cm", positive=True, required=True)
    assert distance is not None
    values["distance_m"] = distance / 100.0
    for key, name in (("centre_x_cm", "centre_x_m"), ("centre_y_cm", "centre_y_m")):
        value = cam.number(key, "cm")
        if value is not None:
            values[name] = value / 100.0
    if fit is not None:
        rms = fit.number("rms_px", "px")
        if rms is not None and rms < 0:
            raise fit.error("rms_px", f"expected a number >= 0 (px), found {rms:g}")
        values["rms_px"] = rms
        values["views"] = fit.integer("views", 0, default=0)
        fit.string("board")
    try:
        return CameraCalibration(**values)
    except ConfigError as exc:
        raise ConfigError(str(exc), source=source) from None


def save_camera_calibration(
    path: str | os.PathLike[str], calibration: CameraCalibration, *, board: CharucoBoardSpec | None = None
) -> None:
    """Write ``calibration`` as TOML (cm for lengths, px for pixels), replacing ``path``."""
    c = calibration
    lines = [
        "# Camera calibration for vfopt (vfopt.hardware.camera_calibration.load_camera_calibration).",
        "# Intrinsics in pixels for images of width_px x height_px; OpenCV's distortion coefficients.",
        "",
        "[camera]",
        f"width_px = {c.width_px}",
        f"height_px = {c.height_px}",
        f"focal_x_px = {_num(c.focal_x_px)}",
        f"focal_y_px = {_num(c.focal_y_px)}",
        f"principal_u_px = {_num(c.principal_u_px)}",
        f"principal_v_px = {_num(c.principal_v_px)}",
        f"distortion = [{', '.join(_num(k) for k in c.distortion)}]",
        f"distance_cm = {_num(c.distance_m * 100)}   # camera centre to the object's top face: measured",
        f"centre_x_cm = {_num(c.centre_x_m * 100)}   # where the optical axis meets the gripper plane",
        f"centre_y_cm = {_num(c.centre_y_m * 100)}",
    ]
    if c.rms_px is not None or c.views or board is not None:
        lines += ["", "[fit]"]
        if c.rms_px is not None:
            lines.append(f"rms_px = {_num(c.rms_px)}   # rms reprojection error")
        lines.append(f"views = {c.views}")
        if board is not None:
            lines.append(f'board = "{board.describe()}"')
    text = "\n".join(lines) + "\n"
    target = Path(path)
    try:
        tmp = target.with_name(f".{target.name}.tmp")
        tmp.write_text(text, encoding="utf-8")
        os.replace(tmp, target)
    except OSError as exc:
        raise ConfigError(f"expected a writable file, found {exc.strerror or exc}", source=str(path)) from None


def _num(x: float) -> str:
    text = f"{float(x):.10g}"
    return text if any(ch in text for ch in ".en") else text + ".0"


# ---------------------------------------------------------------------------------------
# ChArUco calibration
# ---------------------------------------------------------------------------------------


@dataclass(frozen=True, slots=True)
class CharucoBoardSpec:
    """A printed ChArUco board: a chessboard with an ArUco marker in each white square.

    Parameters
    ----------
    squares_x, squares_y
        Squares across and down.
    square_m, marker_m
        Printed side of a square and of a marker (measure the print: only their ratio
        matters for the intrinsics, but the fitted poses are in these units).
    dictionary
        The markers' predefined ``cv2.aruco`` dictionary, by name.
    legacy
        A board printed by OpenCV before 4.6 or by calib.io with an even number of rows
        (``CharucoBoard.setLegacyPattern``).
    """

    squares_x: int = 7
    squares_y: int = 5
    square_m: float = 0.030
    marker_m: float = 0.022
    dictionary: str = "DICT_4X4_50"
    legacy: bool = False

    def __post_init__(self) -> None:
        for name in ("squares_x", "squares_y"):
            value = getattr(self, name)
            if not (isinstance(value, int) and not isinstance(value, bool) and value >= 3):
                raise ConfigError(f"expected an integer >= 3, found {value!r}", key=f"board.{name}")
        if not (is_finite_real(self.square_m) and self.square_m > 0):
            raise ConfigError(f"expected a length > 0 (m), found {self.square_m!r}", key="board.square_m")
        if not (is_finite_real(self.marker_m) and 0 < self.marker_m < self.square_m):
            raise ConfigError(f"expected a marker side > 0 and < the square's {self.square_m:g} m, found "
                              f"{self.marker_m!r}", key="board.marker_m")

    def board(self) -> Any:
        """The ``cv2.aruco.CharucoBoard``."""
        import cv2

        board = cv2.aruco.CharucoBoard((self.squares_x, self.squares_y), self.square_m, self.marker_m,
                                       aruco_dictionary(self.dictionary))
        board.setLegacyPattern(self.legacy)
        return board

    def image(self, square_px: int = 100, margin_px: int = 50) -> np.ndarray:
        """The board to print, ``square_px`` pixels per square with a white margin."""
        size = (self.squares_x * square_px + 2 * margin_px, self.squares_y * square_px + 2 * margin_px)
        return np.asarray(self.board().generateImage(size, marginSize=margin_px, borderBits=1))

    def describe(self) -> str:
        return (f"{self.squares_x}x{self.squares_y} squares of {self.square_m * 100:g} cm, markers "
                f"{self.marker_m * 100:g} cm, {self.dictionary}{' (legacy)' if self.legacy else ''}")


MIN_CORNERS = 6
"""Fewest ChArUco corners a view must show to be used (a homography needs 4; margin for outliers)."""
MIN_VIEWS = 3


def calibrate_charuco(
    frames: Sequence[np.ndarray],
    board: CharucoBoardSpec,
    *,
    distance_m: float = 0.20,
    centre_x_m: float = 0.025,
    centre_y_m: float = 0.095,
    min_corners: int = MIN_CORNERS,
    flags: int = 0,
) -> tuple[CameraCalibration, float]:
    """Fit a camera's intrinsics and distortion from views of a ChArUco board.

    Parameters
    ----------
    frames
        Grey (H, W) or BGR (H, W, 3) uint8 images of the board, all of one size, in
        different poses (tilted up to about 45 deg, across the whole image).
    board
        The printed board.
    distance_m, centre_x_m, centre_y_m
        Where the camera is (:class:`CameraCalibration`): measured, not fitted.
    min_corners
        Views showing fewer corners, or only collinear ones, are skipped.
    flags
        ``cv2.calibrateCamera`` flags (e.g. ``cv2.CALIB_FIX_K3``).

    Returns
    -------
    (calibration, rms_px)
        The calibration (its ``rms_px`` and ``views`` filled in) and the rms
        reprojection error in pixels (the module docstring's objective).

    Raises
    ------
    ConfigError
        Frames of different sizes or types, or fewer than 3 usable views.
    """
    import cv2

    cv_board = board.board()
    detector = cv2.aruco.CharucoDetector(cv_board)
    objects, images = [], []
    size: tuple[int, int] | None = None
    for i, frame in enumerate(frames):
        image = np.asarray(frame)
        if image.dtype != np.uint8 or not (image.ndim == 2 or (image.ndim == 3 and image.shape[2] == 3)):
            raise ConfigError(f"expected (H, W) or (H, W, 3) uint8 images, found shape {image.shape} "
                              f"dtype {image.dtype}", key=f"frames[{i}]")
        grey = grey_frame(image, cv2)
        if size is None:
            size = (grey.shape[1], grey.shape[0])
        elif size != (grey.shape[1], grey.shape[0]):
            raise ConfigError(f"expected every frame {size[0]}x{size[1]}, found {grey.shape[1]}x{grey.shape[0]}",
                              key=f"frames[{i}]")
        corners, ids, _, _ = detector.detectBoard(grey)
        if ids is None or len(ids) < min_corners:
            log.debug("view %d: %d ChArUco corners, skipped", i, 0 if ids is None else len(ids))
            continue
        if cv_board.checkCharucoCornersCollinear(ids):
            log.debug("view %d: collinear corners, skipped", i)
            continue
        obj, img = cv_board.matchImagePoints(corners, ids)
        objects.append(np.asarray(obj, dtype=np.float32).reshape(-1, 1, 3))
        images.append(np.asarray(img, dtype=np.float32).reshape(-1, 1, 2))
    if size is None or len(objects) < MIN_VIEWS:
        raise ConfigError(
            f"expected at least {MIN_VIEWS} views showing >= {min_corners} ChArUco corners of the board "
            f"({board.describe()}), found {len(objects)} of {len(frames)} frames"
        )
    rms, matrix, distortion, _, _ = cv2.calibrateCamera(objects, images, size, None, None, flags=flags)
    k = np.asarray(matrix, dtype=float)
    calibration = CameraCalibration(
        width_px=size[0],
        height_px=size[1],
        focal_x_px=float(k[0, 0]),
        focal_y_px=float(k[1, 1]),
        principal_u_px=float(k[0, 2]),
        principal_v_px=float(k[1, 2]),
        distortion=tuple(float(c) for c in np.asarray(distortion).ravel()),
        distance_m=distance_m,
        centre_x_m=centre_x_m,
        centre_y_m=centre_y_m,
        rms_px=float(rms),
        views=len(objects),
    )
    return calibration, float(rms)


def calibrate_from_images(
    folder: str | os.PathLike[str],
    board: CharucoBoardSpec,
    output: str | os.PathLike[str] | None = None,
    **options: Any,
) -> tuple[CameraCalibration, float]:
    """:func:`calibrate_charuco` on every image in ``folder``; writes ``output`` if given.

    ``options`` go to :func:`calibrate_charuco` (``distance_m``, ``flags``, ...). Images
    are the files ending in .png, .jpg, .jpeg, .bmp, .tif or .tiff, in name order.

    Raises :class:`ConfigError` for a missing folder, no images, or an unreadable one.
    """
    import cv2

    path = Path(folder)
    if not path.is_dir():
        raise ConfigError("expected a folder of board images, found no such folder", source=str(folder))
    files = sorted(p for p in path.iterdir() if p.suffix.lower() in IMAGE_SUFFIXES)
    if not files:
        raise ConfigError(f"expected images ({', '.join(IMAGE_SUFFIXES)}), found none", source=str(folder))
    frames = []
    for file in files:
        image = cv2.imread(str(file), cv2.IMREAD_GRAYSCALE)
        if image is None:
            raise ConfigError("expected an image OpenCV can read, found an unreadable file", source=str(file))
        frames.append(image)
    calibration, rms = calibrate_charuco(frames, board, **options)
    if output is not None:
        save_camera_calibration(output, calibration, board=board)
    log.info("calibrated from %d of %d images: rms %.3f px", calibration.views, len(files), rms)
    return calibration, rms
