"""The staging grids (vfopt/control/orientation.py, ``staging_states``) against the form they had before session 11's
speed-ups, to the last bit: every state's roll at every sample, its pads by ``pad_gaps``, the seat's chain on the
whole grid. The roll's chain (point_on_right_pad, then the rotation of theta_L) and the pad check (``pad_gaps``'
arrays ending in an axis of four) are rebuilt here as they were."""

from __future__ import annotations

import numpy as np
import pytest

from vfopt.control.ibvs import IbvsParams
from vfopt.control.motion import roll_seat
from vfopt.control.orientation import CLEARANCE_FALLBACKS, RollStaging, cleared_states, staging_states
from vfopt.control.slides import slides_reach
from vfopt.model import kinematics, roll
from vfopt.model.contact import pad_gaps, worst_pad_gap
from vfopt.model.geometry import REFERENCE_HAND, HandGeometry, Rectangle
from vfopt.model.kinematic_model import KinematicModel
from vfopt.model.kinematics import HALF_PI, ChainArrays, point_on_right_pad, rotation

HAND = REFERENCE_HAND
# the widths the size estimate adapted to in Table II task 3 runs (2.44 to 2.58 cm; 2.56 cm and up need the
# fallbacks' finer grid), a rectangle, and the mirror (cw) of each
OBJECTS = [Rectangle(w, w) for w in (0.0244, 0.025, 0.0252, 0.0256, 0.0258)] + [Rectangle(0.020, 0.030)]


def _old_ccw_chain(hand: HandGeometry, obj: Rectangle, d_left: np.ndarray, d_right: np.ndarray, k: int,
                   phi: np.ndarray) -> ChainArrays:
    along, across = obj.extents(k)
    f_w = hand.finger_width_m
    c, s = rotation(phi)
    qa = d_left - along * c + across * s
    qb = -f_w - along * s - across * c
    theta_left, theta_right, cos_arg = point_on_right_pad(qa, qb, d_right - along, hand)
    ca = d_left - 0.5 * (along * c - across * s)
    cb = -f_w - 0.5 * (along * s + across * c)
    cl, sl = rotation(theta_left)
    x = cl * ca - sl * cb
    y = sl * ca + cl * cb
    yaw = theta_left - HALF_PI + k * HALF_PI + phi
    return ChainArrays(theta_left, theta_right, x, y, yaw, cos_arg, np.zeros_like(cos_arg, dtype=bool))


def _old_roll_feasible(hand: HandGeometry, obj: Rectangle, ccw: bool, dl: np.ndarray, dr: np.ndarray,
                       k: int) -> np.ndarray:
    """Every state's roll checked at every sample (no first look), the pads by ``pad_gaps``."""
    shift_l, shift_r, _ = roll.roll_shift(obj, ccw, k)
    ok = kinematics.within_travel(hand, dl, dr) & kinematics.within_travel(hand, dl + shift_l, dr + shift_r)
    phi = np.linspace(0.0, HALF_PI, roll.ROLL_SAMPLES)
    if ccw:
        sol = _old_ccw_chain(hand, obj, dl[..., None], dr[..., None], k, phi)
    else:
        sol = _old_ccw_chain(hand.mirrored(), obj, dr[..., None], dl[..., None], -k, phi).mirrored(hand.palm_width_m)
    fits = (sol.closes & kinematics.within_limits(hand, sol.theta_left, sol.theta_right)).all(axis=-1)
    gaps = pad_gaps(hand, obj, sol.theta_left[..., 1:], sol.theta_right[..., 1:], sol.x[..., 1:], sol.y[..., 1:],
                    sol.yaw[..., 1:])
    worst = np.minimum(gaps.left.min(axis=-1), gaps.right.min(axis=-1))
    return np.asarray(ok & fits & (worst >= -roll.PENETRATION_TOL_M).all(axis=-1))


def _old_staging_states(model: KinematicModel, ccw: bool, k: int, clearance_m: float, step_m: float) -> np.ndarray:
    hand = model.hand
    d = np.arange(hand.travel_min_m, hand.travel_max_m + 1e-9, step_m)
    grid_l, grid_r = np.meshgrid(d, d, indexing="ij")
    ok = _old_roll_feasible(hand, model.obj, ccw, grid_l, grid_r, k)
    sol = kinematics.chain(hand, model.obj, roll_seat(ccw), grid_l, grid_r, k)
    ok &= kinematics.feasible(hand, sol, grid_l, grid_r)
    return cleared_states(ok, d, clearance_m, step_m)  # (the erosion is unchanged: the one both forms share)


@pytest.mark.parametrize("obj", OBJECTS, ids=lambda o: f"{o.width_m * 100:.2f}x{o.height_m * 100:.2f}cm")
@pytest.mark.parametrize("ccw", [True, False])
def test_staging_states_are_the_old_forms_to_the_last_bit(obj: Rectangle, ccw: bool) -> None:
    model = KinematicModel(HAND, obj)
    found = 0
    for k in range(4):
        for clearance, step in ((0.003, 0.002), (0.003, 0.001), (0.0005, 0.002)):
            new = staging_states(model, ccw, k, clearance, step)
            old = _old_staging_states(model, ccw, k, clearance, step)
            assert new.shape == old.shape and new.tobytes() == old.tobytes(), (k, clearance, step)
            found += len(new)
    assert found > 0  # (the comparison saw states)


@pytest.mark.parametrize("width", [0.025, 0.0258, 0.0262, 0.0266, 0.03])
def test_roll_staging_grids_and_clearances_are_the_old_forms(width: float) -> None:
    """RollStaging.grid's fallbacks: a 2.58 cm cube's 2 mm grid is empty, a 2.62 cm one's gets half the clearance,
    a 2.66 cm one's a quarter, a 3 cm one's every grid is empty."""
    model, params = KinematicModel(HAND, Rectangle(width, width)), IbvsParams()
    staging = RollStaging(model, params)
    for ccw in (True, False):
        for parity in (0, 1):
            for fraction, step in CLEARANCE_FALLBACKS:
                old = _old_staging_states(model, ccw, parity, 2.0 * fraction * params.roll_clearance_m, step)
                old = old[np.all(slides_reach(HAND, old), axis=1)] if len(old) else old
                if len(old):
                    break
            assert staging.grid(ccw, parity).tobytes() == old.tobytes()
            assert staging.clearance(ccw, parity) == fraction * params.roll_clearance_m


def test_worst_pad_gap_is_pad_gaps_minimum_to_the_last_bit() -> None:
    rng = np.random.default_rng(11)
    shape = (57, 30)
    tl, tr = rng.uniform(0.3, 2.8, shape), rng.uniform(0.3, 2.8, shape)
    x, y, yaw = rng.uniform(0.0, 0.1, shape), rng.uniform(0.0, 0.15, shape), rng.uniform(-4, 4, shape)
    tl[3, 4] = np.nan  # propagates as in pad_gaps' minimum
    for obj in OBJECTS:
        gaps = pad_gaps(HAND, obj, tl, tr, x, y, yaw)
        old = np.minimum(gaps.left.min(axis=-1), gaps.right.min(axis=-1))
        new = worst_pad_gap(HAND, obj, tl, tr, x, y, yaw)
        assert new.shape == old.shape == shape and new.tobytes() == old.tobytes()
        # strided inputs, as the roll's check passes them (its samples after the first)
        sub = worst_pad_gap(HAND, obj, tl[:, 1:], tr[:, 1:], x[:, 1:], y[:, 1:], yaw[:, 1:])
        assert sub.tobytes() == np.ascontiguousarray(old[:, 1:]).tobytes()
