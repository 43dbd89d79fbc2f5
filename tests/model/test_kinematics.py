"""Closed-form sliding-mode kinematics: test vectors, contact residuals, corners, inverses, Jacobians.

Units: the REFERENCE.md tables are in cm and rad; the code is in m. The independent
checks here use :mod:`vfopt.model.contact` (vertex-to-pad gaps, no closure equations) and
REFERENCE.md's own law-of-cosines formula, written out below without the model's helpers.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from vfopt.errors import InfeasibleStateError
from vfopt.model import kinematics
from vfopt.model.contact import pad_gaps
from vfopt.model.geometry import REFERENCE_HAND, REFERENCE_OBJECT, AngleRange, HandGeometry, Rectangle
from vfopt.model.kinematic_model import KinematicModel
from vfopt.model.state import FingerState, Mode

CM = 0.01
HAND = REFERENCE_HAND
SQUARE = REFERENCE_OBJECT
RECT = Rectangle(0.020, 0.030)
OBJECTS = {"square": SQUARE, "rect": RECT}
STICKING = {Mode.SLIDE_RIGHT: "left", Mode.SLIDE_LEFT: "right"}
MODES = (Mode.SLIDE_RIGHT, Mode.SLIDE_LEFT)
# A hand whose joints can reach far outside the reference ranges: the chain's own
# corner choice, not the joint limits, must then keep the object out of the pads.
WIDE_HAND = HandGeometry(
    left_range=AngleRange.from_degrees(1.0, 179.0), right_range=AngleRange.from_degrees(1.0, 179.0)
)

FAST = settings(max_examples=150, deadline=None, suppress_health_check=[HealthCheck.filter_too_much])


def workspace_grid(n: int = 131, hand: HandGeometry = HAND) -> tuple[np.ndarray, np.ndarray]:
    d = np.linspace(hand.travel_min_m, hand.travel_max_m, n)
    return np.meshgrid(d, d, indexing="ij")


def residual(hand, obj, sol, mode):
    gaps = pad_gaps(hand, obj, sol.theta_left, sol.theta_right, sol.x, sol.y, sol.yaw)
    return gaps.residual(STICKING[mode])


def penetration(hand, obj, theta_left, theta_right, x, y, yaw):
    gaps = pad_gaps(hand, obj, theta_left, theta_right, x, y, yaw)
    return np.maximum(0.0, -np.minimum(gaps.left.min(axis=-1), gaps.right.min(axis=-1)))


def reference_top_corner(hand, across, d_left, d_right):
    """REFERENCE.md section 3, R-mode, verbatim: rho, beta, arccos; theta_R from C - P."""
    w_p, f_w = hand.palm_width_m, hand.finger_width_m
    rho = np.hypot(d_left, f_w + across)
    beta = np.arctan2(f_w + across, d_left)
    cos_arg = (rho**2 + w_p**2 - d_right**2 - f_w**2) / (2.0 * rho * w_p)
    theta_left = beta + np.arccos(np.clip(cos_arg, -1.0, 1.0))
    u = np.stack([np.cos(theta_left), np.sin(theta_left)])
    n = np.stack([np.sin(theta_left), -np.cos(theta_left)])
    corner = d_left * u + (f_w + across) * n
    cx, cy = corner[0] - w_p, corner[1]
    theta_right = np.arctan2(cy, cx) - np.arctan2(f_w, np.sqrt(cx**2 + cy**2 - f_w**2))
    return theta_left, theta_right, cos_arg


def in_range(r: AngleRange, theta, tol=1e-9):
    return (theta >= r.min_rad - tol) & (theta <= r.max_rad + tol)


# -- 1. REFERENCE.md test vectors ------------------------------------------------------

VECTORS = [
    # (d_L, d_R) cm, R-mode (theta_L, theta_R), R centre cm, L-mode (theta_L, theta_R), L centre cm
    ((7, 7), (1.5529, 1.6246), (2.3528, 5.7087), (1.5170, 1.5887), (2.6472, 5.7087)),
    ((9, 11), (1.9805, 1.9884), (-1.0236, 8.0048), (1.9756, 1.9843), (-0.9781, 8.0242)),
    ((12, 12), (1.5604, 1.6021), (2.3620, 10.7259), (1.5395, 1.5812), (2.6380, 10.7259)),
    ((10, 8), (1.1571, 1.1668), (5.5779, 7.1072), (1.1526, 1.1612), (5.6239, 7.0877)),
]
VECTOR_CASES = [
    pytest.param(d, Mode.SLIDE_RIGHT, rt, rc, id=f"R-{d[0]}-{d[1]}") for d, rt, rc, _, _ in VECTORS
] + [pytest.param(d, Mode.SLIDE_LEFT, lt, lc, id=f"L-{d[0]}-{d[1]}") for d, _, _, lt, lc in VECTORS]


@pytest.mark.parametrize(("d_cm", "mode", "thetas", "centre_cm"), VECTOR_CASES)
def test_reference_vectors_chain_functions(d_cm, mode, thetas, centre_cm):
    fn = kinematics.slide_right_chain if mode is Mode.SLIDE_RIGHT else kinematics.slide_left_chain
    sol = fn(HAND, SQUARE, d_cm[0] * CM, d_cm[1] * CM, 0)
    assert abs(float(sol.theta_left) - thetas[0]) <= 1e-4
    assert abs(float(sol.theta_right) - thetas[1]) <= 1e-4
    assert abs(float(sol.x) / CM - centre_cm[0]) <= 1e-4
    assert abs(float(sol.y) / CM - centre_cm[1]) <= 1e-4
    assert not bool(sol.palm_corner)  # all four are top-corner states
    assert bool(kinematics.feasible(HAND, sol, d_cm[0] * CM, d_cm[1] * CM))
    sticking_theta = sol.theta_left if mode is Mode.SLIDE_RIGHT else sol.theta_right
    assert float(sol.yaw) == pytest.approx(float(sticking_theta) - math.pi / 2, abs=1e-12)


@pytest.mark.parametrize(("d_cm", "mode", "thetas", "centre_cm"), VECTOR_CASES)
def test_reference_vectors_kinematic_model(d_cm, mode, thetas, centre_cm):
    model = KinematicModel()
    state = FingerState(d_cm[0] * CM, d_cm[1] * CM, 0)
    conf = model.configuration(state, mode)
    assert conf.state == state and conf.mode is mode
    assert abs(conf.theta_left_rad - thetas[0]) <= 1e-4
    assert abs(conf.theta_right_rad - thetas[1]) <= 1e-4
    assert abs(conf.object.x_m / CM - centre_cm[0]) <= 1e-4
    assert abs(conf.object.y_m / CM - centre_cm[1]) <= 1e-4
    assert mode in model.feasible_modes(state)


def test_reference_formula_matches_top_corner_chain_everywhere():
    """point_on_right_pad agrees with REFERENCE.md's rho/beta formula on both corners."""
    dl, dr = workspace_grid()
    w = SQUARE.width_m
    sol = kinematics.slide_right_chain(HAND, SQUARE, dl, dr, 0)
    ok = kinematics.feasible(HAND, sol, dl, dr)
    top = reference_top_corner(HAND, w, dl, dr)
    bottom = reference_top_corner(HAND, w, dl - w, dr - w)  # palm corner: d -> d - w
    for mask, (tl, tr, _) in ((ok & ~sol.palm_corner, top), (ok & sol.palm_corner, bottom)):
        assert mask.sum() > 1000
        np.testing.assert_allclose(sol.theta_left[mask], tl[mask], atol=1e-12)
        np.testing.assert_allclose(sol.theta_right[mask], tr[mask], atol=1e-12)


