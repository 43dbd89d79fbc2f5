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
Gaussian noise (the sensor).

The camera is an ideal pinhole: its ``distortion`` coefficients (a real camera's) are
not drawn. Grey levels are fixed (see the ``_GREY`` names). A frame takes about 0.3 ms
clean and 3 ms with noise 3 and blur 0.8, mostly the noise (``benchmarks/vision.py``).
"""

from __future__ import annotations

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

_GREY_BACKGROUND = 60
_GREY_PALM = 95
_GREY_FINGER = 40
_GREY_PAD = 125
_GREY_SIDE = 150
_GREY_WHITE = 225  # the object's top face, the marker's white cells, the reference plate
_GREY_BLACK = 25  # the marker's black cells
_GREY_OCCLUDER = _GREY_FINGER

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


@dataclass(frozen=True, slots=True)
class RenderOptions:
    """What a frame suffers.

    Parameters
    ----------
    noise_std
        Standard deviation of additive Gaussian noise, grey levels (0..255 scale).
    blur_px
        Sigma of a Gaussian blur, pixels.
    occlusion
        Fraction of the object marker hidden, 0..1: a finger-coloured band covers that
        fraction of the marker's width from its -x side (the object frame's), like a
        finger reaching over it.
    object_thickness_m
        Height of the object (its top face above the gripper plane); None: a cube, the
        smaller of the object's two sides.
    """

    noise_std: float = 0.0
    blur_px: float = 0.0
    occlusion: float = 0.0
    object_thickness_m: float | None = None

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

    def thickness_m(self, obj: Rectangle) -> float:
        return min(obj.width_m, obj.height_m) if self.object_thickness_m is None else self.object_thickness_m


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
    required when ``options.noise_std > 0``.
    """
    import cv2

    if options.noise_std > 0 and rng is None:
        raise ConfigError(
            "expected a numpy Generator or a seed for the image noise (noise_std > 0), found rng=None", key="rng"
        )
    thickness = options.thickness_m(obj)
    near = camera.distance_m
    far = near + thickness
    img: np.ndarray = np.full((camera.height_px, camera.width_px), _GREY_BACKGROUND, dtype=np.uint8)

    # Gripper plane: palm, fingers, pads, reference plate and marker.
    w_p, f_w = hand.palm_width_m, hand.finger_width_m
    length = hand.travel_max_m + FINGER_EXTRA_M
    palm_x = np.array([-f_w - 0.005, w_p + f_w + 0.005, w_p + f_w + 0.005, -f_w - 0.005])
    palm_y = np.array([0.0, 0.0, -PALM_DEPTH_M, -PALM_DEPTH_M])
    _fill(img, camera, palm_x, palm_y, far, _GREY_PALM)
    for pivot_x, theta, side in ((0.0, theta_left_rad, 1.0), (w_p, theta_right_rad, -1.0)):
        c, s = math.cos(theta), math.sin(theta)
        ux, uy, nx, ny = c, s, side * s, -side * c  # u along the finger, n toward the object
        along = np.array([0.0, length, length, 0.0])
        across = np.array([0.0, 0.0, f_w, f_w])
        _fill(img, camera, pivot_x + along * ux + across * nx, along * uy + across * ny, far, _GREY_FINGER)
        along = np.array([PAD_START_M, length, length, PAD_START_M])
        across = np.array([f_w - PAD_WIDTH_M, f_w - PAD_WIDTH_M, f_w, f_w])
        _fill(img, camera, pivot_x + along * ux + across * nx, along * uy + across * ny, far, _GREY_PAD)
    plate = layout.reference_marker_m * (1.0 + 2.0 / layout.cells)  # one white cell around the marker
    _fill(img, camera, *marker_corners_in_plane(layout.reference_pose, plate), far, _GREY_WHITE)
    _paste_marker(img, camera, layout, layout.reference_id, layout.reference_pose, layout.reference_marker_m, far)

    # The object: side walls, top face, marker, and what hides part of it.
    bx, by = object_vertices(obj, pose.x_m, pose.y_m, pose.yaw_rad)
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

    if options.blur_px > 0:
        img = cv2.GaussianBlur(img, (0, 0), options.blur_px)
    if options.noise_std > 0:
        gen = rng if isinstance(rng, np.random.Generator) else np.random.default_rng(rng)
        noisy = gaussian_noise(gen, img.size).reshape(img.shape)
        noisy *= np.float32(options.noise_std)
        noisy += img
        noisy += np.float32(0.5)
        np.clip(noisy, 0.0, 255.0, out=noisy)
        img = noisy.astype(np.uint8)
    return img


def gaussian_noise(rng: np.random.Generator, n: int) -> np.ndarray:
    """``n`` standard normal float32 samples by the Box-Muller transform.

    About 2.5 times faster than ``rng.standard_normal(n, dtype=np.float32)`` for a
    frame's 307,200 pixels, which keeps a noisy frame within its time budget; the
    uniforms come from ``rng``, so the noise is seeded like everything else.
    """
    half = (n + 1) // 2
    uniform = rng.random(2 * half, dtype=np.float32)
    radius = np.sqrt(np.float32(-2.0) * np.log(np.float32(1.0) - uniform[:half]))
    angle = uniform[half:] * np.float32(2.0 * math.pi)
    out = np.empty(2 * half, dtype=np.float32)
    np.multiply(radius, np.cos(angle), out=out[:half])
    np.multiply(radius, np.sin(angle), out=out[half:])
    return out[:n]


def _fixed(u: FloatArray, v: FloatArray) -> np.ndarray:
    """Pixel coordinates as cv2's fixed-point polygon points (``_SHIFT`` fractional bits)."""
    pts = np.stack([np.asarray(u, dtype=float), np.asarray(v, dtype=float)], axis=-1)
    return np.round(pts * _SCALE).astype(np.int32).reshape(-1, 1, 2)


def _fill(img: np.ndarray, camera: Camera, x: FloatArray, y: FloatArray, depth: float, grey: int) -> None:
    import cv2

    u, v = camera.project(x, y, depth)
    cv2.fillConvexPoly(img, _fixed(u, v), grey, cv2.LINE_AA, _SHIFT)


def _paste_marker(
    img: np.ndarray,
    camera: Camera,
    layout: MarkerLayout,
    marker_id: int,
    pose: ObjectPose,
    side_m: float,
    depth: float,
) -> None:
    """Warp marker ``marker_id`` onto the plane at ``depth``, centred at ``pose``."""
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
        return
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


@functools.lru_cache(maxsize=32)
def _marker_levels(dictionary: str, marker_id: int, cell_px: int) -> np.ndarray:
    """The marker image with a white margin, in the renderer's black and white grey levels (cached, read-only)."""
    src = marker_image(dictionary, marker_id, cell_px, MARGIN_PX).astype(np.float64)
    out = np.round(_GREY_BLACK + src * ((_GREY_WHITE - _GREY_BLACK) / 255.0)).astype(np.uint8)
    out.setflags(write=False)
    return out
