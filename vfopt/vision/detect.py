r"""Find the two markers in a frame and measure the object's pose relative to the reference.

Works on any 8-bit frame, rendered or from a real camera: it uses only the camera's
intrinsics (:meth:`Camera.matrix`, ``Camera.distortion``) and the :class:`MarkerLayout`.

1. ``cv2.aruco.ArucoDetector`` (OpenCV >= 4.7 API) finds the markers; its parameters are
   tuned for this scene (one adaptive-threshold window, a threshold constant above the
   sensor noise, sub-pixel corner refinement), see :func:`detector_parameters`, and where a
   marker is missing a second look thresholds as OpenCV's defaults do. It decodes with a
   dictionary of the layout's two markers only, which corrects 3 bit errors (a blob or a
   glare spot over a cell or two) where DICT_4X4_50 corrects 1.
2. :func:`refine_corners` moves each corner to the intersection of straight lines
   fitted, robustly, to the marker's outer edges (``cornerSubPix`` alone leaves the
   corners 0.2 to 0.3 px inside the marker, which costs about a millimetre).
3. ``cv2.solvePnPGeneric`` with ``SOLVEPNP_IPPE_SQUARE`` gives each marker's pose in the
   camera frame, :math:`{}^{C}T_{R}` (reference) and :math:`{}^{C}T_{O}` (object). A square
   seen nearly head-on has two poses (its tilt's sign is ambiguous); of those, the pair
   whose planes are closest to parallel is taken (the object lies flat in the hand), and
   a pair more than ``max_tilt_rad`` (10 deg) apart is rejected as implausible.
4. The object marker in the reference marker's frame is the relative pose

   .. math::

       {}^{R}T_{O} = ({}^{C}T_{R})^{-1}\, {}^{C}T_{O}, \qquad
       {}^{R}p_{O} = R_R^\top (t_O - t_R), \quad {}^{R}R_{O} = R_R^\top R_O,

   projected onto the gripper plane: (x, y) of :math:`{}^{R}p_{O}` and the yaw
   :math:`\operatorname{atan2}(R_{10}, R_{00})` of :math:`{}^{R}R_{O}`. Composed with the
   reference marker's known pose on the gripper this is the object's centre and yaw in
   the gripper frame. It is not the difference of camera-frame yaws (the original
   code's weakness): a camera tilted or rotated with respect to the gripper changes both
   camera-frame poses, not the relative one.

A frame gives ``None``, never an exception, when either marker is not found (out of
view, occluded, too blurred), a marker id appears twice (the pose would be ambiguous), a
marker's edges cannot be refined (part of its border or white margin hidden), or the two
markers' planes disagree by more than ``max_tilt_rad``. A frame of the wrong size or type
is a :class:`ConfigError` (a programming error, not a lost frame).
"""

from __future__ import annotations

import logging
import math
from dataclasses import dataclass
from typing import Any

import numpy as np

from vfopt.errors import ConfigError
from vfopt.model.state import ObjectPose
from vfopt.vision.camera import Camera, FloatArray, is_finite_real
from vfopt.vision.features import features_from_corners
from vfopt.vision.markers import MarkerLayout, layout_dictionary, marker_corners

log = logging.getLogger(__name__)

MAX_TILT_RAD = math.radians(10.0)
"""Largest angle between the two markers' planes of a plausible measurement."""
_UNDISTORT = (3, 30, 1e-9)  # cv2.TERM_CRITERIA_COUNT | EPS: iterate to convergence, not OpenCV's fixed 5 steps


@dataclass(frozen=True, slots=True, eq=False)
class MarkerObservation:
    """What one frame says about the object.

    Attributes
    ----------
    pose
        Object centre and yaw in the gripper frame, from the object marker's pose relative
        to the reference marker (see the module docstring).
    object_corners_px
        (4, 2) corners of the object marker in the image as detected (distorted pixels
        for a real camera), OpenCV's order: top-left, top-right, bottom-right, bottom-left
        of the printed marker.
    features
        IBVS features (u_c, v_c, angle): the object marker's centre (pixels, undistorted)
        and the image angle of its x axis (rad, atan2 in pixel axes, v down), see
        :mod:`vfopt.vision.features`.
    """

    pose: ObjectPose
    object_corners_px: np.ndarray
    features: np.ndarray