# -- 2. closure residual via the independent contact check ---------------------------------


@pytest.mark.parametrize("obj_name", list(OBJECTS))
@pytest.mark.parametrize("mode", MODES, ids=lambda m: m.value)
@pytest.mark.parametrize("k", range(4))
def test_feasible_grid_states_are_in_contact_and_within_limits(obj_name, mode, k):
    obj = OBJECTS[obj_name]
    rng = np.random.default_rng(1000 + 10 * k + MODES.index(mode))
    dl, dr = workspace_grid(61)
    # Jitter off the lattice so the test does not only see round numbers.
    dl = np.clip(dl + rng.uniform(-4e-4, 4e-4, dl.shape), HAND.travel_min_m, HAND.travel_max_m)
    dr = np.clip(dr + rng.uniform(-4e-4, 4e-4, dr.shape), HAND.travel_min_m, HAND.travel_max_m)
    sol = kinematics.chain(HAND, obj, mode, dl, dr, k)
    ok = kinematics.feasible(HAND, sol, dl, dr)
    assert ok.mean() > 0.5  # not vacuous
    res = residual(HAND, obj, sol, mode)
    assert res[ok].max() <= 1e-9
    # Joint limits checked straight against the ranges, not through within_limits.
    assert in_range(HAND.left_range, sol.theta_left[ok]).all()
    assert in_range(HAND.right_range, sol.theta_right[ok]).all()
    # And feasible is exactly "closes and within the ranges" on this grid.
    independent = (
        (np.abs(sol.cos_arg) <= 1.0)
        & in_range(HAND.left_range, sol.theta_left)
        & in_range(HAND.right_range, sol.theta_right)
    )
    np.testing.assert_array_equal(ok, independent)
    # Yaw: the sticking finger's angle - 90 deg + alpha.
    theta = sol.theta_left if mode is Mode.SLIDE_RIGHT else sol.theta_right
    np.testing.assert_allclose(sol.yaw, theta - math.pi / 2 + k * math.pi / 2, atol=1e-12)


