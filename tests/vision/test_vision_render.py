"""The renderer (vfopt/vision/render.py): geometry of what it draws, noise, options."""

from __future__ import annotations

import importlib
import math

import numpy as np
import pytest

from vfopt.errors import ConfigError
from vfopt.model import KinematicModel
from vfopt.model.contact import object_vertices
from vfopt.model.state import Configuration, ObjectPose
from vfopt.vision import Camera, MarkerLayout, RenderOptions, render
from vfopt.vision.markers import marker_corners_in_plane
from vfopt.vision.render import FINGER_EXTRA_M

pytest.importorskip("cv2", reason="rendering needs OpenCV: pip install 'vfopt[vision]'")

UP = math.pi / 2
CENTRED = ObjectPose(0.025, 0.095, 0.0)  # on the optical axis, yaw 0: marker edges along the pixel rows


def _frame(camera: Camera, layout: MarkerLayout, model: KinematicModel, pose: ObjectPose = CENTRED,
           options: RenderOptions | None = None, rng: int | None = None) -> np.ndarray:
    return render(camera, layout, model.hand, model.obj, UP, UP, pose, options or RenderOptions(), rng)


def _crossings(row: np.ndarray) -> list[float]:
    """Sub-pixel positions where a grey profile crosses halfway between its local extremes."""
    out = []
    for i in range(len(row) - 1):
        a, b = float(row[i]), float(row[i + 1])
        lo, hi = float(row[max(0, i - 4):i + 6].min()), float(row[max(0, i - 4):i + 6].max())
        mid = 0.5 * (lo + hi)
        if hi - lo > 100 and (a - mid) * (b - mid) < 0:
            out.append(i + (mid - a) / (b - a))
    return out


def test_frame_shape_and_determinism(camera: Camera, layout: MarkerLayout, model: KinematicModel) -> None:
    opts = RenderOptions(noise_std=3.0, blur_px=0.8)
    a = _frame(camera, layout, model, options=opts, rng=7)
    b = _frame(camera, layout, model, options=opts, rng=7)
    c = _frame(camera, layout, model, options=opts, rng=8)
    assert a.shape == (480, 640) and a.dtype == np.uint8
    assert np.array_equal(a, b) and not np.array_equal(a, c)
    gen = np.random.default_rng(7)
    assert np.array_equal(a, render(camera, layout, model.hand, model.obj, UP, UP, CENTRED, opts, gen))


def test_marker_edges_lie_where_the_pinhole_puts_them(camera: Camera, layout: MarkerLayout,
                                                      model: KinematicModel) -> None:
    img = _frame(camera, layout, model, options=RenderOptions(blur_px=0.8)).astype(float)
    # Object marker, top face at depth 0.20 m: 18 mm = 54 px, centred on the principal point.
    row = img[round(camera.cv) - 20]  # through the black border's left and right columns
    u, _ = camera.project(*marker_corners_in_plane(CENTRED, layout.object_marker_m))
    found = [x for x in _crossings(row) if abs(x - u.min()) < 3 or abs(x - u.max()) < 3]
    assert len(found) == 2
    assert found[0] == pytest.approx(u.min(), abs=0.1) and found[1] == pytest.approx(u.max(), abs=0.1)
    # Reference marker on the gripper plane, 2.5 cm (the cube's thickness) farther: 20 mm = 53.3 px.
    far = camera.distance_m + model.obj.width_m
    u, v = camera.project(*marker_corners_in_plane(layout.reference_pose, layout.reference_marker_m), far)
    row = img[round(v.mean()) - 20]
    found = [x for x in _crossings(row) if abs(x - u.min()) < 3 or abs(x - u.max()) < 3]
    assert len(found) == 2
    assert found[1] - found[0] == pytest.approx(0.02 * 600 / 0.225, abs=0.15)
    assert found[0] == pytest.approx(u.min(), abs=0.1)


def test_object_face_and_sides(camera: Camera, layout: MarkerLayout, model: KinematicModel) -> None:
    pose = ObjectPose(0.06, 0.07, 0.3)  # off the optical axis: one side wall shows
    img = _frame(camera, layout, model, pose)
    vx, vy = object_vertices(model.obj, pose.x_m, pose.y_m, pose.yaw_rad)
    u, v = camera.project(vx, vy)
    # Just inside the top face's corners: white; the face's centre: the marker.
    centre_u, centre_v = camera.project(pose.x_m, pose.y_m)
    for cu, cv in zip(u, v):
        pu, pv = cu + 0.1 * (centre_u - cu), cv + 0.1 * (centre_v - cv)
        assert img[round(pv), round(pu)] == 225
    # The nearer top face looks larger than the bottom one, so the walls facing the optical axis
    # show: halfway between the top and bottom images of the corner nearest the axis is a wall.
    far_u, far_v = camera.project(vx, vy, camera.distance_m + model.obj.width_m)
    i = int(np.argmin((u - camera.cu) ** 2 + (v - camera.cv) ** 2))
    assert img[round((v[i] + far_v[i]) / 2), round((u[i] + far_u[i]) / 2)] == 150


