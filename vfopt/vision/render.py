"""Draw what the camera sees: the palm, the fingers and their pads, the object, the two markers.

The scene is two planes parallel to the image: the object's top face at depth
``camera.distance_m`` (with the object marker on it), and the gripper plane at depth
``distance_m + thickness`` with the palm, the fingers (from the pivot line to the pad,
f_w wide) and the reference marker on a white plate. The object's side walls are the
convex hull of its top and bottom faces, so an object off the optical axis shows a
sliver of its sides, as a real cube does. Each plane is drawn with the camera's own
pinhole :meth:`Camera.project` at its depth, so the two markers differ in scale the way
they do in a real image.

A marker is pasted by one ``cv2.warpPerspective`` of a cached marker image (about one
source pixel per image pixel) into the bounding box of its projection, with bilinear
interpolation: its edges get sub-pixel positions (a grey ramp crossing 50 % at the true
edge), which the detector's corner refinement needs. Then blur (the optics), then
the sensor's noise: a seeded, nearly Gaussian noise of standard deviation ``noise_std``,
rounded to whole grey levels and clipped (:mod:`vfopt.vision.noise`: a 65,536-level
quantised normal, its tails cut at +-4.32 sigma).

The camera is an ideal pinhole: its ``distortion`` coefficients (a real camera's) are
not drawn. Grey levels are fixed (see the ``_GREY`` names).

:class:`FrameRenderer` renders a sequence of frames of one scene (what the simulated
camera does): the static part drawn once and the buffers kept, the same images as
:func:`render`, which draws one frame from scratch (``benchmarks/gym.py``, its frames
section, times both).
"""

from __future__ import annotations

import enum
import functools
import math
from dataclasses import dataclass

import numpy as np

from vfopt.errors import ConfigError
from vfopt.model.contact import object_vertices
from vfopt.model.geometry import HandGeometry, Rectangle
from vfopt.model.state import ObjectPose
from vfopt.vision.camera import Camera, FloatArray, is_finite_real
from vfopt.vision.markers import MarkerLayout, marker_corners_in_plane, marker_image
from vfopt.vision.noise import add_noise

_GREY_BACKGROUND = 60
_GREY_PALM = 95
_GREY_FINGER = 40
_GREY_PAD = 125
_GREY_SIDE = 150
_GREY_WHITE = 225  # the object's top face, the marker's white cells, the reference plate
_GREY_BLACK = 25  # the marker's black cells
_GREY_OCCLUDER = _GREY_FINGER
_GREY_GLARE = 255

FINGER_EXTRA_M = 0.015
"""How far a finger reaches beyond the largest finger travel."""
PAD_WIDTH_M = 0.002
"""Width of the drawn friction pad strip along each finger's contact edge."""
PAD_START_M = 0.03
"""Distance from the pivot where a finger's pad starts."""
PALM_DEPTH_M = 0.03
"""How far the palm reaches below the pivot line (toward -y)."""
MARGIN_PX = 2
"""White margin around a pasted marker image, so that bilinear interpolation sees its edge."""
_SHIFT = 4  # fixed-point bits of cv2 polygon coordinates
_SCALE = float(1 << _SHIFT)


class OccluderKind(enum.Enum):
    """What hides part of the object marker."""

    FINGER_EDGE = "finger_edge"  # a dark half-plane reaching in from outside the marker
    BLOB = "blob"  # a dark disc on the marker (dirt, a cable, a fingertip seen end on)
    GLARE = "glare"  # a saturated bright disc with a soft halo (a reflection)


GLARE_HALO = 0.5
"""A glare spot's halo reaches this fraction of its radius beyond the saturated core."""


