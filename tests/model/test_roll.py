"""The 90 deg roll as a four-bar closed chain (vfopt/model/roll.py, REFERENCE.md section 4)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from vfopt.model import kinematics, roll
from vfopt.model.contact import object_vertices, pad_gaps
from vfopt.model.geometry import REFERENCE_HAND, REFERENCE_OBJECT, Rectangle
from vfopt.model.kinematic_model import KinematicModel
from vfopt.model.state import FingerState, Mode

CM = 0.01
HAND = REFERENCE_HAND
SQUARE = REFERENCE_OBJECT
RECT = Rectangle(0.020, 0.030)
OBJECTS = {"square": SQUARE, "rect": RECT}
HALF_PI = math.pi / 2


def grid(n: int = 131):
    d = np.linspace(HAND.travel_min_m, HAND.travel_max_m, n)
    return np.meshgrid(d, d, indexing="ij")


def feasible_starts(obj, ccw, k, n=66):
    dl, dr = grid(n)
    ok = roll.roll_feasible(HAND, obj, ccw, dl, dr, k)
    return dl[ok], dr[ok]


def pad_coordinates(theta_left, theta_right, vx, vy):
    """Along-finger coordinate of each vertex on the left and the right finger."""
    tl = np.asarray(theta_left)[..., None]
    tr = np.asarray(theta_right)[..., None]
    left = vx * np.cos(tl) + vy * np.sin(tl)
    right = (vx - HAND.palm_width_m) * np.cos(tr) + vy * np.sin(tr)
    return left, right


def pinned(gap, coord, target, tol=1e-9):
    """Some vertex lies on the pad (gap 0) at pad coordinate ``target``."""
    return ((np.abs(gap) <= tol) & (np.abs(coord - target[..., None]) <= tol)).any(axis=-1)


# -- end points of the chain ------------------------------------------------------------------


@pytest.mark.parametrize("obj_name", list(OBJECTS))
@pytest.mark.parametrize("k", range(4))
def test_ccw_roll_starts_on_the_palm_corner_chain(obj_name, k):
    obj = OBJECTS[obj_name]
    along, across = obj.extents(k)
    f_w = HAND.finger_width_m
    dl, dr = grid(41)
    start = roll.roll_chain(HAND, obj, True, dl, dr, k, 0.0)
    tl, tr, cos_arg = kinematics.point_on_right_pad(dl - along, -(f_w + across), dr - along, HAND)
    closes = np.abs(cos_arg) <= 1
    assert closes.mean() > 0.5
    np.testing.assert_allclose(start.theta_left[closes], tl[closes], atol=1e-12)
    np.testing.assert_allclose(start.theta_right[closes], tr[closes], atol=1e-12)
    x, y = kinematics.object_centre_on_left_pad(HAND, obj, dl, tl, k)
    np.testing.assert_allclose(start.x[closes], x[closes], atol=1e-12)
    np.testing.assert_allclose(start.y[closes], y[closes], atol=1e-12)
    np.testing.assert_allclose(start.yaw, start.theta_left - HALF_PI + k * HALF_PI, atol=1e-12)
    # Where the sliding model itself picks the palm corner, it is the same configuration.
    slide = kinematics.slide_right_chain(HAND, obj, dl, dr, k)
    palm = kinematics.feasible(HAND, slide, dl, dr) & slide.palm_corner
    assert palm.sum() > 50
    np.testing.assert_allclose(start.theta_left[palm], slide.theta_left[palm], atol=1e-12)
    np.testing.assert_allclose(start.theta_right[palm], slide.theta_right[palm], atol=1e-12)


@pytest.mark.parametrize("obj_name", list(OBJECTS))
@pytest.mark.parametrize("k", range(4))
def test_ccw_roll_ends_on_the_next_labels_top_corner_chain(obj_name, k):
    obj = OBJECTS[obj_name]
    along, across = obj.extents(k)
    f_w = HAND.finger_width_m
    dl, dr = grid(41)
    end = roll.roll_chain(HAND, obj, True, dl, dr, k, HALF_PI)
    # Top-corner formula of label k + 1 at (d_L + a, d_R - h): its extents are (a, h).
    tl, tr, cos_arg = kinematics.point_on_right_pad(dl + across, -(f_w + along), dr - along, HAND)
    closes = np.abs(cos_arg) <= 1
    assert closes.mean() > 0.3
    np.testing.assert_allclose(end.theta_left[closes], tl[closes], atol=1e-12)
    np.testing.assert_allclose(end.theta_right[closes], tr[closes], atol=1e-12)
    x, y = kinematics.object_centre_on_left_pad(HAND, obj, dl + across, tl, k + 1)
    np.testing.assert_allclose(end.x[closes], x[closes], atol=1e-12)
    np.testing.assert_allclose(end.y[closes], y[closes], atol=1e-12)
    np.testing.assert_allclose(end.yaw, end.theta_left - HALF_PI + (k + 1) * HALF_PI, atol=1e-12)


@pytest.mark.parametrize(("obj_name", "k"), [("square", 0), ("square", 3), ("rect", 1), ("rect", 3)])
@pytest.mark.parametrize("ccw", [True, False], ids=["ccw", "cw"])
def test_feasible_roll_ends_where_the_sliding_model_starts(obj_name, k, ccw):
    """The last roll configuration is the sliding configuration of roll_end, fingertip corner."""
    obj = OBJECTS[obj_name]
    model = KinematicModel(HAND, obj)
    mode = Mode.SLIDE_RIGHT if ccw else Mode.SLIDE_LEFT
    dl, dr = feasible_starts(obj, ccw, k, 27)
    assert dl.size >= 10
    along, across = obj.extents(k)
    for a, b in zip(dl, dr, strict=True):
        state = FingerState(float(a), float(b), k)
        end = model.roll_end(state, ccw)
        shift = (across, -along, 1) if ccw else (-along, across, -1)
        assert end.d_left_m == pytest.approx(a + shift[0], abs=1e-15)
        assert end.d_right_m == pytest.approx(b + shift[1], abs=1e-15)
        assert end.quarter_turns == (k + shift[2]) % 4
        path = model.roll_path(state, ccw)
        assert len(path) == roll.ROLL_SAMPLES and path[-1].state == end and path[0].state == state
        assert all(c.mode is Mode.ROTATE for c in path)
        slide = model.configuration(end, mode)
        # Fingertip corner (or parallel fingers, where both far corners touch).
        assert not bool(model.chain(end, mode).palm_corner) or (
            abs(slide.theta_left_rad - slide.theta_right_rad) <= 1e-9
        )
        assert path[-1].theta_left_rad == pytest.approx(slide.theta_left_rad, abs=1e-12)
        assert path[-1].theta_right_rad == pytest.approx(slide.theta_right_rad, abs=1e-12)
        assert path[-1].object.x_m == pytest.approx(slide.object.x_m, abs=1e-12)
        assert path[-1].object.y_m == pytest.approx(slide.object.y_m, abs=1e-12)
        dyaw = (path[-1].object.yaw_rad - slide.object.yaw_rad + math.pi) % (2 * math.pi) - math.pi
        assert abs(dyaw) <= 1e-12
        # Where the roll starts, the object is flush on the sticking pad.
        start_slide = model.configuration(state, mode)
        assert path[0].theta_left_rad == pytest.approx(start_slide.theta_left_rad, abs=1e-12)
        assert path[0].theta_right_rad == pytest.approx(start_slide.theta_right_rad, abs=1e-12)


def test_square_roll_shifts():
    model = KinematicModel()
    s = FingerState(0.084, 0.121, 0)
    assert model.roll_end(s, True) == FingerState(0.084 + 0.025, 0.121 - 0.025, 1)
    assert model.roll_end(s, False) == FingerState(0.084 - 0.025, 0.121 + 0.025, 3)
    # Rectangle, label 0: h = 3 cm along the pad, a = 2 cm across.
    assert roll.roll_shift(RECT, True, 0) == (0.020, -0.030, 1)
    assert roll.roll_shift(RECT, False, 0) == (-0.030, 0.020, -1)
    assert roll.roll_shift(RECT, True, 1) == (0.030, -0.020, 1)


# -- direction and the four-bar ---------------------------------------------------------------


@pytest.mark.parametrize("obj_name", list(OBJECTS))
def test_ccw_rolls_rotate_the_object_positive_about_z(obj_name):
    obj = OBJECTS[obj_name]
    k = 1 if obj_name == "rect" else 0
    dl, dr = feasible_starts(obj, True, k)
    assert dl.size > 20
    sol = roll.roll_chain(HAND, obj, True, dl[:, None], dr[:, None], k, np.array([0.0, HALF_PI]))
    dyaw = sol.yaw[:, 1] - sol.yaw[:, 0]
    dtheta = sol.theta_left[:, 1] - sol.theta_left[:, 0]
    np.testing.assert_allclose(dyaw, HALF_PI + dtheta, atol=1e-12)
    # Relative to the sticking finger exactly +90 deg; in the gripper frame a positive
    # turn, smaller than 90 deg because the fingers swing clockwise meanwhile.
    assert (dyaw > 0).all() and (dyaw < HALF_PI).all()
    assert (dtheta < 0).all()
    print(f"{obj_name}: CCW roll turns the object {math.degrees(dyaw.min()):.1f} to "
          f"{math.degrees(dyaw.max()):.1f} deg in the gripper frame; theta_L changes "
          f"{math.degrees(dtheta.min()):.1f} to {math.degrees(dtheta.max()):.1f} deg")
    # The vertices agree: the object's +x axis turns by dyaw.
    vx, vy = object_vertices(obj, sol.x, sol.y, sol.yaw)
    axis = np.arctan2(vy[..., 0] - vy[..., 1], vx[..., 0] - vx[..., 1])
    turn = (axis[:, 1] - axis[:, 0]) % (2 * math.pi)
    np.testing.assert_allclose(turn, dyaw % (2 * math.pi), atol=1e-9)


@pytest.mark.parametrize("obj_name", list(OBJECTS))
def test_cw_roll_is_the_mirror_image(obj_name):
    obj = OBJECTS[obj_name]
    k = 1 if obj_name == "rect" else 0
    dl, dr = grid(41)
    phi = np.linspace(0.0, HALF_PI, 7)
    cw = roll.roll_chain(HAND, obj, False, dl[..., None], dr[..., None], k, phi)
    ccw = roll.roll_chain(HAND, obj, True, dr[..., None], dl[..., None], -k, phi)
    np.testing.assert_allclose(cw.theta_left, math.pi - ccw.theta_right, atol=1e-12)
    np.testing.assert_allclose(cw.theta_right, math.pi - ccw.theta_left, atol=1e-12)
    np.testing.assert_allclose(cw.x, HAND.palm_width_m - ccw.x, atol=1e-12)
    np.testing.assert_allclose(cw.y, ccw.y, atol=1e-12)
    np.testing.assert_allclose(cw.yaw, -ccw.yaw, atol=1e-12)
    np.testing.assert_array_equal(
        roll.roll_feasible(HAND, obj, False, dl, dr, k), roll.roll_feasible(HAND, obj, True, dr, dl, -k)
    )
    # Direction: clockwise in the gripper frame, yaw falls by 90 deg plus the right finger's turn.
    f_dl, f_dr = feasible_starts(obj, False, k)
    assert f_dl.size > 20
    sol = roll.roll_chain(HAND, obj, False, f_dl[:, None], f_dr[:, None], k, np.array([0.0, HALF_PI]))
    np.testing.assert_allclose(
        sol.yaw[:, 1] - sol.yaw[:, 0], -HALF_PI + sol.theta_right[:, 1] - sol.theta_right[:, 0], atol=1e-12
    )
    # CW start = slide-on-left with the palm corner, CW end = slide-on-left of the shifted state.
    along, across = obj.extents(k)
    start = kinematics.slide_left_chain(HAND, obj, f_dl, f_dr, k)
    end = kinematics.slide_left_chain(HAND, obj, f_dl - along, f_dr + across, k - 1)
    assert start.palm_corner.all()
    assert (~end.palm_corner | (np.abs(end.theta_left - end.theta_right) <= 1e-9)).all()
    np.testing.assert_allclose(sol.theta_left[:, 0], start.theta_left, atol=1e-12)
    np.testing.assert_allclose(sol.theta_right[:, 0], start.theta_right, atol=1e-12)
    np.testing.assert_allclose(sol.theta_left[:, 1], end.theta_left, atol=1e-12)
    np.testing.assert_allclose(sol.theta_right[:, 1], end.theta_right, atol=1e-12)
    np.testing.assert_allclose(sol.x[:, 1], end.x, atol=1e-12)
    np.testing.assert_allclose(sol.y[:, 1], end.y, atol=1e-12)


@pytest.mark.parametrize("obj_name", list(OBJECTS))
@pytest.mark.parametrize("ccw", [True, False], ids=["ccw", "cw"])
def test_two_corners_stay_pinned_along_the_roll(obj_name, ccw):
    """Contact-check view of the four-bar: one vertex stays on the sticking pad at
    coordinate d (its fingertip end), one on the other pad at d - h, for every phi."""
    obj = OBJECTS[obj_name]
    k = 1 if obj_name == "rect" else 0
    along, _ = obj.extents(k)
    dl, dr = feasible_starts(obj, ccw, k)
    phi = np.linspace(0.0, HALF_PI, 46)
    sol = roll.roll_chain(HAND, obj, ccw, dl[:, None], dr[:, None], k, phi)
    gaps = pad_gaps(HAND, obj, sol.theta_left, sol.theta_right, sol.x, sol.y, sol.yaw)
    vx, vy = object_vertices(obj, sol.x, sol.y, sol.yaw)
    left_s, right_s = pad_coordinates(sol.theta_left, sol.theta_right, vx, vy)
    dl2 = np.broadcast_to(dl[:, None], sol.x.shape)
    dr2 = np.broadcast_to(dr[:, None], sol.x.shape)
    if ccw:
        assert pinned(gaps.left, left_s, dl2).all()
        assert pinned(gaps.right, right_s, dr2 - along).all()
    else:
        assert pinned(gaps.right, right_s, dr2).all()
        assert pinned(gaps.left, left_s, dl2 - along).all()


# -- feasibility ------------------------------------------------------------------------------


def test_roll_feasibility_witnesses():
    model = KinematicModel()
    mid = FingerState(0.084, 0.121)
    assert model.roll_feasible(mid, ccw=True)
    assert not model.roll_feasible(mid, ccw=False)
    # d_L = 6.6 cm, near the palm end of travel: the start needs theta_L = 177 deg.
    near_palm = FingerState(0.066, 0.121)
    assert not model.roll_feasible(near_palm, ccw=True)
    assert model.violations(near_palm, Mode.SLIDE_RIGHT)
    # Near the fingertip end: the end state's d_L + w = 13.1 cm is beyond travel.
    near_tip = FingerState(0.106, 0.120)
    assert not model.roll_feasible(near_tip, ccw=True)
    assert model.violations(model.roll_end(near_tip, True), Mode.SLIDE_RIGHT) == (
        "d_left = 13.10 cm exceeds finger travel 13.00 cm by 0.10 cm",
    )
    assert model.roll_feasible(FingerState(0.100, 0.130), ccw=True)  # d_R at the end of travel
    # Both sliding end points feasible, yet no roll: at (9, 11) cm the end state
    # (11.5, 8.5) cm has diverging fingers and the object's palm corner would be
    # pushed 1.4 mm into the right pad before the roll completes.
    blocked = FingerState(0.09, 0.11)
    assert model.is_feasible(blocked, Mode.SLIDE_RIGHT)
    assert model.is_feasible(model.roll_end(blocked, True), Mode.SLIDE_RIGHT)
    assert not model.roll_feasible(blocked, ccw=True)
    last = model.roll_path(blocked, True)[-1]
    gaps = pad_gaps(HAND, SQUARE, last.theta_left_rad, last.theta_right_rad, last.object.x_m,
                    last.object.y_m, last.object.yaw_rad)
    assert -2e-3 < float(gaps.right.min()) < -1e-3
    # Mirror witnesses for the clockwise roll.
    assert model.roll_feasible(FingerState(0.121, 0.084), ccw=False)
    assert not model.roll_feasible(FingerState(0.121, 0.066), ccw=False)


def test_roll_feasible_share_of_the_workspace():
    dl, dr = grid(131)
    ok = roll.roll_feasible(HAND, SQUARE, True, dl, dr, 0)
    share = ok.mean()
    print(f"CCW roll feasible in {share:.4f} of the reference workspace (square, 131x131 grid)")
    assert 0.04 <= share <= 0.15
    # Every label of a square rolls alike; CW is the transpose.
    for k in (1, 2, 3):
        np.testing.assert_array_equal(roll.roll_feasible(HAND, SQUARE, True, dl, dr, k), ok)
    np.testing.assert_array_equal(roll.roll_feasible(HAND, SQUARE, False, dl, dr, 0), ok.T)
    # Needs room: d_L + w and d_R - w must stay within travel.
    assert not ok[dl > HAND.travel_max_m - SQUARE.width_m + 1e-9].any()
    assert not ok[dr < HAND.travel_min_m + SQUARE.width_m - 1e-9].any()
    # On the reference hand the roll is feasible exactly where both sliding end points
    # are, and the end's touching corner is the fingertip one (mid-roll limits never bind).
    start = kinematics.slide_right_chain(HAND, SQUARE, dl, dr, 0)
    e_dl, e_dr = dl + SQUARE.width_m, dr - SQUARE.width_m
    end = kinematics.slide_right_chain(HAND, SQUARE, e_dl, e_dr, 1)
    predicted = (
        kinematics.feasible(HAND, start, dl, dr)
        & kinematics.feasible(HAND, end, e_dl, e_dr)
        & ~end.palm_corner
    )
    mismatch = np.count_nonzero(predicted != ok)
    assert mismatch <= 0.005 * ok.size
    rect_shares = [roll.roll_feasible(HAND, RECT, True, dl, dr, k).mean() for k in range(2)]
    print(f"rectangle 2 x 3 cm: CCW roll share k=0 {rect_shares[0]:.4f}, k=1 {rect_shares[1]:.4f}")
    assert rect_shares[1] > 0.05


@pytest.mark.parametrize(("obj_name", "k"), [("square", 0), ("rect", 1), ("rect", 3)])
@pytest.mark.parametrize("ccw", [True, False], ids=["ccw", "cw"])
def test_feasible_rolls_hold_between_check_samples(obj_name, k, ccw):
    """181 samples (0.5 deg) along every roll the 31-sample check accepted."""
    obj = OBJECTS[obj_name]
    dl, dr = feasible_starts(obj, ccw, k, 131)
    assert dl.size > 200
    phi = np.linspace(0.0, HALF_PI, 181)
    sol = roll.roll_chain(HAND, obj, ccw, dl[:, None], dr[:, None], k, phi)
    assert sol.closes.all()
    lo = np.maximum(HAND.left_range.min_rad - sol.theta_left, sol.theta_left - HAND.left_range.max_rad)
    ro = np.maximum(HAND.right_range.min_rad - sol.theta_right, sol.theta_right - HAND.right_range.max_rad)
    violation = float(np.maximum(lo, ro).max())
    gaps = pad_gaps(HAND, obj, sol.theta_left, sol.theta_right, sol.x, sol.y, sol.yaw)
    worst = np.minimum(gaps.left.min(axis=-1), gaps.right.min(axis=-1))
    late = phi > math.radians(3.0) + 1e-12
    pen = float(-worst[:, late].min())
    print(f"{obj_name} k={k} {'ccw' if ccw else 'cw'}: largest joint-limit excess "
          f"{math.degrees(violation):+.3f} deg (negative = margin), "
          f"deepest penetration for phi > 3 deg {pen * 1e3:+.2e} mm")
    assert violation <= 1e-9
    assert pen <= 1e-6


CUBE_2CM = Rectangle.square(0.02)


@pytest.mark.parametrize(
    ("ccw", "start", "fits"),
    [(True, (0.075, 0.085), (0.084, 0.108)), (False, (0.085, 0.075), (0.108, 0.084))],
    ids=["ccw", "cw"],
)
def test_a_roll_that_fits_at_both_ends_but_not_in_between_is_refused(ccw, start, fits):
    """A 2 cm cube on the reference hand: from ``start`` the roll closes within limits at
    phi = 0 and 90 deg and nothing is in a pad at its end, but a corner is pushed more than
    1 mm into a pad at the sample just after the re-seat (phi = 3 deg): refused, where an
    end-points-only check would accept it. From ``fits`` the roll holds at every sample and
    is accepted."""
    phi = np.linspace(0.0, HALF_PI, 31)  # 3 deg apart, as the model and the refiner's NLP check

    def worst_gap(sol):
        gaps = pad_gaps(HAND, CUBE_2CM, sol.theta_left, sol.theta_right, sol.x, sol.y, sol.yaw)
        return np.minimum(gaps.left.min(axis=-1), gaps.right.min(axis=-1))

    sol = roll.roll_chain(HAND, CUBE_2CM, ccw, *start, 0, phi)
    ends = sol.closes[[0, -1]] & kinematics.within_limits(HAND, sol.theta_left[[0, -1]], sol.theta_right[[0, -1]])
    assert ends.all()
    worst = worst_gap(sol)
    assert worst[-1] >= -roll.PENETRATION_TOL_M  # the end state is clear of both pads
    assert worst[1] < -1e-3  # 3 deg into the roll a corner is over 1 mm inside a pad
    assert bool(roll.roll_feasible(HAND, CUBE_2CM, ccw, *start, 0, samples=2))  # the ends alone would pass
    assert not bool(roll.roll_feasible(HAND, CUBE_2CM, ccw, *start, 0))
    # The witness that it is the in-between samples that refuse: a roll that holds at all of them.
    ok = roll.roll_chain(HAND, CUBE_2CM, ccw, *fits, 0, phi)
    assert ok.closes.all() and kinematics.within_limits(HAND, ok.theta_left, ok.theta_right).all()
    assert (worst_gap(ok)[1:] >= -roll.PENETRATION_TOL_M).all()
    assert bool(roll.roll_feasible(HAND, CUBE_2CM, ccw, *fits, 0))


@pytest.mark.parametrize("ccw", [True, False], ids=["ccw", "cw"])
def test_roll_path_is_continuous(ccw):
    dl, dr = feasible_starts(SQUARE, ccw, 0, 66)
    steps = []
    for n in (181, 361):
        phi = np.linspace(0.0, HALF_PI, n)
        sol = roll.roll_chain(HAND, SQUARE, ccw, dl[:, None], dr[:, None], 0, phi)
        dtheta = max(np.abs(np.diff(sol.theta_left)).max(), np.abs(np.diff(sol.theta_right)).max())
        dcentre = np.hypot(np.diff(sol.x), np.diff(sol.y)).max()
        dyaw = np.abs(np.diff(sol.yaw)).max()
        steps.append((dtheta, dcentre, dyaw))
    (t1, c1, y1), (t2, c2, y2) = steps
    assert t1 < math.radians(1.0) and c1 < 1e-3 and y1 < math.radians(1.5)
    # Halving the phi step halves every jump: no discontinuity hides between samples.
    assert t2 <= 0.55 * t1 and c2 <= 0.55 * c1 and y2 <= 0.55 * y1


def test_roll_feasible_broadcasts_and_respects_travel():
    dl = np.array([[0.084, 0.066], [0.106, 0.090]])
    dr = np.array([[0.121, 0.121], [0.120, 0.110]])
    ok = roll.roll_feasible(HAND, SQUARE, True, dl, dr, 0)
    assert ok.shape == (2, 2)
    np.testing.assert_array_equal(ok, [[True, False], [False, False]])
    assert roll.roll_feasible(HAND, SQUARE, True, 0.084, 0.121, 0).shape == ()


@pytest.mark.parametrize("ccw", [True, False])
def test_the_first_look_at_a_few_samples_gives_every_samples_answer(ccw, monkeypatch):
    """Above roll.PROBE_STATES states, roll_feasible refuses on a few samples first: the same answer as checking
    every sample of every state, on the staging grids' workspace and on scattered states (both stages refuse)."""
    rng = np.random.default_rng(5)
    cases = [(obj, k, *grid(66)) for obj in (SQUARE, RECT, Rectangle(0.025, 0.025)) for k in range(4)]
    cases += [(Rectangle(*rng.uniform(0.016, 0.03, 2)), int(rng.integers(4)),
               rng.uniform(0.05, 0.15, 700), rng.uniform(0.05, 0.15, 700)) for _ in range(6)]
    refused_by_chain = refused_by_pads = 0
    for obj, k, dl, dr in cases:
        fast = roll.roll_feasible(HAND, obj, ccw, dl, dr, k)
        with monkeypatch.context() as m:
            m.setattr(roll, "PROBE_STATES", 10**9)
            full = roll.roll_feasible(HAND, obj, ccw, dl, dr, k)
        assert fast.shape == full.shape and fast.dtype == full.dtype
        assert np.array_equal(fast, full), (obj, k)
        # what the first look refuses: a failing chain at its four samples, a corner in a pad at two of them
        flat_l, flat_r = np.broadcast_arrays(dl, dr)
        sol = roll.roll_chain(HAND, obj, ccw, flat_l.ravel()[:, None], flat_r.ravel()[:, None], k,
                              np.linspace(0.0, HALF_PI, roll.ROLL_SAMPLES))
        fits = sol.closes & kinematics.within_limits(HAND, sol.theta_left, sol.theta_right)
        refused_by_chain += int((~fits[:, [0, 1, 15, 30]].all(axis=-1)).sum())
        ends = fits[:, [0, 1, 15, 30]].all(axis=-1)
        gaps = pad_gaps(HAND, obj, *(a[ends][:, [1, 30]] for a in (sol.theta_left, sol.theta_right, sol.x, sol.y,
                                                                     sol.yaw)))
        refused_by_pads += int((np.minimum(gaps.left, gaps.right).min(axis=(-1, -2)) < -roll.PENETRATION_TOL_M).sum())
    assert refused_by_chain > 1000 and refused_by_pads > 1000, (refused_by_chain, refused_by_pads)


