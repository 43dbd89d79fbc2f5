"""How the environment measures the object: the rendered camera with ArUco detection, or a motion-capture stand-in.

Both take one measurement per environment step, from a frame exposed after the hand has
settled, and return it as a :class:`~vfopt.vision.detect.MarkerObservation` (pose and
IBVS features), the input the paper's controllers take:

- :class:`CameraPerception`: the simulated camera (:class:`~vfopt.sim.SimCamera`: latency,
  dropped frames, noise, blur, the fault set's calibration errors and occlusions) renders
  the frame and :class:`~vfopt.vision.track.MarkerTracker` finds the markers in it (looking
  where they were first), as :func:`vfopt.execution.run` does. About 5 ms of CPU a frame
  here, 3 rendering and 2 detecting (docs/gym.md).
- :class:`MocapPerception`: a motion-capture stand-in, no image. The true pose plus
  N(0, ``noise_m``) in x and y and N(0, ``noise_yaw_rad``) in yaw (the detector's own error
  on rendered frames is about 0.06 mm), lost on the frames the camera would drop (the same
  seeded rule as :meth:`vfopt.sim.SimCamera.dropped`). Its frames' timing (fps, latency) is
  the camera's. For learning at speed; camera calibration and occlusion faults do not
  apply to it.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace
from typing import TYPE_CHECKING, Protocol

import numpy as np

from vfopt.backends import Observation
from vfopt.model.state import ObjectPose
from vfopt.sim import CameraSettings, SimCamera

if TYPE_CHECKING:
    from vfopt.sim import SimHand
    from vfopt.vision.camera import Camera
    from vfopt.vision.detect import MarkerObservation
    from vfopt.vision.markers import MarkerLayout
    from vfopt.vision.track import MarkerTracker

MOCAP_STREAM = 7
"""The stand-in's noise is drawn from a generator seeded with (episode seed, MOCAP_STREAM)."""


class Perception(Protocol):
    """What measures the object for the environment."""

    settings: CameraSettings
    renders: bool  # True: the hand needs its rendered camera (frames in observations)

    def reset(self, seed: int, hand: SimHand) -> None: ...

    def measure(self, obs: Observation) -> tuple[Observation, MarkerObservation | None]:
        """The observation a frame was asked for with, as a controller must see it, and what it shows."""
        ...


@dataclass(slots=True)
class CameraPerception:
    """ArUco detection in the rendered frames (the detector built on first use, its track reset per episode)."""

    settings: CameraSettings
    camera: Camera
    layout: MarkerLayout
    renders: bool = True
    _tracker: MarkerTracker | None = None

    def reset(self, seed: int, hand: SimHand) -> None:
        if self._tracker is not None:
            self._tracker.reset()

    def measure(self, obs: Observation) -> tuple[Observation, MarkerObservation | None]:
        if obs.frame is None:
            return obs, None
        if self._tracker is None:
            from vfopt.vision.detect import MarkerDetector
            from vfopt.vision.track import MarkerTracker

            self._tracker = MarkerTracker(MarkerDetector(self.camera, self.layout))
        return obs, self._tracker.detect(obs.frame)


@dataclass(slots=True)
class MocapPerception:
    """The true pose with Gaussian noise, lost where the camera would drop the frame."""

    settings: CameraSettings
    camera: Camera
    layout: MarkerLayout
    noise_m: float = 0.0001
    noise_yaw_rad: float = math.radians(0.1)
    renders: bool = False
    _hand: SimHand | None = None
    _frames: SimCamera | None = None
    _rng: np.random.Generator | None = None

    def reset(self, seed: int, hand: SimHand) -> None:
        self._hand = hand
        self._frames = SimCamera(hand.model, self.settings, self.camera, self.layout)
        self._frames.reset(seed)
        self._rng = np.random.default_rng((seed, MOCAP_STREAM))

    def measure(self, obs: Observation) -> tuple[Observation, MarkerObservation | None]:
        from vfopt.vision.detect import MarkerObservation
        from vfopt.vision.features import features_from_corners
        from vfopt.vision.markers import marker_corners_in_plane

        assert self._hand is not None and self._frames is not None and self._rng is not None
        n = self._frames.frame_index(obs.t_s)
        if n is None:
            return obs, None
        seen = replace(obs, frame_t_s=n / self.settings.fps)
        if self._frames.dropped(n):
            return seen, None
        true = self._hand.true_pose()
        dx, dy, dyaw = self._rng.standard_normal(3)
        pose = ObjectPose(true.x_m + self.noise_m * dx, true.y_m + self.noise_m * dy,
                          true.yaw_rad + self.noise_yaw_rad * dyaw)
        u, v = self.camera.project(*marker_corners_in_plane(pose, self.layout.object_marker_m))
        corners = np.stack([u, v], axis=-1)
        return seen, MarkerObservation(pose, corners, features_from_corners(corners))  # desired_features(pose)
