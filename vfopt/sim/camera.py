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
  whenever it is asked for;
- with :class:`~vfopt.sim.faults.Faults` camera faults, the frames are rendered by a
  camera whose intrinsics and height differ from the believed one (``camera``) by an
  error drawn at :meth:`SimCamera.reset` from (seed, CAMERA_STREAM), and occlusion
  events (:class:`OcclusionEvent`) put an occluder over the object marker from time to
  time, drawn in order from (seed, OCCLUSION_STREAM): both depend only on the seed.

Frames are rendered lazily (only those asked for) and the last one is kept, so asking
several times within one frame period costs one render.
"""

from __future__ import annotations

import math
from collections import deque
from dataclasses import dataclass, field, replace
from typing import TYPE_CHECKING

import numpy as np

from vfopt.errors import ConfigError
from vfopt.model import KinematicModel
from vfopt.model.state import ObjectPose
from vfopt.sim.faults import Faults

if TYPE_CHECKING:
    from vfopt.vision.camera import Camera
    from vfopt.vision.markers import MarkerLayout
    from vfopt.vision.render import FrameRenderer, Occluder, RenderOptions

HISTORY_S = 2.0
"""How much of the plant's past the camera keeps (must exceed the latency)."""
CAMERA_STREAM = 2
"""A run's camera calibration error is drawn from a generator seeded with (seed, CAMERA_STREAM)."""
OCCLUSION_STREAM = 3
"""A run's occlusion events are drawn from a generator seeded with (seed, OCCLUSION_STREAM)."""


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
class OcclusionEvent:
    """An occluder over the object marker from ``start_s`` to ``end_s`` (frame exposure times)."""

    start_s: float
    end_s: float
    occluder: Occluder


