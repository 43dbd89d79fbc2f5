r"""The pinhole camera that looks straight down at the gripper (eye-to-hand).

Frames (docs/vision.md has a drawing):

- gripper frame: origin at the left finger pivot, +x toward the right pivot, +y along the
  fingers, +z = x × y toward the camera (REFERENCE.md section 1);
- camera frame (OpenCV's): x along +u (image right), y along +v (image down), z along
  the optical axis, into the scene. Looking down, camera x = gripper +x, camera y =
  gripper -y and camera z = gripper -z: the gripper's +y points up in the image.

A point of the gripper frame at (x, y) in a plane at depth Z (distance along the optical
axis) projects to

.. math::

    u = c_u + f_x \frac{x - x_0}{Z}, \qquad v = c_v - f_y \frac{y - y_0}{Z},

with (x_0, y_0) where the optical axis meets the gripper plane (``centre_x_m``,
``centre_y_m``). The object's top face lies at depth ``distance_m`` (the paper's 20 cm);
the gripper plane, with the reference marker, is farther by the object's thickness.

This model is exact for the simulated camera. A real camera is never exactly
perpendicular to the gripper: :class:`vfopt.vision.detect.MarkerDetector` uses only the
intrinsics (:meth:`Camera.matrix`, ``distortion``) and measures the object relative to
the reference marker, so tilt and placement errors cancel. Placement and depth only
enter the image features IBVS servos on (:mod:`vfopt.vision.features`).
"""

from __future__ import annotations

import math
import numbers
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray

from vfopt.errors import ConfigError

FloatArray = NDArray[np.float64]


def is_finite_real(value: object) -> bool:
    """True for a finite int or float (numpy scalars included), False for bools and the rest."""
    return isinstance(value, numbers.Real) and not isinstance(value, bool) and math.isfinite(float(value))


