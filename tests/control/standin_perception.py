"""A stand-in for the camera and ArUco detection, for tests about control logic (no rendering).

:func:`no_render` makes the simulated camera return a tiny blank frame instead of
rendering one (timing, latency and drops unchanged); :func:`truth` measures the
object where the simulator says it is, with Gaussian noise, as a
:class:`~vfopt.vision.detect.MarkerObservation` with the features the detector would give.
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np
import pytest

from vfopt.backends import Observation
from vfopt.model.state import ObjectPose
from vfopt.sim import SimHand
from vfopt.sim.camera import SimCamera
from vfopt.vision import Camera, MarkerLayout, MarkerObservation, desired_features
from vfopt.vision.markers import marker_corners_in_plane

BLANK = np.zeros((16, 16), dtype=np.uint8)
BLANK.setflags(write=False)


def no_render(monkeypatch: pytest.MonkeyPatch) -> None:
    """Make every simulated camera frame a blank 16x16 image (no OpenCV rendering)."""

    def blank(self: SimCamera, n: int, t_s: float) -> np.ndarray:
        return BLANK

    monkeypatch.setattr(SimCamera, "_render", blank)


def truth(hand: SimHand, noise_m: float = 0.0002, seed: int = 0,
          camera: Camera | None = None) -> Callable[[Observation], MarkerObservation | None]:
    """Perceive the true pose plus N(0, noise) in x and y, whenever the observation has a frame."""
    rng = np.random.default_rng(seed)
    camera = camera or Camera()
    layout = MarkerLayout()

    def perceive(obs: Observation) -> MarkerObservation | None:
        if obs.frame is None:
            return None
        p = hand.true_pose()
        pose = ObjectPose(p.x_m + noise_m * rng.standard_normal(), p.y_m + noise_m * rng.standard_normal(), p.yaw_rad)
        u, v = camera.project(*marker_corners_in_plane(pose, layout.object_marker_m))
        return MarkerObservation(pose, np.stack([u, v], axis=-1), desired_features(camera, layout, pose))

    return perceive