def test_noise_is_gaussian_with_the_asked_std(camera: Camera, layout: MarkerLayout, model: KinematicModel) -> None:
    clean = _frame(camera, layout, model)
    noisy = _frame(camera, layout, model, options=RenderOptions(noise_std=4.0), rng=1)
    patch = (noisy[:80, 400:].astype(float) - clean[:80, 400:])  # flat background, far from clipping
    assert abs(patch.mean()) < 0.1 and patch.std() == pytest.approx(4.0, rel=0.03)
    # the noise itself (vfopt.vision.noise) is tested in test_vision_noise.py


def test_noise_needs_a_generator(camera: Camera, layout: MarkerLayout, model: KinematicModel) -> None:
    with pytest.raises(ConfigError, match="rng: expected a numpy Generator or a seed for the image noise"):
        _frame(camera, layout, model, options=RenderOptions(noise_std=1.0))


def test_occlusion_covers_the_markers_minus_x_side(camera: Camera, layout: MarkerLayout,
                                                   model: KinematicModel) -> None:
    img = _frame(camera, layout, model, options=RenderOptions(occlusion=0.5))
    s = layout.object_marker_m
    for x_local in (-0.45 * s, -0.05 * s):
        u, v = camera.project(CENTRED.x_m + x_local, CENTRED.y_m + 0.3 * s)
        assert img[round(float(v)), round(float(u))] == 40
    clean = _frame(camera, layout, model)
    u, v = camera.project(CENTRED.x_m + 0.3 * s, CENTRED.y_m)
    assert img[round(float(v)), round(float(u))] == clean[round(float(v)), round(float(u))]


@pytest.mark.parametrize(
    ("kwargs", "message"),
    [
        ({"noise_std": -1.0}, "render.noise_std: expected a finite number >= 0, found -1.0"),
        ({"blur_px": float("inf")}, "render.blur_px: expected a finite number >= 0, found inf"),
        ({"occlusion": 1.5}, r"render.occlusion: expected a fraction in \[0, 1\], found 1.5"),
        ({"object_thickness_m": 0.0}, r"render.object_thickness_m: expected a thickness > 0 \(m\) or None"),
    ],
)
def test_bad_options_say_what_was_expected(kwargs: dict[str, float], message: str) -> None:
    with pytest.raises(ConfigError, match="^" + message):
        RenderOptions(**kwargs)