@pytest.mark.parametrize("mode", MODES, ids=lambda m: m.value)
@pytest.mark.parametrize(
    "ranges_deg", [((60, 120), (60, 120)), ((70, 150), (30, 110))], ids=["narrow", "skewed"]
)
def test_every_joint_limit_is_enforced(mode, ranges_deg):
    """On the reference hand theta_L's minimum and theta_R's maximum never bind alone; between
    them these two hands make each of the four limits the only violated one somewhere."""
    left_deg, right_deg = ranges_deg
    hand = HandGeometry(
        left_range=AngleRange.from_degrees(*left_deg), right_range=AngleRange.from_degrees(*right_deg)
    )
    model = KinematicModel(hand, SQUARE)
    dl, dr = workspace_grid(131, hand)
    sol = kinematics.chain(hand, SQUARE, mode, dl, dr, 0)
    tl, tr = sol.theta_left, sol.theta_right
    conds = {
        "theta_left below": tl >= hand.left_range.min_rad - 1e-9,
        "theta_left exceeds": tl <= hand.left_range.max_rad + 1e-9,
        "theta_right below": tr >= hand.right_range.min_rad - 1e-9,
        "theta_right exceeds": tr <= hand.right_range.max_rad + 1e-9,
    }
    ok = kinematics.feasible(hand, sol, dl, dr)
    np.testing.assert_array_equal(ok, sol.closes & np.logical_and.reduce(list(conds.values())))
    binding = 0
    for name, cond in conds.items():
        alone = sol.closes & ~cond & np.logical_and.reduce([c for n, c in conds.items() if n != name])
        if not alone.any():
            continue
        binding += 1
        i = tuple(np.argwhere(alone)[0])
        found = model.violations(FingerState(float(dl[i]), float(dr[i])), mode)
        assert len(found) == 1
        finger, word = name.split()
        assert found[0].startswith(f"{finger} = ") and word in found[0]
    assert binding == 2


@FAST
@given(
    d_left=st.floats(0.065, 0.13),
    d_right=st.floats(0.065, 0.13),
    k=st.integers(0, 3),
    mode=st.sampled_from(MODES),
    obj_name=st.sampled_from(sorted(OBJECTS)),
)
def test_configuration_contact_property(d_left, d_right, k, mode, obj_name):
    obj = OBJECTS[obj_name]
    model = KinematicModel(HAND, obj)
    state = FingerState(d_left, d_right, k)
    if not model.is_feasible(state, mode):
        with pytest.raises(InfeasibleStateError):
            model.configuration(state, mode)
        return
    conf = model.configuration(state, mode)
    gaps = pad_gaps(
        HAND, obj, conf.theta_left_rad, conf.theta_right_rad, conf.object.x_m, conf.object.y_m,
        conf.object.yaw_rad,
    )
    assert float(gaps.residual(STICKING[mode])) <= 1e-9
    assert HAND.left_range.min_rad - 1e-9 <= conf.theta_left_rad <= HAND.left_range.max_rad + 1e-9
    assert HAND.right_range.min_rad - 1e-9 <= conf.theta_right_rad <= HAND.right_range.max_rad + 1e-9


