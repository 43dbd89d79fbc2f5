"""The chain driven by one finger (vfopt/sim/chain.py) against the model's closed forms."""

from __future__ import annotations

import math

import numpy as np
import pytest

from vfopt.backends import Finger
from vfopt.model import SLIDING_MODES, FingerState, KinematicModel, Mode, Rectangle
from vfopt.model.contact import pad_gaps
from vfopt.sim.chain import drive_slide, roll_pose, roll_table

MODELS = {"square": KinematicModel(), "rect": KinematicModel(obj=Rectangle(0.02, 0.03))}


def feasible_states(model: KinematicModel, n: int, seed: int) -> list[tuple[FingerState, Mode]]:
    rng = np.random.default_rng(seed)
    out = []
    while len(out) < n:
        s = FingerState(rng.uniform(0.065, 0.13), rng.uniform(0.065, 0.13), int(rng.integers(4)))
        for mode in SLIDING_MODES:
            if model.is_feasible(s, mode):
                out.append((s, mode))
    return out


@pytest.mark.parametrize("name", MODELS)
def test_driving_either_finger_reproduces_the_models_chain(name: str) -> None:
    model = MODELS[name]
    worst = 0.0
    for state, mode in feasible_states(model, 300, seed=1):
        config = model.configuration(state, mode)
        for driver in Finger:
            theta = config.theta_left_rad if driver is Finger.LEFT else config.theta_right_rad
            solved = drive_slide(model.hand, model.obj, mode, state, driver, theta)
            assert solved is not None
            worst = max(worst, abs(solved.theta_left_rad - config.theta_left_rad),
                        abs(solved.theta_right_rad - config.theta_right_rad),
                        abs(solved.state.d_left_m - state.d_left_m), abs(solved.state.d_right_m - state.d_right_m),
                        abs(solved.pose.x_m - config.object.x_m), abs(solved.pose.y_m - config.object.y_m))
    assert worst < 1e-12


@pytest.mark.parametrize("name", MODELS)
def test_a_driven_step_stays_on_the_chain_without_penetration(name: str) -> None:
    model = MODELS[name]
    for state, mode in feasible_states(model, 100, seed=2):
        config = model.configuration(state, mode)
        for driver in Finger:
            theta = (config.theta_left_rad if driver is Finger.LEFT else config.theta_right_rad) + 0.01
            solved = drive_slide(model.hand, model.obj, mode, state, driver, theta)
            if solved is None:
                continue
            sticking = "left" if mode is Mode.SLIDE_RIGHT else "right"
            gaps = pad_gaps(model.hand, model.obj, solved.theta_left_rad, solved.theta_right_rad,
                            solved.pose.x_m, solved.pose.y_m, solved.pose.yaw_rad)
            assert float(gaps.residual(sticking)) < 1e-9
            fixed = (solved.state.d_left_m, state.d_left_m) if mode is Mode.SLIDE_RIGHT else (
                solved.state.d_right_m, state.d_right_m)
            assert fixed[0] == pytest.approx(fixed[1], abs=1e-15)  # the sticking contact does not move


def test_which_finger_drives_which_slide_reference_section_3() -> None:
    """Slide up the right finger = open left; down = open right; up the left = open right; down = open left."""
    model = MODELS["square"]
    seen: dict[tuple[Mode, Finger], set[bool]] = {}
    for state, mode in feasible_states(model, 300, seed=3):
        config = model.configuration(state, mode)
        for driver in Finger:
            opening = 1e-4 if driver is Finger.LEFT else -1e-4
            theta = (config.theta_left_rad if driver is Finger.LEFT else config.theta_right_rad) + opening
            solved = drive_slide(model.hand, model.obj, mode, state, driver, theta)
            assert solved is not None
            sliding = solved.state.d_right_m - state.d_right_m if mode is Mode.SLIDE_RIGHT else (
                solved.state.d_left_m - state.d_left_m)
            seen.setdefault((mode, driver), set()).add(sliding > 0)
    assert seen == {
        (Mode.SLIDE_RIGHT, Finger.LEFT): {True},
        (Mode.SLIDE_RIGHT, Finger.RIGHT): {False},
        (Mode.SLIDE_LEFT, Finger.RIGHT): {True},
        (Mode.SLIDE_LEFT, Finger.LEFT): {False},
    }


@pytest.mark.parametrize("ccw", [True, False])
def test_roll_table_inverts_the_driver_angle(ccw: bool) -> None:
    model = MODELS["square"]
    start = FingerState(0.083, 0.119, 0) if ccw else FingerState(0.119, 0.083, 0)
    assert model.roll_feasible(start, ccw)
    table = roll_table(model.hand, model.obj, start, ccw)
    assert table.complete and table.driver is (Finger.RIGHT if ccw else Finger.LEFT)
    for phi in np.linspace(0.05, math.pi / 2 - 0.05, 7):
        config = roll_pose(model.hand, model.obj, table, float(phi))
        theta = config.theta_right_rad if ccw else config.theta_left_rad
        assert table.phi_for(theta) == pytest.approx(phi, abs=1e-4)
    end = roll_pose(model.hand, model.obj, table, math.pi / 2)
    seat = Mode.SLIDE_RIGHT if ccw else Mode.SLIDE_LEFT
    relabelled = model.configuration(model.roll_end(start, ccw), seat)
    assert end.theta_left_rad == pytest.approx(relabelled.theta_left_rad, abs=1e-9)
    assert end.pose.x_m == pytest.approx(relabelled.object.x_m, abs=1e-9)
