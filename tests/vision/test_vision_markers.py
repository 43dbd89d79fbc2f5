"""The marker layout (vfopt/vision/markers.py): validation, corner order, marker images."""

from __future__ import annotations

import numpy as np
import pytest

from vfopt.errors import ConfigError
from vfopt.model.state import ObjectPose
from vfopt.vision import MarkerLayout
from vfopt.vision.markers import dictionary_size, marker_bits, marker_corners, marker_corners_in_plane, marker_image


def test_default_layout() -> None:
    layout = MarkerLayout()
    assert (layout.dictionary, layout.reference_id, layout.object_id) == ("DICT_4X4_50", 0, 1)
    assert layout.cells == 6  # 4 bits + a one-cell border on each side
    assert layout.object_marker_m < 0.025  # fits on the 2.5 cm cube's top face with a white margin


def test_corners_are_in_opencvs_order_and_turn_with_the_pose() -> None:
    np.testing.assert_allclose(marker_corners(0.02), [[-0.01, 0.01, 0], [0.01, 0.01, 0], [0.01, -0.01, 0],
                                                      [-0.01, -0.01, 0]])
    x, y = marker_corners_in_plane(ObjectPose(0.1, 0.2, np.pi / 2), 0.02)  # +90 deg about +z
    np.testing.assert_allclose(np.stack([x, y], -1), [[0.09, 0.19], [0.09, 0.21], [0.11, 0.21], [0.11, 0.19]],
                               atol=1e-15)


@pytest.mark.parametrize(
    ("name", "bits", "size"),
    [("DICT_4X4_50", 4, 50), ("DICT_6X6_1000", 6, 1000), ("DICT_APRILTAG_36h11", 6, 587),
     ("DICT_APRILTAG_36H11", 6, 587), ("DICT_ARUCO_ORIGINAL", 5, 1024)],
)
def test_dictionaries(name: str, bits: int, size: int) -> None:
    assert (marker_bits(name), dictionary_size(name)) == (bits, size)


@pytest.mark.parametrize(
    ("kwargs", "message"),
    [
        ({"dictionary": "DICT_4X4_51"}, "markers.dictionary: expected a predefined cv2.aruco dictionary"),
        ({"object_id": 50}, r"markers.object_id: expected an integer id in 0..49 \(DICT_4X4_50\), found 50"),
        ({"reference_id": -1}, r"markers.reference_id: expected an integer id in 0..49 \(DICT_4X4_50\), found -1"),
        ({"reference_id": 1}, "markers.object_id: expected two different marker ids, found both = 1"),
        ({"object_marker_m": 0.0}, r"markers.object_marker_m: expected a finite size > 0 \(m\), found 0.0"),
        ({"reference_pose": ObjectPose(float("nan"), 0.0, 0.0)}, "markers.reference_pose: expected a finite pose"),
    ],
)
def test_bad_layouts_say_what_was_expected(kwargs: dict[str, object], message: str) -> None:
    with pytest.raises(ConfigError, match="^" + message):
        MarkerLayout(**kwargs)  # type: ignore[arg-type]


def test_marker_image_is_the_dictionary_marker_with_a_white_margin() -> None:
    cv2 = pytest.importorskip("cv2")
    img = marker_image("DICT_4X4_50", 1, 5, 2)
    assert img.shape == (34, 34) and img.dtype == np.uint8 and not img.flags.writeable
    assert (img[:2] == 255).all() and (img[:, -2:] == 255).all()  # the margin
    assert (img[2:7, 2:32] == 0).all()  # the one-cell black border
    assert marker_image("DICT_4X4_50", 1, 5, 2) is img  # cached
    # OpenCV decodes it as marker 1.
    detector = cv2.aruco.ArucoDetector(cv2.aruco.getPredefinedDictionary(cv2.aruco.DICT_4X4_50))
    _, ids, _ = detector.detectMarkers(cv2.copyMakeBorder(np.ascontiguousarray(img), 20, 20, 20, 20,
                                                          cv2.BORDER_CONSTANT, value=255))
    assert ids is not None and ids.ravel().tolist() == [1]