@pytest.mark.parametrize("mode", MODES, ids=lambda m: m.value)
@pytest.mark.parametrize("obj_name", list(OBJECTS))
def test_closing_chain_never_penetrates_on_a_wide_hand(mode, obj_name):
    """Regression: a diverging top-corner solution used to be the fallback when the
    palm-corner chain did not close, so `feasible` accepted a penetrating object, e.g.
    (10.95, 6.5) cm in slide-on-right on WIDE_HAND (right pad penetrated by 8.8 mm)."""
    obj = OBJECTS[obj_name]
    for k in range(2):
        dl, dr = workspace_grid(121, WIDE_HAND)
        sol = kinematics.chain(WIDE_HAND, obj, mode, dl, dr, k)
        closes = sol.closes
        assert closes.mean() > 0.8
        assert residual(WIDE_HAND, obj, sol, mode)[closes].max() <= 1e-9


def test_wide_hand_regression_state():
    sol = kinematics.slide_right_chain(WIDE_HAND, SQUARE, 0.1095, 0.065, 0)
    assert not bool(kinematics.feasible(WIDE_HAND, sol, 0.1095, 0.065))
    with pytest.raises(InfeasibleStateError, match="no closed chain in slide_right"):
        KinematicModel(WIDE_HAND, SQUARE).configuration(FingerState(0.1095, 0.065), Mode.SLIDE_RIGHT)
    # The mirror state in slide-on-left, by the same token.
    with pytest.raises(InfeasibleStateError, match="no closed chain in slide_left"):
        KinematicModel(WIDE_HAND, SQUARE).configuration(FingerState(0.065, 0.1095), Mode.SLIDE_LEFT)


# -- 3. the palm-side corner ----------------------------------------------------------------


def test_palm_corner_states_exist_where_d_differs_a_lot():
    dl, dr = workspace_grid()
    sol = kinematics.slide_right_chain(HAND, SQUARE, dl, dr, 0)
    ok = kinematics.feasible(HAND, sol, dl, dr)
    palm = ok & sol.palm_corner
    share = palm.sum() / ok.sum()
    print(f"palm-corner share of feasible slide-right states: {share:.3f}")
    assert 0.25 <= share <= 0.4
    # Palm corner where the fingers diverge: theta_R < theta_L, and only there.
    assert (sol.theta_right[palm] <= sol.theta_left[palm] + 1e-12).all()
    assert (sol.theta_right[ok & ~palm] >= sol.theta_left[ok & ~palm] - 1e-12).all()
    # Large |d_L - d_R| either way: both fingers lean the same way and diverge.
    gap = dl[palm] - dr[palm]
    assert np.abs(gap).min() > 1.5 * CM
    assert gap.max() > 3 * CM and gap.min() < -3 * CM
    assert not sol.palm_corner[ok & (np.abs(dl - dr) < 1.5 * CM)].any()


@pytest.mark.parametrize("mode", MODES, ids=lambda m: m.value)
def test_top_corner_formula_penetrates_in_a_third_of_the_workspace(mode):
    """The original planner's top-corner assumption: measure share and depth of penetration."""
    dl, dr = workspace_grid(261)
    w = SQUARE.width_m
    if mode is Mode.SLIDE_RIGHT:
        tl, tr, cos_arg = reference_top_corner(HAND, w, dl, dr)
        x, y = kinematics.object_centre_on_left_pad(HAND, SQUARE, dl, tl, 0)
        yaw = tl - math.pi / 2
    else:  # mirror image: swap the fingers, theta -> pi - theta, x -> w_p - x
        mtl, mtr, cos_arg = reference_top_corner(HAND, w, dr, dl)
        mx, y = kinematics.object_centre_on_left_pad(HAND, SQUARE, dr, mtl, 0)
        tl, tr, x, yaw = math.pi - mtr, math.pi - mtl, HAND.palm_width_m - mx, -(mtl - math.pi / 2)
    ok = (np.abs(cos_arg) <= 1.0) & in_range(HAND.left_range, tl) & in_range(HAND.right_range, tr)
    pen = penetration(HAND, SQUARE, tl, tr, x, y, yaw)
    penetrating = ok & (pen > 1e-9)
    share = penetrating.sum() / ok.sum()
    worst_mm = pen[ok].max() * 1000
    print(f"{mode.value}: top-corner formula penetrates in {share:.3f} of its within-limit states, "
          f"max {worst_mm:.3f} mm")
    assert 0.25 <= share <= 0.4
    assert 2.5 <= worst_mm <= 4.5
    # Where the model picks the palm corner, the top-corner solution is the one that
    # penetrates; where the model keeps the top corner, the two agree and nothing does.
    sol = kinematics.chain(HAND, SQUARE, mode, dl, dr, 0)
    feas = kinematics.feasible(HAND, sol, dl, dr)
    palm = feas & sol.palm_corner & ok
    clear_palm = palm & (np.abs(sol.theta_left - sol.theta_right) > 1e-3)
    assert (pen[clear_palm] > 1e-6).all()
    top = feas & ~sol.palm_corner
    assert pen[top].max() <= 1e-12
    np.testing.assert_allclose(sol.theta_left[top], tl[top], atol=1e-12)
    np.testing.assert_allclose(sol.theta_right[top], tr[top], atol=1e-12)


