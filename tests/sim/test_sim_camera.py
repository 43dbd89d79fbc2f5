"""The simulated camera: rendered frames, latency, seeded dropped frames (vfopt/sim/camera.py)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from vfopt.backends import SAFE
from vfopt.problem import load_problem
from vfopt.sim import CameraSettings, Faults, SimHand
from vfopt.sim.camera import SimCamera, Snapshot
from vfopt.vision import available

pytestmark = pytest.mark.skipif(available() is not None, reason=str(available()))
FIG5 = load_problem("problems/fig5.toml")


def camera(**settings: object) -> SimCamera:
    cam = SimCamera(FIG5.true_model, CameraSettings(**settings))  # type: ignore[arg-type]
    cam.reset(7)
    config = FIG5.true_model.configuration(FIG5.start, FIG5.model.feasible_modes(FIG5.start)[0])
    for i in range(61):
        cam.record(Snapshot(i / 30.0, config.theta_left_rad, config.theta_right_rad, config.object))
    return cam


def test_a_frame_is_the_newest_one_exposed_a_latency_ago() -> None:
    cam = camera(latency_s=0.1, drop_rate=0.0)
    image, t = cam.frame(1.0)
    assert t == pytest.approx(math.floor((1.0 - 0.1) * 30 + 1e-9) / 30)
    assert image is not None and image.shape == (480, 640) and image.dtype == np.uint8
    assert cam.frame(0.05) == (None, None)  # nothing exposed long enough ago yet


def test_the_same_frame_is_the_same_image_and_rendered_once() -> None:
    cam = camera(drop_rate=0.0, noise_std=3.0)
    first, t1 = cam.frame(1.0)
    again, t2 = cam.frame(1.01)
    assert t1 == t2 and first is again and cam.rendered == 1


def test_dropped_frames_depend_on_the_seed_and_frame_number_only() -> None:
    cam = camera(drop_rate=0.3, drop_burst=2)
    pattern = [cam.dropped(n) for n in range(200)]
    assert 0.3 < np.mean(pattern) < 0.7  # a burst of 2 after each drop
    other = camera(drop_rate=0.3, drop_burst=2)
    assert [other.dropped(n) for n in reversed(range(200))][::-1] == pattern
    cam.reset(8)
    assert [cam.dropped(n) for n in range(200)] != pattern


def test_the_hand_reports_frames_only_when_asked() -> None:
    with SimHand(FIG5, Faults.none(), CameraSettings(drop_rate=0.0)) as hand:
        hand.reset(0)
        assert hand.step(SAFE, 0.2).frame is None
        obs = hand.step(SAFE.__class__(capture=True), 1 / 30)
        assert obs.frame is not None and obs.frame_t_s is not None and obs.frame_t_s <= obs.t_s