@dataclass(frozen=True, slots=True)
class Occluder:
    """Something over part of the object marker, in the marker's own frame.

    Parameters
    ----------
    kind
        :class:`OccluderKind`.
    share
        The fraction of the marker's area (black border included) it hides, in [0, 1].
    angle_rad
        A finger edge: the direction, in the marker frame, from the marker's centre toward
        the side the finger covers (0: the +x side).
    x, y
        A blob or a glare spot: the disc's centre in the marker frame, in units of the
        marker's side. It must lie inside the marker: |x|, |y| <= 1/2 - r, r =
        sqrt(share / pi) the disc's radius in the same units, so the disc hides exactly
        ``share`` of the marker (a glare's halo a little more).
    """

    kind: OccluderKind
    share: float
    angle_rad: float = 0.0
    x: float = 0.0
    y: float = 0.0

    def __post_init__(self) -> None:
        if not isinstance(self.kind, OccluderKind):
            raise ConfigError(f"expected an OccluderKind, found {self.kind!r}", key="render.occluders.kind")
        if not (is_finite_real(self.share) and 0.0 <= self.share <= 1.0):
            raise ConfigError(f"expected a share in [0, 1], found {self.share!r}", key="render.occluders.share")
        for name in ("angle_rad", "x", "y"):
            if not is_finite_real(getattr(self, name)):
                raise ConfigError(f"expected a finite number, found {getattr(self, name)!r}",
                                  key=f"render.occluders.{name}")
        if self.kind is not OccluderKind.FINGER_EDGE:
            if self.share > math.pi / 4.0:
                raise ConfigError(f"expected a share <= pi/4 for a disc inside the marker, found {self.share!r}",
                                  key="render.occluders.share")
            room = 0.5 - self.radius + 1e-9
            if abs(self.x) > room or abs(self.y) > room:
                raise ConfigError(
                    f"expected the disc inside the marker (|x|, |y| <= {room:.4f}), found ({self.x!r}, {self.y!r})",
                    key="render.occluders.x",
                )

    @property
    def radius(self) -> float:
        """A disc's radius in units of the marker's side: pi r^2 = share."""
        return math.sqrt(self.share / math.pi)

    @classmethod
    def random(cls, kind: OccluderKind, share: float, rng: np.random.Generator) -> Occluder:
        """A seeded occluder of ``kind`` hiding ``share``: a uniform edge direction, or a uniform disc centre."""
        if kind is OccluderKind.FINGER_EDGE:
            return cls(kind, share, angle_rad=float(rng.uniform(0.0, 2.0 * math.pi)))
        room = max(0.0, 0.5 - math.sqrt(share / math.pi))
        x, y = rng.uniform(-room, room, 2)
        return cls(kind, share, x=float(x), y=float(y))

    def edge_offset(self) -> float:
        """A finger edge's line p . n = c (marker side units) that leaves ``share`` of the marker beyond it.

        The hidden area of the unit square beyond the line decreases with c; bisection on
        the exact area of the clipped square (:func:`_area_beyond`).
        """
        n = (math.cos(self.angle_rad), math.sin(self.angle_rad))
        reach = 0.5 * (abs(n[0]) + abs(n[1]))
        lo, hi = -reach, reach
        for _ in range(50):
            mid = 0.5 * (lo + hi)
            if _area_beyond(n, mid) > self.share:
                lo = mid
            else:
                hi = mid
        return 0.5 * (lo + hi)


def _clip_beyond(poly: list[tuple[float, float]], n: tuple[float, float], c: float) -> list[tuple[float, float]]:
    """The part of the convex polygon ``poly`` where p . n >= c (Sutherland-Hodgman, one edge)."""
    out: list[tuple[float, float]] = []
    for i, p in enumerate(poly):
        q = poly[(i + 1) % len(poly)]
        dp, dq = p[0] * n[0] + p[1] * n[1] - c, q[0] * n[0] + q[1] * n[1] - c
        if dp >= 0:
            out.append(p)
        if (dp >= 0) != (dq >= 0):
            t = dp / (dp - dq)
            out.append((p[0] + t * (q[0] - p[0]), p[1] + t * (q[1] - p[1])))
    return out


def _area_beyond(n: tuple[float, float], c: float) -> float:
    """Area of the unit square centred at 0 where p . n >= c."""
    poly = _clip_beyond([(-0.5, -0.5), (0.5, -0.5), (0.5, 0.5), (-0.5, 0.5)], n, c)
    return 0.5 * abs(sum(a[0] * b[1] - b[0] * a[1] for a, b in zip(poly, poly[1:] + poly[:1]))) if poly else 0.0