def calibration_error(camera: Camera, faults: Faults, rng: np.random.Generator,
                      aim: tuple[float, float] | None = None) -> Camera:
    r"""The camera that really takes the frames when ``camera`` is what the detector believes.

    Focal length f (1 + N(0, camera_focal_std)) (f_x and f_y alike), principal point moved
    by N(0, camera_principal_std_px) in u and v, distance plus N(0, camera_height_std_m).

    With ``aim`` (a point (x, y) of the gripper plane, m), the camera is aimed so that the
    point images where the believed camera puts it: a rig is set up looking at its images,
    so the reference marker is framed as designed, and only the calibration is off. Without
    it a principal point 5 px off and a 2 % focal error moved the reference marker (19 px
    from the image's lower edge) out of the frame in about half the runs: the rig lost its
    marker, not its calibration. The optical axis then meets the plane elsewhere:

    .. math::

        c_x' = x_a - (u_a - c_u') z' / f_x', \qquad c_y' = y_a + (v_a - c_v') z' / f_y',

    with (u_a, v_a) the believed image of the point.
    """
    if faults.camera_focal_std == 0 and faults.camera_principal_std_px == 0 and faults.camera_height_std_m == 0:
        return camera
    e_f, e_u, e_v, e_z = rng.standard_normal(4)
    scale = 1.0 + faults.camera_focal_std * float(e_f)
    true = replace(
        camera,
        focal_px=camera.fx * scale,
        focal_y_px=camera.fy * scale,
        principal_u_px=camera.cu + faults.camera_principal_std_px * float(e_u),
        principal_v_px=camera.cv + faults.camera_principal_std_px * float(e_v),
        distance_m=camera.distance_m + faults.camera_height_std_m * float(e_z),
    )
    if aim is None:
        return true
    u_a, v_a = camera.project(aim[0], aim[1])
    z = true.distance_m
    return replace(true, centre_x_m=aim[0] - (float(u_a) - true.cu) * z / true.fx,
                   centre_y_m=aim[1] + (float(v_a) - true.cv) * z / true.fy)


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
    :class:`vfopt.vision.MarkerLayout`; ``camera`` is the believed camera, ``true_camera``
    the one this run renders with (``faults``' calibration error, drawn at :meth:`reset`).
    ``faults`` gives the camera calibration error and the occlusion events (the plant's
    faults are the plant's business); the default has neither.
    """

    model: KinematicModel
    settings: CameraSettings = field(default_factory=CameraSettings)
    camera: Camera | None = None
    layout: MarkerLayout | None = None
    seed: int = 0
    faults: Faults = field(default_factory=Faults.none)
    true_camera: Camera | None = field(default=None, init=False)
    _history: deque[Snapshot] = field(default_factory=deque, init=False, repr=False)
    _last: tuple[int, np.ndarray | None] | None = field(default=None, init=False, repr=False)
    _events: list[OcclusionEvent] = field(default_factory=list, init=False, repr=False)
    _event_rng: np.random.Generator | None = field(default=None, init=False, repr=False)
    _burst_starts: dict[int, bool] = field(default_factory=dict, init=False, repr=False)
    _renderer: FrameRenderer | None = field(default=None, init=False, repr=False)
    _options: tuple[CameraSettings, RenderOptions] | None = field(default=None, init=False, repr=False)
    rendered: int = field(default=0, init=False)

    def __post_init__(self) -> None:
        from vfopt.vision.camera import Camera
        from vfopt.vision.markers import MarkerLayout

        if self.camera is None:
            self.camera = Camera()
        if self.layout is None:
            self.layout = MarkerLayout()
        self.true_camera = self.camera

    def reset(self, seed: int) -> None:
        self.seed = seed
        self._history.clear()
        self._last = None
        self._burst_starts.clear()
        self.rendered = 0
        assert self.camera is not None
        assert self.layout is not None
        aim = (self.layout.reference_pose.x_m, self.layout.reference_pose.y_m)  # the rig framed on its reference
        self.true_camera = calibration_error(self.camera, self.faults, np.random.default_rng((seed, CAMERA_STREAM)),
                                             aim)
        self._events = []
        self._event_rng = np.random.default_rng((seed, OCCLUSION_STREAM))
        self._renderer = None  # made at the first frame, for this run's true camera

    def _frame_renderer(self) -> FrameRenderer:
        """The renderer of this run's scene (its true camera): the static layer and the buffers kept across frames."""
        from vfopt.vision.render import FrameRenderer

        renderer = self._renderer
        if renderer is None or renderer.camera is not self.true_camera:
            assert self.true_camera is not None and self.layout is not None
            renderer = self._renderer = FrameRenderer(self.true_camera, self.layout, self.model.hand, self.model.obj)
        return renderer

    def occlusion(self, t_s: float) -> OcclusionEvent | None:
        """The occlusion event in force at exposure time ``t_s`` (None: the marker is clear)."""
        faults = self.faults
        if faults.occlusion_rate_hz <= 0 or faults.occlusion_share <= 0:
            return None
        if self._event_rng is None:
            self._event_rng = np.random.default_rng((self.seed, OCCLUSION_STREAM))
        while not self._events or self._events[-1].start_s <= t_s:
            self._events.append(self._next_event())
        for event in reversed(self._events):
            if event.start_s <= t_s:
                return event if t_s < event.end_s else None
        return None

    def _next_event(self) -> OcclusionEvent:
        from vfopt.vision.render import Occluder, OccluderKind

        rng = self._event_rng
        assert rng is not None
        faults = self.faults
        after = self._events[-1].end_s if self._events else 0.0
        start = after + float(rng.exponential(1.0 / faults.occlusion_rate_hz))
        end = start + float(rng.exponential(faults.occlusion_duration_s)) if faults.occlusion_duration_s > 0 else start
        kinds = list(OccluderKind)
        kind = kinds[int(rng.integers(len(kinds)))]
        share = float(rng.uniform(0.0, faults.occlusion_share))
        return OcclusionEvent(start, end, Occluder.random(kind, share, rng))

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
        first = max(0, n - settings.drop_burst + 1)
        starts = self._burst_starts  # each frame's draw made once: frames ask about their neighbours' too
        for old in [k for k in starts if k < first - settings.drop_burst]:  # times move forward: forget the past
            del starts[old]
        for start in range(first, n + 1):
            if start not in starts:
                starts[start] = bool(np.random.default_rng((self.seed, start, 0)).random() < settings.drop_rate)
            if starts[start]:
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
        snapshot = self._at(t_s)
        if snapshot is None:
            return None
        self.rendered += 1
        if self._options is None or self._options[0] is not self.settings:
            self._options = (self.settings, self.settings.render_options())
        options = self._options[1]
        event = self.occlusion(t_s)
        if event is not None:
            options = replace(options, occluders=(event.occluder,))
        return self._frame_renderer().render(snapshot.theta_left_rad, snapshot.theta_right_rad, snapshot.pose,
                                             options, np.random.default_rng((self.seed, n, 1)))

    def _at(self, t_s: float) -> Snapshot | None:
        best = None
        for snapshot in reversed(self._history):
            if snapshot.t_s <= t_s + 1e-9:
                best = snapshot
                break
        if best is None and self._history:
            best = self._history[0]
        return best
