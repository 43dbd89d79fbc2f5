"""Finger angle <-> motor ticks: round trips, the least-squares fit and its residual, bad poses."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import assume, given, settings
from hypothesis import strategies as st

from vfopt.backends import Finger
from vfopt.errors import ConfigError
from vfopt.hardware.calibration import DEFAULT_CALIBRATION, FingerCalibration, HandCalibration

FAST = settings(max_examples=200, deadline=None)

# Tendon-driven fingers: a few to a few thousand ticks per rad, either sign, offsets anywhere a
# current-based position motor can be (+-1,048,575 ticks in operating mode 5).
slopes = st.one_of(st.floats(5.0, 5000.0), st.floats(-5000.0, -5.0))
offsets = st.floats(-100_000.0, 100_000.0)
angles = st.floats(math.radians(-30.0), math.radians(210.0))


@FAST
@given(offsets, slopes, angles)
def test_an_angle_survives_ticks_and_back_to_within_half_a_tick(offset: float, slope: float, theta: float) -> None:
    cal = FingerCalibration(offset, slope)
    n = cal.ticks(theta)
    assert isinstance(n, int)
    assert abs(n - cal.ticks_exact(theta)) <= 0.5
    assert abs(cal.theta_rad(n) - theta) <= 0.5 / abs(slope) + 1e-12


@FAST
@given(offsets, slopes, st.integers(-200_000, 200_000))
def test_a_tick_count_survives_angle_and_back_exactly(offset: float, slope: float, n: int) -> None:
    cal = FingerCalibration(offset, slope)
    assert cal.ticks(cal.theta_rad(n)) == n


@FAST
@given(offsets, slopes)
def test_degrees_and_radians_describe_the_same_map(offset: float, slope: float) -> None:
    cal = FingerCalibration(offset, slope)
    again = FingerCalibration.from_degrees(cal.offset_ticks, cal.ticks_per_deg)
    assert again.offset_ticks == cal.offset_ticks
    assert again.ticks_per_rad == pytest.approx(cal.ticks_per_rad, rel=1e-14)
    assert cal.ticks_exact(math.radians(1.0)) - cal.ticks_exact(0.0) == pytest.approx(cal.ticks_per_deg, rel=1e-9)


@FAST
@given(offsets, slopes, st.lists(angles, min_size=2, max_size=6, unique=True))
def test_noise_free_poses_give_back_the_map_exactly(offset: float, slope: float, thetas: list[float]) -> None:
    assume(np.ptp(thetas) >= math.radians(2.0))  # poses a few degrees apart at least, as a calibration takes them
    truth = FingerCalibration(offset, slope)
    ticks = [truth.ticks_exact(t) for t in thetas]
    assume(np.ptp(ticks) >= 1.0)  # and the motor moved (fit refuses less, see below)
    fitted, rms = FingerCalibration.fit(thetas, ticks)
    assert fitted.ticks_per_rad == pytest.approx(slope, rel=1e-7)
    assert fitted.offset_ticks == pytest.approx(offset, abs=1e-6 * max(1.0, abs(offset), abs(slope)))
    assert rms == pytest.approx(0.0, abs=1e-9)


def test_the_fit_minimises_the_angle_residuals_and_reports_their_rms() -> None:
    rng = np.random.default_rng(7)
    truth = DEFAULT_CALIBRATION.left
    thetas = np.radians([45.0, 70.0, 95.0, 120.0, 140.0])
    ticks = np.array([truth.ticks(t) for t in thetas], dtype=float)
    measured = thetas + np.radians(rng.normal(0.0, 0.5, thetas.size))  # a protractor read to 0.5 deg
    fitted, rms = FingerCalibration.fit(measured, ticks)
    residual = measured - np.array([fitted.theta_rad(n) for n in ticks])
    assert rms == pytest.approx(float(np.sqrt(np.mean(residual**2))), rel=1e-12)
    assert 0.0 < rms < math.radians(1.0)
    # least squares: nudging either parameter makes the residual worse
    for d_offset, d_slope in ((1.0, 0.0), (-1.0, 0.0), (0.0, 0.5), (0.0, -0.5)):
        other = FingerCalibration(fitted.offset_ticks + d_offset, fitted.ticks_per_rad + d_slope)
        worse = measured - np.array([other.theta_rad(n) for n in ticks])
        assert float(np.sqrt(np.mean(worse**2))) > rms
    assert fitted.ticks_per_rad == pytest.approx(truth.ticks_per_rad, rel=0.05)


def test_two_poses_fix_the_line_exactly() -> None:
    cal, rms = FingerCalibration.fit([math.radians(60.0), math.radians(120.0)], [1000.0, 1546.0])
    assert cal.ticks_per_deg == pytest.approx(546.0 / 60.0)
    assert cal.ticks(math.radians(60.0)) == 1000
    assert cal.theta_rad(1546.0) == pytest.approx(math.radians(120.0))
    assert rms == pytest.approx(0.0, abs=1e-15)


def test_a_right_finger_that_opens_as_its_angle_shrinks_gets_a_negative_slope() -> None:
    # the right motor's ticks grow as the finger opens (theta_R shrinks): the slope is negative
    cal, _ = FingerCalibration.fit(np.radians([130.0, 90.0, 50.0]), [1700.0, 2064.0, 2428.0])
    assert cal.ticks_per_deg == pytest.approx(-9.1)


@pytest.mark.parametrize(
    ("thetas", "ticks", "message"),
    [
        ([1.0], [100.0], "at least 2 measured poses, found 1"),
        ([1.0, 2.0], [100.0], "as many angles as positions, found 2 and 1"),
        ([1.0, math.nan], [100.0, 200.0], "finite angles and positions"),
        ([1.0, 2.0], [100.0, 100.4], "different motor positions.*did the motor move"),
        ([1.0, 1.0], [100.0, 200.0], "different finger angles, found all at 57.2958 deg"),
    ],
)
def test_poses_that_do_not_fix_a_line_are_refused(thetas: list[float], ticks: list[float], message: str) -> None:
    with pytest.raises(ConfigError, match=message):
        FingerCalibration.fit(thetas, ticks)


def test_a_calibration_checks_its_values() -> None:
    with pytest.raises(ConfigError, match=r"ticks_per_rad: expected a finite, non-zero slope, found 0\.0"):
        FingerCalibration(0.0, 0.0)
    with pytest.raises(ConfigError, match="offset_ticks: expected a finite number of ticks, found inf"):
        FingerCalibration(math.inf, 1.0)
    with pytest.raises(ConfigError, match="offset_ticks"):
        FingerCalibration(True, 1.0)  # type: ignore[arg-type]


def test_the_hand_names_its_fingers_and_the_nominal_one_is_upright_at_mid_turn() -> None:
    hand = DEFAULT_CALIBRATION
    assert hand.finger(Finger.LEFT) is hand.left and hand.finger(Finger.RIGHT) is hand.right
    for which in Finger:
        assert hand.finger(which).ticks(math.radians(90.0)) == 2048
    assert hand.left.ticks_per_rad > 0 > hand.right.ticks_per_rad
    new = FingerCalibration(10.0, 20.0)
    changed = hand.with_finger(Finger.RIGHT, new)
    assert changed == HandCalibration(hand.left, new)
    assert hand.with_finger(Finger.LEFT, new) == HandCalibration(new, hand.right)
