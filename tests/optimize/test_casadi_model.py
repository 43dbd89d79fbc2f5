"""The CasADi chains against the numpy closed forms, and their derivatives against finite differences."""

from __future__ import annotations

import math

import numpy as np
import pytest

ca = pytest.importorskip("casadi")

from vfopt.model import KinematicModel, Mode, Rectangle  # noqa: E402
from vfopt.model import kinematics as kin  # noqa: E402
from vfopt.model import roll as rl  # noqa: E402
from vfopt.model.contact import pad_gaps  # noqa: E402
from vfopt.optimize import casadi_model as cm  # noqa: E402

MODELS = [KinematicModel(), KinematicModel(obj=Rectangle(0.02, 0.03))]


def _geometry(model: KinematicModel, k: int) -> cm.Geometry:
    along, across = model.obj.extents(k)
    return cm.Geometry(model.hand.palm_width_m, model.hand.finger_width_m, along, across)


def _values(chain: cm.Chain) -> np.ndarray:
    return np.array([float(ca.DM(v)) for v in (chain.theta_left, chain.theta_right, chain.x, chain.y, chain.yaw)])


@pytest.mark.parametrize("model", MODELS, ids=["cube", "rectangle"])
@pytest.mark.parametrize("mode", [Mode.SLIDE_RIGHT, Mode.SLIDE_LEFT])
def test_slide_chains_equal_the_numpy_closed_form_with_either_corner(model: KinematicModel, mode: Mode) -> None:
    rng = np.random.default_rng(3)
    hand = model.hand
    d_left = rng.uniform(hand.travel_min_m, hand.travel_max_m, 400)
    d_right = rng.uniform(hand.travel_min_m, hand.travel_max_m, 400)
    checked = {True: 0, False: 0}
    for k in range(4):
        sol = kin.chain(hand, model.obj, mode, d_left, d_right, k)
        ok = kin.feasible(hand, sol, d_left, d_right)
        g = _geometry(model, k)
        for i in np.flatnonzero(ok)[:25]:
            ref = np.array([sol.theta_left[i], sol.theta_right[i], sol.x[i], sol.y[i], sol.yaw[i]])
            auto = cm.slide(g, mode is Mode.SLIDE_LEFT, d_left[i], d_right[i], k, None)
            fixed = cm.slide(g, mode is Mode.SLIDE_LEFT, d_left[i], d_right[i], k, float(sol.palm_corner[i]))
            assert np.max(np.abs(_values(auto) - ref)) < 1e-12
            assert np.max(np.abs(_values(fixed) - ref)) < 1e-12
            assert float(ca.DM(auto.consistent)) >= 0.0
            checked[bool(sol.palm_corner[i])] += 1
    assert checked[True] > 0 and checked[False] > 0  # both corners were exercised


@pytest.mark.parametrize("model", MODELS, ids=["cube", "rectangle"])
@pytest.mark.parametrize("ccw", [True, False])
def test_roll_four_bar_and_gaps_equal_numpy(model: KinematicModel, ccw: bool) -> None:
    phis = np.linspace(0.0, math.pi / 2, 7)
    d_left, d_right = (0.092, 0.101) if ccw else (0.101, 0.092)  # the mirror image closes for CW
    for k in range(2):
        sol = rl.roll_chain(model.hand, model.obj, ccw, d_left, d_right, k, phis)
        assert np.all(sol.closes)
        gaps = pad_gaps(model.hand, model.obj, sol.theta_left, sol.theta_right, sol.x, sol.y, sol.yaw)
        other = gaps.right if ccw else gaps.left  # the pad the roll pushes against
        g = _geometry(model, k)
        for j, phi in enumerate(phis):
            point = cm.roll(g, ccw, d_left, d_right, k, float(phi))
            ref = np.array([sol.theta_left[j], sol.theta_right[j], sol.x[j], sol.y[j], sol.yaw[j]])
            assert np.max(np.abs(_values(point.chain) - ref)) < 1e-12
            mine = sorted(float(ca.DM(gap)) for gap in point.gaps)
            # Three of the four corners; the fourth one is pinned, at 0.
            four = list(other[j])
            pinned = int(np.argmin(np.abs(four)))
            assert abs(four.pop(pinned)) < 1e-12
            assert np.allclose(sorted(four), mine, atol=1e-12)


def test_chain_derivative_matches_finite_differences() -> None:
    model = MODELS[0]
    g = _geometry(model, 0)
    d = ca.SX.sym("d")
    chain = cm.slide(g, False, 0.09, d, 0, None)
    f = ca.Function("f", [d], [chain.theta_left, ca.jacobian(chain.theta_left, d)])
    for value in (0.085, 0.1, 0.118):
        theta, grad = (float(v) for v in f(value))
        h = 1e-7
        fd = (float(f(value + h)[0]) - float(f(value - h)[0])) / (2 * h)
        exact = kin.chain(model.hand, model.obj, Mode.SLIDE_RIGHT, 0.09, value, 0).theta_left
        assert theta == pytest.approx(float(exact))
        assert grad == pytest.approx(fd, rel=1e-5)


def test_safe_chains_stay_finite_off_the_chain() -> None:
    g = _geometry(MODELS[0], 0)
    far = cm.slide(g, False, 0.13, 0.065, 0, None, safe=True)  # no closed chain here
    assert np.all(np.isfinite(_values(far)))
    assert abs(float(ca.DM(far.cos_arg))) > 1.0  # the constraint still says it does not close
