"""The two ArUco markers: one printed on the object's top face, one fixed on the gripper.

Each marker has its own frame, the one OpenCV's pose estimation uses: origin at the
marker's centre, x toward the right of the printed marker, y toward its top, z out of the
paper toward the camera. The object marker is printed centred on the object's top face
with its x and y along the object frame's (so its frame is the object frame lifted to the
top face); the reference marker lies on the gripper plane at ``reference_pose``, its x
axis at ``reference_pose.yaw_rad`` from the gripper's +x. Both look upright in the image
at yaw 0, since the camera sees the gripper's +y pointing up.

The corner order is OpenCV's: top-left, top-right, bottom-right, bottom-left of the
printed marker, that is (-s/2, s/2), (s/2, s/2), (s/2, -s/2), (-s/2, -s/2) in the
marker frame (what ``cv2.SOLVEPNP_IPPE_SQUARE`` expects).
"""

from __future__ import annotations

import functools
import math
import numbers
import re
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from vfopt.errors import ConfigError
from vfopt.model.state import ObjectPose
from vfopt.vision.camera import FloatArray, is_finite_real

# The predefined cv2.aruco dictionaries that are not DICT_NxN_M: (bits per side, markers).
_OTHER_DICTIONARIES = {
    "DICT_ARUCO_ORIGINAL": (5, 1024),
    "DICT_APRILTAG_16h5": (4, 30),
    "DICT_APRILTAG_25h9": (5, 35),
    "DICT_APRILTAG_36h10": (6, 2320),
    "DICT_APRILTAG_36h11": (6, 587),
    "DICT_ARUCO_MIP_36h12": (6, 250),
}
_OTHER_DICTIONARIES.update({name.upper(): spec for name, spec in _OTHER_DICTIONARIES.items()})
_DICT_PATTERN = re.compile(r"^DICT_([4-7])X\1_(50|100|250|1000)$")

BORDER_BITS = 1
"""Width of the marker's black border, in cells (OpenCV's default)."""


def _dictionary_spec(name: str) -> tuple[int, int]:
    match = _DICT_PATTERN.match(name) if isinstance(name, str) else None
    if match:
        return int(match.group(1)), int(match.group(2))
    if isinstance(name, str) and name in _OTHER_DICTIONARIES:
        return _OTHER_DICTIONARIES[name]
    raise ConfigError(
        "expected a predefined cv2.aruco dictionary (DICT_4X4_50 ... DICT_7X7_1000, DICT_ARUCO_ORIGINAL, "
        f"DICT_APRILTAG_16h5/25h9/36h10/36h11, DICT_ARUCO_MIP_36h12), found {name!r}",
        key="markers.dictionary",
    )


def dictionary_size(name: str) -> int:
    """How many markers the predefined dictionary ``name`` holds; ConfigError if unknown."""
    return _dictionary_spec(name)[1]


def marker_bits(name: str) -> int:
    """Cells along a marker's side inside its border (4 for DICT_4X4_*); ConfigError if unknown."""
    return _dictionary_spec(name)[0]


@dataclass(frozen=True, slots=True)
class MarkerLayout:
    """Which markers are where.

    Parameters
    ----------
    dictionary
        A predefined ``cv2.aruco`` dictionary, by name.
    reference_id, object_id
        The ids of the reference marker (on the gripper) and of the object marker.
    object_marker_m
        Side of the object marker (black border included), printed centred on the
        object's top face with its axes along the object's.
    reference_marker_m
        Side of the reference marker.
    reference_pose
        Centre and yaw of the reference marker in the gripper frame, on the gripper plane.
        The default, (-7.5, 2.5) cm, is a bracket left of the left finger's base: outside
        the fan the fingers and the object sweep over the whole feasible workspace of the
        reference hand, and inside the default camera's view (tests/vision checks both).
        Between the pivots near the palm, the fingers cover the marker whenever they lean
        over it.
    """

    dictionary: str = "DICT_4X4_50"
    reference_id: int = 0
    object_id: int = 1
    object_marker_m: float = 0.018
    reference_marker_m: float = 0.02
    reference_pose: ObjectPose = field(default=ObjectPose(-0.075, 0.025, 0.0))

    def __post_init__(self) -> None:
        size = dictionary_size(self.dictionary)
        for name in ("reference_id", "object_id"):
            value = getattr(self, name)
            if not isinstance(value, numbers.Integral) or isinstance(value, bool) or not 0 <= int(value) < size:
                raise ConfigError(
                    f"expected an integer id in 0..{size - 1} ({self.dictionary}), found {value!r}",
                    key=f"markers.{name}",
                )
        if self.reference_id == self.object_id:
            raise ConfigError(
                f"expected two different marker ids, found both = {self.object_id}", key="markers.object_id"
            )
        for name in ("object_marker_m", "reference_marker_m"):
            value = getattr(self, name)
            if not (is_finite_real(value) and value > 0):
                raise ConfigError(f"expected a finite size > 0 (m), found {value!r}", key=f"markers.{name}")
        pose = self.reference_pose
        if not all(is_finite_real(v) for v in (pose.x_m, pose.y_m, pose.yaw_rad)):
            raise ConfigError(f"expected a finite pose, found {pose}", key="markers.reference_pose")

    @property
    def cells(self) -> int:
        """Cells along a marker's side, border included (6 for DICT_4X4_*)."""
        return marker_bits(self.dictionary) + 2 * BORDER_BITS