def _switch_walks(obj, mode, k, d_fixed):
    """Walk the sliding finger's d across each corner switch in 1e-5 m steps."""
    coarse = np.linspace(HAND.travel_min_m, HAND.travel_max_m, 651)
    fixed = np.full_like(coarse, d_fixed)
    args = (fixed, coarse) if mode is Mode.SLIDE_RIGHT else (coarse, fixed)
    sol = kinematics.chain(HAND, obj, mode, *args, k)
    ok = kinematics.feasible(HAND, sol, *args)
    change = np.nonzero(ok[1:] & ok[:-1] & (sol.palm_corner[1:] != sol.palm_corner[:-1]))[0]
    walks = []
    for i in change:
        walk = coarse[i] + 1e-5 * np.arange(-150, 151)
        fixed = np.full_like(walk, d_fixed)
        args = (fixed, walk) if mode is Mode.SLIDE_RIGHT else (walk, fixed)
        walks.append((kinematics.chain(HAND, obj, mode, *args, k), args))
    return walks


@pytest.mark.parametrize("mode", MODES, ids=lambda m: m.value)
@pytest.mark.parametrize(("obj_name", "k"), [("square", 0), ("square", 1), ("rect", 0), ("rect", 2)])
@pytest.mark.parametrize("d_fixed_cm", [7.0, 9.5, 12.0])
def test_d_is_continuous_across_the_corner_switch(mode, obj_name, k, d_fixed_cm):
    obj = OBJECTS[obj_name]
    walks = _switch_walks(obj, mode, k, d_fixed_cm * CM)
    assert len(walks) >= 1
    for sol, args in walks:
        assert kinematics.feasible(HAND, sol, *args).all()
        assert np.count_nonzero(np.diff(sol.palm_corner.astype(int))) == 1
        for field in (sol.theta_left, sol.theta_right, sol.yaw):
            assert np.abs(np.diff(field)).max() <= 1e-3
        assert np.hypot(np.diff(sol.x), np.diff(sol.y)).max() <= 1e-4
        assert residual(HAND, obj, sol, mode).max() <= 1e-9


def test_corner_switch_would_jump_without_the_flush_length():
    """Contrast: measuring d to the touching corner itself (no + w on the palm side)
    makes the finger angles jump by degrees at the switch; the model's d does not."""
    (sol, (fixed, walk)), *_ = _switch_walks(SQUARE, Mode.SLIDE_RIGHT, 0, 0.07)
    w = SQUARE.width_m
    naive_d = np.where(sol.palm_corner, walk - w, walk)  # the corner's own pad coordinate
    naive = kinematics.slide_right_chain(HAND, SQUARE, fixed, naive_d, 0)
    assert np.abs(np.diff(naive.theta_left)).max() > 0.05
    assert np.abs(np.diff(sol.theta_left)).max() < 1e-3


# -- 4. round trips -------------------------------------------------------------------------


