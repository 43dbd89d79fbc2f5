"""The edge refinement's robust line fit gives the doubles of the forms it replaced.

:func:`vfopt.vision.detect.refine_corners` takes a median of the residuals (to reject the edge points
a wire or a finger moved) and fits lines by weighted least squares; both were rewritten with fewer numpy
calls. A corner off in the last place changes the measured pose and so the closed loop: the results
must be the same doubles as the old forms', kept here as the reference.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from vfopt.errors import ConfigError
from vfopt.vision import Camera, MarkerDetector, MarkerLayout, detect
from vfopt.vision.detect import REGION_SIDE_PX
from vfopt.vision.features import features_from_corners


def _median_reference(values: np.ndarray, w: np.ndarray) -> np.ndarray:
    count = np.count_nonzero(w > 0, axis=-1)
    ordered = np.sort(np.where(w > 0, values, np.inf), axis=-1)
    middle = np.take_along_axis(ordered, np.maximum(count - 1, 0)[..., None] // 2, axis=-1)[..., 0]
    return np.where(count > 0, middle, 0.0)


def _line_fit_reference(t: np.ndarray, x: np.ndarray, w: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    wt = w * t
    s0, s1, s2, sx, stx = np.add.reduce(np.stack([w, wt, wt * t, w * x, wt * x]), axis=-1)
    det = s0 * s2 - s1 * s1
    det = np.where(np.abs(det) < 1e-12, np.nan, det)
    return (s2 * sx - s1 * stx) / det, (s0 * stx - s1 * sx) / det


def _same(a: np.ndarray, b: np.ndarray) -> bool:
    return a.shape == b.shape and a.dtype == b.dtype and bool(np.array_equal(a, b, equal_nan=True))


@pytest.mark.parametrize("markers", (1, 2, 3))
def test_the_median_and_the_line_fit_are_the_old_forms_doubles(markers: int) -> None:
    rng = np.random.default_rng(21)
    t = np.linspace(0.15, 0.85, detect.EDGE_SAMPLES)
    empty_rows = 0
    for trial in range(300):
        shape = (markers, 4, detect.EDGE_SAMPLES)
        x = rng.normal(0.0, 2.0, shape) + rng.uniform(-3, 3, shape[:-1])[..., None]
        if trial % 3 == 0:  # ties, as quantised edge positions make them
            x = np.round(x, 1)
        w = (rng.random(shape) > rng.uniform(0.0, 0.9)).astype(np.float64)
        if trial % 5 == 0:
            w[0, int(rng.integers(0, 4))] = 0.0  # a side with no clean profile
        empty_rows += int((w.sum(axis=-1) == 0).sum())
        resid = np.abs(x - rng.normal(0, 0.5, shape))
        assert _same(detect._median(resid, w), _median_reference(resid, w)), trial
        for a, b in zip(detect._line_fit(t, x, w), _line_fit_reference(t, x, w)):
            assert _same(a, b), trial
    assert empty_rows > 10  # the no-point rows (median 0, a nan fit) were compared too


def _robust_reference(t: np.ndarray, x: np.ndarray, w: np.ndarray) -> tuple[tuple[np.ndarray, ...], str]:
    """The robust fit as it was (every pass fitted), and which of its fits changed the weights ('1' or '0':
    the two passes and the final one): the fast form skips the fits whose weights are those of the last."""
    a, b = _line_fit_reference(t, x, w)
    fitted, changed = w, ""
    for _ in range(detect.ROBUST_PASSES):
        resid = np.abs(x - a[..., None] - b[..., None] * t)
        keep = w * (resid <= np.maximum(detect.MIN_INLIER_PX, 3.0 * 1.4826 * _median_reference(resid, w))[..., None])
        changed += "1" if (keep != fitted).any() else "0"
        a, b = _line_fit_reference(t, x, keep)
        fitted = keep
    resid = np.abs(x - a[..., None] - b[..., None] * t)
    w = w * (resid < np.maximum(0.2, 2.5 * detect._rms(resid, w))[..., None])
    changed += "1" if (w != fitted).any() else "0"
    a, b = _line_fit_reference(t, x, w)
    rms = detect._rms(np.abs(x - a[..., None] - b[..., None] * t), w)
    return (a, b, w, rms), changed


@pytest.mark.parametrize("markers", (1, 2))
def test_the_robust_fit_that_skips_repeated_fits_gives_the_doubles_of_every_pass(markers: int) -> None:
    rng = np.random.default_rng(8)
    t = np.linspace(0.15, 0.85, detect.EDGE_SAMPLES)
    paths = set()
    for trial in range(600):
        shape = (markers, 4, detect.EDGE_SAMPLES)
        x = (rng.uniform(-3, 3, shape[:-1])[..., None] + rng.uniform(-0.5, 0.5, shape[:-1])[..., None] * t
             + rng.normal(0.0, rng.choice([0.02, 0.05, 0.2]), shape))
        outliers = rng.random(shape) < rng.choice([0.0, 0.0, 0.05, 0.2])  # a wire, a finger at a corner
        x = np.where(outliers, x + rng.normal(0.0, 2.0, shape), x)
        if trial % 4 == 0:
            x = np.round(x, 2)  # ties
        w = (rng.random(shape) > rng.choice([0.0, 0.1, 0.5])).astype(np.float64)
        if trial % 7 == 0:
            w[0, int(rng.integers(0, 4))] = 0.0  # a side with no clean profile (a nan fit)
        expected, changed = _robust_reference(t, x, w)
        paths.add(changed)
        for got, want in zip(detect._robust_line_fit(t, x, w), expected):
            assert _same(got, want), (trial, changed)
    # every way through: nothing rejected; the first pass only; both passes; the final rejection alone or after
    assert {"000", "100", "110", "001", "101", "111"} <= paths, paths


def _features_reference(corners: np.ndarray) -> np.ndarray:
    """features_from_corners as it was, on numpy rows."""
    p0, p1, p2, p3 = np.asarray(corners, dtype=float)
    d1, d2 = p2 - p0, p3 - p1
    denom = d1[0] * d2[1] - d1[1] * d2[0]
    r = p1 - p0
    t = (r[0] * d2[1] - r[1] * d2[0]) / denom
    centre = p0 + t * d1
    axis = (p1 + p2) - (p0 + p3)
    return np.array([centre[0], centre[1], math.atan2(axis[1], axis[0])])


def test_the_features_in_floats_are_the_numpy_rows_doubles() -> None:
    rng = np.random.default_rng(4)
    square = np.array([[-1.0, -1.0], [1.0, -1.0], [1.0, 1.0], [-1.0, 1.0]])
    for trial in range(3000):
        angle = rng.uniform(-math.pi, math.pi)
        rot = np.array([[math.cos(angle), -math.sin(angle)], [math.sin(angle), math.cos(angle)]])
        corners = rng.uniform(0, 640, 2) + rng.uniform(5, 60) * square @ rot.T + rng.normal(0, 1.5, (4, 2))
        if trial % 3 == 0:
            corners = np.round(corners, 2)  # detector-like sub-pixel values
        assert _same(features_from_corners(corners), _features_reference(corners)), trial
    with pytest.raises(ConfigError, match="parallel diagonals"):
        features_from_corners(np.zeros((4, 2)))


def test_the_region_centre_in_floats_is_the_numpy_mean() -> None:
    pytest.importorskip("cv2", reason="the detector needs OpenCV: pip install 'vfopt[vision]'")
    detector = MarkerDetector(Camera(), MarkerLayout(), opencv_threads=None)
    rng = np.random.default_rng(6)
    half = REGION_SIDE_PX // 2
    ties = 0
    for trial in range(3000):
        corners = rng.uniform(-20, 660, 2) + rng.normal(0, 20, (4, 2))
        if trial % 2 == 0:
            corners = np.round(corners * 2) / 2  # half pixels: the centre on a rounding tie
        cu, cv = corners.mean(axis=0)
        ties += int(cu % 1 == 0.5 or cv % 1 == 0.5)
        x0 = min(max(0, round(cu) - half), max(0, 640 - REGION_SIDE_PX))
        y0 = min(max(0, round(cv) - half), max(0, 480 - REGION_SIDE_PX))
        assert detector.region(corners) == (x0, y0, x0 + REGION_SIDE_PX, y0 + REGION_SIDE_PX), trial
    assert ties > 100


_NEXT, _PREVIOUS, _TURN = np.array([1, 2, 3, 0]), np.array([3, 0, 1, 2]), np.array([1.0, -1.0])


def _norm_reference(v: np.ndarray) -> np.ndarray:
    return np.asarray(np.sqrt(np.add.reduce(v * v, axis=-1)))


def _refine_once_reference(grey: np.ndarray, c: np.ndarray, cells: int) -> tuple[np.ndarray, np.ndarray]:
    """One refinement pass as it was: every step an array over the markers' sides (the robust fit the module's)."""
    import cv2

    k, unit, t = c.shape[0], detect._UNIT, detect._ALONG
    nxt = c[:, _NEXT]
    vec = nxt - c
    length = _norm_reference(vec)
    n = (vec / length[..., None])[..., ::-1] * _TURN
    centre = (c[:, 0:1] + c[:, 1:2] + c[:, 2:3] + c[:, 3:4]) / 4.0
    n = n * np.sign(np.add.reduce(((c + nxt) / 2.0 - centre) * n, axis=-1))[..., None]
    half = np.minimum(np.maximum(0.7 * length.min(axis=1) / cells, 1.5), 6.0)
    rows, samples = k * 4 * detect.EDGE_SAMPLES, detect.PROFILE_SAMPLES
    step = (half[:, None] * unit)[:, None, None, :]
    map_x, map_y = (
        ((c[:, :, None, i] + t[None, None, :] * vec[:, :, None, i])[..., None] + step * n[:, :, None, None, i])
        .reshape(rows, samples).astype(np.float32)
        for i in (0, 1)
    )
    prof = cv2.remap(grey, map_x, map_y, cv2.INTER_LINEAR, borderMode=cv2.BORDER_REPLICATE).astype(np.float64)
    dark, bright = (prof[:, 0] + prof[:, 1]) / 2.0, (prof[:, -2] + prof[:, -1]) / 2.0
    level = 0.5 * (dark + bright)
    idx = (prof >= level[:, None]).argmax(axis=1)
    valid = ((bright - dark) > detect.MIN_CONTRAST) & (idx >= 1)
    idx = np.maximum(idx, 1)
    r = np.arange(rows)
    p0, p1 = prof[r, idx - 1], prof[r, idx]
    rise = p1 - p0
    frac = np.where(rise > 0, (level - p0) / np.where(rise > 0, rise, 1.0), 0.5)
    x = ((unit[idx - 1] + frac * (2.0 / (samples - 1))) * np.repeat(half, 4 * detect.EDGE_SAMPLES))
    w = valid.reshape(k, 4, detect.EDGE_SAMPLES).astype(np.float64)
    a, b, w, rms = _robust_reference(t, x.reshape(k, 4, detect.EDGE_SAMPLES), w)[0]
    point, direction = c + a[..., None] * n, vec + b[..., None] * n
    pa, da = point[:, _PREVIOUS], direction[:, _PREVIOUS]
    cross = da[..., 0] * direction[..., 1] - da[..., 1] * direction[..., 0]
    diff = point - pa
    s = (diff[..., 0] * direction[..., 1] - diff[..., 1] * direction[..., 0]) / np.where(cross == 0, np.nan, cross)
    out = pa + s[..., None] * da
    ok = ((w.sum(axis=-1) >= detect.EDGE_SAMPLES // 3) & (rms <= detect.MAX_EDGE_RMS_PX)).all(axis=-1)
    ok &= np.isfinite(out).all(axis=(-1, -2))
    return np.where(ok[:, None, None], out, c), ok


def _refine_reference(grey: np.ndarray, corners: np.ndarray, cells: int) -> tuple[np.ndarray, np.ndarray]:
    """refine_corners as it was, on arrays throughout."""
    c = np.asarray(corners, dtype=float)
    with np.errstate(all="ignore"):  # a side of no length: nan normals, as the fast form refuses it
        out, ok = _refine_once_reference(grey, c, cells)
        again = ok & (_norm_reference(out - c).max(axis=1) > detect.SECOND_PASS_PX)
        if again.any():
            out[again], ok[again] = _refine_once_reference(grey, out[again], cells)
        cell = _norm_reference(c[:, _NEXT] - c).min(axis=1) / cells
        ok &= (_norm_reference(out - c).max(axis=1) <= detect.MAX_CORNER_MOVE_CELLS * cell) & np.isfinite(out).all(
            axis=(1, 2))
    return np.where(ok[:, None, None], out, c), ok


def test_the_edge_refinement_in_floats_gives_the_array_forms_corners() -> None:
    """refine_corners (sides' directions, normals and line intersections in floats, the robust fit's early
    answer) against the array form, on the detector's corners of rendered frames moved by up to 3 px (both
    passes, refused markers), and on degenerate corners."""
    cv2 = pytest.importorskip("cv2", reason="the detector needs OpenCV: pip install 'vfopt[vision]'")
    from vfopt.model import KinematicModel, Mode
    from vfopt.model.state import FingerState
    from vfopt.vision import RenderOptions, render
    from vfopt.vision.render import Occluder, OccluderKind

    camera, layout, model = Camera(), MarkerLayout(), KinematicModel()
    detector = MarkerDetector(camera, layout, opencv_threads=None)
    rng = np.random.default_rng(12)
    passes = refused = compared = 0
    for trial in range(40):
        state = FingerState(float(rng.uniform(0.07, 0.12)), float(rng.uniform(0.07, 0.12)), int(rng.integers(4)))
        mode = (Mode.SLIDE_RIGHT, Mode.SLIDE_LEFT)[trial % 2]
        if not model.is_feasible(state, mode):
            continue
        c = model.configuration(state, mode)
        occluders = (Occluder.random(OccluderKind.BLOB, 0.05, rng),) if trial % 4 == 3 else ()
        image = render(camera, layout, model.hand, model.obj, c.theta_left_rad, c.theta_right_rad, c.object,
                       RenderOptions(noise_std=2.0, blur_px=float(rng.uniform(0.5, 2.5)), occluders=occluders), rng)
        found = detector.find(image)
        if not found or len(found) < 2:
            continue
        corners = np.stack([found[k] for k in (layout.reference_id, layout.object_id)])
        for spread in (0.0, 0.4, 1.2, 3.0):
            start = corners + rng.normal(0.0, spread, corners.shape)
            got, ok = detect.refine_corners(image, start, layout.cells)
            want, want_ok = _refine_reference(image, start, layout.cells)
            assert _same(got, want) and _same(ok, want_ok), (trial, spread)
            passes += int((np.linalg.norm(want - start, axis=-1).max(axis=1) > detect.SECOND_PASS_PX).sum())
            refused += int((~want_ok).sum())
            compared += 1
    assert compared > 60 and passes > 10 and refused > 10, (compared, passes, refused)
    grey = np.full((camera.height_px, camera.width_px), 128, dtype=np.uint8)
    cv2.rectangle(grey, (300, 200), (360, 260), 0, -1)
    square = np.array([[300.0, 200.0], [360.0, 200.0], [360.0, 260.0], [300.0, 260.0]])
    for bad in (square[[0, 0, 2, 3]], square * np.array([np.nan, 1.0]), square + np.array([np.inf, 0.0])):
        start = np.stack([square, bad])  # a side of no length, a corner not a number or infinite: refused alone
        got, ok = detect.refine_corners(grey, start, layout.cells)
        want, want_ok = _refine_reference(grey, start, layout.cells)
        assert _same(got, want) and _same(ok, want_ok)
        assert not ok[1]