@dataclass(frozen=True, slots=True)
class RenderOptions:
    """What a frame suffers.

    Parameters
    ----------
    noise_std
        Standard deviation of the additive sensor noise, grey levels (0..255 scale): a
        quantised normal, seeded, rounded and clipped (:mod:`vfopt.vision.noise`).
    blur_px
        Sigma of a Gaussian blur, pixels.
    occlusion
        Fraction of the object marker hidden, 0..1: a finger-coloured band covers that
        fraction of the marker's width from its -x side (the object frame's), like a
        finger reaching over it.
    occluders
        More things over the object marker (:class:`Occluder`), drawn after the band.
    object_thickness_m
        Height of the object (its top face above the gripper plane); None: a cube, the
        smaller of the object's two sides.
    """

    noise_std: float = 0.0
    blur_px: float = 0.0
    occlusion: float = 0.0
    object_thickness_m: float | None = None
    occluders: tuple[Occluder, ...] = ()

    def __post_init__(self) -> None:
        for name in ("noise_std", "blur_px"):
            value = getattr(self, name)
            if not (is_finite_real(value) and value >= 0):
                raise ConfigError(f"expected a finite number >= 0, found {value!r}", key=f"render.{name}")
        if not (is_finite_real(self.occlusion) and 0.0 <= self.occlusion <= 1.0):
            raise ConfigError(f"expected a fraction in [0, 1], found {self.occlusion!r}", key="render.occlusion")
        t = self.object_thickness_m
        if t is not None and not (is_finite_real(t) and t > 0):
            raise ConfigError(f"expected a thickness > 0 (m) or None, found {t!r}", key="render.object_thickness_m")
        if not all(isinstance(o, Occluder) for o in self.occluders):
            raise ConfigError(f"expected a tuple of Occluder, found {self.occluders!r}", key="render.occluders")

    def thickness_m(self, obj: Rectangle) -> float:
        return min(obj.width_m, obj.height_m) if self.object_thickness_m is None else self.object_thickness_m