@pytest.mark.parametrize("ccw", [True, False])
def test_feasible_everywhere_is_all_of_roll_feasible(ccw):
    """roll_feasible_everywhere (checks in turn, stopping at the first a state fails) against np.all of
    roll_feasible, on clusters of five states as RollStaging.roll_robust asks: every stage refuses some."""
    rng = np.random.default_rng(7)
    stages = {"yes": 0, "travel": 0, "chain": 0, "pads": 0}
    phi = np.linspace(0.0, HALF_PI, roll.ROLL_SAMPLES)
    for _ in range(600):
        obj = (SQUARE, RECT, Rectangle(0.025, 0.025))[int(rng.integers(3))]
        k = int(rng.integers(4))
        c = float(rng.uniform(0.001, 0.006))
        dl = float(rng.uniform(0.05, 0.15)) + np.array([0.0, c, -c, 0.0, 0.0])
        dr = float(rng.uniform(0.05, 0.15)) + np.array([0.0, 0.0, 0.0, c, -c])
        want = bool(np.all(roll.roll_feasible(HAND, obj, ccw, dl, dr, k)))
        assert roll.roll_feasible_everywhere(HAND, obj, ccw, dl, dr, k) is want
        shift_l, shift_r, _ = roll.roll_shift(obj, ccw, k)
        sol = roll.roll_chain(HAND, obj, ccw, dl[:, None], dr[:, None], k, phi)
        if want:
            stages["yes"] += 1
        elif not (kinematics.within_travel(HAND, dl, dr) & kinematics.within_travel(HAND, dl + shift_l,
                                                                                     dr + shift_r)).all():
            stages["travel"] += 1
        elif not (sol.closes & kinematics.within_limits(HAND, sol.theta_left, sol.theta_right)).all():
            stages["chain"] += 1
        else:
            stages["pads"] += 1
    assert min(stages.values()) >= 5, stages
