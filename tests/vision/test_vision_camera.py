"""The pinhole camera model (vfopt/vision/camera.py): projection, its inverse, intrinsics, validation."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

from vfopt.errors import ConfigError
from vfopt.vision import Camera

CAMERA = Camera()


def test_optical_axis_meets_the_plane_at_the_configured_centre() -> None:
    u, v = CAMERA.project(0.025, 0.095)
    assert (float(u), float(v)) == (319.5, 239.5)


def test_gripper_x_is_image_u_and_gripper_y_is_image_minus_v() -> None:
    # 1 mm at 20 cm with f = 600 px is 3 px.
    u0, v0 = CAMERA.project(0.025, 0.095)
    u1, v1 = CAMERA.project(0.026, 0.095)
    u2, v2 = CAMERA.project(0.025, 0.096)
    assert float(u1 - u0) == pytest.approx(3.0) and float(v1 - v0) == pytest.approx(0.0)
    assert float(u2 - u0) == pytest.approx(0.0) and float(v2 - v0) == pytest.approx(-3.0)


def test_a_farther_plane_looks_smaller_by_the_depth_ratio() -> None:
    u_near, _ = CAMERA.project(np.array([0.035, 0.015]), 0.095)
    u_far, _ = CAMERA.project(np.array([0.035, 0.015]), 0.095, depth_m=0.225)
    assert float(u_near[0] - u_near[1]) == pytest.approx(60.0)
    assert float(u_far[0] - u_far[1]) == pytest.approx(60.0 * 0.200 / 0.225)


def test_matrix_is_the_intrinsics_and_broadcasts_over_arrays() -> None:
    k = CAMERA.matrix()
    np.testing.assert_allclose(k, [[600.0, 0.0, 319.5], [0.0, 600.0, 239.5], [0.0, 0.0, 1.0]])
    x = np.linspace(-0.05, 0.1, 12).reshape(3, 4)
    u, v = CAMERA.project(x, 0.1)
    assert u.shape == (3, 4) and v.shape == (3, 4)
    # K applied to camera-frame points (x - x0, -(y - y0), Z) gives the same pixels.
    p = np.stack([x - 0.025, np.full_like(x, -(0.1 - 0.095)), np.full_like(x, 0.2)], axis=-1) @ k.T
    np.testing.assert_allclose(u, p[..., 0] / p[..., 2])
    np.testing.assert_allclose(v, p[..., 1] / p[..., 2])


@given(
    st.floats(-0.2, 0.2),
    st.floats(-0.2, 0.3),
    st.floats(0.05, 1.0),
    st.floats(100.0, 2000.0),
    st.floats(0.5, 2.0),
)
def test_backproject_inverts_project(x: float, y: float, depth: float, focal: float, aspect: float) -> None:
    cam = Camera(focal_px=focal, focal_y_px=focal * aspect, principal_u_px=300.0, principal_v_px=250.0)
    u, v = cam.project(x, y, depth)
    bx, by = cam.backproject(u, v, depth)
    assert float(bx) == pytest.approx(x, abs=1e-12) and float(by) == pytest.approx(y, abs=1e-12)


def test_from_calibration_keeps_the_real_intrinsics() -> None:
    k = np.array([[612.0, 0.0, 331.2], [0.0, 609.5, 236.8], [0.0, 0.0, 1.0]])
    cam = Camera.from_calibration(k, 640, 480, [0.1, -0.2, 0.001, 0.0, 0.05], distance_m=0.21)
    np.testing.assert_allclose(cam.matrix(), k)
    assert cam.distortion == (0.1, -0.2, 0.001, 0.0, 0.05) and cam.distance_m == 0.21


@pytest.mark.parametrize(
    ("kwargs", "message"),
    [
        ({"width_px": 0}, "camera.width_px: expected an integer >= 16, found 0"),
        ({"height_px": 480.0}, "camera.height_px: expected an integer >= 16, found 480.0"),
        ({"focal_px": -1.0}, "camera.focal_px: expected a finite number > 0, found -1.0"),
        ({"distance_m": float("nan")}, "camera.distance_m: expected a finite number > 0, found nan"),
        ({"centre_x_m": float("inf")}, "camera.centre_x_m: expected a finite number, found inf"),
        ({"focal_y_px": 0.0}, "camera.focal_y_px: expected a finite number > 0 or None, found 0.0"),
        ({"distortion": (0.1, 0.2)}, "camera.distortion: expected 0, 4, 5, 8, 12 or 14 distortion coefficients"),
    ],
)
def test_bad_cameras_say_what_was_expected(kwargs: dict[str, object], message: str) -> None:
    with pytest.raises(ConfigError, match="^" + message.replace("(", r"\(").replace(")", r"\)")):
        Camera(**kwargs)  # type: ignore[arg-type]


def test_from_calibration_rejects_a_matrix_of_the_wrong_shape() -> None:
    with pytest.raises(ConfigError, match=r"expected a 3x3 camera matrix, found shape \(2, 2\)"):
        Camera.from_calibration(np.eye(2), 640, 480)