class FrameRenderer:
    """Renders frames of one scene (camera, layout, hand, object), reusing what does not move.

    The same images as drawing every frame from scratch (:func:`render` is one frame of a
    new renderer), faster for a sequence of frames:

    - the background and the palm, with the reference plate and marker, are drawn once per
      object thickness and copied into each frame; a finger that reaches them (its polygon,
      grown by ``BOX_MARGIN_PX``, meets the box they were drawn in: a separating-axis test)
      is drawn under them as before, the plate and the marker drawn over it again;
    - the blur and the noise write into buffers the renderer keeps, instead of allocating
      some 5 MB of arrays a frame (a fresh array costs a page fault per 4 kB page, which on
      a virtual machine cost more than the arithmetic); the noise is
      :func:`vfopt.vision.noise.add_noise` into a buffer kept, the same noise.

    Each frame returned is a new array. Not thread-safe (the buffers are shared by calls).
    """

    def __init__(self, camera: Camera, layout: MarkerLayout, hand: HandGeometry, obj: Rectangle) -> None:
        self.camera = camera
        self.layout = layout
        self.hand = hand
        self.obj = obj
        self._static: _StaticLayer | None = None
        self._work: np.ndarray | None = None
        self._blurred: np.ndarray | None = None
        self._noise: np.ndarray | None = None
        f_w, length = hand.finger_width_m, hand.travel_max_m + FINGER_EXTRA_M
        finger = ([0.0, length, length, 0.0], [0.0, 0.0, f_w, f_w])  # (along, across) of a finger's corners
        pad = ([PAD_START_M, length, length, PAD_START_M], [f_w - PAD_WIDTH_M, f_w - PAD_WIDTH_M, f_w, f_w])
        self._fingers = (np.array([finger[0], pad[0]] * 2), np.array([finger[1], pad[1]] * 2),
                         np.array([[0.0], [0.0], [hand.palm_width_m], [hand.palm_width_m]]))

    def render(
        self,
        theta_left_rad: float,
        theta_right_rad: float,
        pose: ObjectPose,
        options: RenderOptions = RenderOptions(),  # frozen, so a shared default is safe
        rng: np.random.Generator | int | None = None,
    ) -> np.ndarray:
        """A (height_px, width_px) uint8 frame of the hand holding the object at ``pose`` (see :func:`render`)."""
        import cv2

        if options.noise_std > 0 and rng is None:
            raise ConfigError(
                "expected a numpy Generator or a seed for the image noise (noise_std > 0), found rng=None", key="rng"
            )
        camera, layout = self.camera, self.layout
        near = camera.distance_m
        far = near + options.thickness_m(self.obj)
        static = self._static_layer(far)
        if self._work is None:
            self._work = np.empty_like(static.base)
        img = self._work

        # Gripper plane: the fingers and their pads over the palm, under the reference plate and marker.
        # Rows: left finger, its pad, right finger, its pad (u along the finger, n toward the object).
        cl, sl, cr, sr = math.cos(theta_left_rad), math.sin(theta_left_rad), math.cos(theta_right_rad), \
            math.sin(theta_right_rad)
        ux, uy = np.array([[cl], [cl], [cr], [cr]]), np.array([[sl], [sl], [sr], [sr]])
        nx, ny = np.array([[sl], [sl], [-sr], [-sr]]), np.array([[-cl], [-cl], [cr], [cr]])
        along, across, pivot_x = self._fingers
        u, v = camera.project(pivot_x + along * ux + across * nx, along * uy + across * ny, far)
        polygons = _fixed(u, v).reshape(4, 4, 1, 2)
        under_plate = _reaches(polygons[0], static.plate_box) or _reaches(polygons[2], static.plate_box)
        np.copyto(img, static.base if under_plate else static.scene)
        for points, grey in zip(polygons, (_GREY_FINGER, _GREY_PAD, _GREY_FINGER, _GREY_PAD)):
            cv2.fillConvexPoly(img, points, grey, cv2.LINE_AA, _SHIFT)
        if under_plate:
            _draw_plate(img, camera, layout, far)

        # The object: side walls, top face, marker, and what hides part of it.
        bx, by = object_vertices(self.obj, pose.x_m, pose.y_m, pose.yaw_rad)
        u_near, v_near = camera.project(bx, by, near)
        u_far, v_far = camera.project(bx, by, far)
        hull = cv2.convexHull(_fixed(np.concatenate([u_near, u_far]), np.concatenate([v_near, v_far])))
        cv2.fillConvexPoly(img, hull, _GREY_SIDE, cv2.LINE_AA, _SHIFT)
        cv2.fillConvexPoly(img, _fixed(u_near, v_near), _GREY_WHITE, cv2.LINE_AA, _SHIFT)
        _paste_marker(img, camera, layout, layout.object_id, pose, layout.object_marker_m, near)
        if options.occlusion > 0:
            s_m = layout.object_marker_m
            e = 0.25 * s_m  # the band reaches past the marker, over the face's margin
            x0, x1 = -s_m / 2.0 - e, -s_m / 2.0 + options.occlusion * s_m
            lx = np.array([x0, x1, x1, x0])
            ly = np.array([s_m / 2.0 + e, s_m / 2.0 + e, -s_m / 2.0 - e, -s_m / 2.0 - e])
            c, s = math.cos(pose.yaw_rad), math.sin(pose.yaw_rad)
            _fill(img, camera, pose.x_m + c * lx - s * ly, pose.y_m + s * lx + c * ly, near, _GREY_OCCLUDER)
        for occluder in options.occluders:
            _draw_occluder(img, camera, pose, layout.object_marker_m, near, occluder)

        if options.blur_px > 0:
            if self._blurred is None:
                self._blurred = np.empty_like(img)
            img = cv2.GaussianBlur(img, (0, 0), options.blur_px, dst=self._blurred)
        if options.noise_std <= 0:
            return img.copy()
        gen = rng if isinstance(rng, np.random.Generator) else np.random.default_rng(rng)
        if self._noise is None:
            self._noise = np.empty(img.shape, dtype=np.int16)
        return add_noise(img, options.noise_std, gen, work=self._noise)

    def _static_layer(self, far: float) -> _StaticLayer:
        """The background and the palm (``base``), and with the reference plate and marker (``scene``)."""
        if self._static is not None and self._static.far_m == far:
            return self._static
        camera, hand = self.camera, self.hand
        base = np.full((camera.height_px, camera.width_px), _GREY_BACKGROUND, dtype=np.uint8)
        w_p, f_w = hand.palm_width_m, hand.finger_width_m
        palm_x = np.array([-f_w - 0.005, w_p + f_w + 0.005, w_p + f_w + 0.005, -f_w - 0.005])
        palm_y = np.array([0.0, 0.0, -PALM_DEPTH_M, -PALM_DEPTH_M])
        _fill(base, camera, palm_x, palm_y, far, _GREY_PALM)
        base.setflags(write=False)
        scene = base.copy()
        box = _draw_plate(scene, camera, self.layout, far)
        scene.setflags(write=False)
        self._static = _StaticLayer(far, base, scene, box)
        return self._static


