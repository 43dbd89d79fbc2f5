"""The independent contact check (vfopt/model/contact.py) on hand-built configurations."""

from __future__ import annotations

import math

import numpy as np
import pytest

from vfopt.model import kinematics
from vfopt.model.contact import object_vertices, pad_gaps
from vfopt.model.geometry import REFERENCE_HAND, REFERENCE_OBJECT, Rectangle

HAND = REFERENCE_HAND  # w_p = 5 cm, f_w = 1 cm: upright pads at x = 1 cm and x = 4 cm
SQUARE = REFERENCE_OBJECT  # 2.5 cm
UP = math.pi / 2


def gaps_upright(obj, x, y, yaw=0.0):
    return pad_gaps(HAND, obj, UP, UP, x, y, yaw)


def test_vertices_are_ccw_from_the_upper_right_and_turn_with_yaw():
    vx, vy = object_vertices(Rectangle(0.02, 0.01), 0.0, 0.0, 0.0)
    np.testing.assert_allclose(np.stack([vx, vy], -1), [[0.01, 0.005], [-0.01, 0.005], [-0.01, -0.005],
                                                        [0.01, -0.005]], atol=1e-15)
    vx, vy = object_vertices(Rectangle(0.02, 0.01), 0.1, 0.2, UP)  # +90 deg about +z
    np.testing.assert_allclose(np.stack([vx, vy], -1), [[0.095, 0.21], [0.095, 0.19], [0.105, 0.19],
                                                        [0.105, 0.21]], atol=1e-15)


def test_gaps_of_an_upright_grasp():
    # Flush on the left pad: centre at x = 1 + 1.25 cm; right pad at 4 cm.
    g = gaps_upright(SQUARE, 0.0225, 0.08)
    np.testing.assert_allclose(g.left, [0.025, 0.0, 0.0, 0.025], atol=1e-15)
    np.testing.assert_allclose(g.right, [0.005, 0.030, 0.030, 0.005], atol=1e-15)
    assert float(g.residual("left")) == pytest.approx(0.005)  # does not touch the right pad
    # A 3 cm square fits exactly: flush on both pads, residual 0 either way.
    g = gaps_upright(Rectangle.square(0.03), 0.025, 0.08)
    assert float(g.residual("left")) <= 1e-15 and float(g.residual("right")) <= 1e-15


def test_residual_sees_penetration_and_tilt():
    # Shifted 2 mm into the left pad: two vertices at -2 mm.
    g = gaps_upright(SQUARE, 0.0205, 0.08)
    assert float(g.residual("left")) == pytest.approx(0.007)  # 7 mm short of the right pad
    g = gaps_upright(Rectangle.square(0.03), 0.023, 0.08)  # 2 mm into the left pad
    assert float(g.residual("right")) == pytest.approx(0.002)
    # Tilted by 0.1 rad about the lower-left corner that rests on the left pad: not flush.
    yaw = 0.1
    corner = np.array([0.01, 0.07])
    c, s = math.cos(yaw), math.sin(yaw)
    centre = corner + np.array([c * 0.0125 - s * 0.0125, s * 0.0125 + c * 0.0125])
    g = gaps_upright(SQUARE, centre[0], centre[1], yaw)
    assert float(g.left.min()) == pytest.approx(-0.025 * math.sin(yaw))  # upper-left corner inside
    assert float(g.residual("left")) >= 0.025 * math.sin(yaw) - 1e-15


def test_gaps_follow_the_fingers():
    """Turn one finger and the object together about that finger's pivot: its gaps stay put."""
    x0, y0 = 0.0225, 0.08
    base = gaps_upright(SQUARE, x0, y0)
    t = 0.3
    c, s = math.cos(t), math.sin(t)
    # About the left pivot O, for the left gaps.
    g = pad_gaps(HAND, SQUARE, UP + t, UP, c * x0 - s * y0, s * x0 + c * y0, t)
    np.testing.assert_allclose(g.left, base.left, atol=1e-15)
    # Same about the right pivot for the right gaps.
    p = HAND.palm_width_m
    g = pad_gaps(HAND, SQUARE, UP, UP + t, p + c * (x0 - p) - s * y0, s * (x0 - p) + c * y0, t)
    np.testing.assert_allclose(g.right, base.right, atol=1e-15)


def test_broadcasts_over_states():
    dl = np.array([0.07, 0.09, 0.12])
    sol = kinematics.slide_right_chain(HAND, SQUARE, dl, dl, 0)
    g = pad_gaps(HAND, SQUARE, sol.theta_left, sol.theta_right, sol.x, sol.y, sol.yaw)
    assert g.left.shape == (3, 4) and g.right.shape == (3, 4)
    res = g.residual("left")
    assert res.shape == (3,) and (res <= 1e-12).all()
    # The wrong sticking pad is not flush: its residual is of the order of the object.
    assert (g.residual("right") > 1e-3).all()