def detector_parameters(
    min_side_px: float = 12.0,
    image_side_px: int = 640,
    windows: tuple[int, ...] = (15,),
    constant: float = 15.0,
    polygon_rate: float = 0.03,
) -> Any:
    """``cv2.aruco.DetectorParameters`` tuned for two markers of a few tens of pixels.

    - adaptive-threshold windows ``windows`` (px) instead of (3, 13, 23): one window of
      15 px by default (the markers' cells are 5 to 15 px wide, and one pass is 2-3
      times faster);
    - threshold ``constant`` 15 grey levels instead of 7: with sensor noise of a few grey
      levels the default turns flat regions into speckle whose contours cost half the
      detection time; a printed marker's contrast is far above 15. The second look of
      :meth:`MarkerDetector.find` (:data:`THOROUGH_WINDOWS`, :data:`THOROUGH_CONSTANT`)
      thresholds as OpenCV's defaults do: a glare spot in the border can split the
      marker's outline at one threshold and not at another;
    - ``polygon_rate``, OpenCV's ``polygonalApproxAccuracyRate``: how far (relative to its
      perimeter) an outline may stray from the quadrilateral fitted to it. OpenCV's 0.03 in
      the first look; 0.08 in the second (:data:`THOROUGH_POLYGON_RATE`), where a glare spot
      or a blob dents the outline (the edge refinement then finds the true sides);
    - candidates from ``min_side_px`` up to the whole image: ``minMarkerPerimeterRate`` is
      relative to the image's larger side;
    - ``errorCorrectionRate`` 1: correct as many bit errors as the dictionary allows
      (with the layout's two-marker dictionary, :func:`vfopt.vision.markers.layout_dictionary`,
      3 bits: a blob or glare over a cell or two; OpenCV's default 0.6 of DICT_4X4_50's 1
      bit corrects none);
    - sub-pixel corner refinement (``cornerSubPix``, 5 px window): the start of
      :func:`refine_corners`, and the corners used with ``refine_edges=False``.
    """
    import cv2

    params = cv2.aruco.DetectorParameters()
    params.adaptiveThreshWinSizeMin = min(windows)
    params.adaptiveThreshWinSizeMax = max(windows)
    params.adaptiveThreshWinSizeStep = (max(windows) - min(windows)) // (len(windows) - 1) if len(windows) > 1 else 10
    params.adaptiveThreshConstant = constant
    params.polygonalApproxAccuracyRate = polygon_rate
    params.minMarkerPerimeterRate = 4.0 * min_side_px / image_side_px
    params.maxMarkerPerimeterRate = 4.0
    params.errorCorrectionRate = 1.0
    params.cornerRefinementMethod = cv2.aruco.CORNER_REFINE_SUBPIX
    params.cornerRefinementWinSize = 5
    params.cornerRefinementMaxIterations = 50
    params.cornerRefinementMinAccuracy = 0.005
    return params


THOROUGH_WINDOWS = (3, 13, 23)
THOROUGH_CONSTANT = 7.0
"""Adaptive-threshold windows (px) and constant of the second look at a frame: OpenCV's defaults, so that
every outline OpenCV's default detector would try is tried."""
THOROUGH_POLYGON_RATE = 0.08
"""How far an outline may stray from its quadrilateral in the second look (OpenCV: 0.03); at 0.05 to 0.12
it takes glare over 1 % of the marker from 47 to 49 frames of 50, the pose error unchanged."""
OPENCV_THREADS = 1
"""OpenCV's thread count a :class:`MarkerDetector` sets (process-wide), but for the whole frame's second look
(:data:`THOROUGH_THREADS`). OpenCV runs ``parallel_for_`` bodies (the adaptive threshold of
``detectMarkers``, ``remap``) on a pool of one worker per core, and the workers wait for work actively
after each call. On the 2-core VM, idle, a tracked frame takes the same wall time with one thread as
with two (0.83 ms), the whole frame's first look too (0.49 ms), and the renderer's frame too (1.68 ms),
but with two the process burns twice the CPU time (1.67 ms a tracked frame), taking a core from the
simulator, the controller and every other process. The results do not depend on the count
(``benchmarks/identity.py`` compares whole closed-loop runs sample by sample;
``tests/vision/test_vision_threads.py`` compares detections)."""
THOROUGH_THREADS = 2
"""OpenCV's thread count during the whole frame's second look, restored to :data:`OPENCV_THREADS` after. Its
three threshold windows (:data:`THOROUGH_WINDOWS`) are thresholded in parallel: on the idle 2-core VM
1.0 ms wall with two threads, 1.5 ms with one (the CPU time 2.1 against 1.5 ms). A frame whose object
marker is hidden takes this look, and those frames (about 10 % under ``--faults hardware``) set the
runs' p95: against one thread everywhere, this took the runs' wall-time p95 to 0.90 of it at load 1.6 to 2
(CPU 1.01 to 1.11), 0.96 to 0.99 at load 4 to 5 (benchmarks/README.md, session 8). Changing the count stops
or starts the pool's workers: about 0.06 ms a frame that looks again."""
REGION_SIDE_PX = 160
"""Side of the square region a search around a marker's last position crops (:meth:`MarkerDetector.find`)."""

MAX_BORDER_ERROR_RATE = 0.35
"""Largest share of a marker's border cells that may read white (OpenCV's ``maxErroneousBitsInBorderRate``)."""

Region = tuple[int, int, int, int]
"""A search region of the image: (x0, y0, x1, y1), pixels, end exclusive."""