def marker_corners(side_m: float) -> FloatArray:
    """The (4, 3) corners of a marker of side ``side_m`` in its own frame, OpenCV's order."""
    h = side_m / 2.0
    return np.array([[-h, h, 0.0], [h, h, 0.0], [h, -h, 0.0], [-h, -h, 0.0]])


def marker_corners_in_plane(pose: ObjectPose, side_m: float) -> tuple[FloatArray, FloatArray]:
    """Gripper-frame (x, y) of the corners of a marker centred at ``pose``, each of shape (4,)."""
    local = marker_corners(side_m)
    c, s = math.cos(pose.yaw_rad), math.sin(pose.yaw_rad)
    x = pose.x_m + c * local[:, 0] - s * local[:, 1]
    y = pose.y_m + s * local[:, 0] + c * local[:, 1]
    return x, y


def aruco_dictionary(name: str) -> Any:
    """The ``cv2.aruco.Dictionary`` called ``name`` (imports cv2)."""
    import cv2

    dictionary_size(name)  # a clear error for an unknown name
    return cv2.aruco.getPredefinedDictionary(getattr(cv2.aruco, name))


@functools.lru_cache(maxsize=32)
def marker_image(dictionary: str, marker_id: int, cell_px: int, margin_px: int) -> np.ndarray:
    """The printed marker as a read-only uint8 image: 0 black, 255 white.

    ``cell_px`` pixels per cell, with a white margin of ``margin_px`` around the black
    border. Cached: the renderer asks for the same few images at every frame (the cache
    holds immutable arrays, so it is not shared mutable state).
    """
    import cv2

    cells = marker_bits(dictionary) + 2 * BORDER_BITS
    side_px = cells * cell_px
    img = cv2.aruco.generateImageMarker(aruco_dictionary(dictionary), marker_id, side_px, borderBits=BORDER_BITS)
    if margin_px > 0:
        img = cv2.copyMakeBorder(img, margin_px, margin_px, margin_px, margin_px, cv2.BORDER_CONSTANT, value=255)
    img = np.ascontiguousarray(img, dtype=np.uint8)
    img.setflags(write=False)
    return img


def layout_dictionary(layout: MarkerLayout) -> Any:
    """A ``cv2.aruco.Dictionary`` of only the layout's two markers (index 0: reference, 1: object).

    A frame can only show these two, so the detector need not tell them from the 48 other
    markers of ``DICT_4X4_50``: with two codes the nearest one is far more certain. Its
    ``maxCorrectionBits`` is (h - 1) // 2, h the smallest Hamming distance between the two
    codes in any of their four rotations and between each code and its own rotations: the
    bit errors a decoder can correct without ever confusing them (h = 8, so 3 bits, for ids
    0 and 1 of ``DICT_4X4_50``, where the whole dictionary corrects 1 bit and OpenCV's
    default ``errorCorrectionRate`` 0.6 none). A blob or a glare spot over a cell or two
    flips bits, and this is what keeps such a marker readable.
    """
    import cv2

    full = aruco_dictionary(layout.dictionary)
    bits = marker_bits(layout.dictionary)
    rows = np.stack([full.bytesList[layout.reference_id], full.bytesList[layout.object_id]])
    codes = [cv2.aruco.Dictionary.getBitsFromByteList(rows[i : i + 1], bits) for i in range(2)]
    distance = min(
        [int(np.count_nonzero(np.rot90(codes[0], k) != codes[1])) for k in range(4)]
        + [int(np.count_nonzero(np.rot90(c, k) != c)) for c in codes for k in (1, 2, 3)]
    )
    return cv2.aruco.Dictionary(np.ascontiguousarray(rows), bits, max(0, (distance - 1) // 2))