def _rectangles_overlap(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Separating-axis test of convex quadrilaterals a (n, 4, 2) against one b (4, 2); True = overlap."""
    overlap = np.ones(a.shape[0], dtype=bool)
    for poly in (a, np.broadcast_to(b, a.shape)):
        for j in range(2):  # a rectangle has two edge directions
            edge = poly[:, (j + 1) % 4] - poly[:, j]
            axis = np.stack([-edge[:, 1], edge[:, 0]], axis=-1)
            pa = np.einsum("nkd,nd->nk", a, axis)
            pb = np.einsum("kd,nd->nk", b, axis)
            overlap &= (pa.max(axis=1) >= pb.min(axis=1)) & (pb.max(axis=1) >= pa.min(axis=1))
    return overlap


def _convex_overlap(points: np.ndarray, quad: np.ndarray) -> bool:
    """Separating-axis test of the convex hull of ``points`` (k, 2) against a quadrilateral (4, 2)."""
    import cv2

    hull = cv2.convexHull(points.astype(np.float32)).reshape(-1, 2).astype(float)
    for poly in (hull, quad):
        for j in range(len(poly)):
            edge = poly[(j + 1) % len(poly)] - poly[j]
            axis = np.array([-edge[1], edge[0]])
            a, b = hull @ axis, quad @ axis
            if a.max() < b.min() or b.max() < a.min():
                return False
    return True


def test_reference_marker_is_never_covered_and_both_markers_stay_in_view(
    camera: Camera, layout: MarkerLayout, model: KinematicModel, workspace: list[Configuration]
) -> None:
    hand, far = model.hand, camera.distance_m + model.obj.width_m
    plate_m = layout.reference_marker_m * (1 + 2 / layout.cells)
    pu, pv = camera.project(*marker_corners_in_plane(layout.reference_pose, plate_m), far)
    plate = np.stack([pu, pv], axis=-1)
    assert plate.min() > 10 and pu.max() < camera.width_px - 10 and pv.max() < camera.height_px - 10
    tl = np.array([c.theta_left_rad for c in workspace])
    tr = np.array([c.theta_right_rad for c in workspace])
    length = hand.travel_max_m + FINGER_EXTRA_M
    along = np.array([0.0, length, length, 0.0])
    across = np.array([0.0, 0.0, hand.finger_width_m, hand.finger_width_m])
    for pivot, theta, side in ((0.0, tl, 1.0), (hand.palm_width_m, tr, -1.0)):
        c, s = np.cos(theta)[:, None], np.sin(theta)[:, None]
        fx = pivot + along * c + across * side * s
        fy = along * s - across * side * c
        fu, fv = camera.project(fx, fy, far)
        assert not _rectangles_overlap(np.stack([fu, fv], axis=-1), plate).any()
    x = np.array([c.object.x_m for c in workspace])
    y = np.array([c.object.y_m for c in workspace])
    yaw = np.array([c.object.yaw_rad for c in workspace])
    vx, vy = object_vertices(model.obj, x, y, yaw)
    u_top, v_top = camera.project(vx, vy)
    u_bottom, v_bottom = camera.project(vx, vy, far)
    u_all, v_all = np.concatenate([u_top, u_bottom], axis=1), np.concatenate([v_top, v_bottom], axis=1)
    # The object's image (the convex hull of its top and bottom faces) stays clear of the plate:
    # a bounding-box test first, the separating-axis test where the boxes meet.
    clear = (u_all.min(axis=1) > pu.max()) | (u_all.max(axis=1) < pu.min()) | (v_all.max(axis=1) < pv.min())
    clear |= v_all.min(axis=1) > pv.max()
    for i in np.flatnonzero(~clear):
        assert not _convex_overlap(np.stack([u_all[i], v_all[i]], axis=-1), plate), workspace[i]
    # The object marker is always in view, with room for the detector.
    mx, my = marker_corners_in_plane(ObjectPose(0.0, 0.0, 0.0), layout.object_marker_m)
    cu, cv = camera.project(x[:, None] + np.cos(yaw)[:, None] * mx - np.sin(yaw)[:, None] * my,
                            y[:, None] + np.sin(yaw)[:, None] * mx + np.cos(yaw)[:, None] * my)
    assert cu.min() > 20 and cu.max() < camera.width_px - 20 and cv.min() > 20 and cv.max() < camera.height_px - 20


def test_a_frame_renderer_draws_the_frames_the_renderer_drew_before(camera: Camera, layout: MarkerLayout,
                                                                   model: KinematicModel,
                                                                   monkeypatch: pytest.MonkeyPatch) -> None:
    """FrameRenderer (static layer, buffers) against the renderer as it was (render_before.py): the same pixels.

    Seeded configurations across and beyond the joint limits (a left finger over the reference
    plate among them), with and without blur, noise, the band, each kind of occluder and
    another thickness, one renderer for all; each frame a new array.
    """
    from render_before import render_before

    from vfopt.vision.render import FrameRenderer, Occluder, OccluderKind

    gen = np.random.default_rng(2026)
    renderer = FrameRenderer(camera, layout, model.hand, model.obj)
    left, right = model.hand.left_range, model.hand.right_range
    frames = []
    for i in range(60):
        theta_left = 2.9 if i % 10 == 0 else float(gen.uniform(left.min_rad, left.max_rad))  # 2.9: over the plate
        theta_right = float(gen.uniform(right.min_rad, right.max_rad))
        pose = ObjectPose(float(gen.uniform(-0.02, 0.07)), float(gen.uniform(0.04, 0.14)), float(gen.uniform(-3, 3)))
        kind = list(OccluderKind)[i % 3]
        options = RenderOptions(noise_std=(0.0, 2.0, 3.0)[i % 3], blur_px=(0.0, 0.7, 1.3, 0.8)[i % 4],
                                occlusion=0.3 if i % 7 == 0 else 0.0,
                                occluders=(Occluder.random(kind, 0.08, gen),) if i % 2 else (),
                                object_thickness_m=0.03 if i % 5 == 0 else None)
        before = render_before(camera, layout, model.hand, model.obj, theta_left, theta_right, pose, options, i)
        frame = renderer.render(theta_left, theta_right, pose, options, i)
        assert frame.dtype == np.uint8 and frame.shape == before.shape
        assert np.array_equal(frame, before), f"frame {i}: {int(np.count_nonzero(frame != before))} pixels differ"
        frames.append(frame)
    assert len({id(f) for f in frames}) == len(frames) and not any(np.shares_memory(frames[0], f) for f in frames[1:])
    # theta_L = 2.9 rad reaches the reference plate: the plate is drawn again over the finger (once more
    # than the static layer's own drawing), and not for upright fingers
    render_module = importlib.import_module("vfopt.vision.render")
    drawn = []
    real = render_module._draw_plate
    monkeypatch.setattr(render_module, "_draw_plate", lambda *args: drawn.append(1) or real(*args))
    for theta_left, times in ((2.9, 2), (UP, 1)):
        drawn.clear()
        FrameRenderer(camera, layout, model.hand, model.obj).render(theta_left, UP, CENTRED)
        assert len(drawn) == times