class MarkerDetector:
    """Detects the reference and object markers and measures the object's pose.

    Parameters
    ----------
    camera
        The camera's intrinsics (and distortion, for a real camera).
    layout
        The marker ids, sizes and the reference marker's pose on the gripper.
    refine_edges
        Refine the detector's corners by fitting lines to the markers' edges
        (:func:`refine_corners`, the default); False keeps ``cornerSubPix``'s corners,
        which are biased (benchmarks/vision.py compares the two).
    max_tilt_rad
        Largest angle between the two markers' planes of a plausible measurement.
    opencv_threads
        OpenCV's thread count, set here process-wide with ``cv2.setNumThreads`` (default
        :data:`OPENCV_THREADS`, 1), and :data:`THOROUGH_THREADS` during the whole frame's second
        look; None leaves OpenCV's setting as it is throughout.

    The cv2 detectors are built once here; :meth:`detect` keeps no state between frames
    (:class:`vfopt.vision.track.MarkerTracker` searches around the last detection first).
    They decode with the layout's two-marker dictionary
    (:func:`~vfopt.vision.markers.layout_dictionary`): only the reference and the object
    marker are looked for, with up to 3 bit errors corrected.
    """

    def __init__(
        self,
        camera: Camera,
        layout: MarkerLayout,
        *,
        refine_edges: bool = True,
        max_tilt_rad: float = MAX_TILT_RAD,
        opencv_threads: int | None = OPENCV_THREADS,
    ) -> None:
        import cv2

        self.camera = camera
        self.layout = layout
        self.refine_edges = refine_edges
        if not (is_finite_real(max_tilt_rad) and 0.0 < max_tilt_rad <= math.pi):
            raise ConfigError(f"expected an angle in (0, pi] rad, found {max_tilt_rad!r}", key="max_tilt_rad")
        self.max_tilt_rad = float(max_tilt_rad)
        if opencv_threads is not None:
            if isinstance(opencv_threads, bool) or not isinstance(opencv_threads, int) or opencv_threads < 1:
                raise ConfigError(
                    f"expected a thread count >= 1 or None, found {opencv_threads!r}", key="opencv_threads"
                )
            cv2.setNumThreads(opencv_threads)
        self.opencv_threads = opencv_threads
        self._cv2 = cv2
        dictionary = layout_dictionary(layout)
        side = max(camera.width_px, camera.height_px)
        self._detector = cv2.aruco.ArucoDetector(dictionary, detector_parameters(image_side_px=side))
        self._thorough = cv2.aruco.ArucoDetector(
            dictionary,
            detector_parameters(image_side_px=side, windows=THOROUGH_WINDOWS, constant=THOROUGH_CONSTANT,
                                polygon_rate=THOROUGH_POLYGON_RATE),
        )
        self._regional = cv2.aruco.ArucoDetector(dictionary, detector_parameters(image_side_px=REGION_SIDE_PX))
        self._ids = (layout.reference_id, layout.object_id)  # the dictionary's indices 0 and 1
        bits = layout.cells - 2
        self._codes = {
            key: np.pad(cv2.aruco.Dictionary.getBitsFromByteList(dictionary.bytesList[i : i + 1], bits), 1)
            for i, key in enumerate(self._ids)
        }  # each marker's cells, black border included, 1 = white, rows from the printed marker's top
        self._max_bit_errors = int(dictionary.maxCorrectionBits)
        self._matrix = camera.matrix()
        self._distortion = camera.distortion_array() if camera.distortion else None
        self._object_points = {
            layout.reference_id: marker_corners(layout.reference_marker_m),
            layout.object_id: marker_corners(layout.object_marker_m),
        }

    def detect(self, image: np.ndarray) -> MarkerObservation | None:
        """The object's pose and image features in ``image``, or None (see the module docstring).

        ``image`` is a (height_px, width_px) uint8 grey frame, or a (height_px, width_px, 3)
        BGR one (converted to grey). A frame of another size is a ConfigError: the
        intrinsics would not apply.
        """
        grey = self.grey(image)
        found = self.find(grey)
        return None if found is None else self.measure(grey, found)[0]

    def find(self, grey: np.ndarray, regions: dict[int, Region] | None = None) -> dict[int, FloatArray] | None:
        """The detector's corners of the layout's markers in ``grey``: {marker id: (4, 2)}.

        Without ``regions``, the whole frame, looked at once with one threshold window and,
        if a marker is missing, again with OpenCV's default thresholds (:data:`THOROUGH_WINDOWS`).
        With ``regions`` ({marker id: (x0, y0, x1, y1)}), only that marker, only in its
        region, with one window. None when a marker appears twice (the pose would be ambiguous);
        a marker not found is left out.
        """
        if regions is not None:
            found: dict[int, FloatArray] = {}
            for key, (x0, y0, x1, y1) in regions.items():
                corners, idx, _ = self._regional.detectMarkers(grey[y0:y1, x0:x1])
                hits = [] if idx is None else [c for c, i in zip(corners, idx.ravel()) if self._ids[int(i)] == key]
                if len(hits) > 1:
                    log.debug("marker %d appears twice; the pose is ambiguous", key)
                    return None
                if hits:
                    found[key] = np.asarray(hits[0], dtype=np.float64).reshape(4, 2) + np.array([x0, y0])
            return found
        got = self._found(*self._detector.detectMarkers(grey)[:2])
        if got is not None and len(got) < 2:
            again = self._found(*self._thorough_look(grey))
            got = again if again is None or len(again) > len(got) else got
        return got

    def _thorough_look(self, grey: np.ndarray) -> tuple[Any, Any]:
        """The whole frame's second look (``detectMarkers`` at OpenCV's default thresholds): (corners, ids)."""
        threads = self.opencv_threads
        if threads is None or threads == THOROUGH_THREADS:
            return self._thorough.detectMarkers(grey)[:2]
        cv2 = self._cv2
        cv2.setNumThreads(THOROUGH_THREADS)
        try:
            return self._thorough.detectMarkers(grey)[:2]
        finally:
            cv2.setNumThreads(threads)

    def measure(
        self, grey: np.ndarray, found: dict[int, FloatArray]
    ) -> tuple[MarkerObservation | None, dict[int, FloatArray]]:
        """The observation from both markers' detected corners, and their refined corners (image pixels).

        (None, ...) when a marker is missing, its edges cannot be refined, or the two
        markers' planes disagree; the corners returned are those refined so far.
        """
        cv2 = self._cv2
        layout = self.layout
        if layout.reference_id not in found or layout.object_id not in found:
            return None, found
        keys = self._ids
        if self.refine_edges:
            refined, ok = refine_corners(grey, np.array([found[k] for k in keys]), layout.cells)  # (np.stack's array)
            if not ok.all():
                log.debug("marker edges could not be refined (occluded or too blurred)")
                return None, found
            found = {k: refined[i] for i, k in enumerate(keys)}
        image_corners = dict(found)
        raw_object = found[layout.object_id]
        if self._distortion is not None:
            for key, pts in found.items():
                found[key] = cv2.undistortPoints(
                    pts.reshape(-1, 1, 2), self._matrix, self._distortion, P=self._matrix, criteria=_UNDISTORT
                ).reshape(4, 2)
        pair = self._consistent_poses(found[layout.reference_id], found[layout.object_id])
        if pair is None:
            return None, image_corners
        (rot_ref, t_ref), (rot_obj, t_obj) = pair
        pose = relative_planar_pose(rot_ref, t_ref, rot_obj, t_obj, layout.reference_pose)
        corners_out = raw_object.copy()
        corners_out.setflags(write=False)
        feats = features_from_corners(found[layout.object_id])
        feats.setflags(write=False)
        return MarkerObservation(pose=pose, object_corners_px=corners_out, features=feats), image_corners

    def reads_as(self, grey: np.ndarray, corners_px: FloatArray, marker_id: int) -> bool:
        """Whether the marker with these image corners reads as ``marker_id``: its code within the bit errors
        the detector corrects, and at most :data:`MAX_BORDER_ERROR_RATE` of its border cells not black.

        Each cell is the mean of 3 x 3 bilinear samples over its middle half (the homography
        of the four corners); a cell is white above the mean of the median black-border cell
        and the median cell that should be white. For a marker found by following its edges
        from a previous frame (:class:`vfopt.vision.track.MarkerTracker`), not by
        ``detectMarkers``' own decoding.
        """
        cv2 = self._cv2
        code = self._codes[marker_id]
        n = code.shape[0]
        square = np.array([[0.0, 0.0], [n, 0.0], [n, n], [0.0, n]], dtype=np.float32)
        homography = cv2.getPerspectiveTransform(square, np.asarray(corners_px, dtype=np.float32))
        sub = (np.arange(3) - 1.0) * 0.25 + 0.5
        cx = (np.arange(n)[:, None] + sub[None, :]).ravel()  # n * 3 sample coordinates along one axis
        gx, gy = np.meshgrid(cx, cx)  # rows: y, columns: x
        pts = cv2.perspectiveTransform(np.stack([gx, gy], axis=-1).reshape(-1, 1, 2).astype(np.float32), homography)
        maps = pts.reshape(3 * n, 3 * n, 2)
        values = cv2.remap(grey, np.ascontiguousarray(maps[..., 0]), np.ascontiguousarray(maps[..., 1]),
                           cv2.INTER_LINEAR, borderMode=cv2.BORDER_REPLICATE).astype(np.float64)
        cells = values.reshape(n, 3, n, 3).mean(axis=(1, 3))
        border = np.ones((n, n), dtype=bool)
        border[1:-1, 1:-1] = False
        white = code == 1
        if not white.any():
            return False
        level = 0.5 * (float(np.median(cells[border])) + float(np.median(cells[white])))
        read = cells > level
        border_errors = int(np.count_nonzero(read[border]))
        bit_errors = int(np.count_nonzero(read[~border] != white[~border]))
        return bit_errors <= self._max_bit_errors and border_errors <= MAX_BORDER_ERROR_RATE * int(border.sum())

    def region(self, corners_px: FloatArray) -> Region:
        """The square search region of :data:`REGION_SIDE_PX` centred on a marker's corners, inside the image."""
        cam = self.camera
        half = REGION_SIDE_PX // 2
        (u0, v0), (u1, v1), (u2, v2), (u3, v3) = np.asarray(corners_px, dtype=float).tolist()
        cu, cv = (u0 + u1 + u2 + u3) / 4.0, (v0 + v1 + v2 + v3) / 4.0  # mean(axis=0): four terms added in order
        x0 = min(max(0, round(cu) - half), max(0, cam.width_px - REGION_SIDE_PX))
        y0 = min(max(0, round(cv) - half), max(0, cam.height_px - REGION_SIDE_PX))
        return x0, y0, min(cam.width_px, x0 + REGION_SIDE_PX), min(cam.height_px, y0 + REGION_SIDE_PX)

    def _found(self, corners: Any, idx: Any) -> dict[int, FloatArray] | None:
        found: dict[int, FloatArray] = {}
        if idx is None:
            return found
        for marker_corners_px, i in zip(corners, idx.ravel()):
            key = self._ids[int(i)]
            if key in found:
                log.debug("marker %d appears twice; the pose is ambiguous", key)
                return None
            found[key] = np.asarray(marker_corners_px, dtype=np.float64).reshape(4, 2)
        return found

    # -- helpers -----------------------------------------------------------------------
    def grey(self, image: np.ndarray) -> np.ndarray:
        """``image`` as the detector's grey frame (a ConfigError for the wrong size or type)."""
        img = np.asarray(image)
        cam = self.camera
        if img.ndim == 3 and img.shape[2] == 3:
            img = self._cv2.cvtColor(img, self._cv2.COLOR_BGR2GRAY)
        if img.ndim != 2 or img.shape != (cam.height_px, cam.width_px):
            raise ConfigError(
                f"expected a ({cam.height_px}, {cam.width_px}) grey or ({cam.height_px}, {cam.width_px}, 3) BGR image "
                f"(the camera's size), found shape {image.shape}",
                key="image",
            )
        if img.dtype != np.uint8:
            raise ConfigError(f"expected an 8-bit (uint8) image, found dtype {img.dtype}", key="image")
        return img

    def _marker_poses(self, marker_id: int, corners_px: FloatArray) -> list[tuple[FloatArray, FloatArray]]:
        """The plausible (R, t) of a marker in the camera frame from its undistorted corners.

        IPPE gives the two poses a square's image allows (nearly equally good when the
        marker faces the camera: its tilt's sign is ambiguous); both are kept unless one
        reprojects clearly worse (twice the better one's error plus 0.2 px).
        """
        cv2 = self._cv2
        count, rvecs, tvecs, errors = cv2.solvePnPGeneric(
            self._object_points[marker_id], corners_px, self._matrix, None, flags=cv2.SOLVEPNP_IPPE_SQUARE
        )
        found = []
        errors = np.asarray(errors).ravel().tolist()
        for i in range(int(count)):  # (the checks on Python floats: ndarray.all() is 3 us a call, a frame's hot path)
            rvec, tvec, err = rvecs[i].ravel(), tvecs[i].ravel(), errors[i]  # (OpenCV's (3, 1) float64 arrays)
            values = rvec.tolist() + tvec.tolist()
            if all(map(math.isfinite, values)) and values[5] > 0 and math.isfinite(err):
                found.append((err, rvec, tvec))
        if not found:
            log.debug("solvePnP found no pose of marker %d", marker_id)
            return []
        best = min(err for err, _, _ in found)
        return [
            (np.asarray(cv2.Rodrigues(rvec)[0], dtype=float), np.asarray(tvec, dtype=float))
            for err, rvec, tvec in found
            if err <= 2.0 * best + 0.2
        ]

    def _consistent_poses(
        self, reference_px: FloatArray, object_px: FloatArray
    ) -> tuple[tuple[FloatArray, FloatArray], tuple[FloatArray, FloatArray]] | None:
        """The reference and object poses whose marker planes are closest to parallel.

        The object lies flat in the hand, so its top face is parallel to the gripper
        plane: of the IPPE candidates, the pair with the smallest angle between the
        markers' normals is the consistent one. A pair more than ``max_tilt_rad`` apart
        is an implausible measurement (corners off by pixels): None.
        """
        refs = self._marker_poses(self.layout.reference_id, reference_px)
        objs = self._marker_poses(self.layout.object_id, object_px)
        best = None
        best_cos = -2.0
        for ref in refs:
            for obj in objs:
                cos = float(ref[0][:, 2] @ obj[0][:, 2])
                if cos > best_cos:
                    best, best_cos = (ref, obj), cos
        if best is None:
            return None
        if best_cos < math.cos(self.max_tilt_rad):
            apart = math.degrees(math.acos(max(-1.0, best_cos)))
            log.debug("the markers' planes are %.1f deg apart: implausible", apart)
            return None
        return best


