"""The renderer as it was before :class:`vfopt.vision.render.FrameRenderer` (2026-12-17): the reference its frames are
compared with (tests/vision/test_vision_render.py). Every frame drawn from scratch into new arrays, in this order:
background, palm, fingers and pads, reference plate and marker, object sides, face, marker, band, occluders; then the
blur, then the noise. The noise is the library's own (:func:`vfopt.vision.noise.add_noise`, the same helper the
renderer calls; it replaced the Box-Muller transform this renderer drew), so a comparison checks everything but the
noise draw. Not used by the library."""

from __future__ import annotations

import math

import numpy as np

from vfopt.model.contact import object_vertices
from vfopt.model.geometry import HandGeometry, Rectangle
from vfopt.model.state import ObjectPose
from vfopt.vision.camera import Camera
from vfopt.vision.markers import MarkerLayout, marker_corners_in_plane
from vfopt.vision.noise import add_noise
from vfopt.vision.render import (
    _GREY_BACKGROUND,
    _GREY_FINGER,
    _GREY_OCCLUDER,
    _GREY_PAD,
    _GREY_PALM,
    _GREY_SIDE,
    _GREY_WHITE,
    _SHIFT,
    FINGER_EXTRA_M,
    PAD_START_M,
    PAD_WIDTH_M,
    PALM_DEPTH_M,
    RenderOptions,
    _draw_occluder,
    _fill,
    _fixed,
    _paste_marker,
)


def render_before(camera: Camera, layout: MarkerLayout, hand: HandGeometry, obj: Rectangle, theta_left_rad: float,
                  theta_right_rad: float, pose: ObjectPose, options: RenderOptions,
                  rng: np.random.Generator | int | None = None) -> np.ndarray:
    import cv2

    thickness = options.thickness_m(obj)
    near = camera.distance_m
    far = near + thickness
    img: np.ndarray = np.full((camera.height_px, camera.width_px), _GREY_BACKGROUND, dtype=np.uint8)
    w_p, f_w = hand.palm_width_m, hand.finger_width_m
    length = hand.travel_max_m + FINGER_EXTRA_M
    palm_x = np.array([-f_w - 0.005, w_p + f_w + 0.005, w_p + f_w + 0.005, -f_w - 0.005])
    palm_y = np.array([0.0, 0.0, -PALM_DEPTH_M, -PALM_DEPTH_M])
    _fill(img, camera, palm_x, palm_y, far, _GREY_PALM)
    for pivot_x, theta, side in ((0.0, theta_left_rad, 1.0), (w_p, theta_right_rad, -1.0)):
        c, s = math.cos(theta), math.sin(theta)
        ux, uy, nx, ny = c, s, side * s, -side * c
        along = np.array([0.0, length, length, 0.0])
        across = np.array([0.0, 0.0, f_w, f_w])
        _fill(img, camera, pivot_x + along * ux + across * nx, along * uy + across * ny, far, _GREY_FINGER)
        along = np.array([PAD_START_M, length, length, PAD_START_M])
        across = np.array([f_w - PAD_WIDTH_M, f_w - PAD_WIDTH_M, f_w, f_w])
        _fill(img, camera, pivot_x + along * ux + across * nx, along * uy + across * ny, far, _GREY_PAD)
    plate = layout.reference_marker_m * (1.0 + 2.0 / layout.cells)
    _fill(img, camera, *marker_corners_in_plane(layout.reference_pose, plate), far, _GREY_WHITE)
    _paste_marker(img, camera, layout, layout.reference_id, layout.reference_pose, layout.reference_marker_m, far)
    bx, by = object_vertices(obj, pose.x_m, pose.y_m, pose.yaw_rad)
    u_near, v_near = camera.project(bx, by, near)
    u_far, v_far = camera.project(bx, by, far)
    hull = cv2.convexHull(_fixed(np.concatenate([u_near, u_far]), np.concatenate([v_near, v_far])))
    cv2.fillConvexPoly(img, hull, _GREY_SIDE, cv2.LINE_AA, _SHIFT)
    cv2.fillConvexPoly(img, _fixed(u_near, v_near), _GREY_WHITE, cv2.LINE_AA, _SHIFT)
    _paste_marker(img, camera, layout, layout.object_id, pose, layout.object_marker_m, near)
    if options.occlusion > 0:
        s_m = layout.object_marker_m
        e = 0.25 * s_m
        x0, x1 = -s_m / 2.0 - e, -s_m / 2.0 + options.occlusion * s_m
        lx = np.array([x0, x1, x1, x0])
        ly = np.array([s_m / 2.0 + e, s_m / 2.0 + e, -s_m / 2.0 - e, -s_m / 2.0 - e])
        c, s = math.cos(pose.yaw_rad), math.sin(pose.yaw_rad)
        _fill(img, camera, pose.x_m + c * lx - s * ly, pose.y_m + s * lx + c * ly, near, _GREY_OCCLUDER)
    for occluder in options.occluders:
        _draw_occluder(img, camera, pose, layout.object_marker_m, near, occluder)
    if options.blur_px > 0:
        img = cv2.GaussianBlur(img, (0, 0), options.blur_px)
    if options.noise_std > 0:
        gen = rng if isinstance(rng, np.random.Generator) else np.random.default_rng(rng)
        img = add_noise(img, options.noise_std, gen)
    return img