@dataclass(frozen=True, slots=True, eq=False)
class _StaticLayer:
    """What a renderer draws once per depth of the gripper plane (read-only images)."""

    far_m: float
    base: np.ndarray
    scene: np.ndarray
    plate_box: tuple[int, int, int, int]  # (x0, y0, x1, y1), pixels, the plate's and marker's reach


def render(
    camera: Camera,
    layout: MarkerLayout,
    hand: HandGeometry,
    obj: Rectangle,
    theta_left_rad: float,
    theta_right_rad: float,
    pose: ObjectPose,
    options: RenderOptions = RenderOptions(),  # frozen, so a shared default is safe
    rng: np.random.Generator | int | None = None,
) -> np.ndarray:
    """A (height_px, width_px) uint8 frame of the hand holding ``obj`` at ``pose``.

    ``pose`` is the object's centre and yaw in the gripper frame and the finger angles
    those of the same configuration (the renderer does not check the closed chain: it
    draws what it is given). ``rng`` (a Generator or a seed) drives the noise; it is
    required when ``options.noise_std > 0``. For a sequence of frames of one scene,
    :class:`FrameRenderer` gives the same images faster.
    """
    return FrameRenderer(camera, layout, hand, obj).render(theta_left_rad, theta_right_rad, pose, options, rng)


FINGER_REACH = 1.5
"""A finger edge's polygon reaches this many marker sides from the marker's centre (over the face and beyond)."""