def relative_planar_pose(
    rot_ref: FloatArray,
    t_ref: FloatArray,
    rot_obj: FloatArray,
    t_obj: FloatArray,
    reference_pose: ObjectPose,
) -> ObjectPose:
    r"""The object's planar pose in the gripper frame from the two markers' camera-frame poses.

    :math:`p = R_R^\top (t_O - t_R)` and :math:`R = R_R^\top R_O` put the object marker in
    the reference marker's frame; (p_x, p_y) and yaw = atan2(R_10, R_00) are its pose in
    the reference marker's plane, and the reference marker's pose on the gripper
    (x_r, y_r, psi_r) takes them to the gripper frame:
    x = x_r + cos(psi_r) p_x - sin(psi_r) p_y, y = y_r + sin(psi_r) p_x + cos(psi_r) p_y,
    yaw = psi_r + atan2(R_10, R_00).

    An error e (rad) in the reference marker's estimated tilt moves the result by about
    e times the object's height (the object marker is that much above the reference's
    plane); an error in its estimated depth scales its offset from the optical axis.
    """
    p = rot_ref.T @ (t_obj - t_ref)
    rel = rot_ref.T @ rot_obj
    yaw_rel = math.atan2(rel[1, 0], rel[0, 0])
    c, s = math.cos(reference_pose.yaw_rad), math.sin(reference_pose.yaw_rad)
    x = reference_pose.x_m + c * p[0] - s * p[1]
    y = reference_pose.y_m + s * p[0] + c * p[1]
    yaw = math.remainder(reference_pose.yaw_rad + yaw_rel, 2.0 * math.pi)
    return ObjectPose(float(x), float(y), float(yaw))