@pytest.mark.parametrize("obj_name", list(OBJECTS))
@pytest.mark.parametrize("mode", MODES, ids=lambda m: m.value)
def test_state_from_position_round_trip(obj_name, mode):
    obj = OBJECTS[obj_name]
    model = KinematicModel(HAND, obj)
    rng = np.random.default_rng(7)
    counts = {True: 0, False: 0}
    for k in range(4):
        for dl, dr in rng.uniform(HAND.travel_min_m, HAND.travel_max_m, (60, 2)):
            state = FingerState(float(dl), float(dr), k)
            if not model.is_feasible(state, mode):
                continue
            conf = model.configuration(state, mode)
            back = model.state_from_position(conf.object.x_m, conf.object.y_m, k, mode)
            assert abs(back.d_left_m - dl) <= 1e-9
            assert abs(back.d_right_m - dr) <= 1e-9
            assert back.quarter_turns == k
            counts[bool(model.chain(state, mode).palm_corner)] += 1
    assert counts[True] >= 20  # both corner cases exercised
    if obj_name == "square":
        assert counts[False] >= 20


@FAST
@given(
    d_left=st.floats(0.065, 0.13),
    d_right=st.floats(0.065, 0.13),
    k=st.integers(0, 3),
    mode=st.sampled_from(MODES),
    obj_name=st.sampled_from(sorted(OBJECTS)),
)
def test_state_from_position_round_trip_property(d_left, d_right, k, mode, obj_name):
    model = KinematicModel(HAND, OBJECTS[obj_name])
    state = FingerState(d_left, d_right, k)
    if not model.is_feasible(state, mode):
        return
    conf = model.configuration(state, mode)
    back = model.state_from_position(conf.object.x_m, conf.object.y_m, k, mode)
    assert back.d_left_m == pytest.approx(d_left, abs=1e-9)
    assert back.d_right_m == pytest.approx(d_right, abs=1e-9)


def test_state_from_position_rejects_a_centre_at_the_pivot():
    with pytest.raises(InfeasibleStateError, match="closer to the left pivot"):
        KinematicModel().state_from_position(0.001, 0.001, 0, Mode.SLIDE_RIGHT)
    with pytest.raises(ValueError, match="expected a sliding mode"):
        KinematicModel().state_from_position(0.02, 0.08, 0, Mode.ROTATE)


# -- 5. mirror symmetry ---------------------------------------------------------------------


@pytest.mark.parametrize("obj_name", list(OBJECTS))
@pytest.mark.parametrize("k", range(4))
def test_slide_left_is_mirror_of_slide_right(obj_name, k):
    obj = OBJECTS[obj_name]
    dl, dr = workspace_grid(81)
    left = kinematics.slide_left_chain(HAND, obj, dl, dr, k)
    right = kinematics.slide_right_chain(HAND, obj, dr, dl, k)
    w_p = HAND.palm_width_m
    np.testing.assert_allclose(left.theta_left, math.pi - right.theta_right, atol=1e-12)
    np.testing.assert_allclose(left.theta_right, math.pi - right.theta_left, atol=1e-12)
    np.testing.assert_allclose(left.x, w_p - right.x, atol=1e-12)
    np.testing.assert_allclose(left.y, right.y, atol=1e-12)
    np.testing.assert_array_equal(left.palm_corner, right.palm_corner)
    np.testing.assert_array_equal(
        kinematics.feasible(HAND, left, dl, dr), kinematics.feasible(HAND, right, dr, dl)
    )
    # The mirror reverses rotations: yaw is measured from the sticking (right) finger.
    np.testing.assert_allclose(left.yaw, left.theta_right - math.pi / 2 + k * math.pi / 2, atol=1e-12)


def test_reference_vectors_are_mirror_consistent():
    """(7, 7) and (12, 12) in REFERENCE.md: L-mode is the mirror of R-mode."""
    for (d, rt, rc, lt, lc) in (VECTORS[0], VECTORS[2]):
        assert d[0] == d[1]
        assert lt[0] == pytest.approx(math.pi - rt[1], abs=1e-4)
        assert lt[1] == pytest.approx(math.pi - rt[0], abs=1e-4)
        assert lc[0] == pytest.approx(HAND.palm_width_m / CM - rc[0], abs=1e-4)


# -- 6. Jacobian ----------------------------------------------------------------------------