def _draw_occluder(img: np.ndarray, camera: Camera, pose: ObjectPose, side_m: float, depth: float,
                   occluder: Occluder) -> None:
    """Draw ``occluder`` over the marker of side ``side_m`` centred at ``pose`` on the plane at ``depth``."""
    import cv2

    if occluder.share <= 0.0:
        return
    c, s = math.cos(pose.yaw_rad), math.sin(pose.yaw_rad)

    def to_image(lx: FloatArray, ly: FloatArray) -> tuple[FloatArray, FloatArray]:
        x, y = lx * side_m, ly * side_m
        return camera.project(pose.x_m + c * x - s * y, pose.y_m + s * x + c * y, depth)

    if occluder.kind is OccluderKind.FINGER_EDGE:
        n = (math.cos(occluder.angle_rad), math.sin(occluder.angle_rad))
        r = FINGER_REACH
        poly = _clip_beyond([(-r, -r), (r, -r), (r, r), (-r, r)], n, occluder.edge_offset())
        u, v = to_image(np.array([p[0] for p in poly]), np.array([p[1] for p in poly]))
        cv2.fillConvexPoly(img, _fixed(u, v), _GREY_OCCLUDER, cv2.LINE_AA, _SHIFT)
        return
    (uc,), (vc,) = to_image(np.array([occluder.x]), np.array([occluder.y]))
    radius_px = occluder.radius * side_m * camera.fx / depth
    if occluder.kind is OccluderKind.BLOB:
        centre = (round(uc * _SCALE), round(vc * _SCALE))
        cv2.circle(img, centre, round(radius_px * _SCALE), _GREY_OCCLUDER, -1, cv2.LINE_AA, _SHIFT)
        return
    # Glare: light added to the scene, saturated inside the core, fading to nothing over the halo.
    outer = radius_px * (1.0 + GLARE_HALO)
    x0, x1 = max(0, math.floor(uc - outer)), min(img.shape[1], math.ceil(uc + outer) + 1)
    y0, y1 = max(0, math.floor(vc - outer)), min(img.shape[0], math.ceil(vc + outer) + 1)
    if x1 <= x0 or y1 <= y0:
        return
    yy, xx = np.mgrid[y0:y1, x0:x1]
    d = np.hypot(xx - uc, yy - vc)
    fade = np.clip((outer - d) / max(outer - radius_px, 1e-6), 0.0, 1.0)  # 1 inside the core, 0 beyond the halo
    roi = img[y0:y1, x0:x1].astype(np.float64)
    img[y0:y1, x0:x1] = np.round(roi + fade * fade * (_GREY_GLARE - roi)).astype(np.uint8)


def _fixed(u: FloatArray, v: FloatArray) -> np.ndarray:
    """Pixel coordinates as cv2's fixed-point polygon points (``_SHIFT`` fractional bits)."""
    pts = np.stack([np.asarray(u, dtype=float), np.asarray(v, dtype=float)], axis=-1)
    return np.round(pts * _SCALE).astype(np.int32).reshape(-1, 1, 2)


def _polygon(camera: Camera, x: FloatArray, y: FloatArray, depth: float) -> np.ndarray:
    """The fixed-point image polygon of the points (x, y) of the plane at ``depth``."""
    u, v = camera.project(x, y, depth)
    return _fixed(u, v)


def _fill(img: np.ndarray, camera: Camera, x: FloatArray, y: FloatArray, depth: float, grey: int) -> np.ndarray:
    """Fill the polygon (x, y) of the plane at ``depth`` (antialiased); its fixed-point image points."""
    import cv2

    points = _polygon(camera, x, y, depth)
    cv2.fillConvexPoly(img, points, grey, cv2.LINE_AA, _SHIFT)
    return points


BOX_MARGIN_PX = 2
"""An antialiased polygon touches pixels up to one beyond its points' box: the boxes compared are this much larger."""


def _box(points: np.ndarray) -> tuple[int, int, int, int]:
    """(x0, y0, x1, y1): the pixels a fixed-point polygon can touch, ``BOX_MARGIN_PX`` around its points."""
    lo = points.reshape(-1, 2).min(axis=0) >> _SHIFT
    hi = points.reshape(-1, 2).max(axis=0) >> _SHIFT
    return (int(lo[0]) - BOX_MARGIN_PX, int(lo[1]) - BOX_MARGIN_PX, int(hi[0]) + 1 + BOX_MARGIN_PX,
            int(hi[1]) + 1 + BOX_MARGIN_PX)


def _reaches(points: np.ndarray, box: tuple[int, int, int, int]) -> bool:
    """Whether an antialiased convex polygon (fixed-point ``points``) can touch a pixel of ``box`` (x0, y0, x1, y1).

    The separating-axis test of the polygon grown by ``BOX_MARGIN_PX`` against the box's
    pixel square: the box's two axes (the polygon's own box), then each edge's normal.
    """
    p = points.reshape(-1, 2) / _SCALE
    x0, y0, x1, y1 = box
    m = BOX_MARGIN_PX
    if p[:, 0].max() + m < x0 or p[:, 0].min() - m > x1 or p[:, 1].max() + m < y0 or p[:, 1].min() - m > y1:
        return False
    corners = np.array([[x0, y0], [x1, y0], [x1, y1], [x0, y1]], dtype=float)
    for i in range(len(p)):
        edge = p[(i + 1) % len(p)] - p[i]
        length = math.hypot(edge[0], edge[1])
        if length == 0.0:
            continue
        normal = np.array([-edge[1], edge[0]]) / length
        a, b = p @ normal, corners @ normal
        if a.max() + m < b.min() or a.min() - m > b.max():
            return False
    return True


