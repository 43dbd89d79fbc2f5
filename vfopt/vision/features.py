r"""The image features image-based visual servoing (IBVS) works on, and their Jacobian.

The features of a frame are s = (u_c, v_c, angle) of the object marker:

- (u_c, v_c), its centre: the intersection of the diagonals of its four image corners
  (the image of the marker's centre under any perspective, unlike the corners' mean);
- angle, the image direction of the marker's x axis: atan2(dv, du) of the vector from
  the midpoint of its left edge to that of its right edge, in pixel axes (u right,
  v down, so a positive angle turns clockwise on the screen).

For the camera of :class:`Camera` (looking straight down, the object's top face at depth
Z = ``distance_m``) an object moving in the gripper plane with velocity
(v_x, v_y, omega) (centre velocity and yaw rate, gripper frame) moves its features by

.. math::

    \dot s = L \begin{pmatrix} v_x \\ v_y \\ \omega \end{pmatrix}, \qquad
    L = \begin{pmatrix} f_x / Z & 0 & 0 \\ 0 & -f_y / Z & 0 \\ 0 & 0 & -1 \end{pmatrix},

since u = c_u + f_x (x - x_0) / Z, v = c_v - f_y (y - y_0) / Z (the gripper's +y is the
image's -v) and the image of the axis (cos yaw, sin yaw) is (f_x cos yaw, -f_y sin yaw),
at angle -yaw when f_x = f_y. This is the classic point-feature interaction matrix of
Chaumette and Hutchinson ("Visual servo control, Part I", 2006) restricted to planar
motion at a known depth, plus the image angle of a line. The IBVS law
v_ref = -lambda L^+ e (paper section V-A) lives in the controller.
"""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import ArrayLike

from vfopt.errors import ConfigError
from vfopt.model.state import ObjectPose
from vfopt.vision.camera import Camera, FloatArray
from vfopt.vision.markers import MarkerLayout, marker_corners_in_plane


def features_from_corners(corners_px: ArrayLike) -> FloatArray:
    """(u_c, v_c, angle) of a marker from its (4, 2) image corners in OpenCV's order.

    Raises ConfigError for another shape, or corners whose diagonals are parallel (a
    degenerate quadrilateral).
    """
    pts = np.asarray(corners_px, dtype=float)
    if pts.shape != (4, 2):
        raise ConfigError(f"expected (4, 2) marker corners, found shape {pts.shape}", key="corners")
    # in Python floats: the same IEEE operations, element by element, as on the numpy rows (a frame's hot path)
    (x0, y0), (x1, y1), (x2, y2), (x3, y3) = pts.tolist()
    d1x, d1y, d2x, d2y = x2 - x0, y2 - y0, x3 - x1, y3 - y1
    denom = d1x * d2y - d1y * d2x
    if abs(denom) < 1e-12:
        raise ConfigError(f"expected a marker quadrilateral, found corners with parallel diagonals: {pts.tolist()}")
    t = ((x1 - x0) * d2y - (y1 - y0) * d2x) / denom
    return np.array([x0 + t * d1x, y0 + t * d1y, math.atan2((y1 + y2) - (y0 + y3), (x1 + x2) - (x0 + x3))])


def interaction_matrix(camera: Camera) -> FloatArray:
    """The 3x3 L with (du, dv, dangle) = L @ (vx, vy, omega) of the object in the gripper frame.

    L = diag(f_x / Z, -f_y / Z, -1), Z = ``camera.distance_m`` (see the module docstring).
    """
    z = camera.distance_m
    return np.diag([camera.fx / z, -camera.fy / z, -1.0])


def desired_features(camera: Camera, layout: MarkerLayout, pose: ObjectPose) -> FloatArray:
    """The features the object marker would give with the object at ``pose`` (gripper frame).

    Computed from the marker's projected corners with the same rule as a detection
    (:func:`features_from_corners`), so a detection at the goal has zero error.
    """
    u, v = camera.project(*marker_corners_in_plane(pose, layout.object_marker_m))
    return features_from_corners(np.stack([u, v], axis=-1))


def feature_error(features: ArrayLike, desired: ArrayLike) -> FloatArray:
    """e = s - s*, with the angle difference wrapped to [-pi, pi]."""
    s = np.asarray(features, dtype=float)
    d = np.asarray(desired, dtype=float)
    if s.shape != (3,) or d.shape != (3,):
        raise ConfigError(f"expected two (3,) feature vectors, found shapes {s.shape} and {d.shape}", key="features")
    e = s - d
    e[2] = math.remainder(e[2], 2.0 * math.pi)
    return e