@dataclass(frozen=True, slots=True)
class Camera:
    """Pinhole camera looking straight down at the gripper plane (eye-to-hand).

    Parameters
    ----------
    width_px, height_px
        Image size.
    focal_px
        Focal length in pixels, f_x (and f_y unless ``focal_y_px`` is given).
    distance_m
        Camera centre to the object's top face, along the optical axis (paper: 20 cm).
    centre_x_m, centre_y_m
        Where the optical axis meets the gripper plane, in the gripper frame.
    principal_u_px, principal_v_px
        Principal point; None is the image centre ((W - 1) / 2, (H - 1) / 2) in OpenCV's
        convention (pixel centres at integer coordinates).
    focal_y_px
        f_y of a calibrated real camera; None means f_y = f_x.
    distortion
        OpenCV distortion coefficients (k1, k2, p1, p2[, k3, ...]) of a real camera; empty
        for the ideal (rendered) camera. Only the detector uses them.
    """

    width_px: int = 640
    height_px: int = 480
    focal_px: float = 600.0
    distance_m: float = 0.20
    centre_x_m: float = 0.025
    centre_y_m: float = 0.095
    principal_u_px: float | None = None
    principal_v_px: float | None = None
    focal_y_px: float | None = None
    distortion: tuple[float, ...] = ()

    def __post_init__(self) -> None:
        for name in ("width_px", "height_px"):
            value = getattr(self, name)
            if not isinstance(value, numbers.Integral) or isinstance(value, bool) or value < 16:
                raise ConfigError(f"expected an integer >= 16, found {value!r}", key=f"camera.{name}")
        for name in ("focal_px", "distance_m"):
            value = getattr(self, name)
            if not (is_finite_real(value) and value > 0):
                raise ConfigError(f"expected a finite number > 0, found {value!r}", key=f"camera.{name}")
        if self.focal_y_px is not None and not (is_finite_real(self.focal_y_px) and self.focal_y_px > 0):
            raise ConfigError(
                f"expected a finite number > 0 or None, found {self.focal_y_px!r}", key="camera.focal_y_px"
            )
        for name in ("centre_x_m", "centre_y_m", "principal_u_px", "principal_v_px"):
            value = getattr(self, name)
            if not (is_finite_real(value) or (value is None and name.startswith("principal"))):
                raise ConfigError(f"expected a finite number, found {value!r}", key=f"camera.{name}")
        if not all(is_finite_real(k) for k in self.distortion):
            raise ConfigError(f"expected finite coefficients, found {self.distortion!r}", key="camera.distortion")
        if len(self.distortion) not in (0, 4, 5, 8, 12, 14):
            raise ConfigError(
                f"expected 0, 4, 5, 8, 12 or 14 distortion coefficients (OpenCV), found {len(self.distortion)}",
                key="camera.distortion",
            )

    # -- intrinsics ------------------------------------------------------------------
    @property
    def fx(self) -> float:
        return float(self.focal_px)

    @property
    def fy(self) -> float:
        return float(self.focal_px if self.focal_y_px is None else self.focal_y_px)

    @property
    def cu(self) -> float:
        return (self.width_px - 1) / 2.0 if self.principal_u_px is None else float(self.principal_u_px)

    @property
    def cv(self) -> float:
        return (self.height_px - 1) / 2.0 if self.principal_v_px is None else float(self.principal_v_px)

    def matrix(self) -> FloatArray:
        """The 3x3 intrinsic matrix K = [[f_x, 0, c_u], [0, f_y, c_v], [0, 0, 1]]."""
        return np.array([[self.fx, 0.0, self.cu], [0.0, self.fy, self.cv], [0.0, 0.0, 1.0]])

    def distortion_array(self) -> FloatArray:
        """The distortion coefficients as OpenCV takes them (an empty array: none)."""
        return np.asarray(self.distortion, dtype=float)

    @classmethod
    def from_calibration(
        cls,
        matrix: ArrayLike,
        width_px: int,
        height_px: int,
        distortion: ArrayLike = (),
        *,
        distance_m: float = 0.20,
        centre_x_m: float = 0.025,
        centre_y_m: float = 0.095,
    ) -> Camera:
        """A real camera from its calibration (``cv2.calibrateCamera``'s K and distortion)."""
        k = np.asarray(matrix, dtype=float)
        if k.shape != (3, 3):
            raise ConfigError(f"expected a 3x3 camera matrix, found shape {k.shape}", key="camera.matrix")
        return cls(
            width_px=int(width_px),
            height_px=int(height_px),
            focal_px=float(k[0, 0]),
            distance_m=distance_m,
            centre_x_m=centre_x_m,
            centre_y_m=centre_y_m,
            principal_u_px=float(k[0, 2]),
            principal_v_px=float(k[1, 2]),
            focal_y_px=float(k[1, 1]),
            distortion=tuple(float(c) for c in np.asarray(distortion, dtype=float).ravel()),
        )

    # -- projection ------------------------------------------------------------------
    def project(self, x_m: ArrayLike, y_m: ArrayLike, depth_m: float | None = None) -> tuple[FloatArray, FloatArray]:
        """Pixels (u right, v down) of gripper-frame points (x, y), broadcast to one shape.

        The points lie in a plane parallel to the gripper plane at depth ``depth_m``
        (default: the object's top face, ``distance_m``). Gripper +y is image -v.
        """
        z = self.distance_m if depth_m is None else depth_m
        x, y = np.broadcast_arrays(np.asarray(x_m, dtype=float), np.asarray(y_m, dtype=float))
        u = self.cu + self.fx * (x - self.centre_x_m) / z
        v = self.cv - self.fy * (y - self.centre_y_m) / z
        return u, v

    def backproject(self, u: ArrayLike, v: ArrayLike, depth_m: float | None = None) -> tuple[FloatArray, FloatArray]:
        """Gripper-frame (x, y) seen at pixels (u, v) in the plane at ``depth_m``: the inverse of :meth:`project`."""
        z = self.distance_m if depth_m is None else depth_m
        u, v = np.broadcast_arrays(np.asarray(u, dtype=float), np.asarray(v, dtype=float))
        x = self.centre_x_m + (u - self.cu) * z / self.fx
        y = self.centre_y_m - (v - self.cv) * z / self.fy
        return x, y
