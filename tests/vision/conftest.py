"""Shared fixtures of the vision tests: the default camera, layout, detector and a pose sweep."""

from __future__ import annotations

import numpy as np
import pytest

from vfopt.model import KinematicModel, Mode, kinematics
from vfopt.model.kinematics import feasible
from vfopt.model.state import Configuration, FingerState, ObjectPose
from vfopt.vision import Camera, MarkerDetector, MarkerLayout


@pytest.fixture(scope="session")
def camera() -> Camera:
    return Camera()


@pytest.fixture(scope="session")
def layout() -> MarkerLayout:
    return MarkerLayout()


@pytest.fixture(scope="session")
def model() -> KinematicModel:
    return KinematicModel()


@pytest.fixture(scope="session")
def detector(camera: Camera, layout: MarkerLayout) -> MarkerDetector:
    return MarkerDetector(camera, layout)


@pytest.fixture(scope="session")
def workspace(model: KinematicModel) -> list[Configuration]:
    """Every feasible sliding configuration on the 2 mm grid (about 7000)."""
    return feasible_configurations(model, 0.002)


def feasible_configurations(model: KinematicModel, step_m: float) -> list[Configuration]:
    """Every feasible sliding configuration of both modes and all 4 labels on a grid of d."""
    hand = model.hand
    d = np.arange(hand.travel_min_m, hand.travel_max_m + 1e-9, step_m)
    dl, dr = np.meshgrid(d, d, indexing="ij")
    out = []
    for mode in (Mode.SLIDE_RIGHT, Mode.SLIDE_LEFT):
        for k in range(4):
            sol = kinematics.chain(hand, model.obj, mode, dl, dr, k)
            for i, j in zip(*np.nonzero(feasible(hand, sol, dl, dr))):
                out.append(
                    Configuration(
                        FingerState(float(dl[i, j]), float(dr[i, j]), k),
                        mode,
                        float(sol.theta_left[i, j]),
                        float(sol.theta_right[i, j]),
                        ObjectPose(float(sol.x[i, j]), float(sol.y[i, j]), float(sol.yaw[i, j])),
                    )
                )
    return out


@pytest.fixture(scope="session")
def sweep(model: KinematicModel, workspace: list[Configuration]) -> list[Configuration]:
    """36 configurations across the workspace: 4 per (mode, label), seeded, plus 4 mid-roll.

    From each (mode, label) group the 4 picks are spread over it: sorted by the object's
    position, one is drawn from each quarter. The mid-roll ones have yaws that are not
    a finger angle plus a multiple of 90 deg.
    """
    rng = np.random.default_rng(5)
    everything = workspace
    picks: list[Configuration] = []
    for mode in (Mode.SLIDE_RIGHT, Mode.SLIDE_LEFT):
        for k in range(4):
            group = sorted(
                (c for c in everything if c.mode is mode and c.state.quarter_turns == k),
                key=lambda c: (round(c.object.y_m, 3), c.object.x_m),
            )
            for quarter in np.array_split(np.arange(len(group)), 4):
                picks.append(group[int(rng.choice(quarter))])
    # A CCW roll starts from slide-on-right, a CW one from slide-on-left.
    rollable = [(c.state, c.mode is Mode.SLIDE_RIGHT) for c in everything]
    rng.shuffle(rollable)
    rolls = 0
    for state, ccw in rollable:
        if rolls == 4:
            break
        if model.roll_feasible(state, ccw):
            path = model.roll_path(state, ccw)
            picks.append(path[len(path) // 2])
            rolls += 1
    assert len(picks) == 36
    return picks