EDGE_SAMPLES = 24
"""Edge profiles per marker side used by :func:`refine_corners`."""
PROFILE_SAMPLES = 21
"""Samples along each profile, across the edge."""
MIN_CONTRAST = 20.0
"""Grey-level difference between a profile's two ends below which it is not an edge."""
SECOND_PASS_PX = 0.5
"""A marker whose corners the first pass moved farther than this is refined once more, from
profiles centred on the first pass's edges (under heavy blur the detector's corners are
pixels off). Where they are close, a second pass adds nothing but noise."""
ROBUST_PASSES = 2
"""Refits of each side's line on the points within 3 robust standard deviations (1.4826 x the median
absolute residual) of the last fit, before the final outlier rejection: a few profiles crossed
by a wire or cut short by a finger at a corner do not drag the side's line."""
MIN_INLIER_PX = 0.2
"""Edge points this close to a side's line are always inliers (noise alone scatters them about 0.05 px)."""
_FINAL_INLIER_PX = 0.2
"""Edge points this close to a side's line are never rejected by the final 2.5 RMS test either."""
MAX_CORNER_MOVE_CELLS = 0.75
"""Largest move of a corner by the refinement, in cells of the detected marker."""
MAX_EDGE_RMS_PX = 0.5
"""Largest RMS distance of a side's edge points from its fitted line for a trusted side."""