def _centre_about_sticking_finger(obj, mode, d_sticking, theta, k):
    along, across = obj.extents(k)
    f_w = HAND.finger_width_m
    if mode is Mode.SLIDE_RIGHT:
        x, y = kinematics.object_centre_on_left_pad(HAND, obj, d_sticking, theta, k)
    else:  # P + R(theta_R) (d_R - h/2, f_w + a/2)
        a, b = d_sticking - along / 2.0, f_w + across / 2.0
        x = HAND.palm_width_m + math.cos(theta) * a - math.sin(theta) * b
        y = math.sin(theta) * a + math.cos(theta) * b
    return np.array([float(x), float(y), theta - math.pi / 2 + k * math.pi / 2])


JAC_STATES = [(7.0, 7.0), (9.0, 11.0), (12.0, 12.0), (10.0, 8.0), (12.0, 8.0), (8.0, 12.5), (11.5, 7.5)]


@pytest.mark.parametrize("obj_name", list(OBJECTS))
@pytest.mark.parametrize("mode", MODES, ids=lambda m: m.value)
@pytest.mark.parametrize("k", [0, 1])
def test_jacobian_matches_finite_differences(obj_name, mode, k):
    obj = OBJECTS[obj_name]
    model = KinematicModel(HAND, obj)
    tested = 0
    for dl_cm, dr_cm in JAC_STATES:
        state = FingerState(dl_cm * CM, dr_cm * CM, k)
        if not model.is_feasible(state, mode):
            continue
        sol = model.chain(state, mode)
        d_stick, theta = (
            (state.d_left_m, float(sol.theta_left)) if mode is Mode.SLIDE_RIGHT
            else (state.d_right_m, float(sol.theta_right))
        )
        # The formula reproduces the chain's own centre.
        np.testing.assert_allclose(
            _centre_about_sticking_finger(obj, mode, d_stick, theta, k),
            [float(sol.x), float(sol.y), float(sol.yaw)], atol=1e-12,
        )
        h = 1e-6
        fd = (
            _centre_about_sticking_finger(obj, mode, d_stick, theta + h, k)
            - _centre_about_sticking_finger(obj, mode, d_stick, theta - h, k)
        ) / (2 * h)
        jac = model.jacobian(state, mode)
        assert jac.shape == (3,)
        np.testing.assert_allclose(jac, fd, rtol=1e-6, atol=1e-6 * np.linalg.norm(fd))
        np.testing.assert_allclose(
            jac, kinematics.object_jacobian(HAND, obj, mode, sol, state.d_left_m, state.d_right_m, k)
        )
        tested += 1
    assert tested >= 4


@pytest.mark.parametrize("mode", MODES, ids=lambda m: m.value)
def test_jacobian_predicts_motion_along_the_chain(mode):
    """Sliding the other finger's d moves the object only through the sticking finger's angle."""
    model = KinematicModel()
    h = 1e-7
    tested = 0
    for dl_cm, dr_cm in JAC_STATES:
        dl, dr = dl_cm * CM, dr_cm * CM
        if not model.is_feasible(FingerState(dl, dr), mode):
            continue
        vary_right = mode is Mode.SLIDE_RIGHT
        plus = (dl, dr + h) if vary_right else (dl + h, dr)
        minus = (dl, dr - h) if vary_right else (dl - h, dr)
        a = model.configuration(FingerState(*plus), mode)
        b = model.configuration(FingerState(*minus), mode)
        pose_rate = np.array([
            a.object.x_m - b.object.x_m, a.object.y_m - b.object.y_m, a.object.yaw_rad - b.object.yaw_rad
        ]) / (2 * h)
        theta_rate = (
            (a.theta_left_rad - b.theta_left_rad) if vary_right else (a.theta_right_rad - b.theta_right_rad)
        ) / (2 * h)
        assert abs(theta_rate) > 1.0  # rad/m: the sticking finger does turn
        jac = model.jacobian(FingerState(dl, dr), mode)
        np.testing.assert_allclose(pose_rate, jac * theta_rate, rtol=1e-5, atol=1e-5 * abs(theta_rate))
        tested += 1
    assert tested >= 4


def test_jacobian_rejects_rotate():
    sol = kinematics.slide_right_chain(HAND, SQUARE, 0.09, 0.09, 0)
    with pytest.raises(ValueError, match="expected a sliding mode"):
        kinematics.object_jacobian(HAND, SQUARE, Mode.ROTATE, sol, 0.09, 0.09, 0)


