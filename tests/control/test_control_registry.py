"""The controllers of ``vfopt run --controller`` as a registry (vfopt.control.registry)."""

from __future__ import annotations

from vfopt.control import ControllerKind
from vfopt.control.feedforward import Feedforward
from vfopt.control.hybrid import Hybrid
from vfopt.control.ibvs import Ibvs
from vfopt.control.registry import CONTROLLERS, ControllerInputs
from vfopt.planning.registry import REGISTRY
from vfopt.problem import load_problem

FIG5 = load_problem("problems/fig5.toml")


def test_one_built_in_per_kind_in_its_order_with_its_need_of_a_plan() -> None:
    names = [kind.value for kind in ControllerKind]
    assert CONTROLLERS.names()[: len(names)] == tuple(names)
    for kind in ControllerKind:
        spec = CONTROLLERS.get(kind.value)
        assert spec.needs_plan == kind.needs_plan and CONTROLLERS.origin(kind.value) == "vfopt"
        assert spec.summary


def test_a_built_in_is_the_controller_make_controller_makes() -> None:
    plan = REGISTRY.create("wastar-smooth").solve(FIG5)
    inputs = ControllerInputs(FIG5, plan)
    assert isinstance(CONTROLLERS.get("feedforward").factory(inputs), Feedforward)
    assert isinstance(CONTROLLERS.get("hybrid").factory(inputs), Hybrid)
    assert isinstance(CONTROLLERS.get("ibvs").factory(ControllerInputs(FIG5)), Ibvs)
