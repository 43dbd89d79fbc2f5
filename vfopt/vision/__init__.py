"""Vision: the camera model, a renderer of the hand as the camera sees it, ArUco detection.

- :mod:`~vfopt.vision.camera`: :class:`Camera`, a pinhole looking straight down (eye-to-hand);
- :mod:`~vfopt.vision.markers`: :class:`MarkerLayout`, the object and reference markers;
- :mod:`~vfopt.vision.render`: :func:`render`, a 640x480 frame with noise, blur, occluders;
- :mod:`~vfopt.vision.noise`: the sensor noise the renderer adds (a seeded, quantised normal);
- :mod:`~vfopt.vision.detect`: :class:`MarkerDetector`, the object pose relative to the
  reference marker, from any frame (rendered or real);
- :mod:`~vfopt.vision.track`: :class:`MarkerTracker`, detection over a sequence of frames,
  around the last detection first;
- :mod:`~vfopt.vision.features`: IBVS features and their interaction matrix.

Rendering and detection need OpenCV (``pip install 'vfopt[vision]'``); :func:`available`
says whether it is installed. The camera model, the layout and the features need only
numpy. Importing this package does not import cv2. docs/vision.md has the frames, the
camera model, the layout and how to use the detector on a real camera's frames.
"""

from __future__ import annotations

from vfopt.vision.camera import Camera
from vfopt.vision.detect import MarkerDetector, MarkerObservation
from vfopt.vision.features import desired_features, feature_error, features_from_corners, interaction_matrix
from vfopt.vision.markers import MarkerLayout
from vfopt.vision.render import Occluder, OccluderKind, RenderOptions, render
from vfopt.vision.track import MarkerTracker

__all__ = [
    "Camera",
    "MarkerDetector",
    "MarkerLayout",
    "MarkerObservation",
    "MarkerTracker",
    "Occluder",
    "OccluderKind",
    "RenderOptions",
    "available",
    "desired_features",
    "feature_error",
    "features_from_corners",
    "interaction_matrix",
    "render",
]


def available() -> str | None:
    """None if rendering and detection can run, otherwise why not and what to install."""
    try:
        import cv2
    except ImportError:
        return "OpenCV is not installed: pip install 'vfopt[vision]' (opencv-python-headless)"
    if not hasattr(cv2, "aruco") or not hasattr(cv2.aruco, "ArucoDetector"):
        return (
            f"OpenCV {getattr(cv2, '__version__', '?')} has no cv2.aruco.ArucoDetector (needs >= 4.7): "
            "pip install -U 'vfopt[vision]'"
        )
    return None
