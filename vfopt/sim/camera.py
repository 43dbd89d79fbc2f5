"""The simulated camera: rendered frames of the true hand, late and sometimes missing.

A real camera delivers a frame every 1/fps seconds that shows the scene as it was
``latency_s`` earlier, and now and then a frame is lost. :class:`SimCamera` does the
same with :func:`vfopt.vision.render`:

- frame n is exposed at t_n = n / fps and available from t_n + latency;
- asked for a frame at time t, it returns the newest available one, frame
  n = floor((t - latency) * fps), rendered from the plant's state at t_n (the newest
  recorded state at or before t_n);
- frame n is dropped (the camera returns None) when a generator seeded with
  (seed, n) draws below ``drop_rate``; after a drop the next ``drop_burst - 1`` frames
  are dropped too. So the drops depend only on the seed and the frame number, not on how
  often frames are asked for;
- the image noise of frame n is seeded the same way, so a frame is the same image
  whenever it is asked for.

Frames are rendered lazily (only those asked for) and the last one is kept, so asking
several times within one frame period costs one render.
"""

from __future__ import annotations

import math
from collections import deque
from dataclasses import dataclass, field
from typing import TYPE_CHECKING

import numpy as np

from vfopt.errors import ConfigError
from vfopt.model import KinematicModel
from vfopt.model.state import ObjectPose

if TYPE_CHECKING:
    from vfopt.vision.camera import Camera
    from vfopt.vision.markers import MarkerLayout
    from vfopt.vision.render import RenderOptions

HISTORY_S = 2.0
"""How much of the plant's past the camera keeps (must exceed the latency)."""


@dataclass(frozen=True, slots=True)
class CameraSettings:
    """How the simulated camera behaves.

    Parameters
    ----------
    fps
        Frames per second (the paper's camera: 30).
    latency_s
        Exposure to availability.
    drop_rate
        Probability that a frame starts a run of dropped frames.
    drop_burst
        Length of each run of dropped frames.
    noise_std, blur_px, occlusion
        Image noise (grey levels), blur (px) and marker occlusion (0..1) of every frame
        (:class:`vfopt.vision.render.RenderOptions`).
    """

    fps: float = 30.0
    latency_s: float = 0.066
    drop_rate: float = 0.02
    drop_burst: int = 1
    noise_std: float = 2.0
    blur_px: float = 0.7
    occlusion: float = 0.0

    def __post_init__(self) -> None:
        if not (math.isfinite(self.fps) and self.fps > 0):
            raise ConfigError(f"expected fps > 0, found {self.fps!r}", key="camera.fps")
        if not (math.isfinite(self.latency_s) and 0 <= self.latency_s < HISTORY_S):
            raise ConfigError(f"expected a latency in [0, {HISTORY_S}) s, found {self.latency_s!r}",
                              key="camera.latency_s")
        if not 0.0 <= self.drop_rate <= 1.0:
            raise ConfigError(f"expected a drop rate in [0, 1], found {self.drop_rate!r}", key="camera.drop_rate")
        if self.drop_burst < 1:
            raise ConfigError(f"expected a drop burst >= 1, found {self.drop_burst!r}", key="camera.drop_burst")
        if not 0.0 <= self.occlusion <= 1.0:
            raise ConfigError(f"expected an occlusion in [0, 1], found {self.occlusion!r}", key="camera.occlusion")

    def render_options(self) -> RenderOptions:
        from vfopt.vision.render import RenderOptions

        return RenderOptions(noise_std=self.noise_std, blur_px=self.blur_px, occlusion=self.occlusion)


@dataclass(frozen=True, slots=True)
class Snapshot:
    """The plant's visible state at one time."""

    t_s: float
    theta_left_rad: float
    theta_right_rad: float
    pose: ObjectPose


@dataclass(slots=True)
class SimCamera:
    """Renders frames of the true hand; holds the recent past for latency (not thread-safe).

    ``camera`` and ``layout`` default to :class:`vfopt.vision.Camera` and
    :class:`vfopt.vision.MarkerLayout`.
    """

    model: KinematicModel
    settings: CameraSettings = field(default_factory=CameraSettings)
    camera: Camera | None = None
    layout: MarkerLayout | None = None
    seed: int = 0
    _history: deque[Snapshot] = field(default_factory=deque, init=False, repr=False)
    _last: tuple[int, np.ndarray | None] | None = field(default=None, init=False, repr=False)
    rendered: int = field(default=0, init=False)

    def __post_init__(self) -> None:
        from vfopt.vision.camera import Camera
        from vfopt.vision.markers import MarkerLayout

        if self.camera is None:
            self.camera = Camera()
        if self.layout is None:
            self.layout = MarkerLayout()

    def reset(self, seed: int) -> None:
        self.seed = seed
        self._history.clear()
        self._last = None
        self.rendered = 0

    def record(self, snapshot: Snapshot) -> None:
        """Remember the plant's state at ``snapshot.t_s`` (times must not decrease)."""
        self._history.append(snapshot)
        while len(self._history) > 2 and self._history[1].t_s < snapshot.t_s - HISTORY_S:
            self._history.popleft()

    def frame_index(self, t_s: float) -> int | None:
        """The newest frame available at ``t_s`` (None before the first one)."""
        n = math.floor((t_s - self.settings.latency_s) * self.settings.fps + 1e-9)
        return n if n >= 0 else None

    def dropped(self, n: int) -> bool:
        """Whether frame ``n`` is lost (the seeded rule of the module docstring)."""
        settings = self.settings
        if settings.drop_rate <= 0.0:
            return False
        for start in range(max(0, n - settings.drop_burst + 1), n + 1):
            if np.random.default_rng((self.seed, start, 0)).random() < settings.drop_rate:
                return True
        return False

    def frame(self, t_s: float) -> tuple[np.ndarray | None, float | None]:
        """(image, capture time) of the newest frame available at ``t_s``; (None, time) if dropped."""
        n = self.frame_index(t_s)
        if n is None:
            return None, None
        exposed = n / self.settings.fps
        if self._last is not None and self._last[0] == n:
            return self._last[1], exposed
        image = None if self.dropped(n) else self._render(n, exposed)
        self._last = (n, image)
        return image, exposed

    def _render(self, n: int, t_s: float) -> np.ndarray | None:
        from vfopt.vision.render import render

        snapshot = self._at(t_s)
        if snapshot is None:
            return None
        assert self.camera is not None and self.layout is not None
        self.rendered += 1
        return render(
            self.camera, self.layout, self.model.hand, self.model.obj, snapshot.theta_left_rad,
            snapshot.theta_right_rad, snapshot.pose, self.settings.render_options(),
            np.random.default_rng((self.seed, n, 1)),
        )

    def _at(self, t_s: float) -> Snapshot | None:
        best = None
        for snapshot in reversed(self._history):
            if snapshot.t_s <= t_s + 1e-9:
                best = snapshot
                break
        if best is None and self._history:
            best = self._history[0]
        return best
