"""IBVS features and their interaction matrix (vfopt/vision/features.py)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from vfopt.errors import ConfigError
from vfopt.model.state import ObjectPose
from vfopt.vision import (
    Camera,
    MarkerLayout,
    desired_features,
    feature_error,
    features_from_corners,
    interaction_matrix,
)

CAMERA = Camera()
LAYOUT = MarkerLayout()


def test_features_of_an_upright_marker() -> None:
    # OpenCV's corner order, an axis-aligned marker seen upright: x axis along +u.
    corners = np.array([[100.0, 50.0], [160.0, 50.0], [160.0, 110.0], [100.0, 110.0]])
    np.testing.assert_allclose(features_from_corners(corners), [130.0, 80.0, 0.0])
    # The centre is the diagonals' intersection, not the corners' mean, under perspective.
    corners = np.array([[0.0, 0.0], [4.0, 0.0], [3.0, 2.0], [1.0, 2.0]])
    u, v, _ = features_from_corners(corners)
    assert (u, v) == pytest.approx((2.0, 4.0 / 3.0))


def test_desired_features_follow_the_camera_model() -> None:
    s = desired_features(CAMERA, LAYOUT, ObjectPose(0.035, 0.085, 0.4))
    np.testing.assert_allclose(s, [319.5 + 30.0, 239.5 + 30.0, -0.4], atol=1e-9)  # 1 cm = 30 px; +y is -v


@pytest.mark.parametrize("yaw", [0.0, 0.7, -2.0, 3.0])
def test_interaction_matrix_matches_finite_differences(yaw: float) -> None:
    pose = ObjectPose(0.01, 0.11, yaw)
    s0 = desired_features(CAMERA, LAYOUT, pose)
    h = 1e-6
    columns = []
    for dx, dy, dyaw in ((h, 0, 0), (0, h, 0), (0, 0, h)):
        s1 = desired_features(CAMERA, LAYOUT, ObjectPose(pose.x_m + dx, pose.y_m + dy, pose.yaw_rad + dyaw))
        columns.append(feature_error(s1, s0) / h)
    np.testing.assert_allclose(np.stack(columns, axis=1), interaction_matrix(CAMERA), atol=1e-4)
    np.testing.assert_allclose(interaction_matrix(CAMERA), np.diag([3000.0, -3000.0, -1.0]))


def test_feature_error_wraps_the_angle() -> None:
    e = feature_error([10.0, 20.0, math.pi - 0.1], [8.0, 25.0, -math.pi + 0.1])
    np.testing.assert_allclose(e, [2.0, -5.0, -0.2])


def test_an_ibvs_step_moves_toward_the_goal() -> None:
    # v = -lambda L^-1 e, integrated with the camera model, shrinks the error geometrically.
    goal = ObjectPose(0.03, 0.10, 0.2)
    pose = ObjectPose(0.0, 0.08, -0.3)
    s_goal = desired_features(CAMERA, LAYOUT, goal)
    lam, dt = 2.0, 0.1
    norms = []
    for _ in range(5):
        e = feature_error(desired_features(CAMERA, LAYOUT, pose), s_goal)
        norms.append(np.linalg.norm(e / [3000.0, 3000.0, 1.0]))
        v = -lam * np.linalg.pinv(interaction_matrix(CAMERA)) @ e
        pose = ObjectPose(pose.x_m + v[0] * dt, pose.y_m + v[1] * dt, pose.yaw_rad + v[2] * dt)
    np.testing.assert_allclose(np.array(norms[1:]) / norms[:-1], 1 - lam * dt, rtol=1e-6)


def test_bad_inputs() -> None:
    with pytest.raises(ConfigError, match=r"corners: expected \(4, 2\) marker corners, found shape \(3, 2\)"):
        features_from_corners(np.zeros((3, 2)))
    with pytest.raises(ConfigError, match="expected a marker quadrilateral, found corners with parallel diagonals"):
        features_from_corners(np.zeros((4, 2)))
    with pytest.raises(ConfigError, match=r"features: expected two \(3,\) feature vectors, found shapes \(2,\)"):
        feature_error([1.0, 2.0], [1.0, 2.0, 3.0])
