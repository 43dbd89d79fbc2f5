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