def _draw_plate(img: np.ndarray, camera: Camera, layout: MarkerLayout, far: float) -> tuple[int, int, int, int]:
    """The reference marker on its white plate (one white cell around it); the box of what was drawn."""
    plate = layout.reference_marker_m * (1.0 + 2.0 / layout.cells)
    x0, y0, x1, y1 = _box(_fill(img, camera, *marker_corners_in_plane(layout.reference_pose, plate), far, _GREY_WHITE))
    roi = _paste_marker(img, camera, layout, layout.reference_id, layout.reference_pose, layout.reference_marker_m,
                        far)
    if roi is not None:
        x0, y0, x1, y1 = min(x0, roi[0]), min(y0, roi[1]), max(x1, roi[2]), max(y1, roi[3])
    return x0, y0, x1, y1


def _paste_marker(
    img: np.ndarray,
    camera: Camera,
    layout: MarkerLayout,
    marker_id: int,
    pose: ObjectPose,
    side_m: float,
    depth: float,
) -> tuple[int, int, int, int] | None:
    """Warp marker ``marker_id`` onto the plane at ``depth``, centred at ``pose``; the box written (None: none)."""
    import cv2

    cells = layout.cells
    cell_px = max(2, math.ceil(camera.fx * side_m / (cells * depth)))
    src = _marker_levels(layout.dictionary, marker_id, cell_px)
    inner = cells * cell_px
    lo, hi = MARGIN_PX - 0.5, MARGIN_PX + inner - 0.5
    src_corners = np.array([[lo, lo], [hi, lo], [hi, hi], [lo, hi]], dtype=np.float32)
    u, v = camera.project(*marker_corners_in_plane(pose, side_m), depth)
    dst_corners = np.stack([u, v], axis=-1).astype(np.float32)
    homography = cv2.getPerspectiveTransform(src_corners, dst_corners)
    # Bounding box of the whole source (margin included), clipped to the frame.
    n = src.shape[0] - 0.5
    frame = np.array([[-0.5, -0.5, 1.0], [n, -0.5, 1.0], [n, n, 1.0], [-0.5, n, 1.0]]) @ homography.T
    uv = frame[:, :2] / frame[:, 2:]
    x0 = max(0, math.floor(uv[:, 0].min()))
    y0 = max(0, math.floor(uv[:, 1].min()))
    x1 = min(camera.width_px, math.ceil(uv[:, 0].max()) + 1)
    y1 = min(camera.height_px, math.ceil(uv[:, 1].max()) + 1)
    if x1 <= x0 or y1 <= y0:
        return None
    shift = np.array([[1.0, 0.0, -x0], [0.0, 1.0, -y0], [0.0, 0.0, 1.0]])
    roi = np.ascontiguousarray(img[y0:y1, x0:x1])
    cv2.warpPerspective(
        src,
        shift @ homography,
        (x1 - x0, y1 - y0),
        dst=roi,
        flags=cv2.INTER_LINEAR,
        borderMode=cv2.BORDER_TRANSPARENT,
    )
    img[y0:y1, x0:x1] = roi
    return x0, y0, x1, y1


@functools.lru_cache(maxsize=32)
def _marker_levels(dictionary: str, marker_id: int, cell_px: int) -> np.ndarray:
    """The marker image with a white margin, in the renderer's black and white grey levels (cached, read-only)."""
    src = marker_image(dictionary, marker_id, cell_px, MARGIN_PX).astype(np.float64)
    out = np.round(_GREY_BLACK + src * ((_GREY_WHITE - _GREY_BLACK) / 255.0)).astype(np.uint8)
    out.setflags(write=False)
    return out
