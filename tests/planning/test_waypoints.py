"""A plan's waypoints (vfopt/planning/waypoints.py): read from the lattice's chain tables, they are
bit for bit those of solving the chain per plan; the direct constructors make equal values."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

import vfopt
from vfopt.model import Action, Configuration, FingerState, KinematicModel, Mode, ObjectPose, Rectangle
from vfopt.model.direct import direct_constructor
from vfopt.planning.base import Budget, Waypoint
from vfopt.planning.lattice import Lattice
from vfopt.planning.waypoints import build_waypoints
from vfopt.problem import Problem
from vfopt.problem_sets import random_feasible_pairs

MODELS = (KinematicModel(), KinematicModel(obj=Rectangle(0.03, 0.02)))


@pytest.mark.parametrize("model", MODELS, ids=["cube", "rectangle"])
@pytest.mark.parametrize("orientation", ["same", "different"])
def test_waypoints_from_the_lattice_tables_equal_a_solve_of_their_own(model: KinematicModel, orientation: str) -> None:
    pairs = random_feasible_pairs(model, 12, np.random.default_rng(11), orientation)
    for start, goal in pairs:
        result = vfopt.plan(Problem(start, goal, model=model), "wastar-smooth", Budget(time_s=30))
        assert result.success
        steps = [(wp.action, wp.configuration.state) for wp in result.waypoints[1:]]
        assert all(a is not None for a, _ in steps)
        typed = [(a, s) for a, s in steps if a is not None]
        lattice = Lattice.build(model, 0.001, start)
        first = build_waypoints(model, start, typed, lattice)  # a lattice's first plan: solved, not tabled
        from_tables = build_waypoints(model, start, typed, lattice)
        assert lattice._chains and all(chains is not None for chains in lattice._chains.values())
        solved = build_waypoints(model, start, typed)
        assert from_tables == first == solved  # every angle and pose, to the last bit
        assert from_tables == (result.waypoints, result.metrics)
        for wp in from_tables[0][1:]:
            if wp.mode is not Mode.ROTATE:
                alone = model.configuration(wp.configuration.state, wp.mode)
                assert (alone.theta_left_rad, alone.theta_right_rad) == (
                    wp.configuration.theta_left_rad, wp.configuration.theta_right_rad
                )


def test_a_state_off_the_lattice_is_solved_not_looked_up() -> None:
    model = MODELS[0]
    lattice = Lattice.build(model, 0.001, FingerState(0.070, 0.075, 0))
    chains = lattice.node_chains(Mode.SLIDE_RIGHT, 0)
    assert chains.column(FingerState(0.070, 0.075, 0)) is not None
    assert chains.column(FingerState(0.0705, 0.075, 0)) is None
    assert chains.column(FingerState(0.070 + 1e-15, 0.075, 0)) is None
    off = FingerState(0.0705, 0.075, 0)
    step = FingerState(0.0705, 0.076, 0)
    for _ in range(2):  # the second time with the lattice's tables built
        assert build_waypoints(model, off, [(Action.RIGHT_SLIDE_UP, step)], lattice) == build_waypoints(
            model, off, [(Action.RIGHT_SLIDE_UP, step)]
        )


@pytest.mark.parametrize(
    ("cls", "values"),
    [
        (FingerState, (0.07, 0.075, 3)),
        (ObjectPose, (0.1, -0.2, 0.3)),
        (Configuration, (FingerState(0.07, 0.075, 1), Mode.SLIDE_LEFT, 1.0, 2.0, ObjectPose(0.1, 0.2, 0.3))),
        (Waypoint, (None, Configuration(FingerState(0.07, 0.075, 1), Mode.NONE, 1.0, 2.0, ObjectPose(0, 0, 0)))),
    ],
)
def test_a_direct_constructor_makes_the_value_the_class_makes(cls: type, values: tuple[object, ...]) -> None:
    made = direct_constructor(cls)(*values)
    expected = cls(*values)
    assert type(made) is cls and made == expected and hash(made) == hash(expected) and repr(made) == repr(expected)
    field = dataclasses.fields(cls)[0].name
    # frozen as the class's own: FrozenInstanceError (TypeError from Python 3.11's slots and super())
    with pytest.raises((dataclasses.FrozenInstanceError, TypeError)):
        setattr(made, field, 1)


def test_a_direct_constructor_refuses_what_it_would_get_wrong() -> None:
    @dataclasses.dataclass(frozen=True, slots=True)
    class Checked:
        a: float
        b: float

        def __post_init__(self) -> None:
            raise ValueError("checked")

    @dataclasses.dataclass(frozen=True)
    class Unslotted:
        a: float
        b: float

    with pytest.raises(TypeError, match="__post_init__"):
        direct_constructor(Checked)
    with pytest.raises(TypeError, match="slotted"):
        direct_constructor(Unslotted)