_UNIT = np.linspace(-1.0, 1.0, PROFILE_SAMPLES)  # a profile's samples, in half-lengths
_ALONG = np.linspace(0.15, 0.85, EDGE_SAMPLES)  # the profiles' places along a side


Corners = list[list[float]]
"""A marker's four corners as Python floats: [[x0, y0], [x1, y1], [x2, y2], [x3, y3]]."""


def refine_corners(grey: np.ndarray, corners: FloatArray, cells: int) -> tuple[FloatArray, np.ndarray]:
    """Markers' corners from straight lines fitted to their outer edges: (k, 4, 2) in, ((k, 4, 2), (k,) ok) out.

    ``cv2.cornerSubPix`` (the detector's sub-pixel refinement) is biased on a marker's
    L-shaped corners: it pulls them 0.2 to 0.3 px toward the marker's inside (1 to 3 px
    off under heavy blur), which makes each marker look 0.5 % farther away and shifts the
    relative pose by up to a millimetre. Instead, for each side of each marker,
    :data:`EDGE_SAMPLES` intensity profiles across the black border's outer edge (sampled
    bilinearly, between 15 and 85 % of the side, reaching 0.7 cells to either side) give
    the edge's sub-pixel position where the profile crosses halfway between its dark and
    bright ends; a line x = a + b t fitted to them (with one pass of outlier rejection) is
    the side, and adjacent sides intersect in the corners. For an edge blurred by any
    symmetric point spread function the halfway crossing is unbiased. A marker whose
    corners moved by more than :data:`SECOND_PASS_PX` is refined a second time.

    ``ok`` is False for a marker where a side has fewer than a third of its profiles
    clean (occluded, out of view, no white margin), or its edge points scatter more
    than :data:`MAX_EDGE_RMS_PX` about the line, or a corner moved more than
    :data:`MAX_CORNER_MOVE_CELLS` cells (the profiles reach 0.7 cells each way, twice over
    with the second pass, and only the border's outer edge has their polarity, dark inside
    and bright outside; a wire or a blob over the outline can leave the detector's corners
    half a cell inside);
    such a marker's corners are returned unchanged.

    The profiles, their edge positions and the line fits are numpy arrays over all the
    markers' sides; the few values per side around them (each side's direction and normal,
    the corners where the lines meet, the checks) are Python floats: the same operations on
    the same doubles as the arrays they replaced (``tests/vision/test_detect_fast_forms.py``
    holds them to that form), for a fraction of the calls.
    """
    c = np.asarray(corners, dtype=float)
    start: list[Corners] = c.tolist()
    out, ok, shortest = _refine_once(grey, start, cells)
    moves = [_largest_move(a, b) if good else math.nan for a, b, good in zip(out, start, ok)]
    again = [i for i, move in enumerate(moves) if move > SECOND_PASS_PX]
    if again:
        out2, ok2, _ = _refine_once(grey, [out[i] for i in again], cells)
        for j, i in enumerate(again):
            out[i], ok[i] = out2[j], ok2[j]
            moves[i] = _largest_move(out[i], start[i]) if ok[i] else math.nan
    for i in range(len(out)):
        # (every corner's move is finite where ok holds: _refine_once checked it)
        ok[i] = ok[i] and moves[i] <= MAX_CORNER_MOVE_CELLS * (shortest[i] / cells)
    refined = np.array([a if good else b for a, b, good in zip(out, start, ok)]).reshape(c.shape)
    return refined, np.array(ok, dtype=bool)