# -- KinematicModel error messages ----------------------------------------------------------


def test_configuration_names_each_violation():
    model = KinematicModel()
    with pytest.raises(InfeasibleStateError) as info:
        model.configuration(FingerState(0.06, 0.14), Mode.SLIDE_RIGHT)
    msg = str(info.value)
    assert "d_left = 6.00 cm is below finger travel 6.50 cm by 0.50 cm" in msg
    assert "d_right = 14.00 cm exceeds finger travel 13.00 cm by 1.00 cm" in msg
    # (6.6, 12.1) cm needs theta_L = 177 deg, beyond 142.5 deg.
    violations = model.violations(FingerState(0.066, 0.121), Mode.SLIDE_RIGHT)
    assert any(v.startswith("theta_left = 177.0 deg exceeds its joint limit 142.5 deg") for v in violations)
    assert model.violations(FingerState(0.09, 0.09), Mode.SLIDE_RIGHT) == ()
    assert model.violations(FingerState(float("nan"), 0.09), Mode.SLIDE_LEFT) == (
        "d_left is not a finite number",
    )
    with pytest.raises(ValueError, match="expected a sliding mode"):
        kinematics.chain(HAND, SQUARE, Mode.ROTATE, 0.09, 0.09, 0)


def test_vectorised_and_scalar_feasibility_agree():
    model = KinematicModel(HAND, RECT)
    dl, dr = workspace_grid(23)
    for mode in MODES:
        for k in range(4):
            sol = kinematics.chain(HAND, RECT, mode, dl, dr, k)
            vec = kinematics.feasible(HAND, sol, dl, dr)
            scalar = np.array([
                [model.is_feasible(FingerState(a, b, k), mode) for a, b in zip(ra, rb, strict=True)]
                for ra, rb in zip(dl, dr, strict=True)
            ])
            np.testing.assert_array_equal(vec, scalar)


def test_state_from_position_with_exactly_parallel_fingers() -> None:
    # Found by hypothesis: here theta_R - theta_L is 1e-16, both far corners touch and
    # rounding made neither corner's inverse look consistent.
    model = KinematicModel(obj=RECT)
    state = FingerState(0.13, 0.10, 0)
    config = model.configuration(state, Mode.SLIDE_RIGHT)
    back = model.state_from_position(config.object.x_m, config.object.y_m, 0, Mode.SLIDE_RIGHT)
    assert back.d_left_m == pytest.approx(0.13, abs=1e-9)
    assert back.d_right_m == pytest.approx(0.10, abs=1e-9)


@pytest.mark.parametrize("hand", [HAND, WIDE_HAND], ids=["reference", "wide"])
@pytest.mark.parametrize("obj_name", sorted(OBJECTS))
def test_scalar_math_chain_matches_the_vectorised_one(hand: HandGeometry, obj_name: str) -> None:
    """chain_angles (math, one state) against chain (numpy, a whole grid): same corner, same
    closing, the angles to 1e-12 rad, including states beyond the travel where no chain closes."""
    obj = OBJECTS[obj_name]
    dl, dr = workspace_grid(41, hand)
    dl, dr = dl * 1.2 - 0.01, dr * 1.2 - 0.01  # reach past both ends of the travel
    for mode in MODES:
        for k in range(4):
            sol = kinematics.chain(hand, obj, mode, dl, dr, k)
            found = np.array(
                [kinematics.chain_angles(hand, obj, mode, a, b, k) for a, b in zip(dl.ravel(), dr.ravel(), strict=True)]
            )
            cos_arg, theta_left, theta_right = (found[:, i].reshape(dl.shape) for i in range(3))
            np.testing.assert_array_equal(np.abs(cos_arg) <= 1.0, sol.closes)
            np.testing.assert_array_equal(np.isinf(cos_arg), np.isinf(sol.cos_arg))
            closes = sol.closes
            assert np.abs(theta_left - sol.theta_left)[closes].max() < 1e-12
            assert np.abs(theta_right - sol.theta_right)[closes].max() < 1e-12
            assert np.abs(cos_arg - sol.cos_arg)[np.isfinite(sol.cos_arg)].max() < 1e-12