def _largest_move(a: Corners, b: Corners) -> float:
    """The largest distance between corresponding corners (nan if any is nan, as ndarray.max)."""
    moves = [math.sqrt((p[0] - q[0]) * (p[0] - q[0]) + (p[1] - q[1]) * (p[1] - q[1])) for p, q in zip(a, b)]
    return math.nan if any(m != m for m in moves) else max(moves)


def _refine_once(grey: np.ndarray, markers: list[Corners], cells: int) -> tuple[list[Corners], list[bool], list[float]]:
    """One pass of :func:`refine_corners`: each marker's corners (its own where not ok), whether ok, and its
    shortest side (px)."""
    import cv2

    out = list(markers)
    ok = [False] * len(markers)
    shortest = [math.nan] * len(markers)
    sides: list[tuple[int, list[tuple[float, float]], list[tuple[float, float]], float]] = []
    for i, m in enumerate(markers):
        vecs = [(m[(j + 1) % 4][0] - m[j][0], m[(j + 1) % 4][1] - m[j][1]) for j in range(4)]
        lengths = [math.sqrt(vx * vx + vy * vy) for vx, vy in vecs]
        if not all(0.0 < length < math.inf for length in lengths):
            continue  # a side of no length, or a corner not finite: nan normals, never an ok refinement
        # the centre as c.mean(axis=1) adds the four terms in order; the normal (d_y, -d_x) points away from it
        cx = (m[0][0] + m[1][0] + m[2][0] + m[3][0]) / 4.0
        cy = (m[0][1] + m[1][1] + m[2][1] + m[3][1]) / 4.0
        normals = []
        for j, ((vx, vy), length) in enumerate(zip(vecs, lengths)):
            nx, ny = vy / length, -(vx / length)
            (ax, ay), (bx, by) = m[j], m[(j + 1) % 4]
            side = 0.0 + ((ax + bx) / 2.0 - cx) * nx + ((ay + by) / 2.0 - cy) * ny  # np.add.reduce's order
            sign = 1.0 if side > 0.0 else -1.0 if side < 0.0 else 0.0 if side == 0.0 else math.nan  # np.sign
            normals.append((nx * sign, ny * sign))
        shortest[i] = min(lengths)
        half_px = min(max(0.7 * shortest[i] / cells, 1.5), 6.0)  # the profiles' half-length
        sides.append((i, vecs, normals, half_px))
    if not sides:
        return out, ok, shortest
    k = len(sides)
    # (x, y) first: (2, k, 4), each coordinate's profiles contiguous
    # the corners, side vectors and normals in one array: (3, 2, k, 4)
    c, vec, n = np.array([[markers[i] for i, _, _, _ in sides], [v for _, v, _, _ in sides],
                          [v for _, _, v, _ in sides]]).transpose(0, 3, 1, 2)
    half = np.array([h for _, _, _, h in sides])
    offsets = half[:, None] * _UNIT  # (k, S)
    rows = k * 4 * EDGE_SAMPLES
    # The profiles' points, base + offset * n with base = c + t vec, both coordinates in one array: (2, rows, S)
    # (added straight into float32: each sum rounded once from its double, as astype(np.float32) of the doubles)
    points = np.add((c[..., None] + _ALONG * vec[..., None])[..., None], offsets[:, None, None, :] * n[..., None, None],
                    out=np.empty((2, k, 4, EDGE_SAMPLES, PROFILE_SAMPLES), dtype=np.float32), casting="same_kind")
    map_x, map_y = points.reshape(2, rows, PROFILE_SAMPLES)
    prof = cv2.remap(grey, map_x, map_y, cv2.INTER_LINEAR, borderMode=cv2.BORDER_REPLICATE).astype(np.float64)
    dark = (prof[:, 0] + prof[:, 1]) / 2.0  # the mean of the first two samples, as np.mean adds and divides
    bright = (prof[:, -2] + prof[:, -1]) / 2.0
    level = 0.5 * (dark + bright)
    idx = (prof >= level[:, None]).argmax(axis=1)
    valid = ((bright - dark) > MIN_CONTRAST) & (idx >= 1)
    first = np.maximum(idx, 1)
    at = np.arange(0, rows * PROFILE_SAMPLES, PROFILE_SAMPLES) + first  # the first sample >= level
    flat = prof.ravel()
    p0, p1 = flat[at - 1], flat[at]
    rise = p1 - p0
    rising = rise > 0
    frac = np.where(rising, (level - p0) / np.where(rising, rise, 1.0), 0.5)
    x = ((_UNIT[first - 1] + frac * (2.0 / (PROFILE_SAMPLES - 1))).reshape(k, 4 * EDGE_SAMPLES)
         * half[:, None]).reshape(k, 4, EDGE_SAMPLES)
    w = valid.reshape(k, 4, EDGE_SAMPLES).astype(np.float64)
    a, b, w, rms = _robust_line_fit(_ALONG, x, w)
    clean = (_add(w, axis=-1) >= EDGE_SAMPLES // 3) & (rms <= MAX_EDGE_RMS_PX)
    for (i, vecs, normals, _), a_i, b_i, clean_i in zip(sides, a.tolist(), b.tolist(), clean.tolist()):
        # side j: p(s) = c_j + a_j n_j + s (vec_j + b_j n_j); corner j joins sides j - 1 and j
        m = markers[i]
        point = [(m[j][0] + a_i[j] * normals[j][0], m[j][1] + a_i[j] * normals[j][1]) for j in range(4)]
        direction = [(vecs[j][0] + b_i[j] * normals[j][0], vecs[j][1] + b_i[j] * normals[j][1]) for j in range(4)]
        corners = []
        for j in range(4):
            (px, py), (dx, dy) = point[j - 1], direction[j - 1]
            cross = dx * direction[j][1] - dy * direction[j][0]
            dpx, dpy = point[j][0] - px, point[j][1] - py
            s = (dpx * direction[j][1] - dpy * direction[j][0]) / cross if cross != 0.0 else math.nan
            corners.append([px + s * dx, py + s * dy])
        if all(clean_i) and all(math.isfinite(v) for p in corners for v in p):
            out[i], ok[i] = corners, True
    return out, ok, shortest


_add = np.add.reduce
"""``x.sum(axis=...)`` without ndarray.sum's Python wrapper: the same reduction (pairwise along a row)."""


def _median(values: FloatArray, w: FloatArray) -> FloatArray:
    """The median of ``values`` where ``w`` > 0, along the last axis (0 where there are none): the lower
    middle of the sorted values, picked by plain indexing (``np.take_along_axis`` and ``np.count_nonzero``
    along an axis pick and count the same, through more Python)."""
    used = w > 0
    count = _add(used, axis=-1)
    ordered = np.sort(np.where(used, values, np.inf), axis=-1)
    rows = ordered.reshape(-1, ordered.shape[-1])
    middle = rows[np.arange(len(rows)), (np.maximum(count - 1, 0) // 2).ravel()].reshape(count.shape)
    return np.where(count > 0, middle, 0.0)


def _robust_line_fit(
    t: FloatArray, x: FloatArray, w: FloatArray
) -> tuple[FloatArray, FloatArray, FloatArray, FloatArray]:
    """Each side's line x = a + b t through its edge points (weights ``w``, 0 or 1), robustly: (a, b, the
    final weights, the RMS distance of the points they keep).

    A fit on ``w``, then :data:`ROBUST_PASSES` refits on the points within 3 robust standard deviations of
    the last line (at least :data:`MIN_INLIER_PX`), then one on the points within 2.5 RMS of it (at least
    0.2 px). Each fit's weights are kept: a pass whose inliers are the weights of the line it judged would
    fit that line again, and every pass after it too, so it is not done (the same doubles as doing it:
    tests/vision/test_detect_fast_forms.py; usually every clean profile is an inlier and one fit is all
    the passes do). Where every point of every side lies closer to its line than both floors (0.2 px), no
    test can reject one and that first fit is the answer: returned at once (the usual frame).
    """
    a, b = _line_fit(t, x, w)
    fitted = w
    resid = _residuals(t, x, a, b)
    if bool(((resid < min(MIN_INLIER_PX, _FINAL_INLIER_PX)) | (w == 0.0)).all()):  # (a nan residual is no inlier)
        return a, b, w, _rms(resid, w)
    for _ in range(ROBUST_PASSES):  # refit on the points near the line, judged by the median residual
        keep = w * (resid <= np.maximum(MIN_INLIER_PX, 3.0 * 1.4826 * _median(resid, w))[..., None])
        if not (keep != fitted).any():
            break
        a, b = _line_fit(t, x, keep)
        fitted = keep
        resid = _residuals(t, x, a, b)
    w = w * (resid < np.maximum(_FINAL_INLIER_PX, 2.5 * _rms(resid, w))[..., None])
    if (w != fitted).any():
        a, b = _line_fit(t, x, w)
        resid = _residuals(t, x, a, b)
    return a, b, w, _rms(resid, w)


def _residuals(t: FloatArray, x: FloatArray, a: FloatArray, b: FloatArray) -> FloatArray:
    """|x - (a + b t)| along the last axis: the edge points' distances from their sides' lines."""
    return np.abs(x - a[..., None] - b[..., None] * t)


def _rms(resid: FloatArray, w: FloatArray) -> FloatArray:
    return np.asarray(np.sqrt(_add(w * resid**2, axis=-1) / np.maximum(_add(w, axis=-1), 1.0)))


def _line_fit(t: FloatArray, x: FloatArray, w: FloatArray) -> tuple[FloatArray, FloatArray]:
    """Weighted least squares x = a + b t along the last axis; (a, b) of the leading shape."""
    wt = w * t
    # each sum along a contiguous row of its own (stacking them for one reduction adds a copy, not a saving)
    s0, s1, s2, sx, stx = (_add(v, axis=-1) for v in (w, wt, wt * t, w * x, wt * x))
    det = s0 * s2 - s1 * s1
    det = np.where(np.abs(det) < 1e-12, np.nan, det)
    return (s2 * sx - s1 * stx) / det, (s0 * stx - s1 * sx) / det
